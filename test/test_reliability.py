"""Reliability of the nodes (issue 8): bad input, failed solves, cancel and overload never take a
node down or lose a result.

* Property-based (hypothesis) malformed ``GoalState`` messages, sent as action goals and on
  ``~/goal`` to an in-process planner: each is answered with its ``ErrorCode`` and a readable
  message, nothing is solved or published, the node keeps serving, and RSS does not grow across
  repeated rounds of them.
* Property-based malformed task mappings and task files (``ciscvx_core.io.tasks``): a
  ``TaskError`` with a known code, never another exception; the field-level ones, converted to a
  GoalState, get the same ErrorCode from the planner.
* A burst of concurrent goals from several clients under each goal policy; cancel latency against
  the measured SCP iteration time; a result delivered after a solve longer than the action
  server's result timeout.
* Solves forced to fail (a Clarabel iteration limit that is a valid override; NaN, a floating-point
  error and an exception injected into the linearization in-process): status, best iterate and
  violation report; the plan published with ``valid`` false.
* The tracker: malformed plans rejected (clear log, one REJECTED TrackingState, no replay);
  divergence detected (MuJoCo warnings, non-finite state).
* Determinism: the same goal and seed give bitwise the same plan, whatever ran in between.

Hypothesis runs under the settings profile ``CISCVX_HYPOTHESIS_PROFILE`` (default ``ci``:
derandomized, no example database, modest example counts; ``thorough`` for a long local run).
Solves are the tiny ones of test_planner_node (monopod, 5 nodes, 4 substeps).
"""
import dataclasses
import gc
import math
import os
import threading
import time

import numpy as np
import pytest
from ciscvx_interfaces.msg import ErrorCode, GoalState, Plan, TrackingState
from diagnostic_msgs.msg import KeyValue
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from ciscvx_core.outcome import Outcome
from ciscvx_ros import convert, qos
from test_planner_node import LONG, SOLVER, Client, goal_msg, subscribe
from test_tracker_node import Rig, standing_plan

# ------------------------------------------------------------------------------------------------
# hypothesis profiles
# ------------------------------------------------------------------------------------------------
settings.register_profile(
    'ci', max_examples=30, deadline=None, derandomize=True, database=None, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.filter_too_much])
settings.register_profile('thorough', parent=settings.get_profile('ci'), max_examples=500,
                          derandomize=False)
PROFILE = settings.get_profile(os.environ.get('CISCVX_HYPOTHESIS_PROFILE', 'ci'))
SCALE = PROFILE.max_examples / 30.0          # example counts below scale with the profile


def examples(n):
    return settings(PROFILE, max_examples=max(1, int(round(n * SCALE))))


# ------------------------------------------------------------------------------------------------
# shared helpers
# ------------------------------------------------------------------------------------------------
VALIDATION_CODES = {ErrorCode.UNKNOWN_ROBOT, ErrorCode.UNKNOWN_TERRAIN, ErrorCode.INVALID_STATE,
                    ErrorCode.GOAL_OUTSIDE_LIMITS, ErrorCode.INVALID_HORIZON,
                    ErrorCode.INVALID_SOLVER_OVERRIDE}
ALL_CODES = set(convert.ERROR_NAMES)
ABORTED, CANCELED_STATUS = 6, 5      # action_msgs/GoalStatus
QUICK = dict(max_iterations=2)       # a solve of ~0.1 s (it ends NOT_CONVERGED; that is fine)
PLAN_LOG = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def monopod():
    from ciscvx_core.pipeline import robot_model
    return robot_model('monopod')


def knee_range():
    m = monopod()
    j = list(m.joint_names_hinge).index('knee')
    return float(m.joint_range[j][0]), float(m.joint_range[j][1])


class RecordingPlanner:
    """A PlannerNode subclass (made on first use, after rclpy is imported) that records the
    order in which goals were taken by the scheduler's policy (``submitted``), the answers of
    each request id (``answers``), and, at each cancel request, the running job's last
    iteration; nothing else changes."""

    _cls = None

    @classmethod
    def make(cls, ros, **extra):
        from rclpy.parameter import Parameter
        from ciscvx_ros.planner import PlannerNode
        if cls._cls is None:
            class _Recording(PlannerNode):
                def __init__(self, *a, **kw):
                    self.submitted, self.cancels, self.finished = [], [], {}
                    self.answers = {}
                    super().__init__(*a, **kw)
                    submit = self.scheduler.submit

                    def recording_submit(job):     # the intake thread calls this
                        err = submit(job)
                        if err is None:
                            self.submitted.append(job.request_id)
                        return err
                    self.scheduler.submit = recording_submit

                def _answer(self, job, result):
                    self.answers.setdefault(job.request_id, []).append(
                        result.error_code.value)
                    return super()._answer(job, result)

                def _on_cancel(self, goal_handle):
                    running = self.scheduler.running
                    self.cancels.append((time.monotonic(),
                                         running.request_id if running else None,
                                         running.iteration if running else None))
                    return super()._on_cancel(goal_handle)

                def _solve(self, job):
                    try:
                        return super()._solve(job)
                    finally:
                        self.finished[job.request_id] = time.monotonic()
            cls._cls = _Recording
        overrides = [Parameter('robots', value=['monopod']),
                     Parameter('preload_terrains', value=['flat'])]
        overrides += [Parameter('solver.' + k, value=v) for k, v in SOLVER.items()]
        overrides += [Parameter(k, value=v) for k, v in extra.items()]
        return ros.add(cls._cls(context=ros.context, parameter_overrides=overrides))


SafeClient = Client   # test_planner_node's Client already uses SafeActionClient


@pytest.fixture
def clients(ros):
    made = []

    def make(name='client'):
        c = SafeClient(ros, name)
        made.append(c)
        return c
    yield make
    for c in made:
        c.close()


def plan_log(ros, name='plan_log'):
    """Every Plan published on /planner/plan (deep reliable queue: none is missed)."""
    return subscribe(ros, name, Plan, '/planner/plan', PLAN_LOG)


def plan_answers(ros, name='plan_answers'):
    """(request_id, status, error code, valid, has trajectory) of every Plan on /planner/plan
    (deep reliable queue), kept small: no message is retained."""
    node = ros.node(name)
    got = []
    node.create_subscription(
        Plan, '/planner/plan', lambda p: got.append((p.request_id, p.status, p.error_code.value,
                                                     p.valid, len(p.joint_trajectory.points))),
        PLAN_LOG)
    return got


def check_never_valid_unless_converged(plans):
    for p in plans:
        assert p.valid == (p.status == Plan.STATUS_CONVERGED), (p.request_id, p.status_text)
        assert p.valid == (p.error_code.value == ErrorCode.NONE)
        if not p.valid:
            assert p.message, 'a plan that is not valid must say why'


def check_readable(message):
    assert isinstance(message, str) and message.strip(), 'empty error message'
    assert len(message) <= convert.MESSAGE_LIMIT, len(message)
    assert 'Traceback' not in message


def send_concurrently(senders):
    """Call each ``sender()`` from its own thread, released together; returns their values."""
    barrier = threading.Barrier(len(senders))
    out = [None] * len(senders)

    def run(k):
        barrier.wait()
        out[k] = senders[k]()
    threads = [threading.Thread(target=run, args=(k,)) for k in range(len(senders))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10.0)
    return out


