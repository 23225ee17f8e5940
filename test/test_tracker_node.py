"""The tracker node in-process: replay of hand-made and planned trajectories, rejection of plans
it cannot replay, divergence, replacement by a newer plan, and (in a subprocess) headless
rendering."""
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from ciscvx_interfaces.msg import ErrorCode, Plan, TrackingState
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from ciscvx_ros import convert, qos
from conftest import REPO

TOPIC = '/test/plan'


def standing_plan(request_id='stand', duration=0.2, n=21, qvel0=None):
    """The monopod's standing pose held for ``duration`` s, zero feed-forward."""
    from ciscvx_core.pipeline import robot_model
    model = robot_model('monopod')
    t = np.linspace(0.0, duration, n)
    qpos = np.tile(model.default_qpos, (n, 1))
    qvel = np.zeros((n, 4))
    if qvel0 is not None:
        qvel[0] = qvel0
    plan = Plan(request_id=request_id, status=Plan.STATUS_CONVERGED, status_text='converged',
                valid=True, robot='monopod', mjcf_path=model.mjcf_path)
    plan.error_code = ErrorCode(value=ErrorCode.NONE)
    plan.joint_trajectory = convert.joint_trajectory(model.joint_names, t, qpos, qvel,
                                                     np.zeros((n, 4)))
    plan.actuator_names = ['knee']
    plan.ctrl = convert.multiarray(np.zeros((n, 1)), ('t', 'actuator'))
    plan.contact_names = ['foot']
    plan.terrain_json = '{"kind": "flat", "amplitude": 0.0, "wavelength": 1.0}'
    return plan


