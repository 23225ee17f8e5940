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

from .. import limits
from ..config import SolverSettings
from ..limits import short_repr
from ..outcome import Outcome
from ..robots import ROBOT_NAMES
from ..transcription.task import TaskError, check_discretization, make_task

TASK_KEYS = ('robot', 'terrain', 'initial', 'goal', 'horizon', 'solver', 'name')
SECTION_KEYS = {'initial': ('qpos', 'qvel'), 'goal': ('qpos', 'qvel'), 'horizon': ('min', 'max')}


def terrain_dict(spec):
    """Accepts ``{type|kind: flat|sinusoid, amplitude, wavelength}``; returns the core's form."""
    if spec is None:
        return {'kind': 'flat'}
    if not isinstance(spec, dict):
        raise TaskError(Outcome.UNKNOWN_TERRAIN,
                        f'terrain must be a mapping, got {short_repr(spec)}')
    spec = dict(spec)
    if 'type' in spec:
        spec['kind'] = spec.pop('type')
    return spec


def task_from_dict(d, load_model, base_settings=None):
    """Validated ``(task, settings, model)`` from a task mapping.

    ``load_model(name, settings)`` returns the ``RobotModel`` (lets callers cache models).
    Raises :class:`TaskError` with a code and a readable message, for any ``d`` (nesting, huge
    numbers and strings included: the size limits of :mod:`ciscvx_core.limits` come first).
    """
    if not isinstance(d, dict):
        raise TaskError(Outcome.INVALID_TASK,
                        'a task must be a mapping with keys ' + ', '.join(TASK_KEYS))
    unknown = [k for k in d if not isinstance(k, str) or k not in TASK_KEYS]
    if unknown:
        shown = sorted(short_repr(k, 40) if not isinstance(k, str) else k[:40]
                       for k in unknown[:5])
        more = f' and {len(unknown) - len(shown)} more' if len(unknown) > len(shown) else ''
        raise TaskError(Outcome.INVALID_TASK,
                        f'unknown task key(s): {", ".join(shown)}{more}')
    name = d.get('name', '')
    if not isinstance(name, str) or len(name) > limits.MAX_ID_LENGTH:
        raise TaskError(Outcome.INVALID_TASK, f'task name must be a string of at most '
                        f'{limits.MAX_ID_LENGTH} characters, got {short_repr(name)}')
    robot = d.get('robot')
    if not isinstance(robot, str) or robot not in ROBOT_NAMES:
        raise TaskError(Outcome.UNKNOWN_ROBOT,
                        f'unknown robot {short_repr(robot)}; known: {", ".join(ROBOT_NAMES)}')
    solver = d.get('solver')
    if solver is not None and not isinstance(solver, dict):
        raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE, 'solver must be a mapping of settings')
    if solver and len(solver) > limits.MAX_SOLVER_OVERRIDES:
        raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE,
                        f'{len(solver)} solver settings given, at most '
                        f'{limits.MAX_SOLVER_OVERRIDES} allowed (ciscvx_core/limits.py)')
    try:
        settings = SolverSettings.from_dict(solver or {}, base=base_settings)
    except (ValueError, TypeError, ArithmeticError) as exc:
        raise TaskError(Outcome.INVALID_SOLVER_OVERRIDE, str(exc)) from None
    model = load_model(robot, settings)
    sections = {}
    for what in ('initial', 'goal', 'horizon'):
        section = d.get(what)
        if section is None:
            section = {}
        if not isinstance(section, dict):    # `goal: 0`, `goal: []` are mistakes, not "no goal"
            raise TaskError(Outcome.INVALID_TASK,
                            f'{what} must be a mapping, got {short_repr(section)}')
        unknown = [k for k in section if k not in SECTION_KEYS[what]]
        if unknown:       # `goal: {qpso: ...}` must not silently mean "all free"
            raise TaskError(Outcome.INVALID_TASK, f'unknown key(s) in {what}: '
                            f'{", ".join(short_repr(k, 40) for k in unknown[:5])}; known: '
                            f'{", ".join(SECTION_KEYS[what])}')
        sections[what] = section
    initial, goal, horizon = sections['initial'], sections['goal'], sections['horizon']
    if 'qpos' not in initial:
        raise TaskError(Outcome.INVALID_STATE, 'initial.qpos is required')
    task = make_task(model, terrain=terrain_dict(d.get('terrain')),
                     initial_qpos=initial.get('qpos'), initial_qvel=initial.get('qvel'),
                     goal_qpos=goal.get('qpos'), goal_qvel=goal.get('qvel'),
                     t_min=horizon.get('min'), t_max=horizon.get('max'),
                     name=name)
    check_discretization(model, task, settings)
    return task, settings, model


def load_task_file(path, load_model, base_settings=None):
    """``task_from_dict`` of a YAML file; a file that cannot be read, is not YAML, is nested
    too deeply for the parser or holds a value YAML cannot build (an integer of 4300+ digits, a
    date of month 13) is ``TaskError(INVALID_TASK)``."""
    try:
        with open(path) as f:
            d = yaml.safe_load(f)
    except OSError as exc:
        raise TaskError(Outcome.INVALID_TASK, f'cannot read task file {path}: {exc}')
    except yaml.YAMLError as exc:
        raise TaskError(Outcome.INVALID_TASK, f'task file {path} is not valid YAML: {exc}')
    except (ValueError, OverflowError) as exc:     # int('9' * 5000), date(2001, 13, 1)
        raise TaskError(Outcome.INVALID_TASK,
                        f'task file {path} holds a value YAML cannot build: {str(exc):.100}')
    except RecursionError:
        raise TaskError(Outcome.INVALID_TASK, f'task file {path} is nested too deeply') from None
    return task_from_dict(d, load_model, base_settings)