def wait_feedback(ros, out, n=1, timeout=60.0):
    assert ros.wait_for(lambda: len(out['feedback']) >= n, timeout), 'no feedback'


def rss_mib():
    import psutil
    gc.collect()
    time.sleep(0.05)
    gc.collect()
    return psutil.Process().memory_info().rss / 2 ** 20


# ------------------------------------------------------------------------------------------------
# malformed GoalState messages
# ------------------------------------------------------------------------------------------------
def base_spec():
    q0 = [float(v) for v in monopod().default_qpos]
    return dict(request_id='', robot='monopod', terrain=['flat', 0.0, 1.0],
                initial_qpos=list(q0), initial_qvel=[], goal_qpos=[q0[0] + 0.2] + [math.nan] * 3,
                goal_qvel=[], min=0.5, max=1.0, overrides=[])


def build_goal(spec):
    g = GoalState(request_id=spec['request_id'], robot=spec['robot'],
                  min_final_time=float(spec['min']), max_final_time=float(spec['max']))
    g.terrain.type, g.terrain.amplitude, g.terrain.wavelength = spec['terrain']
    for field in ('initial_qpos', 'initial_qvel', 'goal_qpos', 'goal_qvel'):
        setattr(g, field, [float(v) for v in spec[field]])
    g.solver_overrides = [KeyValue(key=k, value=v) for k, v in spec['overrides']]
    return g


NON_FINITE = st.sampled_from([math.inf, -math.inf, math.nan])
TEXT = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
               max_size=30)
STATE_FIELDS = ('initial_qpos', 'initial_qvel', 'goal_qpos', 'goal_qvel')


def _bad_robot(draw, spec):
    from ciscvx_core.robots import ROBOT_NAMES
    spec['robot'] = draw(TEXT.filter(lambda s: s.strip() not in ROBOT_NAMES))
    return {ErrorCode.UNKNOWN_ROBOT}


def _bad_terrain_type(draw, spec):
    kind = draw(TEXT.filter(lambda s: s.strip().lower() not in ('', 'flat', 'sinusoid')))
    spec['terrain'] = [kind, 0.0, 1.0]
    return {ErrorCode.UNKNOWN_TERRAIN}


def _bad_sinusoid(draw, spec):
    amp, wl = draw(st.sampled_from([
        (st.floats(-0.1, 0.1), st.floats(max_value=0.0, allow_nan=False)),   # wavelength <= 0
        (st.floats(-0.1, 0.1), NON_FINITE),                                    # wavelength
        (NON_FINITE, st.floats(0.1, 10.0)),                                    # amplitude
    ]))
    spec['terrain'] = ['sinusoid', draw(amp), draw(wl)]
    return {ErrorCode.UNKNOWN_TERRAIN}


def _wrong_length(draw, spec):
    field = draw(st.sampled_from(STATE_FIELDS))
    lo = 0 if field == 'initial_qpos' else 1      # empty: zeros / all free, which is valid
    n = draw(st.integers(lo, 40).filter(lambda k: k != 4))
    spec[field] = draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n))
    return {ErrorCode.INVALID_STATE}


def _non_finite(draw, spec):
    field = draw(st.sampled_from(STATE_FIELDS))
    values = list(spec[field]) or [0.0] * 4
    value = draw(NON_FINITE if field.startswith('initial') else st.sampled_from([math.inf,
                                                                                 -math.inf]))
    values[draw(st.integers(0, len(values) - 1))] = value
    spec[field] = values
    return {ErrorCode.INVALID_STATE}


def _outside_limits(draw, spec):
    lo, hi = knee_range()
    margin = draw(st.floats(1e-6, 100.0))
    field = draw(st.sampled_from(['initial_qpos', 'goal_qpos']))
    if len(spec[field]) == 4:
        spec[field][3] = draw(st.sampled_from([hi + margin, lo - margin]))
    return {ErrorCode.GOAL_OUTSIDE_LIMITS}


def _below_terrain(draw, spec):
    if len(spec['initial_qpos']) == 4:
        spec['initial_qpos'][1] -= draw(st.floats(0.01, 100.0))
    return {ErrorCode.INVALID_STATE}


def _bad_horizon(draw, spec):
    t_min, t_max = draw(st.one_of(
        st.tuples(st.floats(-1e6, 0.0), st.floats(-1e6, 1e6)),                 # min <= 0
        st.floats(1e-3, 100.0).flatmap(
            lambda a: st.tuples(st.just(a), st.floats(-1e6, a, exclude_max=True))),   # max < min
        st.tuples(NON_FINITE, st.floats(0.5, 1.0)),
        st.tuples(st.floats(0.1, 0.5), NON_FINITE)))
    spec['min'], spec['max'] = t_min, t_max
    return {ErrorCode.INVALID_HORIZON}


def _bad_override(draw, spec):
    from ciscvx_core.config import SOLVER_SETTINGS
    names = sorted(SOLVER_SETTINGS)
    ints = [n for n in names if SOLVER_SETTINGS[n].type is int]
    numbers = [n for n in names if SOLVER_SETTINGS[n].type is not bool]
    kind = draw(st.sampled_from(['unknown', 'blank', 'duplicate', 'range', 'text', 'fraction',
                                 'nonfinite', 'huge', 'delta']))
    if kind == 'unknown':
        kv = [(draw(TEXT.filter(lambda s: s.strip() and s.strip() not in SOLVER_SETTINGS)),
               '1')]
    elif kind == 'blank':
        kv = [(draw(st.sampled_from(['', ' ', '\t'])), '1')]
    elif kind == 'duplicate':
        kv = [('nodes', '5'), (' nodes', '5')]
    elif kind == 'range':
        name = draw(st.sampled_from(numbers))
        spec_ = SOLVER_SETTINGS[name]
        if spec_.type is int:
            value = draw(st.one_of(st.integers(int(spec_.hi) + 1, int(spec_.hi) + 10 ** 9),
                                   st.integers(int(spec_.lo) - 10 ** 9, int(spec_.lo) - 1)))
        else:
            value = draw(st.one_of(st.floats(spec_.hi * 1.001 + 1e-9, 1e300),
                                   st.floats(-1e300, spec_.lo - 1e-3 - abs(spec_.lo))))
        kv = [(name, repr(value))]
    elif kind == 'text':
        kv = [(draw(st.sampled_from(names)),
               draw(st.text('abcdefghijklmnopqrstuvwxyz', min_size=1, max_size=12).filter(
                   lambda s: s not in ('true', 'false'))))]
    elif kind == 'fraction':
        kv = [(draw(st.sampled_from(ints)), repr(draw(st.integers(1, 50)) + 0.5))]
    elif kind == 'nonfinite':
        kv = [(draw(st.sampled_from(names)),
               draw(st.sampled_from(['nan', 'inf', '-inf', '.nan', '.inf', '1e999'])))]
    elif kind == 'huge':
        kv = [(draw(st.sampled_from(names)), '9' * draw(st.integers(20, 400)))]
    else:
        kv = [('delta_min', repr(draw(st.floats(1.0, 1e6))))]     # must be < delta0 = 1
    spec['overrides'] = spec['overrides'] + kv
    return {ErrorCode.INVALID_SOLVER_OVERRIDE}


MUTATIONS = (_bad_robot, _bad_terrain_type, _bad_sinusoid, _wrong_length, _non_finite,
             _outside_limits, _below_terrain, _bad_horizon, _bad_override)


