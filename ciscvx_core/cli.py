"""Command-line interface of ciscvx_core: ``python -m ciscvx_core <command> ...``.

:data:`COMMANDS` is the whole command table: ``name -> (module, help)``. Each command module
defines ``add_arguments(parser)`` (its options) and ``run(args)`` (returns the exit code). A
command's module is imported only when that command is parsed (to run it, or for its ``--help``),
so ``python -m ciscvx_core --help`` imports none of them. Add a command by writing such a module
and adding one row here.

The iteration benchmark against CVXPY is not a command of the product: it lives in the
repository's ``benchmarks/`` (``python -m benchmarks.bench_iteration``), since it needs CVXPY.
"""
import argparse
import importlib
import sys

COMMANDS = {
    'batch': ('ciscvx_core.batch.command',
              'solve a grid of goals on Ray (a gait library): index.json, solutions, '
              'library.html'),
    'bench-solve': ('ciscvx_core.io.bench_solve',
                    'solve task files with the literal and the default settings and write the '
                    'iterations, times, torque and verification of each as JSON'),
    'check-dynamics': ('ciscvx_core.dynamics.check',
                       'compare the JAX dynamics with MuJoCo (exit code 0 = pass)'),
    'solve': ('ciscvx_core.io.solve_command',
              'solve a task file with CI-SCvx and write summary.json, solution.npz and figures'),
    'track': ('ciscvx_core.control.track_command',
              'replay a solution.npz in MuJoCo with a tracking controller and report the '
              'tracking errors and torque costs'),
    'track-bench': ('ciscvx_core.control.track_bench',
                    'solve or load each shipped task, track it in MuJoCo with each controller '
                    'and write the rows as JSON'),
}


def _command_of(argv):
    """The command named in ``argv`` (its first positional argument), or None."""
    return next((a for a in argv if not a.startswith('-')), None)


def build_parser(command=None):
    """The argument parser; only ``command``'s module is imported, to declare its options."""
    parser = argparse.ArgumentParser(prog='python -m ciscvx_core',
                                     description='CI-SCvx solver core tools')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == command:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    command = _command_of(argv)
    args = build_parser(command if command in COMMANDS else None).parse_args(argv)
    return importlib.import_module(COMMANDS[args.command][0]).run(args)
