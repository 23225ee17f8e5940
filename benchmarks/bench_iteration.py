"""Where an SCP iteration's time goes, ours against CVXPY (not part of the product).

::

    python -m benchmarks.bench_iteration --robot monopod [--iterations 20] [--nodes 15]
        [--substeps 10] [--nodes-list 10,15,30,60] [--json out/bench/monopod.json]

(from the repository root). Runs K SCP iterations of our pipeline (JAX linearization, our
canonicalizer, Clarabel) on a forward-walking task, records every iterate (zbar, delta, the
linearization data; :class:`ciscvx_core.scp.RecordingProblem`), then builds and solves the *same*
subproblems with the CVXPY baseline of :mod:`benchmarks.cvxpy_baseline` (OpenSCvx v0.2.0 style,
per node; a vectorized CVXPY formulation as well) in a memory-capped subprocess. Reports
per-iteration medians of each phase, the baseline's compile time and peak memory, the conic sizes,
the whole-solve speedup, the subproblem optima of both (they must agree) and the scaling with N.
CVXPY is imported only by the baseline module, never by the product.
"""
import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

import ciscvx_core  # noqa: F401  (float64 and the XLA flag before jax is used)

from . import cvxpy_baseline as cb

ROBOTS = ('monopod', 'biped', 'half_cheetah')
PHASES = ('linearize', 'canonicalize', 'solve', 'other')


def _median(xs):
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    return float(statistics.median(xs)) if xs else float('nan')


def forward_task(model, distance=1.0, t_min=1.0, t_max=3.0):
    """Flat ground, start standing, goal: the root moved ``distance`` forward, rest free."""
    from ciscvx_core.transcription.task import make_task
    goal = np.full(model.nq_mj, np.nan)
    goal[0] = model.default_qpos[0] + distance
    return make_task(model, terrain={'kind': 'flat'}, initial_qpos=model.default_qpos,
                     goal_qpos=goal, t_min=t_min, t_max=t_max)


def run_ours(robot, nodes, substeps, iterations, settings=None):
    """Our pipeline for ``iterations`` SCP iterations; returns (summary dict, spec, iterates)."""
    from ciscvx_core import scp
    from ciscvx_core.config import SolverSettings
    from ciscvx_core.pipeline import build_problem, robot_model
    settings = (settings or SolverSettings()).replace(nodes=nodes, substeps=substeps,
                                                      max_iterations=max(iterations, 1))
    model = robot_model(robot, settings)
    task = forward_task(model)
    t0 = time.perf_counter()
    problem = build_problem(task, settings, model)
    sub = problem.subproblem()
    setup_s = time.perf_counter() - t0
    compile_s = problem.warmup()
    rec = scp.RecordingProblem(problem)
    state = scp.init(rec, problem.initial_guess(), settings.scp())
    zs, a_nonzero = [], []                  # per iteration: the iterate, A's nonzero entries
    while not state.done and len(state.records) < iterations:
        state = scp.step(rec, state)
        zs.append(np.array(state.z))
        a_nonzero.append(np.abs(sub.A.data) > 0)
    records = state.records
    ok = [r for r in records if r.subproblem_status in ('solved', 'almost_solved')]
    per = {p: [r.phase_ms[p] for r in ok] for p in PHASES}
    it_ms = [sum(r.phase_ms[p] for p in PHASES) for r in ok]
    spec = cb.spec_from_problem(problem.layout, problem.groups, settings.w_px, settings.w_ep,
                                dict(tol_feas=settings.clarabel_tol,
                                     tol_gap_abs=settings.clarabel_tol,
                                     tol_gap_rel=settings.clarabel_tol,
                                     max_iter=settings.clarabel_max_iter))
    log = rec.log[:len(ok)]
    iterates = [cb.plain_iterate(spec, zbar, lin.data, lin.objective) for zbar, _, lin in log]
    lin_ms = [lin.timings.get('linearize_ms', np.nan) for _, _, lin in log]
    # entries of our A that were exactly zero in every compared iterate (structural zeros)
    ever = np.zeros(sub.nnz, bool)
    for nzmask in a_nonzero[:len(ok)]:
        ever |= nzmask
    n_x, m, nnz = sub.size
    out = dict(
        robot=robot, nodes=nodes, substeps=substeps, setup_s=setup_s, compile_s=compile_s,
        status=state.status.value if state.status else 'running', message=state.message,
        iterations=len(ok),
        size=dict(n=int(n_x), m=int(m), nnz=int(nnz), nnz_nonzero=int(ever.sum())),
        phases={p: _median(v) for p, v in per.items()},
        iteration_ms=_median(it_ms), linearize_kernel_ms=_median(lin_ms),
        clarabel_iterations=_median([r.sub_iterations for r in ok]),
        objective=[r.objective for r in ok], zhat=[problem.layout.to_scaled(z) for z in zs],
        J_ep=[r.J_ep for r in ok], delta=[r.delta for r in ok],
        sub_status=[r.subproblem_status for r in ok],
        nnz_breakdown=nnz_breakdown(problem, [r.linearization for r in log]))
    return out, spec, iterates


