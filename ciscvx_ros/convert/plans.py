"""``ciscvx_core.plan.Plan`` <-> ``ciscvx_interfaces/Plan``: :func:`plan_to_msg` of a solve,
:func:`empty_plan` of a goal that was not solved, :func:`plan_from_msg` for the replay."""
import array
import json
import math

import numpy as np
from ciscvx_core.dynamics.terrain import terrain_from_dict, terrain_to_dict
from ciscvx_core.outcome import Outcome
from ciscvx_core.plan import Plan as CorePlan
from ciscvx_interfaces.msg import ErrorCode, Plan

from .messages import duration_to_seconds, joint_trajectory, multiarray, multiarray_to_numpy
from .outcomes import codes, status_text


class PlanError(ValueError):
    """A Plan message that cannot be read as a plan (the message says why)."""


# ------------------------------------------------------------------------------------------------
# message -> core
# ------------------------------------------------------------------------------------------------
def plan_from_msg(msg):
    """The :class:`ciscvx_core.plan.Plan` of a ``Plan`` message; raises :class:`PlanError` when
    the message is inconsistent (no joint names, fewer than 2 points, ragged points, times that
    decrease, zero duration, non-finite values, ctrl of the wrong shape, contact arrays whose
    shapes disagree with the points, contacts and nodes).

    The derived fields (``qacc``, ``contact_point``, ...) and ``tau`` are None (the message does
    not carry them), and so is every array the message leaves empty; ``ctrl`` is None when the
    message has none. ``effort (M, nq)``: the points' efforts (zeros where a point has none).
    ``terrain``: from ``terrain_json``, None when that does not parse.
    """
    traj = msg.joint_trajectory
    names = [str(n) for n in traj.joint_names]
    points = traj.points
    if not names:
        raise PlanError('plan has no joint names')
    if len(points) < 2:
        raise PlanError(f'plan has {len(points)} trajectory point(s), needs at least 2')
    nj = len(names)
    for k, p in enumerate(points):
        if len(p.positions) != nj or len(p.velocities) != nj:
            raise PlanError(f'trajectory point {k} has {len(p.positions)} positions and '
                            f'{len(p.velocities)} velocities for {nj} joints')
        if len(p.effort) not in (0, nj):
            raise PlanError(f'trajectory point {k} has {len(p.effort)} efforts for {nj} joints')
    M = len(points)
    t = np.array([duration_to_seconds(p.time_from_start) for p in points])
    qpos = np.array([np.asarray(p.positions, dtype=float) for p in points])
    qvel = np.array([np.asarray(p.velocities, dtype=float) for p in points])
    effort = np.array([np.asarray(p.effort, dtype=float) if len(p.effort) else np.zeros(nj)
                       for p in points])
    if np.any(np.diff(t) < 0):
        k = int(np.flatnonzero(np.diff(t) < 0)[0])
        raise PlanError(f'trajectory times decrease at point {k + 1} '
                        f'({t[k]:.6g} s -> {t[k + 1]:.6g} s)')
    if not t[-1] > t[0]:
        raise PlanError('trajectory has zero duration')
    actuators = tuple(str(n) for n in msg.actuator_names)
    ctrl = _array(msg.ctrl, 'ctrl')
    if ctrl is not None:
        if ctrl.ndim != 2 or ctrl.shape[0] != M:
            raise PlanError(f'ctrl has shape {ctrl.shape}, expected ({M}, nu)')
        if actuators and ctrl.shape[1] != len(actuators):
            raise PlanError(f'ctrl has {ctrl.shape[1]} columns for {len(actuators)} actuators')
    for what, arr in (('time', t), ('positions', qpos), ('velocities', qvel),
                      ('efforts', effort), ('ctrl', ctrl)):
        if arr is not None and not np.all(np.isfinite(arr)):
            raise PlanError(f'plan has non-finite {what}')
    contacts = tuple(str(n) for n in msg.contact_names)
    nc = len(contacts)
    t_nodes = np.asarray(msg.t_nodes, dtype=float) if len(msg.t_nodes) else None
    N = None if t_nodes is None else len(t_nodes)
    xmax = _array(msg.xmax, 'xmax', (M, None))
    force = _array(msg.contact_force, 'contact_force', (M, nc, 2))
    sd = _array(msg.sd, 'sd', (M, nc))
    impulse = _array(msg.contact_impulse, 'contact_impulse', (N, nc, 2))
    mode = _flat(msg.contact_mode, 'contact_mode', None if N is None else N - 1, nc, np.uint8)
    impact = _flat(msg.impact, 'impact', N, nc, bool)
    return CorePlan(
        robot=str(msg.robot), mjcf_path=str(msg.mjcf_path), terrain=_terrain(msg.terrain_json),
        joint_names=tuple(names), actuator_names=actuators, contact_names=contacts,
        t_nodes=t_nodes, t=t, qpos=qpos, qvel=qvel, ctrl=ctrl, tau=None, contact_force=force,
        contact_impulse=impulse, sd=sd, xmax=xmax, contact_mode=mode, impact=impact,
        effort=effort)


