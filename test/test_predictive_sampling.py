"""Predictive sampling on mujoco.rollout and the HalfCheetah-v5 study (issue 6), CI-sized."""
import json
import os

import mujoco
import numpy as np
import pytest

from ciscvx_core.experiments import cheetah_env as ce
from ciscvx_core.experiments import half_cheetah as hc
from ciscvx_core.control import predictive_sampling as ps
from ciscvx_core.plan import Plan
from ciscvx_core.robots import load_robot

GEAR = np.array([120.0, 90.0, 60.0, 120.0, 60.0, 30.0])


@pytest.fixture(scope='module')
def model():
    return ce.planning_model()


@pytest.fixture(scope='module')
def q0():
    return load_robot('half_cheetah').default_qpos.copy()


def gait_controls(K, amp=0.6, hz=2.0):
    t = 0.05 * np.arange(K)
    phase = np.array([0.0, 0.5, 1.0, np.pi, np.pi + 0.5, np.pi + 1.0])
    return amp * np.sin(2 * np.pi * hz * t[:, None] + phase)


# ------------------------------------------------------------------------------------------------
# Spline policy
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize('kind', ps.SPLINE_KINDS)
def test_spline_interpolates_knots(kind):
    rng = np.random.default_rng(0)
    kt = np.array([0.0, 0.1, 0.25, 0.4, 0.6])
    knots = rng.uniform(-1, 1, (3, 5, 2))                      # a batch of 3 splines
    np.testing.assert_allclose(ps.spline_eval(kt, knots, kt, kind), knots, atol=1e-12)
    # constant extrapolation outside the knot range
    out = ps.spline_eval(kt, knots, [-1.0, 2.0], kind)
    np.testing.assert_allclose(out[:, 0], knots[:, 0])
    np.testing.assert_allclose(out[:, 1], knots[:, -1])
    mid = 0.5 * (kt[1:] + kt[:-1])
    vals = ps.spline_eval(kt, knots, mid, kind)
    if kind == 'zero':
        np.testing.assert_allclose(vals, knots[:, :-1])
    elif kind == 'linear':
        np.testing.assert_allclose(vals, 0.5 * (knots[:, 1:] + knots[:, :-1]))
    # every kind reproduces a constant; linear and cubic reproduce a linear function
    const = np.ones((5, 2)) * 0.3
    np.testing.assert_allclose(ps.spline_eval(kt, const, np.linspace(0, 0.6, 31), kind), 0.3)
    if kind != 'zero':
        lin = np.stack([kt, -2 * kt], axis=1)
        tq = np.linspace(0, 0.6, 31)
        np.testing.assert_allclose(ps.spline_eval(kt, lin, tq, kind),
                                   np.stack([tq, -2 * tq], axis=1), atol=1e-12)


def test_spline_policy_shift_is_a_receding_horizon():
    pol = ps.SplinePolicy(5, 0.4, -np.ones(2), np.ones(2), kind='cubic')
    pol.knots = np.random.default_rng(1).uniform(-0.9, 0.9, (5, 2))
    old = ps.SplinePolicy(5, 0.4, -np.ones(2), np.ones(2), kind='cubic', knots=pol.knots)
    pol.shift(0.1)
    np.testing.assert_allclose(pol.knot_times, 0.1 + np.linspace(0, 0.4, 5))
    # the new knots are the old spline at the new knot times (held past the old horizon)
    np.testing.assert_allclose(pol.knots, old(pol.knot_times))
    np.testing.assert_allclose(pol.knots[-1], old.knots[-1])
    np.testing.assert_allclose(pol(pol.knot_times), pol.knots)
    # values are clipped to the control range
    pol.knots = 5 * np.ones((5, 2))
    assert np.all(pol(np.linspace(0.1, 0.5, 9)) == 1.0)


# ------------------------------------------------------------------------------------------------
# Sampler
# ------------------------------------------------------------------------------------------------
def test_rollouts_predict_the_env_exactly(model):
    """The planning model (extra sensors) and the control hold reproduce env.step exactly."""
    env = ce.make_env()
    env.reset(seed=3)
    u = env.unwrapped
    state = ps.get_state(u.model, u.data)
    acts = gait_controls(8)
    # 9 zero-order-hold knots 0.05 s apart: knot k is the control of env step k
    cfg = ps.SamplerConfig(n_samples=1, horizon_s=0.4, n_knots=9, spline='zero', frame_skip=5)
    with ps.PredictiveSampler(model, lambda ro: np.zeros(len(ro.ctrl)), cfg) as s:
        s.policy.t0 = state[0]
        np.testing.assert_allclose(np.diff(s.policy.knot_times), 0.05)
        knots = np.concatenate([acts, acts[-1:]])[None]
        ro = s.rollout(state, knots, warmstart=u.data.qacc_warmstart)
    np.testing.assert_allclose(ro.ctrl[0], acts)
    for k, a in enumerate(acts):
        env.step(a)
        np.testing.assert_allclose(ro.qpos[0, k + 1], u.data.qpos, atol=1e-12)
        np.testing.assert_allclose(ro.qvel[0, k + 1], u.data.qvel, atol=1e-9)
    env.close()


