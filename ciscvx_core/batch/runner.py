"""The goals of a grid solved on Ray: one actor per worker, one actor call per goal.

Each :class:`GoalWorker` actor is one long-lived process: the robot model and the JIT-compiled
kernels (``pipeline.robot_model`` keeps them per process) stay with it across its goals, and the
JAX persistent cache on disk (``ciscvx_core.CACHE_DIR``) makes even its first compile a cache
load when another worker or an earlier solve has filled it. So compile is paid once per worker.

The driver (:func:`run_batch`) keeps one goal in flight per worker. When a goal finishes it
writes the goal's folder (``goals/<id>/``: ``summary.json``, ``solution.npz`` and, unless
``figures`` is off, the figures of ``io.outputs.write_outputs``) and then rewrites
``index.json`` (``batch.index``), so a driver killed at any point loses at most the goals in
flight; a rerun skips every goal that has a row. Workers send their files back as bytes, so
the library is written on the driver's machine also when the workers run on a remote cluster.

A goal that fails is a row: its ``status`` is the solve's :class:`~ciscvx_core.outcome.Outcome`
(``max_iterations``, ``verification_failed``, ...), the task validation's code for a bad value,
or ``internal_error`` for an exception in the solve or a worker that died twice on it (Ray
restarts a dead actor and retries its call once: ``max_restarts``, ``max_task_retries``).
"""
import contextlib
import fcntl
import os
import signal
import socket
import sys
import tempfile
import time
import traceback

from ..outcome import Outcome
from .index import ROW_KEYS, LibraryError, LibraryIndex, write_goal_files

#: Ray's settings of each worker actor: restarted whenever it dies, each call retried once.
ACTOR_OPTIONS = dict(num_cpus=1, max_restarts=-1, max_task_retries=1)
#: The figures' plotly.js, one copy in the library folder (goal figures sit two levels below).
PLOTLY_JS = 'plotly.min.js'
LOCK_NAME = '.lock'   # held by the driver writing the folder
WAIT_S = 0.5          # how often the driver looks at its stop flag while goals run


def solve_goal(task_dict, figures=True, worker=None):
    """Solve one goal's task mapping in this process; returns the row fields and the files.

    Returns ``{'row': {...}, 'files': {name: bytes}}``: ``row`` with ``status``, ``valid``,
    ``message``, ``iterations``, ``solve_time_s``, ``compile_time_s``, ``torque_cost``,
    ``final_time_s``, ``wall_time_s``, ``worker``; ``files`` ``summary.json``,
    ``solution.npz`` and (``figures``) ``<figure>.html`` for each of ``plots.FIGURE_NAMES``
    (loading plotly.js from ``../../plotly.min.js``). Never raises for a bad goal: a task
    error is its code and message, an exception ``internal_error`` with its traceback's tail.
    """
    from ..io.tasks import task_from_dict
    from ..pipeline import robot_model, solve
    from ..transcription.task import TaskError
    t0 = time.perf_counter()
    row = dict(status=None, valid=False, message='', iterations=None, solve_time_s=None,
               compile_time_s=None, torque_cost=None, final_time_s=None,
               worker=worker or f'{socket.gethostname()}:{os.getpid()}')
    files = {}
    try:
        task, settings, model = task_from_dict(task_dict, robot_model)
    except TaskError as exc:
        row.update(status=str(exc.code), message=str(exc))
    except Exception as exc:       # noqa: BLE001  (a goal's failure is its row)
        row.update(status=str(Outcome.INVALID_TASK), message=f'{type(exc).__name__}: {exc}')
    else:
        try:
            result = solve(task, settings, model=model)
            files = _result_files(result, figures)
            row.update(status=str(result.status), valid=bool(result.valid),
                       message=result.message, iterations=int(result.iterations),
                       solve_time_s=float(result.solve_time_s),
                       compile_time_s=float(result.compile_time_s),
                       torque_cost=float(result.torque_cost),
                       final_time_s=float(result.final_time_s))
        except Exception as exc:   # noqa: BLE001
            tail = traceback.format_exc().strip().splitlines()[-3:]
            row.update(status=str(Outcome.INTERNAL_ERROR),
                       message=f'{type(exc).__name__}: {exc} | ' + ' | '.join(tail))
    row['wall_time_s'] = time.perf_counter() - t0
    return {'row': row, 'files': files}


