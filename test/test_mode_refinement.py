"""Mode-fixed refinement: the branch rows of Ψ, the stance rows, the mode reading, and their
Jacobians (central differences) in a refinement problem."""
import dataclasses
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from ciscvx_core.config import ScpSettings, SolverSettings
from ciscvx_core.dynamics import fischer_burmeister
from ciscvx_core.pipeline import build_problem, robot_model
from ciscvx_core.transcription import nodes
from ciscvx_core.transcription.augmented import N_CC
from ciscvx_core.transcription.modes import ModeFix, mode_fix
from ciscvx_core.transcription.task import make_task


def test_psi_branch_codes_select_fb_or_one_side():
    """Code 0 keeps FB^δ(a, b); 1 gives a − ε, 2 gives b − ε (two contacts, three pairs)."""
    rng = np.random.default_rng(0)
    y0, y1 = (jnp.asarray(rng.uniform(lo, lo + 1, 2 * N_CC)) for lo in (0, 1))
    d = np.asarray(y1 - y0).reshape(2, N_CC)
    a = np.stack([d[:, 0], d[:, 0], d[:, 3]], -1).reshape(-1)
    b = np.stack([d[:, 1], d[:, 2], d[:, 4]], -1).reshape(-1)
    delta, eps = 0.3, 1e-4
    fb = np.asarray(fischer_burmeister(a, b, delta))
    np.testing.assert_allclose(nodes.psi(2, y1, y0, delta), fb, rtol=1e-12)
    branch = np.array([0, 1, 2, 2, 1, 0])
    rows = np.asarray(nodes.psi(2, y1, y0, delta, branch=branch, eps=eps))
    expect = np.where(branch == 1, a - eps, np.where(branch == 2, b - eps, fb))
    np.testing.assert_allclose(rows, expect, rtol=1e-12)


def test_stance_rows_bound_lambda_both_ways_and_the_lift_and_vanish_when_masked():
    lam = np.array([[0.004, -0.001], [-0.006, 0.0], [0.001, 0.02]])     # (P=3, nc=2)
    sd = np.array([[0.0, 0.1], [0.002, 0.2], [0.0005, 0.3]])
    rows = np.asarray(nodes.stance_rows(lam, sd, np.array([1.0, 0.0]), 0.003, 0.001))
    rows = rows.reshape(3, 3, 2)
    np.testing.assert_allclose(rows[0, :, 0], lam[:, 0] - 0.003)
    np.testing.assert_allclose(rows[1, :, 0], -lam[:, 0] - 0.003)
    np.testing.assert_allclose(rows[2, :, 0], sd[:, 0] - 0.001)
    assert np.all(rows[:2, :, 1] == -0.003) and np.all(rows[2, :, 1] == -0.001), \
        'a masked contact adds only satisfied rows'
    assert (rows[:2, :, 0].max(axis=0) > 0).tolist() == [True, True, False]
    assert (rows[2, :, 0] > 0).tolist() == [False, True, False]


def test_fixed_delta_settings():
    s = ScpSettings(delta0=1e-3, delta_min=1e-3, fixed_delta=True)
    assert s.fixed_delta
    with pytest.raises(ValueError, match='delta_min'):
        ScpSettings(delta0=1e-3, delta_min=1e-3)


def _monopod_task(settings):
    """The small monopod task of these tests: 0.3 m forward on flat ground in 0.4-1 s."""
    model = robot_model('monopod', settings)
    goal = np.full(model.nq_mj, np.nan)
    goal[0] = model.default_qpos[0] + 0.3
    task = make_task(model, terrain={'kind': 'flat'}, initial_qpos=model.default_qpos,
                     goal_qpos=goal, t_min=0.4, t_max=1.0)
    return model, task


@pytest.fixture(scope='module')
def refinement_problem():
    settings = SolverSettings(nodes=4, substeps=3, verify_substeps=12)
    model, task = _monopod_task(settings)
    return build_problem(task, settings, model,
                         modes=ModeFix.free(settings.nodes - 1, model.n_contacts))


def _held(p, branch=None):
    """A :class:`ModeFix` of ``p``'s shape that holds every contact on every interval."""
    K, nc = p.N - 1, p.model.n_contacts
    branch = np.zeros((K, 3 * nc)) if branch is None else branch
    return ModeFix(branch=branch, contact=np.ones((K, nc), bool), slide=np.zeros((K, nc), bool))


def test_mode_fix_reads_flight_stick_and_slide(refinement_problem):
    p = refinement_problem
    sol = p.layout.unpack(p.initial_guess())
    aug, S = p.aug, sol['S']
    avg = np.array([[1.0, 0.0, 1e-4, 0.0, 0.9],     # loaded, sticking (γ = 0)
                    [1e-5, 0.02, 0.5, 0.1, 1e-5],   # flight: φ ≈ 0, the foot moves
                    [0.8, 0.0, 1e-4, 0.2, 1e-5]])   # loaded, sliding on the cone (ρ ≈ 0)
    y = np.zeros((p.N, N_CC))
    y[1:] = np.cumsum(avg * (S / p.scales.t_nominal)[:, None], axis=0)
    sol['Xm'][:, aug.cc] = y
    sol['Xp'][:, aug.cc] = y
    fix = mode_fix(p, sol)
    assert fix.describe() == ['SFL']
    assert fix.contact[:, 0].tolist() == [True, False, True]
    # (φ, sd), (φ, λ), (γ, ρ) per interval
    assert fix.branch.tolist() == [[2, 0, 1], [1, 1, 2], [2, 0, 2]]
    # a load below refine_min_load, or a foot partly lifted (avg sd > avg φ), reads as flight
    assert mode_fix(p, sol, min_load=0.9).describe() == ["SFF"]


