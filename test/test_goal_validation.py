"""Validation of goals and task files against the documented limits (issue 19, points 2 and 3).

No ROS graph: ``GoalState`` messages go straight to ``convert.task_from_goal``, task mappings to
``io.tasks.task_from_dict``, task files to ``io.tasks.load_task_file``.

* Bounded work: oversized goals (100 000 overrides, megabyte strings, million-entry arrays) are
  rejected at once with their typed code.
* Bounded quantities: +-1e308, +-inf, NaN and subnormals in every numeric field never pass
  (``INVALID_STATE``, ``INVALID_HORIZON``, ``UNKNOWN_TERRAIN``, ``INVALID_SOLVER_OVERRIDE``); the
  bounds themselves pass.
* Nesting: 2000 brackets in an override, a task file nested too deeply, a mapping nested 10 000
  levels: a ``TaskError``, never RecursionError.
* Property-based (hypothesis): every generated goal or task mapping ends in a valid
  ``(Task, SolverSettings)`` whose every quantity lies inside the limits of
  ``ciscvx_core/limits.py``, or in a ``TaskError`` whose code is a task ``Outcome``; never
  another exception, and each answer within 1 s (asserted on the slowest).
* Every shipped task file passes, and the limits table of ``docs/reliability.md`` is the code's.
"""
import array
import glob
import math
import os
import sys
import time

import numpy as np
import pytest
import yaml
from ciscvx_interfaces.msg import GoalState
from diagnostic_msgs.msg import KeyValue
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ciscvx_core import limits
from ciscvx_core.config import SOLVER_SETTINGS, SolverSettings, coerce
from ciscvx_core.io.tasks import load_task_file, task_from_dict
from ciscvx_core.outcome import Outcome
from ciscvx_core.pipeline import robot_model
from ciscvx_core.robots import ROBOT_NAMES
from ciscvx_core.transcription.task import TaskError
from ciscvx_ros import convert

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ANSWER_BOUND_S = 1.0           # the slowest validation answer, accepted or rejected
EXAMPLES = dict(goals=150, tasks=80)
SCALE = 500 / 30 if os.environ.get('CISCVX_HYPOTHESIS_PROFILE') == 'thorough' else 1.0


