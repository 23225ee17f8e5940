"""ciscvx_ros.convert: status/error mapping, GoalState -> task, SolveResult -> Plan -> arrays."""
import math
import types

import numpy as np
import pytest
from ciscvx_interfaces.msg import ErrorCode, GoalState, Plan
from diagnostic_msgs.msg import KeyValue

from ciscvx_ros import convert


def test_every_solve_status_maps_to_a_plan_status_and_error_code():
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
        assert convert.outcome(status) == pair
    preempted = (Plan.STATUS_CANCELED, ErrorCode.PREEMPTED)
    assert convert.outcome('canceled', preempted=True) == preempted
    # preemption only turns a cancel into PREEMPTED; a solve that finished stays what it was
    assert convert.outcome('max_iterations', preempted=True)[1] == ErrorCode.NOT_CONVERGED
    assert convert.outcome('no such status')[1] == ErrorCode.UNKNOWN
    # the core's solve statuses are all covered
    from ciscvx_core.pipeline import VERIFICATION_FAILED
    from ciscvx_core.scp.status import ScpStatus
    for s in list(ScpStatus) + [VERIFICATION_FAILED]:
        assert str(s) in convert.SOLVE_OUTCOMES


def test_every_task_error_code_maps_to_an_error_code():
    from ciscvx_core.transcription.task import TASK_ERROR_CODES
    for code in TASK_ERROR_CODES:
        assert code in convert.TASK_ERROR_CODES
    assert convert.task_error_code('unknown_robot') == ErrorCode.UNKNOWN_ROBOT
    assert convert.task_error_code('goal_outside_limits') == ErrorCode.GOAL_OUTSIDE_LIMITS
    assert convert.error_name(ErrorCode.BUSY) == 'BUSY'
    assert convert.error_name(ErrorCode(value=ErrorCode.TIMEOUT)) == 'TIMEOUT'


def _goal():
    g = GoalState(request_id='r1', robot='monopod', min_final_time=0.5, max_final_time=1.0)
    g.initial_qpos = [0.0, -0.08, 0.15, -0.3]
    g.goal_qpos = [0.2, math.nan, math.nan, -0.3]
    g.solver_overrides = [KeyValue(key='nodes', value='7'),
                          KeyValue(key='friction', value='0.8')]
    return g


def test_goal_to_task_dict_and_back():
    d = convert.goal_to_task_dict(_goal())
    assert d['robot'] == 'monopod'
    assert d['terrain'] == {'kind': 'flat'}          # empty terrain type means flat
    assert d['initial']['qvel'] is None               # empty: zeros (core default)
    assert d['goal']['qvel'] is None                  # empty: all free
    assert math.isnan(d['goal']['qpos'][1]) and d['goal']['qpos'][0] == 0.2
    assert d['horizon'] == {'min': 0.5, 'max': 1.0}
    assert d['solver'] == {'nodes': '7', 'friction': '0.8'}   # text: the core parses it
    g = _goal()
    g.terrain.type = 'sinusoid'
    g.terrain.amplitude, g.terrain.wavelength = 0.05, 1.5
    assert convert.goal_to_task_dict(g)['terrain'] == {'kind': 'sinusoid', 'amplitude': 0.05,
                                                       'wavelength': 1.5}
    # the task-file form round-trips through a GoalState
    task = {'robot': 'monopod', 'terrain': {'type': 'flat'},
            'initial': {'qpos': [0.0, -0.08, 0.15, -0.3]},
            'goal': {'qpos': [0.3, None, None, None]},
            'horizon': {'min': 0.4, 'max': 1.2}, 'solver': {'nodes': 9, 'eps_px': 1e-5}}
    back = convert.goal_to_task_dict(convert.goal_from_task_dict(task, 'demo'))
    assert back['goal']['qpos'][0] == 0.3 and all(math.isnan(v) for v in back['goal']['qpos'][1:])
    assert back['horizon'] == {'min': 0.4, 'max': 1.2}
    from ciscvx_core.config import SolverSettings
    assert SolverSettings.from_dict(back['solver']) == SolverSettings(nodes=9, eps_px=1e-5)