class Rig:
    """Tracker node + a plan publisher + recorders of its two outputs."""

    def __init__(self, ros, plan_topic=TOPIC, **params):
        from ciscvx_ros.tracker import TrackerNode
        overrides = [Parameter('plan_topic', value=plan_topic),
                     Parameter('real_time_factor', value=0.0)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.ros = ros
        self.tracker = ros.add(TrackerNode(context=ros.context, parameter_overrides=overrides))
        node = ros.node('tracker_test')
        self.states, self.joints = [], []
        node.create_subscription(TrackingState, '/tracker/tracking', self.states.append,
                                 qos.TRACKING)
        node.create_subscription(JointState, '/tracker/joint_states', self.joints.append,
                                 qos.STATE)
        self.pub = node.create_publisher(Plan, plan_topic, qos.PLAN)
        assert ros.wait_for(lambda: self.pub.get_subscription_count() > 0, 10.0)

    def send(self, plan):
        self.pub.publish(plan)

    def final(self, request_id, timeout=30.0):
        def done():
            return [s for s in self.states if s.request_id == request_id and s.done]
        assert self.ros.wait_for(done, timeout), f'no final TrackingState for {request_id}'
        return done()[-1]

    def of(self, request_id):
        return [s for s in self.states if s.request_id == request_id]


def test_replays_a_plan_and_publishes_until_done(ros):
    rig = Rig(ros, publish_rate_hz=100.0, mode='pd')
    rig.send(standing_plan('stand', duration=0.3))
    last = rig.final('stand')
    assert last.status == TrackingState.STATUS_DONE and last.done
    assert last.sim_time == pytest.approx(0.3, abs=0.003)
    assert last.plan_duration == pytest.approx(0.3)
    assert last.mode == 'pd'
    stream = rig.of('stand')
    assert len(stream) >= 25       # 100 Hz over 0.3 s of simulated time, plus the last one
    assert [s.done for s in stream].count(True) == 1 and stream[-1].done
    times = [s.sim_time for s in stream]
    assert times == sorted(times) and times[0] == 0.0
    costs = [s.cumulative_torque_cost for s in stream]
    assert costs == sorted(costs) and costs[-1] > 0        # PD works against gravity
    assert list(last.contact_names) == ['foot'] and list(last.contact) == [True]   # standing
    assert last.root_position_error < 0.05 and last.joint_position_error_max < 0.1
    assert 'root position error' in last.message
    assert rig.joints and list(rig.joints[-1].name) == ['rootx', 'rootz', 'rooty', 'knee']
    assert len(rig.joints[-1].position) == 4 and all(map(math.isfinite, rig.joints[-1].position))
    s = rig.tracker.last_summary
    assert s['request_id'] == 'stand' and s['torque_cost'] == pytest.approx(
        last.cumulative_torque_cost)


def test_predictive_sampling_mode_tracks_the_plan(ros):
    """Predictive-sampling tracking (MuJoCo rollouts scored against the plan) holds the standing
    pose that feed-forward alone lets buckle."""
    rig = Rig(ros, mode='feedforward')
    rig.send(standing_plan('ff', duration=0.3))
    ff = rig.final('ff')
    rig.tracker.set_parameters([Parameter('mode', value='predictive_sampling'),
                                Parameter('ps_samples', value=16),
                                Parameter('ps_horizon_s', value=0.1)])
    rig.send(standing_plan('ps', duration=0.3))
    ps = rig.final('ps', timeout=60.0)
    assert ps.status == TrackingState.STATUS_DONE and ps.mode == 'predictive_sampling'
    assert ps.joint_position_error_max < 0.5 * ff.joint_position_error_max
    assert ps.root_position_error < 0.05


def test_pd_tracks_better_than_feedforward(ros):
    """With zero feed-forward the knee buckles; PD on the planned states holds the pose."""
    rig = Rig(ros, mode='feedforward')
    rig.send(standing_plan('ff', duration=0.4))
    ff = rig.final('ff')
    rig.tracker.set_parameters([Parameter('mode', value='pd')])
    rig.send(standing_plan('pd', duration=0.4))
    pd = rig.final('pd')
    assert ff.status == pd.status == TrackingState.STATUS_DONE
    assert ff.mode == 'feedforward' and pd.mode == 'pd'
    assert pd.joint_position_error_max < 0.5 * ff.joint_position_error_max
    assert rig.tracker.replays == 2
    assert not rig.tracker.set_parameters([Parameter('mode', value='bogus')])[0].successful


def test_default_mode_is_mpc_and_the_summary_sets_planned_and_executed_torque_side_by_side(ros):
    """With no mode given the tracker runs receding-horizon iLQR (``mpc``): it holds the
    standing pose that the zero feed-forward alone lets buckle; ``tvlqr`` is a mode too."""
    rig = Rig(ros, mpc_horizon_s=0.1, mpc_replan_steps=4)
    assert rig.tracker.get_parameter('mode').value == 'mpc'
    rig.send(standing_plan('mpc', duration=0.2))
    last = rig.final('mpc', 60.0)
    assert last.status == TrackingState.STATUS_DONE and last.mode == 'mpc'
    assert last.root_position_error < 0.03 and last.joint_position_error_max < 0.05
    assert list(last.contact) == [True]
    s = rig.tracker.last_summary
    assert 'torque cost planned 0 / executed' in last.message and s['fell'] is False
    assert s['planned_torque_cost'] == 0.0 and s['torque_cost'] > 0 and s['gain_time_s'] > 0
    assert rig.tracker.set_parameters([Parameter('mode', value='tvlqr')])[0].successful
    rig.send(standing_plan('tvlqr', duration=0.2))
    last = rig.final('tvlqr', 30.0)
    assert last.status == TrackingState.STATUS_DONE and last.mode == 'tvlqr'
    assert last.root_position_error < 0.03 and last.joint_position_error_max < 0.05


def test_sinusoid_plan_is_replayed_on_its_terrain(ros):
    """The standing monopod lifted 2 cm onto the crest of a sinusoid under its foot: replayed on
    that sinusoid it stays there (on the flat floor it would drop 2 cm)."""
    import mujoco
    plan = standing_plan('wavy', duration=0.2)
    m = mujoco.MjModel.from_xml_path(plan.mjcf_path)
    d = mujoco.MjData(m)
    d.qpos[:] = plan.joint_trajectory.points[0].positions
    mujoco.mj_kinematics(m, d)
    foot_x = float(d.site('foot').xpos[0])
    for point in plan.joint_trajectory.points:
        point.positions[1] += 0.02
    plan.terrain_json = ('{"kind": "sinusoid", "amplitude": 0.02, "wavelength": %r}'
                         % (4.0 * foot_x))
    rig = Rig(ros, mode='pd')
    rig.send(plan)
    last = rig.final('wavy')
    assert last.status == TrackingState.STATUS_DONE, last.message
    assert list(last.contact) == [True]
    lifted = plan.joint_trajectory.points[-1].positions[1]
    assert rig.joints[-1].position[1] == pytest.approx(lifted, abs=0.005)   # on the crest


def test_malformed_plans_are_rejected_and_tracker_keeps_working(ros):
    rig = Rig(ros, mode='pd')

    def bad(request_id, edit):
        p = standing_plan(request_id)
        edit(p)
        return p

    cases = {
        'names': (lambda p: setattr(p.joint_trajectory, 'joint_names',
                                    ['rootx', 'rootz', 'rooty', 'ankle']), 'joint names'),
        'times': (lambda p: setattr(p.joint_trajectory.points[5], 'time_from_start',
                                    convert.seconds_to_duration(0.001)), 'times decrease'),
        'nan': (lambda p: p.joint_trajectory.points[3].velocities.__setitem__(1, math.nan),
                'non-finite'),
        'empty': (lambda p: setattr(p.joint_trajectory, 'points', []), 'point'),
        'robot': (lambda p: (setattr(p, 'mjcf_path', '/nonexistent.xml'),
                             setattr(p, 'robot', 'hexapod')), 'MJCF'),
        'ctrl': (lambda p: setattr(p, 'ctrl', convert.multiarray(np.zeros((21, 2)), ('t', 'a'))),
                 'actuators'),
    }
    for request_id, (edit, words) in cases.items():
        rig.send(bad(request_id, edit))
        last = rig.final(request_id, 10.0)
        assert last.status == TrackingState.STATUS_REJECTED, request_id
        assert words in last.message, (request_id, last.message)
        assert len(rig.of(request_id)) == 1      # rejected before any replay step
    assert rig.tracker.replays == 0
    rig.send(standing_plan('good'))
    assert rig.final('good').status == TrackingState.STATUS_DONE


def test_divergence_is_detected(ros, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)     # MuJoCo appends its warning to ./MUJOCO_LOG.TXT
    rig = Rig(ros, mode='pd')
    # finite in the message, but beyond what MuJoCo accepts (its mjMAXVAL is 1e10)
    rig.send(standing_plan('wild', qvel0=[0.0, 1e11, 0.0, 0.0]))
    last = rig.final('wild')
    assert last.status == TrackingState.STATUS_DIVERGED and last.done
    assert 'mjWARN' in last.message or 'non-finite' in last.message
    rig.send(standing_plan('calm'))
    assert rig.final('calm').status == TrackingState.STATUS_DONE


def test_newer_plan_replaces_the_running_replay(ros):
    rig = Rig(ros, real_time_factor=1.0, mode='pd')
    rig.send(standing_plan('slow', duration=5.0, n=51))
    assert ros.wait_for(lambda: len(rig.of('slow')) >= 3, 10.0)
    t0 = time.monotonic()
    rig.send(standing_plan('fast', duration=0.1))
    last = rig.final('fast', 10.0)
    assert last.status == TrackingState.STATUS_DONE and time.monotonic() - t0 < 4.0
    assert not any(s.done for s in rig.of('slow'))


def test_an_answer_without_trajectory_leaves_the_running_replay_alone(ros):
    # PD: the default controller (mpc) runs slower than real time on this CPU, and the 1 s
    # plan must still be running when the answer arrives and done well within the wait
    rig = Rig(ros, real_time_factor=1.0, mode='pd')
    rig.send(standing_plan('slow', duration=1.0, n=21))
    assert ros.wait_for(lambda: len(rig.of('slow')) >= 3, 10.0)
    from ciscvx_core.outcome import Outcome
    rejected = convert.empty_plan('bad-goal', Outcome.INVALID_STATE, 'state out of range',
                                  'monopod')
    assert not rejected.valid and not rejected.joint_trajectory.points
    rig.send(rejected)
    last = rig.final('slow', 20.0)
    assert last.status == TrackingState.STATUS_DONE
    assert last.sim_time == pytest.approx(last.plan_duration, abs=0.003)
    assert rig.of('bad-goal') == []


def test_replays_a_real_plan_from_the_planner(ros):
    from test_planner_node import goal_msg, make_planner
    from ciscvx_interfaces.msg import GoalState
    planner = make_planner(ros)
    rig = Rig(ros, plan_topic='/planner/plan', mode='tvlqr')
    goals = ros.node('goal_publisher').create_publisher(GoalState, '/planner/goal', qos.GOAL)
    assert ros.wait_for(lambda: goals.get_subscription_count() > 0, 10.0)
    goals.publish(goal_msg('planned'))
    last = rig.final('planned', 60.0)
    assert last.status in (TrackingState.STATUS_DONE, TrackingState.STATUS_DIVERGED)
    if last.status == TrackingState.STATUS_DONE:
        assert last.sim_time == pytest.approx(last.plan_duration, abs=0.003)
    assert all(math.isfinite(v) for v in (last.root_position_error,
                                          last.cumulative_torque_cost))
    assert planner.solves == 1


def test_render_failure_never_kills_the_tracker(ros, tmp_path):
    rig = Rig(ros, render_dir=str(tmp_path), render_fps=20.0, mode='pd')
    rig.send(standing_plan('render'))
    last = rig.final('render')
    assert last.status == TrackingState.STATUS_DONE
    s = rig.tracker.last_summary
    if s['frames']:      # this process' MuJoCo has a working headless backend
        assert len(os.listdir(s['frames_dir'])) >= s['frames']


def standing_core_plan(duration=0.2, n=21):
    """:func:`standing_plan` as a core Plan (what the ROS-free replay reads)."""
    from ciscvx_core.control.predictive_sampling import plan_from_trajectory
    from ciscvx_core.pipeline import robot_model
    model = robot_model('monopod')
    qpos = np.tile(model.default_qpos, (n, 1))
    zeros = np.zeros((n, 1))
    return plan_from_trajectory(np.linspace(0.0, duration, n), qpos, np.zeros((n, 4)), zeros,
                                zeros).replace(robot='monopod', mjcf_path=model.mjcf_path,
                                               joint_names=tuple(model.joint_names),
                                               actuator_names=('knee',),
                                               contact_names=('foot',))


def test_core_replay_of_a_core_plan_checks_it_against_the_mjcf():
    import mujoco
    from ciscvx_core.control import ReplayError, ReplaySim, resolve_mjcf
    plan = standing_core_plan(duration=0.1)
    model = mujoco.MjModel.from_xml_path(resolve_mjcf(plan.mjcf_path, plan.robot))
    sim = ReplaySim(model, plan.replace(tau=None), mode='pd')   # tau from ctrl and the gear
    while not sim.done():
        assert sim.step() is None
    assert sim.data.time == pytest.approx(0.1) and sim.contacts() == [True]
    assert sim.errors()['root_position'] < 0.05 and sim.planned_torque_cost() == 0.0
    assert set(sim.final_offset()) == {'x', 'z', 'pitch'}
    with pytest.raises(ReplayError, match='joint names'):
        ReplaySim(model, plan.replace(joint_names=('a', 'b', 'c', 'd')))
    with pytest.raises(ReplayError, match='ctrl has shape'):
        ReplaySim(model, plan.replace(ctrl=np.zeros((3, 1))))
    with pytest.raises(ReplayError, match='MJCF'):
        resolve_mjcf('/nonexistent.xml', 'hexapod')


RENDER_SCRIPT = r'''
import os, sys
os.environ['MUJOCO_GL'] = 'egl'
import numpy as np
from ciscvx_core.control import FrameRecorder, ReplaySim, resolve_mjcf
import mujoco
sys.path.insert(0, 'test')
from test_tracker_node import standing_core_plan
plan = standing_core_plan(duration=0.25)
model = mujoco.MjModel.from_xml_path(resolve_mjcf(plan.mjcf_path, plan.robot))
sim = ReplaySim(model, plan)
warnings = []
rec = FrameRecorder(model, sys.argv[1], 320, 240, every=25, fps=20, warn=warnings.append)
rec.capture(sim.data, 0)
while not sim.done():
    assert sim.step() is None
    rec.capture(sim.data, sim.step_index)
video = rec.finish()
print(len(rec.paths), video, warnings)
'''


def test_headless_rendering_writes_frames_and_video(tmp_path):
    env = dict(os.environ, MUJOCO_GL='egl', PYTHONPATH=REPO)
    proc = subprocess.run([sys.executable, '-c', RENDER_SCRIPT, str(tmp_path)], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    frames = sorted(f for f in os.listdir(tmp_path) if f.endswith('.png'))
    assert len(frames) == 6, (proc.stdout, frames)      # steps 0, 25, ..., 125 of 0.002 s
    videos = [f for f in os.listdir(tmp_path) if f.startswith('replay.')]
    assert sorted(videos) == ['replay.gif', 'replay.mp4']
    assert all(os.path.getsize(tmp_path / v) > 1000 for v in videos)
    import imageio.v2 as iio
    img = iio.imread(tmp_path / frames[0])
    assert img.shape == (240, 320, 3) and img.std() > 5     # not a blank frame