def test_stance_hold_keeps_peak_load_times_bound_within_the_pair_share(refinement_problem):
    """refine_pair_share: on a held interval whose FOH load peaks at φ (over m g), the stance
    bounds become share·tol/φ where φ·ε would exceed share·tol; light and flight intervals
    keep ε; share 0 leaves every bound as set."""
    from ciscvx_core.transcription.modes import peak_loads
    p = refinement_problem
    s = p.settings
    sol = p.layout.unpack(p.initial_guess())
    na = p.model.n_act
    F = p.scales.force
    sol['U'][:, :, na + 1] = np.array([[4.0, 1.0], [0.5, 0.2], [-1.0, 6.0]]) * F
    np.testing.assert_allclose(peak_loads(p, sol)[:, 0], [4.0, 0.5, 6.0])
    contact = np.array([[True], [True], [False]])
    y = np.zeros((p.N, N_CC))
    avg = np.array([[1.0, 0.0, 1e-4, 0.0, 0.9], [1.0, 0.0, 1e-4, 0.0, 0.9],
                    [1e-5, 0.02, 0.5, 0.1, 1e-5]])
    y[1:] = np.cumsum(avg * (sol['S'] / p.scales.t_nominal)[:, None], axis=0)
    sol['Xm'][:, p.aug.cc] = y
    sol['Xp'][:, p.aug.cc] = y
    fix = mode_fix(p, sol, pair_share=0.5)
    assert fix.contact.tolist() == contact.tolist()
    eps = max(s.refine_slip, s.refine_lift)
    bound = eps / fix.hold[:, 0]
    # interval 0: 4 m g -> 0.5 tol / 4; interval 1: 0.5 m g x eps is within 0.5 tol already
    np.testing.assert_allclose(bound[:2], [0.5 * s.tol_complementarity / 4.0, eps])
    assert fix.hold[2, 0] == 1.0 and fix.stance_mask[2, 0] == 0.0, 'flight: no stance rows'
    assert 4.0 * bound[0] <= 0.5 * s.tol_complementarity * (1 + 1e-12)
    np.testing.assert_allclose(fix.stance_mask[:, 0], [fix.hold[0, 0], 1.0, 0.0])
    assert np.all(mode_fix(p, sol).hold == 1.0)
    # the stance row m λ − ε ≤ 0 with m = hold holds λ to ε / hold
    lam = np.array([[0.9 * bound[0]], [1.1 * bound[0]]])
    rows = np.asarray(nodes.stance_rows(lam, np.zeros_like(lam), fix.stance_mask[0],
                                        s.refine_slip, s.refine_lift)).reshape(3, 2)
    assert (rows[0] <= 0).tolist() == [True, False]
    with pytest.raises(ValueError, match='hold'):
        ModeFix(branch=fix.branch, contact=fix.contact, slide=fix.slide,
                hold=np.full(fix.contact.shape, 0.5))


def test_refinement_rows_match_central_differences(refinement_problem):
    """The branch rows of Ψ and the stance rows: Jacobians against central differences."""
    p0 = refinement_problem
    rng = np.random.default_rng(4)
    branch = rng.integers(0, 3, p0.modes.branch.shape).astype(float)
    p = build_problem(p0.task, p0.settings, p0.model, modes=_held(p0, branch))
    z = p.initial_guess() + 1e-2 * p.layout.scale * rng.standard_normal(p.layout.n)
    lin = p.linearize(z, 0.05)
    groups = {g.name: g for g in p.groups}
    for name in ('psi', 'stance'):
        dz = rng.standard_normal(p.layout.n) * p.layout.scale
        h = 1e-6
        fd = (p.linearize(z + h * dz, 0.05).data[name].value
              - p.linearize(z - h * dz, 0.05).data[name].value) / (2 * h)
        pred = sum(np.einsum('krw,kw->kr', lin.data[name].jac[i], dz[t.cols])
                   for i, t in enumerate(groups[name].terms))
        scale = np.abs(fd).max()
        assert scale > 0, name
        assert np.abs(fd - pred).max() <= 1e-6 * scale, name


@pytest.mark.parametrize('refine_eps_px, expected', [(1e-4, 1e-4), (0.0, 1e-6)])
def test_refinement_runs_at_fixed_delta_with_its_own_tolerances(monkeypatch, refine_eps_px,
                                                                expected):
    """The refinement's SCP: Algorithm 1's δ held fixed, its own iteration limit and J_px
    tolerance (0: ε_px), Algorithm 1's J_ep tolerance and penalty weight, raised where J_ep
    stalls (refine_penalty_stall); not converged -> Algorithm 1's plan."""
    from ciscvx_core import pipeline, scp
    settings = SolverSettings(nodes=4, substeps=3, verify_substeps=12, max_iterations=2,
                              refine_eps_px=refine_eps_px, refine_max_iterations=7)
    model, task = _monopod_task(settings)
    problem = build_problem(task, settings, model)
    res = scp.solve(problem, problem.initial_guess(), settings.scp())
    seen = {}

    def fake_solve(rp, z0, ps, callback=None, should_stop=None):
        seen.update(problem=rp, settings=ps)
        return res
    monkeypatch.setattr(pipeline.scp, 'solve', fake_solve)
    combined, ref, _ = pipeline._refine(problem, res)
    ps = seen['settings']
    assert seen['problem'].stance and ps.fixed_delta and ps.delta0 == res.delta
    fix = mode_fix(problem, problem.layout.unpack(res.z), settings.refine_min_load)
    np.testing.assert_array_equal(seen['problem'].modes.branch, fix.branch)
    np.testing.assert_array_equal(seen['problem'].modes.contact, fix.contact)
    assert not problem.stance and not problem.modes.contact.any(), 'Algorithm 1 unchanged'
    assert ps.max_iterations == 7 and ps.eps_px == expected and ps.eps_ep == settings.eps_ep
    assert ps.penalty_stall == settings.refine_penalty_stall > 0 and ps.w_ep == settings.w_ep
    assert not ref.used and combined.best_iteration == res.best_iteration
    np.testing.assert_array_equal(combined.z, res.z)