def nnz_breakdown(problem, lins):
    """Per term of each term group: entries K r w, and how many were zero in every iterate;
    per group (term None): rows whose every Jacobian entry was zero in every iterate."""
    out = []
    for g in problem.groups:
        terms = getattr(g, 'terms', None)
        if not terms:
            continue
        row_nz = np.zeros((g.K, g.r), bool)
        for lin in lins:
            d = lin.data.get(g.name) if lin.data.get(g.name) is not None else getattr(
                g, 'data', None)
            if d is not None:
                for J in d.jac.values():
                    row_nz |= np.any(np.asarray(J) != 0, axis=2)
        out.append(dict(group=g.name, term=None, K=g.K, r=g.r, rows=g.K * g.r,
                        zero_rows=int(g.K * g.r - row_nz.sum())))
        for i, t in enumerate(terms):
            K, r, w = g.K, g.r, t.cols.shape[1]
            nz = np.zeros((K, r, w), bool)
            seen = False
            for lin in lins:
                d = lin.data.get(g.name)
                if d is not None:
                    nz |= np.asarray(d.jac[i]) != 0
                    seen = True
            if not seen and getattr(g, 'data', None) is not None:
                nz |= np.asarray(g.data.jac[i]) != 0
            out.append(dict(group=g.name, term=i, K=K, r=r, w=w, entries=K * r * w,
                            zero_always=int(K * r * w - nz.sum())))
    return out


def compare(ours, base, detail=False):
    """Max relative differences of the subproblem optima (objective, scaled z) over the
    iterates both solved; with ``detail`` also the per-iterate list."""
    d_obj, d_z, rows = [], [], []
    for j, (o, zo, b) in enumerate(zip(ours['objective'], ours['zhat'],
                                       base.get('iterates', []))):
        if not b['status'].startswith('optimal'):
            rows.append(dict(iterate=j, baseline_status=b['status']))
            continue
        d_obj.append(abs(o - b['objective']) / max(abs(o), abs(b['objective']), 1.0))
        zb = b['zhat']
        d_z.append(float(np.max(np.abs(zo - zb)) / max(1.0, float(np.max(np.abs(zb))))))
        rows.append(dict(iterate=j, ours=o, baseline=b['objective'],
                         baseline_status=b['status'], objective_rel_diff=d_obj[-1],
                         z_rel_diff=d_z[-1], ours_clarabel_status=ours['sub_status'][j]))
    out = (max(d_obj) if d_obj else float('nan')), (max(d_z) if d_z else float('nan'))
    return out + (rows,) if detail else out


def baseline_summary(base, ours):
    """Per-iteration medians of a baseline run (phases defined in the README)."""
    its = [b for b in base.get('iterates', []) if b['status'].startswith('optimal')]
    if not its:
        return None
    lin = ours['phases']['linearize']        # the same JAX linearization feeds both
    can = _median([b['update_ms'] + b['compile_ms'] for b in its])
    sol = _median([b['solver_ms'] for b in its])
    oth = _median([max(0.0, b['total_ms'] - b['update_ms'] - b['compile_ms'] - b['solver_ms'])
                   for b in its])
    total = _median([b['total_ms'] for b in its]) + lin
    return dict(linearize_ms=lin, canonicalize_ms=can, solve_ms=sol, other_ms=oth,
                iteration_ms=total, clarabel_iterations=_median([b['iterations'] for b in its]))


def run_baselines(spec, iterates, formulations, mem_limit_gb, time_limit_s, log=print):
    runs = {}
    for f in formulations:
        log(f'  baseline {f}: building + compiling in a subprocess (cap {mem_limit_gb:g} GB, '
            f'{time_limit_s:g} s) ...')
        r = cb.run_isolated(spec, iterates, f, mem_limit_gb=mem_limit_gb,
                            time_limit_s=time_limit_s)
        log(f'    {r["status"]}: compile {r.get("compile_s", float("nan")):.2f} s, peak RSS '
            f'{r["peak_rss_mb"]:.0f} MB, wall {r["wall_s"]:.1f} s'
            + (f' ({r.get("message", "")[:200]})' if r['status'] != 'ok' else ''))
        runs[f] = r
    return runs