@st.composite
def malformed_goals(draw):
    """(GoalState spec, the error codes it may get): a valid goal with 1-3 mutations, each of
    which alone makes it invalid and none of which repairs another."""
    spec = base_spec()
    spec['request_id'] = draw(TEXT)
    expected = set()
    for mutate in draw(st.lists(st.sampled_from(MUTATIONS), min_size=1, max_size=3,
                                unique=True)):
        expected |= mutate(draw, spec)
    return spec, expected


@st.composite
def junk_goals(draw):
    """Random messages: an unknown robot and arbitrary arrays, horizons and overrides."""
    from ciscvx_core.robots import ROBOT_NAMES
    floats = st.floats(allow_nan=True, allow_infinity=True)
    spec = dict(request_id=draw(TEXT),
                robot=draw(TEXT.filter(lambda s: s.strip() not in ROBOT_NAMES)),
                terrain=[draw(TEXT), draw(floats), draw(floats)],
                min=draw(floats), max=draw(floats),
                overrides=draw(st.lists(st.tuples(TEXT, TEXT), max_size=4)))
    for field in STATE_FIELDS:
        spec[field] = draw(st.lists(floats, max_size=12))
    return spec, VALIDATION_CODES


def test_malformed_goals_get_error_codes_and_leave_node_and_memory_intact(ros, clients):
    """Every malformed GoalState (action and topic) is answered with a validation ErrorCode and
    a readable message (a topic goal: one Plan on ~/plan, STATUS_INVALID_GOAL, the same code as
    the action goal got); nothing is solved; the node serves afterwards; and memory
    does not grow: after a warm-up round of the same goals, gc and the action server's result
    timeout (5 s here, so retained results are not counted; with 1 s a loaded CI machine let it
    expire before the client's result request came, and rclpy then answers an empty default
    result), ROUNDS more rounds (~360 action
    goals, as many on the topic) must add less than RSS_BOUND_MIB of RSS, i.e. under ~22 KiB
    per goal (measured: 0.6 MiB over 180 goals alone, 4.4 MiB once in the full suite, where the
    allocator of a 1.3 GiB process grows in steps; a leaked rejected plan, model or job per goal
    would exceed it), and the server must hold no goal afterwards."""
    ROUNDS, RSS_BOUND_MIB = 8, 8.0
    planner = RecordingPlanner.make(ros, result_timeout_s=5.0)
    client = clients()
    plans = plan_answers(ros)
    pub = ros.node('goal_publisher').create_publisher(GoalState, '/planner/goal', qos.GOAL)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0, 10.0)
    base = planner._base_settings
    sent, topic = [], []         # topic: (request id, the action's code) per topic goal

    def ask(goal, expected):
        res = client.wait_result(client.send(goal), timeout=20.0)
        r = res.result
        assert r.error_code.value in expected, (convert.error_name(r.error_code), r.error_msg)
        check_readable(r.error_msg)
        assert res.status == ABORTED
        assert r.plan.status == Plan.STATUS_INVALID_GOAL and not r.plan.valid
        assert r.plan.error_code.value == r.error_code.value
        pub.publish(goal)          # the same goal on the topic: one Plan with that code
        topic.append((goal.request_id, r.error_code.value))

    def check_topic_answers():
        assert ros.wait_for(lambda: len(plans) >= len(topic), 20.0), (len(plans), len(topic))
        time.sleep(0.2)
        assert len(plans) == len(topic)             # exactly one each, in the order sent
        for (rid, code), (prid, status, pcode, valid, points) in zip(topic, plans):
            assert prid == rid or (not rid and prid.startswith('topic-')), (rid, prid)
            assert (status, pcode, valid, points) == (Plan.STATUS_INVALID_GOAL, code, False, 0)

    @examples(45)
    @given(case=st.one_of(malformed_goals(), junk_goals()))
    def check(case):
        spec, expected = case
        goal = build_goal(spec)
        ask(goal, expected)
        sent.append((goal, expected))

    check()
    assert len(sent) >= 10
    time.sleep(0.3)
    assert planner.solves == 0 and planner.submitted == [] and not planner.scheduler.queued
    assert planner._jobs == {} and planner._base_settings is base     # nothing changed
    check_topic_answers()
    assert client.robot_info().success

    # memory: a warm-up round, then four rounds, RSS after gc
    def expired():     # the action server dropped every finished goal (result timeout 5 s)
        return ros.wait_for(lambda: not planner._action._goal_handles, 20.0)

    for goal, expected in sent:
        ask(goal, expected)
    assert expired()
    rss0 = rss_mib()
    for _ in range(ROUNDS):
        for goal, expected in sent:
            ask(goal, expected)
    assert expired()
    rss1 = rss_mib()
    n = ROUNDS * len(sent)
    print(f'\nRSS over {n} malformed goals (+ as many on the topic): {rss0:.1f} -> '
          f'{rss1:.1f} MiB ({1024 * (rss1 - rss0) / n:+.1f} KiB per goal)')
    assert rss1 - rss0 < RSS_BOUND_MIB, (rss0, rss1)
    assert planner.solves == 0
    check_topic_answers()
    # and the node still solves
    r = client.wait_result(client.send(goal_msg('after-malformed', **QUICK)), 60.0).result
    assert r.plan.request_id == 'after-malformed' and r.error_code.value not in VALIDATION_CODES
    assert planner.solves == 1 and planner.scheduler.alive


# ------------------------------------------------------------------------------------------------
# malformed task mappings and files
# ------------------------------------------------------------------------------------------------
def base_task():
    q0 = [float(v) for v in monopod().default_qpos]
    return {'robot': 'monopod', 'terrain': {'type': 'flat'}, 'initial': {'qpos': list(q0)},
            'goal': {'qpos': [q0[0] + 0.2, None, None, None]},
            'horizon': {'min': 0.5, 'max': 1.0}, 'solver': {'nodes': 5, 'substeps': 4}}


SCALARS = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), TEXT)
YAML_VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(TEXT, inner, max_size=4)), max_leaves=12)
NOT_A_NUMBER = st.one_of(st.booleans(), TEXT, st.lists(SCALARS, min_size=1, max_size=3),
                         st.dictionaries(TEXT, SCALARS, min_size=1, max_size=2))


