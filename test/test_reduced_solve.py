"""A reduced monopod solve (8 nodes) from the naive initialization, with the default method.

The task is the shipped ``config/monopod_reduced.yaml`` (0.2 m forward in 0.4–1.0 s). The
assertions are the physics of the plan, not the numbers of one run: Algorithm 1 ends (by its own
criteria, or early once its contact modes stand still) and the refinement converges, every
continuous-time check of the verification holds between nodes, the
contact sequence found by the solver has flight, sustained contact and an impact, and the plan
replayed by our own dynamics ends at the goal.
"""
import json
import os

import numpy as np
import pytest

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from ciscvx_core.io.outputs import summary_dict
from ciscvx_core.io.tasks import load_task_file
from ciscvx_core.pipeline import build_problem, robot_model, solve

TASK = os.path.join(os.path.dirname(__file__), '..', 'config', 'monopod_reduced.yaml')


@pytest.fixture(scope='module')
def reduced():
    task, settings, model = load_task_file(TASK, robot_model)
    return task, settings, model, solve(task, settings, model=model)


def test_reduced_monopod_converges_and_verifies(reduced):
    task, settings, model, result = reduced
    assert result.status == 'converged', result.message
    assert result.valid
    ver = result.verification
    assert ver.passed, ver.report
    # each figure against its stated tolerance (the verification's own gate, spelled out)
    assert ver.max_penetration <= settings.tol_penetration
    assert ver.max_complementarity <= settings.tol_complementarity
    assert ver.max_shooting_defect <= settings.tol_defect
    assert ver.max_joint_drift <= settings.tol_joint_drift
    assert ver.goal_distance <= settings.tol_goal
    last = result.history[-1]           # the refinement's, at δ_min, by its criteria
    assert last.delta <= settings.delta_min * (1 + 1e-9)
    # J_px at the fixed weight (the ratio test of refine_prox_growth may have moved w_px)
    assert last.J_px * (last.w_px / settings.w_px) ** 2 <= settings.eps_px
    assert last.J_ep <= settings.eps_ep


def test_reduced_monopod_refinement_holds_the_modes_of_algorithm_1(reduced):
    """Algorithm 1 ran first: with the default ``refine_after_stable`` it stopped once its
    contact modes had stood for that many iterates at δ ≤ ``refine_switch_ratio`` δ_min (the
    literal rule: δ down to δ_min and line 2's criteria). Then the mode-fixed refinement
    converged at δ_min and its iterate is the plan; the modes it held are those of the plan,
    and a loaded foot neither creeps nor lifts beyond the refinement's bounds between nodes."""
    task, settings, model, result = reduced
    ref = result.refinement
    assert ref is not None and ref.used and ref.status == 'converged', ref
    n1 = result.iterations - ref.iterations
    assert n1 > 0 and ref.iterations > 0
    alg1 = result.history[:n1]
    assert alg1[0].delta == settings.delta0
    if settings.refine_after_stable:
        assert result.profile.algorithm1_end == 'modes_stable'
        stop, = result.profile.early_stops
        assert stop['iteration'] == n1 and stop['refinement'] == 'converged'
        assert alg1[-1].delta <= settings.refine_switch_ratio * settings.delta_min
        assert alg1[-1].J_ep <= settings.eps_ep
    else:
        assert alg1[-1].delta_next <= settings.delta_min
    assert all(r.rule == 'fixed' and r.delta == min(alg1[-1].delta_next, settings.delta_min)
               for r in result.history[n1:])
    summary = summary_dict(result)['refinement']
    assert summary == dict(status='converged', message=ref.message, iterations=ref.iterations,
                           modes=tuple(ref.modes), used=True)
    assert json.loads(json.dumps(summary))['modes'] == list(ref.modes)
    held = np.array([list(m) for m in ref.modes]).T != 'F'          # (N−1, nc)
    assert np.array_equal(held, result.contact_modes > 0)
    ver = result.verification
    scales = build_problem(task, settings, model).scales
    # fine-grid peaks may exceed the bounds at the RK points only by the inter-sample wiggle
    assert ver.max_loaded_slip <= 1.25 * settings.refine_slip * scales.velocity
    assert ver.max_loaded_lift <= 1.25 * settings.refine_lift * scales.length


def test_reduced_monopod_finds_a_contact_sequence(reduced):
    task, settings, model, result = reduced
    modes = result.contact_modes[:, 0]
    assert (modes == 0).any(), f'no flight phase: {modes}'
    assert (modes > 0).any(), f'no sustained contact: {modes}'
    assert result.impacts[1:].any(), 'no impact after the start'
    plan = result.plan
    # flight intervals carry no load; some contact interval carries the body (stance)
    t, force = plan.t, plan.contact_force[:, 0, 1]
    weight = float(np.sum(model.link_mass)) * 9.81
    edges = plan.t_nodes
    stance = []
    for k, mode in enumerate(modes):
        inside = (t > edges[k] + 1e-9) & (t < edges[k + 1] - 1e-9)
        if mode == 0:
            assert force[inside].max() < 0.02 * weight, k
        else:
            stance.append(force[inside].mean())
    assert max(stance) > 0.5 * weight, stance


