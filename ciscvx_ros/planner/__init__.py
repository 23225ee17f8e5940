"""The ``planner`` node (``ros2 run ciscvx_ros planner``): CI-SCvx trajectories on request.

* :mod:`.node` — ``PlannerNode``, the ROS adapter: parameters, publishers, the action server and
  the service, goal validation and answers;
* :mod:`.scheduler` — the rclpy-free goal scheduler (policy, queue, cancel, preempt, close, one
  worker thread) and the per-goal time-limit rule;
* :mod:`.robot_info` — the ``GetRobotInfo`` answer of a robot model.
"""
from .node import PlannerNode, output_folder, main  # noqa: F401
from .scheduler import GOAL_POLICIES, capped_time_limit  # noqa: F401
