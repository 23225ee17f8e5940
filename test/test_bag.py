"""rosbag2 recording without a ROS install (ciscvx_ros.bag): messages written to an MCAP bag in
a temporary folder read back field for field, the Plan dataclass of a recorded plan, the bag's
metadata (types, definitions, QoS), the command line, and both nodes recording with
``record_bag``."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from ciscvx_interfaces.msg import Plan, TrackingState
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from ciscvx_ros import bag, convert, qos
from ciscvx_ros.convert import markers as mk
from conftest import REPO
from test_markers import hop_result


def sample_messages():
    """One message of every type the nodes publish: ``[(topic, msg, qos), ...]``."""
    import mujoco
    from builtin_interfaces.msg import Time
    result = hop_result()
    stamp = Time(sec=1700000000, nanosec=123)
    plan = convert.plan_to_msg(result, 'hop-1', stamp=stamp, frame_id='world')
    markers = mk.plan_markers(result.plan, 'world', stamp)
    m = mujoco.MjModel.from_xml_path(result.plan.mjcf_path)
    d = mujoco.MjData(m)
    d.qpos[:] = result.plan.qpos[4]
    mujoco.mj_forward(m, d)
    js = JointState(name=list(result.plan.joint_names), position=list(d.qpos),
                    velocity=[0.5, -0.25, 0.0, 1.0], effort=[0.0, 0.0, 0.0, 12.5])
    js.header.stamp = stamp
    st = TrackingState(request_id='hop-1', status=TrackingState.STATUS_DONE, message='done',
                       mode='pd', sim_time=0.5, plan_duration=0.5, root_position_error=0.01,
                       contact_names=['foot'], contact=[True], done=True)
    tf = TFMessage(transforms=[mk.root_transform(m, d, 'monopod', 'world', stamp)])
    return [('/planner/plan', plan, qos.PLAN),
            ('/planner/joint_trajectory', plan.joint_trajectory, qos.PLAN),
            ('/planner/plan_markers', markers, qos.PLAN),
            ('/tracker/joint_states', js, qos.STATE),
            ('/tracker/tracking', st, qos.TRACKING),
            ('/tracker/markers', mk.robot_markers(m, d, 'world', stamp), qos.STATE),
            ('/tf', tf, qos.STATE)]


def write_bag(path, messages, repeat=1):
    rec = bag.BagRecorder(str(path))
    t = 1_000_000_000
    for _ in range(repeat):
        for topic, msg, profile in messages:
            t += 1000
            rec.write(topic, msg, profile, t)
    rec.close()
    return rec


def test_every_published_message_type_reads_back_field_for_field(tmp_path):
    messages = sample_messages()
    rec = write_bag(tmp_path / 'bag', messages, repeat=2)
    assert rec.path == str(tmp_path / 'bag')
    back = list(bag.read_messages(rec.path))
    assert len(back) == 2 * len(messages)
    stamps = [s for _, s, _ in back]
    assert stamps == sorted(stamps) and stamps[0] == 1_000_001_000
    for (topic, msg, _), (topic_b, _, msg_b) in zip(messages * 2, back):
        assert topic_b == topic
        assert type(msg_b) is type(msg)
        for field in msg.get_fields_and_field_types():
            assert getattr(msg_b, field) == getattr(msg, field), (topic, field)
        assert msg_b == msg
    only = [t for t, _, _ in bag.read_messages(rec.path, topics=['/tf'])]
    assert only == ['/tf', '/tf']


def test_recorded_plan_is_the_published_plan(tmp_path):
    result = hop_result()
    msg = convert.plan_to_msg(result, 'hop-2', frame_id='world')
    rec = bag.BagRecorder(str(tmp_path / 'bag'))
    rec.write('/planner/plan', msg, qos.PLAN)
    rec.close()
    plans = bag.read_plans(rec.path)
    assert len(plans) == 1
    back, src = plans[0], result.plan
    for name in ('robot', 'mjcf_path', 'terrain', 'joint_names', 'actuator_names',
                 'contact_names', 'link_names'):
        assert getattr(back, name) == getattr(src, name), name
    for name in ('t_nodes', 't', 'qpos', 'qvel', 'ctrl', 'contact_force', 'contact_impulse',
                 'sd', 'xmax', 'contact_mode', 'impact', 'effort', 'link_segments',
                 'contact_point'):
        np.testing.assert_allclose(getattr(back, name), getattr(src, name), atol=1e-12,
                                   err_msg=name)
    assert back.check() is back
    again = convert.plan_from_msg(bag.plan_messages(rec.path)[0])
    np.testing.assert_array_equal(again.qpos, back.qpos)


def test_bag_metadata_names_types_definitions_and_qos(tmp_path):
    from rosbags.rosbag2 import Reader
    messages = sample_messages()
    rec = write_bag(tmp_path / 'bag', messages)
    files = sorted(os.listdir(rec.path))
    assert 'metadata.yaml' in files and any(f.endswith('.mcap') for f in files)
    with open(os.path.join(rec.path, 'metadata.yaml')) as f:
        meta = yaml.safe_load(f)['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'mcap' and meta['version'] == bag.BAG_VERSION
    assert meta['message_count'] == len(messages)
    by_topic = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert by_topic['/planner/plan']['topic_metadata']['type'] == 'ciscvx_interfaces/msg/Plan'
    assert by_topic['/tf']['topic_metadata']['type'] == 'tf2_msgs/msg/TFMessage'
    plan_qos = by_topic['/planner/plan']['topic_metadata']['offered_qos_profiles']
    assert 'transient_local' in str(plan_qos)         # ros2 bag play re-offers it latched
    with Reader(rec.path) as reader:
        conns = {c.topic: c for c in reader.connections}
        plan_def = conns['/planner/plan'].msgdef.data
        assert 'string request_id' in plan_def and 'ErrorCode' in plan_def
        # the type hash equals the one rosidl generated for the installed interface
        from ament_index_python.packages import get_package_share_directory
        share = get_package_share_directory('ciscvx_interfaces')
        with open(os.path.join(share, 'msg', 'Plan.json')) as f:
            rosidl_hash = json.load(f)['type_hashes'][0]['hash_string']
        assert conns['/planner/plan'].digest == rosidl_hash


def test_a_bag_never_overwrites_another_and_nodes_of_a_process_share_one(tmp_path):
    first = write_bag(tmp_path / 'b', sample_messages()[:1])
    empty = tmp_path / 'empty'
    empty.mkdir()
    assert bag.free_path(str(empty)) == str(empty) and not empty.exists()
    assert bag.free_path(first.path) == first.path + '_1'
    a = bag.recorder(str(tmp_path / 'shared'))
    b = bag.recorder(str(tmp_path / 'shared'))
    assert a is b and bag.recorder('') is None
    a.release()
    assert not a.closed
    b.release()
    assert a.closed
    with pytest.raises(ValueError, match='record_bag'):
        bag.recorder('/proc/no_bag_here')


def test_command_line_prints_the_bag_and_writes_solution_npz(tmp_path):
    from ciscvx_core.io.outputs import read_npz
    rec = write_bag(tmp_path / 'bag', sample_messages())
    out = tmp_path / 'out'
    proc = subprocess.run([sys.executable, '-m', 'ciscvx_ros.bag', rec.path, '--out', str(out),
                           '--png'], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert '/planner/plan ' in proc.stdout and '7 messages' in proc.stdout
    plan = read_npz(out / 'hop-1' / 'solution.npz')
    src = hop_result().plan
    np.testing.assert_allclose(plan.qpos, src.qpos)
    np.testing.assert_allclose(plan.link_segments, src.link_segments, atol=1e-12)
    assert (out / 'hop-1' / 'markers.png').read_bytes()[:4] == b'\x89PNG'
    info = bag.summary(rec.path)
    assert info['messages'] == 7 and info['topics']['/tf']['count'] == 1
    assert info['size_bytes'] > 0


def _stop(ros, node):
    """Take ``node`` off the harness and destroy it now (its bag closes)."""
    ros.executor.remove_node(node)
    ros.nodes.remove(node)
    node.close()
    node.destroy_node()


def test_planner_and_tracker_record_what_they_publish(ros, tmp_path):
    from ciscvx_interfaces.msg import GoalState
    from test_planner_node import goal_msg, make_planner
    from ciscvx_ros.tracker import TrackerNode
    path = str(tmp_path / 'run')
    planner = make_planner(ros, record_bag=path)
    tracker = ros.add(TrackerNode(context=ros.context, parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('record_bag', value=path)]))
    listener = ros.node('bag_listener')
    got = {'plan': [], 'markers': [], 'tracking': [], 'tf': [], 'robot': []}
    listener.create_subscription(Plan, '/planner/plan', got['plan'].append, qos.PLAN)
    listener.create_subscription(MarkerArray, '/planner/plan_markers', got['markers'].append,
                                 qos.PLAN)
    listener.create_subscription(TrackingState, '/tracker/tracking', got['tracking'].append,
                                 qos.TRACKING)
    listener.create_subscription(TFMessage, '/tf', got['tf'].append, qos.STATE)
    listener.create_subscription(MarkerArray, '/tracker/markers', got['robot'].append, qos.STATE)
    goals = listener.create_publisher(GoalState, '/planner/goal', qos.GOAL)
    assert ros.wait_for(lambda: goals.get_subscription_count() > 0, 10.0)
    goals.publish(goal_msg('recorded'))
    assert ros.wait_for(lambda: any(s.done for s in got['tracking']), 120.0)
    assert ros.wait_for(lambda: got['markers'] and got['plan'], 10.0)
    assert planner._bag is tracker._bag                   # one process, one bag
    _stop(ros, tracker)
    _stop(ros, planner)
    markers = got['markers'][-1]
    assert {m.header.frame_id for m in markers.markers} == {'world'}
    assert any(m.ns == 'links' for m in markers.markers)
    tf = got['tf'][-1].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ('world', 'monopod/root')
    info = bag.summary(path)
    counts = {t: v['count'] for t, v in info['topics'].items()}
    assert counts['/planner/plan'] == counts['/planner/joint_trajectory'] == 1
    assert counts['/planner/plan_markers'] == 1
    assert counts['/tracker/tracking'] == len(got['tracking'])
    assert counts['/tracker/joint_states'] == counts['/tracker/markers'] == counts['/tf'] > 1
    recorded = dict((t, m) for t, _, m in bag.read_messages(path, ['/planner/plan']))
    assert recorded['/planner/plan'] == got['plan'][-1]
    plans = bag.read_plans(path)
    assert len(plans) == 1 and plans[0].robot == 'monopod'
    np.testing.assert_allclose(plans[0].qpos, convert.plan_from_msg(got['plan'][-1]).qpos)
