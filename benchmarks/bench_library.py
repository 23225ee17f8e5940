"""Gait-library batches on this machine (issue 21's figures; a benchmark, not a test).

    python -m benchmarks.bench_library [--grid config/library_monopod.yaml] [--every K]
        [--json benchmarks/results/library.json] [--work out/bench_library]

Runs ``python -m ciscvx_core batch`` as a separate driver process, each time into a fresh
library folder, on the grid's goals (``--every K``: every K-th goal of the grid file only, the
same ids):

1. ``--workers 1`` and ``--workers 2``, one after the other: goals per hour (goals over the
   driver's wall time, Ray's start and every compile included) and their ratio; compile seconds
   per worker (``compile_time_s`` of each worker process's first goal);
2. the kill test (``--workers 2``): SIGTERM to the driver once half the goals have rows, then a
   rerun into the same folder: the done goals lost (rows before the kill that the rerun does
   not keep as they were; must be 0) and the goals solved twice (in flight at the kill, so
   started again by the rerun, plus any done goal solved again).

``--full-grid K`` then adds one batch of the whole grid file with ``K`` workers (``full_grid``).
The load average (``os.getloadavg``) is sampled every 5 s during each run: the machine is
shared, so the workers-2 figure is only as good as the cores that were free.
``--library-vs-naive LIBDIR --between X`` then adds ``library_vs_naive``: the grid's base task
with its varied key set to ``X`` (a value between two grid points), solved in this process from
the naive start and warm-started from the nearest valid entry of the library ``LIBDIR``
(``ciscvx_core.warm_start.warm_start_from_dir``, what ``solve --warm-start LIBDIR`` and the
planner's ``plan_library`` use): iterations, times, torque and verification of both.
"""
import argparse
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class LoadSampler:
    """The 1-minute load average every ``period`` s while running."""

    def __init__(self, period=5.0):
        self.period, self.samples = period, []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.samples.append(os.getloadavg()[0])
            self._stop.wait(self.period)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def summary(self):
        s = self.samples or [os.getloadavg()[0]]
        return dict(mean=sum(s) / len(s), max=max(s), samples=len(s))


def subgrid(grid_path, every, work):
    """A copy of the grid file with every ``every``-th value of its one varied key (absolute
    base path); returns its path and the values."""
    with open(grid_path) as f:
        d = yaml.safe_load(f)
    (key, values), = d['vary'].items()
    values = values[::every]
    from ciscvx_core.batch.grid import _resolve_base
    d = dict(d, base=os.path.abspath(_resolve_base(d['base'], grid_path)), vary={key: values})
    path = os.path.join(work, 'grid.yaml')
    with open(path, 'w') as f:
        yaml.safe_dump(d, f, sort_keys=False)
    return path, key, values


def batch_command(grid, out, workers):
    return [sys.executable, '-m', 'ciscvx_core', 'batch', '--grid', grid, '--out', out,
            '--workers', str(workers), '--no-progress']


def read_rows(out):
    try:
        with open(os.path.join(out, 'index.json')) as f:
            return json.load(f)['goals']
    except (OSError, ValueError, KeyError):
        return []


def run_driver(grid, out, workers, log, kill_at=None):
    """Run the batch driver; with ``kill_at``, SIGTERM it once the index has that many rows.
    Returns the run's figures."""
    t0 = time.perf_counter()
    killed_at = None
    with open(log, 'w') as f, LoadSampler() as load:
        f.write(f'# uptime: {uptime()}\n')
        f.flush()
        proc = subprocess.Popen(batch_command(grid, out, workers), cwd=REPO, stdout=f,
                                stderr=subprocess.STDOUT)
        while proc.poll() is None:
            if kill_at is not None and killed_at is None and len(read_rows(out)) >= kill_at:
                killed_at = time.perf_counter()
                proc.send_signal(signal.SIGTERM)
            time.sleep(0.5)
        rc = proc.returncode
    t_exit = time.perf_counter()
    wall = t_exit - t0
    with open(log) as f:
        text = f.read()
    dropped = re.search(r'(\d+) goal\(s\) in flight dropped', text)
    return dict(rc=rc, wall_s=wall, load=load.summary(), rows=read_rows(out),
                exit_after_sigterm_s=None if killed_at is None else t_exit - killed_at,
                in_flight_dropped=int(dropped.group(1)) if dropped else None)


