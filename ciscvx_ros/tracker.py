"""The ``tracker`` node: replays each plan in MuJoCo and reports how well it tracks.

It subscribes to the planner's ``~/plan`` (parameter ``plan_topic``), checks the plan against the
robot's MJCF, sets the plan's initial state and steps MuJoCo at the model timestep with
``ctrl = planned ctrl (feed-forward) [+ joint-space PD on the planned states, through the gear,
clipped to ctrlrange]``. Outputs: ``~/joint_states`` (sensor_msgs/JointState) and ``~/tracking``
(TrackingState) at ``publish_rate_hz`` of simulated time; the last TrackingState has ``done``
set (STATUS_DONE, or STATUS_DIVERGED / STATUS_REJECTED with the reason).

The replay runs on one worker thread, one plan at a time; a newer plan replaces the running one.
:class:`ReplaySim` is the ROS-free part (tests and the demo use it directly too).
"""
import os

# Headless rendering: MuJoCo picks its GL backend when it is first imported in the process.
os.environ.setdefault('MUJOCO_GL', 'egl')

import math  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from ciscvx_interfaces.msg import Plan, TrackingState  # noqa: E402
from rcl_interfaces.msg import SetParametersResult  # noqa: E402
from rclpy.callback_groups import ReentrantCallbackGroup  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from . import convert, params, qos  # noqa: E402
from .convert import PlanError  # noqa: E402
from .spin import spin_node  # noqa: E402

MODES = ('feedforward', 'pd', 'predictive_sampling')
_DIVERGENCE_WARNINGS = ('mjWARN_BADQACC', 'mjWARN_BADQPOS', 'mjWARN_BADQVEL', 'mjWARN_BADCTRL')


def resolve_mjcf(plan_arrays):
    """The MJCF of a plan: its ``mjcf_path`` if that file exists, else the shipped robot's."""
    path = plan_arrays.get('mjcf_path') or ''
    if path and os.path.isfile(path):
        return path
    robot = plan_arrays.get('robot') or ''
    try:
        from ciscvx_core.robots import mjcf_path
        return mjcf_path(robot)
    except (ValueError, KeyError) as exc:
        raise PlanError(f'cannot find the MJCF of the plan (mjcf_path {path!r} does not exist, '
                        f'robot {robot!r}: {exc})')


