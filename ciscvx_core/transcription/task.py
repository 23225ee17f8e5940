"""A planning task: robot, terrain, boundary states and horizon, validated before any solve.

Validation failures raise :class:`TaskError` with a task :class:`~ciscvx_core.outcome.Outcome`
as its ``code`` (mapped to ``ciscvx_interfaces/ErrorCode`` by the ROS layer) and a readable
message.
"""
import numbers
from dataclasses import dataclass

import numpy as np

from ..dynamics.terrain import Terrain, terrain_from_dict
from ..outcome import Outcome


class TaskError(ValueError):
    """A task that cannot be solved as given. ``code``: an :class:`Outcome` of kind ``'task'``
    (``UNKNOWN_ROBOT``, ..., ``INVALID_TASK``; its string value is accepted too)."""

    def __init__(self, code, message):
        super().__init__(message)
        code = Outcome(code)
        if code.kind != 'task':
            raise ValueError(f'{code!r} is not a task outcome')
        self.code = code
        self.message = message


@dataclass(frozen=True, eq=False)
class Task:
    """Boundary conditions of problem (17g) and the horizon bounds, in MuJoCo coordinates.

    ``initial_qpos (nq_mj,)``, ``initial_qvel (nv_mj,)``; ``goal_qpos (nq_mj,)`` and
    ``goal_qvel (nv_mj,)`` with NaN marking free coordinates.
    """

    robot: str
    terrain: Terrain
    initial_qpos: np.ndarray
    initial_qvel: np.ndarray
    goal_qpos: np.ndarray
    goal_qvel: np.ndarray
    t_min: float
    t_max: float
    name: str = ''


def _vector(value, length, what, allow_nan):
    """``value`` as a float vector of ``length`` entries, or a :class:`TaskError`.

    A list or tuple must hold plain numbers (``None`` already turned into NaN where allowed);
    other sequences (NumPy / JAX arrays, ``array.array``) must have a numeric dtype. Booleans,
    strings, mappings, scalars, nested lists and integers too large for a float are rejected,
    and the length is checked before anything is converted (a huge or deeply nested input
    costs nothing).
    """
    if value is None:
        value = []
    if isinstance(value, (list, tuple)):
        if len(value) != length:
            raise TaskError(Outcome.INVALID_STATE,
                            f'{what} has {len(value)} entries, the robot needs {length}')
        bad = [k for k, v in enumerate(value)
               if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real)]
        if bad:
            raise TaskError(Outcome.INVALID_STATE, f'{what} must be a list of numbers; entries '
                            f'{bad[:8]} are not (got {_short(value[bad[0]])})')
        try:
            arr = np.array(value, dtype=float)
        except (OverflowError, TypeError, ValueError):
            raise TaskError(Outcome.INVALID_STATE, f'{what} has entries too large for a float')
    else:
        arr = np.asarray(None)
        if not isinstance(value, (str, bytes, dict)):
            try:
                arr = np.asarray(value)
            except (OverflowError, TypeError, ValueError):
                pass
        if arr.ndim == 0 or arr.dtype.kind not in 'iuf':
            raise TaskError(Outcome.INVALID_STATE, f'{what} must be a list of {length} '
                            f'numbers, got {_short(value)}')
        if arr.size != length:
            raise TaskError(Outcome.INVALID_STATE,
                            f'{what} has {arr.size} entries, the robot needs {length}')
        arr = arr.astype(float).reshape(-1)
    bad = np.isinf(arr) | (np.isnan(arr) if not allow_nan else False)
    if np.any(bad):
        raise TaskError(Outcome.INVALID_STATE,
                        f'{what} has non-finite entries at {np.flatnonzero(bad).tolist()}')
    return arr


def _short(value, limit=60):
    """``repr(value)`` cut to ``limit`` characters (messages stay readable for any input)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _is_empty(value):
    """None or an empty sequence (``initial_qvel``: zeros, ``goal_qvel``: all free)."""
    if value is None:
        return True
    if isinstance(value, (str, bytes, dict)):
        return False
    try:
        return len(value) == 0
    except TypeError:
        return False


def _none_to_nan(values):
    if not isinstance(values, (list, tuple)):
        return values          # None, an array, or a malformed value that _vector rejects
    return [np.nan if v is None else v for v in values]


def _seconds(value):
    """A horizon bound as a float (booleans, strings and huge integers are not seconds)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TaskError(Outcome.INVALID_HORIZON, 'horizon needs numeric min and max '
                        f'(seconds), got {_short(value)}')
    try:
        return float(value)
    except (OverflowError, TypeError, ValueError):
        raise TaskError(Outcome.INVALID_HORIZON, f'horizon bound {_short(value)} is not a float')


