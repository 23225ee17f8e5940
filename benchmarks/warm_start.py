"""The measurements behind the warm start (docs/solver.md, "Warm starts").

    python -m benchmarks.warm_start --task config/monopod_reduced.yaml \
        --json benchmarks/results/warm_start.json

Solves the task naively (its ``default`` plan), then, for each goal shift (the goal's x moved by
+5 %, +25 %, +50 %), the moved task naively and warm-started from that plan, one row each. For
the +5 % goal it also compares the ways a warm start can enter the solve
(``warm_start.HOWS``: the stored iterate or the plan as a ``ReferenceMotion``, from δ_0 or into
Algorithm 1's tail) and the tail entry's two numbers (δ_0 / δ_min and the stable-mode count
before the refinement). All in one process: the kernels are compiled by the first solve.
"""
import argparse
import json
import os
import subprocess
import sys

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from ciscvx_core import warm_start as ws
from ciscvx_core.io.bench_solve import run_record, warm_task
from ciscvx_core.io.tasks import load_task_file
from ciscvx_core.pipeline import robot_model, solve

SHIFTS = (0.05, 0.25, 0.5)
ENTRIES = ((2.0, 1), (2.0, 3), (2.0, 20), (5.0, 1), (5.0, 3), (5.0, 20))


def _uptime():
    try:
        return subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()
    except OSError:
        return ''


def _row(name, result, **extra):
    rec = dict(run_record(result), name=name, warm_start=result.warm_start, **extra)
    by = rec['iterations_by_phase']
    print(f'  {name:34s} {rec["status"]:12s} {rec["iterations"]:4d} iterations ({by["descent"]}'
          f' + {by["tail"]} + {by["refine"]}), {rec["solve_time_s"]:6.2f} s, torque '
          f'{rec["torque_cost"]:.5g}, verified {rec["verification"]["passed"]}', flush=True)
    return rec


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--task', default='config/monopod_reduced.yaml')
    p.add_argument('--json', required=True)
    args = p.parse_args(argv)
    task, settings, model = load_task_file(args.task, robot_model)
    doc = dict(command='python -m benchmarks.warm_start ' + ' '.join(argv or sys.argv[1:]),
               task=args.task, load_start=_uptime(),
               warm_entry=dict(how='iterate-tail', delta_ratio=ws.WARM_DELTA_RATIO,
                               refine_after_stable=ws.WARM_REFINE_AFTER_STABLE))
    print(f'warm_start: {args.task}', flush=True)
    base = solve(task, settings, model=model)
    doc['base'] = _row('default (naive, the plan warm starts use)', base)
    warm = ws.WarmStart('default', base.plan)
    doc['shifts'] = []
    for shift in SHIFTS:
        moved = warm_task(task, model, shift)
        naive = _row(f'+{shift:.0%} naive', solve(moved, settings, model=model))
        hot = _row(f'+{shift:.0%} warm', solve(moved, settings, model=model, warm_start=warm))
        doc['shifts'].append(dict(shift=shift, goal_x=float(moved.goal_qpos[0]), naive=naive,
                                  warm=hot, ratio_iterations=hot['iterations']
                                  / naive['iterations'],
                                  torque_change=hot['torque_cost'] / naive['torque_cost'] - 1))
    moved = warm_task(task, model, SHIFTS[0])
    naive = doc['shifts'][0]['naive']
    doc['hows'] = []
    for how in ws.HOWS:
        r = _row(f'+5% {how}', solve(moved, settings, model=model,
                                     warm_start=ws.WarmStart('default', base.plan, how=how)))
        doc['hows'].append(dict(r, how=how, torque_change=r['torque_cost']
                                / naive['torque_cost'] - 1))
    doc['entries'] = []
    chosen = (ws.WARM_DELTA_RATIO, ws.WARM_REFINE_AFTER_STABLE)
    try:
        for ratio, k in ENTRIES:
            ws.WARM_DELTA_RATIO, ws.WARM_REFINE_AFTER_STABLE = ratio, k
            r = _row(f'+5% iterate-tail δ0={ratio:g}δmin k={k}',
                     solve(moved, settings, model=model, warm_start=warm))
            doc['entries'].append(dict(r, delta_ratio=ratio, refine_after_stable=k,
                                       torque_change=r['torque_cost'] / naive['torque_cost'] - 1))
    finally:
        ws.WARM_DELTA_RATIO, ws.WARM_REFINE_AFTER_STABLE = chosen
    doc['load_end'] = _uptime()
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, 'w') as f:
        json.dump(doc, f, indent=2)
    print(f'warm_start: wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
