"""The canonicalizer + Clarabel against the same subproblem written independently in cvxpy."""
import clarabel
import cvxpy as cp
import numpy as np
import pytest

from ciscvx_core.canonical import (Block, Bounds, ConvexSubproblem, GroupData, LinearEquality,
                                   LinearInequality, LinearizedEquality, LinearizedInequality,
                                   Objective, SecondOrderCone, SubproblemSettings,
                                   SubproblemStatus, Term, VariableLayout, map_status)

W_PX, W_EP = 3.0, 10.0


def _dense(K, r, n, terms, jac):
    """(K*r, n) dense matrix of sum_t J_t[k] @ z[cols_t[k]] (duplicates summed)."""
    M = np.zeros((K * r, n))
    for t, term in enumerate(terms):
        for k in range(K):
            for i in range(r):
                np.add.at(M[k * r + i], term.cols[k], jac[t][k, i])
    return M


class Instance:
    """A random small subproblem exercising every constraint kind."""

    def __init__(self, seed, use_update=True, patterned=False, check_pattern=True):
        rng = np.random.default_rng(seed)
        self.rng = rng
        self.patterned = patterned
        N, nx, nu = 4, 3, 5
        self.layout = VariableLayout([
            Block('X', (N, nx), scale=rng.uniform(0.5, 5.0, (N, nx)),
                  offset=rng.normal(size=(N, nx))),
            Block('U', (nu,), scale=rng.uniform(0.2, 3.0, nu), offset=0.3),
            Block('F', (3, 3), scale=np.array([2.0, 2.0, 5.0]), offset=0.0),
        ])
        lay = self.layout
        X, U, F = lay.index('X'), lay.index('U'), lay.index('F')
        self.x0 = rng.normal(size=nx)
        # dynamics-like defects: X[k+1] vs X[k], U[k:k+2]; the third term overlaps the first
        # patterns (used when patterned): shared (r, w), per instance (K, r, w), identity
        pat = rng.uniform(size=(3, 3)) < 0.5 if patterned else None
        pat_u = rng.uniform(size=(3, 3, 2)) < 0.5 if patterned else None
        pat_c = np.array([[True, False, True], [False, True, True]]) if patterned else None
        pat_l = rng.uniform(size=(2, 2, nu)) < 0.6 if patterned else None
        if patterned:
            pat_u[0] = False                 # an instance whose term has no entry at all
        self.dyn_terms = (Term(X[:3], pattern=pat),
                          Term(np.stack([U[k:k + 2] for k in range(3)]), pattern=pat_u),
                          Term(np.concatenate([X[:3, :1], X[1:, :]], axis=1)))
        self.comp_terms = (Term(F, pattern=pat_c),)
        self.lim_terms = (Term(U[None, :].repeat(2, axis=0), pattern=pat_l),)
        u0 = rng.uniform(-1.0, 1.0, nu)
        Jlim = rng.normal(size=(2, 2, nu))
        if patterned:
            Jlim = Jlim * pat_l
        self.lim_data = GroupData(value=-(Jlim @ u0) - 1.0, jac={0: Jlim})
        self.init_data = GroupData(value=-self.x0[None, :], jac={0: np.eye(nx)[None]})
        self.groups = [
            LinearizedEquality('dyn', 3, nx, self.dyn_terms, row_scale=rng.uniform(0.5, 4, nx)),
            LinearizedInequality('comp', 3, 2, self.comp_terms,
                                 row_scale=rng.uniform(0.5, 4, (3, 2))),
            LinearEquality('init', 1, nx, (Term(X[:1], pattern=np.eye(nx, dtype=bool)
                                                if patterned else None),),
                           row_scale=2.0, data=self.init_data),
            LinearInequality('lim', 2, 2, self.lim_terms, row_scale=[1.0, 3.0]),
            SecondOrderCone('fric', 3, F[:, :2], F[:, 2], mu=np.array([0.7, 1.0, 0.5])),
            Bounds(U, lo=-2.0, hi=2.0),
            Bounds(F[:, 2], lo=0.0, hi=np.inf, name='fn'),
        ]
        settings = SubproblemSettings(use_update=use_update, tol_gap_abs=1e-11, tol_gap_rel=1e-11,
                                      tol_feas=1e-11, check_pattern=check_pattern)
        self.sub = ConvexSubproblem(lay, self.groups, settings)

    def random_data(self, rng):
        lay = self.layout
        n = lay.n
        zbar = lay.offset + lay.scale * rng.normal(size=n)
        data = {
            'dyn': GroupData(value=rng.normal(size=(3, 3)),
                             jac={t: rng.normal(size=(3, 3, term.cols.shape[1]))
                                  * term.mask(3, 3)
                                  for t, term in enumerate(self.dyn_terms)}),
            'comp': GroupData(value=rng.normal(size=(3, 2)),
                              jac={0: rng.normal(size=(3, 2, 3)) * self.comp_terms[0].mask(3, 2)}),
            'lim': self.lim_data,
        }
        diag = rng.uniform(0.0, 2.0, n)
        diag[::4] = 0.0
        obj = Objective(diag=diag, linear=rng.normal(size=n))
        return zbar, data, obj

    def oracle(self, zbar, data, obj):
        """The same subproblem, written directly in cvxpy (physical variables)."""
        lay = self.layout
        n = lay.n
        D, c = lay.scale, lay.offset
        z = cp.Variable(n)
        zhat = cp.multiply(1.0 / D, z - c)
        zbar_hat = (zbar - c) / D
        g = {gr.name: gr for gr in self.groups}
        dyn, comp = g['dyn'], g['comp']
        M_dyn = _dense(3, 3, n, self.dyn_terms, data['dyn'].jac)
        M_comp = _dense(3, 2, n, self.comp_terms, data['comp'].jac)
        e_dyn = cp.multiply(dyn.row_scale.ravel(),
                            data['dyn'].value.ravel() + M_dyn @ (z - zbar))
        e_comp = cp.multiply(comp.row_scale.ravel(),
                             data['comp'].value.ravel() + M_comp @ (z - zbar))
        nu_p, nu_m, nu = cp.Variable(9), cp.Variable(9), cp.Variable(6)
        px = cp.sum_squares(zhat - zbar_hat)
        ep = cp.sum(nu_p) + cp.sum(nu_m) + cp.sum(nu)
        user = 0.5 * cp.sum(cp.multiply(obj.diag, cp.square(z))) + obj.linear @ z
        X, U, F = lay.index('X'), lay.index('U'), lay.index('F')
        M_lim = _dense(2, 2, n, self.lim_terms, self.lim_data.jac)
        cons = [e_dyn == nu_p - nu_m, nu_p >= 0, nu_m >= 0, e_comp <= nu, nu >= 0,
                z[X[0]] == self.x0,
                self.lim_data.value.ravel() + M_lim @ z <= 0,
                z[U] >= -2.0, z[U] <= 2.0, z[F[:, 2]] >= 0.0]
        mu = g['fric'].mu
        for k in range(3):
            cons.append(cp.SOC(mu[k] * z[F[k, 2]], z[F[k, :2]]))
        prob = cp.Problem(cp.Minimize(user + W_PX * px + W_EP * ep), cons)
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
        assert prob.status == cp.OPTIMAL
        return dict(z=z.value, objective=prob.value, J_px=px.value, J_ep=ep.value,
                    cost=user.value)


