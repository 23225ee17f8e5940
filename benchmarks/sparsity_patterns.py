"""Structural sparsity patterns (``transcription/sparsity.py``): nnz and Clarabel time, dense vs
patterned, on the same recorded SCP iterates.

    .venv/bin/python -m benchmarks.sparsity_patterns --iterations 8 [--fresh]

Per robot: the bench task (flat, root 1 m forward, N = 15, 10 substeps, paper settings), K SCP
iterations of the product path (dense terms) are recorded; then two ConvexSubproblems (dense,
patterned) solve the same K subproblems, each reusing its Clarabel solver through the update
path (``--fresh``: a fresh solver per solve), the order alternating per iterate. Prints nnz,
median fill and Clarabel times, IP iterations and the agreement of the optima; ``--json``
writes them.
"""
import argparse
import json
import statistics
import time

import numpy as np


def run(robot, iterations, nodes=15, substeps=10, fresh=False):
    from ciscvx_core import scp
    from ciscvx_core.canonical import ConvexSubproblem
    from ciscvx_core.config import SolverSettings
    from ciscvx_core.pipeline import build_problem, robot_model
    from ciscvx_core.transcription.sparsity import group_patterns, with_patterns
    from .bench_iteration import forward_task
    settings = SolverSettings().replace(nodes=nodes, substeps=substeps,
                                        max_iterations=max(iterations, 1))
    model = robot_model(robot, settings)
    problem = build_problem(forward_task(model), settings, model)
    problem.warmup()
    rec = scp.RecordingProblem(problem)
    state = scp.init(rec, problem.initial_guess(), settings.scp())
    while not state.done and len(state.records) < iterations:
        state = scp.step(rec, state)
    log = rec.log[:iterations]
    base = problem.subproblem().settings.replace(use_update=not fresh)
    t0 = time.perf_counter()
    pats = group_patterns(problem)
    pat_ms = 1e3 * (time.perf_counter() - t0)
    subs = {'dense': ConvexSubproblem(problem.layout, problem.groups, base),
            'patterned': ConvexSubproblem(problem.layout, with_patterns(problem.groups, pats),
                                          base),
            'patterned_nocheck': ConvexSubproblem(
                problem.layout, with_patterns(problem.groups, pats),
                base.replace(check_pattern=False))}
    out = {k: dict(fill_ms=[], solve_ms=[], iters=[], obj=[], z=[]) for k in subs}
    for it, (zbar, _, lin) in enumerate(log):
        order = ['dense', 'patterned'] if it % 2 == 0 else ['patterned', 'dense']
        for name in order + ['patterned_nocheck']:
            sub = subs[name]
            sub.update(zbar, lin.data, lin.objective, settings.w_px, settings.w_ep)
            if name == 'patterned_nocheck':        # fill timing only
                out[name]['fill_ms'].append(sub._canon_ms)
                continue
            res = sub.solve()
            o = out[name]
            o['fill_ms'].append(res.timings['canonicalize_ms'])
            o['solve_ms'].append(res.timings['solve_ms'])
            o['iters'].append(res.iterations)
            o['obj'].append(res.objective)
            o['z'].append(problem.layout.to_scaled(res.z))
    d, p = out['dense'], out['patterned']
    med = statistics.median
    obj_diff = max(abs(a - b) / max(1.0, abs(b)) for a, b in zip(p['obj'], d['obj']))
    z_diff = max(np.abs(a - b).max() / max(1.0, np.abs(b).max()) for a, b in zip(p['z'], d['z']))
    return dict(
        robot=robot, nodes=nodes, substeps=substeps, iterations=len(log), fresh=fresh,
        nnz_dense=int(subs['dense'].nnz), nnz_patterned=int(subs['patterned'].nnz),
        size=list(subs['dense'].size), pattern_build_ms=pat_ms,
        fill_ms=dict(dense=med(d['fill_ms']), patterned=med(p['fill_ms']),
                     patterned_nocheck=med(out['patterned_nocheck']['fill_ms'])),
        solve_ms=dict(dense=med(d['solve_ms']), patterned=med(p['solve_ms'])),
        solve_ms_all=dict(dense=d['solve_ms'], patterned=p['solve_ms']),
        ip_iterations=dict(dense=d['iters'], patterned=p['iters']),
        objective_rel_diff_max=obj_diff, zhat_rel_diff_max=z_diff)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', nargs='+', default=['monopod', 'biped', 'half_cheetah'])
    ap.add_argument('--iterations', type=int, default=8)
    ap.add_argument('--nodes', type=int, default=15)
    ap.add_argument('--substeps', type=int, default=10)
    ap.add_argument('--fresh', action='store_true',
                    help='a fresh Clarabel solver per solve (set-up timed) instead of update')
    ap.add_argument('--json', default=None)
    args = ap.parse_args(argv)
    results = []
    for robot in args.robots:
        r = run(robot, args.iterations, args.nodes, args.substeps, args.fresh)
        results.append(r)
        print(f"{robot}: nnz {r['nnz_dense']} -> {r['nnz_patterned']} "
              f"({r['nnz_patterned'] / r['nnz_dense']:.1%}); Clarabel median "
              f"{r['solve_ms']['dense']:.1f} -> {r['solve_ms']['patterned']:.1f} ms; fill "
              f"{r['fill_ms']['dense']:.2f} -> {r['fill_ms']['patterned']:.2f} ms "
              f"(no check {r['fill_ms']['patterned_nocheck']:.2f}); IP its "
              f"{r['ip_iterations']['dense']} / {r['ip_iterations']['patterned']}; "
              f"max rel diff objective {r['objective_rel_diff_max']:.1e}, "
              f"zhat {r['zhat_rel_diff_max']:.1e}", flush=True)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(results, f, indent=1)


if __name__ == '__main__':
    main()