@pytest.mark.parametrize('passes, share, second_converges, calls', [
    (2, 0.6, True, 1), (2, 0.6, False, 1), (1, 0.6, True, 0), (2, 0.0, True, 0)])
def test_a_plan_missing_the_pairs_is_refined_again_from_itself(monkeypatch, passes, share,
                                                               second_converges, calls):
    """refine_pair_passes: a converged refinement whose plan misses tol_complementarity is
    refined once more from that plan (its bounds then read at its loads); the plan is the
    second refinement's only when that converged, and both refinements' iterations count.
    One pass in all, or refine_pair_share 0, refines nothing more."""
    from ciscvx_core import pipeline, scp
    from ciscvx_core.outcome import Outcome
    settings = SolverSettings(nodes=4, substeps=3, verify_substeps=12, max_iterations=3,
                              refine_pair_passes=passes, refine_pair_share=share)
    model, task = _monopod_task(settings)
    problem = build_problem(task, settings, model)
    first = dataclasses.replace(scp.solve(problem, problem.initial_guess(), settings.scp()),
                                status=Outcome.CONVERGED)
    z2 = first.z + 1e-3 * problem.layout.scale
    seen = []

    def fake_refine(p, res, callback=None, should_stop=None, stop_when=None):
        seen.append(res)
        r2 = dataclasses.replace(res, iterations=5, z=z2)
        combined = scp.chain(res, r2, second_converges, label='mode-fixed refinement')
        return combined, pipeline.Refinement(
            status=Outcome.CONVERGED if second_converges else Outcome.MAX_ITERATIONS,
            message='second', iterations=5, modes=('S',), used=second_converges), 0.0
    monkeypatch.setattr(pipeline, '_refine', fake_refine)
    verified = pipeline.verify(problem, problem.layout.unpack(first.z))
    missed = dataclasses.replace(verified, passed=False,
                                 max_complementarity=2 * settings.tol_complementarity)
    refinement = pipeline.Refinement(status=Outcome.CONVERGED, message='first',
                                     iterations=first.iterations, modes=('S',), used=True)
    res, ref, ver, _, _ = pipeline._pair_passes(problem, first, refinement, missed)
    assert len(seen) == calls
    if not calls:
        assert res is first and ref is refinement and ver is missed
        return
    assert seen[0] is first, 'refined from the plan of the first refinement'
    assert res.iterations == first.iterations + 5
    if second_converges:
        np.testing.assert_array_equal(res.z, z2)
        assert ref.iterations == first.iterations + 5 and ref.used
        assert ver.max_complementarity == pipeline.verify(
            problem, problem.layout.unpack(z2)).max_complementarity
    else:
        np.testing.assert_array_equal(res.z, first.z)
        assert ref is refinement and ver is missed and 'did not converge' in res.message
    # a plan within tol_complementarity is not refined again
    seen.clear()
    pipeline._pair_passes(problem, first, refinement, verified if
                          verified.max_complementarity <= settings.tol_complementarity
                          else dataclasses.replace(verified, max_complementarity=0.0))
    assert not seen


def test_stance_rows_on_a_finer_integration_hold_between_the_substep_points(refinement_problem):
    """``refine_substeps``: the stance rows come from their own, finer RK integration of the
    interval (here 2× the dynamics' substeps). Every other point of it is one of the coarse
    integration's substep instants, so λ and sd there agree with the coarse rows up to the RK
    error (a few % at 3 substeps of a perturbed guess); the rows in between are new, and their
    count is 3 (P + 1) nc."""
    p0 = refinement_problem
    p = build_problem(p0.task, p0.settings, p0.model, modes=_held(p0))
    s = p.settings.replace(refine_substeps=2 * p.settings.substeps)
    fine = build_problem(p.task, s, p.model, modes=_held(p0))
    nc, K = p.model.n_contacts, p.N - 1
    rows = {g.name: g.r for g in fine.groups if g.name == 'stance'}
    assert rows['stance'] == 3 * (2 * p.settings.substeps + 1) * nc
    rng = np.random.default_rng(7)
    z = p.initial_guess() + 1e-2 * p.layout.scale * rng.standard_normal(p.layout.n)
    coarse_v = p.linearize(z, 0.05).data['stance'].value.reshape(K, 3, -1, nc)
    fine_v = fine.linearize(z, 0.05).data['stance'].value.reshape(K, 3, -1, nc)
    assert fine_v.shape[2] == 2 * coarse_v.shape[2] - 1
    np.testing.assert_array_equal(fine_v[:, :, 0], coarse_v[:, :, 0])   # same start point
    spread = np.abs(coarse_v).max()
    assert spread > 0
    np.testing.assert_allclose(fine_v[:, :, ::2], coarse_v, atol=5e-2 * spread)
    # the points in between are not copies of their neighbours
    assert np.abs(fine_v[:, 0, 1::2] - fine_v[:, 0, :-1:2]).max() > 5e-2 * spread