def _close(a, b, tol):
    return abs(a - b) <= tol * max(1.0, abs(b))


@pytest.mark.parametrize('failure, retried', [
    ('NUMERICAL_ERROR', True), ('INSUFFICIENT_PROGRESS', True), ('PRIMAL_INFEASIBLE', False),
    ('MAX_ITERATIONS', False)])
def test_a_numerical_failure_on_the_update_path_is_solved_again_by_a_fresh_solver(
        monkeypatch, failure, retried):
    """A solve through Clarabel's update path that fails numerically is solved once more by a
    fresh solver (equilibrated on the current data), and that answer, the oracle's, is the
    result; a verdict on the data (infeasible) or a limit is not retried."""
    from ciscvx_core.canonical.clarabel_backend import BackendSolution, ClarabelBackend
    inst = Instance(0)
    rng = np.random.default_rng(100)
    zbar, data, obj = inst.random_data(rng)
    inst.sub.update(zbar, data, obj, W_PX, W_EP)
    assert inst.sub.solve().ok
    zbar, data, obj = inst.random_data(rng)
    inst.sub.update(zbar, data, obj, W_PX, W_EP)
    real, calls = ClarabelBackend.solve, []

    def flaky(self, *args):
        calls.append(self._solver is not None)
        if len(calls) == 1:          # the update-path solve fails, and drops the solver
            self._solver = None
            return BackendSolution(getattr(SubproblemStatus, failure),
                                   np.full(inst.sub.n + inst.sub.n_slack, np.nan), np.nan, 3, 1.0,
                                   True)
        return real(self, *args)
    monkeypatch.setattr(ClarabelBackend, 'solve', flaky)
    res = inst.sub.solve()
    assert calls == ([True, False] if retried else [True])
    if retried:
        ref = inst.oracle(zbar, data, obj)
        assert res.ok and not res.used_update
        assert np.linalg.norm(res.z - ref['z']) <= 2e-6 * max(1.0, np.linalg.norm(ref['z']))
        assert res.timings['solve_ms'] > 1.0
    else:
        assert not res.ok and res.status == getattr(SubproblemStatus, failure)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_matches_cvxpy_oracle(seed):
    inst = Instance(seed)
    rng = np.random.default_rng(100 + seed)
    for _ in range(2):            # the second round goes through Clarabel's update path
        zbar, data, obj = inst.random_data(rng)
        inst.sub.update(zbar, data, obj, W_PX, W_EP)
        res = inst.sub.solve()
        assert res.ok and res.status == SubproblemStatus.SOLVED, res.message
        ref = inst.oracle(zbar, data, obj)
        # z agrees to ~1e-6 (interior-point z accuracy ~ sqrt(gap) at degenerate cone tips);
        # the objective and the J's to far better than 1e-6.
        scale = max(1.0, np.linalg.norm(ref['z']))
        assert np.linalg.norm(res.z - ref['z']) <= 2e-6 * scale
        assert _close(res.objective, ref['objective'], 1e-6)
        assert _close(res.cost, ref['cost'], 1e-6)
        assert _close(res.J_px, ref['J_px'], 1e-6)
        assert _close(res.J_ep, ref['J_ep'], 1e-6)
        assert res.J_ep > 1e-3                      # the random data does violate linearizations
        assert set(res.slack) == {'dyn', 'comp'}
        assert res.slack['dyn'].shape == (3, 3) and res.slack['comp'].shape == (3, 2)
        assert _close(sum(s.sum() for s in res.slack.values()), res.J_ep, 1e-12)
        assert res.size == inst.sub.size and res.timings['solve_ms'] > 0
    assert res.used_update


