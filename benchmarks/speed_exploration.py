"""The measurements behind issue 17's speed rules (docs/solver.md, "Speed").

    python -m benchmarks.speed_exploration trace TASK.yaml OUT
        the literal Algorithm 1 step by step: per iteration δ, rule, J_px, J_ep, cost and the
        contact modes read from the iterate (modes.mode_fix); OUT.json, and the iterates OUT.npz
    python -m benchmarks.speed_exploration refine-from TASK.yaml OUT 260,300,...
        the mode-fixed refinement (at δ_min) started from those iterates of the trace: its
        status, iterations, torque cost and verification, one line each

The rules' own runs are ``python -m ciscvx_core bench-solve --runs default --set NAME=VALUE``.
"""
import argparse
import json
import time

import numpy as np

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from ciscvx_core import scp
from ciscvx_core.io.bench_solve import LITERAL
from ciscvx_core.io.tasks import load_task_file
from ciscvx_core.pipeline import build_problem, robot_model
from ciscvx_core.transcription.modes import mode_fix
from ciscvx_core.transcription.trajectory import verify


def _load(task_file):
    task, settings, model = load_task_file(task_file, robot_model)
    settings = settings.replace(**LITERAL)
    return task, settings, model, build_problem(task, settings, model)


def trace(task_file, out):
    task, settings, model, problem = _load(task_file)
    z0 = problem.initial_guess()
    problem.warmup(z0)
    state = scp.init(problem, z0, settings.scp())
    rows, zs = [], []
    while not state.done:
        state = scp.step(problem, state)
        r = state.records[-1]
        fix = mode_fix(problem, problem.layout.unpack(state.z), settings.refine_min_load)
        rows.append(dict(it=r.iteration, delta=r.delta, dn=r.delta_next, rule=r.rule,
                         J_px=r.J_px, J_ep=r.J_ep, cost=r.cost, modes=fix.describe()))
        zs.append(np.array(state.z))
    print(state.status, state.message)
    np.savez(out + '.npz', z=np.array(zs))
    with open(out + '.json', 'w') as f:
        json.dump(rows, f)


def refine_from(task_file, out, iterations):
    task, settings, model, problem = _load(task_file)
    zs = np.load(out + '.npz')['z']
    with open(out + '.json') as f:
        rows = json.load(f)
    s = settings
    for it in iterations:
        z = zs[it - 1]
        fix = mode_fix(problem, problem.layout.unpack(z), s.refine_min_load)
        rp = build_problem(task, s, model, modes=fix)
        rp.warmup(z)
        ps = s.scp().replace(delta0=min(rows[it - 1]['dn'], s.delta_min), fixed_delta=True,
                             max_iterations=int(s.refine_max_iterations),
                             eps_px=float(s.refine_eps_px or s.eps_px))
        t0 = time.perf_counter()
        res = scp.solve(rp, z, ps)
        dt = time.perf_counter() - t0
        sol = problem.layout.unpack(res.z)
        ver = verify(problem, sol)
        y = sol['Xm'][-1, problem.aug.cost] - sol['Xp'][0, problem.aug.cost]
        torque = float(y * problem.scales.cost * problem.scales.t_nominal)
        print(f'from {it} (delta {rows[it - 1]["delta"]:.3g}): {res.status} {res.iterations} it '
              f'{dt:.1f} s torque {torque:.5f} verified {ver.passed} modes {fix.describe()}',
              flush=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    sub = p.add_subparsers(dest='what', required=True)
    t = sub.add_parser('trace')
    t.add_argument('task')
    t.add_argument('out')
    r = sub.add_parser('refine-from')
    r.add_argument('task')
    r.add_argument('out')
    r.add_argument('iterations')
    args = p.parse_args(argv)
    if args.what == 'trace':
        trace(args.task, args.out)
    else:
        refine_from(args.task, args.out, [int(v) for v in args.iterations.split(',')])


if __name__ == '__main__':
    main()
