"""Benchmark baseline: the SCP subproblem written with CVXPY the OpenSCvx v0.2.0 way (not product).

The same convex subproblem as :class:`ciscvx_core.canonical.ConvexSubproblem` solves, built
generically from a problem's variable layout and constraint groups, with the linearization data as
``cp.Parameter`` objects (DPP: CVXPY canonicalizes once, on the first ``solve``, and then only
re-applies its parameter tensor), solved by Clarabel through CVXPY (``solver=cp.CLARABEL``)::

    minimize   1/2 z' diag(Q) z + l' z + w_px ||zhat - zbarhat||^2
               + w_ep (sum |nu_eq| + sum max(nu_in, 0))
    subject to rs (g + J (z - zbar)) == nu_eq          (linearized equalities)
               rs (g + J (z - zbar)) <= nu_in          (linearized inequalities)
               const + J z == 0,  const + J z <= 0     (hard linear rows)
               ||z_t|| <= mu z_n                       (friction cones)
               lo <= z <= hi                           (bounds)

with ``z = D zhat + c`` (the layout's affine scaling; the CVXPY variable is ``zhat``) and ``rs``
each group's row scale. The parameters are ``rs J`` and ``rs (g - J zbar)`` (a product of two
parameters is not DPP, so the constant is precomputed, as OpenSCvx does with its ``z_d``).

Two formulations:

* ``per_node`` (OpenSCvx v0.2.0): one constraint object and one parameter per Jacobian block per
  group instance k (node or interval), one cone object per friction cone, one proximal
  ``sum_squares`` per node of each block, the slacks as CVXPY variables with ``abs``/``pos``.
* ``vectorized``: one constraint per group (stacked parameters, ``sum(multiply(J, z[idx]), 1)``),
  one ``cp.SOC(..., axis=1)`` per cone group and one proximal term.

This module never imports ``ciscvx_core`` at import time: the problem is handed over as a plain
*spec* (:func:`spec_from_problem`) so that each compile can run in a separate, memory-capped
process (:func:`run_isolated`), where an out-of-memory or too-long compile becomes a result
(status ``out_of_memory`` / ``timeout``, with the peak memory it reached).

    python -m benchmarks.cvxpy_baseline --child IN.pkl OUT.pkl     (used by run_isolated)
"""
import os
import pickle
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

KINDS = ('linearized_eq', 'linearized_ineq', 'linear_eq', 'linear_ineq', 'soc', 'bounds')
FORMULATIONS = ('per_node', 'vectorized')
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ------------------------------------------------------------------------------------------------
# Plain specs (picklable without ciscvx_core)
# ------------------------------------------------------------------------------------------------
def spec_from_problem(layout, groups, w_px, w_ep, clarabel=None):
    """Plain-dict description of the subproblem of ``layout`` + ``groups`` (canonical API)."""
    from ciscvx_core import canonical as C
    kinds = {C.LinearizedEquality: 'linearized_eq', C.LinearizedInequality: 'linearized_ineq',
             C.LinearEquality: 'linear_eq', C.LinearInequality: 'linear_ineq',
             C.SecondOrderCone: 'soc', C.Bounds: 'bounds'}
    out = []
    for i, g in enumerate(groups):
        kind = kinds[type(g)]
        name = g.name if g.name is not None else f'bounds#{i}'
        d = dict(kind=kind, name=name)
        if kind == 'soc':
            d.update(K=g.K, cols_t=np.asarray(g.cols_t), cols_n=np.asarray(g.cols_n),
                     mu=np.asarray(g.mu, dtype=float))
        elif kind == 'bounds':
            d.update(cols=np.asarray(g.cols), lo=np.asarray(g.lo, dtype=float),
                     hi=np.asarray(g.hi, dtype=float))
        else:
            d.update(K=g.K, r=g.r, terms=[np.asarray(t.cols) for t in g.terms],
                     row_scale=np.asarray(g.row_scale, dtype=float))
            data = getattr(g, 'data', None)
            d['data'] = None if data is None else plain_group_data(data, g.K, g.r)
        out.append(d)
    blocks = [(b.name, layout.slice(b.name).start, tuple(b.shape)) for b in layout.blocks]
    return dict(n=int(layout.n), scale=np.asarray(layout.scale, dtype=float),
                offset=np.asarray(layout.offset, dtype=float), blocks=blocks, groups=out,
                w_px=float(w_px), w_ep=float(w_ep), clarabel=dict(clarabel or {}))