def test_a_verification_failure_keeps_the_refinement_note(monkeypatch):
    """Algorithm 1 converged (the literal rule: to its own criteria), the refinement did not,
    the plan fails verification: the message says both (the verification report replaced the
    note before)."""
    from ciscvx_core import pipeline, scp
    from ciscvx_core.outcome import Outcome
    settings = SolverSettings(nodes=4, substeps=3, verify_substeps=12, refine_after_stable=0,
                              restart_start_stall=0)
    model, task = _monopod_task(settings)
    stages = []

    def fake_solve(problem, z0, ps, callback=None, should_stop=None):
        stages.append(ps.fixed_delta)
        status = Outcome.MAX_ITERATIONS if ps.fixed_delta else Outcome.CONVERGED
        return scp.ScpResult(status=status, message=f'fake {status.value}', iterations=1,
                             z=np.array(z0), history=[], delta=1e-3, J_px=0.0, J_ep=0.0,
                             cost=0.0, solve_time_s=0.0, phase_ms={}, best_iteration=0)
    monkeypatch.setattr(pipeline.scp, 'solve', fake_solve)
    out = pipeline.solve(task, settings, model=model)      # the naive guess: not physical
    assert stages == [False, True]
    assert out.status is Outcome.VERIFICATION_FAILED and not out.valid
    assert not out.verification.passed
    assert out.message.startswith('converged at the nodes, but ')
    assert out.message.endswith('(mode-fixed refinement not used: fake max_iterations)')
    assert out.refinement.status == 'max_iterations' and not out.refinement.used


def test_a_new_mode_fix_is_a_new_problem_on_the_same_compiled_kernel(refinement_problem):
    """The variant's arrays are traced arguments: problems of two fixes share one kernel set,
    and linearizing the second compiles nothing; their Ψ rows follow their own branch codes."""
    p0 = refinement_problem
    z = p0.initial_guess()
    p0.linearize(z, 0.05)
    size = p0.kernels.linearize._cache_size()
    K, nc = p0.N - 1, p0.model.n_contacts
    first = np.full((K, 3 * nc), 1.0)
    p1 = build_problem(p0.task, p0.settings, p0.model, modes=_held(p0, first))
    p2 = build_problem(p0.task, p0.settings, p0.model, modes=_held(p0, 2.0 * first))
    assert p1.kernels is p0.kernels and p2.kernels is p0.kernels
    v1, v2 = (q.linearize(z, 0.05).data['psi'].value for q in (p1, p2))
    assert p0.kernels.linearize._cache_size() == size
    assert not np.array_equal(v1, v2)
    np.testing.assert_array_equal(p0.modes.branch, 0.0), 'the free problem is not changed'


def test_algorithm_1_and_the_refinement_run_on_one_compiled_kernel(refinement_problem):
    """The stance rows are switched by a traced flag: the free problem of Algorithm 1 and a
    refinement problem share the kernel set, the second compiles nothing, Algorithm 1 gets no
    stance group and the refinement's held contacts get live rows."""
    rp = refinement_problem
    free = build_problem(rp.task, rp.settings, rp.model)
    held = build_problem(rp.task, rp.settings, rp.model, modes=_held(rp))
    assert free.kernels is rp.kernels and held.kernels is rp.kernels
    assert not free.stance and free.params['stance'] == 0.0 and held.params['stance'] == 1.0
    z = free.initial_guess()
    d_free = free.linearize(z, 0.05).data
    size = free.kernels.linearize._cache_size()
    d_held = held.linearize(z, 0.05).data
    assert free.kernels.linearize._cache_size() == size
    assert 'stance' not in d_free and 'stance' in d_held
    eps = (rp.settings.refine_slip, rp.settings.refine_lift)
    assert not np.all(np.isin(d_held['stance'].value, [0.0, -eps[0], -eps[1]])), \
        'rows are live (neither the zeros of Algorithm 1 nor masked rows)'
    assert np.any(d_held['stance'].jac[0]), 'and have a Jacobian'
    for g in d_free:                     # same branch codes: only the stance rows differ
        np.testing.assert_array_equal(d_held[g].value, d_free[g].value)


def test_mode_fix_is_read_only_and_checks_its_shapes():
    fix = ModeFix.free(3, 2)
    assert fix.branch.shape == (3, 6) and fix.stance_mask.shape == (3, 2)
    assert not fix.branch.any() and not fix.contact.any()
    with pytest.raises(ValueError):
        fix.branch[0, 0] = 1.0
    with pytest.raises(ValueError, match='branch has shape'):
        ModeFix(branch=np.zeros((3, 5)), contact=np.zeros((3, 2)), slide=np.zeros((3, 2)))
    with pytest.raises(ValueError, match='branch codes'):
        ModeFix(branch=np.full((3, 6), 3.0), contact=np.zeros((3, 2)), slide=np.zeros((3, 2)))
    settings = SolverSettings(nodes=4, substeps=3, verify_substeps=12)
    model, task = _monopod_task(settings)
    with pytest.raises(ValueError, match='modes are of'):
        build_problem(task, settings, model, modes=ModeFix.free(5, model.n_contacts))


