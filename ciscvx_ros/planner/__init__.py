"""The ``planner`` node (``ros2 run ciscvx_ros planner``): CI-SCvx trajectories on request.

* :mod:`.node` — ``PlannerNode``, the ROS adapter: parameters, publishers, the action server and
  the service, goal validation and answers;
* :mod:`.scheduler` — the rclpy-free goal scheduler (policy, queue, cancel, preempt, close, one
  worker thread) and the per-goal time-limit rule.

The node's names load on first use, so that ``planner.scheduler`` imports without rclpy.
"""
from .scheduler import GOAL_POLICIES, capped_time_limit  # noqa: F401

_NODE_NAMES = ('PlannerNode', 'output_folder', 'main')
__all__ = list(_NODE_NAMES) + ['GOAL_POLICIES', 'capped_time_limit']


def __getattr__(name):
    if name in _NODE_NAMES:
        from . import node
        return getattr(node, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
