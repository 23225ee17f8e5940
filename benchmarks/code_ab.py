"""The same default solves on two versions of the code, alternating in fresh processes: what a
change buys, with the machine's drift between two benchmark runs taken out.

    python -m benchmarks.code_ab --before REV --tasks config/biped_sinusoid.yaml \
        [--repeats 2] --json benchmarks/results/FILE.json
    python -m benchmarks.code_ab --before REV --compile-robots monopod,biped \
        [--repeats 2] --json benchmarks/results/FILE.json

With ``--compile-robots``, each repeat compiles every kernel of each robot's preload task, with
the linearization's RK stages unrolled and looped, once on each version, each in a fresh process
on an empty JAX cache (``benchmarks.compile_profile``'s ``--child-compile`` of that version):
``compile_rows``, the seconds of each kernel's trace, lower and XLA compile, the two versions
alternating as the solves do.

A temporary git worktree holds ``REV``; the working tree is ``after``. For each repeat, each
task is solved with its task file's settings (``pipeline.solve``, as ``ciscvx_core solve``
does) once on ``before`` and once on ``after``, each in a fresh process, the order alternating
from one repeat to the next. Each version keeps its own persistent JAX cache for the run, so
only its first process compiles (``compile_time_s`` is apart from ``solve_time_s`` either
way). A row holds the status, iterations, seconds, torque cost and the milliseconds of each
phase of the SCP iterations (``phase_ms``, the solve's whole sums). The machine's ``uptime`` at
start and end is in the file.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

from benchmarks.bench_library import uptime, write_with_uptime

_CHILD = '''
import json, sys
import ciscvx_core
from ciscvx_core.io.tasks import load_task_file
from ciscvx_core.pipeline import robot_model, solve
task, settings, model = load_task_file(sys.argv[1], robot_model)
res = solve(task, settings, model=model)
print(json.dumps(dict(status=res.status.value, valid=res.valid, iterations=res.iterations,
                      solve_time_s=res.solve_time_s, compile_time_s=res.compile_time_s,
                      torque_cost=res.torque_cost, phase_ms=res.phase_ms,
                      verified=res.verification.passed)))
'''


def _child(root, cache, args):
    """``python ARGS`` on the code under ``root`` in a fresh process with the JAX cache
    ``cache``: the JSON object of its last line of output."""
    env = dict(os.environ, PYTHONPATH=root, CISCVX_CACHE_DIR=cache)
    proc = subprocess.run([sys.executable] + args, env=env, cwd=root, capture_output=True,
                          text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _solve(root, task, cache):
    """One solve of ``task`` on the code under ``root``, in a fresh process."""
    return _child(root, cache, ['-c', _CHILD, os.path.join(root, task)])


def _compile(root, robot, loop, cache):
    """``benchmarks.compile_profile``'s compile row of ``robot`` (RK stages looped when
    ``loop``) on the code under ``root``, in a fresh process on the empty JAX cache ``cache``."""
    return _child(root, cache, ['-m', 'benchmarks.compile_profile', '--json', '-',
                                '--child-compile', robot, '1' if loop else '0'])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--before', required=True, help='the git revision to compare with')
    p.add_argument('--tasks', default='', help='comma-separated task files')
    p.add_argument('--compile-robots', default='',
                   help='comma-separated robots whose kernels are compiled on both versions')
    p.add_argument('--repeats', type=int, default=2)
    p.add_argument('--json', required=True)
    args = p.parse_args(argv)
    here = os.getcwd()
    rev = subprocess.run(['git', 'rev-parse', '--short', args.before], capture_output=True,
                         text=True, check=True).stdout.strip()
    doc = dict(command='python -m benchmarks.code_ab ' + ' '.join(
        sys.argv[1:] if argv is None else argv), before=rev, uptime_start=uptime(), rows=[])
    tasks = [t.strip() for t in args.tasks.split(',') if t.strip()]
    robots = [r.strip() for r in args.compile_robots.split(',') if r.strip()]
    if not (tasks or robots):
        p.error('give --tasks, --compile-robots or both')
    if robots:
        doc['compile_rows'] = []
    with tempfile.TemporaryDirectory(prefix='ciscvx_ab_') as tmp:
        tree = os.path.join(tmp, 'before')
        subprocess.run(['git', 'worktree', 'add', '--detach', tree, rev], check=True,
                       capture_output=True)
        try:
            roots = {'before': tree, 'after': here}
            caches = {k: os.path.join(tmp, f'jax_{k}') for k in roots}
            for repeat in range(args.repeats):
                order = ('before', 'after') if repeat % 2 == 0 else ('after', 'before')
                for task in tasks:
                    for code in order:
                        row = dict(task=task, code=code, repeat=repeat,
                                   **_solve(roots[code], task, caches[code]))
                        doc['rows'].append(row)
                        print(f'{task} {code:6s} repeat {repeat}: {row["status"]}, '
                              f'{row["iterations"]} iterations, {row["solve_time_s"]:.1f} s',
                              flush=True)
                for robot in robots:
                    for loop in (False, True):
                        for code in order:
                            with tempfile.TemporaryDirectory(prefix='ciscvx_jax_') as cache:
                                row = _compile(roots[code], robot, loop, cache)
                            row.update(code=code, repeat=repeat)
                            doc['compile_rows'].append(row)
                            print(f'{robot} loop={loop!s:5s} {code:6s} repeat {repeat}: '
                                  f'kernels {row["total_s"]:.1f} s', flush=True)
        finally:
            subprocess.run(['git', 'worktree', 'remove', '--force', tree], check=False,
                           capture_output=True)
    write_with_uptime(doc, args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
