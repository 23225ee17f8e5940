"""ciscvx_ros.convert: the Outcome table, GoalState -> Task, SolveResult -> Plan message ->
ciscvx_core.plan.Plan, robot info (all without a ROS graph)."""
import math
import os
import types

import numpy as np
import pytest
from ciscvx_interfaces.msg import ErrorCode, GoalState, Plan
from ciscvx_interfaces.srv import GetRobotInfo
from diagnostic_msgs.msg import KeyValue

from ciscvx_core.dynamics.terrain import Terrain
from ciscvx_core.outcome import SCP_OUTCOMES, Outcome
from ciscvx_core.plan import Plan as CorePlan
from ciscvx_core.transcription.task import TaskError
from ciscvx_ros import convert

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _constants(cls, prefix=''):
    return {getattr(cls, n) for n in dir(cls) if n.isupper() and n.startswith(prefix)
            and isinstance(getattr(cls, n), int)}


# ------------------------------------------------------------------------------------------------
# the Outcome table
# ------------------------------------------------------------------------------------------------
def test_outcome_table_is_complete_and_consistent_with_valid():
    table = convert.OUTCOME_CODES
    assert set(table) == set(Outcome), 'every Outcome member is mapped'
    assert {code for _, code in table.values()} == _constants(ErrorCode), \
        'every ErrorCode constant is reached'
    assert {status for status, _ in table.values()} == _constants(Plan, 'STATUS_'), \
        'every Plan.STATUS_* constant is reached'
    for outcome, (status, code) in table.items():
        assert convert.codes(outcome) == (status, code)
        assert convert.codes(outcome.value) == (status, code)
        assert outcome.valid == (code == ErrorCode.NONE) == (status == Plan.STATUS_CONVERGED)
        if outcome.kind == 'task':
            assert status == Plan.STATUS_INVALID_GOAL and code != ErrorCode.UNKNOWN
        if outcome.kind == 'solve':       # a solve's status text is its Outcome's value
            assert convert.status_text(outcome) == outcome.value
            assert convert.PLAN_STATUS_TEXT[status] == outcome.value
    assert set(SCP_OUTCOMES) < {o for o in Outcome if o.kind == 'solve'}
    # UNKNOWN is for bugs only
    assert [o for o, (_, c) in table.items() if c == ErrorCode.UNKNOWN] == [
        Outcome.INTERNAL_ERROR]


def test_every_solve_outcome_maps_to_its_plan_status_and_error_code():
    expected = {
        'converged': (Plan.STATUS_CONVERGED, ErrorCode.NONE),
        'max_iterations': (Plan.STATUS_MAX_ITERATIONS, ErrorCode.NOT_CONVERGED),
        'subproblem_failed': (Plan.STATUS_SUBPROBLEM_FAILED, ErrorCode.SUBPROBLEM_FAILED),
        'time_limit': (Plan.STATUS_TIME_LIMIT, ErrorCode.TIMEOUT),
        'canceled': (Plan.STATUS_CANCELED, ErrorCode.CANCELED),
        'numerical_error': (Plan.STATUS_NUMERICAL_ERROR, ErrorCode.NUMERICAL_ERROR),
        'verification_failed': (Plan.STATUS_VERIFICATION_FAILED, ErrorCode.VERIFICATION_FAILED),
    }
    for status, pair in expected.items():
        assert convert.codes(Outcome(status)) == pair
    assert convert.codes(Outcome.PREEMPTED) == (Plan.STATUS_CANCELED, ErrorCode.PREEMPTED)
    assert convert.codes(Outcome.SHUTDOWN) == (Plan.STATUS_CANCELED, ErrorCode.CANCELED)
    assert convert.codes(Outcome.BUSY) == (Plan.STATUS_INVALID_GOAL, ErrorCode.BUSY)
    assert convert.codes(Outcome.INTERNAL_ERROR) == (Plan.STATUS_NUMERICAL_ERROR,
                                                     ErrorCode.UNKNOWN)
    assert convert.codes(Outcome.INVALID_TASK) == (Plan.STATUS_INVALID_GOAL,
                                                   ErrorCode.INVALID_STATE)
    assert convert.status_text(Outcome.UNKNOWN_ROBOT) == 'invalid_goal'
    assert convert.status_text(Outcome.PREEMPTED) == 'canceled'
    with pytest.raises(ValueError):
        convert.codes('no such outcome')


