"""A planning task: robot, terrain, boundary states and horizon, validated before any solve.

Validation failures raise :class:`TaskError` with a task :class:`~ciscvx_core.outcome.Outcome`
as its ``code`` (mapped to ``ciscvx_interfaces/ErrorCode`` by the ROS layer) and a readable
message.
"""
import numbers
import threading
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import limits
from ..dynamics.terrain import Terrain, terrain_from_dict
from ..limits import MAX_START_PENETRATION, short_repr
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
    """``repr(value)`` cut to ``limit`` characters, for any input (``limits.short_repr``)."""
    return short_repr(value, limit)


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


class _Surface(NamedTuple):
    """The terrain as ``dynamics.terrain``'s functions read it, with ``amplitude`` and
    ``wavelength`` traced (a :class:`Terrain` converts them to floats, so cannot be traced)."""
    kind: str
    amplitude: object
    wavelength: object


_SD_FUNCTIONS = {}              # robot geometry -> compiled signed distances
_SD_LOCK = threading.Lock()


def _start_signed_distances(model, terrain, qpos):
    """Signed distances (18) ``(nc,)`` of the contact points at ``qpos (nq_mj,)``.

    One function compiled per robot geometry, for both terrain kinds (the kernels' sinusoid,
    ``kernels.terrain_params``), with the amplitude and wavelength as arguments: about a
    millisecond a call, where the same computation run op by op takes 50-80 ms (it is the
    costliest check of a goal). Models that differ only in their contact parameters
    (``robot_model`` builds one per friction) share it.
    """
    import jax
    from ..dynamics import kinematics
    from ..dynamics import terrain as terrain_mod
    from ..dynamics.mujoco_map import qpos_to_q
    from .kernels import SURFACE, terrain_params
    key = (model.mjcf_path, model.nq_mj, np.asarray(model.contact_link).tobytes(),
           np.asarray(model.contact_local_com).tobytes())
    with _SD_LOCK:
        fn = _SD_FUNCTIONS.get(key)
        if fn is None:
            def signed_distances(qpos, amplitude, wavelength):
                surface = _Surface(SURFACE, amplitude, wavelength)
                p = kinematics.contact_points(model, qpos_to_q(model, qpos))
                return jax.vmap(lambda pi: terrain_mod.signed_distance(surface, pi))(p)
            fn = _SD_FUNCTIONS[key] = jax.jit(signed_distances)
    surface = terrain_params(terrain)
    return np.asarray(fn(np.asarray(qpos, dtype=float), np.float64(surface['amplitude']),
                         np.float64(surface['wavelength'])))


def _check_start_above_terrain(model, terrain, qpos):
    """Reject an initial state whose contact points are more than
    ``MAX_START_PENETRATION`` (1 mm) below the terrain (the problem would be infeasible from its
    first node)."""
    sd = _start_signed_distances(model, terrain, qpos)
    worst = int(np.argmin(sd))
    if sd[worst] < -MAX_START_PENETRATION:
        raise TaskError(Outcome.INVALID_STATE,
                        f'the initial state puts contact {model.contact_names[worst]} '
                        f'{-1e3 * sd[worst]:.1f} mm below the terrain (at most '
                        f'{1e3 * MAX_START_PENETRATION:.0f} mm allowed); raise rootz by '
                        f'{-sd[worst]:.6f}')