def examples(n):
    return settings(max_examples=max(1, int(round(n * SCALE))), deadline=None,
                    derandomize=SCALE == 1.0, database=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


@pytest.fixture(scope='module', autouse=True)
def warm_models():
    """Build every robot model and run one validation per robot (JAX's first eager calls),
    so that the timed answers below measure validation, not start-up."""
    for robot in ROBOT_NAMES:
        convert.task_from_goal(base_goal(robot), robot_model)
        goal = base_goal(robot, terrain=['sinusoid', 0.05, 1.0])
        goal.initial_qpos[1] += 0.1
        convert.task_from_goal(goal, robot_model)


# ------------------------------------------------------------------------------------------------
# goals
# ------------------------------------------------------------------------------------------------
def base_spec(robot):
    """A valid goal of ``robot`` as plain fields: standing start, 0.2 m forward."""
    q0 = [float(v) for v in robot_model(robot).default_qpos]
    return dict(request_id='r', robot=robot, terrain=['flat', 0.0, 1.0], initial_qpos=q0,
                initial_qvel=[], goal_qpos=[q0[0] + 0.2] + [math.nan] * (len(q0) - 1),
                goal_qvel=[], min=0.5, max=1.0, overrides=[('nodes', '5')])


def build_goal(spec):
    g = GoalState(request_id=spec['request_id'], robot=spec['robot'],
                  min_final_time=float(spec['min']), max_final_time=float(spec['max']))
    g.terrain.type, g.terrain.amplitude, g.terrain.wavelength = spec['terrain']
    for field in STATE_FIELDS:
        value = spec[field]
        setattr(g, field, value if isinstance(value, array.array) else array.array('d', value))
    g.solver_overrides = [KeyValue(key=k, value=v) for k, v in spec['overrides']]
    return g


def base_goal(of='monopod', **fields):
    """The goal of :func:`base_spec` for robot ``of``, with ``fields`` replaced."""
    spec = base_spec(of)
    spec.update(fields)
    return build_goal(spec)


def answer(goal):
    """``(result or TaskError, seconds)`` of ``convert.task_from_goal``; any other exception
    propagates (a bug)."""
    t0 = time.perf_counter()
    try:
        out = convert.task_from_goal(goal, robot_model)
    except TaskError as exc:
        out = exc
    return out, time.perf_counter() - t0


def expect_code(goal, code):
    out, seconds = answer(goal)
    assert isinstance(out, TaskError), f'passed validation, expected {code}'
    assert out.code is code, (out.code, out.message)
    assert out.message and len(out.message) <= convert.MESSAGE_LIMIT, out.message
    assert seconds < ANSWER_BOUND_S, seconds
    return out


STATE_FIELDS = ('initial_qpos', 'initial_qvel', 'goal_qpos', 'goal_qvel')
EXTREMES = (1e308, -1e308, sys.float_info.max, -sys.float_info.max, math.inf, -math.inf,
            math.nan, 5e-324, -5e-324, sys.float_info.min, 0.0, -0.0)


def assert_within_limits(task, solver, model):
    """Every quantity of a validated task inside the documented bounds (``limits``)."""
    for what, q, v in (('initial', task.initial_qpos, task.initial_qvel),
                       ('goal', task.goal_qpos, task.goal_qvel)):
        assert q.shape == (model.nq_mj,) and v.shape == (model.nv_mj,)
        if what == 'initial':
            assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
        assert not np.any(np.isinf(q)) and not np.any(np.isinf(v))
        ix, iz, ith = model.root_qposadr
        with np.errstate(invalid='ignore'):
            assert not abs(q[ix]) > limits.MAX_ROOT_X, (what, q)
            height = model.root_body_pos[1] + q[iz]
            lowest = -abs(task.terrain.amplitude) if task.terrain.kind == 'sinusoid' else 0.0
            assert not height > limits.MAX_ROOT_HEIGHT, (what, q)
            assert not height < lowest - limits.MAX_START_PENETRATION, (what, q)
            assert not abs(q[ith]) > limits.MAX_HINGE_ANGLE, (what, q)
            for j, adr in enumerate(model.joint_qposadr):
                lo, hi = model.joint_range[j] if model.joint_limited[j] else (
                    -limits.MAX_HINGE_ANGLE, limits.MAX_HINGE_ANGLE)
                assert not (q[adr] < lo - 1e-9 or q[adr] > hi + 1e-9), (what, j, q)
            linear = set(int(d) for d in model.root_dofadr[:2])
            for k, value in enumerate(v):
                bound = (limits.MAX_LINEAR_VELOCITY if k in linear
                         else limits.MAX_ANGULAR_VELOCITY)
                assert not abs(value) > bound, (what, k, v)
    assert limits.MIN_FINAL_TIME <= task.t_min <= task.t_max <= limits.MAX_FINAL_TIME
    assert abs(task.terrain.amplitude) <= limits.MAX_TERRAIN_AMPLITUDE
    assert (limits.MIN_TERRAIN_WAVELENGTH <= task.terrain.wavelength
            <= limits.MAX_TERRAIN_WAVELENGTH)
    for name in SOLVER_SETTINGS:          # every setting a value of its type in its range
        assert coerce(name, getattr(solver, name)) == getattr(solver, name), name
    h = 0.5 * (task.t_min + task.t_max) / ((solver.nodes - 1) * solver.substeps)
    assert h <= limits.MAX_SUBSTEP
    linear = set(int(d) for d in model.root_dofadr[:2])
    angular = [k for k in range(model.nv_mj) if k not in linear]
    assert np.max(np.abs(task.initial_qvel[angular])) * h <= limits.MAX_SUBSTEP_ROTATION
    assert len(task.name) <= limits.MAX_ID_LENGTH


# ------------------------------------------------------------------------------------------------
# bounded work (point 2)
# ------------------------------------------------------------------------------------------------
def test_oversized_goals_are_rejected_at_once_with_their_code():
    """100 000 unknown overrides (the goal that held the server 12 s), megabyte strings and
    million-entry arrays: each rejected well under a second, before anything is parsed."""
    many = [KeyValue(key=f'no_such_setting_{k}', value='1') for k in range(100_000)]
    goal = base_goal()
    goal.solver_overrides = many
    err = expect_code(goal, Outcome.INVALID_SOLVER_OVERRIDE)
    assert str(limits.MAX_SOLVER_OVERRIDES) in err.message
    t0 = time.perf_counter()
    for _ in range(10):
        answer(goal)
    assert (time.perf_counter() - t0) / 10 < 0.05          # "well under 1 s"
    huge = 'x' * 1_000_000
    expect_code(base_goal(request_id=huge), Outcome.INVALID_TASK)
    expect_code(base_goal(robot=huge), Outcome.UNKNOWN_ROBOT)
    expect_code(base_goal(terrain=[huge, 0.0, 1.0]), Outcome.UNKNOWN_TERRAIN)
    expect_code(base_goal(overrides=[(huge, '1')]), Outcome.INVALID_SOLVER_OVERRIDE)
    expect_code(base_goal(overrides=[('nodes', huge)]), Outcome.INVALID_SOLVER_OVERRIDE)
    million = array.array('d', bytes(8 * 1_000_000))
    for field in STATE_FIELDS:
        err = expect_code(base_goal(**{field: million}), Outcome.INVALID_STATE)
        assert '1000000 entries' in err.message
    # the limits themselves pass
    names = sorted(SOLVER_SETTINGS)
    assert len(names) <= limits.MAX_SOLVER_OVERRIDES
    assert max(map(len, names)) <= limits.MAX_OVERRIDE_KEY_LENGTH
    out, _ = answer(base_goal(request_id='i' * limits.MAX_ID_LENGTH,
                              overrides=[('nodes', ' ' * (limits.MAX_OVERRIDE_VALUE_LENGTH - 1)
                                          + '5')]))
    assert not isinstance(out, TaskError), out.message


def test_did_you_mean_runs_once_per_mapping_of_any_size():
    """The close-match search of unknown settings is one search, whatever the number of
    unknown keys (the settings parser and the task-file path)."""
    unknown = {f'nodez{k}': 1 for k in range(100_000)}
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match='and 99995 more') as info:
        SolverSettings.from_dict(unknown)
    assert time.perf_counter() - t0 < 0.5
    assert 'did you mean nodes' in str(info.value)
    d = dict(base_task(), solver=unknown)
    with pytest.raises(TaskError) as info:
        task_from_dict(d, robot_model)
    assert info.value.code is Outcome.INVALID_SOLVER_OVERRIDE


