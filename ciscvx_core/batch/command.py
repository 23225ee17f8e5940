"""``python -m ciscvx_core batch --grid GRID.yaml --out DIR``: solve a grid of goals on Ray.

Writes ``DIR/index.json`` (a row per finished goal, rewritten atomically after each),
``DIR/goals/<id>/`` (``summary.json``, ``solution.npz``, figures) and ``DIR/library.html``.
A rerun skips the goals that have a row. Exit code 0 when every goal of the grid has a row
(valid or failed: a failed goal is a result of the library, counted in the last lines), 2 for
a grid file or library folder it cannot use, 128 + the signal number when stopped by a
signal.
"""
import sys


def add_arguments(p):
    p.add_argument('--grid', required=True, help='grid file (YAML; see config/library_*.yaml)')
    p.add_argument('--out', required=True, help='library folder (index.json, goals/, '
                   'library.html)')
    p.add_argument('--address', default=None,
                   help='address of a running Ray cluster (default: a local one)')
    p.add_argument('--workers', type=int, default=None,
                   help='worker processes, one goal each at a time (default: the CPUs of the '
                        'cluster, the cores of this machine for the local one)')
    p.add_argument('--retry-failed', action='store_true',
                   help='solve again the goals whose rows are not valid')
    p.add_argument('--no-figures', action='store_true', help='skip the goals\' HTML figures')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')


def run(args):
    from .grid import GridError, load_grid
    from .index import LibraryError
    if args.workers is not None and args.workers < 1:
        print('batch: --workers must be at least 1', file=sys.stderr)
        return 2
    try:
        grid = load_grid(args.grid)
    except GridError as exc:
        print(f'batch: {exc}', file=sys.stderr)
        return 2
    from .runner import run_batch
    print(f'batch: {len(grid.goals)} goals of {grid.path} ({grid.mode} over '
          f'{", ".join(grid.keys)}; base {grid.base}) into {args.out}', flush=True)
    try:
        s = run_batch(grid, args.out, workers=args.workers, address=args.address,
                      figures=not args.no_figures, retry_failed=args.retry_failed,
                      progress=not args.no_progress)
    except LibraryError as exc:
        print(f'batch: {exc}', file=sys.stderr)
        return 2
    print(f'batch: {s["solved"]} solved ({s["valid"]} valid, {s["failed"]} failed), '
          f'{s["skipped"]} skipped as done, on {s["workers"]} worker(s) in {s["wall_s"]:.1f} s'
          + (f'; stopped by signal {s["stopped"]}' if s['stopped'] else ''), flush=True)
    print(f'batch: wrote {args.out}/index.json and {args.out}/library.html')
    if s['stopped']:
        return 128 + int(s['stopped'])
    from .index import read_index
    rows = {r['id']: r for r in read_index(args.out)['goals']}
    valid = sum(1 for g in grid.goals if rows.get(g.id, {}).get('valid'))
    print(f'batch: the library has {valid} valid goal(s) of {len(grid.goals)}; failed: '
          f'{len(grid.goals) - valid}')
    return 0