def test_pattern_fixed_across_updates():
    inst = Instance(3)
    rng = np.random.default_rng(7)
    inst.sub.update(*inst.random_data(rng), W_PX, W_EP)
    A, P = inst.sub.A, inst.sub.P
    idx, ptr, data_obj = A.indices.copy(), A.indptr.copy(), A.data
    p_idx, p_ptr = P.indices.copy(), P.indptr.copy()
    before = A.data.copy()
    inst.sub.update(*inst.random_data(rng), W_PX, W_EP)
    assert inst.sub.A is A and inst.sub.A.data is data_obj
    np.testing.assert_array_equal(A.indices, idx)
    np.testing.assert_array_equal(A.indptr, ptr)
    np.testing.assert_array_equal(P.indices, p_idx)
    np.testing.assert_array_equal(P.indptr, p_ptr)
    assert not np.array_equal(A.data, before)
    assert A.nnz == inst.sub.nnz


def test_wrong_shapes_raise():
    inst = Instance(4)
    rng = np.random.default_rng(8)
    zbar, data, obj = inst.random_data(rng)
    bad = dict(data, dyn=GroupData(value=data['dyn'].value,
                                   jac={0: np.zeros((3, 3, 4)), 1: data['dyn'].jac[1],
                                        2: data['dyn'].jac[2]}))
    with pytest.raises(ValueError, match='Jacobian has shape'):
        inst.sub.update(zbar, bad, obj, W_PX, W_EP)
    missing = {k: v for k, v in data.items() if k != 'comp'}
    with pytest.raises(ValueError, match='missing data'):
        inst.sub.update(zbar, missing, obj, W_PX, W_EP)
    with pytest.raises(ValueError, match='unknown group'):
        inst.sub.update(zbar, dict(data, nope=data['comp']), obj, W_PX, W_EP)
    with pytest.raises(ValueError, match='value has shape'):
        inst.sub.update(zbar, dict(data, comp=GroupData(np.zeros(3), data['comp'].jac)), obj,
                        W_PX, W_EP)
    with pytest.raises(ValueError, match='zbar'):
        inst.sub.update(zbar[:-1], data, obj, W_PX, W_EP)