def test_error_names():
    assert convert.error_name(ErrorCode.BUSY) == 'BUSY'
    assert convert.error_name(ErrorCode(value=ErrorCode.TIMEOUT)) == 'TIMEOUT'
    assert convert.error_name(Outcome.TIME_LIMIT) == 'TIMEOUT'
    assert convert.error_name(999) == 'ERROR_999'


# ------------------------------------------------------------------------------------------------
# GoalState -> Task
# ------------------------------------------------------------------------------------------------
def _goal(**fields):
    g = GoalState(request_id='r1', robot='monopod', min_final_time=0.5, max_final_time=1.0)
    g.initial_qpos = [0.0, -0.0788, 0.15, -0.3]
    g.goal_qpos = [0.2, math.nan, math.nan, -0.3]
    g.solver_overrides = [KeyValue(key='nodes', value='7'),
                          KeyValue(key=' friction ', value='0.8'),
                          KeyValue(key='eps_px', value='1e-5')]
    for k, v in fields.items():
        setattr(g, k, v)
    return g


def _model(name, settings):
    from ciscvx_core.pipeline import robot_model
    return robot_model(name, settings)


def test_task_from_goal_builds_the_task_and_settings_from_the_fields():
    from ciscvx_core.config import SolverSettings
    base = SolverSettings(substeps=5)
    task, settings, model = convert.task_from_goal(_goal(), _model, base)
    assert task.robot == 'monopod' and model.name == 'monopod'
    assert task.terrain == Terrain('flat')                     # empty type: flat
    np.testing.assert_array_equal(task.initial_qvel, np.zeros(4))   # empty: zeros
    assert np.all(np.isnan(task.goal_qvel))                    # empty: all free
    assert task.goal_qpos[0] == 0.2 and np.isnan(task.goal_qpos[1])
    assert (task.t_min, task.t_max) == (0.5, 1.0)
    assert not hasattr(task, 'solver')
    # the override strings are parsed once, by SolverSettings, on top of the base
    assert settings == SolverSettings(substeps=5, nodes=7, friction=0.8, eps_px=1e-5)
    assert isinstance(settings.nodes, int)
    g = _goal()
    g.terrain.type, g.terrain.amplitude, g.terrain.wavelength = ' Sinusoid', 0.05, 1.5
    g.initial_qpos = [0.0, 0.2, 0.15, -0.3]
    assert convert.task_from_goal(g, _model)[0].terrain == Terrain('sinusoid', 0.05, 1.5)


@pytest.mark.parametrize('fields, code', [
    (dict(robot='hexapod'), Outcome.UNKNOWN_ROBOT),
    (dict(solver_overrides=[KeyValue(key='nodes', value='7'), KeyValue(key='nodes', value='9')]),
     Outcome.INVALID_SOLVER_OVERRIDE),
    (dict(solver_overrides=[KeyValue(key=' ', value='7')]), Outcome.INVALID_SOLVER_OVERRIDE),
    (dict(solver_overrides=[KeyValue(key='warp', value='1')]), Outcome.INVALID_SOLVER_OVERRIDE),
    (dict(solver_overrides=[KeyValue(key='nodes', value='many')]),
     Outcome.INVALID_SOLVER_OVERRIDE),
    (dict(initial_qpos=[0.0, 0.0, 0.0]), Outcome.INVALID_STATE),
    (dict(initial_qvel=[0.0]), Outcome.INVALID_STATE),
    (dict(goal_qpos=[1.0, math.nan, math.nan, 3.0]), Outcome.GOAL_OUTSIDE_LIMITS),
    (dict(min_final_time=2.0), Outcome.INVALID_HORIZON),
])
def test_task_from_goal_names_the_problem(fields, code):
    with pytest.raises(TaskError) as err:
        convert.task_from_goal(_goal(**fields), _model)
    assert err.value.code is code and err.value.message


def test_task_from_goal_rejects_an_unknown_terrain():
    g = _goal()
    g.terrain.type = 'stairs'
    with pytest.raises(TaskError) as err:
        convert.task_from_goal(g, _model)
    assert err.value.code is Outcome.UNKNOWN_TERRAIN and 'stairs' in err.value.message


