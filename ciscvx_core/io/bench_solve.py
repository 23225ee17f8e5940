"""``python -m ciscvx_core bench-solve --tasks A.yaml,B.yaml --json FILE``: the solve benchmark.

Each task is solved twice in the same process: ``literal``, with the settings that were the
defaults before the speed rules (:data:`LITERAL`: Algorithm 1 with its numerical floor and clamp,
then the refinement once it converged), and ``default``, with today's defaults. Both read the
task file's own ``solver:`` overrides. A third run, ``warm``: the task with the goal's x moved
by +5 % (:func:`warm_task`), solved with the default settings from the ``default`` run's plan
(``warm_start.WarmStart``, as the planner's plan cache would start it); ``null`` when it was not
run (``--runs``) or the goal's x is free. Then, unless ``--no-preload``, the cold and warm
preload of each robot of the tasks (``pipeline.preload``), each in a fresh process: cold with
an empty temporary JAX cache (``CISCVX_CACHE_DIR``), warm a second process on the cache the
first one filled.

The JSON (other tools read it; the keys are a contract)::

    {"tasks": [{"task": "config/monopod_flat.yaml",
                "runs": {"literal": RUN, "default": RUN, "warm": RUN or null},
                "ratio_iterations": 0.0, "ratio_time": 0.0}],
     "preload": {"monopod": {"cold_s": 0.0, "warm_s": 0.0}},
     "literal_settings": {...}, "notes": [...]}

    RUN = {"status": "converged", "valid": true, "iterations": 0,
           "iterations_by_phase": {"descent": 0, "tail": 0, "refine": 0},
           "solve_time_s": 0.0, "compile_time_s": 0.0, "torque_cost": 0.0,
           "verification": {...}}

The ratios are ``default`` over ``literal`` (iterations, solve_time_s).
"""
import json
import os
import subprocess
import sys
import tempfile

#: The overrides that turn today's defaults back into the literal method (the defaults on
#: ``main`` before issue 17's rules): one entry per speed rule that is on by default.
LITERAL = {'refine_after_stable': 0, 'homotopy_settle_px': 0.0, 'refine_prox_growth': 1.0,
           'restart_start_stall': 0, 'refine_pair_share': 0.0, 'refine_penalty_stall': 0,
           'refine_tail_ep': 1.0, 'nonfinite_retries': 0}

#: the warm run's goal: x moved by this fraction of itself
WARM_GOAL_SHIFT = 0.05
WARM_NOTE = ("runs.warm: the task with the goal's x moved by +5 %, solved with the default "
             "settings warm-started from the default run's plan (ciscvx_core.warm_start, as "
             "the planner's plan cache does); null when not run or the goal's x is free")
RUN_NAMES = ('literal', 'default', 'warm')
PRELOAD_NOTE = ('preload: seconds of pipeline.preload(robot) (every kernel of a solve, flat '
                'and sinusoid terrain, the default settings) in a fresh process; cold_s with an '
                'empty temporary JAX cache (CISCVX_CACHE_DIR), warm_s in a second fresh process '
                'on the cache the first one filled')

_PRELOAD_SCRIPT = ('import json, sys, time; import ciscvx_core; '
                   'from ciscvx_core.pipeline import preload; t0 = time.perf_counter(); '
                   'preload(sys.argv[1]); print(json.dumps(time.perf_counter() - t0))')


def add_arguments(p):
    p.add_argument('--tasks', default='',
                   help='comma-separated task files, e.g. config/monopod_reduced.yaml,... '
                   '(required unless --sweep)')
    p.add_argument('--json', required=True, help='the JSON file to write')
    add_sweep_arguments(p)
    p.add_argument('--runs', default='literal,default,warm',
                   help='which solves to run per task (default: literal,default,warm; warm '
                   'needs default)')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a setting of the default run (experiments; repeatable)')
    p.add_argument('--no-preload', action='store_true', help='skip the preload measurement')
    p.add_argument('--out', default='', help='also write each run\'s summary.json under '
                   'OUT/<task>/<run>/')