def plain_group_data(gd, K, r):
    """(value (K, r) or None, {term: (K, r, w) array}) from a ``GroupData``."""
    value = None if gd.value is None else np.asarray(gd.value, dtype=float).reshape(K, r)
    return value, {int(t): np.asarray(J, dtype=float) for t, J in gd.jac.items()}


def plain_iterate(spec, zbar, data, objective):
    """One iterate as plain arrays: zbar (n,), {group: (value, jac)}, the objective's arrays."""
    shapes = {g['name']: (g['K'], g['r']) for g in spec['groups'] if 'r' in g}
    return dict(zbar=np.asarray(zbar, dtype=float),
                data={name: plain_group_data(d, *shapes[name]) for name, d in data.items()},
                diag=np.asarray(objective.diag, dtype=float),
                linear=np.asarray(objective.linear, dtype=float))


# ------------------------------------------------------------------------------------------------
# The CVXPY problem
# ------------------------------------------------------------------------------------------------
def _contiguous(idx):
    idx = np.asarray(idx).ravel()
    return idx.size > 0 and np.all(np.diff(idx) == 1)


def _take(x, idx):
    """``x[idx]`` with a slice where the indices are contiguous (cheaper for CVXPY)."""
    idx = np.asarray(idx)
    if idx.ndim == 1 and _contiguous(idx):
        return x[int(idx[0]):int(idx[-1]) + 1]
    return x[idx]


