"""The structural sparsity patterns of ``transcription/sparsity.py`` against real Jacobians.

Each case linearizes a real problem (small N) at random perturbations of its initial guess and
checks that every Jacobian entry outside the pattern is exactly zero, that the patterns are far
from dense, and that the patterned subproblem equals the dense one.
"""
import dataclasses
import numpy as np
import pytest

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from ciscvx_core.canonical import ConvexSubproblem, Term
from ciscvx_core.config import SolverSettings
from ciscvx_core.pipeline import build_problem, robot_model
from ciscvx_core.transcription.modes import ModeFix
from ciscvx_core.transcription.nodes import PSI_ROWS
from ciscvx_core.transcription.sparsity import group_patterns, with_patterns
from ciscvx_core.transcription.task import make_task

# RK4 with 2 substeps keeps the random perturbed iterates finite (RKF5 steps of ~0.1 s at such
# iterates overflow); the closure argument makes the patterns independent of the scheme, and one
# case checks RKF5 at 5 substeps.
SMALL = dict(nodes=4, substeps=2, verify_substeps=4, integrator_order=4)
SAMPLES = 3
# (robot, terrain kind, settings overrides): restitution != 0 adds v⁻ to theta's row 2, no
# averaging makes psi's S column structurally zero.
CASES = [('monopod', 'flat', {}), ('monopod', 'sinusoid', {}), ('biped', 'flat', {}),
         ('biped', 'sinusoid', {}),
         ('monopod', 'flat', dict(restitution=0.5, complementarity_average=False)),
         ('monopod', 'sinusoid', dict(complementarity_endpoints=1)),
         ('biped', 'flat', dict(complementarity_endpoints=1)),
         ('biped', 'sinusoid', dict(complementarity_endpoints=2)),
         ('biped', 'sinusoid', dict(integrator_order=5, substeps=5)),
         ('monopod', 'flat', dict(start_no_impulse=True, guess_start_static=True))]
# upper bounds of the kept fraction per group (all terms together): not trivially dense
MAX_KEPT = dict(dynamics=0.45, impact=0.75, continuity=0.1, theta=0.3, psi=0.5, cc_nonneg=0.25,
                path=0.5, initial=0.1, goal=0.1, endpoints=0.6, start_impulse=0.34)


def _problem(robot, kind, overrides):
    settings = SolverSettings(**{**SMALL, **overrides})
    model = robot_model(robot, settings)
    q0 = np.array(model.default_qpos, dtype=float)
    if kind == 'flat':
        terrain = {'kind': 'flat'}
    else:
        terrain = {'kind': 'sinusoid', 'amplitude': 0.05, 'wavelength': 1.0}
        q0[int(model.root_qposadr[1])] += 0.06          # start above the bumps
    goal = np.full(model.nq_mj, np.nan)
    goal[0] = q0[0] + 0.3
    task = make_task(model, terrain=terrain, initial_qpos=q0, goal_qpos=goal, t_min=0.5,
                     t_max=1.0)
    return build_problem(task, settings, model)


@pytest.fixture(scope='module', params=CASES, ids=lambda c: '-'.join(
    [c[0], c[1]] + [f'{k}={v}' for k, v in c[2].items()]))
def case(request):
    robot, kind, overrides = request.param
    p = _problem(robot, kind, overrides)
    rng = np.random.default_rng(5)
    lins = []
    for _ in range(SAMPLES):
        z = p.initial_guess() + 0.1 * p.layout.scale * rng.standard_normal(p.layout.n)
        lins.append((z, p.linearize(z, 0.05)))
    return p, group_patterns(p), lins


def test_jacobians_vanish_outside_the_patterns(case):
    p, pats, lins = case
    groups = {g.name: g for g in p.groups}
    decl = {g.name: getattr(g, 'data', None) for g in p.groups}
    report = []
    for name, terms in pats.items():
        g = groups[name]
        kept = full = 0
        for t, pat in terms.items():
            jacs = ([lin.data[name].jac[t] for _, lin in lins] if name in lins[0][1].data
                    else [decl[name].jac[t]])              # hard groups: declared data
            for J in jacs:
                J = np.broadcast_to(J, (g.K,) + pat.shape)
                out = (J != 0) & ~pat
                assert not out.any(), (
                    f'{name}/{t}: {int(out.sum())} nonzero entries outside the pattern, '
                    f'first (k, i, j) = {np.argwhere(out)[0].tolist()}')
            kept += int(pat.sum())
            full += pat.size
        report.append(f'{name} {kept / full:.2f}')
        assert kept / full <= MAX_KEPT[name], (name, kept / full)
    print('kept fraction per group:', ', '.join(report))


def test_patterns_are_tight_for_the_dynamics(case):
    """Every kept entry of the state-transition and control blocks is nonzero in some sample
    (the derivation is exact, not just conservative)."""
    p, pats, lins = case
    for t in (0, 1):
        seen = np.zeros(pats['dynamics'][t].shape, bool)
        for _, lin in lins:
            seen |= (lin.data['dynamics'].jac[t] != 0).any(axis=0)
        assert np.array_equal(seen, pats['dynamics'][t]), t


