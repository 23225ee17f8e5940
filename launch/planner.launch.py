"""``ros2 launch ciscvx_ros planner.launch.py``: the planner and the tracker on a real ROS 2
install, with the parameter files ``config/planner.yaml`` and ``config/tracker.yaml`` installed
under ``share/ciscvx_ros/config/`` and ``use_sim_time`` false (both nodes run on the wall clock;
the tracker's MuJoCo time is its own, see its ``real_time_factor``).

Arguments:
  ``record_bag:=DIR``  each node records what it publishes to its own rosbag2 bag,
                       ``DIR/planner`` and ``DIR/tracker`` (play both: ``ros2 bag play`` each);
  ``frame_id:=world``  frame of the plan markers, the robot markers and the root TF;
  ``rviz:=true``       also start RViz with ``config/ciscvx.rviz`` (markers and TF).

pip has no ``launch`` package: this file runs where ROS 2 is installed (apt), not in the venv.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'ciscvx_ros'


def _nodes(context):
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    bag = LaunchConfiguration('record_bag').perform(context)
    frame = LaunchConfiguration('frame_id').perform(context)
    nodes = []
    for name in ('planner', 'tracker'):
        overrides = {'use_sim_time': False, 'frame_id': frame}
        if bag:
            overrides['record_bag'] = os.path.join(bag, name)
        nodes.append(Node(package=PACKAGE, executable=name, name=name, output='screen',
                          emulate_tty=True,
                          parameters=[os.path.join(config, f'{name}.yaml'), overrides]))
    nodes.append(Node(package='rviz2', executable='rviz2', name='rviz2', output='log',
                      arguments=['-d', os.path.join(config, 'ciscvx.rviz')],
                      parameters=[{'use_sim_time': False}],
                      condition=IfCondition(LaunchConfiguration('rviz'))))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('record_bag', default_value='',
                              description='folder for a rosbag2 bag per node (empty = off)'),
        DeclareLaunchArgument('frame_id', default_value='world',
                              description='frame of the markers and parent of the root TF'),
        DeclareLaunchArgument('rviz', default_value='false',
                              description='also start RViz with config/ciscvx.rviz'),
        OpaqueFunction(function=_nodes),
    ])
