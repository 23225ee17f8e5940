"""``GoalState`` -> ``Task`` + ``SolverSettings`` (:func:`task_from_goal`, the whole validation of
a goal), and a task file -> ``GoalState`` for the demo and the tests (:func:`goal_from_task_file`).
"""
import math
import os

from ciscvx_core import limits
from ciscvx_core.config import SolverSettings
from ciscvx_core.dynamics.terrain import Terrain as CoreTerrain
from ciscvx_core.outcome import Outcome
from ciscvx_core.robots import ROBOT_NAMES
from ciscvx_core.transcription.task import TaskError, check_discretization, make_task
from ciscvx_interfaces.msg import GoalState, Terrain
from diagnostic_msgs.msg import KeyValue

from .messages import short


def check_goal_size(goal):
    """The size limits of :mod:`ciscvx_core.limits` on a ``GoalState``, before anything of it
    is parsed (constant time but for the override loop, itself bounded by its length check):
    ``request_id`` (``INVALID_TASK``), the robot name (``UNKNOWN_ROBOT``), the terrain type
    (``UNKNOWN_TERRAIN``), the number of solver overrides and their key and value lengths
    (``INVALID_SOLVER_OVERRIDE``). Raises ``TaskError``."""
    if len(goal.request_id) > limits.MAX_ID_LENGTH:
        raise TaskError(Outcome.INVALID_TASK, f'request_id has {len(goal.request_id)} '
                        f'characters, at most {limits.MAX_ID_LENGTH} allowed')
    if len(goal.robot) > limits.MAX_WORD_LENGTH:
        raise TaskError(Outcome.UNKNOWN_ROBOT, f'robot name of {len(goal.robot)} characters '
                        f'(at most {limits.MAX_WORD_LENGTH}); known: {", ".join(ROBOT_NAMES)}')
    if len(goal.terrain.type) > limits.MAX_WORD_LENGTH:
        raise TaskError(Outcome.UNKNOWN_TERRAIN, f'terrain type of {len(goal.terrain.type)} '
                        f'characters (at most {limits.MAX_WORD_LENGTH}); known: flat, sinusoid')
    overrides = goal.solver_overrides
    if len(overrides) > limits.MAX_SOLVER_OVERRIDES:
        raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE,
                        f'{len(overrides)} solver overrides, at most '
                        f'{limits.MAX_SOLVER_OVERRIDES} allowed (ciscvx_core/limits.py)')
    for kv in overrides:
        if len(kv.key) > limits.MAX_OVERRIDE_KEY_LENGTH:
            raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE,
                            f'solver override key {short(kv.key, 40)!r} has {len(kv.key)} '
                            f'characters, at most {limits.MAX_OVERRIDE_KEY_LENGTH} allowed')
        if len(kv.value) > limits.MAX_OVERRIDE_VALUE_LENGTH:
            raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE,
                            f'solver override {short(kv.key, 40)!r}: a value of '
                            f'{len(kv.value)} characters, at most '
                            f'{limits.MAX_OVERRIDE_VALUE_LENGTH} allowed')


def _check_lengths(goal, model):
    """A state vector longer than the robot's ``nq`` / ``nv`` is ``INVALID_STATE`` before
    any entry is converted (the exact lengths are ``make_task``'s)."""
    for field, need in (('initial_qpos', model.nq_mj), ('initial_qvel', model.nv_mj),
                        ('goal_qpos', model.nq_mj), ('goal_qvel', model.nv_mj)):
        n = len(getattr(goal, field))
        if n > need:
            raise TaskError(Outcome.INVALID_STATE, f'{field.replace("_", " ")} has {n} '
                            f'entries, the robot needs {need}')


def overrides_from_msg(key_values):
    """``{key: value string}`` of ``diagnostic_msgs/KeyValue[]``, keys stripped; the values stay
    strings for ``SolverSettings.from_dict`` to parse. Empty or repeated keys raise
    ``TaskError(INVALID_SOLVER_OVERRIDE)``."""
    out = {}
    for kv in key_values:
        key = kv.key.strip()
        if not key:
            raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE, 'solver override with an empty key')
        if key in out:
            raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE,
                            f'solver override {short(key, 60)!r} given more than once')
        out[key] = str(kv.value)
    return out