class CvxpySubproblem:
    """The subproblem of ``spec`` as one parameterized (DPP) CVXPY problem.

    Args:
        spec: from :func:`spec_from_problem`.
        formulation: 'per_node' (OpenSCvx v0.2.0) or 'vectorized'.
        dynamic: names of hard linear groups whose data changes per iterate (parameters); the
            other hard groups use their declared data as constants.
        diag: (n,) the objective's quadratic diagonal (fixed; constants).
    """

    def __init__(self, spec, formulation='per_node', dynamic=(), diag=None):
        import cvxpy as cp
        if formulation not in FORMULATIONS:
            raise ValueError(f'unknown formulation {formulation!r}; known: {FORMULATIONS}')
        self.cp, self.spec, self.formulation = cp, spec, formulation
        n = spec['n']
        D, c = spec['scale'], spec['offset']
        self.D, self.c = D, c
        self.zhat = zhat = cp.Variable(n, name='zhat')
        self.zbar_hat = cp.Parameter(n, name='zbar_hat')
        self.linear = cp.Parameter(n, name='linear')
        self.params = {}          # group name -> (group spec, J params, b param(s))
        self._given = set()
        self.diag = np.zeros(n) if diag is None else np.asarray(diag, dtype=float)
        per_node = formulation == 'per_node'
        cons, penalty = [], []

        def phys(idx):
            """Physical z[idx] = D zhat + c as an expression (OpenSCvx's S_x x + c_x)."""
            idx = np.asarray(idx)
            return cp.multiply(D[idx], _take(zhat, idx)) + c[idx]

        for g in spec['groups']:
            kind, name = g['kind'], g['name']
            if kind == 'soc':
                mu, ct, cn = g['mu'], g['cols_t'], g['cols_n']
                if per_node:
                    for k in range(g['K']):
                        cons.append(cp.SOC(mu[k] * phys(cn[k:k + 1])[0], phys(ct[k])))
                else:
                    cons.append(cp.SOC(cp.multiply(mu, phys(cn)), phys(ct), axis=1))
                continue
            if kind == 'bounds':
                cols, lo, hi = g['cols'], g['lo'], g['hi']
                for side, ok in ((lo, np.isfinite(lo)), (hi, np.isfinite(hi))):
                    if not np.any(ok):
                        continue
                    e = phys(cols[ok])
                    cons.append(e >= side[ok] if side is lo else e <= side[ok])
                continue
            K, r, terms, rs = g['K'], g['r'], g['terms'], g['row_scale']
            penalized = kind.startswith('linearized')
            param = penalized or name in dynamic
            if not param and g['data'] is None:
                raise ValueError(f'hard group {name!r} has no data and is not dynamic')
            if penalized:
                nu = cp.Variable((K, r), name=f'nu_{name}')
                penalty.append(cp.sum(cp.abs(nu)) if kind == 'linearized_eq'
                               else cp.sum(cp.pos(nu)))
            if not param:
                const, jac = g['data']
                const = np.zeros((K, r)) if const is None else const
            if per_node:
                Jp = [[cp.Parameter((r, t.shape[1]), name=f'{name}_J{i}_{k}')
                       for k in range(K)] for i, t in enumerate(terms)] if param else None
                bp = [cp.Parameter(r, name=f'{name}_b_{k}') for k in range(K)] if param else None
                for k in range(K):
                    if param:
                        e = bp[k]
                        for i, t in enumerate(terms):
                            e = e + Jp[i][k] @ phys(t[k])
                    else:
                        e = rs[k] * const[k]
                        for i, t in enumerate(terms):
                            e = e + (rs[k][:, None] * jac[i][k]) @ phys(t[k])
                    if penalized:
                        cons.append(e == nu[k] if kind == 'linearized_eq' else e <= nu[k])
                    else:
                        cons.append(e == 0 if kind == 'linear_eq' else e <= 0)
            else:
                rows = [np.repeat(t, r, axis=0) for t in terms]          # (K r, w)
                if param:
                    Jp = [cp.Parameter(ix.shape, name=f'{name}_J{i}')
                          for i, ix in enumerate(rows)]
                    bp = cp.Parameter(K * r, name=f'{name}_b')
                    e = bp
                    for J, ix in zip(Jp, rows):
                        e = e + cp.sum(cp.multiply(J, phys(ix)), axis=1)
                else:
                    Jp = bp = None
                    e = (rs * const).ravel()
                    for i, ix in enumerate(rows):
                        Jc = (rs[:, :, None] * jac[i]).reshape(K * r, -1)
                        e = e + cp.sum(cp.multiply(Jc, phys(ix)), axis=1)
                if penalized:
                    v = cp.vec(nu, order='C')
                    cons.append(e == v if kind == 'linearized_eq' else e <= v)
                else:
                    cons.append(e == 0 if kind == 'linear_eq' else e <= 0)
            if param:
                self.params[name] = (g, Jp, bp)

        # proximal term on the scaled variables: per node of each block (OpenSCvx) or one
        prox = []
        if per_node:
            for _, start, shape in spec['blocks']:
                size = int(np.prod(shape, dtype=int))
                lead = shape[0] if len(shape) >= 1 and shape[0] > 0 else 1
                step = size // lead if lead else 0
                for k in range(lead):
                    sl = slice(start + k * step, start + (k + 1) * step)
                    if sl.stop > sl.start:
                        prox.append(cp.sum_squares(zhat[sl] - self.zbar_hat[sl]))
        else:
            prox.append(cp.sum_squares(zhat - self.zbar_hat))
        cost = self.linear @ (cp.multiply(D, zhat) + c)
        nzq = np.flatnonzero(self.diag)
        if nzq.size:
            cost = cost + 0.5 * cp.sum_squares(
                cp.multiply(np.sqrt(self.diag[nzq]), phys(nzq)))
        obj = cost + spec['w_px'] * cp.sum(cp.hstack(prox))
        if penalty:
            obj = obj + spec['w_ep'] * cp.sum(cp.hstack(penalty))
        self.objective_expr = obj
        self.problem = cp.Problem(cp.Minimize(obj), cons)
        self.n_constraints = len(cons)
        self.n_parameters = len(self.problem.parameters())

    # -- per-iterate data
    def set_iterate(self, it):
        """Write one iterate's data into the parameters (the baseline's "parameter update")."""
        D, c = self.D, self.c
        zbar = it['zbar']
        if not np.array_equal(it['diag'], self.diag):
            raise ValueError('the objective diagonal changed (the baseline keeps it fixed)')
        self.zbar_hat.value = (zbar - c) / D
        self.linear.value = it['linear']
        for name, (g, Jp, bp) in self.params.items():
            d = it['data'].get(name)
            if d is None:
                if name not in self._given:
                    raise ValueError(f'no data for group {name!r}')
                continue
            self._given.add(name)
            value, jac = d
            K, r, rs = g['K'], g['r'], g['row_scale']
            J = [rs[:, :, None] * jac[i] for i in range(len(g['terms']))]  # rs J, (K, r, w)
            if g['kind'].startswith('linearized'):
                Jz = sum(np.einsum('krw,kw->kr', Ji, zbar[t]) for Ji, t in zip(J, g['terms']))
                b = rs * value - Jz                                    # rs (g - J zbar)
            else:
                b = rs * (np.zeros((K, r)) if value is None else value)
            if self.formulation == 'per_node':
                for i in range(len(J)):
                    for k in range(K):
                        Jp[i][k].value = J[i][k]
                for k in range(K):
                    bp[k].value = b[k]
            else:
                for i in range(len(J)):
                    Jp[i].value = J[i].reshape(K * r, -1)
                bp.value = b.ravel()

    def solve(self, **opts):
        """``problem.solve(solver=cp.CLARABEL)``; returns the CVXPY problem's value."""
        return self.problem.solve(solver=self.cp.CLARABEL, verbose=False, **opts)

    def z(self):
        """Physical solution."""
        return self.D * self.zhat.value + self.c

    def size(self):
        """(n, m, nnz) of the conic problem CVXPY hands to Clarabel."""
        data = self.problem.get_problem_data(self.cp.CLARABEL)[0]
        A = data['A']
        return int(A.shape[1]), int(A.shape[0]), int(A.nnz)