def bench_robot(robot, iterations=20, nodes=15, substeps=10, nodes_list=(), mem_limit_gb=16.0,
                time_limit_s=900.0, scaling_iterations=3, formulations=('per_node', 'vectorized'),
                log=print):
    """The whole benchmark of one robot; returns the JSON-ready dict."""
    log(f'[{robot}] ours: N={nodes}, {substeps} substeps, {iterations} SCP iterations ...')
    ours, spec, iterates = run_ours(robot, nodes, substeps, iterations)
    log(f'  ours: compile {ours["compile_s"]:.2f} s, {ours["iterations"]} iterations, '
        f'{ours["iteration_ms"]:.1f} ms/iteration (status {ours["status"]})')
    runs = run_baselines(spec, iterates, list(formulations), mem_limit_gb, time_limit_s, log)
    primary = runs.get('per_node') or next(iter(runs.values()))
    timed = primary if primary['status'] == 'ok' else next(
        (r for r in runs.values() if r['status'] == 'ok'), None)
    K = ours['iterations']
    ph = ours['phases']
    ours_block = dict(linearize_ms=ph['linearize'], canonicalize_ms=ph['canonicalize'],
                      solve_ms=ph['solve'], other_ms=ph['other'],
                      iteration_ms=ours['iteration_ms'], setup_s=ours['setup_s'],
                      clarabel_iterations=ours['clarabel_iterations'],
                      solve_fraction=ph['solve'] / ours['iteration_ms'])
    base_block = dict(status=primary['status'], formulation=primary['formulation'],
                      compile_s=primary.get('compile_s'), peak_rss_mb=primary['peak_rss_mb'],
                      timings_from=timed['formulation'] if timed else None)
    summ = baseline_summary(timed, ours) if timed else None
    nan = float('nan')
    base_block.update(summ or dict(linearize_ms=nan, canonicalize_ms=nan, solve_ms=nan,
                                   other_ms=nan, iteration_ms=nan))
    attempts = []
    diffs = {}
    for f, r in runs.items():
        a = {k: r.get(k) for k in ('formulation', 'status', 'compile_s', 'build_s',
                                   'dpp_compile_s', 'peak_rss_mb', 'wall_s', 'message',
                                   'n_constraints', 'n_parameters', 'size', 'mem_limit_gb')}
        s = baseline_summary(r, ours) if r['status'] == 'ok' else None
        if s:
            a.update(s)
            d_obj, d_z, rows = compare(ours, r, detail=True)
            a.update(objective_rel_diff=d_obj, z_rel_diff=d_z, per_iterate=rows)
            diffs[f] = (d_obj, d_z)
        attempts.append(a)
    base_block['attempts'] = attempts
    ours_whole = ours['setup_s'] + ours['compile_s'] + 1e-3 * K * ours['iteration_ms']

    def whole(r):
        # the baseline linearizes with the same JAX functions, so it pays the same JAX compile
        s = baseline_summary(r, ours)
        return ours['compile_s'] + r['compile_s'] + 1e-3 * K * s['iteration_ms'] if s else nan

    base_whole = whole(timed) if timed else nan
    size_base = (timed or {}).get('size') or dict(n=None, m=None, nnz=None)
    out = dict(
        robot=robot, iterations=K, nodes=nodes, substeps=substeps,
        machine=machine(),
        size=dict(ours=ours['size'], baseline=size_base),
        ours=ours_block, baseline=base_block,
        speedup_per_iteration=base_block['iteration_ms'] / ours['iteration_ms'],
        speedup=base_whole / ours_whole,
        whole_solve_s=dict(ours=ours_whole, baseline=base_whole),
        compile_s=ours['compile_s'],
        objective_rel_diff_max=max([d[0] for d in diffs.values()], default=nan),
        z_rel_diff_max=max([d[1] for d in diffs.values()], default=nan),
        ours_status=ours['status'], nnz_breakdown=ours['nnz_breakdown'],
        scaling=[])
    # scaling with N: a formulation is tried at N only below the smallest N it failed at
    inf = float('inf')
    fail_at = {f: (nodes if runs[f]['status'] != 'ok' else inf) for f in runs}
    for N in sorted(nodes_list):
        if N == nodes:
            out['scaling'].append(dict(
                N=N, ours_iteration_ms=ours['iteration_ms'], ours_compile_s=ours['compile_s'],
                baseline_iteration_ms=base_block['iteration_ms'],
                baseline_formulation=base_block['timings_from'],
                baseline_compile_s=(timed or {}).get('compile_s'),
                baseline_status={f: r['status'] for f, r in runs.items()},
                baseline_peak_rss_mb={f: r['peak_rss_mb'] for f, r in runs.items()},
                size_ours=ours['size'], size_baseline=size_base))
            continue
        log(f'[{robot}] scaling N={N}: ours {scaling_iterations} iterations ...')
        o, sp, its = run_ours(robot, N, substeps, scaling_iterations)
        entry = dict(N=N, ours_iteration_ms=o['iteration_ms'], ours_compile_s=o['compile_s'],
                     ours_status=o['status'], size_ours=o['size'], baseline_iteration_ms=nan,
                     baseline_formulation=None)
        forms = [f for f in formulations if N < fail_at.get(f, inf)]
        entry['baseline_status'] = {f: ('skipped (failed at N=%d)' % fail_at[f])
                                    for f in formulations if f not in forms}
        entry['baseline_peak_rss_mb'] = {}
        if forms and its:
            rs = run_baselines(sp, its, forms, mem_limit_gb, time_limit_s, log)
            for f, r in rs.items():
                entry['baseline_status'][f] = r['status']
                entry['baseline_peak_rss_mb'][f] = r['peak_rss_mb']
                if r['status'] != 'ok':
                    fail_at[f] = min(fail_at.get(f, inf), N)
            good = next((rs[f] for f in formulations if rs.get(f, {}).get('status') == 'ok'),
                        None)
            if good:
                s = baseline_summary(good, o)
                if s:
                    entry.update(baseline_iteration_ms=s['iteration_ms'],
                                 baseline_formulation=good['formulation'],
                                 baseline_compile_s=good['compile_s'],
                                 size_baseline=good['size'])
        out['scaling'].append(entry)
    return out