# ------------------------------------------------------------------------------------------------
# bounded quantities (point 3)
# ------------------------------------------------------------------------------------------------
def _edit(field, index, value):
    def change(spec):
        spec[field] = list(spec[field]) or [0.0] * 4
        spec[field][index] = value
    return change


def _set(**fields):
    return lambda spec: spec.update(fields)


HUGE_CASES = {
    'initial x': (_edit('initial_qpos', 0, 1e308), Outcome.INVALID_STATE),
    'initial x -1e308': (_edit('initial_qpos', 0, -1e308), Outcome.INVALID_STATE),
    'initial x 100.1 m': (_edit('initial_qpos', 0, 100.1), Outcome.INVALID_STATE),
    'initial z': (_edit('initial_qpos', 1, 1e308), Outcome.INVALID_STATE),
    'initial z 10 m up': (_edit('initial_qpos', 1, 9.2), Outcome.INVALID_STATE),
    'initial z -1e308': (_edit('initial_qpos', 1, -1e308), Outcome.INVALID_STATE),
    'initial pitch': (_edit('initial_qpos', 2, 1e308), Outcome.INVALID_STATE),
    'initial pitch 13 rad': (_edit('initial_qpos', 2, 13.0), Outcome.INVALID_STATE),
    'initial knee': (_edit('initial_qpos', 3, 1e308), Outcome.GOAL_OUTSIDE_LIMITS),
    'initial x velocity': (_edit('initial_qvel', 0, 1e308), Outcome.INVALID_STATE),
    'initial z velocity': (_edit('initial_qvel', 1, -1e308), Outcome.INVALID_STATE),
    'initial pitch rate': (_edit('initial_qvel', 2, 1e308), Outcome.INVALID_STATE),
    'initial knee rate': (_edit('initial_qvel', 3, 100.5), Outcome.INVALID_STATE),
    'goal x': (_edit('goal_qpos', 0, 1e308), Outcome.INVALID_STATE),
    'goal z': (_edit('goal_qpos', 1, -1e308), Outcome.INVALID_STATE),
    'goal pitch': (_edit('goal_qpos', 2, -1e308), Outcome.INVALID_STATE),
    'goal knee': (_edit('goal_qpos', 3, 1e308), Outcome.GOAL_OUTSIDE_LIMITS),
    'goal x velocity': (_edit('goal_qvel', 0, 1e308), Outcome.INVALID_STATE),
    'goal knee rate': (_edit('goal_qvel', 3, -1e308), Outcome.INVALID_STATE),
    'horizon max': (_set(max=1e308), Outcome.INVALID_HORIZON),
    'horizon both': (_set(min=1e308, max=1e308), Outcome.INVALID_HORIZON),
    'horizon max 61 s': (_set(max=61.0), Outcome.INVALID_HORIZON),
    'horizon subnormal': (_set(min=5e-324, max=5e-324), Outcome.INVALID_HORIZON),
    'horizon min 1 ms': (_set(min=1e-3), Outcome.INVALID_HORIZON),
    'substeps of 75 ms': (_set(min=2.0, max=4.0), Outcome.INVALID_HORIZON),   # 5 nodes x 10
    'knee turning 0.56 rad a substep': (_edit('initial_qvel', 3, 30.0), Outcome.INVALID_STATE),
    'amplitude': (_set(terrain=['sinusoid', 1e308, 1.0]), Outcome.UNKNOWN_TERRAIN),
    'amplitude -1e308': (_set(terrain=['sinusoid', -1e308, 1.0]), Outcome.UNKNOWN_TERRAIN),
    'amplitude 1.5 m': (_set(terrain=['sinusoid', 1.5, 1.0]), Outcome.UNKNOWN_TERRAIN),
    'wavelength': (_set(terrain=['sinusoid', 0.05, 1e308]), Outcome.UNKNOWN_TERRAIN),
    'wavelength subnormal': (_set(terrain=['sinusoid', 0.0, 5e-324]), Outcome.UNKNOWN_TERRAIN),
    'wavelength 1 cm': (_set(terrain=['sinusoid', 0.0, 0.01]), Outcome.UNKNOWN_TERRAIN),
}
HUGE_OVERRIDES = ('nodes', 'substeps', 'seed', 'w_px', 'w_ep', 'delta0', 'time_limit_s',
                  'max_iterations', 'friction', 'clarabel_tol', 'dilation_max', 'w_torque')


