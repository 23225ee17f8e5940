"""Conversions between ciscvx_core values and ciscvx_interfaces messages, in one place.

* status / error mapping: task-validation codes (``TaskError.code``) and solve statuses
  (``SolveResult.status``) to ``ErrorCode`` and ``Plan.STATUS_*`` (:func:`task_error_code`,
  :func:`outcome`);
* ``GoalState`` <-> the task mapping of ``ciscvx_core.io.tasks`` (:func:`goal_to_task_dict`,
  :func:`goal_from_task_dict`);
* ``SolveResult`` -> ``Plan`` (:func:`result_to_plan`) and ``Plan`` -> NumPy arrays for the
  tracker (:func:`plan_to_arrays`).

Nothing here touches a node: every function is pure and unit-tested without a ROS graph.
"""
import array
import json
import math

import numpy as np
from builtin_interfaces.msg import Duration
from ciscvx_interfaces.msg import ErrorCode, GoalState, Plan, Terrain
from diagnostic_msgs.msg import KeyValue
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

# ------------------------------------------------------------------------------------------------
# codes
# ------------------------------------------------------------------------------------------------
#: ``ciscvx_core.transcription.task.TaskError.code`` -> ``ErrorCode`` value.
TASK_ERROR_CODES = {
    'unknown_robot': ErrorCode.UNKNOWN_ROBOT,
    'unknown_terrain': ErrorCode.UNKNOWN_TERRAIN,
    'invalid_state': ErrorCode.INVALID_STATE,
    'goal_outside_limits': ErrorCode.GOAL_OUTSIDE_LIMITS,
    'invalid_horizon': ErrorCode.INVALID_HORIZON,
    'invalid_solver_override': ErrorCode.INVALID_SOLVER_OVERRIDE,
    'invalid_task': ErrorCode.UNKNOWN,        # malformed task mapping (no closer ErrorCode)
}

#: ``SolveResult.status`` -> (``Plan.STATUS_*``, ``ErrorCode``).
SOLVE_OUTCOMES = {
    'converged': (Plan.STATUS_CONVERGED, ErrorCode.NONE),
    'max_iterations': (Plan.STATUS_MAX_ITERATIONS, ErrorCode.NOT_CONVERGED),
    'subproblem_failed': (Plan.STATUS_SUBPROBLEM_FAILED, ErrorCode.SUBPROBLEM_FAILED),
    'time_limit': (Plan.STATUS_TIME_LIMIT, ErrorCode.TIMEOUT),
    'canceled': (Plan.STATUS_CANCELED, ErrorCode.CANCELED),
    'numerical_error': (Plan.STATUS_NUMERICAL_ERROR, ErrorCode.NUMERICAL_ERROR),
    'verification_failed': (Plan.STATUS_VERIFICATION_FAILED, ErrorCode.VERIFICATION_FAILED),
}

#: ``Plan.STATUS_*`` value -> its text (``Plan.status_text``).
PLAN_STATUS_TEXT = {
    Plan.STATUS_CONVERGED: 'converged', Plan.STATUS_MAX_ITERATIONS: 'max_iterations',
    Plan.STATUS_SUBPROBLEM_FAILED: 'subproblem_failed', Plan.STATUS_TIME_LIMIT: 'time_limit',
    Plan.STATUS_CANCELED: 'canceled', Plan.STATUS_NUMERICAL_ERROR: 'numerical_error',
    Plan.STATUS_VERIFICATION_FAILED: 'verification_failed',
    Plan.STATUS_INVALID_GOAL: 'invalid_goal',
}

ERROR_NAMES = {getattr(ErrorCode, n): n for n in dir(ErrorCode)
               if n.isupper() and isinstance(getattr(ErrorCode, n), int)}


MESSAGE_LIMIT = 500


def short(text, limit=MESSAGE_LIMIT):
    """``text`` cut to ``limit`` characters: an error message stays readable (and a log line
    short) whatever a client sent, e.g. a robot name of a megabyte."""
    text = str(text)
    return text if len(text) <= limit else text[:limit - 3] + '...'


def error_name(code):
    """``'UNKNOWN_ROBOT'`` for ``ErrorCode.UNKNOWN_ROBOT`` (an int or an ErrorCode message)."""
    value = code.value if isinstance(code, ErrorCode) else int(code)
    return ERROR_NAMES.get(value, f'ERROR_{value}')


