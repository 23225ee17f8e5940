"""The ``tracker`` node: the ROS adapter of the replay (``ciscvx_core.control``).

It subscribes to the planner's ``~/plan`` (parameter ``plan_topic``), turns each ``Plan`` message
into a core :class:`~ciscvx_core.plan.Plan` and replays it with
:class:`~ciscvx_core.control.ReplaySim` on the plan's terrain
(:func:`~ciscvx_core.control.terrain.model_for_plan`), parameter ``mode``: ``mpc`` (default,
receding-horizon iLQR on MuJoCo), ``tvlqr``, feed-forward, joint-space PD, or predictive
sampling. Outputs: ``~/joint_states`` (sensor_msgs/JointState), ``~/tracking``
(TrackingState), ``~/markers`` (visualization_msgs/MarkerArray of the simulated robot,
``convert.markers.robot_markers``) and the root's transform ``<frame_id>`` -> ``<robot>/root``
on ``/tf`` (tf2_msgs/TFMessage), at ``publish_rate_hz`` of simulated time; the last
TrackingState has ``done`` set (STATUS_DONE, or STATUS_DIVERGED / STATUS_REJECTED with the
reason) and its message puts the planned and the executed torque cost side by side. With
``record_bag`` every message it publishes is also written to a rosbag2 bag
(``ciscvx_ros.bag``).

The replay runs on one worker thread, one plan at a time; a newer plan replaces the running one.
"""
import math
import os
import threading
import time
import traceback

import mujoco
from ciscvx_interfaces.msg import Plan, TrackingState
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from ciscvx_core.control import MODES, FrameRecorder, ReplayError, ReplaySim, resolve_mjcf
from ciscvx_core.control.ilqr import MPCConfig
from ciscvx_core.control.replay import DEFAULT_MODE
from ciscvx_core.control.terrain import plan_x_range, replay_model
from ciscvx_core.control.track_command import fell
from ciscvx_core.io.paths import safe_name

from .. import bag, convert, params, qos
from ..convert import PlanError
from ..convert.markers import robot_markers, root_transform
from ..spin import spin_node


