"""The CVXPY benchmark baseline (benchmarks/cvxpy_baseline.py) solves the same subproblems as ours.

Both formulations (OpenSCvx-style per node, vectorized) must reach our canonicalizer's optimum:
on a tiny random ConvexSubproblem with every constraint kind, and on two real SCP iterates of the
monopod transcription. The real iterates are re-solved with moderate weights and tight
tolerances: with the paper's w_ep = 5e4 the subproblem objective is ~1e6 and a relative gap of
1e-8 leaves a z error of ~1e-3, which is the solvers' accuracy, not the formulation's.
"""
import os
import sys

import numpy as np
import pytest

cp = pytest.importorskip('cvxpy')

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from benchmarks import bench_iteration  # noqa: E402
from benchmarks import cvxpy_baseline as cb  # noqa: E402
from ciscvx_core.canonical import Objective, SubproblemSettings  # noqa: E402

TOL = 1e-9
CLARABEL = dict(tol_gap_abs=TOL, tol_gap_rel=TOL, tol_feas=TOL)


def _check(layout, ours, base, rtol=1e-5, w_px=None):
    """Same objective (relative ``rtol``) and the same optimizer ẑ.

    ẑ agrees to ``rtol`` relative, or, with ``w_px``, to what the solvers' tolerance allows:
    the proximal term w_px·‖ẑ − ẑ̄‖² makes the subproblem w_px-strongly convex in ẑ
    (f(ẑ) − f* ≥ w_px‖ẑ − ẑ*‖²), so two iterates within a gap of TOL·|f| of the optimum are
    within 2·sqrt(TOL·|f| / w_px) of each other — at the monopod iterates' f ≈ 400–550 and
    w_px = 5 that is ~6e-4, while the two solvers' ẑ differ by ~4e-5 in the Γ block. A wrong
    formulation moves ẑ by far more (and the objective, which is checked to 1e-5 relative).
    """
    for o, b in zip(ours, base['iterates']):
        assert b['status'] in ('optimal', 'optimal_inaccurate'), b['status']
        assert abs(o.objective - b['objective']) <= rtol * max(1.0, abs(o.objective))
        zo, zb = layout.to_scaled(o.z), b['zhat']
        tol = rtol * max(1.0, np.max(np.abs(zb)))
        if w_px is not None:
            tol = max(tol, 2.0 * np.sqrt(TOL * max(1.0, abs(o.objective)) / w_px))
        assert np.max(np.abs(zo - zb)) <= tol


@pytest.mark.parametrize('formulation', cb.FORMULATIONS)
def test_random_subproblem_same_optimum(formulation):
    from test_canonical import W_EP, W_PX, Instance
    inst = Instance(3)
    spec = cb.spec_from_problem(inst.layout, inst.groups, W_PX, W_EP, CLARABEL)
    rng = np.random.default_rng(11)
    n = inst.layout.n
    diag = np.where(np.arange(n) % 3 == 0, 0.0, 0.7)       # fixed across iterates
    ours, its = [], []
    for _ in range(2):
        zbar, data, obj = inst.random_data(rng)
        obj = Objective(diag=diag, linear=obj.linear)
        inst.sub.update(zbar, data, obj, W_PX, W_EP)
        res = inst.sub.solve()
        assert res.ok
        ours.append(res)
        its.append(cb.plain_iterate(spec, zbar, data, obj))
    base = cb.run_inprocess(spec, its, formulation)
    assert base['status'] == 'ok' and base['size']['n'] > 0
    _check(inst.layout, ours, base)


W_PX, W_EP_REAL = 5.0, 20.0


@pytest.fixture(scope='module')
def monopod_iterates():
    """Two iterates of a small monopod problem (nodes 5, substeps 2) with our optima: the
    linearizations at the initial guesses of seeds 0 and 1 (delta 1 and 0.5). Two initial guesses
    rather than an SCP step: the transcription is being tuned and its second small-N subproblem
    currently ends in a Clarabel numerical error (for CVXPY's Clarabel as well)."""
    from ciscvx_core.canonical import ConvexSubproblem
    from ciscvx_core.config import SolverSettings
    from ciscvx_core.pipeline import build_problem, robot_model
    # RK4: two RKF5 steps of ~0.15 s overflow at these naive iterates (see integrator_order)
    settings = SolverSettings(nodes=5, substeps=2, integrator_order=4)
    model = robot_model('monopod', settings)
    problem = build_problem(bench_iteration.forward_task(model), settings, model)
    sub = ConvexSubproblem(problem.layout, problem.groups, SubproblemSettings(
        tol_gap_abs=TOL, tol_gap_rel=TOL, tol_feas=TOL))
    spec = cb.spec_from_problem(problem.layout, problem.groups, W_PX, W_EP_REAL, CLARABEL)
    ours, its = [], []
    for seed, delta in ((0, settings.delta0), (1, 0.5 * settings.delta0)):
        z = problem.initial_guess(seed=seed)
        lin = problem.linearize(z, delta)
        sub.update(z, lin.data, lin.objective, W_PX, W_EP_REAL)
        res = sub.solve()
        assert res.ok, res.message
        ours.append(res)
        its.append(cb.plain_iterate(spec, z, lin.data, lin.objective))
    return problem.layout, spec, its, ours


@pytest.mark.parametrize('formulation', cb.FORMULATIONS)
def test_monopod_iterates_same_optimum(monopod_iterates, formulation):
    layout, spec, its, ours = monopod_iterates
    base = cb.run_inprocess(spec, its, formulation)
    assert base['status'] == 'ok'
    assert min(base['size'].values()) > 0
    _check(layout, ours, base, w_px=W_PX)


def test_isolated_run_reports_a_result():
    """The memory-capped subprocess returns timings, or a failure as a value."""
    from test_canonical import W_EP, W_PX, Instance
    inst = Instance(4)
    spec = cb.spec_from_problem(inst.layout, inst.groups, W_PX, W_EP, CLARABEL)
    zbar, data, obj = inst.random_data(np.random.default_rng(1))
    its = [cb.plain_iterate(spec, zbar, data, obj)]
    res = cb.run_isolated(spec, its, 'per_node', mem_limit_gb=4.0, time_limit_s=120.0)
    assert res['status'] == 'ok', res.get('message')
    assert res['peak_rss_mb'] > 0 and res['compile_s'] > 0
    tiny = cb.run_isolated(spec, its, 'per_node', mem_limit_gb=4.0, time_limit_s=0.2)
    assert tiny['status'] == 'timeout'