def test_named_rows_of_theta_and_psi_index_their_rows_contact_major():
    assert nodes.theta_rows(nodes.THETA_NONPENETRATION, 3).tolist() == [4, 9, 14]
    assert nodes.theta_rows(nodes.THETA_SD, 2).tolist() == [0, 5]
    assert nodes.psi_rows(nodes.PSI_RHO, 3).tolist() == [2, 5, 8]
    assert nodes.psi_rows(nodes.PSI_SD, 1).tolist() == [0]
    kinds = (nodes.THETA_SD, nodes.THETA_RESTITUTION, nodes.THETA_SLIP, nodes.THETA_CONE,
             nodes.THETA_NONPENETRATION)
    assert sorted(kinds) == list(range(nodes.THETA_ROWS))
    assert sorted((nodes.PSI_SD, nodes.PSI_LAMBDA, nodes.PSI_RHO)) == list(range(nodes.PSI_ROWS))
    # Ψ's rows are FB of the pairs PSI_PAIRS names, at the rows psi_rows gives
    rng = np.random.default_rng(1)
    y0, y1 = (jnp.asarray(rng.uniform(lo, lo + 1, 2 * N_CC)) for lo in (0, 1))
    d = np.asarray(y1 - y0).reshape(2, N_CC)
    rows = np.asarray(nodes.psi(2, y1, y0, 0.3))
    for kind, (a, b) in enumerate(nodes.PSI_PAIRS):
        np.testing.assert_allclose(rows[nodes.psi_rows(kind, 2)],
                                   np.asarray(fischer_burmeister(d[:, a], d[:, b], 0.3)))


def test_theta_nonpenetration_row_is_minus_sd_and_data_at_the_first_node(refinement_problem):
    """Θ's THETA_NONPENETRATION row is −sd/L̄; at node 1 the problem clamps it to ≤ 0 with a zero
    Jacobian, and leaves every other row and node as the kernel computed them."""
    from ciscvx_core.dynamics import contact_kinematics
    p = refinement_problem
    nq, nx, nc = p.model.nq, p.model.nx, p.model.n_contacts
    b = p.layout.unpack(p.initial_guess())

    def sd():
        return np.asarray(contact_kinematics(p.model, p.terrain, b['Xm'][0, :nq],
                                             b['Xm'][0, nq:nx]).sd)
    b['Xm'][0, 1:nq:3] -= sd().min() + 0.01 * p.scales.length    # start 1 % L̄ in the ground
    z = p.layout.pack(b)
    rows = nodes.theta_rows(nodes.THETA_NONPENETRATION, nc)
    raw = np.asarray(nodes.theta(p.model, p.terrain, p.scales, b['Xm'][0, :nx],
                                 b['Xp'][0, nq:nx], b['Phi'][0], b['Gam'][0], 0.05))
    np.testing.assert_allclose(raw[rows], -sd() / p.scales.length, rtol=1e-12)
    assert raw[rows].max() > 0
    th = p.linearize(z, 0.05).data['theta']
    np.testing.assert_array_equal(th.value[0, rows], np.minimum(raw[rows], 0.0))
    assert all(np.all(j[0, rows] == 0.0) for j in th.jac.values())
    others = np.setdiff1d(np.arange(th.value.shape[1]), rows)
    np.testing.assert_allclose(th.value[0, others], raw[others], rtol=1e-10, atol=1e-12)
    assert any(np.any(j[1:, rows] != 0.0) for j in th.jac.values()), 'later nodes keep theirs'


# -- early entry into the refinement (refine_after_stable) ------------------------------------
def _record(delta, J_ep=0.0, iteration=1):
    from ciscvx_core.scp import IterationRecord
    return IterationRecord(iteration=iteration, delta=delta, J_px=1e-3, J_ep=J_ep, cost=0.0,
                           subproblem_status='solved', phase_ms={}, elapsed_s=0.0,
                           rule='shrink')