@st.composite
def field_level_tasks(draw):
    """A valid task with one field made invalid ('state', 'horizon', 'terrain', 'robot',
    'solver'): these can also be written as a GoalState."""
    d = base_task()
    kind = draw(st.sampled_from(['qpos_length', 'qpos_entry', 'qvel', 'goal_entry', 'limits',
                                 'horizon', 'terrain', 'robot', 'solver']))
    if kind == 'qpos_length':
        d['initial']['qpos'] = draw(st.lists(st.floats(-1, 1), max_size=9).filter(
            lambda v: len(v) != 4))
    elif kind == 'qpos_entry':
        d['initial']['qpos'][draw(st.integers(0, 3))] = draw(st.one_of(
            NON_FINITE, st.none(), st.integers(10 ** 309, 10 ** 400)))
    elif kind == 'qvel':
        d['initial']['qvel'] = draw(st.lists(st.floats(-1, 1), min_size=1, max_size=9).filter(
            lambda v: len(v) != 4))
    elif kind == 'goal_entry':
        d['goal']['qpos'][draw(st.integers(0, 3))] = draw(st.sampled_from([math.inf,
                                                                           -math.inf]))
    elif kind == 'limits':
        lo, hi = knee_range()
        d['goal']['qpos'][3] = draw(st.one_of(st.floats(hi + 1e-6, 1e6),
                                              st.floats(-1e6, lo - 1e-6)))
    elif kind == 'horizon':
        d['horizon'] = {'min': draw(st.floats(-10.0, 0.0)), 'max': 1.0} if draw(
            st.booleans()) else {'min': 1.0, 'max': draw(st.floats(-10.0, 0.999))}
    elif kind == 'terrain':
        d['terrain'] = draw(st.one_of(
            TEXT.filter(lambda s: s.strip().lower() not in ('', 'flat', 'sinusoid')).map(
                lambda s: {'type': s}),
            st.floats(max_value=0.0).map(lambda w: {'type': 'sinusoid', 'amplitude': 0.01,
                                                    'wavelength': w}),
            NON_FINITE.map(lambda w: {'type': 'sinusoid', 'amplitude': 0.01,
                                      'wavelength': w})))
    elif kind == 'robot':
        from ciscvx_core.robots import ROBOT_NAMES
        d['robot'] = draw(TEXT.filter(lambda s: s.strip() not in ROBOT_NAMES))
    else:
        from ciscvx_core.config import SOLVER_SETTINGS
        d['solver'] = draw(st.sampled_from([
            {'warp': 1}, {'nodes': 1}, {'nodes': 2.5}, {'nodes': 'many'}, {'nodes': True},
            {'clarabel_tol': 1.0}, {'delta_min': 5.0}, {'alpha': math.nan},
            {'friction': -1.0}, {'max_iterations': 0}]))
        assert set(d['solver']) - set(SOLVER_SETTINGS) in (set(), {'warp'})
    return d, kind


@st.composite
def structural_tasks(draw):
    """Malformed mappings that are no GoalState: wrong types of the whole task or a section,
    unknown keys, missing qpos, vectors and bounds of the wrong type."""
    d = base_task()
    kind = draw(st.sampled_from(['not_mapping', 'unknown_key', 'section', 'no_qpos',
                                 'vector_type', 'horizon_type', 'terrain_type']))
    if kind == 'not_mapping':
        return draw(st.one_of(SCALARS, st.lists(YAML_VALUES, max_size=3))), kind
    if kind == 'unknown_key':
        d[draw(TEXT.filter(lambda s: s not in d and s != 'name'))] = draw(YAML_VALUES)
    elif kind == 'section':
        d[draw(st.sampled_from(['initial', 'goal', 'horizon']))] = draw(st.one_of(
            st.integers().filter(bool), TEXT.filter(bool), st.lists(SCALARS, min_size=1)))
    elif kind == 'no_qpos':
        d['initial'] = {'qvel': [0.0] * 4}
    elif kind == 'vector_type':
        section, key = draw(st.sampled_from([('initial', 'qpos'), ('initial', 'qvel'),
                                             ('goal', 'qpos'), ('goal', 'qvel')]))
        d[section][key] = draw(st.one_of(
            st.integers(), st.floats(), TEXT.filter(bool), st.booleans().filter(bool),
            st.dictionaries(TEXT, SCALARS, min_size=1, max_size=2),
            st.lists(NOT_A_NUMBER, min_size=4, max_size=4),
            st.just([[0.0] * 9] * 4),
            st.lists(st.lists(st.floats(), min_size=1, max_size=3), min_size=1, max_size=4)))
    elif kind == 'horizon_type':
        d['horizon'][draw(st.sampled_from(['min', 'max']))] = draw(st.one_of(
            NOT_A_NUMBER, st.integers(10 ** 309, 10 ** 400)))
    else:
        d['terrain'] = draw(st.one_of(
            st.integers().filter(bool), st.lists(SCALARS, min_size=1, max_size=2),
            st.dictionaries(TEXT.filter(lambda s: s not in ('type', 'kind', 'amplitude',
                                                            'wavelength')),
                            SCALARS, min_size=1, max_size=2),
            NOT_A_NUMBER.map(lambda a: {'type': 'sinusoid', 'amplitude': a})))
    return d, kind


def expect_task_error(d):
    from ciscvx_core.io.tasks import task_from_dict
    from ciscvx_core.pipeline import robot_model
    from ciscvx_core.transcription.task import TaskError
    with pytest.raises(TaskError) as info:
        task_from_dict(d, robot_model)
    err = info.value
    assert isinstance(err.code, Outcome) and err.code.kind == 'task', err.code
    assert convert.codes(err.code)[1] in VALIDATION_CODES
    check_readable(err.message)
    return err


def test_malformed_task_mappings_raise_task_errors_and_planner_agrees(ros, clients):
    """``task_from_dict`` answers every malformed mapping with a TaskError (no other
    exception); those that can be written as a GoalState get the same code from
    ``convert.task_from_goal`` and the same ErrorCode from the planner; nothing is solved."""
    from ciscvx_core.pipeline import robot_model
    from ciscvx_core.transcription.task import TaskError
    planner = RecordingPlanner.make(ros)
    client = clients()

    @examples(40)
    @given(case=field_level_tasks())
    def field_level(case):
        d, kind = case
        err = expect_task_error(d)
        try:
            goal = convert.goal_from_task_file(d, request_id=f'task-{kind}')
        except ValueError:      # e.g. an integer no float holds: no GoalState can carry it
            return
        with pytest.raises(TaskError) as info:
            convert.task_from_goal(goal, robot_model)
        assert info.value.code is err.code, (kind, err.message, info.value.message)
        r = client.wait_result(client.send(goal), timeout=20.0).result
        assert r.error_code.value == convert.codes(err.code)[1], (
            kind, err.message, convert.error_name(r.error_code), r.error_msg)

    @examples(60)
    @given(case=structural_tasks())
    def structural(case):
        d, kind = case
        expect_task_error(d)
        try:       # the client-side conversion refuses what it cannot write, cleanly
            convert.goal_from_task_file(d)
        except ValueError:
            pass

    field_level()
    structural()
    assert planner.solves == 0 and client.robot_info().success


YAML_TEXT = st.one_of(
    st.text(max_size=200),
    st.lists(st.sampled_from(['robot: monopod\n', 'robot: [\n', 'terrain: {type: flat}\n',
                              'initial: {qpos: [0, 1, 0, 0]}\n', 'initial:\n  qpos: *a\n',
                              'horizon: {min: 0.5, max: 0.1}\n', 'horizon: {min: on}\n',
                              'goal: {qpos: [.inf, ~, ~, ~]}\n', 'solver: {nodes: 1}\n',
                              '\t- x\n', '%YAML 1.1\n', '--- !!python/object:os.system\n',
                              'a: &a [1, 1]\n', '  bad indent: 1\n', '"unterminated\n',
                              'qpos: 1e400\n', 'name: ' + 'x' * 80 + '\n', '...\n']),
             max_size=8).map(''.join))


def test_malformed_task_files_raise_task_errors(tmp_path):
    from ciscvx_core.io.tasks import load_task_file
    from ciscvx_core.pipeline import robot_model
    from ciscvx_core.transcription.task import TaskError
    path = tmp_path / 'task.yaml'

    @examples(60)
    @given(text=YAML_TEXT)
    def check(text):
        path.write_text(text)
        with pytest.raises(TaskError) as info:
            load_task_file(str(path), robot_model)
        assert info.value.code.kind == 'task' and info.value.message

    check()
    with pytest.raises(TaskError) as info:
        load_task_file(str(tmp_path / 'missing.yaml'), robot_model)
    assert info.value.code == 'invalid_task'


