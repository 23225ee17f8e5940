"""MuJoCo replay of a :class:`~ciscvx_core.plan.Plan` with one of five controllers. ROS-free.

The replay sets the plan's initial state and steps MuJoCo at the model timestep with

* ``mpc`` (the default): model-predictive tracking by receding-horizon iLQR on MuJoCo's own
  dynamics (:class:`~.ilqr.ILQRTracker`, settings :class:`~.ilqr.MPCConfig`);
* ``tvlqr``: time-varying LQR on the plan, gains computed once (:class:`~.tvlqr.TVLQRTracker`);
* ``feedforward``: ``ctrl = ū(t)``, the planned MuJoCo controls;
* ``pd``: ``ctrl = ū(t) + (kp (q̄ - q) + kd (v̄ - v)) / gear`` on the actuated joints (joint-space
  PD on the planned states, through the actuator gear);
* ``predictive_sampling``: closed-loop tracking by predictive sampling on MuJoCo rollouts
  (:class:`~.predictive_sampling.PlanTracker`), replanned every ``frame_skip`` steps;

each clipped to the actuators' ``ctrlrange``. The reference ``(q̄, v̄, ū)`` is :meth:`Plan.at
<ciscvx_core.plan.Plan.at>` at the simulated time (times relative to the plan's start). A step
reports divergence (a MuJoCo warning, a non-finite state) as a value, never as an exception.

The model must carry the plan's terrain (:func:`~.terrain.model_for_plan` builds it: a
sinusoid plan is replayed on that sinusoid); a model whose ground is not the plan's is a
:class:`ReplayError`, there is no flat-floor fallback. The wall time spent in the controller is
counted (``control_time_s``; ``gain_time_s`` the part that computes gains or solves).
"""
import math
import os
import time

import mujoco
import numpy as np

MODES = ('mpc', 'tvlqr', 'feedforward', 'pd', 'predictive_sampling')
DEFAULT_MODE = 'mpc'
_DIVERGENCE_WARNINGS = ('mjWARN_BADQACC', 'mjWARN_BADQPOS', 'mjWARN_BADQVEL', 'mjWARN_BADCTRL')


class ReplayError(ValueError):
    """A plan that cannot be replayed on the given MJCF (the message says why)."""


def resolve_mjcf(mjcf_path, robot):
    """The MJCF of a plan: ``mjcf_path`` if that file exists, else the shipped ``robot``'s.
    Raises :class:`ReplayError` when neither exists."""
    if mjcf_path and os.path.isfile(mjcf_path):
        return mjcf_path
    try:
        from ..robots import mjcf_path as shipped
        return shipped(robot or '')
    except (ValueError, KeyError) as exc:
        raise ReplayError(f'cannot find the MJCF of the plan (mjcf_path {mjcf_path!r} does not '
                          f'exist, robot {robot!r}: {exc})')