def test_modes_stable_fires_once_the_modes_stood_for_n_iterates_at_a_small_delta(
        refinement_problem):
    """The hook counts the iterates in a row whose contact modes are the same, and fires at the
    first of them (from the n-th on) solved at δ ≤ ``refine_switch_ratio`` δ_min with J_ep ≤
    ε_ep; another reading starts the count again; 0 (the literal rule) or no refinement: no
    hook."""
    from ciscvx_core.pipeline import modes_stable
    p = refinement_problem
    base = p.settings.replace(refine_switch_ratio=10.0)        # δ ≤ 0.01
    assert modes_stable(p, base.replace(refine_after_stable=0)) is None
    assert modes_stable(p, base.replace(refine_after_stable=3, refine_modes=False)) is None
    hook = modes_stable(p, base.replace(refine_after_stable=3))
    z = p.initial_guess()
    sol = p.layout.unpack(z)
    avg = np.tile([1.0, 0.0, 1e-4, 0.0, 0.9], (p.N - 1, 1))      # loaded, sticking
    y = np.zeros((p.N, N_CC))
    y[1:] = np.cumsum(avg * (sol['S'] / p.scales.t_nominal)[:, None], axis=0)
    sol['Xm'][:, p.aug.cc], sol['Xp'][:, p.aug.cc] = y, y
    other = p.layout.pack(sol)          # another contact reading on every interval
    assert (mode_fix(p, p.layout.unpack(other)).describe()
            != mode_fix(p, p.layout.unpack(z)).describe())

    def ask(delta, J_ep=0.0, at=z):
        return hook(SimpleNamespace(records=(_record(delta, J_ep),), z=at))
    assert [ask(0.02), ask(0.001)] == ['', '']                  # 2 of 3
    assert ask(0.02) == ''                                      # 3, but δ above 0.01
    assert ask(0.005, J_ep=1.0) == ''                           # 4, linearized rows violated
    assert ask(0.005, J_ep=50 * base.eps_ep) == ''              # 5, above ε_ep off δ_min
    assert 'unchanged for 6 iterations, delta=0.005 <= 0.01' in ask(0.005)
    # at δ_min J_ep up to refine_tail_ep · ε_ep is accepted, not beyond
    assert ask(0.001, J_ep=1.01 * base.refine_tail_ep * base.eps_ep) == ''
    assert 'unchanged for 8 iterations, delta=0.001' in ask(0.001, J_ep=50 * base.eps_ep)
    assert [ask(0.001, at=other), ask(0.001, at=other)] == ['', '']   # a new count
    assert ask(0.001, at=other).startswith('contact modes (S')
    # a reading an earlier early refinement failed on is not stopped on again
    from ciscvx_core.pipeline import _mode_key
    failed = _mode_key(mode_fix(p, p.layout.unpack(z), base.refine_min_load))
    hook = modes_stable(p, base.replace(refine_after_stable=3), exclude=[failed])
    assert [ask(0.001) for _ in range(6)] == [''] * 6
    assert [ask(0.001, at=other) for _ in range(2)] == ['', '']
    assert ask(0.001, at=other).startswith('contact modes (S')
    # a reading whose early refinement its cost guard gave up is stopped on again at δ_min only
    hook = modes_stable(p, base.replace(refine_after_stable=3), at_delta_min=[failed])
    assert [ask(0.005) for _ in range(5)] == [''] * 5
    assert 'delta=0.001 <= 0.01' in ask(0.001)
    # refine_switch_ratio 1: only at δ_min
    hook = modes_stable(p, base.replace(refine_after_stable=1, refine_switch_ratio=1.0))
    assert hook(SimpleNamespace(records=(_record(2e-3),), z=z)) == ''
    assert 'delta=0.001 <= 0.001' in hook(SimpleNamespace(records=(_record(1e-3),), z=z))


@pytest.mark.parametrize('outcome', ['converged', 'max_iterations', 'given up'])
def test_an_early_stop_refines_from_there_and_resumes_algorithm_1_when_that_fails(
        monkeypatch, outcome):
    """Algorithm 1 stopped early (here: a hook that fires at iteration 3). A refinement that
    converges ends the solve (Algorithm 1 does not go on); one that fails, or that its cost
    guard gave up, hands back to Algorithm 1, which goes on from iteration 4 with its homotopy
    history (to its own criteria, here the iteration limit), and the history numbers every run
    in order."""
    refined = outcome == 'converged'
    from ciscvx_core import pipeline, scp
    from ciscvx_core.outcome import Outcome
    settings = SolverSettings(nodes=4, substeps=3, verify_substeps=12, max_iterations=6,
                              refine_after_stable=1, refine_pair_passes=1)
    model, task = _monopod_task(settings)
    monkeypatch.setattr(pipeline, 'modes_stable', lambda problem, s, exclude=(), **kw: (
        lambda state: 'three' if state.iteration == 3 else ''))
    real_solve, runs = scp.solve, []

    def refine_solve(problem, z0, ps, callback=None, should_stop=None, stop_when=None):
        assert ps.fixed_delta and stop_when is not None       # the cost guard
        out = real_solve(problem, z0, ps.replace(max_iterations=1), callback, should_stop)
        runs.append(out)
        status = Outcome.MAX_ITERATIONS if outcome == 'max_iterations' else Outcome.CONVERGED
        early = 'too dear' if outcome == 'given up' else ''
        return scp.ScpResult(**{**out.__dict__, 'status': status, 'message': f'fake {status}',
                                'early_stop': early})
    monkeypatch.setattr(pipeline.scp, 'solve', refine_solve)
    seen = []
    out = pipeline.solve(task, settings, model=model, callback=seen.append)
    assert len(runs) == 1 and runs[0].history[0].delta <= settings.delta_min
    stop = dict(iteration=3, reason='three',
                refinement='given up: fake converged' if outcome == 'given up' else outcome)
    assert out.profile.early_stops == (stop,)
    assert [r.iteration for r in out.history] == [r.iteration for r in seen] == list(
        range(1, out.iterations + 1))
    rules = [r.rule for r in out.history]
    if refined:      # the refinement's iterate, then the verification (of a fake plan)
        assert out.iterations == 4 and rules[3] == 'fixed'
        assert out.profile.algorithm1_end == 'modes_stable'
        assert out.status in (Outcome.CONVERGED, Outcome.VERIFICATION_FAILED)
        assert out.refinement.used
    else:            # 3 of Algorithm 1, 1 refinement, Algorithm 1 on to its limit of 6
        assert out.iterations == 7 and rules[3] == 'fixed' and 'fixed' not in rules[4:]
        assert out.history[4].delta == out.history[2].delta_next
        assert out.status is Outcome.MAX_ITERATIONS and out.refinement is None
        assert out.profile.algorithm1_end == 'criteria'
        assert 'Algorithm 1 resumed: reached max_iterations=6' in out.message
        assert out.profile.iterations_by_phase['refine'] == 1


