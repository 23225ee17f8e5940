"""Command-line interface of ciscvx_core: ``python -m ciscvx_core <command> ...``.

Each subcommand is one entry of :data:`COMMANDS`: ``name -> (help, add_arguments, run)``, where
``add_arguments(parser)`` declares its options and ``run(args)`` returns the exit code. Add a
command by writing those two functions and registering them with :func:`register`.
"""
import argparse
import sys

COMMANDS = {}


def register(name, help_text, add_arguments, run):
    COMMANDS[name] = (help_text, add_arguments, run)


# ---- check-dynamics

def _check_dynamics_args(p):
    from .robots import ROBOT_NAMES
    p.add_argument('--robot', required=True,
                   help='robot name (%s) or MJCF path' % ', '.join(ROBOT_NAMES))
    p.add_argument('--samples', type=int, default=100, help='random states (default 100)')
    p.add_argument('--trajectories', type=int, default=4,
                   help='free-flight simulations of --duration s (default 4)')
    p.add_argument('--duration', type=float, default=1.0, help='free-flight time [s]')
    p.add_argument('--dt', type=float, default=1e-4, help='RK4 step of both simulators [s]')
    p.add_argument('--seed', type=int, default=0)


def _check_dynamics_run(args):
    from .dynamics.check import check_dynamics
    from .robots import load_robot
    try:
        model = load_robot(args.robot)
    except ValueError as e:
        print('check-dynamics: %s' % e, file=sys.stderr)
        return 2
    rep = check_dynamics(model, samples=args.samples, trajectories=args.trajectories,
                         seed=args.seed, duration=args.duration, dt=args.dt)
    print('\n'.join(rep.lines()))
    return 0 if rep.ok else 1


register('check-dynamics', 'compare the JAX dynamics with MuJoCo (exit code 0 = pass)',
         _check_dynamics_args, _check_dynamics_run)


# ---- solve

def _solve_args(p):
    from .io import solve_command
    solve_command.add_arguments(p)


def _solve_run(args):
    from .io import solve_command
    return solve_command.run(args)


register('solve', 'solve a task file with CI-SCvx and write summary.json, solution.npz and '
         'figures', _solve_args, _solve_run)


def build_parser():
    parser = argparse.ArgumentParser(prog='python -m ciscvx_core',
                                     description='CI-SCvx solver core tools')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name, (help_text, add_arguments, _) in COMMANDS.items():
        add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    return COMMANDS[args.command][2](args)


from . import bench  # noqa: E402,F401  (registers the 'bench' command)
