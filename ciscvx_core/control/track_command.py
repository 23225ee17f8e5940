"""``python -m ciscvx_core track`` and ``track-bench``: a plan replayed in MuJoCo with a tracking
controller, without ROS (the tracker node runs the same :func:`track_plan`).

``track --plan DIR/solution.npz [--mode MODE] [--json FILE]`` prints and writes one row of
:data:`TRACK_FIELDS`; ``track-bench --json FILE`` solves (or, with ``--plans DIR``, loads
``DIR/<task name>/solution.npz``) each shipped task and tracks it with each mode, and writes
``{"rows": [{"task": ..., "mode": ..., <TRACK_FIELDS>...}], ...}``.
"""
import json
import os
import platform
import time

import numpy as np

from .replay import DEFAULT_MODE, MODES, ReplaySim

#: The fields of one tracking row (issue 18), in order; the JSON rows carry more after them.
TRACK_FIELDS = ('mode', 'final_root_error_m', 'max_root_error_m', 'final_pitch_error_rad',
                'joint_rms_rad', 'torque_executed', 'torque_planned', 'fell', 'gain_time_s')

#: The tasks of ``track-bench`` (the shipped task files).
BENCH_TASKS = ('config/monopod_reduced.yaml', 'config/monopod_flat.yaml',
               'config/biped_sinusoid.yaml')
BENCH_MODES = ('mpc', 'tvlqr', 'pd', 'feedforward')


def fell(sim):
    """The robot fell: a body other than a contact's own body (and its parent chain up to but
    not including the root) touches the ground, or the root is below a quarter of its planned
    height above the ground."""
    m, d = sim.model, sim.data
    allowed = set(sim.contact_bodies)
    for g1, g2 in zip(np.asarray(d.contact.geom1[:d.ncon]).tolist(),
                      np.asarray(d.contact.geom2[:d.ncon]).tolist()):
        if g1 in sim.world_geoms or g2 in sim.world_geoms:
            other = g2 if g1 in sim.world_geoms else g1
            if int(m.geom_bodyid[other]) not in allowed:
                return True
    z = sim.root.get('z')
    if z is not None:
        q_ref = sim.plan.at(d.time)[0]
        if d.qpos[z] - q_ref[z] < -0.5 * max(0.1, abs(q_ref[z]) + 0.5):
            return True
    return False


def track_plan(model, plan, mode=DEFAULT_MODE, **kwargs):
    """Replay ``plan`` on ``model`` with ``mode`` (:class:`ReplaySim`; ``kwargs`` go to it) to its
    end; returns the row: :data:`TRACK_FIELDS` then ``diverged`` (the reason, or ''),
    ``sim_time_s``, ``duration_s``, ``control_time_s``, ``control_ms_per_step``,
    ``real_time_ratio`` (controller wall time per simulated second: > 1 is slower than real
    time), ``torque_ratio`` (executed / planned), ``final_offset`` and ``steps``."""
    sim = ReplaySim(model, plan, mode, **kwargs)
    diverged, has_fallen = '', False
    while not sim.done():
        diverged = sim.step() or ''
        if diverged:
            break
        has_fallen = has_fallen or fell(sim)
    e = sim.errors()
    planned = sim.planned_torque_cost()
    steps = max(1, sim.step_index)
    row = dict(mode=mode, final_root_error_m=e['root_position'],
               max_root_error_m=sim.max_errors['root_position'],
               final_pitch_error_rad=e['root_pitch'], joint_rms_rad=sim.joint_rms_overall(),
               torque_executed=sim.torque_cost, torque_planned=planned,
               fell=bool(has_fallen or diverged), gain_time_s=sim.gain_time_s,
               diverged=diverged, sim_time_s=float(sim.data.time), duration_s=sim.duration,
               control_time_s=sim.control_time_s,
               control_ms_per_step=1e3 * sim.control_time_s / steps,
               real_time_ratio=sim.control_time_s / max(float(sim.data.time), 1e-12),
               torque_ratio=sim.torque_cost / planned if planned > 0 else None,
               final_offset=sim.final_offset(), steps=sim.step_index)
    return row