@pytest.mark.parametrize('attempts', [1, 2])
def test_after_a_failed_early_refinement_algorithm_1_may_stop_again_on_other_modes(
        monkeypatch, attempts):
    """``refine_early_attempts``: a failed early refinement hands back to Algorithm 1 with a
    new early stop that leaves out the modes that failed (here a hook that fires at iterations
    3 and 5; every refinement fails), until that many early refinements have run; then
    Algorithm 1 goes on to its own criteria (here the iteration limit), and the history
    numbers every run in order."""
    from ciscvx_core import pipeline, scp
    from ciscvx_core.outcome import Outcome
    settings = SolverSettings(nodes=4, substeps=3, verify_substeps=12, max_iterations=6,
                              refine_after_stable=1, refine_early_attempts=attempts)
    model, task = _monopod_task(settings)
    excluded = []

    def fake_modes_stable(problem, s, exclude=(), at_delta_min=()):
        excluded.append(list(exclude))
        assert not at_delta_min, 'a refinement that failed is not one its cost guard gave up'
        return lambda state: 'stood' if state.iteration in (3, 5) else ''
    monkeypatch.setattr(pipeline, 'modes_stable', fake_modes_stable)
    real_solve, runs = scp.solve, []

    def refine_solve(problem, z0, ps, callback=None, should_stop=None, stop_when=None):
        out = real_solve(problem, z0, ps.replace(max_iterations=1), callback, should_stop)
        runs.append(out)
        return scp.ScpResult(**{**out.__dict__, 'status': Outcome.MAX_ITERATIONS,
                                'message': 'fake max_iterations'})
    monkeypatch.setattr(pipeline.scp, 'solve', refine_solve)
    seen = []
    out = pipeline.solve(task, settings, model=model, callback=seen.append)
    assert len(runs) == attempts
    assert [len(e) for e in excluded] == list(range(attempts))    # each failure left out
    stops = [st['iteration'] for st in out.profile.early_stops]
    assert stops == [3, 6][:attempts]          # iteration 5 of Algorithm 1 is 6th in all
    assert out.iterations == 6 + attempts and out.status is Outcome.MAX_ITERATIONS
    assert [r.iteration for r in out.history] == [r.iteration for r in seen] == list(
        range(1, out.iterations + 1))
    rules = [r.rule for r in out.history]
    assert [k for k, r in enumerate(rules) if r == 'fixed'] == [3, 6][:attempts]
    assert out.profile.iterations_by_phase['refine'] == attempts


def test_an_early_refinement_its_cost_guard_gave_up_may_come_back_at_delta_min(monkeypatch):
    """A refinement entered above δ_min that its cost guard gave up does not exclude its
    modes: Algorithm 1's next early stop may stop on them again, at δ_min only
    (``at_delta_min``), and that entry counts against refine_early_attempts."""
    from ciscvx_core import pipeline, scp
    from ciscvx_core.outcome import Outcome
    settings = SolverSettings(nodes=4, substeps=3, verify_substeps=12, max_iterations=6,
                              refine_after_stable=1, refine_early_attempts=2)
    model, task = _monopod_task(settings)
    calls = []

    def fake_modes_stable(problem, s, exclude=(), at_delta_min=()):
        calls.append((list(exclude), list(at_delta_min)))
        return lambda state: 'stood' if state.iteration in (3, 5) else ''
    monkeypatch.setattr(pipeline, 'modes_stable', fake_modes_stable)
    real_solve = scp.solve

    def refine_solve(problem, z0, ps, callback=None, should_stop=None, stop_when=None):
        out = real_solve(problem, z0, ps.replace(max_iterations=1), callback, should_stop)
        return scp.ScpResult(**{**out.__dict__, 'status': Outcome.CONVERGED,
                                'message': 'too dear', 'early_stop': 'too dear'})
    monkeypatch.setattr(pipeline.scp, 'solve', refine_solve)
    out = pipeline.solve(task, settings, model=model)
    assert out.history[2].delta > settings.delta_min     # the first stop lies above δ_min
    assert calls[0] == ([], [])
    assert calls[1][0] == [] and len(calls[1][1]) == 1, 'given up: back at δ_min only'
    assert len(calls) == 2 and [st['iteration'] for st in out.profile.early_stops] == [3, 6]