def machine():
    try:
        import psutil
        mem = psutil.virtual_memory().total / 2 ** 30
    except ImportError:  # pragma: no cover
        mem = float('nan')
    import jax
    return dict(cpu=platform.processor() or platform.machine(), cores=os.cpu_count(),
                memory_gb=round(mem, 1), jax_platform=jax.devices()[0].platform,
                python=platform.python_version(),
                loadavg_1min=os.getloadavg()[0] if hasattr(os, 'getloadavg') else None)


def _f(x, fmt='%.1f'):
    return '-' if x is None or (isinstance(x, float) and not np.isfinite(x)) else fmt % x


def table(res):
    """A readable table of one robot's result."""
    o, b = res['ours'], res['baseline']
    so, sb = res['size']['ours'], res['size']['baseline']
    lines = [
        f"{res['robot']}: N={res['nodes']}, {res['substeps']} substeps, {res['iterations']} SCP "
        f"iterations ({res['machine']['jax_platform']}, {res['machine']['cores']} cores)",
        f"| per iteration, median [ms] | ours | baseline ({b['timings_from']}) |",
        '|---|---|---|']
    for k, label in (('linearize_ms', 'linearize (JAX, same for both)'),
                     ('canonicalize_ms', 'canonicalize / param update + CVXPY'),
                     ('solve_ms', 'Clarabel solve'), ('other_ms', 'other'),
                     ('iteration_ms', 'iteration')):
        lines.append(f'| {label} | {_f(o[k])} | {_f(b[k])} |')
    lines += [
        f"| Clarabel iterations | {_f(o['clarabel_iterations'], '%.0f')} | "
        f"{_f(b.get('clarabel_iterations'), '%.0f')} |",
        f"| size n / m / nnz | {so['n']} / {so['m']} / {so['nnz']} "
        f"({so['nnz_nonzero']} nonzero) | {sb['n']} / {sb['m']} / {sb['nnz']} |",
        f"| compile [s] | {_f(res['compile_s'], '%.2f')} (JAX) + "
        f"{_f(o['setup_s'], '%.2f')} (set-up) | same JAX + CVXPY: "
        + '; '.join(f"{a['formulation']} " + (_f(a.get('compile_s'), '%.2f') if a['status']
                    == 'ok' else f"{a['status']} after {_f(a.get('wall_s'), '%.0f')} s")
                    for a in b['attempts']) + ' |',
        f"| whole solve of {res['iterations']} iterations [s] | "
        f"{_f(res['whole_solve_s']['ours'], '%.2f')} | "
        f"{_f(res['whole_solve_s']['baseline'], '%.2f')} |",
        '']
    for a in b['attempts']:
        lines.append(f"baseline {a['formulation']}: {a['status']}, compile "
                     f"{_f(a.get('compile_s'), '%.2f')} s, peak RSS {_f(a['peak_rss_mb'], '%.0f')}"
                     f" MB, {a.get('n_constraints') or '-'} constraints, "
                     f"{a.get('n_parameters') or '-'} parameters"
                     + (f", iteration {_f(a.get('iteration_ms'))} ms, objective rel. diff "
                        f"{_f(a.get('objective_rel_diff'), '%.1e')}, z rel. diff "
                        f"{_f(a.get('z_rel_diff'), '%.1e')}" if a['status'] == 'ok' else
                        f" ({(a.get('message') or '')[:120]})"))
    lines.append(f"Clarabel share of our iteration: {100 * o['solve_fraction']:.0f} %; "
                 f"speedup per iteration {_f(res['speedup_per_iteration'], '%.1f')}x, whole "
                 f"solve {_f(res['speedup'], '%.1f')}x")
    if res['scaling']:
        lines += ['', '| N | ours [ms/it] | baseline [ms/it] (formulation) | baseline status | '
                  'ours nnz | baseline nnz |', '|---|---|---|---|---|---|']
        for s in res['scaling']:
            st = s.get('baseline_status')
            st = ', '.join(f'{k}: {v}' for k, v in st.items()) if isinstance(st, dict) else st
            lines.append(f"| {s['N']} | {_f(s['ours_iteration_ms'])} | "
                         f"{_f(s.get('baseline_iteration_ms'))} "
                         f"({s.get('baseline_formulation') or '-'}) | {st} | "
                         f"{s['size_ours']['nnz']} | "
                         f"{(s.get('size_baseline') or {}).get('nnz', '-')} |")
    return '\n'.join(lines)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