@pytest.mark.parametrize('case', sorted(HUGE_CASES))
def test_huge_quantities_never_pass_validation(case):
    """+-1e308 (and values just past a bound) in each physical field get the field's code."""
    change, code = HUGE_CASES[case]
    spec = base_spec('monopod')
    change(spec)
    expect_code(build_goal(spec), code)


@pytest.mark.parametrize('value', ['1e308', '-1e308', '1.7976931348623157e308', 'inf', 'nan',
                                   '9' * 200, '1e-320'])
def test_huge_solver_overrides_are_rejected(value):
    for name in HUGE_OVERRIDES:
        if value == '1e-320' and SOLVER_SETTINGS[name].lo <= 1e-320:
            continue          # a subnormal in range (friction 1e-320 is a valid friction)
        expect_code(base_goal(overrides=[(name, value)]), Outcome.INVALID_SOLVER_OVERRIDE)


def test_the_bounds_themselves_pass():
    """Goals at the bounds are valid: the limits are inclusive and documented."""
    model = robot_model('monopod')
    z0 = float(model.root_body_pos[1])
    # positions and velocities at their bounds, on a horizon short enough for those velocities
    spec = base_spec('monopod')
    spec['initial_qpos'] = [-limits.MAX_ROOT_X, limits.MAX_ROOT_HEIGHT - z0,
                            limits.MAX_HINGE_ANGLE, 0.0]
    spec['initial_qvel'] = [limits.MAX_LINEAR_VELOCITY, -limits.MAX_LINEAR_VELOCITY,
                            limits.MAX_ANGULAR_VELOCITY, -limits.MAX_ANGULAR_VELOCITY]
    spec['goal_qpos'] = [limits.MAX_ROOT_X, math.nan, -limits.MAX_HINGE_ANGLE, math.nan]
    spec['goal_qvel'] = [math.nan, 0.0, -limits.MAX_ANGULAR_VELOCITY, math.nan]
    spec['min'] = spec['max'] = limits.MIN_FINAL_TIME
    cases = [dict(spec)]
    # the longest horizon, on enough nodes x substeps; the terrain's bounds
    for amplitude, wavelength in ((limits.MAX_TERRAIN_AMPLITUDE, limits.MIN_TERRAIN_WAVELENGTH),
                                  (-limits.MAX_TERRAIN_AMPLITUDE,
                                   limits.MAX_TERRAIN_WAVELENGTH)):
        spec = base_spec('monopod')
        spec['initial_qpos'][1] += limits.MAX_TERRAIN_AMPLITUDE + 0.01
        spec['terrain'] = ['sinusoid', amplitude, wavelength]
        spec['min'], spec['max'] = limits.MIN_FINAL_TIME, limits.MAX_FINAL_TIME
        spec['overrides'] = [('nodes', '50'), ('substeps', '10')]         # 61 ms substeps
        cases.append(spec)
    # the fastest joint for the longest substep
    spec = base_spec('monopod')
    spec['min'] = spec['max'] = 1.0
    spec['overrides'] = [('nodes', '5'), ('substeps', '4')]                 # 1/16 s
    spec['initial_qvel'] = [0.0, 0.0, 0.0, limits.MAX_SUBSTEP_ROTATION / limits.MAX_SUBSTEP]
    cases.append(spec)
    for spec in cases:
        out, seconds = answer(build_goal(spec))
        assert not isinstance(out, TaskError), out.message
        assert_within_limits(*out)
        assert seconds < ANSWER_BOUND_S