def dynamic_hard_groups(spec, iterates):
    """Hard linear groups that receive data in some iterate (parameters in the baseline)."""
    hard = {g['name'] for g in spec['groups'] if g['kind'] in ('linear_eq', 'linear_ineq')}
    return tuple(sorted(hard & {n for it in iterates for n in it['data']}))


def clarabel_opts(spec):
    """Clarabel settings of the subproblem, as CVXPY solver options."""
    cl = spec.get('clarabel') or {}
    keys = ('tol_gap_abs', 'tol_gap_rel', 'tol_feas', 'tol_infeas_abs', 'tol_infeas_rel',
            'tol_ktratio', 'max_iter')
    return {k: cl[k] for k in keys if k in cl}


# ------------------------------------------------------------------------------------------------
# Running it: in-process, and isolated in a memory-capped subprocess
# ------------------------------------------------------------------------------------------------
def _peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_inprocess(spec, iterates, formulation='per_node', keep_z=True):
    """Build, compile (first solve) and solve every iterate; returns a result dict.

    Timings per iterate (ms): ``update_ms`` (writing the parameters), ``compile_ms``
    (``problem.compilation_time``: CVXPY's ``get_problem_data``, re-applying the DPP tensor),
    ``solver_ms`` (Clarabel's own ``solve_time``, set-up included, capped by the wall time of
    CVXPY's solver call ``problem._solve_time``), ``interface_ms`` (the rest of that call),
    ``unpack_ms`` (the rest of ``solve``: retrieving the solution), ``total_ms`` (all of it).
    """
    import cvxpy as cp
    opts = clarabel_opts(spec)
    t0 = time.perf_counter()
    base = CvxpySubproblem(spec, formulation, dynamic_hard_groups(spec, iterates),
                           diag=iterates[0]['diag'])
    build_s = time.perf_counter() - t0
    if not base.problem.is_dpp():
        raise RuntimeError('the baseline problem is not DPP')
    base.set_iterate(iterates[0])
    t0 = time.perf_counter()
    try:
        base.solve(**opts)
    except cp.error.SolverError:     # the compile happened; the solve's failure is per iterate
        pass
    first_solve_s = time.perf_counter() - t0
    dpp_compile_s = float(base.problem.compilation_time)
    n, m, nnz = base.size()
    out = dict(status='ok', formulation=formulation, build_s=build_s,
               dpp_compile_s=dpp_compile_s, first_solve_s=first_solve_s,
               compile_s=build_s + dpp_compile_s, size=dict(n=n, m=m, nnz=nnz),
               n_constraints=base.n_constraints, n_parameters=base.n_parameters,
               iterates=[])
    for it in iterates:
        t0 = time.perf_counter()
        base.set_iterate(it)
        t1 = time.perf_counter()
        try:
            value = base.solve(**opts)
        except cp.error.SolverError:
            value = None
        t2 = time.perf_counter()
        p = base.problem
        stats = p.solver_stats
        if value is None or stats is None:
            out['iterates'].append(dict(status='solver_error', objective=float('nan'),
                                        zhat=np.full(spec['n'], np.nan)))
            continue
        solve_call = float(p._solve_time)
        solver_s = float(stats.solve_time) if stats.solve_time is not None else solve_call
        solver_s = min(solver_s, solve_call)
        rec = dict(update_ms=1e3 * (t1 - t0), compile_ms=1e3 * float(p.compilation_time),
                   solver_ms=1e3 * solver_s, interface_ms=1e3 * (solve_call - solver_s),
                   total_ms=1e3 * (t2 - t0), status=str(p.status),
                   objective=float(value) if value is not None else float('nan'),
                   iterations=int(stats.num_iters or 0))
        rec['unpack_ms'] = max(0.0, 1e3 * (t2 - t1) - rec['compile_ms'] - 1e3 * solve_call)
        if keep_z:
            rec['zhat'] = (np.array(base.zhat.value) if base.zhat.value is not None
                           else np.full(spec['n'], np.nan))
        out['iterates'].append(rec)
    out['peak_rss_mb'] = _peak_rss_mb()
    return out