def test_update_path_equals_fresh_solver():
    upd, fresh = Instance(5, use_update=True), Instance(5, use_update=False)
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    for it in range(3):
        da, db = upd.random_data(rng_a), fresh.random_data(rng_b)
        upd.sub.update(*da, W_PX, W_EP)
        fresh.sub.update(*db, W_PX, W_EP)
        ra, rb = upd.sub.solve(), fresh.sub.solve()
        assert ra.ok and rb.ok
        assert ra.used_update == (it > 0) and not rb.used_update
        assert np.linalg.norm(ra.z - rb.z) <= 1e-6 * max(1.0, np.linalg.norm(rb.z))
        assert _close(ra.objective, rb.objective, 1e-7)


def test_infeasible_bounds_are_reported():
    lay = VariableLayout([Block('v', (2,), scale=2.0)])
    sub = ConvexSubproblem(lay, [Bounds(lay.index('v'), lo=[0.0, 1.0], hi=[1.0, 0.0])])
    sub.update(np.zeros(2), {}, Objective(np.ones(2), np.zeros(2)), 1.0, 1.0)
    res = sub.solve()
    assert not res.ok
    assert res.status in (SubproblemStatus.PRIMAL_INFEASIBLE,
                          SubproblemStatus.ALMOST_PRIMAL_INFEASIBLE)
    assert 'infeasible' in res.message and 'lo=1 > hi=0' in res.message


def test_contradictory_hard_rows_are_infeasible():
    lay = VariableLayout([Block('v', (2,))])
    v = lay.index('v')
    # v0 + v1 = 1 and v0 + v1 = 3
    grp = LinearEquality('sum', 2, 1, (Term(np.stack([v, v])),),
                         data=GroupData(value=np.array([[-1.0], [-3.0]]),
                                        jac={0: np.ones((2, 1, 2))}))
    sub = ConvexSubproblem(lay, [grp])
    sub.update(np.zeros(2), {}, Objective(np.zeros(2), np.zeros(2)), 1.0, 1.0)
    res = sub.solve()
    assert not res.ok and 'infeasible' in res.message


def test_status_mapping():
    S = clarabel.SolverStatus
    assert map_status(S.Solved) is SubproblemStatus.SOLVED
    assert map_status(S.AlmostSolved) is SubproblemStatus.ALMOST_SOLVED
    assert SubproblemStatus.ALMOST_SOLVED.ok and SubproblemStatus.SOLVED.ok
    for name, st in [('PrimalInfeasible', SubproblemStatus.PRIMAL_INFEASIBLE),
                     ('DualInfeasible', SubproblemStatus.DUAL_INFEASIBLE),
                     ('MaxIterations', SubproblemStatus.MAX_ITERATIONS),
                     ('MaxTime', SubproblemStatus.MAX_TIME),
                     ('NumericalError', SubproblemStatus.NUMERICAL_ERROR),
                     ('InsufficientProgress', SubproblemStatus.INSUFFICIENT_PROGRESS)]:
        assert map_status(getattr(S, name)) is st and not st.ok