def task_error_code(code):
    """``ErrorCode`` value of a ``TaskError.code`` (unknown codes: ``UNKNOWN``)."""
    return TASK_ERROR_CODES.get(code, ErrorCode.UNKNOWN)


def outcome(status, preempted=False):
    """(``Plan.STATUS_*``, ``ErrorCode``) of a solve status; a cancel caused by a newer goal
    (goal policy ``preempt``) is ``PREEMPTED``. Unknown statuses: (NUMERICAL_ERROR, UNKNOWN)."""
    plan_status, code = SOLVE_OUTCOMES.get(str(status),
                                           (Plan.STATUS_NUMERICAL_ERROR, ErrorCode.UNKNOWN))
    if code == ErrorCode.CANCELED and preempted:
        code = ErrorCode.PREEMPTED
    return plan_status, code


# ------------------------------------------------------------------------------------------------
# goals
# ------------------------------------------------------------------------------------------------
class OverrideError(ValueError):
    """A malformed ``solver_overrides`` list (empty or duplicate keys)."""


def overrides_dict(key_values):
    """``{key: value text}`` of ``diagnostic_msgs/KeyValue[]``; the values stay text, which the
    core parses by each setting's type (``ciscvx_core.config.parse_value``). Empty or repeated
    keys raise :class:`OverrideError`."""
    out = {}
    for kv in key_values:
        key = kv.key.strip()
        if not key:
            raise OverrideError('solver override with an empty key')
        if key in out:
            raise OverrideError(f'solver override {key!r} given more than once')
        out[key] = kv.value
    return out


def _floats_or_none(values):
    values = [float(v) for v in values]
    return values if values else None


def terrain_dict(terrain):
    """The core's terrain mapping of a ``Terrain`` message; an empty type means flat."""
    kind = (terrain.type or Terrain.FLAT).strip().lower()
    if kind == Terrain.FLAT:
        return {'kind': 'flat'}
    return {'kind': kind, 'amplitude': float(terrain.amplitude),
            'wavelength': float(terrain.wavelength)}


def goal_to_task_dict(goal):
    """The task mapping (``ciscvx_core.io.tasks.task_from_dict``) of a ``GoalState``.

    Empty ``initial_qvel`` means zeros, empty ``goal_qpos``/``goal_qvel`` all free, NaN entries
    free coordinates. Raises :class:`OverrideError` for malformed overrides.
    """
    goal_q = _floats_or_none(goal.goal_qpos)
    goal_v = _floats_or_none(goal.goal_qvel)
    return {
        'robot': goal.robot.strip(),
        'terrain': terrain_dict(goal.terrain),
        'initial': {'qpos': [float(v) for v in goal.initial_qpos],
                    'qvel': _floats_or_none(goal.initial_qvel)},
        'goal': {'qpos': goal_q, 'qvel': goal_v},
        'horizon': {'min': float(goal.min_final_time), 'max': float(goal.max_final_time)},
        'solver': overrides_dict(goal.solver_overrides),
    }


def _mapping(d, key):
    value = d.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f'task {key} must be a mapping, got {short(repr(value), 60)}')
    return value


def goal_from_task_dict(d, request_id=''):
    """A ``GoalState`` from a task mapping (the YAML task-file format): ``None`` goal entries
    become NaN (free), solver settings become string overrides. A mapping that cannot be
    written as a GoalState raises ValueError (validate it with ``task_from_dict`` first)."""
    if not isinstance(d, dict):
        raise ValueError('a task must be a mapping')
    goal = GoalState(request_id=request_id, robot=str(d.get('robot', '')))
    terrain = _mapping(d, 'terrain')
    initial, target = _mapping(d, 'initial'), _mapping(d, 'goal')
    horizon, solver = _mapping(d, 'horizon'), _mapping(d, 'solver')

    def num(value, what):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'task {what} must be a number, got {short(repr(value), 60)}')
        try:
            return float(value)
        except OverflowError:
            raise ValueError(f'task {what} is too large for a float') from None

    def vec(values, what='vector'):
        if values is None:
            return []
        if not isinstance(values, (list, tuple)):
            raise ValueError(f'task {what} must be a list, got {short(repr(values), 60)}')
        return [math.nan if v is None else num(v, what) for v in values]

    goal.terrain.type = str(terrain.get('type', terrain.get('kind', Terrain.FLAT)))
    goal.terrain.amplitude = num(terrain.get('amplitude', 0.0), 'terrain amplitude')
    goal.terrain.wavelength = num(terrain.get('wavelength', 1.0), 'terrain wavelength')

    goal.initial_qpos = vec(initial.get('qpos'), 'initial qpos')
    goal.initial_qvel = vec(initial.get('qvel'), 'initial qvel')
    goal.goal_qpos = vec(target.get('qpos'), 'goal qpos')
    goal.goal_qvel = vec(target.get('qvel'), 'goal qvel')
    goal.min_final_time = num(horizon.get('min', 0.0), 'horizon min')
    goal.max_final_time = num(horizon.get('max', 0.0), 'horizon max')
    goal.solver_overrides = [KeyValue(key=str(k), value=_yaml_scalar(v))
                             for k, v in solver.items()]
    return goal