def _result_files(result, figures):
    """``{name: bytes}`` of ``io.outputs.write_outputs(result)`` (summary.json, solution.npz)
    and of the figures, written through a temporary folder."""
    from ..io.outputs import summary_dict, write_outputs
    with tempfile.TemporaryDirectory(prefix='ciscvx-goal-') as tmp:
        write_outputs(result, tmp, figures=False)
        if figures:
            from ..plots import build_figures
            history = summary_dict(result)['history']
            for name, fig in build_figures(result.plan, history).items():
                fig.write_html(os.path.join(tmp, name + '.html'),
                               include_plotlyjs='../../' + PLOTLY_JS, full_html=True,
                               config={'displaylogo': False, 'responsive': True})
        files = {}
        for name in sorted(os.listdir(tmp)):
            with open(os.path.join(tmp, name), 'rb') as f:
                files[name] = f.read()
    return files


class GoalWorker:
    """One worker process of a batch (a Ray actor; see :func:`worker_class`): solves goals one
    at a time, keeping the compiled kernels of its robot models between them."""

    def __init__(self):
        self.goals = 0
        self.name = f'{socket.gethostname()}:{os.getpid()}'

    def solve(self, task_dict, figures=True):
        """:func:`solve_goal` of ``task_dict``, with ``worker_goal`` (1 for this process's
        first goal) in the row."""
        self.goals += 1
        out = solve_goal(task_dict, figures=figures, worker=self.name)
        out['row']['worker_goal'] = self.goals
        return out


def worker_class():
    """:class:`GoalWorker` as a Ray actor class with :data:`ACTOR_OPTIONS`."""
    import ray
    return ray.remote(**ACTOR_OPTIONS)(GoalWorker)


class StopFlag:
    """SIGTERM / SIGINT to the driver set ``signum``; the driver stops submitting, drops the
    goals in flight (their rows were never written) and shuts Ray down."""

    def __init__(self):
        self.signum = None
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                self._old[sig] = signal.signal(sig, self._set)
            except ValueError:       # not the main thread: no handlers, no clean stop
                pass
        return self

    def _set(self, signum, frame):
        self.signum = signum

    def __exit__(self, *exc):
        for sig, handler in self._old.items():
            signal.signal(sig, handler)

    def __bool__(self):
        return self.signum is not None


def _row(goal, solved, index_dir_rel, files):
    """The index row of ``goal`` from the worker's ``solved['row']`` and the names of the files
    written to ``index_dir_rel``."""
    has = (lambda name: os.path.join(index_dir_rel, name) if name in files else None)
    row = dict(solved, id=goal.id, params=dict(goal.params), summary=has('summary.json'),
               solution=has('solution.npz'), figure=has('gait.html'))
    return {key: row.get(key) for key in ROW_KEYS}


def _line(row, done, total):
    params = ', '.join(f'{k}={v}' for k, v in row['params'].items())
    fmt = (lambda v, f: '-' if v is None else format(v, f))
    return (f'[{done}/{total}] {row["id"]} ({params}): {row["status"]}, '
            f'{fmt(row["iterations"], "d")} iterations, {fmt(row["solve_time_s"], ".1f")} s '
            f'solve, {fmt(row["compile_time_s"], ".1f")} s compile, torque '
            f'{fmt(row["torque_cost"], ".4g")} on {row["worker"]}'
            + ('' if row['valid'] else f' -- {row["message"][:160]}'))


def default_workers():
    """The CPUs of the Ray cluster this driver is connected to."""
    import ray
    return max(1, int(ray.cluster_resources().get('CPU', 1)))


def run_batch(grid, out_dir, *, workers=None, address=None, figures=True, retry_failed=False,
              ray_init=None, progress=True, stream=None):
    """Solve every unfinished goal of ``grid`` (a :class:`~ciscvx_core.batch.grid.Grid`) into
    library folder ``out_dir``; returns a summary dict (``total``, ``skipped``, ``solved``,
    ``valid``, ``failed``, ``stopped`` (the signal number or None), ``workers``,
    ``wall_s``).

    ``workers``: the number of actors (default: the cluster's CPUs, this machine's cores on the
    local cluster); ``address``: an existing Ray cluster (default: start a local one with
    ``workers`` CPUs); ``retry_failed``: solve again the goals whose rows are not valid;
    ``ray_init``: extra keyword arguments of ``ray.init``. Ray is shut down at the end when
    this call started it.
    """
    stream = stream or sys.stderr
    t_start = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    with library_lock(out_dir):
        return _run_locked(grid, out_dir, workers, address, figures, retry_failed, ray_init,
                           progress, stream, t_start)