class TrackerNode(Node):
    """rclpy node ``tracker`` (see the module docstring)."""

    def __init__(self, node_name='tracker', **kwargs):
        super().__init__(node_name, **kwargs)
        params.declare(self, 'plan_topic', '/planner/plan', 'Plan topic to replay',
                       read_only=True)
        params.declare(self, 'mode', DEFAULT_MODE, 'mpc: receding-horizon iLQR on MuJoCo '
                       'tracking the plan; tvlqr: time-varying LQR on the plan; feedforward: the '
                       'planned ctrl only; pd: with joint-space PD on the planned states; '
                       'predictive_sampling: tracking by MuJoCo rollouts', choices=MODES)
        mpc = MPCConfig()
        params.declare(self, 'mpc_horizon_s', mpc.horizon_s, 'mpc: iLQR horizon, s', lo=0.004,
                       hi=5.0)
        params.declare(self, 'mpc_replan_steps', mpc.replan_steps, 'mpc: physics steps between '
                       'iLQR solves', lo=1, hi=1000)
        params.declare(self, 'mpc_iterations', mpc.iterations, 'mpc: iLQR iterations per solve',
                       lo=1, hi=100)
        params.declare(self, 'ps_samples', 64, 'predictive sampling: rollouts per replanning',
                       lo=1, hi=4096)
        params.declare(self, 'ps_horizon_s', 0.5, 'predictive sampling: horizon, s', lo=0.01,
                       hi=10.0)
        params.declare(self, 'ps_knots', 4, 'predictive sampling: spline knots', lo=1, hi=64)
        params.declare(self, 'ps_noise', 0.3, 'predictive sampling: knot noise (fraction of '
                       'the half control range)', lo=0.0, hi=10.0)
        params.declare(self, 'ps_frame_skip', 5, 'predictive sampling: physics steps per '
                       'replanning', lo=1, hi=1000)
        params.declare(self, 'kp', 100.0, 'PD stiffness, N m / rad (joint space)', lo=0.0,
                       hi=1e6)
        params.declare(self, 'kd', 5.0, 'PD damping, N m s / rad (joint space)', lo=0.0, hi=1e5)
        params.declare(self, 'real_time_factor', 1.0, 'replay speed vs wall clock (0 = as fast '
                       'as possible)', lo=0.0, hi=1000.0)
        params.declare(self, 'publish_rate_hz', 50.0, 'JointState/TrackingState rate, per second '
                       'of simulated time', lo=0.1, hi=100000.0)
        params.declare(self, 'replay_invalid', True, 'also replay plans that are not valid '
                       '(not converged): their status is logged')
        params.declare(self, 'max_duration_s', 120.0, 'longest plan replayed, s', lo=0.0,
                       hi=1e6)
        params.declare(self, 'render_dir', '', 'write PNG frames and a video of each replay under '
                       '<render_dir>/<request_id>/ (empty = off)')
        params.declare(self, 'render_fps', 30.0, 'rendered frames per simulated second', lo=0.1,
                       hi=1000.0)
        params.declare(self, 'render_width', 640, 'frame width, px', lo=16, hi=4096)
        params.declare(self, 'render_height', 480, 'frame height, px', lo=16, hi=4096)
        params.declare(self, 'frame_id', 'world', 'frame of the robot markers and parent frame '
                       'of the root transform on /tf')
        params.declare(self, 'record_bag', '', 'write every message the tracker publishes to a '
                       'rosbag2 (MCAP) bag in this folder (empty = off)', read_only=True)
        if self.get_parameter('mode').value not in MODES:
            raise ValueError(f'parameter mode must be one of {", ".join(MODES)}')
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._cond = threading.Condition()
        self._pending = None
        self._generation = 0
        self._closing = False
        self._models = {}
        self.replays = 0            # finished replays (tests, diagnostics)
        self.last_summary = None    # dict of the last finished replay
        group = ReentrantCallbackGroup()
        self._js_pub = self.create_publisher(JointState, '~/joint_states', qos.STATE)
        self._ts_pub = self.create_publisher(TrackingState, '~/tracking', qos.TRACKING)
        self._markers_pub = self.create_publisher(MarkerArray, '~/markers', qos.STATE)
        self._tf_pub = self.create_publisher(TFMessage, '/tf', qos.STATE)
        self._draw = {}             # MjModel id -> MjData for the markers (the sim's is untouched)
        self._bag = bag.recorder(self._param('record_bag'))
        if self._bag is not None:
            self.get_logger().info(f'recording what the tracker publishes to {self._bag.path}')
        self._sub = self.create_subscription(Plan, self.get_parameter('plan_topic').value,
                                             self._on_plan, qos.PLAN, callback_group=group)
        self._worker = threading.Thread(target=self._work, name='tracker-replay', daemon=True)
        self._worker.start()
        self.get_logger().info(f'tracker ready: replaying plans from '
                               f'{self.get_parameter("plan_topic").value} '
                               f'(mode {self.get_parameter("mode").value})')

    def _on_set_parameters(self, changed):
        for p in changed:
            if p.name == 'mode' and p.value not in MODES:
                return SetParametersResult(successful=False,
                                           reason=f'mode must be one of {", ".join(MODES)}')
        return SetParametersResult(successful=True)

    def _param(self, name):
        return self.get_parameter(name).value

    def _sampler_config(self):
        if self._param('mode') != 'predictive_sampling':
            return None
        from ciscvx_core.control import SamplerConfig
        return SamplerConfig(n_samples=int(self._param('ps_samples')),
                             horizon_s=float(self._param('ps_horizon_s')),
                             n_knots=int(self._param('ps_knots')),
                             noise=float(self._param('ps_noise')),
                             frame_skip=int(self._param('ps_frame_skip')))

    def _mpc_config(self):
        if self._param('mode') != 'mpc':
            return None
        from dataclasses import replace
        return replace(MPCConfig(), horizon_s=float(self._param('mpc_horizon_s')),
                       replan_steps=int(self._param('mpc_replan_steps')),
                       iterations=int(self._param('mpc_iterations')))

    def _on_plan(self, plan):
        if not plan.valid and not plan.joint_trajectory.points:
            # the planner's answer without a trajectory (a rejected goal, a solve that raised):
            # there is nothing to replay, and a replay under way goes on
            self.get_logger().info(f'plan {plan.request_id!r} carries no trajectory '
                                   f'(status {plan.status_text!r}); ignored')
            return
        with self._cond:
            self._pending = plan
            self._generation += 1
            self._cond.notify_all()

    def _work(self):
        while True:
            with self._cond:
                while self._pending is None and not self._closing:
                    self._cond.wait()
                if self._closing:
                    return
                plan, self._pending = self._pending, None
                generation = self._generation
            try:
                self._replay(plan, generation)
            except Exception as exc:   # never kill the worker
                self.get_logger().error(f'replay of {plan.request_id} failed: {exc!r}\n'
                                        f'{traceback.format_exc()}')
                self._publish_state(self._state(plan, TrackingState.STATUS_REJECTED,
                                                f'internal error: {exc!r}', done=True))

    def _superseded(self, generation):
        return self._closing or self._generation != generation

    # ---------------------------------------------------------------- replay
    def _state(self, plan, status, message, done=False):
        st = TrackingState(request_id=plan.request_id, status=status, message=message,
                           mode=str(self._param('mode')), done=done)
        st.header.stamp = self.get_clock().now().to_msg()
        st.contact_names = list(plan.contact_names)
        st.contact = [False] * len(plan.contact_names)
        return st

    def _publish(self, pub, msg, profile):
        """Publish ``msg``; with ``record_bag`` also write it to the bag."""
        pub.publish(msg)
        rec = self._bag
        if rec is not None:
            try:
                rec.write(pub.topic_name, msg, profile, self.get_clock().now().nanoseconds)
            except Exception as exc:   # a full disk must not stop the replay
                self.get_logger().warning(f'recording to {rec.path} failed: {exc!r}',
                                          throttle_duration_sec=10.0)

    def _publish_state(self, st):
        self._publish(self._ts_pub, st, qos.TRACKING)

    def _reject(self, plan, reason):
        self.get_logger().error(f'plan {plan.request_id!r} rejected: {reason}')
        self._publish_state(self._state(plan, TrackingState.STATUS_REJECTED, reason, done=True))

    def _model(self, path, core_plan):
        """The MuJoCo model of a plan: its MJCF with its terrain. Cached per MJCF, terrain and
        x range (the plan's, widened to multiples of 10 m), the 8 most recent kept."""
        terrain = core_plan.terrain
        if terrain is None or terrain.kind == 'flat':
            key = (path, None)
        else:
            lo, hi = plan_x_range(core_plan)
            key = (path, terrain, 10.0 * math.floor(lo / 10.0), 10.0 * math.ceil(hi / 10.0))
        model = self._models.pop(key, None)
        if model is None:
            model = (mujoco.MjModel.from_xml_path(path) if key[1] is None
                     else replay_model(path, terrain, key[2:]))
        self._models[key] = model          # most recent last
        while len(self._models) > 8:
            old = self._models.pop(next(iter(self._models)))
            self._draw.pop(id(old), None)
        return model

    def _replay(self, plan, generation):
        log = self.get_logger()
        if not plan.valid and not self._param('replay_invalid'):
            return self._reject(plan, f'plan is not valid (status {plan.status_text!r}) and '
                                'replay_invalid is false')
        try:
            core_plan = convert.plan_from_msg(plan)
            model = self._model(resolve_mjcf(plan.mjcf_path, plan.robot), core_plan)
            sim = ReplaySim(model, core_plan, self._param('mode'), self._param('kp'),
                            self._param('kd'), sampler=self._sampler_config(),
                            mpc=self._mpc_config())
        except (PlanError, ReplayError) as exc:
            return self._reject(plan, str(exc))
        except Exception as exc:   # MJCF that does not load, etc.
            return self._reject(plan, f'cannot replay: {exc!r}')
        if sim.duration > float(self._param('max_duration_s')):
            return self._reject(plan, f'plan lasts {sim.duration:.3g} s, more than '
                                f'max_duration_s = {self._param("max_duration_s")}')
        if not plan.valid:
            log.warning(f'replaying plan {plan.request_id!r} that is not valid '
                        f'(status {plan.status_text!r})')
        rate = float(self._param('publish_rate_hz'))
        every = max(1, int(round(1.0 / (rate * sim.dt))))
        rtf = float(self._param('real_time_factor'))
        recorder = self._recorder(plan, sim)
        log.info(f'replaying {plan.request_id!r}: {sim.duration:.3f} s, {sim.n_steps} steps '
                 f'of {sim.dt:g} s, mode {sim.mode}')
        wall0 = time.monotonic()
        self._publish_sample(plan, sim)
        if recorder is not None:
            recorder.capture(sim.data, 0)
        status, reason = TrackingState.STATUS_DONE, ''
        has_fallen = False
        while not sim.done():
            if self._superseded(generation):
                why = 'shutting down' if self._closing else 'a newer plan arrived'
                log.info(f'replay of {plan.request_id!r} stopped at t = {sim.data.time:.3f} s: '
                         f'{why}')
                if recorder is not None:
                    recorder.finish()
                return None
            diverged = sim.step()
            if diverged:
                status, reason = TrackingState.STATUS_DIVERGED, diverged
                break
            has_fallen = has_fallen or fell(sim)
            if recorder is not None:
                recorder.capture(sim.data, sim.step_index)
            if sim.step_index % every == 0 and not sim.done():
                self._publish_sample(plan, sim)
            if rtf > 0:
                ahead = wall0 + sim.data.time / rtf - time.monotonic()
                if ahead > 1e-3:
                    time.sleep(ahead)
        video = recorder.finish() if recorder is not None else ''
        summary = self._summary(plan, sim, status, reason, recorder, video, has_fallen)
        self.last_summary = summary
        st = self._sample_state(plan, sim, status, summary['text'])
        st.done = True
        self._publish_joint_state(sim)
        self._publish_robot(plan, sim)
        self._publish_state(st)
        self.replays += 1
        if status == TrackingState.STATUS_DONE:
            log.info(summary['text'])
        else:
            log.error(summary['text'])
        return None

    def _recorder(self, plan, sim):
        out = self._param('render_dir')
        if not out:
            return None
        folder = os.path.join(out, safe_name(plan.request_id, f'plan-{self.replays + 1}'))
        fps = float(self._param('render_fps'))
        every = max(1, int(round(1.0 / (fps * sim.dt))))
        return FrameRecorder(sim.model, folder, self._param('render_width'),
                             self._param('render_height'), every, 1.0 / (every * sim.dt),
                             self.get_logger().warning, plan=sim.plan)

    def _summary(self, plan, sim, status, reason, recorder, video, has_fallen=False):
        e = sim.errors()
        final = sim.final_offset()
        s = dict(request_id=plan.request_id, status=status, reason=reason,
                 sim_time=float(sim.data.time), plan_duration=sim.duration,
                 final_root_position_error=e['root_position'],
                 final_root_pitch_error=e['root_pitch'], final_joint_error_max=e['joint_max'],
                 max_root_position_error=sim.max_errors['root_position'],
                 max_root_pitch_error=sim.max_errors['root_pitch'],
                 max_joint_error=sim.max_errors['joint'], joint_error_rms=sim.joint_rms_overall(),
                 torque_cost=sim.torque_cost, planned_torque_cost=sim.planned_torque_cost(),
                 fell=bool(has_fallen), gain_time_s=sim.gain_time_s,
                 control_time_s=sim.control_time_s,
                 final_offset=final, frames_dir=recorder.out_dir if recorder and recorder.paths
                 else '', frames=len(recorder.paths) if recorder else 0, video=video)
        head = ('replay of %r %s' % (plan.request_id, 'done' if status == TrackingState.STATUS_DONE
                                     else 'DIVERGED: ' + reason))
        text = (f'{head} after {s["sim_time"]:.3f} of {sim.duration:.3f} s ({sim.mode}): root '
                f'position error max {s["max_root_position_error"]:.4f} m / final '
                f'{s["final_root_position_error"]:.4f} m, pitch max '
                f'{s["max_root_pitch_error"]:.4f} rad, joint rms {s["joint_error_rms"]:.4f} / max '
                f'{s["max_joint_error"]:.4f} rad, torque cost planned '
                f'{s["planned_torque_cost"]:.4g} / executed {s["torque_cost"]:.4g} N^2 m^2 s'
                + (f' (x{s["torque_cost"] / s["planned_torque_cost"]:.2f})'
                   if s['planned_torque_cost'] > 0 else '')
                + (', FELL' if has_fallen else '')
                + f', controller {s["control_time_s"]:.3f} s, final offset '
                + ', '.join(f'{k} {v:+.4f}' for k, v in final.items()))
        if s['frames']:
            text += f'; {s["frames"]} frames in {s["frames_dir"]}'
        if video:
            text += f', video {video}'
        s['text'] = text
        return s

    def _sample_state(self, plan, sim, status=TrackingState.STATUS_TRACKING, message=''):
        st = self._state(plan, status, message)
        e = sim.errors()
        st.sim_time = float(sim.data.time)
        st.plan_duration = sim.duration
        st.root_position_error = e['root_position']
        st.root_pitch_error = e['root_pitch']
        st.joint_position_error_rms = e['joint_rms']
        st.joint_position_error_max = e['joint_max']
        st.cumulative_torque_cost = sim.torque_cost
        st.contact = sim.contacts()
        return st

    def _publish_joint_state(self, sim):
        js = JointState()
        js.header.stamp = self.get_clock().now().to_msg()
        js.name = list(sim.joint_names)
        js.position = [float(v) for v in sim.data.qpos]
        js.velocity = [float(v) for v in sim.data.qvel]
        js.effort = [float(v) for v in sim.data.qfrc_actuator]
        self._publish(self._js_pub, js, qos.STATE)

    def _publish_robot(self, plan, sim):
        """The simulated robot's markers and root transform, from its current qpos."""
        data = self._draw.get(id(sim.model))
        if data is None:
            data = self._draw[id(sim.model)] = mujoco.MjData(sim.model)
        data.qpos[:] = sim.data.qpos
        mujoco.mj_kinematics(sim.model, data)
        stamp = self.get_clock().now().to_msg()
        frame = str(self._param('frame_id'))
        self._publish(self._markers_pub, robot_markers(sim.model, data, frame, stamp), qos.STATE)
        tf = root_transform(sim.model, data, plan.robot, frame, stamp)
        self._publish(self._tf_pub, TFMessage(transforms=[tf]), qos.STATE)

    def _publish_sample(self, plan, sim):
        self._publish_joint_state(sim)
        self._publish_robot(plan, sim)
        self._publish_state(self._sample_state(plan, sim))

    # ---------------------------------------------------------------- shutdown
    def close(self, timeout=10.0):
        """Stop the replay at its next step and join the worker. Idempotent."""
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        self._worker.join(timeout)

    def destroy_node(self):
        self.close()
        if getattr(self, '_bag', None) is not None:
            self._bag.release()
            self._bag = None
        return super().destroy_node()


def main(args=None):
    return spin_node(TrackerNode, 'tracker', lambda node: 2, args)