def _cut(text, limit=200):
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _terrain(terrain):
    """The :class:`Terrain` of ``terrain`` (a Terrain, a mapping ``{kind, amplitude,
    wavelength}`` or None for flat), its amplitude and wavelength within the bounds of
    :mod:`ciscvx_core.limits` (checked for a flat terrain too, which ignores them), or
    ``TaskError(UNKNOWN_TERRAIN)``."""
    if not isinstance(terrain, Terrain):
        if isinstance(terrain, dict):
            kind = terrain.get('kind', 'flat')
            if not isinstance(kind, str) or len(kind) > limits.MAX_WORD_LENGTH:
                raise TaskError(Outcome.UNKNOWN_TERRAIN, 'terrain type must be flat or '
                                f'sinusoid, got {_short(kind)}')
            bad = [k for k in ('amplitude', 'wavelength') if k in terrain and (
                isinstance(terrain[k], (bool, np.bool_))
                or not isinstance(terrain[k], numbers.Real))]
            if bad:
                raise TaskError(Outcome.UNKNOWN_TERRAIN, f'terrain {bad[0]} must be a number, got '
                                f'{_short(terrain[bad[0]])}')
        try:
            terrain = terrain_from_dict(terrain if terrain is not None else {'kind': 'flat'})
        except (ValueError, TypeError, KeyError, ArithmeticError) as exc:
            raise TaskError(Outcome.UNKNOWN_TERRAIN, _cut(f'terrain: {exc}')) from None
    a, w = terrain.amplitude, terrain.wavelength
    if not (np.isfinite(a) and np.isfinite(w)):
        raise TaskError(Outcome.UNKNOWN_TERRAIN, 'terrain amplitude and wavelength must be '
                        f'finite, got {a!r}, {w!r}')
    if not abs(a) <= limits.MAX_TERRAIN_AMPLITUDE:
        raise TaskError(Outcome.UNKNOWN_TERRAIN, f'terrain amplitude {a:.4g} m is beyond '
                        f'+-{limits.MAX_TERRAIN_AMPLITUDE:g} m (ciscvx_core/limits.py)')
    if not limits.MIN_TERRAIN_WAVELENGTH <= w <= limits.MAX_TERRAIN_WAVELENGTH:
        raise TaskError(Outcome.UNKNOWN_TERRAIN, f'terrain wavelength {w:.4g} m is outside '
                        f'[{limits.MIN_TERRAIN_WAVELENGTH:g}, '
                        f'{limits.MAX_TERRAIN_WAVELENGTH:g}] m (ciscvx_core/limits.py)')
    return terrain


def _outside(value, lo, hi):
    """``value`` (NaN: a free coordinate, never outside) is not in ``[lo, hi]``."""
    return not np.isnan(value) and not lo <= value <= hi


def _check_scale(model, terrain, what, qpos, qvel):
    """The physical bounds of :mod:`ciscvx_core.limits` on a state ``qpos (nq_mj,)``,
    ``qvel (nv_mj,)`` (NaN entries are free and pass): root x, the root's height above the
    terrain's lowest point, the root pitch and unlimited hinges, every velocity.
    ``TaskError(INVALID_STATE)`` naming the coordinate and the bound."""
    names = model.joint_names if len(model.joint_names) == model.nq_mj else None

    def fail(kind, index, value, lo, hi, unit):
        name = names[index] if names else f'{kind}[{index}]'
        raise TaskError(Outcome.INVALID_STATE,
                        f'{what} {kind} of {name} is {value:.4g}, outside [{lo:.4g}, {hi:.4g}] '
                        f'{unit} (ciscvx_core/limits.py)')
    ix, iz, ith = (int(k) for k in model.root_qposadr)
    if _outside(qpos[ix], -limits.MAX_ROOT_X, limits.MAX_ROOT_X):
        fail('position', ix, qpos[ix], -limits.MAX_ROOT_X, limits.MAX_ROOT_X, 'm')
    # rootz is the root body's offset from its MJCF position: its height is body z + rootz
    z0 = float(model.root_body_pos[1])
    lowest = -abs(terrain.amplitude) if terrain.kind == 'sinusoid' else 0.0
    lo, hi = lowest - limits.MAX_START_PENETRATION - z0, limits.MAX_ROOT_HEIGHT - z0
    if _outside(qpos[iz], lo, hi):
        fail('position', iz, qpos[iz], lo, hi, 'm (the root body between the terrain and '
             f'{limits.MAX_ROOT_HEIGHT:g} m up)')
    unlimited = [ith] + [int(adr) for j, adr in enumerate(model.joint_qposadr)
                         if not model.joint_limited[j]]
    for k in unlimited:
        if _outside(qpos[k], -limits.MAX_HINGE_ANGLE, limits.MAX_HINGE_ANGLE):
            fail('position', k, qpos[k], -limits.MAX_HINGE_ANGLE, limits.MAX_HINGE_ANGLE, 'rad')
    bound = np.full(model.nv_mj, limits.MAX_ANGULAR_VELOCITY)
    bound[np.asarray(model.root_dofadr[:2], dtype=int)] = limits.MAX_LINEAR_VELOCITY
    bad = np.flatnonzero(np.abs(qvel) > bound)        # NaN compares False: free
    if bad.size:
        k = int(bad[0])
        linear = k in {int(d) for d in model.root_dofadr[:2]}
        fail('velocity', k, qvel[k], -bound[k], bound[k], 'm/s' if linear else 'rad/s')


