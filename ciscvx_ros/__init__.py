"""ciscvx_ros: thin rclpy nodes (planner, tracker) around ciscvx_core."""