def test_a_task_file_and_its_goal_give_the_same_task():
    from ciscvx_core.io.tasks import load_task_file
    path = os.path.join(REPO, 'config', 'monopod_reduced.yaml')
    task, settings, _ = load_task_file(path, _model)
    goal = convert.goal_from_task_file(path, 'demo')
    assert goal.request_id == 'demo' and goal.robot == 'monopod'
    assert {kv.key: kv.value for kv in goal.solver_overrides} == dict(
        nodes='8', substeps='8', seed='0')
    task2, settings2, _ = convert.task_from_goal(goal, _model)
    assert settings2 == settings
    for name in ('robot', 'terrain', 't_min', 't_max'):
        assert getattr(task2, name) == getattr(task, name), name
    for name in ('initial_qpos', 'initial_qvel', 'goal_qpos', 'goal_qvel'):
        np.testing.assert_array_equal(getattr(task2, name), getattr(task, name))
    # a mapping works too; what no GoalState can carry is a ValueError
    d = {'robot': 'monopod', 'terrain': {'type': 'flat'}, 'initial': {'qpos': [0.0] * 4},
         'goal': {'qpos': [0.3, None, None, None]}, 'horizon': {'min': 0.4, 'max': 1.2},
         'solver': {'eps_px': 1e-5, 'refine_modes': True}}
    g = convert.goal_from_task_file(d)
    assert list(g.goal_qpos)[0] == 0.3 and all(math.isnan(v) for v in list(g.goal_qpos)[1:])
    assert [kv.value for kv in g.solver_overrides] == ['1e-05', 'true']
    with pytest.raises(ValueError):
        convert.goal_from_task_file(dict(d, goal=0))
    with pytest.raises(ValueError):
        convert.goal_from_task_file(os.path.join(REPO, 'no_such_task.yaml'))


def test_overrides_stay_text_and_the_core_parses_them_by_type():
    from ciscvx_core.config import SolverSettings
    kvs = [KeyValue(key='refine_modes', value='False'), KeyValue(key='eps_px', value='1e-4'),
           KeyValue(key='nodes', value='[' * 2000)]
    d = convert.overrides_from_msg(kvs)
    assert d == {'refine_modes': 'False', 'eps_px': '1e-4', 'nodes': '[' * 2000}
    with pytest.raises(ValueError, match='nodes must be an integer'):
        SolverSettings.from_dict(d)
    del d['nodes']
    assert SolverSettings.from_dict(d) == SolverSettings(refine_modes=False, eps_px=1e-4)
    # a task file's bools become 'true'/'false' overrides and come back as bools
    task = {'robot': 'monopod', 'initial': {'qpos': [0.0, 0.2, 0.15, -0.3]},
            'horizon': {'min': 0.4, 'max': 1.2}, 'solver': {'clamp_delta': False}}
    goal = convert.goal_from_task_file(task, 'demo')
    assert convert.task_from_goal(goal, _model)[1].clamp_delta is False


# ------------------------------------------------------------------------------------------------
# plans
# ------------------------------------------------------------------------------------------------
def test_multiarray_round_trip_and_layout():
    a = np.arange(24, dtype=float).reshape(4, 3, 2)
    msg = convert.multiarray(a, ('t', 'contact', 'component'))
    assert [d.label for d in msg.layout.dim] == ['t', 'contact', 'component']
    assert [d.size for d in msg.layout.dim] == [4, 3, 2]
    assert [d.stride for d in msg.layout.dim] == [24, 6, 2]
    np.testing.assert_array_equal(convert.multiarray_to_numpy(msg), a)
    msg.layout.dim[0].size = 5
    with pytest.raises(ValueError):
        convert.multiarray_to_numpy(msg)


def _fake_result(status=Outcome.MAX_ITERATIONS):
    """A stand-in for a ``SolveResult`` with the monopod model and a short plan, with an impact
    node (its time appears twice on the fine grid)."""
    from ciscvx_core.pipeline import robot_model
    from ciscvx_core.transcription.trajectory import joint_efforts
    model = robot_model('monopod')
    M, N, nc = 7, 3, 1
    t = np.array([0.0, 0.1, 0.2, 0.2, 0.3, 0.4, 0.5])
    qpos = np.tile(model.default_qpos, (M, 1))
    qpos[:, 0] = np.linspace(0, 0.1, M)
    tau = np.linspace(1, 7, M).reshape(M, 1)
    plan = CorePlan(
        robot=model.name, mjcf_path=model.mjcf_path, terrain=Terrain('flat'),
        joint_names=tuple(model.joint_names), actuator_names=tuple(model.actuator_names),
        contact_names=tuple(model.contact_names), t_nodes=np.array([0.0, 0.2, 0.5]), t=t,
        qpos=qpos, qvel=np.zeros((M, 4)), ctrl=tau / 100, tau=tau,
        contact_force=np.ones((M, nc, 2)), contact_impulse=np.zeros((N, nc, 2)),
        sd=np.zeros((M, nc)), xmax=np.zeros((M, 6)),
        contact_mode=np.array([[1], [2]], dtype=np.uint8),
        impact=np.array([[False], [True], [False]]), qacc=np.zeros((M, 4)),
        effort=joint_efforts(model, tau))
    ver = dict(passed=False, max_shooting_defect=0.1, max_joint_drift=0.0, max_penetration=0.0,
               max_complementarity=0.0, max_friction_cone=0.0, goal_distance=0.01,
               report='max_shooting_defect = 0.1 > 0.001')
    result = types.SimpleNamespace(
        status=status, valid=status.valid, message='reached max_iterations=5', plan=plan,
        model=model, iterations=5, solve_time_s=0.1, compile_time_s=0.0, delta=0.5,
        J_px=1.0, J_ep=0.1, cost=3.0, final_time_s=0.5,
        settings=types.SimpleNamespace(nodes=N, substeps=2),
        verification=types.SimpleNamespace(as_dict=lambda: ver))
    return result