def _yaml_scalar(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return repr(value) if isinstance(value, float) else str(value)


# ------------------------------------------------------------------------------------------------
# arrays
# ------------------------------------------------------------------------------------------------
def seconds_to_duration(t):
    ns = int(round(float(t) * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def duration_to_seconds(d):
    return d.sec + d.nanosec * 1e-9


def multiarray(values, labels):
    """A ``Float64MultiArray`` of ``values`` (row-major) with one labelled dim per axis."""
    arr = np.ascontiguousarray(values, dtype=float)
    if arr.ndim != len(labels):
        raise ValueError(f'array of shape {arr.shape} for labels {labels}')
    msg = Float64MultiArray()
    stride = int(arr.size)
    dims = []
    for label, size in zip(labels, arr.shape):
        dims.append(MultiArrayDimension(label=label, size=int(size), stride=stride))
        stride = stride // int(size) if size else 0
    msg.layout.dim = dims
    msg.layout.data_offset = 0
    msg.data = array.array('d', arr.ravel())
    return msg


def multiarray_to_numpy(msg):
    """The array of a ``Float64MultiArray`` written by :func:`multiarray` (shape from its dims).
    Raises ValueError when the dims do not match the data."""
    data = np.asarray(msg.data, dtype=float)[msg.layout.data_offset:]
    shape = tuple(int(d.size) for d in msg.layout.dim)
    if not shape:
        return data
    if int(np.prod(shape)) != data.size:
        raise ValueError(f'multiarray layout {shape} does not match its {data.size} values')
    return data.reshape(shape)


def joint_efforts(model, tau):
    """(M, n_joints) joint efforts in MuJoCo joint order from actuator torques ``tau (M, nu)``:
    each actuated joint gets its actuator's torque (N m), unactuated joints 0."""
    tau = np.asarray(tau, dtype=float).reshape(len(tau), -1)
    names = list(model.joint_names)
    effort = np.zeros((tau.shape[0], len(names)))
    for a, hinge in enumerate(np.asarray(model.actuator_joint, dtype=int)):
        effort[:, names.index(model.joint_names_hinge[hinge])] += tau[:, a]
    return effort


def joint_trajectory(joint_names, t, qpos, qvel, effort, stamp=None, frame_id=''):
    traj = JointTrajectory()
    if stamp is not None:
        traj.header.stamp = stamp
    traj.header.frame_id = frame_id
    traj.joint_names = [str(n) for n in joint_names]
    points = []
    for k in range(len(t)):
        points.append(JointTrajectoryPoint(
            positions=array.array('d', qpos[k]), velocities=array.array('d', qvel[k]),
            effort=array.array('d', effort[k]), time_from_start=seconds_to_duration(t[k])))
    traj.points = points
    return traj


# ------------------------------------------------------------------------------------------------
# plans
# ------------------------------------------------------------------------------------------------
def empty_plan(request_id, plan_status, code, message, robot='', stamp=None):
    """A Plan without trajectory (a goal rejected before or canceled before its solve)."""
    plan = Plan(request_id=request_id, status=plan_status,
                status_text=PLAN_STATUS_TEXT.get(plan_status, ''), valid=False,
                message=message, robot=robot)
    plan.error_code = ErrorCode(value=code)
    if stamp is not None:
        plan.header.stamp = stamp
    return plan


def _f(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def result_to_plan(result, request_id, *, stamp=None, frame_id='', preempted=False,
                   arrays=None):
    """The ``Plan`` of a ``SolveResult`` (all data; ``valid`` only when converged).

    ``arrays``: ``ciscvx_core.io.outputs.solution_arrays(result)`` if already computed.
    """
    if arrays is None:
        from ciscvx_core.io.outputs import solution_arrays
        arrays = solution_arrays(result)
    plan_status, code = outcome(result.status, preempted)
    model = result.model
    plan = Plan(request_id=request_id, status=plan_status, status_text=str(result.status),
                valid=bool(result.valid) and code == ErrorCode.NONE, message=str(result.message),
                robot=str(model.name), mjcf_path=str(model.mjcf_path))
    if preempted and result.status == 'canceled':
        plan.message = 'preempted by a newer goal: ' + plan.message
    plan.error_code = ErrorCode(value=code)
    if stamp is not None:
        plan.header.stamp = stamp
    plan.header.frame_id = frame_id
    plan.terrain_json = str(arrays['terrain'])
    plan.t_nodes = array.array('d', np.asarray(arrays['t_nodes'], dtype=float))
    t = np.asarray(arrays['t'], dtype=float)
    effort = joint_efforts(model, arrays['tau'])
    plan.joint_trajectory = joint_trajectory(arrays['joint_names'], t, arrays['qpos'],
                                             arrays['qvel'], effort, stamp, frame_id)
    plan.actuator_names = [str(n) for n in arrays['actuator_names']]
    plan.ctrl = multiarray(arrays['ctrl'], ('t', 'actuator'))
    plan.xmax = multiarray(arrays['xmax'], ('t', 'coordinate'))
    plan.contact_names = [str(n) for n in arrays['contact_names']]
    plan.contact_force = multiarray(arrays['contact_force'], ('t', 'contact', 'component'))
    plan.contact_impulse = multiarray(arrays['contact_impulse'], ('node', 'contact', 'component'))
    plan.sd = multiarray(arrays['sd'], ('t', 'contact'))
    plan.contact_mode = array.array('B', np.asarray(arrays['contact_mode'], dtype=np.uint8)
                                    .ravel())
    plan.impact = [bool(b) for b in np.asarray(arrays['impact'], dtype=bool).ravel()]
    s = plan.stats
    s.iterations = int(result.iterations)
    s.solve_time_s = _f(result.solve_time_s)
    s.compile_time_s = _f(result.compile_time_s)
    s.delta, s.j_px, s.j_ep = _f(result.delta), _f(result.J_px), _f(result.J_ep)
    s.cost = _f(result.cost)
    s.final_time_s = _f(result.final_time_s)
    s.nodes = int(result.settings.nodes)
    s.substeps = int(result.settings.substeps)
    v, ver = plan.verification, result.verification.as_dict()
    v.passed = bool(ver.get('passed', False))
    for name in ('max_shooting_defect', 'max_joint_drift', 'max_penetration',
                 'max_complementarity', 'max_friction_cone', 'goal_distance'):
        setattr(v, name, _f(ver.get(name)))
    v.report = str(ver.get('report', ''))
    return plan


class PlanError(ValueError):
    """A Plan the tracker cannot replay (the message says why)."""


def plan_to_arrays(plan):
    """NumPy view of a Plan's trajectory for replay; raises :class:`PlanError` when the message
    is inconsistent (no points, ragged points, times that decrease, non-finite values)."""
    traj = plan.joint_trajectory
    names = list(traj.joint_names)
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
    try:
        ctrl = multiarray_to_numpy(plan.ctrl) if len(plan.ctrl.data) else None
    except ValueError as exc:
        raise PlanError(f'ctrl: {exc}')
    if ctrl is not None:
        if ctrl.ndim != 2 or ctrl.shape[0] != len(points):
            raise PlanError(f'ctrl has shape {ctrl.shape}, expected ({len(points)}, nu)')
        if plan.actuator_names and ctrl.shape[1] != len(plan.actuator_names):
            raise PlanError(f'ctrl has {ctrl.shape[1]} columns for '
                            f'{len(plan.actuator_names)} actuators')
    for what, arr in (('time', t), ('positions', qpos), ('velocities', qvel),
                      ('efforts', effort), ('ctrl', ctrl)):
        if arr is not None and not np.all(np.isfinite(arr)):
            raise PlanError(f'plan has non-finite {what}')
    terrain = None
    if plan.terrain_json:
        try:
            terrain = json.loads(plan.terrain_json)
        except ValueError:
            terrain = None
    return dict(joint_names=names, t=t, qpos=qpos, qvel=qvel, effort=effort, ctrl=ctrl,
                actuator_names=list(plan.actuator_names),
                contact_names=list(plan.contact_names), robot=plan.robot,
                mjcf_path=plan.mjcf_path, terrain=terrain)