def _dense(groups):
    """The groups with every term's pattern removed (the problem's own groups are patterned)."""
    return [dataclasses.replace(g, terms=tuple(Term(t.cols) for t in g.terms))
            if hasattr(g, 'terms') else g for g in groups]


def test_problem_groups_carry_the_patterns(case):
    p, pats, _ = case
    for g in p.groups:
        for i, pat in pats.get(getattr(g, 'name', None), {}).items():
            assert np.array_equal(np.asarray(g.terms[i].pattern, bool), np.asarray(pat, bool))


def test_patterned_subproblem_equals_dense(case):
    p, pats, lins = case
    sub_d = ConvexSubproblem(p.layout, _dense(p.groups), p.subproblem().settings)
    sub_p = ConvexSubproblem(p.layout, with_patterns(p.groups, pats), sub_d.settings)
    assert sub_p.settings.check_pattern
    assert sub_p.nnz < 0.6 * sub_d.nnz, (sub_p.nnz, sub_d.nnz)
    s = p.settings
    for z, lin in lins[:2]:
        for sub in (sub_d, sub_p):
            sub.update(z, lin.data, lin.objective, s.w_px, s.w_ep)   # pattern check passes
        rd, rp = sub_d.solve(), sub_p.solve()
        assert rd.ok and rp.ok, (rd.message, rp.message)
        assert abs(rp.objective - rd.objective) <= 1e-6 * max(1.0, abs(rd.objective))
        zh_d, zh_p = p.layout.to_scaled(rd.z), p.layout.to_scaled(rp.z)
        assert np.abs(zh_p - zh_d).max() <= 1e-4 * max(1.0, np.abs(zh_d).max())


def test_with_patterns_keeps_everything_else():
    p = _problem('monopod', 'flat', {})
    pats = group_patterns(p)
    new = with_patterns(p.groups, pats)
    assert [g.name for g in new] == [g.name for g in p.groups]
    for old, g in zip(p.groups, new):
        if old.name in pats:
            assert type(g) is type(old) and (g.K, g.r) == (old.K, old.r)
            for i, (t, t_old) in enumerate(zip(g.terms, old.terms)):
                assert isinstance(t, Term)
                np.testing.assert_array_equal(t.cols, t_old.cols)
                assert (t.pattern is not None) == (i in pats[old.name])
            np.testing.assert_array_equal(g.row_scale, old.row_scale)
            assert getattr(g, 'data', None) is getattr(old, 'data', None)
        else:
            assert g is old


def _refinement_problem():
    """The biped's refinement problem on the sinusoid, with contact 0 held on the first and
    last intervals and contact 1 on the middle one (the others in flight)."""
    p = _problem('biped', 'sinusoid', {})
    K, nc = p.N - 1, p.model.n_contacts
    contact = np.zeros((K, nc), bool)
    contact[[0, K - 1], 0] = True
    contact[K // 2, 1 % nc] = True
    hold = np.where(contact, 2.0, 1.0)
    fix = ModeFix(branch=np.zeros((K, PSI_ROWS * nc)), contact=contact,
                  slide=np.zeros_like(contact), hold=hold)
    return build_problem(p.task, p.settings, p.model, modes=fix)


def test_stance_pattern_keeps_the_held_contacts_rows_only():
    """The refinement's stance rows (nodes.stance_rows) of a contact it does not hold are the
    constant -eps: their Jacobians are exactly zero, and the pattern drops them; every row of a
    held contact has a nonzero entry; the patterned subproblem solves to the dense one's
    optimum."""
    rp = _refinement_problem()
    g = {g.name: g for g in rp.groups}['stance']
    rng = np.random.default_rng(3)
    held_rows = np.zeros((g.K, g.r), bool)
    for _ in range(2):
        z = rp.initial_guess() + 0.1 * rp.layout.scale * rng.standard_normal(rp.layout.n)
        lin = rp.linearize(z, 1e-3)
        seen = np.zeros((g.K, g.r), bool)
        for t, term in enumerate(g.terms):
            J = lin.data['stance'].jac[t]
            assert term.pattern.shape == J.shape
            out = (J != 0) & ~term.pattern
            assert not out.any(), np.argwhere(out)[0].tolist()
            seen |= (J != 0).any(axis=2)
        held_rows |= seen
    kept = g.terms[0].pattern.any(axis=2)
    assert np.array_equal(held_rows, kept)
    assert kept.sum() == 3 * (rp.stance_substeps + 1) * int(rp.modes.contact.sum())
    sub_d = ConvexSubproblem(rp.layout, _dense(rp.groups), rp.subproblem().settings)
    sub_p = rp.subproblem()
    assert sub_p.nnz < sub_d.nnz
    s = rp.settings
    for sub in (sub_d, sub_p):
        sub.update(z, lin.data, lin.objective, s.w_px, s.w_ep)
    rd, rq = sub_d.solve(), sub_p.solve()
    assert rd.ok and rq.ok, (rd.message, rq.message)
    assert abs(rq.objective - rd.objective) <= 1e-6 * max(1.0, abs(rd.objective))