def row_text(row):
    """One line of a tracking row."""
    ratio = row.get('torque_ratio')
    return (f'{row["mode"]}: final root error {row["final_root_error_m"]:.4f} m (max '
            f'{row["max_root_error_m"]:.4f} m), final pitch error '
            f'{row["final_pitch_error_rad"]:.4f} rad, joint rms {row["joint_rms_rad"]:.4f} rad, '
            f'torque executed {row["torque_executed"]:.4g} / planned {row["torque_planned"]:.4g}'
            f' N²m²s' + (f' (×{ratio:.2f})' if ratio is not None else '')
            + f', fell {row["fell"]}, gains {row["gain_time_s"]:.3f} s, control '
            f'{row["control_ms_per_step"]:.3f} ms/step = {row["real_time_ratio"]:.2f}× real time'
            + (f'; DIVERGED: {row["diverged"]}' if row['diverged'] else ''))


def load_plan(path):
    """``(plan, model)`` of a ``solution.npz``: the plan and its MuJoCo model with its terrain."""
    from ..io.outputs import read_npz
    from .replay import resolve_mjcf
    from .terrain import model_for_plan
    plan = read_npz(path)
    return plan, model_for_plan(plan, resolve_mjcf(plan.mjcf_path, plan.robot))


def _machine():
    load = os.getloadavg() if hasattr(os, 'getloadavg') else (float('nan'),) * 3
    return dict(cpu_count=os.cpu_count(), load_average=[round(v, 2) for v in load],
                platform=platform.platform(), processor=platform.processor())


def _write(path, obj):
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    with open(path, 'w') as f:
        json.dump(obj, f, indent=1, default=float)
        f.write('\n')


# ------------------------------------------------------------------------------ commands
def add_arguments(p):
    p.add_argument('--plan', required=True, help='solution.npz of a solve')
    p.add_argument('--mode', default=DEFAULT_MODE, choices=MODES,
                   help=f'tracking controller (default {DEFAULT_MODE})')
    p.add_argument('--json', default='', help='write the row as JSON to this file')


def run(args):
    plan, model = load_plan(args.plan)
    row = track_plan(model, plan, args.mode)
    print(row_text(row))
    if args.json:
        _write(args.json, dict(row, plan=os.path.abspath(args.plan), machine=_machine()))
        print(f'wrote {args.json}')
    return 0


def bench_arguments(p):
    p.add_argument('--json', required=True, help='write the rows to this JSON file')
    p.add_argument('--plans', default='', help='load DIR/<task name>/solution.npz where it '
                   'exists instead of solving (a solve writes it there)')
    p.add_argument('--tasks', nargs='+', default=list(BENCH_TASKS), help='task files')
    p.add_argument('--modes', nargs='+', default=list(BENCH_MODES), choices=MODES,
                   help='tracking controllers')


def _bench_plan(task_path, plans_dir):
    """``solution.npz`` of a task: loaded from ``plans_dir/<name>/`` when there, else solved
    (and written there when ``plans_dir`` is given). Returns (path, solve seconds or None)."""
    from ..io.tasks import load_task_file
    from ..pipeline import robot_model
    task, settings, model = load_task_file(task_path, robot_model)
    name = os.path.splitext(os.path.basename(task_path))[0]
    out = os.path.join(plans_dir or os.path.join('out', 'track_bench'), name)
    path = os.path.join(out, 'solution.npz')
    if plans_dir and os.path.isfile(path):
        return path, None
    from ..io.outputs import write_outputs
    from ..pipeline import solve
    t0 = time.perf_counter()
    result = solve(task, settings, model=model)
    seconds = time.perf_counter() - t0
    write_outputs(result, out, figures=False)
    return path, seconds


def run_bench(args):
    from dataclasses import asdict
    from .ilqr import MPCConfig
    rows = []
    machine_start = _machine()
    for task_path in args.tasks:
        path, solve_s = _bench_plan(task_path, args.plans)
        plan, model = load_plan(path)
        for mode in args.modes:
            row = track_plan(model, plan, mode)
            print(f'{task_path} {row_text(row)}', flush=True)
            rows.append(dict(task=task_path, **row, plan=path, terrain=plan.terrain.kind
                             if plan.terrain is not None else 'flat', solve_s=solve_s))
    _write(args.json, dict(rows=rows, machine_start=machine_start, machine=_machine(),
                           mpc=asdict(MPCConfig())))
    print(f'wrote {args.json}')
    return 0