def test_sampling_step_never_worse_than_nominal(model, q0):
    obj = ce.BaselineObjective(model)
    d = mujoco.MjData(model)
    d.qpos[:] = q0
    mujoco.mj_forward(model, d)
    state = ps.get_state(model, d)
    cfg = ps.SamplerConfig(n_samples=16, horizon_s=0.3, n_knots=4, noise=0.5, frame_skip=5,
                           seed=0)
    rng = np.random.default_rng(0)
    with ps.PredictiveSampler(model, obj, cfg) as s:
        for trial in range(5):
            nominal = rng.uniform(-1, 1, (4, 6))
            s.reset(nominal, t0=0.0)
            step = s.plan(state)
            assert step.best_cost <= step.nominal_cost
            assert step.best_cost == np.min(step.costs)
            # the reported costs are the objective of those knots, re-rolled independently
            again = obj(s.rollout(state, np.stack([nominal, step.knots])))
            np.testing.assert_allclose(again, [step.nominal_cost, step.best_cost], rtol=1e-12)
            np.testing.assert_allclose(s.policy.knots, step.knots)     # kept as the nominal
    # with zero noise every perturbation equals the nominal: the nominal (index 0) is kept
    cfg0 = ps.SamplerConfig(n_samples=8, horizon_s=0.3, n_knots=4, noise=0.0, frame_skip=5)
    with ps.PredictiveSampler(model, obj, cfg0) as s:
        s.reset(nominal, t0=0.0)
        step = s.plan(state)
        assert step.best == 0 and np.all(step.costs == step.costs[0])
    # an extra candidate that is optimal for the objective is the one kept
    target = np.full((4, 6), 0.7)
    with ps.PredictiveSampler(model, lambda ro: np.sum((ro.ctrl - 0.7) ** 2, axis=(1, 2)),
                              cfg) as s:
        step = s.plan(state, extra=[target])
        assert step.best == 1 and step.best_cost == 0.0 < step.nominal_cost
        np.testing.assert_allclose(step.action, 0.7)


def test_baseline_moves_forward_without_falling(model):
    metrics, trace = hc.run_baseline(model, seed=0, sampler=dict(hc.BASELINE_SAMPLER,
                                                                 n_samples=32),
                                     duration_s=1.0)
    assert metrics['n_steps'] == 20
    assert metrics['distance_m'] > 0.3, metrics['distance_m']
    assert metrics['falls'] == 0
    assert metrics['max_abs_pitch'] < ce.FALL_PITCH
    assert metrics['replay_reward_diff'] < 1e-9        # closed loop and replay agree


# ------------------------------------------------------------------------------------------------
# Scoring with the real env
# ------------------------------------------------------------------------------------------------
def test_env_evaluation_reproduces_gymnasium_reward():
    acts = np.random.default_rng(2).uniform(-1.2, 1.2, (30, 6))   # some outside the range
    metrics, trace = ce.evaluate_actions(acts, seed=7)
    env = ce.make_env()
    env.reset(seed=7)
    x0 = env.unwrapped.data.qpos[0]
    total, xs = 0.0, []
    for a in acts:
        _, r, term, trunc, info = env.step(np.clip(a, -1, 1))
        total += r
        xs.append(info['x_position'])
    env.close()
    assert metrics['env_reward'] == pytest.approx(total, rel=1e-12, abs=1e-12)
    a = np.clip(acts, -1, 1)
    assert metrics['torque_cost'] == pytest.approx(np.sum((GEAR * a) ** 2) * 0.05, rel=1e-12)
    assert metrics['distance_m'] == pytest.approx(xs[-1] - x0, abs=1e-12)
    assert metrics['seed'] == 7 and metrics['n_steps'] == 30 and metrics['dt'] == 0.05
    np.testing.assert_allclose(metrics['actions'], a)
    assert metrics['max_abs_pitch'] == pytest.approx(np.max(np.abs(trace['qpos'][:, 2])))
    # the env reward is forward velocity minus 0.1 |a|^2
    v = np.diff(trace['qpos'][:, 0]) / 0.05
    assert metrics['env_reward'] == pytest.approx(np.sum(v - 0.1 * np.sum(a ** 2, 1)), rel=1e-9)


