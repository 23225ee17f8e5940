"""Where the first goal's compile goes, kernel by kernel, and what the stage loop costs at run
time (docs/solver.md, "The first goal").

    python -m benchmarks.compile_profile --json benchmarks/results/compile_profile.json \
        [--robots monopod biped] [--calls 240] [--before REV]

For each robot and both ways of the linearization's sensitivities (unrolled, the row's
``rk_stage_loop`` false, and looped like every other integration, true; setting
``rk_stage_loop_links`` picks one by the robot's link count, and each row's ``default`` says
whether it is the robot's default),
in a fresh process on an empty JAX cache:
the stand-still task of ``pipeline.preload`` on sinusoid terrain (one kernel set serves both
kinds), and for each jitted kernel of ``transcription.kernels`` the seconds of ``trace`` (Python
tracing to a jaxpr), ``lower`` (to StableHLO) and ``compile`` (XLA). Then, in one more process
with both settings' kernels, the median milliseconds of a linearization call at that task's
initial guess (what every SCP iteration pays; the refinement's stance rows off and on, and
Algorithm 1's call of a kernel whose stance rows are integrated apart from the dynamics), the
calls interleaved in rounds. ``--before REF`` copies the preload figures committed at
git ``REF`` (``bench_solve.json``) into ``before``, and into ``iteration_costs`` the milliseconds
per SCP iteration of each phase of the committed default solves at ``REF`` and in the working
tree (``benchmarks/results/solve/<task>/summary.json``; ``--before-only`` rewrites just these
two blocks).
The machine's ``uptime`` at start and end is in the file.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

from benchmarks.bench_library import uptime, write_with_uptime

ROBOTS = ('monopod', 'biped')
KERNELS = ('linearize', 'dense', 'dense_verify', 'pointwise', 'verification_points')


def _setup(robot, loop, guess=True, apart=False):
    """The preload task's problem on sinusoid terrain, its sensitivities looped when ``loop``, its
    refinement variant, and the arguments of each kernel: at the initial guess, or (``guess``
    false: nothing is called before the kernels are measured) zeros of the same shapes.
    ``apart``: the stance rows on twice the dynamics' substeps (``refine_substeps``), so that
    the linearization integrates them apart from the dynamics, as before they shared the
    dynamics' points."""
    import numpy as np

    import ciscvx_core  # noqa: F401  (float64, XLA flags)
    from ciscvx_core.config import SolverSettings
    from ciscvx_core.pipeline import build_problem, preload_task, robot_model
    from ciscvx_core.transcription.modes import ModeFix

    settings = SolverSettings(rk_stage_loop_links=1000 if loop else 0)
    if apart:
        settings = settings.replace(refine_substeps=2 * settings.substeps)
    model = robot_model(robot, settings)
    task = preload_task(model, 'sinusoid')
    problem = build_problem(task, settings, model)
    refine = build_problem(task, settings, model,
                           modes=ModeFix.free(problem.N - 1, model.n_contacts))
    if guess:
        b = problem.layout.unpack(problem.initial_guess())
    else:
        b = problem.layout.unpack(np.zeros(problem.layout.n))
        b['S'] = np.full(problem.N - 1, problem.scales.t_nominal)
    lin = (problem.params, problem._mode_arrays, b['Xm'], b['Xp'], b['U'], b['S'], b['Phi'],
           b['Gam'], settings.delta0)
    X0, U, S = b['Xp'][:-1], b['U'], b['S']
    n_dense = settings.verify_substeps + 1
    Xd = np.zeros((problem.N - 1, n_dense, problem.aug.nxt))
    Ud = np.zeros((problem.N - 1, n_dense, model.nu))
    q, v = b['Xp'][:, :model.nq], b['Xp'][:, model.nq:model.nx]
    args = dict(linearize=lin, dense=(problem.params, X0, U, S),
                dense_verify=(problem.params, X0, U, S),
                pointwise=(problem.params, q, v, np.zeros((len(q), model.nu))),
                verification_points=(problem.params, Xd, Ud))
    return problem, refine, args


def _child_compile(robot, loop):
    """One robot, looped or not, in this fresh process on an empty cache:
    ``{kernel: {trace_s, lower_s, compile_s}}``."""
    from ciscvx_core.config import SolverSettings
    from ciscvx_core.transcription.problem import stage_loop
    import time
    problem, _, args = _setup(robot, loop, guess=False)
    out = {}
    for name in KERNELS:
        fn = getattr(problem.kernels, name)
        t0 = time.perf_counter()
        traced = fn.trace(*args[name])
        t1 = time.perf_counter()
        lowered = traced.lower()
        t2 = time.perf_counter()
        lowered.compile()
        t3 = time.perf_counter()
        out[name] = dict(trace_s=t1 - t0, lower_s=t2 - t1, compile_s=t3 - t2)
    default = stage_loop(problem.model, SolverSettings()) == bool(loop)
    return dict(robot=robot, rk_stage_loop=bool(loop), default=default, kernels=out,
                total_s=sum(sum(v.values()) for v in out.values()), intervals=problem.N - 1)