def test_plan_to_msg_fills_every_field_consistently():
    result = _fake_result()
    plan = convert.plan_to_msg(result, 'req-9')
    assert plan.request_id == 'req-9' and plan.robot == 'monopod'
    assert plan.status == Plan.STATUS_MAX_ITERATIONS and plan.status_text == 'max_iterations'
    assert not plan.valid and plan.error_code.value == ErrorCode.NOT_CONVERGED
    traj = plan.joint_trajectory
    assert list(traj.joint_names) == ['rootx', 'rootz', 'rooty', 'knee']
    assert len(traj.points) == 7
    times = [convert.duration_to_seconds(p.time_from_start) for p in traj.points]
    np.testing.assert_allclose(times, result.plan.t, atol=1e-9)
    # effort: the knee's torque (N m) on the knee, zeros on the unactuated root joints
    efforts = np.array([p.effort for p in traj.points])
    np.testing.assert_allclose(efforts[:, 3], result.plan.tau[:, 0])
    assert np.all(efforts[:, :3] == 0)
    np.testing.assert_allclose(convert.multiarray_to_numpy(plan.ctrl), result.plan.ctrl)
    assert convert.multiarray_to_numpy(plan.contact_force).shape == (7, 1, 2)
    assert convert.multiarray_to_numpy(plan.contact_impulse).shape == (3, 1, 2)
    assert list(plan.contact_mode) == [Plan.MODE_STICK, Plan.MODE_SLIP]
    assert list(plan.impact) == [False, True, False]
    assert plan.stats.iterations == 5 and plan.stats.nodes == 3 and plan.stats.substeps == 2
    assert plan.verification.max_shooting_defect == 0.1 and not plan.verification.passed
    assert 'shooting' in plan.verification.report
    # without effort in the plan, the model's actuator map gives the same efforts
    result.plan = result.plan.replace(effort=None)
    again = convert.plan_to_msg(result, 'req-9')
    assert [list(p.effort) for p in again.joint_trajectory.points] == efforts.tolist()


def test_plan_from_msg_reads_back_what_plan_to_msg_wrote():
    result = _fake_result()
    back = convert.plan_from_msg(convert.plan_to_msg(result, 'x'))
    assert isinstance(back, CorePlan)
    src = result.plan
    for name in ('robot', 'mjcf_path', 'terrain', 'joint_names', 'actuator_names',
                 'contact_names'):
        assert getattr(back, name) == getattr(src, name), name
    for name in ('t_nodes', 't', 'qpos', 'qvel', 'ctrl', 'contact_force', 'contact_impulse',
                 'sd', 'xmax', 'contact_mode', 'impact', 'effort'):
        np.testing.assert_allclose(getattr(back, name), getattr(src, name), atol=1e-9,
                                   err_msg=name)
    assert back.impact.dtype == bool and back.contact_mode.dtype == np.uint8
    assert back.tau is None and back.qacc is None and back.link_segments is None
    assert back.check() is back
    np.testing.assert_allclose(back.at(0.25)[0], src.at(0.25)[0])
    assert back.at(0.25)[3] is None


def test_plan_from_msg_of_a_minimal_message():
    """A hand-made message with only the joint trajectory: the rest is None."""
    traj = convert.joint_trajectory(['a', 'b'], [0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 2)),
                                    np.ones((2, 2)))
    plan = convert.plan_from_msg(Plan(joint_trajectory=traj, robot='monopod'))
    assert plan.ctrl is None and plan.terrain is None and plan.t_nodes is None
    assert plan.contact_force is None and plan.impact is None and plan.contact_names == ()
    np.testing.assert_array_equal(plan.effort, np.ones((2, 2)))
    assert plan.duration == 1.0