def run_record(result):
    """The ``RUN`` dict of a ``pipeline.SolveResult``."""
    return dict(status=str(result.status), valid=bool(result.valid),
                iterations=int(result.iterations),
                iterations_by_phase=dict(result.profile.iterations_by_phase),
                solve_time_s=float(result.solve_time_s),
                compile_time_s=float(result.compile_time_s),
                torque_cost=float(result.torque_cost),
                verification=result.verification.as_dict())


def warm_task(task, model, shift=WARM_GOAL_SHIFT):
    """``task`` with its goal's x (the root x slide, ``qpos[root_qposadr[0]]``) moved by
    ``shift`` of itself; None when that coordinate is free (NaN)."""
    import dataclasses

    import numpy as np
    goal = np.array(task.goal_qpos, dtype=float)
    i = int(model.root_qposadr[0])
    if np.isnan(goal[i]):
        return None
    goal[i] *= 1.0 + shift
    return dataclasses.replace(task, goal_qpos=goal, name=f'{task.name}+{shift:.0%}x')


def ratios(literal, default):
    """``(ratio_iterations, ratio_time)``: default over literal (None when one is missing)."""
    if not literal or not default:
        return None, None
    return (default['iterations'] / literal['iterations'],
            default['solve_time_s'] / literal['solve_time_s'])


def preload_seconds(robot, python=sys.executable):
    """``{'cold_s', 'warm_s'}`` of ``pipeline.preload(robot)``, each in a fresh process (cold:
    an empty temporary JAX cache; warm: a second process on that filled cache)."""
    out = {}
    with tempfile.TemporaryDirectory(prefix='ciscvx_jax_') as cache:
        env = dict(os.environ, CISCVX_CACHE_DIR=cache)
        for key in ('cold_s', 'warm_s'):
            proc = subprocess.run([python, '-c', _PRELOAD_SCRIPT, robot], env=env,
                                  capture_output=True, text=True, check=True)
            out[key] = float(json.loads(proc.stdout.strip().splitlines()[-1]))
    return out


def _summary_line(name, rec):
    by = rec['iterations_by_phase']
    return (f'  {name:8s} {rec["status"]:20s} {rec["iterations"]:5d} iterations ('
            f'{by["descent"]} + {by["tail"]} + {by["refine"]}), {rec["solve_time_s"]:7.1f} s, '
            f'torque {rec["torque_cost"]:.5g}, verified {rec["verification"]["passed"]}')


def run(args):
    if args.sweep:
        return run_sweep(args)
    if not args.tasks:
        print('bench-solve: --tasks is required (or --sweep)', file=sys.stderr)
        return 2
    from ..pipeline import robot_model, solve
    from .outputs import write_outputs
    from .solve_command import parse_overrides
    from .tasks import load_task_file
    names = [r.strip() for r in args.runs.split(',') if r.strip()]
    unknown = sorted(set(names) - set(RUN_NAMES))
    if unknown:
        print(f'bench-solve: unknown run(s) {", ".join(unknown)} ({", ".join(RUN_NAMES)})',
              file=sys.stderr)
        return 2
    if 'warm' in names and 'default' not in names:
        print('bench-solve: the warm run starts from the default run\'s plan: add default',
              file=sys.stderr)
        return 2
    names = [n for n in RUN_NAMES if n in names]        # warm after default
    overrides = parse_overrides(args.set)
    tasks, robots = [], []
    notes = [WARM_NOTE] + ([] if args.no_preload else [PRELOAD_NOTE])
    if overrides:
        notes.append(f'default run with --set {overrides}')
    doc = dict(tasks=tasks, preload={}, literal_settings=dict(LITERAL), notes=notes)
    for path in [t.strip() for t in args.tasks.split(',') if t.strip()]:
        task, settings, model = load_task_file(path, robot_model)
        if model.name not in robots:
            robots.append(model.name)
        runs = {'literal': None, 'default': None, 'warm': None}
        print(f'bench-solve: {path}', flush=True)
        plans = {}
        for name in names:
            s = settings.replace(**(LITERAL if name == 'literal' else overrides))
            if name == 'warm':
                from ..warm_start import WarmStart
                moved = warm_task(task, model)
                if moved is None:
                    continue
                result = solve(moved, s, model=model,
                               warm_start=WarmStart('default', plans['default']))
            else:
                result = solve(task, s, model=model)
            plans[name] = result.plan
            runs[name] = run_record(result)
            print(_summary_line(name, runs[name]), flush=True)
            if args.out:
                stem = os.path.splitext(os.path.basename(path))[0]
                write_outputs(result, os.path.join(args.out, stem, name), figures=False)
        r_it, r_t = ratios(runs['literal'], runs['default'])
        tasks.append(dict(task=path, runs=runs, ratio_iterations=r_it, ratio_time=r_t))
        if r_it is not None:
            print(f'  default / literal: iterations {r_it:.3f}, time {r_t:.3f}', flush=True)
        _write(args.json, doc)                  # after each task: a later failure keeps it
    if not args.no_preload:
        for robot in robots:
            try:
                doc['preload'][robot] = preload_seconds(robot)
            except (subprocess.CalledProcessError, ValueError) as exc:
                err = getattr(exc, 'stderr', '') or str(exc)
                print(f'bench-solve: preload {robot} failed: {err.strip()[-400:]}',
                      file=sys.stderr)
                doc['notes'].append(f'preload of {robot} failed')
                continue
            p = doc['preload'][robot]
            print(f'bench-solve: preload {robot}: cold {p["cold_s"]:.1f} s, '
                  f'warm {p["warm_s"]:.1f} s', flush=True)
        _write(args.json, doc)
    print(f'bench-solve: wrote {args.json}')
    return 0