# ---- command line

def add_arguments(p):
    p.add_argument('--robot', required=True, choices=ROBOTS)
    p.add_argument('--iterations', type=int, default=20, help='SCP iterations K (default 20)')
    p.add_argument('--nodes', type=int, default=15, help='grid nodes N (default 15)')
    p.add_argument('--substeps', type=int, default=10, help='Runge-Kutta substeps (default 10)')
    p.add_argument('--nodes-list', default='',
                   help='comma-separated N for the scaling study, e.g. 10,15,30,60 (default: '
                        'none)')
    p.add_argument('--scaling-iterations', type=int, default=3,
                   help='SCP iterations per N of the scaling study (default 3)')
    p.add_argument('--formulations', default='per_node,vectorized',
                   help='baseline formulations (per_node = OpenSCvx v0.2.0, vectorized)')
    p.add_argument('--mem-limit-gb', type=float, default=16.0,
                   help='address-space cap of each baseline compile process (default 16)')
    p.add_argument('--time-limit-s', type=float, default=900.0,
                   help='wall-clock cap of each baseline process (default 900)')
    p.add_argument('--no-jax-cache', action='store_true',
                   help='disable JAX\'s persistent compilation cache (cold compile)')
    p.add_argument('--json', default=None, help='write the result to this file')


def run(args):
    if args.iterations < 1:
        print('bench: --iterations must be >= 1', file=sys.stderr)
        return 2
    try:
        nodes_list = [int(x) for x in args.nodes_list.split(',') if x.strip()]
    except ValueError:
        print(f'bench: --nodes-list must be comma-separated integers, got {args.nodes_list!r}',
              file=sys.stderr)
        return 2
    forms = tuple(f.strip() for f in args.formulations.split(',') if f.strip())
    if not forms or any(f not in ('per_node', 'vectorized') for f in forms):
        print(f'bench: unknown formulation in {args.formulations!r}', file=sys.stderr)
        return 2
    if args.no_jax_cache:
        import jax
        jax.config.update('jax_enable_compilation_cache', False)
    res = bench_robot(args.robot, args.iterations, args.nodes, args.substeps, nodes_list,
                      args.mem_limit_gb, args.time_limit_s, args.scaling_iterations, forms,
                      log=lambda s: print(s, flush=True))
    print()
    print(table(res))
    if args.json:
        d = os.path.dirname(os.path.abspath(args.json))
        os.makedirs(d, exist_ok=True)
        with open(args.json, 'w') as f:
            json.dump(_jsonable(res), f, indent=1)
        print(f'\nwrote {args.json}')
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(prog='python -m benchmarks.bench_iteration',
                                description='benchmark our SCP iteration against a CVXPY '
                                '(OpenSCvx-style) baseline')
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