def test_task_validation_holes_closed_in_make_task():
    """Inputs that used to get through ``make_task`` or escaped it as another exception."""
    q0 = [float(v) for v in monopod().default_qpos]
    cases = {
        ('initial', 'qpos'): [q0[0], q0[1], q0[2], True],             # YAML `on` is True
        ('initial', 'qvel'): 5,                                         # TypeError before
        ('goal', 'qpos'): 5,
        ('goal', 'qvel'): 5,
        ('horizon', 'min'): True,                                       # read as 1 s before
        ('horizon', 'max'): 10 ** 400,                                  # OverflowError before
    }
    for (section, key), value in cases.items():
        d = base_task()
        d[section][key] = value
        expect_task_error(d)
    d = base_task()
    d['initial']['qpos'] = [10 ** 400, 0.0, 0.0, 0.0]                    # OverflowError before
    assert expect_task_error(d).code == 'invalid_state'
    d = base_task()
    d['terrain'] = {'type': 'sinusoid', 'amplitude': 0.01, 'wavelength': math.inf}
    assert expect_task_error(d).code == 'unknown_terrain'               # accepted before
    # a billion-laughs vector (YAML aliases of nested lists) is refused before any allocation
    nested = [0.0] * 9
    for _ in range(8):
        nested = [nested] * 9
    d = base_task()
    d['initial']['qpos'] = nested
    t0 = time.perf_counter()
    assert expect_task_error(d).code == 'invalid_state'
    assert time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize('case', ['int_key', 'huge_solver_value', 'deep_yaml', 'goal_zero',
                                  'goal_list', 'solver_list'])
def test_structural_damage_is_a_task_error(case, tmp_path):
    from ciscvx_core.io.tasks import load_task_file
    from ciscvx_core.pipeline import robot_model
    from ciscvx_core.transcription.task import TaskError
    d = base_task()
    if case == 'deep_yaml':
        path = tmp_path / 'deep.yaml'
        path.write_text('[' * 5000)
        with pytest.raises(TaskError):
            load_task_file(str(path), robot_model)
        return
    if case == 'int_key':
        d[1] = 2
    elif case == 'goal_zero':
        d['goal'] = 0
    elif case == 'goal_list':
        d['goal'] = []
    elif case == 'solver_list':
        d['solver'] = [1, 2]
    else:
        d['solver'] = {'w_px': 10 ** 400}
    expect_task_error(d)


# ------------------------------------------------------------------------------------------------
# bursts of goals from several clients, per goal policy
# ------------------------------------------------------------------------------------------------
def start_burst(ros, clients, per_client, **planner_params):
    """A planner with ``planner_params``, 3 clients, a long goal running, then ``per_client``
    quick goals from each client at once. Returns (planner, clients, plans, running, outs)."""
    planner = RecordingPlanner.make(ros, **planner_params)
    cs = [clients(f'client{k}') for k in range(3)]
    plans = plan_log(ros)
    running = cs[0].send(goal_msg('running', **LONG))
    wait_feedback(ros, running)
    outs = send_concurrently([
        (lambda c=c, k=k: [c.send(goal_msg(f'burst-{k}-{i}', **QUICK))
                           for i in range(per_client)])
        for k, c in enumerate(cs)])
    return planner, cs, plans, running, outs


def test_burst_under_policy_reject(ros, clients):
    planner, cs, plans, running, outs = start_burst(ros, clients, 3, goal_policy='reject')
    results = [cs[k].wait_result(o, 20.0).result for k, batch in enumerate(outs) for o in batch]
    assert len(results) == 9
    for r in results:
        assert r.error_code.value == ErrorCode.BUSY and 'running' in r.error_msg, r.error_msg
        assert r.plan.status == Plan.STATUS_INVALID_GOAL and not r.plan.valid
    assert running['result'] is None and planner.submitted == ['running']   # untouched
    running['handle'].cancel_goal_async()
    assert cs[0].wait_result(running, 20.0).result.error_code.value == ErrorCode.CANCELED
    assert ros.wait_for(lambda: len(plans) == 1, 5.0)
    check_never_valid_unless_converged(plans)
    assert planner.solves == 1


def test_burst_under_policy_queue(ros, clients):
    planner, cs, plans, running, outs = start_burst(ros, clients, 2, goal_policy='queue',
                                                    queue_size=4)
    assert ros.wait_for(lambda: all(o['handle'] is not None for b in outs for o in b), 10.0)
    assert ros.wait_for(lambda: len(planner.submitted) == 5, 10.0)
    assert ros.wait_for(lambda: sum(o['result'] is not None for b in outs for o in b) == 2, 10.0)
    busy = [o for b in outs for o in b if o['result'] is not None]
    queued = [(k, o) for k, b in enumerate(outs) for o in b if o['result'] is None]
    for o in busy:
        r = o['result'].result
        assert r.error_code.value == ErrorCode.BUSY and 'queue full' in r.error_msg
    assert len(queued) == 4 and running['result'] is None
    running['handle'].cancel_goal_async()
    assert cs[0].wait_result(running, 20.0).result.error_code.value == ErrorCode.CANCELED
    done = {}
    for k, o in queued:
        r = cs[k].wait_result(o, 60.0).result
        assert r.error_code.value not in (ErrorCode.BUSY, ErrorCode.CANCELED,
                                          ErrorCode.PREEMPTED, ErrorCode.UNKNOWN), r.error_msg
        done[r.plan.request_id] = (min(o['feedback_at']), o['result_at'])
    order = planner.submitted[1:]
    assert sorted(order) == sorted(done)
    # one at a time, first in first out: each started after the one before it had finished
    for a, b in zip(order, order[1:]):
        assert done[b][0] >= done[a][1] - 0.05, (a, b)
    assert planner.solves == 5
    assert ros.wait_for(lambda: len(plans) == 5, 10.0)
    check_never_valid_unless_converged(plans)


def test_burst_under_policy_preempt(ros, clients):
    planner, cs, plans, running, outs = start_burst(ros, clients, 2, goal_policy='preempt')
    sent = [(k, o) for k, b in enumerate(outs) for o in b]
    results = {}
    for k, o in sent:
        r = cs[k].wait_result(o, 60.0).result
        results[r.plan.request_id] = (r, o)
    r_run = cs[0].wait_result(running, 20.0).result
    assert r_run.error_code.value == ErrorCode.PREEMPTED and not r_run.plan.valid
    assert ros.wait_for(lambda: len(planner.submitted) == 7, 5.0)
    last = planner.submitted[-1]      # the newest goal is the one that survives
    for rid, (r, o) in results.items():
        if rid == last:
            assert r.error_code.value not in (ErrorCode.PREEMPTED, ErrorCode.CANCELED,
                                              ErrorCode.BUSY), r.error_msg
        else:
            assert r.error_code.value == ErrorCode.PREEMPTED, (rid, r.error_msg)
            assert 'preempted' in (r.error_msg + r.plan.message)
    assert results[last][1]['result_at'] >= max(o['result_at'] for r, o in results.values())
    time.sleep(0.3)
    check_never_valid_unless_converged(plans)
    assert plans and plans[-1].request_id == last
    assert 2 <= planner.solves <= 7