def test_reduced_monopod_reaches_the_goal_with_its_own_dynamics(reduced):
    task, settings, model, result = reduced
    plan = result.plan
    assert plan.qpos[0] == pytest.approx(model.default_qpos, abs=1e-9)
    assert plan.qpos[-1, 0] == pytest.approx(0.2, abs=settings.tol_goal)
    assert task.t_min - 1e-9 <= result.final_time_s <= task.t_max + 1e-9
    # the stance foot never sinks more than the tolerance between nodes
    assert plan.sd.min() >= -settings.tol_penetration


def test_reduced_monopod_summary_has_the_phase_profile_and_one_history_row_per_iteration(
        reduced):
    """``summary.json``'s ``profile`` splits the iterations into the δ descent, the δ_min tail
    and the refinement (they add up to ``iterations``; the refinement's count is its own), and
    ``history`` has one row per iteration with its phase, in that order."""
    task, settings, model, result = reduced
    summary = json.loads(json.dumps(summary_dict(result), allow_nan=False))
    prof, rows = summary['profile'], summary['history']
    by = {name: prof['phases'][name]['iterations'] for name in ('descent', 'tail', 'refine')}
    assert sum(by.values()) == result.iterations == len(rows)
    assert by['descent'] > 0 and by['refine'] == result.refinement.iterations
    assert [r['iteration'] for r in rows] == list(range(1, result.iterations + 1))
    order = {'descent': 0, 'tail': 1, 'refine': 2}
    assert [order[r['phase']] for r in rows] == sorted(order[r['phase']] for r in rows)
    assert all((r['phase'] == 'descent') == (r['delta'] > settings.delta_min) for r in rows
               if r['phase'] != 'refine')
    assert sum(prof['updates'].values()) == by['descent'] + by['tail']
    assert prof['phases']['refine']['last'] == result.iterations
    seconds = sum(p['seconds'] for p in prof['phases'].values())
    steps = sum(result.phase_ms[k] for k in ('linearize', 'canonicalize', 'solve', 'other'))
    assert seconds == pytest.approx(1e-3 * steps, rel=1e-9)
    assert rows[0]['delta'] == settings.delta0 and rows[-1]['rule'] == 'fixed'
    assert all(r['solve_ms'] > 0 for r in rows)
    # the convergence figure marks where each later phase begins
    from ciscvx_core.plots import convergence_figure
    marks = [a.text for a in convergence_figure(rows).layout.annotations]
    assert 'mode-fixed refinement' in marks


def test_reduced_monopod_refinement_ratio_test_converges_in_fewer_iterations_than_fixed_w_px(
        reduced):
    """From the same early stop of Algorithm 1, the refinement with the ratio test on its
    proximal weight (``refine_prox_growth``, the default) and with w_px fixed (1, the literal
    rule) both converge to plans that verify, with torques within 2 %; the ratio test takes
    fewer iterations."""
    from ciscvx_core import scp
    from ciscvx_core.pipeline import _refine, modes_stable
    from ciscvx_core.transcription.trajectory import verify
    task, settings, model, result = reduced
    assert settings.refine_prox_growth > 1.0 and settings.refine_after_stable > 0
    problem = build_problem(task, settings, model)
    state = scp.run(problem, scp.init(problem, problem.initial_guess(), settings.scp()),
                    stop_when=modes_stable(problem, settings))
    alg1 = scp.result(state)
    assert alg1.early_stop
    out = {}
    for growth in (settings.refine_prox_growth, 1.0):
        p = build_problem(task, settings.replace(refine_prox_growth=growth), model)
        combined, refinement, _ = _refine(p, alg1)
        assert refinement.used, refinement.message
        sol = p.layout.unpack(combined.z)
        assert verify(p, sol).passed
        aug = p.aug
        torque = (sol['Xm'][-1, aug.cost] - sol['Xp'][0, aug.cost]) * p.scales.cost
        out[growth] = (refinement.iterations, torque * p.scales.t_nominal,
                       [r.w_px for r in combined.history[alg1.iterations:]])
    (n_ratio, torque_ratio, w_ratio), (n_fixed, torque_fixed, w_fixed) = out.values()
    assert set(w_fixed) == {settings.w_px} and min(w_ratio) < settings.w_px
    assert n_ratio < n_fixed
    assert torque_ratio == pytest.approx(torque_fixed, rel=0.02)