def test_valid_only_when_converged_and_preempt_message():
    plan = convert.plan_to_msg(_fake_result(Outcome.CONVERGED), 'a')
    assert plan.valid and plan.error_code.value == ErrorCode.NONE
    plan = convert.plan_to_msg(_fake_result(Outcome.VERIFICATION_FAILED), 'a')
    assert not plan.valid and plan.error_code.value == ErrorCode.VERIFICATION_FAILED
    plan = convert.plan_to_msg(_fake_result(Outcome.CANCELED), 'a', preempted=True)
    assert not plan.valid and plan.error_code.value == ErrorCode.PREEMPTED
    assert plan.status == Plan.STATUS_CANCELED and plan.status_text == 'canceled'
    assert plan.message.startswith('preempted')
    # preemption only turns a cancel into PREEMPTED; a solve that finished stays what it was
    plan = convert.plan_to_msg(_fake_result(Outcome.MAX_ITERATIONS), 'a', preempted=True)
    assert plan.error_code.value == ErrorCode.NOT_CONVERGED


def test_empty_plan_of_every_unsolved_outcome():
    for outcome in Outcome:
        if outcome.kind == 'solve':
            continue
        plan = convert.empty_plan('q', outcome, 'why', robot='monopod')
        assert (plan.status, plan.error_code.value) == convert.codes(outcome)
        assert plan.status_text == convert.PLAN_STATUS_TEXT[plan.status]
        assert not plan.valid and plan.message == 'why' and plan.robot == 'monopod'
        assert not plan.joint_trajectory.points


def test_plan_from_msg_rejects_malformed_plans():
    result = _fake_result()

    def broken(edit):
        plan = convert.plan_to_msg(result, 'x')
        edit(plan)
        return plan

    cases = {
        'decrease': lambda p: setattr(p.joint_trajectory.points[3], 'time_from_start',
                                      convert.seconds_to_duration(0.05)),
        'non-finite': lambda p: p.joint_trajectory.points[2].positions.__setitem__(0, math.nan),
        'positions': lambda p: setattr(p.joint_trajectory.points[1], 'positions', [0.0]),
        'efforts': lambda p: setattr(p.joint_trajectory.points[1], 'effort', [0.0]),
        'at least 2': lambda p: setattr(p.joint_trajectory, 'points', []),
        'zero duration': lambda p: [setattr(q, 'time_from_start',
                                            convert.seconds_to_duration(0.0))
                                    for q in p.joint_trajectory.points],
        'ctrl': lambda p: setattr(p.ctrl.layout.dim[0], 'size', 3),
        'actuators': lambda p: setattr(p, 'ctrl', convert.multiarray(
            np.zeros((7, 2)), ('t', 'a'))),
        'joint names': lambda p: setattr(p.joint_trajectory, 'joint_names', []),
        'contact_force': lambda p: setattr(p, 'contact_force', convert.multiarray(
            np.zeros((6, 1, 2)), ('t', 'c', 'k'))),
        'contact_mode': lambda p: setattr(p, 'contact_mode', [1, 1, 1]),
        'no t_nodes': lambda p: setattr(p, 't_nodes', []),
    }
    convert.plan_from_msg(broken(lambda p: None))
    for match, edit in cases.items():
        with pytest.raises(convert.PlanError, match=match):
            convert.plan_from_msg(broken(edit))


# ------------------------------------------------------------------------------------------------
# robot info
# ------------------------------------------------------------------------------------------------
def test_fill_robot_info_of_the_monopod():
    model = _model('monopod', None)
    r = convert.fill_robot_info(GetRobotInfo.Response(), model)
    assert r.success and r.message == ''
    assert list(r.joint_names) == ['rootx', 'rootz', 'rooty', 'knee']
    assert list(r.actuator_names) == ['knee'] and list(r.contact_names) == list(
        model.contact_names)
    assert all(math.isinf(v) for v in list(r.joint_range_min)[:3])
    j = list(model.joint_names_hinge).index('knee')
    assert (r.joint_range_min[3], r.joint_range_max[3]) == tuple(model.joint_range[j])
    np.testing.assert_allclose(r.default_qpos, model.default_qpos)
    np.testing.assert_allclose(r.torque_max, model.tau_max)


# ------------------------------------------------------------------------------------------------
# deprecated names (kept until the nodes call the functions above)
# ------------------------------------------------------------------------------------------------