def uptime():
    try:
        return subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()
    except OSError:
        return ' '.join(f'{x:.2f}' for x in os.getloadavg())


def write_with_uptime(doc, path):
    """Write ``doc`` to ``path`` as indented JSON, with the machine's ``uptime`` at the end
    (``uptime_end``): a benchmark's closing line."""
    doc['uptime_end'] = uptime()
    with open(path, 'w') as f:
        json.dump(doc, f, indent=1)


def throughput(run, workers):
    rows = run['rows']
    first = {r['worker']: r['compile_time_s'] for r in rows if r.get('worker_goal') == 1}
    valid = [r for r in rows if r['valid']]
    return dict(
        workers=workers, goals=len(rows), valid=len(valid), failed=len(rows) - len(valid),
        exit_code=run['rc'], wall_s=run['wall_s'],
        goals_per_hour=3600.0 * len(rows) / run['wall_s'],
        goal_wall_s_sum=sum(r['wall_time_s'] or 0.0 for r in rows),
        solve_s_sum=sum(r['solve_time_s'] or 0.0 for r in rows),
        iterations=[r['iterations'] for r in rows], status=[r['status'] for r in rows],
        compile_s_per_worker=first,
        compile_s_per_worker_mean=(sum(first.values()) / len(first) if first else None),
        compile_s_later_goals_max=max((r['compile_time_s'] or 0.0 for r in rows
                                       if (r.get('worker_goal') or 1) > 1), default=None),
        load=run['load'])