def _array(msg, name, shape=None):
    """The array of a multiarray field, None when it is empty; ``shape`` (None entries: any)
    is checked."""
    if not len(msg.data):
        return None
    try:
        arr = multiarray_to_numpy(msg)
    except ValueError as exc:
        raise PlanError(f'{name}: {exc}') from None
    if shape is not None:
        if shape[0] is None:
            raise PlanError(f'plan has {name} but no t_nodes')
        if arr.ndim != len(shape) or any(s is not None and s != n
                                         for s, n in zip(shape, arr.shape)):
            want = ', '.join('·' if s is None else str(s) for s in shape)
            raise PlanError(f'{name} has shape {arr.shape}, expected ({want})')
    return arr


def _flat(values, name, rows, nc, dtype):
    """A flattened (rows, nc) field as an array, None when it is empty."""
    if not len(values):
        return None
    if rows is None:
        raise PlanError(f'plan has {name} but no t_nodes')
    if len(values) != rows * nc:
        raise PlanError(f'{name} has {len(values)} entries, expected {rows} x {nc}')
    return np.asarray(values, dtype=dtype).reshape(rows, nc)


def _terrain(text):
    if not text:
        return None
    try:
        return terrain_from_dict(json.loads(text))
    except (ValueError, TypeError, AttributeError):
        return None


# ------------------------------------------------------------------------------------------------
# core -> message
# ------------------------------------------------------------------------------------------------
def _f(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _joint_efforts(plan, model):
    if plan.effort is not None:
        return plan.effort
    from ciscvx_core.transcription.trajectory import joint_efforts
    return joint_efforts(model, plan.tau)


def plan_to_msg(result, request_id, *, stamp=None, frame_id='', preempted=False):
    """The ``Plan`` message of a ``pipeline.SolveResult``: its ``plan`` (the trajectory, the
    contact arrays, robot and terrain), its status and message, ``stats`` and ``verification``.
    ``valid`` only when it converged. ``preempted``: the solve was stopped by a newer goal, so a
    CANCELED solve reads PREEMPTED."""
    plan = result.plan
    outcome = Outcome(result.status)
    if preempted and outcome is Outcome.CANCELED:
        outcome = Outcome.PREEMPTED
    plan_status, code = codes(outcome)
    msg = Plan(request_id=request_id, status=plan_status, status_text=status_text(outcome),
               valid=bool(result.valid) and code == ErrorCode.NONE,
               message=str(result.message), robot=str(plan.robot),
               mjcf_path=str(plan.mjcf_path))
    if outcome is Outcome.PREEMPTED:
        msg.message = 'preempted by a newer goal: ' + msg.message
    msg.error_code = ErrorCode(value=code)
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    if plan.terrain is not None:
        msg.terrain_json = json.dumps(terrain_to_dict(plan.terrain))
    msg.t_nodes = array.array('d', np.asarray(plan.t_nodes, dtype=float))
    effort = _joint_efforts(plan, result.model)
    msg.joint_trajectory = joint_trajectory(plan.joint_names, np.asarray(plan.t, dtype=float),
                                            plan.qpos, plan.qvel, effort, stamp, frame_id)
    msg.actuator_names = [str(n) for n in plan.actuator_names]
    msg.ctrl = multiarray(plan.ctrl, ('t', 'actuator'))
    msg.xmax = multiarray(plan.xmax, ('t', 'coordinate'))
    msg.contact_names = [str(n) for n in plan.contact_names]
    msg.contact_force = multiarray(plan.contact_force, ('t', 'contact', 'component'))
    msg.contact_impulse = multiarray(plan.contact_impulse, ('node', 'contact', 'component'))
    msg.sd = multiarray(plan.sd, ('t', 'contact'))
    msg.contact_mode = array.array('B', np.asarray(plan.contact_mode, dtype=np.uint8).ravel())
    msg.impact = [bool(b) for b in np.asarray(plan.impact, dtype=bool).ravel()]
    s = msg.stats
    s.iterations = int(result.iterations)
    s.solve_time_s = _f(result.solve_time_s)
    s.compile_time_s = _f(result.compile_time_s)
    s.delta, s.j_px, s.j_ep = _f(result.delta), _f(result.J_px), _f(result.J_ep)
    s.cost = _f(result.cost)
    s.final_time_s = _f(result.final_time_s)
    s.nodes = int(result.settings.nodes)
    s.substeps = int(result.settings.substeps)
    s.warm_start = str(getattr(result, 'warm_start', 'naive'))
    v, ver = msg.verification, result.verification.as_dict()
    v.passed = bool(ver.get('passed', False))
    for name in ('max_shooting_defect', 'max_joint_drift', 'max_penetration',
                 'max_complementarity', 'max_friction_cone', 'goal_distance'):
        setattr(v, name, _f(ver.get(name)))
    v.report = str(ver.get('report', ''))
    return msg


def empty_plan(request_id, outcome, message, robot='', stamp=None):
    """A ``Plan`` message without trajectory for a goal that ended without a solve result
    (rejected by validation or the goal policy, canceled or preempted before its solve, the
    planner shutting down, an internal error): status and ErrorCode from ``outcome``."""
    plan_status, code = codes(outcome)
    plan = Plan(request_id=request_id, status=plan_status, status_text=status_text(outcome),
                valid=False, message=message, robot=robot)
    plan.error_code = ErrorCode(value=code)
    if stamp is not None:
        plan.header.stamp = stamp
    return plan
