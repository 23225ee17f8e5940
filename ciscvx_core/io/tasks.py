"""Task files (YAML) → ``Task`` + ``SolverSettings``.

::

    robot: biped                      # monopod | biped | half_cheetah
    terrain: {type: sinusoid, amplitude: 0.05, wavelength: 1.0}   # or {type: flat}
    initial: {qpos: [...], qvel: [...]}   # MuJoCo order; qvel optional (zeros)
    goal: {qpos: [...]}               # null entries are free; optional qvel (null = free)
    horizon: {min: 1.0, max: 4.0}     # final-time bounds, seconds
    solver: {nodes: 15, substeps: 10, seed: 0}   # any SolverSettings field
"""
import yaml

from ..config import SolverSettings
from ..outcome import Outcome
from ..robots import ROBOT_NAMES
from ..transcription.task import TaskError, make_task

TASK_KEYS = ('robot', 'terrain', 'initial', 'goal', 'horizon', 'solver', 'name')


def terrain_dict(spec):
    """Accepts ``{type|kind: flat|sinusoid, amplitude, wavelength}``; returns the core's form."""
    if spec is None:
        return {'kind': 'flat'}
    if not isinstance(spec, dict):
        raise TaskError(Outcome.UNKNOWN_TERRAIN, f'terrain must be a mapping, got {spec!r}')
    spec = dict(spec)
    if 'type' in spec:
        spec['kind'] = spec.pop('type')
    return spec


def task_from_dict(d, load_model, base_settings=None):
    """Validated ``(task, settings, model)`` from a task mapping.

    ``load_model(name, settings)`` returns the ``RobotModel`` (lets callers cache models).
    Raises :class:`TaskError` with a code and a readable message.
    """
    if not isinstance(d, dict):
        raise TaskError(Outcome.INVALID_TASK,
                        'a task must be a mapping with keys ' + ', '.join(TASK_KEYS))
    unknown = sorted(repr(k) if not isinstance(k, str) else k for k in set(d) - set(TASK_KEYS))
    if unknown:
        raise TaskError(Outcome.INVALID_TASK, f'unknown task key(s): {", ".join(unknown)}')
    robot = d.get('robot')
    if robot not in ROBOT_NAMES:
        raise TaskError(Outcome.UNKNOWN_ROBOT,
                        f'unknown robot {robot!r}; known: {", ".join(ROBOT_NAMES)}')
    solver = d.get('solver')
    if solver is not None and not isinstance(solver, dict):
        raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE, 'solver must be a mapping of settings')
    try:
        settings = SolverSettings.from_dict(solver or {}, base=base_settings)
    except (ValueError, TypeError, ArithmeticError) as exc:
        raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE, str(exc))
    model = load_model(robot, settings)
    sections = {}
    for what in ('initial', 'goal', 'horizon'):
        section = d.get(what)
        if section is None:
            section = {}
        if not isinstance(section, dict):    # `goal: 0`, `goal: []` are mistakes, not "no goal"
            raise TaskError(Outcome.INVALID_TASK, f'{what} must be a mapping, got {section!r:.60}')
        sections[what] = section
    initial, goal, horizon = sections['initial'], sections['goal'], sections['horizon']
    if 'qpos' not in initial:
        raise TaskError(Outcome.INVALID_STATE, 'initial.qpos is required')
    task = make_task(model, terrain=terrain_dict(d.get('terrain')),
                     initial_qpos=initial.get('qpos'), initial_qvel=initial.get('qvel'),
                     goal_qpos=goal.get('qpos'), goal_qvel=goal.get('qvel'),
                     t_min=horizon.get('min'), t_max=horizon.get('max'),
                     name=str(d.get('name', '')))
    return task, settings, model


def load_task_file(path, load_model, base_settings=None):
    """``task_from_dict`` of a YAML file."""
    try:
        with open(path) as f:
            d = yaml.safe_load(f)
    except OSError as exc:
        raise TaskError(Outcome.INVALID_TASK, f'cannot read task file {path}: {exc}')
    except yaml.YAMLError as exc:
        raise TaskError(Outcome.INVALID_TASK, f'task file {path} is not valid YAML: {exc}')
    except RecursionError:
        raise TaskError(Outcome.INVALID_TASK, f'task file {path} is nested too deeply') from None
    return task_from_dict(d, load_model, base_settings)