class ReplaySim:
    """MuJoCo replay of one plan (``convert.plan_to_arrays`` output) on ``model``.

    ``step()`` advances one timestep and returns None, or a string when the simulation diverged;
    :meth:`errors` gives the tracking errors at the current time.
    """

    def __init__(self, model, plan, mode='pd', kp=100.0, kd=5.0, sampler=None):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        self.model, self.plan, self.mode = model, plan, mode
        self.kp, self.kd = float(kp), float(kd)
        m = model
        names = [m.joint(i).name for i in range(m.njnt)]
        if list(plan['joint_names']) != names:
            raise PlanError(f'plan joint names {list(plan["joint_names"])} do not match the MJCF '
                            f'joints {names}')
        if m.nq != m.njnt or m.nv != m.njnt:
            raise PlanError('only MJCFs with 1-dof (hinge/slide) joints can be replayed')
        act_names = [m.actuator(i).name for i in range(m.nu)]
        if plan['actuator_names'] and list(plan['actuator_names']) != act_names:
            raise PlanError(f'plan actuator names {plan["actuator_names"]} do not match the MJCF '
                            f'actuators {act_names}')
        self.joint_names = names
        self.act_joint = np.array([int(m.actuator_trnid[a, 0]) for a in range(m.nu)], dtype=int)
        if np.any(m.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
            raise PlanError('only joint actuators can be replayed')
        self.act_qadr = m.jnt_qposadr[self.act_joint]
        self.act_dadr = m.jnt_dofadr[self.act_joint]
        self.gear = np.array(m.actuator_gear[:, 0], dtype=float)
        self.t = np.asarray(plan['t'], dtype=float)
        self.qpos = np.asarray(plan['qpos'], dtype=float)
        self.qvel = np.asarray(plan['qvel'], dtype=float)
        ctrl = plan.get('ctrl')
        if ctrl is None:   # efforts (N m) through the gear
            ctrl = plan['effort'][:, self.act_qadr] / self.gear
        if ctrl.shape != (len(self.t), m.nu):
            raise PlanError(f'ctrl has shape {ctrl.shape}, the MJCF needs ({len(self.t)}, {m.nu})')
        self.ctrl = np.asarray(ctrl, dtype=float)
        self.duration = float(self.t[-1] - self.t[0])
        self.dt = float(m.opt.timestep)
        self.n_steps = max(1, int(math.ceil(self.duration / self.dt - 1e-9)))
        self.ctrl_lo = np.where(m.actuator_ctrllimited.astype(bool), m.actuator_ctrlrange[:, 0],
                                -np.inf)
        self.ctrl_hi = np.where(m.actuator_ctrllimited.astype(bool), m.actuator_ctrlrange[:, 1],
                                np.inf)
        self.root = self._root_joints()
        self.contact_names = list(plan.get('contact_names') or [])
        self.contact_bodies = [self._contact_body(n) for n in self.contact_names]
        self.world_geoms = set(np.flatnonzero(m.geom_bodyid == 0).tolist())
        self.data = mujoco.MjData(m)
        self.data.qpos[:] = self.qpos[0]
        self.data.qvel[:] = self.qvel[0]
        self.data.time = 0.0
        mujoco.mj_forward(m, self.data)
        self._warn0 = self._warning_counts()
        self.step_index = 0
        self.torque_cost = 0.0
        self.max_errors = dict(root_position=0.0, root_pitch=0.0, joint=0.0)
        self._sq_joint, self._n_joint = 0.0, 0
        self.ps = self._ps_u = None
        if mode == 'predictive_sampling':
            # closed-loop tracking by predictive sampling on MuJoCo rollouts (ROS-free policy in
            # ciscvx_core.experiments); replans every `frame_skip` physics steps
            from ciscvx_core.experiments.predictive_sampling import PlanTracker, SamplerConfig
            ref = dict(t=self.t, qpos=self.qpos, qvel=self.qvel, ctrl=self.ctrl,
                       tau=self.ctrl * self.gear)
            self.ps = PlanTracker(m, ref, config=sampler or SamplerConfig(frame_skip=5))

    # ---------------------------------------------------------------- set-up helpers
    def _root_joints(self):
        """qpos addresses of the root's x slide, z slide and pitch hinge (None when absent)."""
        m = self.model
        root = dict(x=None, z=None, pitch=None)
        for j in range(m.njnt):
            b = m.jnt_bodyid[j]
            if m.body_parentid[b] != 0:
                continue
            axis = np.abs(m.jnt_axis[j])
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
                key = 'x' if axis[0] > 0.9 else 'z' if axis[2] > 0.9 else None
            elif m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and axis[1] > 0.9:
                key = 'pitch'
            else:
                key = None
            if key and root[key] is None:
                root[key] = int(m.jnt_qposadr[j])
        return root

    def _contact_body(self, name):
        m = self.model
        for kind, attr in ((mujoco.mjtObj.mjOBJ_SITE, 'site_bodyid'),
                           (mujoco.mjtObj.mjOBJ_GEOM, 'geom_bodyid')):
            i = mujoco.mj_name2id(m, kind, name)
            if i >= 0:
                return int(getattr(m, attr)[i])
        return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name))

    def _warning_counts(self):
        return {w: int(self.data.warning[getattr(mujoco.mjtWarning, w)].number)
                for w in _DIVERGENCE_WARNINGS}

    # ---------------------------------------------------------------- reference
    def reference(self, t):
        """Planned (qpos, qvel, ctrl) at time ``t``, linear in time; at a repeated time (an
        impact: pre-, then post-impact sample) the later sample holds from that time on."""
        t = float(t) + self.t[0]
        if t <= self.t[0]:
            i = int(np.searchsorted(self.t, self.t[0], side='right')) - 1
            return self.qpos[i], self.qvel[i], self.ctrl[i]
        if t >= self.t[-1]:
            return self.qpos[-1], self.qvel[-1], self.ctrl[-1]
        i = int(np.searchsorted(self.t, t, side='right'))   # t[i-1] <= t < t[i]
        a = (t - self.t[i - 1]) / (self.t[i] - self.t[i - 1])
        lerp = (lambda x: (1.0 - a) * x[i - 1] + a * x[i])
        return lerp(self.qpos), lerp(self.qvel), lerp(self.ctrl)

    # ---------------------------------------------------------------- stepping
    def control(self):
        if self.ps is not None:
            if self._ps_u is None or self.step_index % self.ps.sampler.config.frame_skip == 0:
                self._ps_u = np.asarray(self.ps.control_from_data(self.data), dtype=float)
            return np.clip(self._ps_u, self.ctrl_lo, self.ctrl_hi)
        q_ref, v_ref, u_ff = self.reference(self.data.time)
        u = np.array(u_ff, dtype=float)
        if self.mode == 'pd':
            d = self.data
            tau = (self.kp * (q_ref[self.act_qadr] - d.qpos[self.act_qadr])
                   + self.kd * (v_ref[self.act_dadr] - d.qvel[self.act_dadr]))
            u = u + tau / self.gear
        return np.clip(u, self.ctrl_lo, self.ctrl_hi)

    def done(self):
        return self.step_index >= self.n_steps

    def step(self):
        """One MuJoCo step; returns None, or the reason the simulation diverged."""
        m, d = self.model, self.data
        d.ctrl[:] = self.control()
        mujoco.mj_step(m, d)
        self.step_index += 1
        warn = self._warning_counts()
        fired = [w for w in _DIVERGENCE_WARNINGS if warn[w] > self._warn0[w]]
        if fired:
            return f'MuJoCo warning {", ".join(fired)} at t = {d.time:.4f} s'
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
                and np.all(np.isfinite(d.qacc))):
            return f'non-finite state at t = {d.time:.4f} s'
        tau = self.gear * d.actuator_force
        self.torque_cost += float(np.sum(tau ** 2)) * self.dt
        e = self.errors()
        self.max_errors['root_position'] = max(self.max_errors['root_position'],
                                               e['root_position'])
        self.max_errors['root_pitch'] = max(self.max_errors['root_pitch'], e['root_pitch'])
        self.max_errors['joint'] = max(self.max_errors['joint'], e['joint_max'])
        self._sq_joint += e['joint_rms'] ** 2
        self._n_joint += 1
        return None

    def errors(self):
        """Tracking errors at the current simulated time."""
        q_ref, _, _ = self.reference(self.data.time)
        q = self.data.qpos
        r = self.root
        dx = (q[r['x']] - q_ref[r['x']]) if r['x'] is not None else 0.0
        dz = (q[r['z']] - q_ref[r['z']]) if r['z'] is not None else 0.0
        pitch = abs(q[r['pitch']] - q_ref[r['pitch']]) if r['pitch'] is not None else 0.0
        ej = np.abs(q[self.act_qadr] - q_ref[self.act_qadr]) if len(self.act_qadr) else \
            np.zeros(1)
        return dict(root_position=float(math.hypot(dx, dz)), root_pitch=float(pitch),
                    joint_rms=float(np.sqrt(np.mean(ej ** 2))), joint_max=float(np.max(ej)))

    def joint_rms_overall(self):
        return math.sqrt(self._sq_joint / self._n_joint) if self._n_joint else 0.0

    def contacts(self):
        """Per plan contact: MuJoCo reports a contact between its body and a world geom."""
        m, d = self.model, self.data
        flags = [False] * len(self.contact_bodies)
        for g1, g2 in zip(np.asarray(d.contact.geom1[:d.ncon]).tolist(),
                          np.asarray(d.contact.geom2[:d.ncon]).tolist()):
            if g1 in self.world_geoms:
                other = g2
            elif g2 in self.world_geoms:
                other = g1
            else:
                continue
            body = int(m.geom_bodyid[other])
            for k, b in enumerate(self.contact_bodies):
                if b == body:
                    flags[k] = True
        return flags

    def planned_torque_cost(self):
        """Sum of tau^2 dt of the plan's own efforts (trapezoid over its fine grid)."""
        tau = self.ctrl * self.gear
        sq = np.sum(tau ** 2, axis=1)
        return float(np.sum(0.5 * (sq[1:] + sq[:-1]) * np.diff(self.t)))