# ------------------------------------------------------------------------------------------------
# bursts of 100 goals sent at once, idle planner (issue 19, point 1), action and topic
# ------------------------------------------------------------------------------------------------
BURST, BURST_CLIENTS = 100, 4
SOLVE_CODES = {code for o, (_, code) in convert.OUTCOME_CODES.items() if o.kind == 'solve'}
BURST_CODES = {   # what a valid goal of a burst may get under each policy
    'reject': (SOLVE_CODES - {ErrorCode.CANCELED}) | {ErrorCode.BUSY},
    'queue': (SOLVE_CODES - {ErrorCode.CANCELED}) | {ErrorCode.BUSY},
    'preempt': (SOLVE_CODES - {ErrorCode.CANCELED}) | {ErrorCode.PREEMPTED},
}


def burst_goals(prefix):
    """BURST tiny goals (one SCP iteration, ~0.1 s): every 10th has an unknown robot and every
    10th (offset) an unknown solver override. Returns [(goal, expected code or None)]."""
    out = []
    for k in range(BURST):
        g = goal_msg(f'{prefix}-{k}', max_iterations=1)
        expected = None
        if k % 10 == 3:
            g.robot, expected = 'hexapod', ErrorCode.UNKNOWN_ROBOT
        elif k % 10 == 7:
            g.solver_overrides = [KeyValue(key='speed', value='1')]
            expected = ErrorCode.INVALID_SOLVER_OVERRIDE
        out.append((g, expected))
    return out


def percentile(values, q):
    return float(np.percentile(np.asarray(values, dtype=float), q)) if values else math.nan


@pytest.mark.parametrize('policy', ['reject', 'queue', 'preempt'])
def test_a_burst_of_100_action_goals_is_answered_exactly_once(ros, clients, policy):
    """100 goals sent at once from 4 clients to an idle planner: every one is accepted and gets
    exactly one result with a typed ErrorCode (never UNKNOWN): its validation code, or a solve
    outcome / BUSY (reject; queue with queue_size 4) / PREEMPTED (preempt). Nothing is lost
    (before issue 19: the services' depth of 10 lost 9-10 of 20)."""
    planner = RecordingPlanner.make(ros, goal_policy=policy, queue_size=4)
    cs = [clients(f'burst{k}') for k in range(BURST_CLIENTS)]
    goals = burst_goals(policy)
    expected = {g.request_id: code for g, code in goals}
    parts = [goals[k::BURST_CLIENTS] for k in range(BURST_CLIENTS)]
    t0 = time.monotonic()
    sent = send_concurrently([
        (lambda c=c, part=part: [(g.request_id, time.monotonic(), c.send(g)) for g, _ in part])
        for c, part in zip(cs, parts)])
    outs = [x for batch in sent for x in batch]
    assert len(outs) == BURST

    def answered():
        return sum(o['result'] is not None for _, _, o in outs)
    ros.wait_for(lambda: answered() == BURST, 90.0, period=0.05)
    wall = time.monotonic() - t0
    lost = [rid for rid, _, o in outs if o['result'] is None]
    unaccepted = [rid for rid, _, o in outs if o['handle'] is None or not o['handle'].accepted]
    assert not lost and not unaccepted, (f'{len(lost)} of {BURST} lost', lost[:5],
                                         unaccepted[:5])
    codes, times = {}, []
    for rid, t_sent, o in outs:
        r = o['result'].result
        code = r.error_code.value
        codes[convert.error_name(code)] = codes.get(convert.error_name(code), 0) + 1
        times.append(o['result_at'] - t_sent)
        assert code in ALL_CODES and code != ErrorCode.UNKNOWN, (rid, code, r.error_msg)
        assert r.plan.request_id == rid and r.plan.error_code.value == code
        if expected[rid] is not None:
            assert code == expected[rid], (rid, convert.error_name(code), r.error_msg)
        else:
            assert code in BURST_CODES[policy], (rid, convert.error_name(code), r.error_msg)
        if code != ErrorCode.NONE:
            check_readable(r.error_msg)
    # the planner answered each request once, and nothing else
    assert ros.wait_for(lambda: len(planner.answers) == BURST, 5.0)
    assert {rid: len(a) for rid, a in planner.answers.items()} == {rid: 1 for rid in expected}
    # a solve ran for each goal with a solve outcome, or preempted with a partial trajectory
    ran = [rid for rid, _, o in outs if o['result'].result.error_code.value in SOLVE_CODES
           or len(o['result'].result.plan.joint_trajectory.points) > 0]
    assert ran and planner.solves == len(ran)
    assert set(ran) <= set(planner.submitted)
    if policy == 'reject':
        assert codes.get('BUSY', 0) > 0
    elif policy == 'queue':
        assert codes.get('BUSY', 0) > 0
        assert all('queue full' in o['result'].result.error_msg for _, _, o in outs
                   if o['result'].result.error_code.value == ErrorCode.BUSY)
    else:
        assert codes.get('PREEMPTED', 0) > 0 and 'BUSY' not in codes
        last = planner.submitted[-1]           # the newest goal survives
        assert next(o for rid, _, o in outs if rid == last)['result'].result.error_code.value \
            not in (ErrorCode.PREEMPTED, ErrorCode.BUSY)
    assert planner.scheduler.alive and cs[0].robot_info().success
    print(f'\nburst of {BURST} ({policy}): all answered in {wall:.1f} s; answer time p50 '
          f'{percentile(times, 50):.2f} s, p99 {percentile(times, 99):.2f} s; '
          f'{planner.solves} solves; codes {dict(sorted(codes.items()))}')
    assert wall < 90.0


def test_a_burst_of_100_topic_goals_gets_one_plan_each(ros):
    """100 goals published at once on ~/goal (queue, queue_size 4): each request id gets
    exactly one Plan on ~/plan with its status and typed code (validation, BUSY, or a solve
    with its trajectory); none is lost."""
    planner = RecordingPlanner.make(ros, goal_policy='queue', queue_size=4)
    plans = plan_answers(ros)
    pubs = [ros.node(f'burst_pub{k}').create_publisher(GoalState, '/planner/goal', qos.GOAL)
            for k in range(2)]
    assert ros.wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs), 10.0)
    goals = burst_goals('topic')
    expected = {g.request_id: code for g, code in goals}
    send_concurrently([(lambda p=p, k=k: [p.publish(g) for g, _ in goals[k::2]])
                       for k, p in enumerate(pubs)])
    ros.wait_for(lambda: len(plans) >= BURST, 90.0, period=0.05)
    time.sleep(0.5)
    by_id = {}
    for rid, status, code, valid, points in plans:
        by_id.setdefault(rid, []).append((status, code, valid, points))
    missing = sorted(set(expected) - set(by_id), key=lambda r: int(r.split('-')[1]))
    assert not missing, f'{len(missing)} topic goals without a plan: {missing[:5]}'
    assert {rid: len(v) for rid, v in by_id.items()} == {rid: 1 for rid in expected}
    codes = {}
    for rid, [(status, code, valid, points)] in by_id.items():
        codes[convert.error_name(code)] = codes.get(convert.error_name(code), 0) + 1
        assert code in ALL_CODES and code != ErrorCode.UNKNOWN, (rid, code)
        assert valid == (code == ErrorCode.NONE)
        if expected[rid] is not None:
            assert (status, code, points) == (Plan.STATUS_INVALID_GOAL, expected[rid], 0), rid
        elif code == ErrorCode.BUSY:
            assert (status, points) == (Plan.STATUS_INVALID_GOAL, 0), rid
        else:
            assert code in SOLVE_CODES and points > 0, (rid, convert.error_name(code))
    assert codes.get('BUSY', 0) > 0 and planner.solves > 0 and planner.scheduler.alive
    print(f'\ntopic burst of {BURST}: {planner.solves} solves; codes '
          f'{dict(sorted(codes.items()))}')


