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

    def __init__(self, seed, use_update=True):
        rng = np.random.default_rng(seed)
        self.rng = rng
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
        self.dyn_terms = (Term(X[:3]), Term(np.stack([U[k:k + 2] for k in range(3)])),
                          Term(np.concatenate([X[:3, :1], X[1:, :]], axis=1)))
        self.comp_terms = (Term(F),)
        self.lim_terms = (Term(U[None, :].repeat(2, axis=0)),)
        u0 = rng.uniform(-1.0, 1.0, nu)
        Jlim = rng.normal(size=(2, 2, nu))
        self.lim_data = GroupData(value=-(Jlim @ u0) - 1.0, jac={0: Jlim})
        self.init_data = GroupData(value=-self.x0[None, :], jac={0: np.eye(nx)[None]})
        self.groups = [
            LinearizedEquality('dyn', 3, nx, self.dyn_terms, row_scale=rng.uniform(0.5, 4, nx)),
            LinearizedInequality('comp', 3, 2, self.comp_terms,
                                 row_scale=rng.uniform(0.5, 4, (3, 2))),
            LinearEquality('init', 1, nx, (Term(X[:1]),), row_scale=2.0, data=self.init_data),
            LinearInequality('lim', 2, 2, self.lim_terms, row_scale=[1.0, 3.0]),
            SecondOrderCone('fric', 3, F[:, :2], F[:, 2], mu=np.array([0.7, 1.0, 0.5])),
            Bounds(U, lo=-2.0, hi=2.0),
            Bounds(F[:, 2], lo=0.0, hi=np.inf, name='fn'),
        ]
        settings = SubproblemSettings(use_update=use_update, tol_gap_abs=1e-11, tol_gap_rel=1e-11,
                                      tol_feas=1e-11)
        self.sub = ConvexSubproblem(lay, self.groups, settings)

    def random_data(self, rng):
        lay = self.layout
        n = lay.n
        zbar = lay.offset + lay.scale * rng.normal(size=n)
        data = {
            'dyn': GroupData(value=rng.normal(size=(3, 3)),
                             jac={t: rng.normal(size=(3, 3, term.cols.shape[1]))
                                  for t, term in enumerate(self.dyn_terms)}),
            'comp': GroupData(value=rng.normal(size=(3, 2)),
                              jac={0: rng.normal(size=(3, 2, 3))}),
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