def test_overrides_stay_text_and_the_core_parses_them_by_type():
    from ciscvx_core.config import SolverSettings
    g = _goal()
    g.solver_overrides = [KeyValue(key='refine_modes', value='False'),
                          KeyValue(key='eps_px', value='1e-4'),
                          KeyValue(key='nodes', value='[' * 2000)]
    d = convert.goal_to_task_dict(g)['solver']
    assert d == {'refine_modes': 'False', 'eps_px': '1e-4', 'nodes': '[' * 2000}
    with pytest.raises(ValueError, match='nodes must be an integer'):
        SolverSettings.from_dict(d)
    del d['nodes']
    assert SolverSettings.from_dict(d) == SolverSettings(refine_modes=False, eps_px=1e-4)
    # a task file's bools become 'true'/'false' overrides and come back as bools
    task = {'robot': 'monopod', 'initial': {'qpos': [0.0, -0.08, 0.15, -0.3]},
            'horizon': {'min': 0.4, 'max': 1.2}, 'solver': {'clamp_delta': False}}
    back = convert.goal_to_task_dict(convert.goal_from_task_dict(task, 'demo'))['solver']
    assert SolverSettings.from_dict(back).clamp_delta is False


def test_malformed_overrides_are_reported():
    g = _goal()
    g.solver_overrides = [KeyValue(key='nodes', value='7'), KeyValue(key='nodes', value='9')]
    with pytest.raises(convert.OverrideError, match='more than once'):
        convert.goal_to_task_dict(g)
    g.solver_overrides = [KeyValue(key=' ', value='7')]
    with pytest.raises(convert.OverrideError, match='empty key'):
        convert.goal_to_task_dict(g)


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


def _fake_result(status='max_iterations'):
    """A stand-in for a ``SolveResult`` with the monopod model and a short trajectory, with
    an impact node (its time appears twice on the fine grid)."""
    from ciscvx_core.pipeline import robot_model
    model = robot_model('monopod')
    M, N, nc = 7, 3, 1
    t = np.array([0.0, 0.1, 0.2, 0.2, 0.3, 0.4, 0.5])
    qpos = np.tile(model.default_qpos, (M, 1))
    qpos[:, 0] = np.linspace(0, 0.1, M)
    arrays = dict(
        t=t, t_nodes=np.array([0.0, 0.2, 0.5]), joint_names=np.array(model.joint_names),
        actuator_names=np.array(model.actuator_names), qpos=qpos, qvel=np.zeros((M, 4)),
        tau=np.linspace(1, 7, M).reshape(M, 1), ctrl=np.linspace(1, 7, M).reshape(M, 1) / 100,
        xmax=np.zeros((M, 6)), contact_names=np.array(model.contact_names),
        contact_force=np.ones((M, nc, 2)), contact_impulse=np.zeros((N, nc, 2)),
        sd=np.zeros((M, nc)), contact_mode=np.array([[1], [2]], dtype=np.uint8),
        impact=np.array([[False], [True], [False]]), terrain='{"kind": "flat"}')
    ver = dict(passed=False, max_shooting_defect=0.1, max_joint_drift=0.0, max_penetration=0.0,
               max_complementarity=0.0, max_friction_cone=0.0, goal_distance=0.01,
               report='max_shooting_defect = 0.1 > 0.001')
    result = types.SimpleNamespace(
        status=status, valid=status == 'converged', message='reached max_iterations=5',
        model=model, iterations=5, solve_time_s=0.1, compile_time_s=0.0, delta=0.5,
        J_px=1.0, J_ep=0.1, cost=3.0, final_time_s=0.5,
        settings=types.SimpleNamespace(nodes=N, substeps=2),
        verification=types.SimpleNamespace(as_dict=lambda: ver))
    return result, arrays