def kill_test(grid, work, workers, n_goals):
    out = os.path.join(work, 'kill')
    first = run_driver(grid, out, workers, os.path.join(work, 'kill_1.log'),
                       kill_at=max(1, n_goals // 2))
    before = {r['id']: r for r in first['rows']}
    stamps = {i: os.stat(os.path.join(out, r['solution'])).st_mtime_ns
              for i, r in before.items() if r.get('solution')}
    second = run_driver(grid, out, workers, os.path.join(work, 'kill_2.log'))
    after = {r['id']: r for r in second['rows']}
    lost = [i for i, r in before.items() if after.get(i) != r]
    resolved = [i for i, s in stamps.items()
                if os.stat(os.path.join(out, before[i]['solution'])).st_mtime_ns != s]
    dropped = first['in_flight_dropped'] or 0
    return dict(workers=workers, goals=n_goals, kill_after_rows=max(1, n_goals // 2),
                driver_exit_code=first['rc'], driver_exit_after_sigterm_s=first[
                    'exit_after_sigterm_s'],
                done_at_kill=len(before), in_flight_dropped=dropped,
                rerun_solved=len(after) - len(before), rerun_exit_code=second['rc'],
                rows_after_rerun=len(after), done_goals_lost=len(lost),
                done_goals_resolved=len(resolved), solved_twice=dropped + len(resolved),
                wall_s=[first['wall_s'], second['wall_s']],
                load=[first['load'], second['load']])


def full_grid(args):
    """One batch of every goal of the grid file, added to ``args.json`` as ``full_grid``."""
    with open(args.json) as f:
        result = json.load(f)
    work = os.path.abspath(os.path.join(args.work, 'full'))
    if os.path.exists(work):
        import shutil
        shutil.rmtree(work)
    os.makedirs(work)
    grid = os.path.abspath(args.grid)
    run = run_driver(grid, os.path.join(work, 'library'), args.full_grid,
                     os.path.join(work, 'batch.log'))
    full = throughput(run, args.full_grid)
    full.update(grid=args.grid, uptime_after=uptime(),
                values=[list(r['params'].values())[0] for r in run['rows']])
    result['full_grid'] = full
    print(json.dumps(full), flush=True)
    with open(args.json, 'w') as f:
        json.dump(result, f, indent=2)
        f.write('\n')
    print(f'wrote {args.json}')
    return 0


def library_vs_naive(args):
    """Add ``library_vs_naive`` to ``args.json``: the naive and the library-warm-started solve
    of the grid's base task with its varied key at ``args.between``."""
    from ciscvx_core.batch.grid import apply, load_grid
    from ciscvx_core.io.tasks import task_from_dict
    from ciscvx_core.pipeline import robot_model, solve
    from ciscvx_core.warm_start import warm_start_from_dir
    with open(args.json) as f:
        result = json.load(f)
    import copy
    key = result['key']
    task_dict = copy.deepcopy(load_grid(args.grid).goals[0].task)   # base + the grid's `set`
    apply(task_dict, key, float(args.between))
    task_dict['name'] = f'between-{args.between:g}'
    task, settings, model = task_from_dict(task_dict, robot_model)
    warm = warm_start_from_dir(args.library_vs_naive, task, settings.nodes)
    out = dict(library=os.path.relpath(os.path.abspath(args.library_vs_naive), REPO), key=key,
               value=float(args.between), warm_start=warm.source, distance=warm.distance,
               uptime_before=uptime())
    for name, ws in (('naive', None), ('library', warm)):
        r = solve(task, settings, model=model, warm_start=ws)
        out[name] = dict(status=str(r.status), valid=bool(r.valid), iterations=r.iterations,
                         solve_time_s=r.solve_time_s, compile_time_s=r.compile_time_s,
                         torque_cost=r.torque_cost, warm_start=r.warm_start,
                         verification_passed=bool(r.verification.passed))
        print(name, json.dumps(out[name]), flush=True)
    out['ratio_iterations'] = out['library']['iterations'] / max(out['naive']['iterations'], 1)
    out['uptime_after'] = uptime()
    result['library_vs_naive'] = out
    result['notes'] = [n for n in result.get('notes', []) if 'library_vs_naive is null' not in n]
    with open(args.json, 'w') as f:
        json.dump(result, f, indent=2)
        f.write('\n')
    print(f'wrote {args.json}')
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--grid', default='config/library_monopod.yaml')
    p.add_argument('--every', type=int, default=1,
                   help='every K-th goal of the grid only (default: all)')
    p.add_argument('--json', default='benchmarks/results/library.json')
    p.add_argument('--work', default='out/bench_library')
    p.add_argument('--skip-kill', action='store_true')
    p.add_argument('--full-grid', type=int, default=None, metavar='WORKERS',
                   help='only one batch of the whole grid file with WORKERS workers, added as '
                        '"full_grid" to the --json file the runs above wrote')
    p.add_argument('--library-vs-naive', default=None, metavar='LIBDIR',
                   help='only the naive and the library-warm-started solve of the goal at '
                        '--between, added as "library_vs_naive" to the --json file')
    p.add_argument('--between', type=float, default=0.75,
                   help='the varied key\'s value of that goal (default 0.75)')
    args = p.parse_args(argv)
    if args.library_vs_naive:
        return library_vs_naive(args)
    if args.full_grid:
        return full_grid(args)
    work = os.path.abspath(args.work)
    if os.path.exists(work):
        import shutil
        shutil.rmtree(work)
    os.makedirs(work)
    grid, key, values = subgrid(args.grid, args.every, work)
    result = dict(grid=args.grid, key=key, values=values, every=args.every,
                  goals=len(values), cores=os.cpu_count(), uptime_before=uptime())
    runs = {}
    for workers in (1, 2):
        run = run_driver(grid, os.path.join(work, f'workers_{workers}'), workers,
                         os.path.join(work, f'workers_{workers}.log'))
        runs[f'workers_{workers}'] = throughput(run, workers)
        print(json.dumps(runs[f'workers_{workers}']), flush=True)
    result['runs'] = runs
    result['ratio_goals_per_hour'] = (runs['workers_2']['goals_per_hour']
                                      / runs['workers_1']['goals_per_hour'])
    result['kill'] = None if args.skip_kill else kill_test(grid, work, 2, len(values))
    print(json.dumps(result['kill']), flush=True)
    result['library_vs_naive'] = None
    result['uptime_after'] = uptime()
    result['notes'] = [
        'goals_per_hour: goals over the driver wall time (Ray start, worker start and compile '
        'included), each run into a fresh library folder, one after the other; the JAX '
        'persistent cache on disk is shared by all runs',
        'compile_s_per_worker: compile_time_s of the first goal of each worker process; '
        'compile_s_later_goals_max: the largest of the later goals (kernels kept)',
        'load: the 1-minute load average sampled every 5 s during the run; the machine has '
        f'{os.cpu_count()} cores shared with other jobs',
        'library_vs_naive is null: the library warm start (issue 21 point 2) is measured on '
        'its own branch',
    ]
    with open(args.json, 'w') as f:
        json.dump(result, f, indent=2)
        f.write('\n')
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