# ------------------------------------------------------------------------------------------------
# cancel timing; a result after a solve longer than the result timeout
# ------------------------------------------------------------------------------------------------
def test_cancel_takes_effect_within_one_scp_iteration(ros, clients):
    """Cancel a running solve at several points; after the server accepts a cancel, the solve
    completes at most the iteration in flight (plus one for the instant between the cancel
    callback and rclpy marking the goal CANCELING), and its result is ready within about one
    iteration's time."""
    planner = RecordingPlanner.make(ros)
    client = clients()
    report = []
    for k, n in enumerate((2, 5, 9)):
        out = client.send(goal_msg(f'cancel-{k}', **LONG))
        wait_feedback(ros, out, n)
        t_req = time.monotonic()
        out['handle'].cancel_goal_async()
        res = client.wait_result(out, 20.0)
        r = res.result
        assert r.error_code.value == ErrorCode.CANCELED and res.status == CANCELED_STATUS
        assert r.plan.status == Plan.STATUS_CANCELED and not r.plan.valid
        assert ros.wait_for(lambda: len(planner.cancels) == k + 1, 5.0)
        t_cb, rid, it_at_cancel = planner.cancels[-1]
        assert rid == f'cancel-{k}'
        elapsed = [f.elapsed_s for f in out['feedback']]
        dt = np.diff([0.0] + elapsed)
        iter_s = float(np.median(dt))
        extra = r.plan.stats.iterations - it_at_cancel
        server_latency = planner.finished[rid] - t_cb
        client_latency = out['result_at'] - t_req
        report.append((iter_s, extra, server_latency, client_latency))
        assert extra <= 2, report
        assert server_latency <= 2 * float(np.max(dt)) + 0.25, report
        assert client_latency < 2.0, report
    print('\ncancel (median iteration s, iterations after the cancel, server latency s, '
          'client latency s): ' + '; '.join('%.3f, %d, %.3f, %.3f' % x for x in report))


def test_result_of_a_solve_longer_than_the_result_timeout_is_delivered(ros, clients):
    RecordingPlanner.make(ros, result_timeout_s=1.0)
    client = clients()
    t0 = time.monotonic()
    out = client.send(goal_msg('long', **dict(LONG, time_limit_s=2.5)))
    res = client.wait_result(out, 30.0)
    assert time.monotonic() - t0 > 2.0
    r = res.result
    assert r.error_code.value == ErrorCode.TIMEOUT and r.plan.status == Plan.STATUS_TIME_LIMIT
    assert r.plan.stats.iterations >= 5 and len(r.plan.joint_trajectory.points) > 0