class FrameRecorder:
    """PNG frames (and a GIF/MP4) of a replay, with a headless MuJoCo renderer. Every failure
    is reported through ``warn`` and switches recording off; it never raises."""

    def __init__(self, model, out_dir, width, height, every, fps, warn):
        self.out_dir, self.every, self.fps, self.warn = out_dir, max(1, int(every)), fps, warn
        self.frames, self.paths = [], []
        self.video = ''
        self.renderer = None
        try:
            os.makedirs(out_dir, exist_ok=True)
            self.renderer = mujoco.Renderer(model, height=int(height), width=int(width))
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = 1 if model.nbody > 1 else 0
            cam.distance, cam.azimuth, cam.elevation = 3.0, 90.0, -10.0
            self.camera = cam
        except Exception as exc:
            self._fail(f'rendering disabled: {exc!r} (set MUJOCO_GL=egl before mujoco is '
                       'imported and install libegl1/libgl1-mesa-dri)')

    def _fail(self, message):
        self.warn(message)
        self.close()
        self.renderer = None

    def capture(self, data, step_index):
        if self.renderer is None or step_index % self.every:
            return
        try:
            import imageio.v2 as iio
            self.renderer.update_scene(data, camera=self.camera)
            img = self.renderer.render()
            path = os.path.join(self.out_dir, f'frame_{len(self.paths):05d}.png')
            iio.imwrite(path, img)
            self.paths.append(path)
            self.frames.append(img)
        except Exception as exc:
            self._fail(f'rendering stopped: {exc!r}')

    def finish(self):
        """Write the video (MP4 if an ffmpeg backend exists, else GIF); returns its path."""
        self.close()
        if not self.frames:
            return ''
        try:
            import imageio.v2 as iio
        except ImportError as exc:
            self.warn(f'no video written: {exc!r}')
            return ''
        for name, kwargs in (('replay.mp4', dict(fps=self.fps)),
                             ('replay.gif', dict(duration=1000.0 / self.fps, loop=0))):
            path = os.path.join(self.out_dir, name)
            try:
                iio.mimwrite(path, self.frames, **kwargs)
                self.video = path
                break
            except Exception:
                if os.path.exists(path):
                    os.remove(path)
        if not self.video:
            self.warn('no video backend could write the replay; PNG frames only')
        self.frames = []
        return self.video

    def close(self):
        if self.renderer is not None:
            try:
                self.renderer.close()
            except Exception:
                pass
            self.renderer = None


