"""The ``tracker`` node (``ros2 run ciscvx_ros tracker``): replays each plan in MuJoCo.

:mod:`.node` holds ``TrackerNode``, the ROS adapter; the replay, its controllers and the
renderer are ROS-free, in :mod:`ciscvx_core.control`.
"""
import os

# Headless rendering: MuJoCo picks its GL backend when it is first imported in the process.
os.environ.setdefault('MUJOCO_GL', 'egl')

from .node import TrackerNode, main  # noqa: E402,F401