def test_settings_validation():
    with pytest.raises(ValueError, match='max_iter'):
        SubproblemSettings(max_iter=0)
    with pytest.raises(ValueError, match='tol_feas'):
        SubproblemSettings().replace(tol_feas=-1.0)


def test_iteration_limit_is_a_failure_value():
    inst = Instance(0)
    sub = ConvexSubproblem(inst.layout, inst.groups, SubproblemSettings(max_iter=1))
    sub.update(*inst.random_data(np.random.default_rng(0)), W_PX, W_EP)
    res = sub.solve()
    assert res.status == SubproblemStatus.MAX_ITERATIONS and not res.ok
    assert 'iteration limit' in res.message


# ------------------------------------------------------------------------------------------------
# Structural sparsity patterns (Term.pattern)
# ------------------------------------------------------------------------------------------------
def _dense_copy(inst):
    """The same subproblem with every pattern dropped (dense terms)."""
    import dataclasses
    groups = []
    for g in inst.groups:
        if hasattr(g, 'terms'):
            g = dataclasses.replace(g, terms=tuple(Term(t.cols) for t in g.terms))
        groups.append(g)
    return ConvexSubproblem(inst.layout, groups, inst.sub.settings)


@pytest.mark.parametrize('seed', [0, 1])
def test_patterned_groups_match_dense_and_cvxpy(seed):
    inst = Instance(seed, patterned=True)
    dense = _dense_copy(inst)
    # fewer structural entries: only the kept ones (the cones, bounds and slacks are shared)
    kept = sum(int(t.mask(g.K, g.r).sum()) for g in inst.groups if hasattr(g, 'terms')
               for t in g.terms)
    full = sum(g.K * g.r * t.cols.shape[1] for g in inst.groups if hasattr(g, 'terms')
               for t in g.terms)
    assert kept < full and inst.sub.nnz < dense.nnz
    rng = np.random.default_rng(200 + seed)
    for _ in range(2):            # the second round goes through Clarabel's update path
        zbar, data, obj = inst.random_data(rng)
        inst.sub.update(zbar, data, obj, W_PX, W_EP)
        dense.update(zbar, data, obj, W_PX, W_EP)
        res, ref_d = inst.sub.solve(), dense.solve()
        assert res.ok and ref_d.ok, (res.message, ref_d.message)
        # A restricted to the dense pattern's structure is the same matrix
        assert abs(inst.sub.A - dense.A).max() <= 1e-12 * abs(dense.A).max()
        np.testing.assert_allclose(inst.sub.b, dense.b, rtol=1e-12, atol=1e-12)
        # same data, different KKT pattern: the optima agree to the interior-point accuracy
        # (z ~ sqrt(gap) at degenerate cone tips, see test_matches_cvxpy_oracle)
        scale = max(1.0, np.linalg.norm(ref_d.z))
        assert np.linalg.norm(res.z - ref_d.z) <= 2e-6 * scale
        assert _close(res.objective, ref_d.objective, 1e-8)
        ref = inst.oracle(zbar, data, obj)
        assert np.linalg.norm(res.z - ref['z']) <= 2e-6 * max(1.0, np.linalg.norm(ref['z']))
        assert _close(res.objective, ref['objective'], 1e-6)
        assert _close(res.J_ep, ref['J_ep'], 1e-6)
    assert res.used_update


def test_per_instance_pattern_structure():
    """Each instance's rows of A hold exactly its pattern's entries (scaled J D)."""
    lay = VariableLayout([Block('v', (4,), scale=[1.0, 2.0, 3.0, 4.0], offset=0.5)])
    v = lay.index('v')
    pat = np.array([[[True, False, False, True]], [[False, True, True, False]]])
    grp = LinearizedEquality('g', 2, 1, (Term(np.stack([v, v]), pattern=pat),))
    sub = ConvexSubproblem(lay, [grp])
    assert sub.nnz == 4 + 2 * 2 * 2            # kept entries + slack entries (+I, -I, >= 0)
    J = np.array([[[1.0, 0.0, 0.0, 2.0]], [[0.0, 3.0, -1.0, 0.0]]])
    sub.update(np.zeros(4), {'g': GroupData(value=np.array([[0.5], [0.25]]), jac={0: J})},
               Objective(np.zeros(4), np.zeros(4)), 1.0, 1.0)
    A = sub.A.toarray()[sub.group_rows('g'), :4]
    np.testing.assert_allclose(A, J[:, 0, :] * lay.scale)
    # b = rs (J (zbar - c) - g) with zbar = 0, c = 0.5
    np.testing.assert_allclose(sub.b[sub.group_rows('g')],
                               J[:, 0, :] @ np.full(4, -0.5) - [0.5, 0.25])
    res = sub.solve()
    assert res.ok