class TrackerNode(Node):
    """rclpy node ``tracker`` (see the module docstring)."""

    def __init__(self, node_name='tracker', **kwargs):
        super().__init__(node_name, **kwargs)
        params.declare(self, 'plan_topic', '/planner/plan', 'Plan topic to replay',
                       read_only=True)
        params.declare(self, 'mode', 'pd', 'feed-forward planned ctrl only, with joint-space '
                       'PD on the planned states, or predictive-sampling tracking of the plan '
                       '(MuJoCo rollouts)', choices=MODES)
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
        params.declare(self, 'render_width', 320, 'frame width, px', lo=16, hi=4096)
        params.declare(self, 'render_height', 240, 'frame height, px', lo=16, hi=4096)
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
        from ciscvx_core.experiments.predictive_sampling import SamplerConfig
        return SamplerConfig(n_samples=int(self._param('ps_samples')),
                             horizon_s=float(self._param('ps_horizon_s')),
                             n_knots=int(self._param('ps_knots')),
                             noise=float(self._param('ps_noise')),
                             frame_skip=int(self._param('ps_frame_skip')))

    def _on_plan(self, plan):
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

    def _publish_state(self, st):
        self._ts_pub.publish(st)

    def _reject(self, plan, reason):
        self.get_logger().error(f'plan {plan.request_id!r} rejected: {reason}')
        self._publish_state(self._state(plan, TrackingState.STATUS_REJECTED, reason, done=True))

    def _model(self, path):
        if path not in self._models:
            self._models[path] = mujoco.MjModel.from_xml_path(path)
        return self._models[path]

    def _replay(self, plan, generation):
        log = self.get_logger()
        if not plan.valid and not self._param('replay_invalid'):
            return self._reject(plan, f'plan is not valid (status {plan.status_text!r}) and '
                                'replay_invalid is false')
        try:
            arrays = convert.plan_to_arrays(plan)
            path = resolve_mjcf(arrays)
            model = self._model(path)
            sim = ReplaySim(model, arrays, self._param('mode'), self._param('kp'),
                            self._param('kd'), sampler=self._sampler_config())
        except PlanError as exc:
            return self._reject(plan, str(exc))
        except Exception as exc:   # MJCF that does not load, etc.
            return self._reject(plan, f'cannot replay: {exc!r}')
        if sim.duration > float(self._param('max_duration_s')):
            return self._reject(plan, f'plan lasts {sim.duration:.3g} s, more than '
                                f'max_duration_s = {self._param("max_duration_s")}')
        terrain = arrays.get('terrain') or {}
        if terrain.get('kind', 'flat') != 'flat':
            log.warning(f'plan {plan.request_id!r} is for terrain {terrain}: the MJCF floor is '
                        'flat, so the replay does not model it')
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
            if recorder is not None:
                recorder.capture(sim.data, sim.step_index)
            if sim.step_index % every == 0 and not sim.done():
                self._publish_sample(plan, sim)
            if rtf > 0:
                ahead = wall0 + sim.data.time / rtf - time.monotonic()
                if ahead > 1e-3:
                    time.sleep(ahead)
        video = recorder.finish() if recorder is not None else ''
        summary = self._summary(plan, sim, status, reason, recorder, video)
        self.last_summary = summary
        st = self._sample_state(plan, sim, status, summary['text'])
        st.done = True
        self._publish_joint_state(sim)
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
        safe = ''.join(c if c.isalnum() or c in '-_.' else '_' for c in plan.request_id) \
            or f'plan-{self.replays + 1}'
        fps = float(self._param('render_fps'))
        every = max(1, int(round(1.0 / (fps * sim.dt))))
        return FrameRecorder(sim.model, os.path.join(out, safe), self._param('render_width'),
                             self._param('render_height'), every, 1.0 / (every * sim.dt),
                             self.get_logger().warning)

    def _summary(self, plan, sim, status, reason, recorder, video):
        e = sim.errors()
        q, q_plan = sim.data.qpos, sim.qpos[-1]
        r = sim.root
        final = {k: float(q[a] - q_plan[a]) for k, a in r.items() if a is not None}
        s = dict(request_id=plan.request_id, status=status, reason=reason,
                 sim_time=float(sim.data.time), plan_duration=sim.duration,
                 final_root_position_error=e['root_position'],
                 final_root_pitch_error=e['root_pitch'], final_joint_error_max=e['joint_max'],
                 max_root_position_error=sim.max_errors['root_position'],
                 max_root_pitch_error=sim.max_errors['root_pitch'],
                 max_joint_error=sim.max_errors['joint'], joint_error_rms=sim.joint_rms_overall(),
                 torque_cost=sim.torque_cost, planned_torque_cost=sim.planned_torque_cost(),
                 final_offset=final, frames_dir=recorder.out_dir if recorder and recorder.paths
                 else '', frames=len(recorder.paths) if recorder else 0, video=video)
        head = ('replay of %r %s' % (plan.request_id, 'done' if status == TrackingState.STATUS_DONE
                                     else 'DIVERGED: ' + reason))
        text = (f'{head} after {s["sim_time"]:.3f} of {sim.duration:.3f} s ({sim.mode}): root '
                f'position error max {s["max_root_position_error"]:.4f} m / final '
                f'{s["final_root_position_error"]:.4f} m, pitch max '
                f'{s["max_root_pitch_error"]:.4f} rad, joint rms {s["joint_error_rms"]:.4f} / max '
                f'{s["max_joint_error"]:.4f} rad, torque cost {s["torque_cost"]:.4g} (planned '
                f'{s["planned_torque_cost"]:.4g}) N^2 m^2 s, final offset '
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
        self._js_pub.publish(js)

    def _publish_sample(self, plan, sim):
        self._publish_joint_state(sim)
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
        return super().destroy_node()


def main(args=None):
    return spin_node(TrackerNode, 'tracker', lambda node: 2, args)


if __name__ == '__main__':
    sys.exit(main())