def test_the_refinement_runs_the_ratio_test_of_its_own_settings(monkeypatch):
    """``refine_prox_growth`` > 1: the fixed-δ run's proximal weight follows the ratio test
    with the refinement's factor, floor and upper ratio (Algorithm 1's stay as they are);
    1: the weight stays w_px, the literal rule."""
    from ciscvx_core import pipeline, scp
    from ciscvx_core.outcome import Outcome
    seen = []
    monkeypatch.setattr(pipeline.scp, 'solve', lambda problem, z0, ps, **kw: seen.append(ps)
                        or scp.ScpResult(status=Outcome.MAX_ITERATIONS, message='fake',
                                         iterations=0,
                                         z=z0, history=[], delta=ps.delta0, J_px=1.0,
                                         J_ep=1.0, cost=1.0, solve_time_s=0.0, phase_ms={}))
    for growth in (4.0, 1.0):
        settings = SolverSettings(nodes=4, substeps=3, refine_prox_growth=growth,
                                  refine_prox_min_factor=0.05, refine_prox_ratio_high=0.4)
        model, task = _monopod_task(settings)
        problem = pipeline.build_problem(task, settings, model)
        z = problem.initial_guess()
        res = scp.ScpResult(status=Outcome.CONVERGED, message='', iterations=1, z=z, history=[],
                            delta=1e-3, J_px=0.0, J_ep=0.0, cost=0.0, solve_time_s=0.0,
                            phase_ms={})
        pipeline._refine(problem, res)
        ps = seen[-1]
        assert ps.fixed_delta and ps.w_px == settings.w_px
        if growth > 1:
            assert (ps.prox_growth, ps.prox_min_factor, ps.prox_ratio_high) == (4.0, 0.05, 0.4)
        else:
            assert (ps.prox_growth, ps.prox_min_factor, ps.prox_ratio_high) == (
                1.0, settings.prox_min_factor, settings.prox_ratio_high)
        assert ps.prox_ratio_low == settings.prox_ratio_low


def test_start_stalled_fires_on_a_window_of_first_interval_rows_above_100_eps_ep():
    """The restart's hook counts, over the last ``restart_start_stall`` iterations, those that
    ended with J_ep > 100 ε_ep and the worst row on the first interval's dynamics, and fires
    once they are at least 60 % of the window; other rows, a small J_ep, 0 (the literal rule)
    or the start settings already on: no firing, or no hook."""
    from ciscvx_core.pipeline import start_stalled
    base = SolverSettings(restart_start_stall=10)
    assert start_stalled(base.replace(restart_start_stall=0)) is None
    assert start_stalled(base.replace(start_no_impulse=True, guess_start_static=True)) is None
    hook = start_stalled(base)

    def ask(row, J_ep=4e-3):
        rec = dataclasses.replace(_record(1e-2, J_ep=J_ep), worst_row=row)
        return hook(SimpleNamespace(records=(rec,)))
    first, later = 'dynamics[k=0, i=17]', 'dynamics[k=1, i=17]'
    assert [ask(first) for _ in range(5)] == [''] * 5            # the window is not full
    others = [ask(later), ask(first, J_ep=5e-4), ask('theta[k=0, i=2]'), ask(later), ask(later)]
    assert others == [''] * 5 and not hook.fired                 # 5 of 10: below 60 %
    hook = start_stalled(base)
    out = [ask(later) for _ in range(4)] + [ask(first) for _ in range(6)]
    assert out[:9] == [''] * 9 and hook.fired                    # 6 of 10 on the 10th
    assert '6 of the last 10 iterations (dynamics[k=0, i=17], J_ep=0.004)' in out[9]


def test_a_start_stall_restarts_the_solve_from_the_static_impulse_free_start(monkeypatch):
    """Algorithm 1 stopped by the restart's hook (here: it fires at iteration 3): the solve
    starts again from the static, impulse-free start within what is left of max_iterations;
    the result chains both runs (history numbered in order, the second run's status), names
    the restart among its early stops and reports the start settings it ran with."""
    from ciscvx_core import pipeline
    settings = SolverSettings(nodes=4, substeps=3, verify_substeps=12, max_iterations=8,
                              refine_modes=False)
    model, task = _monopod_task(settings)

    def fake_stalled(s):
        if s.start_no_impulse and s.guess_start_static:
            return None

        def hook(state):
            if state.iteration == 3:
                hook.fired = True
                return 'stalled'
            return ''
        hook.fired = False
        return hook
    monkeypatch.setattr(pipeline, 'start_stalled', fake_stalled)
    built, real_build = [], pipeline.build_problem

    def build(task, s, model=None, modes=None):
        built.append(s)
        return real_build(task, s, model, modes)
    monkeypatch.setattr(pipeline, 'build_problem', build)
    seen = []
    out = pipeline.solve(task, settings, model=model, callback=seen.append)
    restarted = built[-1]
    assert restarted.start_no_impulse and restarted.guess_start_static
    assert restarted.max_iterations == settings.max_iterations - 3
    assert out.settings == settings.replace(start_no_impulse=True, guess_start_static=True)
    assert out.iterations == len(out.history) and 3 < out.iterations <= settings.max_iterations
    assert [r.iteration for r in out.history] == [r.iteration for r in seen] == list(
        range(1, out.iterations + 1))
    assert out.history[3].delta == settings.delta0              # a fresh homotopy
    stop = out.profile.early_stops[0]
    assert stop == dict(iteration=3, reason='stalled',
                        refinement='restarted from the static, impulse-free start')
    assert 'restarted from the static, impulse-free start:' in out.message
    np.testing.assert_allclose(out.plan.contact_impulse[0], 0.0, atol=1e-9)   # at rest


def test_the_cost_guard_of_an_early_refinement():
    from ciscvx_core.pipeline import _cost_guard
    s = SolverSettings(refine_early_cost_rise=1.0)
    guard = _cost_guard(s, 0.4)

    def at(cost):
        return guard(SimpleNamespace(records=(dataclasses.replace(_record(1e-3), cost=cost),)))
    assert at(0.79) == '' and 'exceeds 0.8 (2 x' in at(0.81)
    assert _cost_guard(s.replace(refine_early_cost_rise=0.0), 0.4) is None
    assert _cost_guard(s, float('nan')) is None
