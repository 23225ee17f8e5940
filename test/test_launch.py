"""The launch file and the RViz config: what they start and show. pip has no ``launch``
package, so importing the launch file is the one check skipped where ``launch`` is absent (a
real ROS 2 install has it); its installation is checked by test_packaging.py's colcon build."""
import ast
import importlib.util
import os

import pytest
import yaml

from conftest import REPO

LAUNCH = os.path.join(REPO, 'launch', 'planner.launch.py')
RVIZ = os.path.join(REPO, 'config', 'ciscvx.rviz')


def test_launch_file_starts_both_nodes_with_their_yaml_and_wall_clock():
    """Read without ``launch``: the source names both executables, their parameter files
    (which exist) and ``use_sim_time`` false."""
    with open(LAUNCH) as f:
        source = f.read()
    tree = ast.parse(source)
    funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in funcs
    assert "for name in ('planner', 'tracker')" in source
    assert "f'{name}.yaml'" in source and "'use_sim_time': False" in source
    for name in ('planner', 'tracker'):
        assert os.path.isfile(os.path.join(REPO, 'config', f'{name}.yaml'))
    assert "'ciscvx.rviz'" in source and os.path.isfile(RVIZ)


def _ros_launch_installed():
    """Whether ROS 2's ``launch`` and ``launch_ros`` import (this repository's own ``launch/``
    folder, seen from the repository root as a namespace package, does not count)."""
    try:
        import launch
        import launch_ros  # noqa: F401
    except ImportError:
        return False
    return getattr(launch, '__file__', None) is not None


def test_launch_file_imports_and_describes_the_nodes():
    if not _ros_launch_installed():
        pytest.skip('pip has no launch package (a ROS 2 install has it)')
    from launch import LaunchContext, LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    spec = importlib.util.spec_from_file_location('planner_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    desc = module.generate_launch_description()
    assert isinstance(desc, LaunchDescription)
    args = {e.name: e.default_value for e in desc.entities
            if isinstance(e, DeclareLaunchArgument)}
    assert set(args) == {'record_bag', 'frame_id', 'rviz'}
    assert any(isinstance(e, OpaqueFunction) for e in desc.entities)
    context = LaunchContext()
    context.launch_configurations.update(record_bag='/tmp/bags', frame_id='world', rviz='false')
    from launch_ros.actions import Node
    nodes = module._nodes(context)
    assert len(nodes) == 3 and all(isinstance(n, Node) for n in nodes)   # planner, tracker, rviz


def test_rviz_config_shows_the_markers_and_tf_in_world():
    with open(RVIZ) as f:
        cfg = yaml.safe_load(f)
    vm = cfg['Visualization Manager']
    assert vm['Global Options']['Fixed Frame'] == 'world'
    displays = {d['Class']: d for d in vm['Displays'] if d['Class'].endswith('/TF')}
    assert displays, 'no TF display'
    arrays = {d['Topic']['Value']: d for d in vm['Displays']
              if d['Class'] == 'rviz_default_plugins/MarkerArray'}
    assert set(arrays) == {'/planner/plan_markers', '/tracker/markers'}
    # the plan markers are latched (qos.PLAN): RViz must ask for transient local to get them
    assert arrays['/planner/plan_markers']['Topic']['Durability Policy'] == 'Transient Local'
    assert arrays['/tracker/markers']['Topic']['Durability Policy'] == 'Volatile'
    assert all(d['Enabled'] for d in arrays.values())