def test_a_valid_goal_whose_naive_guess_overflows_ends_in_numerical_error():
    """At the bounds (1 m amplitude, 5 cm wavelength, 60 s on 49 intervals) the naive guess's
    node states overflow: the solve answers NUMERICAL_ERROR with the reason, without raising and
    without an SCP iteration, and the message says so (UNKNOWN is for bugs only)."""
    from ciscvx_core.pipeline import solve
    q0 = [float(v) for v in robot_model('monopod').default_qpos]
    q0[1] += limits.MAX_TERRAIN_AMPLITUDE + 0.01
    d = {'robot': 'monopod', 'initial': {'qpos': q0},
         'terrain': {'type': 'sinusoid', 'amplitude': limits.MAX_TERRAIN_AMPLITUDE,
                     'wavelength': limits.MIN_TERRAIN_WAVELENGTH},
         'goal': {'qpos': [q0[0] + 0.2, None, None, None]},
         'horizon': {'min': limits.MIN_FINAL_TIME, 'max': limits.MAX_FINAL_TIME},
         'solver': {'nodes': 50, 'substeps': 10}}
    task, solver, model = task_from_dict(d, lambda name, s: robot_model(name))
    res = solve(task, solver, model=model)
    assert res.status is Outcome.NUMERICAL_ERROR and not res.valid
    assert res.iterations == 0 and 'initial guess has non-finite values in Xm' in res.message
    assert not res.verification.passed
    msg = convert.plan_to_msg(res, 'overflow')        # the answer a client gets
    assert not msg.valid and msg.status == convert.codes(Outcome.NUMERICAL_ERROR)[0]
    assert msg.error_code.value == convert.codes(Outcome.NUMERICAL_ERROR)[1]


# ------------------------------------------------------------------------------------------------
# nesting and other exceptions (point 3: UNKNOWN is for bugs only)
# ------------------------------------------------------------------------------------------------
def base_task(robot='monopod'):
    q0 = [float(v) for v in robot_model(robot).default_qpos]
    return {'robot': robot, 'terrain': {'type': 'flat'}, 'initial': {'qpos': q0},
            'goal': {'qpos': [q0[0] + 0.2] + [None] * (len(q0) - 1)},
            'horizon': {'min': 0.5, 'max': 1.0}, 'solver': {'nodes': 5}}


def nested(depth, leaf=1.0, kind=list):
    value = leaf
    for _ in range(depth):
        value = [value] if kind is list else {'a': value}
    return value


def test_nested_override_values_are_invalid_solver_overrides():
    """2000 opening brackets (the RecursionError of the report) and nested YAML text in an
    override: INVALID_SOLVER_OVERRIDE; the settings parser reads no YAML."""
    for value in ('[' * 2000, '[' * 200, '[' * 100 + ']' * 100, '{a: ' * 60 + '1' + '}' * 60,
                  '[1, [2]]', '!!python/object:os.system', '&a [*a]'):
        err = expect_code(base_goal(overrides=[('nodes', value)]),
                          Outcome.INVALID_SOLVER_OVERRIDE)
        assert 'Traceback' not in err.message


@pytest.mark.parametrize('place', ['solver', 'qpos', 'qvel', 'goal', 'horizon', 'terrain',
                                   'robot', 'name', 'unknown', 'task'])
def test_deeply_nested_task_mappings_are_task_errors(place):
    """A mapping nested 10 000 levels (deeper than any repr or YAML parser can go) in any
    field: a TaskError with a task code, never RecursionError."""
    deep = nested(10_000)
    d = base_task()
    if place == 'solver':
        d['solver'] = {'nodes': deep}
    elif place == 'qpos':
        d['initial']['qpos'] = [deep] * 4
    elif place == 'qvel':
        d['initial']['qvel'] = deep
    elif place == 'goal':
        d['goal'] = nested(10_000, kind=dict)
    elif place == 'horizon':
        d['horizon']['min'] = deep
    elif place == 'terrain':
        d['terrain'] = {'type': 'sinusoid', 'amplitude': deep}
    elif place in ('robot', 'name'):
        d[place] = deep
    elif place == 'unknown':
        d[(((1,),),)] = deep
    else:
        d = deep
    with pytest.raises(TaskError) as info:
        task_from_dict(d, robot_model)
    assert info.value.code.kind == 'task' and len(info.value.message) <= convert.MESSAGE_LIMIT


