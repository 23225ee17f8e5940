"""Does a plan with a minimum swing clearance track better in MuJoCo? (docs/tracking.md, "Swing
clearance")

    python -m benchmarks.swing_clearance --json benchmarks/results/swing_clearance.json \
        [--tasks config/monopod_reduced.yaml config/monopod_flat.yaml] [--clearances 0 0.01 0.02]

For each task and each ``swing_clearance`` h (0 = off, the shipped problem), in one process: the
solve (status, valid, iterations, seconds, torque cost, verification), the plan's clearance
figures (:func:`plan_clearance`, with the ``swing_speed`` v̄ of the settings whatever h is, so
that h = 0 is measured the same way), and, for a valid plan, its tracking in MuJoCo with the
default controller exactly as ``python -m ciscvx_core track --plan solution.npz`` does it (the
plan written with ``write_outputs``, read back with ``track_command.load_plan``, run by
``track_command.track_plan``): final and max root error, torque ratio executed / planned.
"""
import argparse
import json
import os
import sys

import numpy as np

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from benchmarks.bench_library import uptime
from ciscvx_core.control.replay import DEFAULT_MODE
from ciscvx_core.control.track_command import load_plan, track_plan
from ciscvx_core.io.bench_solve import run_record
from ciscvx_core.io.outputs import write_outputs
from ciscvx_core.io.tasks import load_task_file
from ciscvx_core.pipeline import robot_model, solve

TASKS = ('config/monopod_reduced.yaml', 'config/monopod_flat.yaml')
CLEARANCES = (0.0, 0.01, 0.02)
LOW = 5e-3          # m: "near the ground" for the scuffing speed
LOADED = 0.01       # times m g: a contact carrying more is in stance


def plan_clearance(plan, speed, weight):
    """Clearance figures of a plan (m, m/s) with v̄ = ``speed`` and m g = ``weight`` (N).

    A fine-grid point of contact i is *in flight* when the plan's mode of its interval is 0
    (``contact_mode``) and its normal force is below ``LOADED`` m g. Returns
    ``min_flight_clearance_m`` (lowest sd in flight: ~0 at every lift-off and touchdown by
    construction), ``flight_apex_min_m`` (the highest sd of each flight phase, the lowest of
    them), ``min_fast_clearance_m`` (lowest sd of an unloaded point moving along the terrain
    at ``|vᵗ| ≥ v̄``; None when none does), ``max_scuff_speed_m_s`` (largest ``|vᵗ|`` of an
    unloaded point less than ``LOW`` above the terrain) and ``flight_phases``.
    """
    t, t_nodes = np.asarray(plan.t), np.asarray(plan.t_nodes)
    sd, vt = np.asarray(plan.sd), np.asarray(plan.contact_vt)
    fn = np.asarray(plan.contact_force)[:, :, 1]
    k = np.clip(np.searchsorted(t_nodes, t, side='right') - 1, 0, len(t_nodes) - 2)
    unloaded = fn < LOADED * weight
    flight = (np.asarray(plan.contact_mode)[k] == 0) & unloaded
    apex = []
    for i in range(sd.shape[1]):
        f = flight[:, i].astype(int)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], f, [0]])))
        apex += [float(sd[a:b, i].max()) for a, b in zip(edges[::2], edges[1::2])]
    fast = unloaded & (np.abs(vt) >= speed)
    low = unloaded & (sd < LOW)
    return dict(min_flight_clearance_m=float(sd[flight].min()) if flight.any() else None,
                flight_apex_min_m=min(apex) if apex else None,
                min_fast_clearance_m=float(sd[fast].min()) if fast.any() else None,
                max_scuff_speed_m_s=float(np.abs(vt)[low].max()) if low.any() else 0.0,
                flight_phases=len(apex))


def _write(path, doc):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as f:
        json.dump(doc, f, indent=1, default=float)
        f.write('\n')


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--json', required=True)
    p.add_argument('--tasks', nargs='+', default=list(TASKS))
    p.add_argument('--clearances', nargs='+', type=float, default=list(CLEARANCES))
    p.add_argument('--out', default=os.path.join('out', 'swing_clearance'),
                   help='where the plans are written for tracking')
    args = p.parse_args(argv)
    doc = dict(command='python -m benchmarks.swing_clearance ' + ' '.join(
        argv if argv is not None else sys.argv[1:]), mode=DEFAULT_MODE, load_start=uptime(),
        rows=[])
    for task_path in args.tasks:
        task, settings, model = load_task_file(task_path, robot_model)
        weight = float(np.sum(model.link_mass)) * float(np.linalg.norm(model.gravity))
        name = os.path.splitext(os.path.basename(task_path))[0]
        for h in args.clearances:
            s = settings.replace(swing_clearance=h)
            result = solve(task, s, model=model)
            rec = dict(task=task_path, swing_clearance=h, swing_speed=s.swing_speed,
                       **run_record(result),
                       **plan_clearance(result.plan, s.swing_speed, weight))
            print(f'{name} h={h:g}: {rec["status"]} valid {rec["valid"]}, '
                  f'{rec["iterations"]} iterations, {rec["solve_time_s"]:.1f} s, torque '
                  f'{rec["torque_cost"]:.4g}, apex {rec["flight_apex_min_m"]}, fast '
                  f'clearance {rec["min_fast_clearance_m"]}, scuff speed '
                  f'{rec["max_scuff_speed_m_s"]:.3f} m/s', flush=True)
            if result.valid:
                out = os.path.join(args.out, name, f'h{h:g}')
                write_outputs(result, out, figures=False)
                plan, mj = load_plan(os.path.join(out, 'solution.npz'))
                row = track_plan(mj, plan, DEFAULT_MODE)
                rec['track'] = {k: row[k] for k in (
                    'final_root_error_m', 'max_root_error_m', 'torque_executed',
                    'torque_planned', 'torque_ratio', 'fell', 'diverged')}
                print(f'  track {DEFAULT_MODE}: final root error {row["final_root_error_m"]:.4f}'
                      f' m, max {row["max_root_error_m"]:.4f} m, torque ratio '
                      f'{row["torque_ratio"]:.3f}, fell {row["fell"]}', flush=True)
            else:
                rec['track'] = None
            doc['rows'].append(rec)
            doc['load_end'] = uptime()
            _write(args.json, doc)          # after every row: a partial run keeps its rows
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