@contextlib.contextmanager
def library_lock(out_dir):
    """An exclusive lock on library folder ``out_dir`` (``DIR/.lock``, ``fcntl.flock``) for
    the length of a ``with`` block; :class:`~.index.LibraryError` when another driver holds
    it."""
    with open(os.path.join(out_dir, LOCK_NAME), 'a') as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise LibraryError(f'another batch is writing {out_dir} (it holds '
                               f'{os.path.join(out_dir, LOCK_NAME)})') from None
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _run_locked(grid, out_dir, workers, address, figures, retry_failed, ray_init, progress,
                stream, t_start):
    import ray
    from tqdm import tqdm
    from .page import write_page
    order = {g.id: g.index for g in grid.goals}
    index = LibraryIndex(out_dir, grid=grid.describe(), order=order)
    todo = [g for g in grid.goals if not index.finished(g.id)
            or (retry_failed and not index.rows[g.id].get('valid'))]
    skipped = len(grid.goals) - len(todo)
    summary = dict(total=len(grid.goals), skipped=skipped, solved=0, valid=0, failed=0,
                   stopped=None, workers=0, wall_s=0.0)
    _write_plotly_js(out_dir, figures)
    if not todo:
        index.write()
        write_page(out_dir)
        summary['wall_s'] = time.perf_counter() - t_start
        return summary
    started = not ray.is_initialized()
    if started:
        kwargs = dict(include_dashboard=False, logging_level='WARNING')
        if address:
            kwargs['address'] = address
        else:
            kwargs['num_cpus'] = workers or os.cpu_count() or 1
        kwargs.update(ray_init or {})
        ray.init(**kwargs)
    bar = None
    try:
        with StopFlag() as stop:
            n_workers = max(1, min(workers or default_workers(), len(todo)))
            summary['workers'] = n_workers
            cls = worker_class()
            actors = [cls.remote() for _ in range(n_workers)]
            queue = list(reversed(todo))
            in_flight = {}

            def submit(slot):
                goal = queue.pop()
                in_flight[actors[slot].solve.remote(goal.task, figures)] = (goal, slot)

            for slot in range(n_workers):
                if queue:
                    submit(slot)
            bar = tqdm(total=len(grid.goals), initial=skipped, unit='goal', file=stream,
                       disable=not progress, dynamic_ncols=True)
            while in_flight and not stop:
                ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=WAIT_S)
                for ref in ready:
                    goal, slot = in_flight.pop(ref)
                    try:
                        solved = ray.get(ref)
                    except ray.exceptions.RayActorError as exc:
                        solved = _crashed(exc)
                        ray.kill(actors[slot], no_restart=True)
                        actors[slot] = cls.remote()
                    except ray.exceptions.RayTaskError as exc:
                        solved = {'row': dict(_crashed(exc)['row'],
                                              message=f'exception in the worker: {exc}'[:2000]),
                                  'files': {}}
                    files = solved['files']
                    rel = write_goal_files(out_dir, goal.id, files) if files else None
                    row = _row(goal, solved['row'], rel or '', files)
                    index.add(row)
                    summary['solved'] += 1
                    summary['valid' if row['valid'] else 'failed'] += 1
                    rows = [r for r in index.rows.values() if r['id'] in order]
                    failed = sum(1 for r in rows if not r.get('valid'))
                    bar.set_postfix_str(f'done {len(rows) - failed}, failed {failed}, '
                                        f'remaining {len(queue) + len(in_flight)}',
                                        refresh=False)
                    bar.update(1)
                    (bar.write if progress else _print(stream))(
                        _line(row, skipped + summary['solved'], len(grid.goals)))
                    if queue and not stop:
                        submit(slot)
            summary['stopped'] = stop.signum
            if stop:
                msg = (f'batch: stopped by signal {stop.signum}; {len(in_flight)} goal(s) in '
                       f'flight dropped, {len(queue)} not started; rerun to finish')
                (bar.write if progress else _print(stream))(msg)
            for actor in actors:
                ray.kill(actor, no_restart=True)
    finally:
        if bar is not None:
            bar.close()
        if started:
            ray.shutdown()
        index.write()
        write_page(out_dir)
    summary['wall_s'] = time.perf_counter() - t_start
    return summary


def _print(stream):
    return lambda text: print(text, file=stream, flush=True)


def _crashed(exc):
    row = dict(status=str(Outcome.INTERNAL_ERROR), valid=False,
               message=f'the worker died (restarted by Ray, the goal retried once): '
                       f'{type(exc).__name__}: {exc}'[:2000],
               iterations=None, solve_time_s=None, compile_time_s=None, torque_cost=None,
               final_time_s=None, wall_time_s=None, worker=None)
    return {'row': row, 'files': {}}


def _write_plotly_js(out_dir, figures):
    path = os.path.join(out_dir, PLOTLY_JS)
    if figures and not os.path.exists(path):
        from plotly.offline import get_plotlyjs
        from .index import atomic_write
        atomic_write(path, get_plotlyjs().encode())