@pytest.mark.parametrize('text', [
    'solver: {nodes: ' + '[' * 600 + '}\n',
    'solver:\n  nodes: ' + '[' * 600 + ']' * 600 + '\n',
    'initial: {qpos: ' + '[' * 600 + ']' * 600 + '}\n',
    '- ' * 600 + '1\n',
    'name: ' + '{a: ' * 600 + '1' + '}' * 600 + '\n',
    'robot: monopod\nsolver: {nodes: ' + '9' * 5000 + '}\n',     # no int of 4300+ digits
    'robot: monopod\nname: 2001-13-01\n',                          # no such date
])
def test_task_files_nested_too_deeply_are_invalid_tasks(tmp_path, text):
    """Nesting deeper than the YAML parser goes (it raises RecursionError at about 500
    levels) and values YAML cannot build: INVALID_TASK."""
    path = tmp_path / 'task.yaml'
    path.write_text(text)
    with pytest.raises(TaskError) as info:
        load_task_file(str(path), robot_model)
    assert info.value.code is Outcome.INVALID_TASK, info.value.message


@pytest.mark.parametrize('where, code', [
    ('solver: {nodes: %s}', Outcome.INVALID_SOLVER_OVERRIDE),
    ('initial: {qpos: [%s, 0, 0, 0]}', Outcome.INVALID_STATE),
    ('horizon: {min: %s, max: 1}', Outcome.INVALID_HORIZON),
    ('terrain: {type: sinusoid, amplitude: %s}', Outcome.UNKNOWN_TERRAIN),
    ('name: %s', Outcome.INVALID_TASK),
])
def test_task_files_nested_as_deep_as_yaml_goes_are_task_errors(tmp_path, where, code):
    """300 levels parse; what validation makes of them is a TaskError with the field's
    code (its message cut, never a RecursionError of a repr)."""
    d = base_task()
    text = yaml.safe_dump({k: v for k, v in d.items() if k not in where.split(':')[0]})
    path = tmp_path / 'task.yaml'
    path.write_text(text + where % ('[' * 300 + '1' + ']' * 300) + '\n')
    with pytest.raises(TaskError) as info:
        load_task_file(str(path), robot_model)
    assert info.value.code is code, info.value.message
    assert len(info.value.message) <= convert.MESSAGE_LIMIT


# ------------------------------------------------------------------------------------------------
# property-based: the message path
# ------------------------------------------------------------------------------------------------
MAGNITUDES = st.one_of(st.sampled_from(EXTREMES), st.floats(allow_subnormal=True),
                       st.floats(-150.0, 150.0), st.floats(-1e-3, 1e-3))
TEXT = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
               max_size=20)
NUMERIC_SETTINGS = sorted(n for n, s in SOLVER_SETTINGS.items() if s.type is not bool)
NUMBER_TEXT = st.one_of(
    st.sampled_from(['1e308', '-1e308', 'inf', '-inf', 'nan', '5e-324', '1e-320', '0', '-0',
                     '1e999', '0x10', '1_000', ' 7 ', '']),
    MAGNITUDES.map(repr), st.integers(-10 ** 30, 10 ** 30).map(str))
NESTING = st.integers(1, 3000).flatmap(lambda k: st.sampled_from(
    ['[' * k, '[' * k + ']' * k, '{a: ' * k, '- ' * k + '1']))
LONG_TEXT = st.integers(1, 3000).map(lambda k: 'x' * k)


@st.composite
def override_lists(draw):
    """Solver overrides: valid ones, numbers at the float limits, nesting, long keys and values,
    unknown keys; now and then more than the limit allows."""
    one = st.one_of(
        st.sampled_from([('nodes', '5'), ('substeps', '4'), ('max_iterations', '2'),
                         ('seed', '3'), ('refine_modes', 'false'), ('friction', '0.8')]),
        st.tuples(st.sampled_from(NUMERIC_SETTINGS), NUMBER_TEXT),
        st.tuples(st.sampled_from(NUMERIC_SETTINGS), st.one_of(NESTING, LONG_TEXT)),
        st.tuples(st.one_of(TEXT, LONG_TEXT, NESTING), st.just('1')))
    overrides = draw(st.lists(one, max_size=6))
    if draw(st.integers(0, 9)) == 0:
        overrides = overrides * draw(st.integers(11, 200))       # also past the count limit
    return overrides


def _state_vector(draw, values):
    """``values`` with some entries at the float limits, or of a wrong (possibly huge)
    length."""
    how = draw(st.sampled_from(['entries', 'entries', 'length', 'huge']))
    values = list(values)
    if how == 'entries':
        values = values or [0.0] * 4
        for k in draw(st.lists(st.integers(0, len(values) - 1), min_size=1, max_size=3)):
            values[k] = draw(MAGNITUDES)
    elif how == 'length':
        values = draw(st.lists(MAGNITUDES, max_size=12))
    else:
        return array.array('d', bytes(8 * draw(st.integers(10, 10 ** 6))))
    return values


GOAL_PARTS = ('robot', 'request_id', 'horizon', 'terrain', 'overrides') + STATE_FIELDS


