"""Planar robot models: MJCF files shipped with the package and the RobotModel builder."""
from .builder import ROBOT_CONFIG, ROBOT_NAMES, RobotModel, capsule_tip, load_robot, mjcf_path

__all__ = ['ROBOT_CONFIG', 'ROBOT_NAMES', 'RobotModel', 'capsule_tip', 'load_robot', 'mjcf_path']
