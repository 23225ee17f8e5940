# Overrides for the planner node:  ros2 run ciscvx_ros planner --ros-args --params-file
#   <share>/ciscvx_ros/config/planner.yaml
# Every parameter has its default in the code (solver.* in ciscvx_core.config.SolverSettings);
# `ros2 param describe /planner <name>` shows its range. Only what differs from those belongs here.
# Write floating-point values with a decimal point (1.0, not 1): ROS parameters are typed.
planner:
  ros__parameters:
    robots: [monopod, biped]          # compiled at start (JAX persistent cache makes it fast)
    preload_terrains: [flat, sinusoid]
    goal_policy: queue                # reject | queue | preempt
    solver.time_limit_s: 300.0        # per goal, s (a goal may only lower it); 0 = none
