"""``DIR/index.json`` of a library, written atomically after every goal, and the goal folders.

::

    {"goals": [{"id", "params", "status", "valid", "iterations", "solve_time_s",
                "torque_cost", "summary", "solution", ...}],
     "grid": {...}}

``goals`` holds one row per finished goal, in grid order: ``params`` the goal's dotted keys and
values, ``status`` an :class:`~ciscvx_core.outcome.Outcome` value (``converged`` is the only
valid one), ``summary`` / ``solution`` the paths of its ``summary.json`` / ``solution.npz``
relative to DIR (None when nothing was solved). The rows also carry ``message``,
``compile_time_s``, ``final_time_s``, ``wall_time_s``, ``figure`` (the gait figure, relative to
DIR, or None), ``worker`` (``host:pid``) and ``worker_goal`` (1 for the first goal of that
worker process). ``grid`` describes the grid file (``Grid.describe``). A goal without a row has
not finished: a rerun solves it.
"""
import json
import os
import shutil
import tempfile

INDEX_NAME = 'index.json'
GOALS_DIR = 'goals'
#: The keys every row has, the issue's contract first.
ROW_KEYS = ('id', 'params', 'status', 'valid', 'iterations', 'solve_time_s', 'torque_cost',
            'summary', 'solution', 'message', 'compile_time_s', 'final_time_s', 'wall_time_s',
            'figure', 'worker', 'worker_goal')


class LibraryError(ValueError):
    """An ``index.json`` that exists but cannot be read as a library index."""


def index_path(out_dir):
    return os.path.join(os.fspath(out_dir), INDEX_NAME)


def read_index(out_dir):
    """The index mapping of library ``out_dir`` (``{'goals': []}`` when it has none yet);
    raises :class:`LibraryError` for a file that is not an index."""
    path = index_path(out_dir)
    if not os.path.exists(path):
        return {'goals': []}
    try:
        with open(path) as f:
            index = json.load(f)
    except (OSError, ValueError) as exc:
        raise LibraryError(f'cannot read {path}: {exc}') from None
    if not isinstance(index, dict) or not isinstance(index.get('goals'), list):
        raise LibraryError(f'{path} is not a library index (no "goals" list)')
    return index


def _umask():
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path, data):
    """Write bytes ``data`` to ``path`` through a temporary file in the same folder, fsync'd
    and renamed over ``path`` (a reader sees the old or the new file, never a part); the file
    gets the umask's permissions (not ``mkstemp``'s 0600)."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix='.' + os.path.basename(path) + '.', dir=folder)
    try:
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_index(out_dir, rows, grid=None):
    """Write ``index.json`` of ``out_dir`` atomically: ``rows`` (a list of row dicts) and the
    ``grid`` description."""
    index = {'goals': list(rows)}
    if grid is not None:
        index['grid'] = grid
    atomic_write(index_path(out_dir), (json.dumps(index, indent=1) + '\n').encode())


def goal_dir(goal_id):
    """The folder of goal ``goal_id``, relative to the library folder."""
    return os.path.join(GOALS_DIR, goal_id)


def write_goal_files(out_dir, goal_id, files):
    """Write ``files`` (``{file name: bytes}``) as the folder of ``goal_id`` under ``out_dir``,
    replacing an earlier one: written into a temporary folder first, then renamed into place.
    Returns the folder relative to ``out_dir``."""
    rel = goal_dir(goal_id)
    final = os.path.join(out_dir, rel)
    os.makedirs(os.path.dirname(final), exist_ok=True)
    tmp = tempfile.mkdtemp(prefix='.' + goal_id + '.', dir=os.path.dirname(final))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        for name, data in files.items():
            with open(os.path.join(tmp, name), 'wb') as f:
                f.write(data)
        if os.path.exists(final):
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return rel


class LibraryIndex:
    """The rows of one library folder, kept in grid order and written after every change.

    ``rows`` maps a goal id to its row; ``order`` maps a goal id to its grid index (rows of
    goals no longer in the grid are kept, after the others)."""

    def __init__(self, out_dir, grid=None, order=None):
        self.out_dir = os.fspath(out_dir)
        self.grid = grid
        self.order = dict(order or {})
        self.rows = {row['id']: row for row in read_index(out_dir)['goals']
                     if isinstance(row, dict) and 'id' in row}

    def finished(self, goal_id):
        return goal_id in self.rows

    def sorted_rows(self):
        big = len(self.order)
        return sorted(self.rows.values(), key=lambda r: (self.order.get(r['id'], big), r['id']))

    def add(self, row):
        """Record ``row`` and rewrite ``index.json``."""
        self.rows[row['id']] = row
        self.write()

    def write(self):
        write_index(self.out_dir, self.sorted_rows(), self.grid)