def test_warm_start_reference_from_an_env_rollout():
    """The solve's warm start from a rollout: torques gear·a held over each step, feet on the
    ground below 1 cm clearance (the model's contact order), forward travel scaled to the goal;
    the problem accepts it."""
    from ciscvx_core.pipeline import robot_model
    acts = gait_controls(20)
    metrics, trace = ce.evaluate_actions(acts, seed=0)
    robot = robot_model('half_cheetah')
    x0, dist = trace['qpos'][0, 0], metrics['distance_m']
    ref = hc.reference_from_rollout(robot, trace, metrics['actions'], goal_x=x0 + 2.0)
    ref.validate(robot)
    np.testing.assert_allclose(ref.t, 0.05 * np.arange(21))
    np.testing.assert_allclose(ref.qpos[:, 0] - x0, (trace['qpos'][:, 0] - x0) * 2.0 / dist)
    np.testing.assert_allclose(ref.qvel[:, 0], trace['qvel'][:, 0] * 2.0 / dist)
    np.testing.assert_allclose(ref.qpos[:, 1:], trace['qpos'][:, 1:])
    np.testing.assert_allclose(ref.tau[:20], GEAR * np.clip(acts, -1, 1))
    assert robot.contact_names == ('bfoot', 'ffoot')
    assert not ref.contact[0].any(), 'the env starts above the ground'
    np.testing.assert_array_equal(ref.contact[1:], trace['foot_clearance'] < 0.01)
    assert ref.contact.any()


# ------------------------------------------------------------------------------------------------
# Tracking
# ------------------------------------------------------------------------------------------------
def test_plan_reference_is_right_continuous_at_impacts():
    t = np.array([0.0, 0.5, 0.5, 1.0])            # an impact node at 0.5: pre, then post
    q = np.array([[0.0], [1.0], [5.0], [6.0]])
    ref = ps.PlanReference.from_arrays(dict(t=t, qpos=q, qvel=q, ctrl=q, tau=q))
    at = ref.at([0.25, 0.5, 0.75, 1.0, 3.0])['qpos'][:, 0]
    np.testing.assert_allclose(at, [0.5, 5.0, 5.5, 6.0, 6.0])
    # a view over the core Plan's one interpolation (times relative to the plan's start)
    late = ps.PlanReference(ps.plan_from_trajectory(t + 2.0, q, q, q, q))
    times = [0.25, 0.5, 0.75]
    np.testing.assert_allclose(late.at(times)['qpos'], ref.at(times)['qpos'], atol=1e-12)
    assert isinstance(ref.plan, Plan) and ref.duration == 1.0
    with pytest.raises(ValueError, match='non-decreasing'):
        ps.plan_from_trajectory(t[::-1], q, q, q, q)


def test_tracking_stays_close_and_beats_open_loop(q0):
    m = mujoco.MjModel.from_xml_path(ce.xml_path())
    K = 30
    U = gait_controls(K)
    ref = ps.rollout_reference(m, q0, np.zeros(m.nv), U, frame_skip=5)
    rng = np.random.default_rng(1)
    dq = np.zeros(m.nq)
    dq[1], dq[2] = 0.05, 0.1
    dq[3:] = rng.normal(0, 0.15, 6)
    dv = rng.normal(0, 0.3, m.nv)

    def rms(q):
        return float(np.sqrt(np.mean((np.asarray(q) - ref['qpos']) ** 2)))

    # the reference is feasible: replaying its controls from its start reproduces it
    assert rms(ps.rollout_reference(m, q0, np.zeros(m.nv), U, 5)['qpos']) < 1e-12
    open_loop = rms(ps.rollout_reference(m, q0 + dq, dv, U, frame_skip=5)['qpos'])
    cfg = ps.SamplerConfig(n_samples=32, horizon_s=0.3, n_knots=4, noise=0.1, frame_skip=5)
    tracker = ps.PlanTracker(m, ref, cfg)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = q0 + dq, dv
    mujoco.mj_forward(m, d)
    qs = [d.qpos.copy()]
    for _ in range(K):
        d.ctrl[:] = tracker.control_from_data(d)
        mujoco.mj_step(m, d, nstep=5)
        qs.append(d.qpos.copy())
    tracker.close()
    tracked = rms(qs)
    assert tracked < 0.12, tracked
    assert tracked < 0.75 * open_loop, (tracked, open_loop)


# ------------------------------------------------------------------------------------------------
# The command and its JSON contract
# ------------------------------------------------------------------------------------------------
def test_curve_placement():
    curve = [dict(distance_m=1.0, torque_cost=100.0, env_reward=10.0),
             dict(distance_m=3.0, torque_cost=300.0, env_reward=50.0)]
    p = hc.place_on_curve(dict(distance_m=2.0, torque_cost=150.0, env_reward=33.0), curve)
    assert p['inside_curve'] and p['baseline_torque_cost'] == pytest.approx(200.0)
    assert p['torque_improvement'] == pytest.approx(0.25)
    assert p['env_reward_improvement'] == pytest.approx(0.1)
    assert not hc.place_on_curve(dict(distance_m=5.0, torque_cost=1.0, env_reward=1.0),
                                 curve)['inside_curve']


