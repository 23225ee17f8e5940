"""``python -m ciscvx_core.plots SOLUTION.npz OUT_DIR [--history HISTORY.json]``."""
import argparse
import sys

from .export import load_history, load_solution, write_figures


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m ciscvx_core.plots',
                                     description='Write the HTML figures of a solution.npz.')
    parser.add_argument('solution', help='solution.npz')
    parser.add_argument('out_dir', help='folder for the .html files')
    parser.add_argument('--history', help='JSON list of {iteration, delta, J_px, J_ep, cost}, '
                        'or a summary.json (its history, with the phases)')
    parser.add_argument('--intermediate', type=int, default=2,
                        help='faint poses drawn per node interval on the gait figure')
    args = parser.parse_args(argv)
    history = load_history(args.history) if args.history else []
    for path in write_figures(args.out_dir, load_solution(args.solution), history,
                              intermediate_per_interval=args.intermediate):
        print(path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