def _child(inp, outp):
    """Subprocess entry: run the baseline and pickle the result (or the failure)."""
    with open(inp, 'rb') as f:
        job = pickle.load(f)
    limit = job.get('mem_limit_bytes')
    if limit:
        resource.setrlimit(resource.RLIMIT_AS, (int(limit), int(limit)))
    try:
        res = run_inprocess(job['spec'], job['iterates'], job['formulation'])
    except MemoryError as exc:
        res = dict(status='out_of_memory', formulation=job['formulation'],
                   message=f'MemoryError: {exc}'[:500])
    except Exception as exc:  # a failed compile is a benchmark result, not a crash
        msg = f'{type(exc).__name__}: {exc}'
        oom = 'memory' in msg.lower() or 'bad_alloc' in msg.lower()
        res = dict(status='out_of_memory' if oom else 'error',
                   formulation=job['formulation'], message=msg[:500])
    res['peak_rss_mb_self'] = _peak_rss_mb()
    with open(outp, 'wb') as f:
        pickle.dump(res, f)
    return 0


def run_isolated(spec, iterates, formulation='per_node', mem_limit_gb=16.0, time_limit_s=900.0,
                 poll_s=0.05):
    """:func:`run_inprocess` in a subprocess capped at ``mem_limit_gb`` (RLIMIT_AS) and
    ``time_limit_s``; the peak RSS is polled with psutil. Never raises for a failed compile:
    returns ``status`` 'ok', 'out_of_memory', 'timeout' or 'error' with ``peak_rss_mb``."""
    import psutil
    # never let the capped compile push a shared machine into the kernel's OOM killer
    avail = psutil.virtual_memory().available / 2 ** 30
    mem_limit_gb = float(min(mem_limit_gb, max(1.0, avail - 1.5)))
    with tempfile.TemporaryDirectory(prefix='ciscvx_bench_') as tmp:
        inp, outp = os.path.join(tmp, 'in.pkl'), os.path.join(tmp, 'out.pkl')
        with open(inp, 'wb') as f:
            pickle.dump(dict(spec=spec, iterates=iterates, formulation=formulation,
                             mem_limit_bytes=int(mem_limit_gb * 2 ** 30)), f)
        env = dict(os.environ)
        env['PYTHONPATH'] = REPO + os.pathsep + env.get('PYTHONPATH', '')
        cmd = [sys.executable, '-m', 'benchmarks.cvxpy_baseline', '--child', inp, outp]
        t0 = time.perf_counter()
        err = open(os.path.join(tmp, 'stderr'), 'w+')
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=err)
        ps = psutil.Process(proc.pid)
        peak, timed_out = 0, False
        while proc.poll() is None:
            try:
                peak = max(peak, ps.memory_info().rss)
            except psutil.Error:
                pass
            if time.perf_counter() - t0 > time_limit_s:
                timed_out = True
                proc.kill()
                proc.wait()
                break
            time.sleep(poll_s)
        wall = time.perf_counter() - t0
        err.seek(0)
        stderr = err.read()[-2000:]
        err.close()
        res = None
        if not timed_out and os.path.exists(outp):
            with open(outp, 'rb') as f:
                res = pickle.load(f)
        if res is None:
            if timed_out:
                res = dict(status='timeout', message=f'killed after {time_limit_s:g} s')
            else:
                rc = proc.returncode
                oom = (rc in (-6, -9, 134, 137) or 'memory' in stderr.lower()
                       or 'bad_alloc' in stderr)
                res = dict(status='out_of_memory' if oom else 'error',
                           message=f'exit code {rc}: {stderr.strip()[-500:]}')
    res['formulation'] = formulation
    res['wall_s'] = wall
    res['peak_rss_mb'] = max(peak / 2 ** 20, res.get('peak_rss_mb_self', 0.0),
                             res.get('peak_rss_mb', 0.0))
    res['mem_limit_gb'] = mem_limit_gb
    res['time_limit_s'] = time_limit_s
    return res


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) == 3 and argv[0] == '--child':
        return _child(argv[1], argv[2])
    print(__doc__)
    return 2


if __name__ == '__main__':
    sys.exit(main())