def _write(path, doc):
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    with open(path, 'w') as f:
        json.dump(doc, f, indent=2)


# ------------------------------------------------------------------------------------------------
# --sweep: convergence on goals no one tuned for (issue 17, point 3)
# ------------------------------------------------------------------------------------------------
#: robot -> (base task file, ((parameter, values), ...)): the sweep's grid is the product of
#: the values. ``goal_x``: the goal's root x (m); ``seed``: ``solver.seed`` (the contact forces
#: and impulses of the naive start); ``amplitude``: the sinusoid's amplitude (m).
SWEEP_GRID = {
    'monopod': ('config/monopod_flat.yaml',
                (('goal_x', (0.3, 0.6, 0.9, 1.2, 1.5)), ('seed', (0, 1, 2, 3, 4)))),
    'biped': ('config/biped_sinusoid.yaml',
              (('goal_x', (0.6, 1.0, 1.4)), ('amplitude', (0.03, 0.06)))),
}
SWEEP_STATUS_EXCEPTION = 'exception'
SWEEP_NOTE = ('sweep: each row one solve with the default settings (and --set, if any) of its '
              'base task file with params applied: goal_x the goal root x, seed solver.seed, '
              'amplitude the terrain amplitude; converged_fraction = rows converged (verified) '
              '/ rows')


def add_sweep_arguments(p):
    p.add_argument('--sweep', action='store_true',
                   help='solve the grid of goals of SWEEP_GRID instead of --tasks, and write '
                   '{"sweep": [rows], "converged_fraction"} (after every goal)')
    p.add_argument('--sweep-robots', default=','.join(SWEEP_GRID),
                   help=f'with --sweep: the robots of the grid to solve (default: '
                   f'{",".join(SWEEP_GRID)})')
    p.add_argument('--sweep-only', action='append', default=[], metavar='NAME=VALUE',
                   help='with --sweep: keep only the goals whose parameter NAME is one of '
                   'the comma-separated VALUEs (repeatable; e.g. goal_x=1.2,1.5)')
    p.add_argument('--sweep-keep', action='store_true',
                   help='with --sweep: keep the rows of an existing --json file that this run '
                   'does not solve (run the robots separately into one file)')


def sweep_grid(robots=None, only=()):
    """The sweep's goals: a list of ``(task file, params)``, ``params`` an ordered
    ``{name: value}`` (the product of the axes of :data:`SWEEP_GRID`, robot by robot).

    ``robots``: names of :data:`SWEEP_GRID` (default all; an unknown one raises ValueError);
    ``only``: ``(name, values)`` pairs; a goal is kept when, for each pair, its parameter
    ``name`` is one of ``values`` (compared as floats; a single value is a 1-tuple).
    """
    import itertools
    robots = list(SWEEP_GRID) if robots is None else list(robots)
    unknown = [r for r in robots if r not in SWEEP_GRID]
    if unknown:
        raise ValueError(f'unknown sweep robot(s) {", ".join(unknown)} '
                         f'(known: {", ".join(SWEEP_GRID)})')
    goals = []
    for robot in robots:
        path, axes = SWEEP_GRID[robot]
        names = [name for name, _ in axes]
        for values in itertools.product(*(v for _, v in axes)):
            params = dict(zip(names, values))
            if all(name in params and float(params[name]) in [float(v) for v in vs]
                   for name, vs in only):
                goals.append((path, params))
    return goals