def terrain_from_msg(msg):
    """The core's ``Terrain`` of a ``Terrain`` message (type case-insensitive; empty means flat,
    whose amplitude and wavelength are ignored); ``TaskError(UNKNOWN_TERRAIN)`` otherwise."""
    kind = (msg.type or Terrain.FLAT).strip().lower()
    if kind == Terrain.FLAT:
        return CoreTerrain('flat')
    try:
        return CoreTerrain(kind, float(msg.amplitude), float(msg.wavelength))
    except ValueError as exc:
        raise TaskError(Outcome.UNKNOWN_TERRAIN, f'terrain: {exc}') from None


def _floats_or_none(values):
    values = [float(v) for v in values]
    return values if values else None


def task_from_goal(goal, load_model, base_settings=None):
    """Validated ``(Task, SolverSettings, RobotModel)`` of a ``GoalState``.

    Checked in this order (the first failure is the one reported): the sizes
    (:func:`check_goal_size`: string lengths, the number of overrides), the solver overrides'
    keys, the robot name, the override values (``SolverSettings.from_dict(overrides, base=
    base_settings)``), the state vectors not longer than the robot's, the terrain, then
    ``make_task`` (terrain bounds, state lengths and values, joint limits, the physical bounds
    of :mod:`ciscvx_core.limits`, the horizon, the start above the terrain), last
    ``check_discretization`` (the Runge-Kutta substep of the settings). Empty
    ``initial_qvel`` means zeros, empty ``goal_qpos``/``goal_qvel`` all free, NaN entries free
    coordinates.
    ``load_model(name, settings)`` returns the ``RobotModel`` (``pipeline.robot_model`` caches
    them). Raises ``TaskError`` whose ``code`` is a task :class:`Outcome`.
    """
    check_goal_size(goal)
    overrides = overrides_from_msg(goal.solver_overrides)
    robot = goal.robot.strip()
    if robot not in ROBOT_NAMES:
        raise TaskError(Outcome.UNKNOWN_ROBOT, f'unknown robot {short(repr(robot), 80)}; '
                        f'known: {", ".join(ROBOT_NAMES)}')
    try:
        settings = SolverSettings.from_dict(overrides, base=base_settings)
    except (ValueError, TypeError, ArithmeticError) as exc:
        raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE, str(exc)) from None
    model = load_model(robot, settings)
    _check_lengths(goal, model)
    task = make_task(model, terrain=terrain_from_msg(goal.terrain),
                     initial_qpos=[float(v) for v in goal.initial_qpos],
                     initial_qvel=_floats_or_none(goal.initial_qvel),
                     goal_qpos=_floats_or_none(goal.goal_qpos),
                     goal_qvel=_floats_or_none(goal.goal_qvel),
                     t_min=float(goal.min_final_time), t_max=float(goal.max_final_time))
    check_discretization(model, task, settings)
    return task, settings, model


# ------------------------------------------------------------------------------------------------
# task file -> GoalState
# ------------------------------------------------------------------------------------------------
def _mapping(d, key):
    value = d.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f'task {key} must be a mapping, got {short(repr(value), 60)}')
    return value


def _yaml_scalar(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return repr(value) if isinstance(value, float) else str(value)


def goal_from_task_file(source, request_id=''):
    """A ``GoalState`` from a task file (a path) or its mapping (``ciscvx_core.io.tasks``):
    ``None`` goal entries become NaN (free), solver settings string overrides. A task that
    cannot be written as a GoalState raises ValueError (validate it with
    ``io.tasks.task_from_dict`` first for the core's error)."""
    if isinstance(source, (str, os.PathLike)):
        import yaml
        try:
            with open(source) as f:
                source = yaml.safe_load(f)
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f'cannot read task file {source}: {exc}') from None
    d = source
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