def _horizon(t_min, t_max):
    """``(t_min, t_max)`` as floats with ``MIN_FINAL_TIME <= t_min <= t_max <=
    MAX_FINAL_TIME`` (``limits``), or ``TaskError(INVALID_HORIZON)``."""
    t_min, t_max = _seconds(t_min), _seconds(t_max)
    if not (np.isfinite(t_min) and np.isfinite(t_max)) or t_min <= 0 or t_max < t_min:
        raise TaskError(Outcome.INVALID_HORIZON,
                        f'horizon bounds must satisfy 0 < min <= max, got [{t_min}, {t_max}]')
    if t_min < limits.MIN_FINAL_TIME or t_max > limits.MAX_FINAL_TIME:
        raise TaskError(Outcome.INVALID_HORIZON,
                        f'horizon bounds must lie within [{limits.MIN_FINAL_TIME:g}, '
                        f'{limits.MAX_FINAL_TIME:g}] s (ciscvx_core/limits.py), got '
                        f'[{t_min:.4g}, {t_max:.4g}]')
    return t_min, t_max


def make_task(model, *, terrain, initial_qpos, initial_qvel=None, goal_qpos=None,
              goal_qvel=None, t_min=None, t_max=None, name=''):
    """Build and validate a :class:`Task` for ``model`` (a ``RobotModel``).

    ``initial_qvel`` empty or None means zeros; ``goal_qvel`` empty or None means all free.
    Checked in this order (the first failure is reported): the terrain and its bounds
    (``UNKNOWN_TERRAIN``); the vectors' lengths, types and finiteness (``INVALID_STATE``); the
    limited joints' MJCF ranges (``GOAL_OUTSIDE_LIMITS``); the physical bounds of
    :mod:`ciscvx_core.limits` (``INVALID_STATE``); the horizon (``INVALID_HORIZON``); last,
    the initial contact points above the terrain (``INVALID_STATE``; compiled once per robot,
    about 0.2-0.4 s, then about a millisecond).
    """
    terrain = _terrain(terrain)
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
    _check_scale(model, terrain, 'initial', q0, v0)
    _check_scale(model, terrain, 'goal', qf, vf)
    t_min, t_max = _horizon(t_min, t_max)
    _check_start_above_terrain(model, terrain, q0)
    return Task(robot=model.name, terrain=terrain, initial_qpos=q0, initial_qvel=v0,
                goal_qpos=qf, goal_qvel=vf, t_min=t_min, t_max=t_max, name=name)


def check_discretization(model, task, settings):
    """The limits that tie a valid :class:`Task` to its ``SolverSettings``: the initial guess's
    Runge-Kutta substep ``h = T̄ / substeps``, ``T̄ = (t_min + t_max) / (2 (nodes - 1))`` (the
    nominal interval of ``scales.task_scales``), at most ``limits.MAX_SUBSTEP``
    (``INVALID_HORIZON``), and ``|initial angular velocity| h`` at most
    ``limits.MAX_SUBSTEP_ROTATION`` (``INVALID_STATE``). Beyond them the explicit integration of
    the guess diverges and the solve could not start. Returns ``h``."""
    h = 0.5 * (task.t_min + task.t_max) / ((settings.nodes - 1) * settings.substeps)
    if h > limits.MAX_SUBSTEP:
        raise TaskError(Outcome.INVALID_HORIZON,
                        f'the horizon [{task.t_min:.4g}, {task.t_max:.4g}] s on {settings.nodes} '
                        f'nodes x {settings.substeps} substeps gives Runge-Kutta substeps of '
                        f'{h:.4g} s, more than {limits.MAX_SUBSTEP:g} s (ciscvx_core/limits.py): '
                        'raise nodes or substeps, or shorten the horizon')
    angular = np.ones(model.nv_mj, dtype=bool)
    angular[np.asarray(model.root_dofadr[:2], dtype=int)] = False
    w = np.abs(task.initial_qvel) * angular
    k = int(np.argmax(w))
    if w[k] * h > limits.MAX_SUBSTEP_ROTATION:
        names = model.joint_names if len(model.joint_names) == model.nv_mj else None
        raise TaskError(Outcome.INVALID_STATE,
                        f'initial velocity of {names[k] if names else f"qvel[{k}]"} is '
                        f'{task.initial_qvel[k]:.4g} rad/s: over a Runge-Kutta substep of '
                        f'{h:.4g} s that is {w[k] * h:.3g} rad, more than '
                        f'{limits.MAX_SUBSTEP_ROTATION:g} (ciscvx_core/limits.py): raise nodes '
                        'or substeps, or start slower')
    return h