def sweep_task_dict(d, params):
    """A copy of task mapping ``d`` (a task file's YAML) with the sweep ``params`` applied."""
    import copy
    d = copy.deepcopy(d)
    for name, value in params.items():
        if name == 'goal_x':
            d['goal']['qpos'][0] = float(value)
        elif name == 'seed':
            d['solver'] = dict(d.get('solver') or {}, seed=int(value))
        elif name == 'amplitude':
            d['terrain'] = dict(d.get('terrain') or {}, amplitude=float(value))
        else:
            raise ValueError(f'unknown sweep parameter {name!r} (goal_x, seed, amplitude)')
    suffix = '_'.join(f'{k}{v:g}' for k, v in params.items())
    d['name'] = f'{d.get("name", "task")}_{suffix}'[:60]
    return d


def start_on_terrain(d, model):
    """Task mapping ``d`` with its initial ``rootz`` moved (up or down) so that the lowest
    contact point of the start lies on its terrain: a sweep over the amplitude keeps the
    base task's standing start, feet on the surface, instead of in the air or below it."""
    import numpy as np
    from .. import dynamics as dyn
    from ..dynamics.terrain import Terrain
    t = dict(d.get('terrain') or {})
    if t.get('type', t.get('kind')) != 'sinusoid':
        return d
    terrain = Terrain('sinusoid', float(t['amplitude']), float(t['wavelength']))
    qpos = np.array(d['initial']['qpos'], dtype=float)
    q, v = dyn.from_mujoco(model, qpos, np.zeros(model.nv_mj))
    p = np.asarray(dyn.contact_kinematics(model, terrain, q, v).p)
    gap = np.asarray(dyn.height(terrain, p[:, 0])) - p[:, 1]
    qpos[model.root_qposadr[1]] += float(np.max(gap))
    d = dict(d, initial=dict(d['initial'], qpos=[float(x) for x in qpos]))
    return d


def sweep_row(path, params, result):
    """One row of ``sweep``: the issue's keys (task, params, status, iterations,
    solve_time_s) and what says why a goal failed (the last iterate's J_ep, δ and worst row,
    the verification's report, the refinement's outcome, the early stops and
    :func:`failure_diagnosis` of Algorithm 1's end)."""
    from .outputs import history_rows
    last = result.history[-1] if result.history else None
    return dict(task=path, params=dict(params), status=str(result.status),
                iterations=int(result.iterations), solve_time_s=float(result.solve_time_s),
                valid=bool(result.valid),
                iterations_by_phase=dict(result.profile.iterations_by_phase),
                torque_cost=float(result.torque_cost),
                final_time_s=float(result.final_time_s),
                verification_passed=bool(result.verification.passed),
                J_ep=float(result.J_ep), delta=float(result.delta),
                worst_row=last.worst_row if last is not None else '',
                message=str(result.message)[:400],
                verification_report=str(result.verification.report),
                refinement=(None if result.refinement is None else
                            dict(status=str(result.refinement.status),
                                 used=bool(result.refinement.used))),
                early_stops=[dict(s) for s in result.profile.early_stops],
                algorithm1_end=failure_diagnosis(history_rows(result),
                                                 result.settings.eps_ep))


#: iterations of Algorithm 1 at the end of a solve that :func:`failure_diagnosis` reads
DIAGNOSIS_WINDOW = 100