def _child_run(robot, calls, rounds=6):
    """Milliseconds per linearization call, looped and unrolled, in one process,
    their rounds interleaved (the machine's load drifts): ``{loop: {'algorithm_1',
    'refinement', 'algorithm_1_apart'}}``, the median over all calls, stance rows off and on;
    ``algorithm_1_apart``: Algorithm 1's call of the kernel whose stance rows are integrated
    apart (``_setup``'s ``apart``), which keeps only the dynamics' end points."""
    import time

    import jax
    import numpy as np
    fns = {}
    for loop in (False, True):
        problem, refine, args = _setup(robot, loop)
        lin = args['linearize']
        for label, params in (('algorithm_1', problem.params), ('refinement', refine.params)):
            a = (params,) + lin[1:]
            jax.block_until_ready(problem.kernels.linearize(*a))
            fns[(loop, label)] = (problem.kernels.linearize, a)
        apart, _, args = _setup(robot, loop, apart=True)
        a = args['linearize']
        jax.block_until_ready(apart.kernels.linearize(*a))
        fns[(loop, 'algorithm_1_apart')] = (apart.kernels.linearize, a)
    times = {key: [] for key in fns}
    for _ in range(rounds):
        for key, (fn, a) in fns.items():
            for _ in range(max(1, calls // rounds)):
                t0 = time.perf_counter()
                jax.block_until_ready(fn(*a))
                times[key].append(time.perf_counter() - t0)
    out = {}
    for (loop, label), ts in times.items():
        out.setdefault(str(loop).lower(), {})[label] = 1e3 * float(np.median(ts))
    return out


def _before(ref):
    """``{'ref', 'file', 'preload', 'literal_iterations'}``: the preload block and the literal
    runs' iteration counts of ``bench_solve.json`` as committed at git ``ref`` (the figures
    before this file's code), or None when git cannot show it."""
    path = 'benchmarks/results/bench_solve.json'
    try:
        text = subprocess.run(['git', 'show', f'{ref}:{path}'], capture_output=True, text=True,
                              check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    doc = json.loads(text)
    literal = {t['task']: t['runs']['literal']['iterations'] for t in doc['tasks']
               if t['runs'].get('literal')}
    return dict(ref=ref, file=path, preload=doc['preload'], literal_iterations=literal)


SOLVES = ('monopod_reduced', 'monopod_flat', 'biped_sinusoid')


def per_iteration(summary):
    """``{phase: ms per SCP iteration}`` of a solve's ``summary.json`` (``phase_ms`` over its
    iterations; the verification is once per solve and left out)."""
    n = max(int(summary['iterations']), 1)
    return {k: v / n for k, v in summary['phase_ms'].items() if k != 'verify'}


def _iteration_costs(ref):
    """``[{task, before, now}]``: the milliseconds per iteration of the committed default solves
    (``benchmarks/results/solve/<task>/summary.json``) at git ``ref`` and in the working tree."""
    rows = []
    for task in SOLVES:
        path = f'benchmarks/results/solve/{task}/summary.json'
        try:
            before = json.loads(subprocess.run(['git', 'show', f'{ref}:{path}'],
                                               capture_output=True, text=True,
                                               check=True).stdout)
            with open(path) as f:
                now = json.load(f)
        except (OSError, subprocess.CalledProcessError):
            continue
        rows.append(dict(task=task, before=per_iteration(before), now=per_iteration(now),
                         iterations_before=before['iterations'], iterations_now=now['iterations']))
    return rows


def _run_child(argv, cache=None):
    env = dict(os.environ, **({'CISCVX_CACHE_DIR': cache} if cache else {}))
    proc = subprocess.run([sys.executable, '-m', 'benchmarks.compile_profile', '--json', '-']
                          + argv, env=env, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--json', required=True)
    p.add_argument('--robots', nargs='+', default=list(ROBOTS))
    p.add_argument('--calls', type=int, default=240)
    p.add_argument('--before', default='',
                   help='a git ref whose committed bench_solve.json preload is copied as "before"')
    p.add_argument('--before-only', action='store_true',
                   help='only (re)write the before and iteration_costs blocks of an existing '
                   '--json file')
    p.add_argument('--child-compile', nargs=2, help=argparse.SUPPRESS)
    p.add_argument('--child-run', nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child_compile:
        robot, loop = args.child_compile
        print(json.dumps(_child_compile(robot, loop == '1')))
        return 0
    if args.child_run:
        robot, calls = args.child_run
        print(json.dumps(_child_run(robot, int(calls))))
        return 0
    doc = dict(command='python -m benchmarks.compile_profile ' + ' '.join(
        sys.argv[1:] if argv is None else argv), uptime_start=uptime(), rows=[])
    if args.before:
        doc['before'] = _before(args.before)
        doc['iteration_costs'] = _iteration_costs(args.before)
    if args.before_only:
        with open(args.json) as f:
            old = json.load(f)
        old.update(before=doc.get('before'), iteration_costs=doc.get('iteration_costs'))
        with open(args.json, 'w') as f:
            json.dump(old, f, indent=1)
        return 0
    for robot in args.robots:
        with tempfile.TemporaryDirectory(prefix='ciscvx_jax_') as cache:
            run_ms = _run_child(['--child-run', robot, str(args.calls)], cache)
        for loop in (False, True):
            with tempfile.TemporaryDirectory(prefix='ciscvx_jax_') as cache:
                row = _run_child(['--child-compile', robot, '1' if loop else '0'], cache)
            row['linearize_run_ms'] = run_ms[str(loop).lower()]
            doc['rows'].append(row)
            print(f'{robot:8s} rk_stage_loop={loop!s:5s} kernels {row["total_s"]:6.1f} s, '
                  f'linearize {row["linearize_run_ms"]["algorithm_1"]:6.1f} ms '
                  f'(refinement {row["linearize_run_ms"]["refinement"]:6.1f} ms)', flush=True)
    write_with_uptime(doc, args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