def test_out_of_pattern_entry_raises_readable_error():
    inst = Instance(6, patterned=True)
    rng = np.random.default_rng(11)
    zbar, data, obj = inst.random_data(rng)
    term = inst.dyn_terms[1]
    k, i, j = (int(a) for a in np.argwhere(~term.mask(3, 3))[3])
    bad = {t: np.array(J) for t, J in data['dyn'].jac.items()}
    bad[1][k, i, j] = 0.125
    bad_data = dict(data, dyn=GroupData(value=data['dyn'].value, jac=bad))
    with pytest.raises(ValueError) as err:
        inst.sub.update(zbar, bad_data, obj, W_PX, W_EP)
    msg = str(err.value)
    col = int(term.cols[k, j])
    for part in ("group 'dyn'", 'term 1', 'outside its sparsity pattern',
                 f'instance k={k}, row i={i}, column j={j}', f'z[{col}]', "block 'U'",
                 '1 nonzero entry'):
        assert part in msg, (part, msg)
    # a NaN outside the pattern is caught as well
    bad[1][k, i, j] = np.nan
    with pytest.raises(ValueError, match='outside its sparsity pattern'):
        inst.sub.update(zbar, bad_data, obj, W_PX, W_EP)
    # hard groups are checked too (at declaration-time data and on refresh)
    bad_lim = GroupData(value=inst.lim_data.value, jac={0: np.ones((2, 2, 5))})
    with pytest.raises(ValueError, match="group 'lim': term 0"):
        inst.sub.update(zbar, dict(data, lim=bad_lim), obj, W_PX, W_EP)
    # without the check the entries outside the pattern are ignored (dropped)
    off = Instance(6, patterned=True, check_pattern=False)
    bad[1][k, i, j] = 0.125
    off.sub.update(zbar, bad_data, obj, W_PX, W_EP)
    ref = Instance(6, patterned=True)
    ref.sub.update(zbar, data, obj, W_PX, W_EP)
    np.testing.assert_array_equal(off.sub.A.data, ref.sub.A.data)
    np.testing.assert_array_equal(off.sub.b, ref.sub.b)
    # ... also in the hard-row normalization (max over the kept entries only)
    off2 = Instance(6, patterned=True, check_pattern=False)
    big = GroupData(value=ref.lim_data.value,
                    jac={0: ref.lim_data.jac[0] + 1e3 * ~ref.lim_terms[0].mask(2, 2)})
    off2.sub.update(zbar, dict(data, lim=big), obj, W_PX, W_EP)
    np.testing.assert_allclose(off2.sub.A.data, ref.sub.A.data, rtol=1e-15, atol=0)
    np.testing.assert_allclose(off2.sub.b, ref.sub.b, rtol=1e-15, atol=0)


def test_pattern_validation():
    v = np.arange(3)
    with pytest.raises(ValueError, match='shape'):
        Term(v[None], pattern=np.ones((2, 2), bool))
    with pytest.raises(ValueError, match='per instance'):
        Term(np.stack([v, v]), pattern=np.ones((3, 1, 3), bool))
    with pytest.raises(ValueError, match='boolean'):
        Term(v[None], pattern=np.full((1, 3), 0.5))
    assert Term(v[None], pattern=np.ones((1, 3), int)).pattern.dtype == bool
    with pytest.raises(ValueError, match='r = 2'):
        LinearizedEquality('g', 1, 2, (Term(v[None], pattern=np.ones((1, 3), bool)),))
