"""Structural sparsity patterns (``transcription/sparsity.py``): nnz and Clarabel time, dense vs
patterned, on the same recorded SCP iterates.

    .venv/bin/python -m benchmarks.sparsity_patterns --iterations 8 [--fresh]

Per robot: the bench task (flat, root 1 m forward, N = 15, 10 substeps, paper settings), K SCP
iterations of the product path (dense terms) are recorded; then two ConvexSubproblems (dense,
patterned) solve the same K subproblems, each reusing its Clarabel solver through the update
path (``--fresh``: a fresh solver per solve), the order alternating per iterate. Prints nnz,
median fill and Clarabel times, IP iterations and the agreement of the optima; ``--json``
writes them.

    .venv/bin/python -m benchmarks.sparsity_patterns --stance TASK=SUMMARY ... --json FILE

The refinement's stance rows (``sparsity.stance_pattern``): per shipped task, the refinement
problem with the contact modes a solve's ``summary.json`` reports (``refinement.modes``) runs K
iterations at δ_min from the task's naive guess (the product path, stance rows patterned); the
same subproblems are then solved with the stance rows dense (every row of every contact, the
layout before the pattern) and patterned, alternating the order per iterate.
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


def _modes_fix(problem, modes):
    """The ``ModeFix`` of the letters of ``summary['refinement']['modes']`` (F flight, S stick,
    L slide; one string per contact): held where S or L, sliding where L; branches as in
    ``modes.mode_fix`` are not needed for the pattern, so none is fixed."""
    from ciscvx_core.transcription.modes import ModeFix
    from ciscvx_core.transcription.nodes import PSI_ROWS
    code = np.array([list(m) for m in modes]).T                     # (N-1, nc)
    if code.shape != (problem.N - 1, problem.model.n_contacts):
        raise ValueError(f'modes {code.shape} do not fit the problem '
                         f'{(problem.N - 1, problem.model.n_contacts)}')
    contact = code != 'F'
    return ModeFix(branch=np.zeros((code.shape[0], PSI_ROWS * code.shape[1])), contact=contact,
                   slide=code == 'L')


def run_stance(task_path, summary_path, iterations):
    """Dense vs patterned stance rows on K recorded refinement subproblems (module doc)."""
    import dataclasses
    from ciscvx_core import scp
    from ciscvx_core.canonical import ConvexSubproblem, Term
    from ciscvx_core.io.tasks import load_task_file
    from ciscvx_core.pipeline import build_problem, robot_model
    with open(summary_path) as f:
        modes = json.load(f)['refinement']['modes']
    task, settings, model = load_task_file(task_path, robot_model)
    base = build_problem(task, settings, model)
    problem = build_problem(task, settings, model, modes=_modes_fix(base, modes))
    problem.warmup()
    rec = scp.RecordingProblem(problem)
    ps = settings.scp().replace(delta0=settings.delta_min, fixed_delta=True,
                                max_iterations=max(iterations, 1))
    state = scp.init(rec, problem.initial_guess(), ps)
    while not state.done and len(state.records) < iterations:
        state = scp.step(rec, state)
    dense = [dataclasses.replace(g, terms=tuple(Term(t.cols) for t in g.terms))
             if getattr(g, 'name', None) == 'stance' else g for g in problem.groups]
    sub_settings = problem.subproblem().settings
    subs = {'dense': ConvexSubproblem(problem.layout, dense, sub_settings),
            'patterned': ConvexSubproblem(problem.layout, problem.groups, sub_settings)}
    out = {k: dict(solve_ms=[], iters=[], obj=[]) for k in subs}
    for it, (zbar, _, lin) in enumerate(rec.log[:iterations]):
        for name in (['dense', 'patterned'] if it % 2 == 0 else ['patterned', 'dense']):
            sub = subs[name]
            sub.update(zbar, lin.data, lin.objective, settings.w_px, settings.w_ep)
            res = sub.solve()
            out[name]['solve_ms'].append(res.timings['solve_ms'])
            out[name]['iters'].append(res.iterations)
            out[name]['obj'].append(res.objective)
    d, p = out['dense'], out['patterned']
    med = statistics.median
    held = int(problem.modes.contact.sum())
    return dict(
        task=task_path, modes=list(modes), robot=model.name, iterations=len(d['solve_ms']),
        held=held, intervals_contacts=int(problem.modes.contact.size),
        nnz_dense=int(subs['dense'].nnz), nnz_patterned=int(subs['patterned'].nnz),
        size=list(subs['dense'].size),
        solve_ms=dict(dense=med(d['solve_ms']), patterned=med(p['solve_ms'])),
        solve_ms_all=dict(dense=d['solve_ms'], patterned=p['solve_ms']),
        ip_iterations=dict(dense=d['iters'], patterned=p['iters']),
        objective_rel_diff_max=max(abs(a - b) / max(1.0, abs(b))
                                   for a, b in zip(p['obj'], d['obj'])))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', nargs='+', default=['monopod', 'biped', 'half_cheetah'])
    ap.add_argument('--iterations', type=int, default=8)
    ap.add_argument('--nodes', type=int, default=15)
    ap.add_argument('--substeps', type=int, default=10)
    ap.add_argument('--fresh', action='store_true',
                    help='a fresh Clarabel solver per solve (set-up timed) instead of update')
    ap.add_argument('--stance', nargs='+', default=None, metavar='TASK=SUMMARY',
                    help="the refinement's stance rows instead: task files with the summary.json "
                         'whose refinement modes to hold')
    ap.add_argument('--json', default=None)
    args = ap.parse_args(argv)
    results = []
    if args.stance:
        for pair in args.stance:
            task_path, summary_path = pair.split('=', 1)
            r = run_stance(task_path, summary_path, args.iterations)
            results.append(r)
            print(f"{task_path} ({r['held']} of {r['intervals_contacts']} held): nnz "
                  f"{r['nnz_dense']} -> {r['nnz_patterned']}; Clarabel median "
                  f"{r['solve_ms']['dense']:.1f} -> {r['solve_ms']['patterned']:.1f} ms; IP its "
                  f"{r['ip_iterations']['dense']} / {r['ip_iterations']['patterned']}; max rel "
                  f"diff objective {r['objective_rel_diff_max']:.1e}", flush=True)
        if args.json:
            with open(args.json, 'w') as f:
                json.dump(dict(stance=results), f, indent=1)
        return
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