def failure_diagnosis(history, eps_ep, window=DIAGNOSIS_WINDOW):
    """How Algorithm 1 ended, from ``summary.json``'s ``history`` (dicts with phase, J_px,
    J_ep, violation, worst_row): the medians of J_px, J_ep and the violation over its last
    ``window`` iterations (the refinement's left out) and the most frequent worst row there,
    and ``mode``:

    * ``cycle``: J_ep <= eps_ep while the violation at the linearization points stays 10x
      above it and eps_ep (the steps claim the rows, the next point breaks them again);
    * ``stall``: J_ep > eps_ep (the linearized rows are not met at the iterate);
    * ``settled``: neither.
    """
    import collections
    import statistics
    rows = [r for r in history if r.get('phase') != 'refine'][-window:]
    if not rows:
        return {}
    med = {k: statistics.median(float(r[k]) for r in rows) for k in ('J_px', 'J_ep',
                                                                     'violation')}
    worst = collections.Counter(r.get('worst_row', '') for r in rows).most_common(1)[0][0]
    if med['J_ep'] > eps_ep:
        mode = 'stall'
    elif med['violation'] > 10.0 * max(med['J_ep'], eps_ep):
        mode = 'cycle'
    else:
        mode = 'settled'
    return dict(mode=mode, window=len(rows), median_J_px=med['J_px'],
                median_J_ep=med['J_ep'], median_violation=med['violation'],
                worst_row=worst)


def exception_row(path, params, exc):
    """The row of a goal whose solve raised: status ``exception``, the error as message."""
    return dict(task=path, params=dict(params), status=SWEEP_STATUS_EXCEPTION, iterations=0,
                solve_time_s=0.0, valid=False,
                message=f'{type(exc).__name__}: {exc}'[:400])


def sweep_doc(rows, notes=()):
    """``{"sweep": rows, "converged_fraction", "notes"}``."""
    n = sum(r['status'] == 'converged' for r in rows)
    return dict(sweep=list(rows), converged_fraction=(n / len(rows)) if rows else None,
                notes=list(notes))


def _task_path(path):
    """``path`` as given when it exists, else relative to the repository of this package
    (the grid's files are ``config/...`` of the repository)."""
    if os.path.exists(path):
        return path
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return os.path.join(repo, path)


def _same_goal(a, b):
    return a['task'] == b['task'] and a['params'] == b['params']


def run_sweep(args):
    import yaml
    from ..pipeline import robot_model, solve
    from .outputs import write_outputs
    from .solve_command import parse_overrides
    from .tasks import task_from_dict
    try:
        only = [(k, tuple(float(x) for x in v.split(',')))
                for k, v in (item.split('=', 1) for item in args.sweep_only)]
        goals = sweep_grid([r.strip() for r in args.sweep_robots.split(',') if r.strip()],
                           only)
    except ValueError as exc:
        print(f'bench-solve --sweep: {exc}', file=sys.stderr)
        return 2
    overrides = parse_overrides(args.set)
    notes = [SWEEP_NOTE] + ([f'with --set {overrides}'] if overrides else [])
    kept = []
    if args.sweep_keep and os.path.exists(args.json):
        with open(args.json) as f:
            kept = json.load(f).get('sweep', [])
    kept = [r for r in kept if not any(_same_goal(r, dict(task=p, params=q)) for p, q in goals)]
    rows = []
    for path, params in goals:
        label = ', '.join(f'{k}={v:g}' for k, v in params.items())
        try:
            with open(_task_path(path)) as f:
                d = sweep_task_dict(yaml.safe_load(f), params)
            if 'amplitude' in params:
                d = start_on_terrain(d, robot_model(d['robot']))
            task, settings, model = task_from_dict(d, robot_model)
            result = solve(task, settings.replace(**overrides), model=model)
            row = sweep_row(path, params, result)
            if args.out:
                write_outputs(result, os.path.join(args.out, d['name']), figures=False)
        except Exception as exc:          # a goal that raises is a row, not the end of the sweep
            row = exception_row(path, params, exc)
        rows.append(row)
        print(f'bench-solve --sweep: {path} {label}: {row["status"]}, {row["iterations"]} '
              f'iterations, {row["solve_time_s"]:.1f} s {row.get("worst_row", "")}', flush=True)
        _write(args.json, sweep_doc(kept + rows, notes))
    doc = sweep_doc(kept + rows, notes)
    _write(args.json, doc)
    print(f'bench-solve --sweep: converged {doc["converged_fraction"]}; wrote {args.json}')
    return 0