class ReplaySim:
    """MuJoCo replay of one ``plan`` (a core :class:`~ciscvx_core.plan.Plan`) on ``model``.

    Reads ``plan.joint_names`` (nq,), ``actuator_names`` (nu,) (empty: not checked),
    ``contact_names`` (nc,), ``t`` (M,), ``qpos`` (M, nq), ``qvel`` (M, nv), ``ctrl`` (M, nu) and
    ``tau`` (M, nu) (``None``: ``ctrl · gear`` of the MJCF; a ``ctrl`` of None: the actuated
    joints' ``effort`` through the gear). Raises :class:`ReplayError` when the
    plan does not match the MJCF. ``step()`` advances one timestep and returns None, or a string
    when the simulation diverged; :meth:`errors` gives the tracking errors at the current time.
    ``sampler``: :class:`~.predictive_sampling.SamplerConfig`; ``mpc``: :class:`~.ilqr.MPCConfig`;
    ``cost``: :class:`~.tvlqr.TrackingCost` of ``mpc`` and ``tvlqr`` (None: the defaults).
    """

    def __init__(self, model, plan, mode=DEFAULT_MODE, kp=100.0, kd=5.0, sampler=None, mpc=None,
                 cost=None):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        self.model, self.mode = model, mode
        self.kp, self.kd = float(kp), float(kd)
        m = model
        names = [m.joint(i).name for i in range(m.njnt)]
        if list(plan.joint_names) != names:
            raise ReplayError(f'plan joint names {list(plan.joint_names)} do not match the MJCF '
                              f'joints {names}')
        if m.nq != m.njnt or m.nv != m.njnt:
            raise ReplayError('only MJCFs with 1-dof (hinge/slide) joints can be replayed')
        act_names = [m.actuator(i).name for i in range(m.nu)]
        if plan.actuator_names and list(plan.actuator_names) != act_names:
            raise ReplayError(f'plan actuator names {list(plan.actuator_names)} do not match the '
                              f'MJCF actuators {act_names}')
        self.joint_names = names
        if np.any(m.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
            raise ReplayError('only joint actuators can be replayed')
        self.act_joint = np.array([int(m.actuator_trnid[a, 0]) for a in range(m.nu)], dtype=int)
        self.act_qadr = m.jnt_qposadr[self.act_joint]
        self.act_dadr = m.jnt_dofadr[self.act_joint]
        self.gear = np.array(m.actuator_gear[:, 0], dtype=float)
        if plan.ctrl is None:   # a plan with joint efforts only (N m): through the gear
            effort = plan.effort
            if effort is None or np.shape(effort) != (len(plan.t), m.nq):
                raise ReplayError(f'plan has no ctrl and efforts of shape {np.shape(effort)} '
                                  f'for the {m.nq} MJCF joints')
            plan = plan.replace(ctrl=np.asarray(effort, dtype=float)[:, self.act_qadr]
                                / self.gear)
        ctrl = np.asarray(plan.ctrl, dtype=float)
        if ctrl.shape != (len(plan.t), m.nu):
            raise ReplayError(f'ctrl has shape {ctrl.shape}, the MJCF needs ({len(plan.t)}, '
                              f'{m.nu})')
        if plan.tau is None:
            plan = plan.replace(tau=ctrl * self.gear)
        self.plan = plan
        self.duration = plan.duration
        self.dt = float(m.opt.timestep)
        self.n_steps = max(1, int(math.ceil(self.duration / self.dt - 1e-9)))
        limited = m.actuator_ctrllimited.astype(bool)
        self.ctrl_lo = np.where(limited, m.actuator_ctrlrange[:, 0], -np.inf)
        self.ctrl_hi = np.where(limited, m.actuator_ctrlrange[:, 1], np.inf)
        self.root = self._root_joints()
        self.contact_names = list(plan.contact_names or [])
        self.contact_bodies = [self._contact_body(n) for n in self.contact_names]
        self.world_geoms = set(np.flatnonzero(m.geom_bodyid == 0).tolist())
        self.data = mujoco.MjData(m)
        self.data.qpos[:] = plan.qpos[0]
        self.data.qvel[:] = plan.qvel[0]
        self.data.time = 0.0
        mujoco.mj_forward(m, self.data)
        self._warn0 = self._warning_counts()
        self.step_index = 0
        self.torque_cost = 0.0
        self.max_errors = dict(root_position=0.0, root_pitch=0.0, joint=0.0)
        self._sq_joint, self._n_joint = 0.0, 0
        from .terrain import check_terrain, plan_x_range
        mismatch = check_terrain(m, plan.terrain, plan_x_range(plan, 0.5))
        if mismatch:
            raise ReplayError(mismatch)
        self.ps = self._ps_u = self.tracker = None
        self.control_time_s = 0.0
        t0 = time.perf_counter()
        if mode == 'predictive_sampling':
            from .predictive_sampling import PlanTracker, SamplerConfig
            self.ps = PlanTracker(m, plan, config=sampler or SamplerConfig(frame_skip=5))
        elif mode == 'mpc':
            from .ilqr import ILQRTracker
            self.tracker = ILQRTracker(m, plan, config=mpc, cost=cost)
        elif mode == 'tvlqr':
            from .tvlqr import TVLQRTracker
            self.tracker = TVLQRTracker(m, plan, cost=cost)
        self.setup_time_s = time.perf_counter() - t0
        self._solve_time_s = 0.0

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

    # ---------------------------------------------------------------- stepping
    @property
    def gain_time_s(self):
        """Wall time spent computing gains, s: TVLQR's one Riccati pass on the plan, or all of
        MPC's iLQR solves, or predictive sampling's replannings; 0 for feed-forward and PD."""
        if self.mode == 'tvlqr':
            return self.tracker.gain_time_s
        return self._solve_time_s

    def control(self):
        """MuJoCo controls (nu,) for the current state (see the module docstring)."""
        t0 = time.perf_counter()
        u = self._control()
        spent = time.perf_counter() - t0
        self.control_time_s += spent
        if self.mode in ('mpc', 'predictive_sampling'):
            self._solve_time_s += spent
        return u

    def _control(self):
        if self.ps is not None:
            if self._ps_u is None or self.step_index % self.ps.sampler.config.frame_skip == 0:
                self._ps_u = np.asarray(self.ps.control_from_data(self.data), dtype=float)
            return np.clip(self._ps_u, self.ctrl_lo, self.ctrl_hi)
        if self.tracker is not None:
            return np.clip(self.tracker.control(self.data), self.ctrl_lo, self.ctrl_hi)
        q_ref, v_ref, u_ff, _ = self.plan.at(self.data.time)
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
        """Tracking errors at the current simulated time: root position (x, z) distance, m;
        root pitch, rad; rms and max of the actuated joints' position errors, rad."""
        q_ref = self.plan.at(self.data.time)[0]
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

    def final_offset(self):
        """``{root key: simulated - planned}`` of the root coordinates at the current time
        against the plan's last sample (x, z in m, pitch in rad)."""
        q, q_plan = self.data.qpos, self.plan.qpos[-1]
        return {k: float(q[a] - q_plan[a]) for k, a in self.root.items() if a is not None}

    def contacts(self):
        """Per plan contact: MuJoCo reports a contact between its body and a world geom."""
        m, d = self.model, self.data
        flags = [False] * len(self.contact_bodies)
        active = np.asarray(d.contact.exclude[:d.ncon]) == 0   # not a contact within the gap
        for g1, g2 in zip(np.asarray(d.contact.geom1[:d.ncon])[active].tolist(),
                          np.asarray(d.contact.geom2[:d.ncon])[active].tolist()):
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
        """Sum of tau^2 dt of the plan's own joint torques (trapezoid over its fine grid)."""
        sq = np.sum(np.asarray(self.plan.tau, dtype=float) ** 2, axis=1)
        return float(np.sum(0.5 * (sq[1:] + sq[:-1]) * np.diff(self.plan.t)))