@st.composite
def generated_goals(draw):
    """A valid goal of a random robot with up to three parts changed: robot names, request ids
    and terrain types of any length, numbers at the float limits in every numeric field,
    vectors of wrong or huge length, override lists of :func:`override_lists`."""
    robot = draw(st.sampled_from(ROBOT_NAMES))
    spec = base_spec(robot)
    parts = draw(st.sets(st.sampled_from(GOAL_PARTS), max_size=3))
    if 'robot' in parts:
        spec['robot'] = draw(st.one_of(st.sampled_from(['', 'hexapod', f' {robot} ',
                                                        robot.upper()] + list(ROBOT_NAMES)),
                                       TEXT, LONG_TEXT))
    if 'request_id' in parts:
        spec['request_id'] = draw(st.one_of(TEXT, LONG_TEXT))
    for field in STATE_FIELDS:
        if field in parts:
            spec[field] = _state_vector(draw, spec[field])
    if 'horizon' in parts:
        spec['min'], spec['max'] = draw(st.one_of(
            st.tuples(MAGNITUDES, MAGNITUDES),
            st.lists(st.floats(0.0, 70.0), min_size=2, max_size=2).map(sorted)))
    if 'terrain' in parts:
        kind = draw(st.one_of(st.sampled_from(['flat', 'sinusoid', 'Sinusoid ', '', 'stairs']),
                              TEXT, LONG_TEXT))
        amplitude = draw(st.one_of(MAGNITUDES, st.floats(-1.2, 1.2)))
        wavelength = draw(st.one_of(MAGNITUDES, st.floats(0.0, 1200.0)))
        spec['terrain'] = [kind, amplitude, wavelength]
        q0 = spec['initial_qpos']
        if kind.strip().lower() == 'sinusoid' and math.isfinite(amplitude) and \
                isinstance(q0, list) and len(q0) > 1 and draw(st.booleans()):
            q0[1] += min(abs(amplitude), 5.0) + 0.01       # lift the start onto the terrain
    if 'overrides' in parts:
        spec['overrides'] = draw(override_lists())
    return spec


def test_generated_goals_end_valid_or_with_a_task_code_in_bounded_time():
    """Every generated GoalState: a valid (Task, settings) inside the limits, or a TaskError
    with a task code; never another exception; the slowest answer under 1 s."""
    slowest, seen = [0.0, None], {}

    @examples(EXAMPLES['goals'])
    @given(spec=generated_goals())
    def check(spec):
        out, seconds = answer(build_goal(spec))
        if seconds > slowest[0]:
            slowest[:] = [seconds, out]
        if isinstance(out, TaskError):
            assert isinstance(out.code, Outcome) and out.code.kind == 'task', out.code
            assert convert.codes(out.code)[1] != 200         # never ErrorCode UNKNOWN
            assert out.message and len(out.message) <= convert.MESSAGE_LIMIT, out.message
            seen[out.code] = seen.get(out.code, 0) + 1
        else:
            assert_within_limits(*out)
            seen['valid'] = seen.get('valid', 0) + 1

    check()
    assert slowest[0] < ANSWER_BOUND_S, slowest
    # the generator reaches the classes it is meant to (a weak check that it is not degenerate)
    assert seen.get('valid', 0) >= 10 and len(seen) >= 6, seen


# ------------------------------------------------------------------------------------------------
# property-based: the task-file path
# ------------------------------------------------------------------------------------------------
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(), MAGNITUDES, TEXT,
                    st.integers(10 ** 300, 10 ** 400))
DEEP = st.integers(1, 3000).map(nested)


TASK_PARTS = ('qpos', 'qvel', 'goal_qpos', 'goal_qvel', 'horizon', 'terrain', 'solver',
              'name', 'robot')


