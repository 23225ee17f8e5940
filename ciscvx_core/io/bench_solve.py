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
LITERAL = {'refine_after_stable': 0, 'homotopy_settle_px': 0.0}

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
    p.add_argument('--tasks', required=True,
                   help='comma-separated task files, e.g. config/monopod_reduced.yaml,...')
    p.add_argument('--json', required=True, help='the JSON file to write')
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