MAX_START_PENETRATION = 1e-3   # m; a start deeper in the terrain than this is rejected


def _check_start_above_terrain(model, terrain, qpos, qvel):
    """Reject an initial state whose contact points are more than 1 mm below the terrain (the
    problem would be infeasible from its first node)."""
    from .. import dynamics as dyn
    q, v = dyn.from_mujoco(model, qpos, qvel)
    sd = np.asarray(dyn.contact_kinematics(model, terrain, q, v).sd)
    worst = int(np.argmin(sd))
    if sd[worst] < -MAX_START_PENETRATION:
        raise TaskError(Outcome.INVALID_STATE,
                        f'the initial state puts contact {model.contact_names[worst]} '
                        f'{-1e3 * sd[worst]:.1f} mm below the terrain (at most '
                        f'{1e3 * MAX_START_PENETRATION:.0f} mm allowed); raise rootz by '
                        f'{-sd[worst]:.6f}')


def make_task(model, *, terrain, initial_qpos, initial_qvel=None, goal_qpos=None,
              goal_qvel=None, t_min=None, t_max=None, name=''):
    """Build and validate a :class:`Task` for ``model`` (a ``RobotModel``).

    ``initial_qvel`` empty or None means zeros; ``goal_qvel`` empty or None means all free.
    """
    if not isinstance(terrain, Terrain):
        if isinstance(terrain, dict):
            bad = [k for k in ('amplitude', 'wavelength') if k in terrain and (
                isinstance(terrain[k], (bool, np.bool_))
                or not isinstance(terrain[k], numbers.Real))]
            if bad:
                raise TaskError(Outcome.UNKNOWN_TERRAIN, f'terrain {bad[0]} must be a number, got '
                                f'{_short(terrain[bad[0]])}')
        try:
            terrain = terrain_from_dict(terrain if terrain is not None else {'type': 'flat'})
        except (ValueError, TypeError, KeyError) as exc:
            raise TaskError(Outcome.UNKNOWN_TERRAIN, f'terrain: {exc}')
    if not (np.isfinite(terrain.amplitude) and np.isfinite(terrain.wavelength)):
        raise TaskError(Outcome.UNKNOWN_TERRAIN, 'terrain amplitude and wavelength must be '
                        f'finite, got {terrain.amplitude!r}, {terrain.wavelength!r}')
    nq, nv = model.nq_mj, model.nv_mj
    q0 = _vector(initial_qpos, nq, 'initial qpos', allow_nan=False)
    v0 = (np.zeros(nv) if _is_empty(initial_qvel)
          else _vector(initial_qvel, nv, 'initial qvel', allow_nan=False))
    qf = _vector(_none_to_nan(goal_qpos) if goal_qpos is not None else [np.nan] * nq,
                 nq, 'goal qpos', allow_nan=True)
    vf = (np.full(nv, np.nan) if _is_empty(goal_qvel)
          else _vector(_none_to_nan(goal_qvel), nv, 'goal qvel', allow_nan=True))
    for what, q in (('initial', q0), ('goal', qf)):
        for j, adr in enumerate(model.joint_qposadr):
            if not model.joint_limited[j] or np.isnan(q[adr]):
                continue
            lo, hi = model.joint_range[j]
            if not lo - 1e-9 <= q[adr] <= hi + 1e-9:
                raise TaskError(Outcome.GOAL_OUTSIDE_LIMITS,
                                f'{what} position of joint {model.joint_names_hinge[j]} is '
                                f'{q[adr]:.4g}, outside its range [{lo:.4g}, {hi:.4g}]')
    _check_start_above_terrain(model, terrain, q0, v0)
    t_min, t_max = _seconds(t_min), _seconds(t_max)
    if not (np.isfinite(t_min) and np.isfinite(t_max)) or t_min <= 0 or t_max < t_min:
        raise TaskError(Outcome.INVALID_HORIZON,
                        f'horizon bounds must satisfy 0 < min <= max, got [{t_min}, {t_max}]')
    return Task(robot=model.name, terrain=terrain, initial_qpos=q0, initial_qvel=v0,
                goal_qpos=qf, goal_qvel=vf, t_min=t_min, t_max=t_max, name=name)