def test_result_to_plan_fills_every_field_consistently():
    result, arrays = _fake_result()
    plan = convert.result_to_plan(result, 'req-9', arrays=arrays)
    assert plan.request_id == 'req-9' and plan.robot == 'monopod'
    assert plan.status == Plan.STATUS_MAX_ITERATIONS and plan.status_text == 'max_iterations'
    assert not plan.valid and plan.error_code.value == ErrorCode.NOT_CONVERGED
    traj = plan.joint_trajectory
    assert list(traj.joint_names) == ['rootx', 'rootz', 'rooty', 'knee']
    assert len(traj.points) == 7
    times = [convert.duration_to_seconds(p.time_from_start) for p in traj.points]
    np.testing.assert_allclose(times, arrays['t'], atol=1e-9)
    # effort: the knee's torque (N m) on the knee, zeros on the unactuated root joints
    efforts = np.array([p.effort for p in traj.points])
    np.testing.assert_allclose(efforts[:, 3], arrays['tau'][:, 0])
    assert np.all(efforts[:, :3] == 0)
    np.testing.assert_allclose(convert.multiarray_to_numpy(plan.ctrl), arrays['ctrl'])
    assert convert.multiarray_to_numpy(plan.contact_force).shape == (7, 1, 2)
    assert convert.multiarray_to_numpy(plan.contact_impulse).shape == (3, 1, 2)
    assert list(plan.contact_mode) == [Plan.MODE_STICK, Plan.MODE_SLIP]
    assert list(plan.impact) == [False, True, False]
    assert plan.stats.iterations == 5 and plan.stats.nodes == 3 and plan.stats.substeps == 2
    assert plan.verification.max_shooting_defect == 0.1 and not plan.verification.passed
    assert 'shooting' in plan.verification.report
    # the plan decodes back for the tracker
    back = convert.plan_to_arrays(plan)
    np.testing.assert_allclose(back['qpos'], arrays['qpos'])
    np.testing.assert_allclose(back['ctrl'], arrays['ctrl'])
    assert back['terrain'] == {'kind': 'flat'}


def test_valid_only_when_converged_and_preempt_message():
    result, arrays = _fake_result('converged')
    plan = convert.result_to_plan(result, 'a', arrays=arrays)
    assert plan.valid and plan.error_code.value == ErrorCode.NONE
    result, arrays = _fake_result('verification_failed')
    plan = convert.result_to_plan(result, 'a', arrays=arrays)
    assert not plan.valid and plan.error_code.value == ErrorCode.VERIFICATION_FAILED
    result, arrays = _fake_result('canceled')
    plan = convert.result_to_plan(result, 'a', arrays=arrays, preempted=True)
    assert not plan.valid and plan.error_code.value == ErrorCode.PREEMPTED
    assert plan.message.startswith('preempted')


def test_plan_to_arrays_rejects_malformed_plans():
    result, arrays = _fake_result()
    good = convert.result_to_plan(result, 'x', arrays=arrays)

    def broken(edit):
        plan = convert.result_to_plan(result, 'x', arrays=arrays)
        edit(plan)
        return plan

    convert.plan_to_arrays(good)
    cases = {
        'decrease': lambda p: setattr(p.joint_trajectory.points[3], 'time_from_start',
                                      convert.seconds_to_duration(0.05)),
        'non-finite': lambda p: p.joint_trajectory.points[2].positions.__setitem__(0, math.nan),
        'positions': lambda p: setattr(p.joint_trajectory.points[1], 'positions', [0.0]),
        'at least 2': lambda p: setattr(p.joint_trajectory, 'points', []),
        'ctrl': lambda p: setattr(p.ctrl.layout.dim[0], 'size', 3),
        'joint names': lambda p: setattr(p.joint_trajectory, 'joint_names', []),
    }
    for match, edit in cases.items():
        with pytest.raises(convert.PlanError, match=match):
            convert.plan_to_arrays(broken(edit))