# ------------------------------------------------------------------------------------------------
# solves forced to fail
# ------------------------------------------------------------------------------------------------
def poison_linearize(monkeypatch, mode, at_call=4):
    """From the ``at_call``-th linearization of each solve (the first is ``warmup``'s, so 4 is
    SCP iteration 3): NaN in a value, a FloatingPointError, or a RuntimeError (a bug)."""
    from ciscvx_core.transcription.problem import CitoProblem
    original = CitoProblem.linearize
    calls = {}

    def linearize(self, zbar, delta):
        n = calls[id(self)] = calls.get(id(self), 0) + 1
        lin = original(self, zbar, delta)
        if n < at_call:
            return lin
        if mode == 'nan':
            name = sorted(g for g in lin.data if lin.data[g].value is not None)[0]
            data = lin.data[name]
            value = np.array(data.value, dtype=float)
            value.flat[value.size // 2] = math.nan
            return dataclasses.replace(lin, data={**lin.data,
                                                  name: dataclasses.replace(data, value=value)})
        if mode == 'fpe':
            raise FloatingPointError('overflow encountered in the dynamics (injected)')
        raise RuntimeError('injected bug in the linearization')

    monkeypatch.setattr(CitoProblem, 'linearize', linearize)


def check_failed_plan(plan, status, code, iterations=None):
    assert plan.status == status and plan.error_code.value == code, plan.message
    assert not plan.valid and plan.message
    if iterations is not None:
        assert plan.stats.iterations == iterations
    # the best iterate and its violation report
    traj = plan.joint_trajectory
    assert len(traj.points) >= SOLVER['nodes']
    assert all(math.isfinite(v) for p in traj.points for v in p.positions)
    assert not plan.verification.passed and plan.verification.report
    assert math.isfinite(plan.verification.max_shooting_defect)


@pytest.mark.parametrize('how', ['clarabel_max_iter', 'nan', 'fpe'])
def test_failed_solve_reports_status_best_iterate_and_violations(ros, clients, monkeypatch,
                                                                 how):
    planner = RecordingPlanner.make(ros)
    client = clients()
    plans = plan_log(ros)
    trajs = subscribe(ros, 'traj_log', JointTrajectory, '/planner/joint_trajectory')
    if how == 'clarabel_max_iter':      # a valid override that Clarabel cannot meet
        goal = goal_msg('fail', clarabel_max_iter=5)
        status, code, iters = Plan.STATUS_SUBPROBLEM_FAILED, ErrorCode.SUBPROBLEM_FAILED, 1
        words = 'Clarabel'
    else:
        poison_linearize(monkeypatch, how)
        goal = goal_msg('fail', max_iterations=10)
        status, code, iters = Plan.STATUS_NUMERICAL_ERROR, ErrorCode.NUMERICAL_ERROR, 2
        words = 'non-finite' if how == 'nan' else 'FloatingPointError'
    res = client.wait_result(client.send(goal), 60.0)
    r = res.result
    assert res.status == ABORTED and r.error_code.value == code, r.error_msg
    assert words in r.error_msg, r.error_msg
    check_failed_plan(r.plan, status, code, iters)
    assert ros.wait_for(lambda: plans and trajs, 10.0), 'the failed plan was not published'
    assert plans[-1].request_id == 'fail' and not plans[-1].valid
    assert len(trajs[-1].points) == len(r.plan.joint_trajectory.points)
    check_never_valid_unless_converged(plans)
    monkeypatch.undo()
    r2 = client.wait_result(client.send(goal_msg('next', **QUICK)), 60.0).result
    assert r2.error_code.value not in (code, ErrorCode.UNKNOWN) and planner.solves == 2


def test_exception_inside_the_solve_is_answered_and_node_keeps_serving(ros, clients,
                                                                       monkeypatch):
    planner = RecordingPlanner.make(ros)
    client = clients()
    plans = plan_log(ros)
    poison_linearize(monkeypatch, 'bug')
    r = client.wait_result(client.send(goal_msg('bug', max_iterations=10)), 60.0).result
    assert r.error_code.value == ErrorCode.UNKNOWN and 'injected bug' in r.error_msg
    check_readable(r.error_msg)
    assert r.plan.status == Plan.STATUS_NUMERICAL_ERROR and not r.plan.valid
    assert planner.scheduler.alive
    monkeypatch.undo()
    r2 = client.wait_result(client.send(goal_msg('after-bug', **QUICK)), 60.0).result
    assert r2.plan.request_id == 'after-bug' and r2.error_code.value != ErrorCode.UNKNOWN
    time.sleep(0.2)
    check_never_valid_unless_converged(plans)
    assert [p.request_id for p in plans] == ['after-bug']


# ------------------------------------------------------------------------------------------------
# determinism
# ------------------------------------------------------------------------------------------------
def plan_arrays(plan):
    traj = plan.joint_trajectory
    out = dict(
        t=np.array([convert.duration_to_seconds(p.time_from_start) for p in traj.points]),
        qpos=np.array([list(p.positions) for p in traj.points]),
        qvel=np.array([list(p.velocities) for p in traj.points]),
        effort=np.array([list(p.effort) for p in traj.points]),
        t_nodes=np.array(plan.t_nodes), contact_mode=np.array(plan.contact_mode),
        impact=np.array(plan.impact))
    for name in ('ctrl', 'xmax', 'contact_force', 'contact_impulse', 'sd'):
        out[name] = convert.multiarray_to_numpy(getattr(plan, name))
    out['stats'] = np.array([plan.stats.iterations, plan.stats.cost, plan.stats.delta,
                             plan.stats.j_px, plan.stats.j_ep, plan.stats.final_time_s])
    return out


def test_same_goal_and_seed_give_the_same_plan(ros, clients):
    RecordingPlanner.make(ros)
    client = clients()

    def solve(request_id, **overrides):
        return client.wait_result(client.send(goal_msg(request_id, **overrides)), 60.0).result

    a1 = solve('a1', seed=3, max_iterations=6)
    solve('other', seed=11, max_iterations=4, w_px=500.0)     # something else in between
    a2 = solve('a2', seed=3, max_iterations=6)
    b = solve('b', seed=4, max_iterations=6)
    x1, x2, y = plan_arrays(a1.plan), plan_arrays(a2.plan), plan_arrays(b.plan)
    for name in x1:
        assert np.array_equal(x1[name], x2[name], equal_nan=True), name
    assert a1.plan.status_text == a2.plan.status_text and a1.error_msg == a2.error_msg
    assert not all(np.array_equal(x1[n], y[n], equal_nan=True) for n in x1), \
        'the seed should change the initial guess'


# ------------------------------------------------------------------------------------------------
# tracker
# ------------------------------------------------------------------------------------------------
@st.composite
def unreplayable_plans(draw):
    """(a plan the tracker must reject, what its message must mention)."""
    n = 21
    plan = standing_plan('bad', n=n)
    pts = plan.joint_trajectory.points
    kind = draw(st.sampled_from(['rename', 'permute', 'drop_name', 'times', 'non_finite',
                                 'ctrl_non_finite', 'ragged', 'ctrl_columns']))
    names = list(plan.joint_trajectory.joint_names)
    if kind == 'rename':
        k = draw(st.integers(0, 3))
        names[k] = draw(TEXT.filter(lambda s: s != names[k]))
        plan.joint_trajectory.joint_names = names
        words = 'joint names'
    elif kind == 'permute':
        perm = draw(st.permutations(names).filter(lambda p: list(p) != names))
        plan.joint_trajectory.joint_names = list(perm)
        words = 'joint names'
    elif kind == 'drop_name':
        plan.joint_trajectory.joint_names = names[:draw(st.integers(0, 3))]
        words = 'joint' if plan.joint_trajectory.joint_names else 'no joint names'
    elif kind == 'times':
        k = draw(st.integers(1, n - 1))
        t_prev = convert.duration_to_seconds(pts[k - 1].time_from_start)
        pts[k].time_from_start = convert.seconds_to_duration(
            t_prev - draw(st.floats(1e-6, t_prev + 10.0)))
        words = 'times decrease'
    elif kind == 'non_finite':
        field = draw(st.sampled_from(['positions', 'velocities', 'effort']))
        getattr(pts[draw(st.integers(0, n - 1))], field)[draw(st.integers(0, 3))] = \
            draw(NON_FINITE)
        words = 'non-finite'
    elif kind == 'ctrl_non_finite':
        ctrl = np.zeros((n, 1))
        ctrl[draw(st.integers(0, n - 1)), 0] = draw(NON_FINITE)
        plan.ctrl = convert.multiarray(ctrl, ('t', 'actuator'))
        words = 'non-finite ctrl'
    elif kind == 'ragged':
        p = pts[draw(st.integers(0, n - 1))]
        field = draw(st.sampled_from(['positions', 'velocities']))
        setattr(p, field, list(getattr(p, field))[:draw(st.integers(0, 3))])
        words = 'trajectory point'
    else:
        plan.ctrl = convert.multiarray(np.zeros((n, draw(st.integers(2, 5)))), ('t', 'a'))
        words = 'actuators'
    return plan, words


def test_tracker_rejects_unreplayable_plans_with_log_and_state(ros, capfd):
    rig = Rig(ros, mode='pd')
    counter = [0]

    @examples(25)
    @given(case=unreplayable_plans())
    def check(case):
        plan, words = case
        counter[0] += 1
        plan.request_id = f'bad-{counter[0]}'
        joints_before = len(rig.joints)
        rig.send(plan)
        last = rig.final(plan.request_id, 10.0)
        assert last.status == TrackingState.STATUS_REJECTED and last.done
        assert words in last.message, (words, last.message)
        assert len(rig.of(plan.request_id)) == 1     # rejected before any replay step
        assert len(rig.joints) == joints_before       # no JointState for a rejected plan

    check()
    assert rig.tracker.replays == 0
    logged = capfd.readouterr()
    text = logged.err + logged.out
    assert f"plan 'bad-{counter[0]}' rejected:" in text, text[-2000:]
    rig.send(standing_plan('good'))
    assert rig.final('good').status == TrackingState.STATUS_DONE
    assert rig.tracker.replays == 1 and rig.tracker._worker.is_alive()


def test_tracker_detects_divergence(ros, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)     # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    rig = Rig(ros, mode='pd')    # the sim's own mj_step is poisoned below
    counter = [0]

    @examples(6)
    @given(k=st.integers(0, 3), speed=st.floats(1e11, 1e15), sign=st.sampled_from([-1, 1]))
    def wild_start(k, speed, sign):
        counter[0] += 1
        qvel0 = [0.0] * 4
        qvel0[k] = sign * speed        # finite, beyond MuJoCo's mjMAXVAL (1e10)
        rid = f'wild-{counter[0]}'
        rig.send(standing_plan(rid, qvel0=qvel0))
        last = rig.final(rid, 20.0)
        assert last.status == TrackingState.STATUS_DIVERGED and last.done
        assert 'mjWARN' in last.message or 'non-finite' in last.message, last.message

    wild_start()
    # a state that turns non-finite without a MuJoCo warning (injected after a step)
    import mujoco
    step = mujoco.mj_step
    calls = [0]

    def poisoned(m, d):
        step(m, d)
        calls[0] += 1
        if calls[0] == 30:
            d.qvel[2] = math.nan
    monkeypatch.setattr(mujoco, 'mj_step', poisoned)
    rig.send(standing_plan('nan-state'))
    last = rig.final('nan-state', 20.0)
    assert last.status == TrackingState.STATUS_DIVERGED and 'non-finite state' in last.message
    monkeypatch.setattr(mujoco, 'mj_step', step)
    rig.send(standing_plan('calm'))
    assert rig.final('calm').status == TrackingState.STATUS_DONE
    assert rig.tracker._worker.is_alive()