@st.composite
def generated_tasks(draw):
    """A valid task mapping with up to three parts changed: numbers at the float limits, deep
    nesting and wrong types in each field, huge integers, oversized vectors and solver
    sections."""
    robot = draw(st.sampled_from(ROBOT_NAMES))
    d = base_task(robot)
    junk = st.one_of(SCALARS, DEEP, st.lists(SCALARS, max_size=3))
    parts = draw(st.sets(st.sampled_from(TASK_PARTS), max_size=3))
    nq = len(d['initial']['qpos'])
    for part, section, key in (('qpos', 'initial', 'qpos'), ('qvel', 'initial', 'qvel'),
                               ('goal_qpos', 'goal', 'qpos'), ('goal_qvel', 'goal', 'qvel')):
        if part not in parts:
            continue
        how = draw(st.sampled_from(['entries', 'entries', 'junk', 'huge']))
        if how == 'entries':
            values = list(d[section].get(key) or [0.0] * nq)
            for k in draw(st.lists(st.integers(0, nq - 1), min_size=1, max_size=2)):
                values[k] = draw(st.one_of(MAGNITUDES, SCALARS, DEEP))
        elif how == 'junk':
            values = draw(junk)
        else:
            values = [0.0] * draw(st.integers(10, 10 ** 5))
        d[section][key] = values
    if 'horizon' in parts:
        d['horizon'] = {'min': draw(st.one_of(MAGNITUDES, junk)),
                        'max': draw(st.one_of(MAGNITUDES, junk))}
    if 'terrain' in parts:
        d['terrain'] = {'type': draw(st.sampled_from(['flat', 'sinusoid'])),
                        'amplitude': draw(st.one_of(MAGNITUDES, junk)),
                        'wavelength': draw(st.one_of(MAGNITUDES, junk))}
    if 'solver' in parts:
        d['solver'] = draw(st.one_of(
            st.dictionaries(st.one_of(st.sampled_from(NUMERIC_SETTINGS), TEXT),
                            st.one_of(MAGNITUDES, junk), max_size=4),
            st.integers(65, 10 ** 4).map(lambda n: {f'{k}': 1 for k in range(n)})))
    if 'name' in parts:
        d['name'] = draw(st.one_of(TEXT, LONG_TEXT, junk))
    if 'robot' in parts:
        d['robot'] = draw(st.one_of(junk, LONG_TEXT))
    return d


def test_generated_task_mappings_end_valid_or_with_a_task_code():
    slowest = [0.0]

    @examples(EXAMPLES['tasks'])
    @given(d=generated_tasks())
    def check(d):
        t0 = time.perf_counter()
        try:
            out = task_from_dict(d, robot_model)
        except TaskError as exc:
            assert isinstance(exc.code, Outcome) and exc.code.kind == 'task', exc.code
            assert exc.message and len(exc.message) <= convert.MESSAGE_LIMIT, exc.message
        else:
            assert_within_limits(*out)
        slowest[0] = max(slowest[0], time.perf_counter() - t0)

    check()
    assert slowest[0] < ANSWER_BOUND_S, slowest


# ------------------------------------------------------------------------------------------------
# the shipped tasks and the docs
# ------------------------------------------------------------------------------------------------
TASK_FILES = sorted(p for p in glob.glob(os.path.join(REPO, 'config', '*.yaml'))
                    if os.path.basename(p) not in ('planner.yaml', 'tracker.yaml')
                    and not os.path.basename(p).startswith('library_'))   # grid files


@pytest.mark.parametrize('path', TASK_FILES, ids=os.path.basename)
def test_every_shipped_task_file_passes_validation(path):
    """Each shipped task passes, as a file and as the GoalState the demo sends, inside the
    documented limits."""
    task, solver, model = load_task_file(path, robot_model)
    assert_within_limits(task, solver, model)
    task2, solver2, model2 = convert.task_from_goal(convert.goal_from_task_file(path, 'demo'),
                                                    robot_model)
    assert solver2 == solver
    assert_within_limits(task2, solver2, model2)


def test_the_docs_list_every_limit_with_its_value():
    """``docs/reliability.md``'s limits table is the code's: one row per ``limits.LIMITS``
    entry, naming the constant and its value."""
    text = open(os.path.join(REPO, 'docs', 'reliability.md')).read()
    rows = {line.split('|')[1].strip(' `'): line for line in text.splitlines()
            if line.startswith('| `MAX_') or line.startswith('| `MIN_')}
    assert sorted(rows) == sorted(name for name, _, _ in limits.LIMITS)
    for name, _, code in limits.LIMITS:
        cells = [c.strip() for c in rows[name].split('|')]
        assert cells[2] == limits.limit_text(name), (name, cells)
        for one in code.split('/'):
            assert f'`{one.strip()}`' in rows[name], (name, code)


def test_robot_models_are_kept_for_the_last_few_contact_settings_only():
    """Goals that each override the friction do not grow the model cache without bound: the
    last ``MODEL_CACHE_SIZE`` (robot, friction, restitution) are kept, the oldest rebuilt."""
    from ciscvx_core import pipeline
    n = pipeline.MODEL_CACHE_SIZE
    models = [robot_model('monopod', SolverSettings(friction=0.3 + 0.01 * i))
              for i in range(n + 1)]
    assert len(pipeline._MODELS) <= n
    assert robot_model('monopod', SolverSettings(friction=0.3 + 0.01 * n)) is models[-1]
    assert robot_model('monopod', SolverSettings(friction=0.3)) is not models[0]
    assert robot_model('monopod', SolverSettings(friction=0.3)).mu == pytest.approx(0.3)