def test_command_contract_labels_an_unconverged_plan_and_reuses_a_baseline_at_equal_seeds(
        tmp_path, q0):
    m = mujoco.MjModel.from_xml_path(ce.xml_path())
    plan = ps.rollout_reference(m, q0, np.zeros(m.nv), gait_controls(12), frame_skip=5)
    plan_dir = tmp_path / 'plan'
    plan_dir.mkdir()
    np.savez(plan_dir / 'solution.npz', **plan)
    with open(plan_dir / 'summary.json', 'w') as f:
        json.dump(dict(status='max_iterations', valid=False, message='reached max'), f)
    out = tmp_path / 'out'
    hc.main(['--out', str(out), '--plan', str(plan_dir / 'solution.npz'), '--seeds', '0',
             '--sweep-noise', '0.5', '--sweep-ctrl', '', '--duration', '0.5', '--samples', '16',
             '--no-figures'])
    with open(out / 'cheetah.json') as f:
        res = json.load(f)
    assert set(res) == {'ci_scvx_tracked', 'ps_baseline'}
    b, t = res['ps_baseline'], res['ci_scvx_tracked']
    for k in hc.METRIC_KEYS + ('seed', 'actions'):
        assert k in b and k in t
    assert len(b['actions']) == 10 and b['seed'] == 0
    assert b['sweep']['noise'][0]['value'] == 0.5
    # not converged: no CI-SCvx numbers at the top level, the best iterate labelled
    assert t['status'] == 'max_iterations' and t['converged'] is False
    assert t['env_reward'] is None and t['actions'] is None
    best = t['unconverged_best_iterate']
    assert 'NOT CONVERGED' in best['label'] and len(best['actions']) == 10
    # the recorded actions re-score to the reported numbers
    again, _ = ce.evaluate_actions(best['actions'], best['seed'])
    assert again['env_reward'] == pytest.approx(best['env_reward'], abs=1e-12)
    assert os.path.exists(out / 'rollouts.npz')
    # tracked by iLQR on the env's model at its 50 ms step (the default), planned torque beside
    assert t['tracker'] == 'mpc' and best['mpc']['config']['frame_skip'] == 5
    assert best['mpc']['solves'] == 10
    (row,) = best['tracking_per_seed']
    assert row['torque_planned'] > 0 and row['torque_ratio'] == pytest.approx(
        row['torque_executed_during_plan'] / row['torque_planned'])

    # the same baseline reused by a second run: identical runs, its origin recorded
    again_dir = tmp_path / 'again'
    hc.main(['--out', str(again_dir), '--plan', str(plan_dir / 'solution.npz'), '--seeds', '0',
             '--sweep-noise', '0.5', '--sweep-ctrl', '', '--duration', '0.5',
             '--baseline', str(out / 'cheetah.json'), '--no-figures'])
    with open(again_dir / 'cheetah.json') as f:
        b2 = json.load(f)['ps_baseline']
    assert b2['reused_from'] == str(out / 'cheetah.json')
    assert b2['actions'] == b['actions'] and b2['sweep'] == b['sweep']
    # ... and refused for other seeds, since the comparison is at equal seeds
    with pytest.raises(ValueError, match='this run asks for'):
        hc.main(['--out', str(tmp_path / 'other'), '--plan', str(plan_dir / 'solution.npz'),
                 '--seeds', '0,1', '--sweep-noise', '0.5', '--sweep-ctrl', '',
                 '--duration', '0.5', '--baseline', str(out / 'cheetah.json'), '--no-figures'])


def test_warm_start_is_the_cheapest_fall_free_run_near_the_goal():
    def run(d, t, falls=0):
        return (dict(distance_m=d, torque_cost=t, falls=falls), None)
    runs = {(0.1, 0.1, 0): run(1.4, 17000.0),           # too short
            (0.1, 0.1, 1): run(3.19, 20114.0),          # within 10 % of 3.2 m: the pick
            (0.1, 0.1, 2): run(3.23, 27136.0),
            (0.5, 0.8, 0): run(3.5, 15000.0, falls=1),  # cheapest, but it fell
            (0.5, 0.1, 0): run(8.7, 67320.0),           # too far
            (0.5, 1.0, 2): run(3.98, 29447.0)}
    assert hc.pick_warm_start(runs, 3.2) == (0.1, 0.1, 1)
    # none near enough: the one closest to the goal
    assert hc.pick_warm_start({k: runs[k] for k in [(0.1, 0.1, 0), (0.5, 0.1, 0)]},
                              3.2) == (0.1, 0.1, 0)
    with pytest.raises(ValueError, match='no baseline run'):
        hc.pick_warm_start({}, 3.2)
    assert hc.task_distance(hc.default_task()) == pytest.approx(3.2)
