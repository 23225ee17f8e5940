"""The planner's goal scheduler: policy, bounded queue, cancel, preempt, close, one worker.

No rclpy and no messages here: the node (``planner.node``) adapts ROS goals to :class:`Job`\\ s
and this module decides when each runs and how it ends. Tested without a ROS graph
(``test/test_scheduler.py``).

* :meth:`Scheduler.admit` takes a new job in without any work in the caller's thread (the
  action server's accept path, the topic callback): an intake thread runs ``prepare_fn(job)``
  (validation) on the jobs in arrival order, ends the job with the ``Outcome`` it returns, or
  else submits it. At most ``intake_size`` jobs wait for the intake; more end ``BUSY``.
* :meth:`Scheduler.submit` applies the goal policy to a new (or prepared) job:

  - ``reject``: while a job runs or waits, the new one ends ``BUSY``;
  - ``queue``: it waits behind the others (first in, first out); with ``queue_size`` jobs already
    waiting it ends ``BUSY``;
  - ``preempt``: the waiting jobs end ``PREEMPTED`` at once, the running one is asked to stop
    (its :meth:`Job.should_stop` becomes true), and the new one waits for the worker.

* :meth:`Scheduler.cancel`: a job waiting for the intake or the worker ends ``CANCELED`` at
  once; one being prepared ends ``CANCELED`` after its ``prepare_fn``; a running one is asked to
  stop.
* :meth:`Scheduler.close`: no new job is taken (they end ``SHUTDOWN``), the waiting ones (intake
  and queue) end ``SHUTDOWN``, the running one is asked to stop, and both threads are joined.
* One worker thread takes the jobs in order and runs ``solve_fn(job)``: the job ends with what it
  returns (``job.result``), or ``INTERNAL_ERROR`` when it raises; the worker lives on.

Every job ends exactly once: ``job.outcome`` is None with a ``result``, else the
:class:`~ciscvx_core.outcome.Outcome` that ended it; ``job.message`` says why. ``on_done(job)``
is called then (from the thread that ended it, outside the scheduler's lock), and after it
``job.done`` is set. ``on_start(job)`` is called when the worker takes a job, before its solve.
Job states: ``new``, ``admitted`` (waiting for the intake), ``preparing``, ``queued``,
``running``, ``done``.
"""
import collections
import threading
import traceback

from ciscvx_core.outcome import Outcome

GOAL_POLICIES = ('reject', 'queue', 'preempt')


def capped_time_limit(cap_s, requested_s):
    """The wall-clock limit of one goal's solve, s (0 = none).

    ``cap_s``: the node's ``solver.time_limit_s``, the most any goal may run; ``requested_s``:
    the goal's own ``time_limit_s`` (its solver override, else the node's value). A goal may
    lower the cap, never raise it or lift it (``requested_s = 0``):
    ``capped_time_limit(10, 3) == 3``, ``capped_time_limit(10, 60) == 10``,
    ``capped_time_limit(10, 0) == 10``, ``capped_time_limit(0, 3) == 3``.
    """
    cap_s, requested_s = float(cap_s), float(requested_s)
    if cap_s <= 0:
        return requested_s
    if requested_s <= 0:
        return cap_s
    return min(cap_s, requested_s)


class Job:
    """One goal through the scheduler (new, queued, running, done).

    ``name``: the request id; ``label``: what logs and answers call it (the node gives a cut,
    escaped ``name``; default ``name``). Subclasses carry the goal itself.
    After it ended: ``result`` (what ``solve_fn`` returned) or ``outcome`` (an ``Outcome``), and
    ``message``; ``error`` holds the traceback when ``solve_fn`` raised.
    """

    def __init__(self, name, label=None):
        self.name = str(name)
        self.label = self.name if label is None else str(label)   # in logs and messages
        self.state = 'new'
        self.preempted = False       # a newer goal replaces it (policy preempt)
        self.aborted = False         # the scheduler is closing
        self.canceled = False        # cancel() reached it while it ran
        self.result = None
        self.outcome = None
        self.message = ''
        self.error = ''
        self.done = threading.Event()

    def should_stop(self):
        """True once the running job is asked to stop (cancel, preempt, close)."""
        return self.preempted or self.aborted or self.canceled

    def stop_outcome(self):
        """The outcome of a job stopped before its solve began (PREEMPTED, SHUTDOWN, CANCELED)."""
        if self.preempted:
            return Outcome.PREEMPTED
        return Outcome.SHUTDOWN if self.aborted else Outcome.CANCELED


class Scheduler:
    """Goal policy, bounded queue and one worker thread that runs ``solve_fn(job)``.

    ``policy``: one of ``GOAL_POLICIES``; ``queue_size`` >= 1: most jobs waiting behind the
    running one (policy ``queue``). ``prepare_fn(job)``: run by the intake thread on each
    admitted job; returns None (submit it) or ``(Outcome, message)`` (end it so; an exception
    ends it ``INTERNAL_ERROR``). ``intake_size``: most jobs waiting for the intake.
    ``on_start(job)``, ``on_done(job)``: see the module docstring; ``log(text)`` reports
    exceptions of the callbacks, of ``prepare_fn`` and of ``solve_fn``.
    """

    def __init__(self, solve_fn, policy='queue', queue_size=8, on_start=None, on_done=None,
                 log=None, name='planner-solve', prepare_fn=None, intake_size=1000):
        self._solve_fn = solve_fn
        self._prepare_fn = prepare_fn
        self._on_start, self._on_done = on_start, on_done
        self._log = log or (lambda text: None)
        self._cond = threading.Condition()
        self._queue = collections.deque()
        self._intake = collections.deque()
        self._intake_size = int(intake_size)
        self._running = None
        self._closing = False
        self.policy, self.queue_size = 'queue', 1
        self.configure(policy, queue_size)
        self._worker = threading.Thread(target=self._work, name=name, daemon=True)
        self._worker.start()
        self._intake_thread = threading.Thread(target=self._take_in, name=name + '-intake',
                                               daemon=True)
        self._intake_thread.start()

    # ------------------------------------------------------------------------------ state
    def configure(self, policy=None, queue_size=None):
        """Change the goal policy and/or the queue bound (applies to the next submit)."""
        if policy is not None and policy not in GOAL_POLICIES:
            raise ValueError(f'goal policy must be one of {", ".join(GOAL_POLICIES)}, got '
                             f'{policy!r}')
        if queue_size is not None and int(queue_size) < 1:
            raise ValueError(f'queue size must be >= 1, got {queue_size}')
        with self._cond:
            if policy is not None:
                self.policy = policy
            if queue_size is not None:
                self.queue_size = int(queue_size)

    @property
    def running(self):
        """The job the worker runs now, or None."""
        return self._running

    @property
    def queued(self):
        """The waiting jobs, first to run first (a snapshot)."""
        with self._cond:
            return tuple(self._queue)

    @property
    def admitted(self):
        """The jobs waiting for the intake, first first (a snapshot)."""
        with self._cond:
            return tuple(self._intake)

    @property
    def alive(self):
        """True while the worker and the intake threads run."""
        return self._worker.is_alive() and self._intake_thread.is_alive()

    @property
    def closed(self):
        return self._closing

    # ------------------------------------------------------------------------------ inputs
    def admit(self, job):
        """Take a new ``job`` in for the intake thread (``prepare_fn``, then :meth:`submit`);
        no work in the caller's thread. Returns None when it waits for the intake, else the
        ``Outcome`` it ended with (``SHUTDOWN``, or ``BUSY`` with ``intake_size`` jobs already
        waiting; already reported)."""
        with self._cond:
            if job.state != 'new':
                raise ValueError(f'job {job.label} was submitted before')
            if self._closing:
                refused = (Outcome.SHUTDOWN, 'planner is shutting down')
            elif len(self._intake) >= self._intake_size:
                refused = (Outcome.BUSY, f'intake full ({len(self._intake)} goals waiting '
                                         'for validation)')
            else:
                job.state = 'admitted'
                self._intake.append(job)
                self._cond.notify_all()
                return None
        self._end(job, outcome=refused[0], message=refused[1])
        return refused[0]

    def submit(self, job):
        """Apply the policy to a new ``job`` (or one the intake prepared). Returns None when it
        waits for the worker, else the ``Outcome`` it ended with (``BUSY``, ``SHUTDOWN``, or
        ``CANCELED`` for a job canceled while it was prepared; already reported)."""
        dropped, refused = [], None
        with self._cond:
            if job.state not in ('new', 'preparing'):
                raise ValueError(f'job {job.label} was submitted before')
            busy = self._running is not None or bool(self._queue)
            if self._closing:
                refused = (Outcome.SHUTDOWN, 'planner is shutting down')
            elif job.canceled:
                refused = (Outcome.CANCELED, 'canceled before its solve started')
            elif self.policy == 'reject' and busy:
                first = self._running or self._queue[0]
                refused = (Outcome.BUSY, f'planner busy with {first.label} (goal policy reject)')
            elif self.policy == 'preempt':
                dropped = list(self._queue)
                self._queue.clear()
                for old in dropped:
                    old.preempted = True
                if self._running is not None:
                    self._running.preempted = True
            elif len(self._queue) >= self.queue_size:
                refused = (Outcome.BUSY, f'queue full ({len(self._queue)} goals waiting)')
            if refused is None:
                job.state = 'queued'
                self._queue.append(job)
                self._cond.notify_all()
        for old in dropped:
            self._end(old, outcome=Outcome.PREEMPTED,
                      message=f'preempted by {job.label} before it started')
        if refused is not None:
            self._end(job, outcome=refused[0], message=refused[1])
            return refused[0]
        return None

    def cancel(self, job):
        """Cancel ``job``: ``'admitted'`` or ``'queued'`` (it ended CANCELED now),
        ``'preparing'`` (it ends CANCELED once prepared), ``'running'`` (its ``should_stop`` is
        now true; it ends when its solve returns) or ``'done'``/``'new'`` (nothing to do)."""
        with self._cond:
            state = job.state
            if state == 'queued':
                self._queue.remove(job)
            elif state == 'admitted':
                self._intake.remove(job)
            elif state in ('running', 'preparing'):
                job.canceled = True
        if state in ('queued', 'admitted'):
            self._end(job, outcome=Outcome.CANCELED, message=f'canceled while {state}')
        return state

    def close(self, timeout=30.0):
        """Stop taking jobs, end the waiting ones (SHUTDOWN), ask the running one to stop and
        join the worker (at most ``timeout`` s). Idempotent."""
        with self._cond:
            self._closing = True
            if self._running is not None:
                self._running.aborted = True
            pending = list(self._intake) + list(self._queue)
            self._intake.clear()
            self._queue.clear()
            self._cond.notify_all()
        for job in pending:
            job.aborted = True
            self._end(job, outcome=Outcome.SHUTDOWN, message='planner shut down')
        for thread in (self._intake_thread, self._worker):
            if threading.current_thread() is not thread:
                thread.join(timeout)

    # ------------------------------------------------------------------------------ worker
    def _call(self, fn, job):
        if fn is None:
            return
        try:
            fn(job)
        except Exception as exc:    # a callback bug must not lose the job or the worker
            self._log(f'{job.label}: {getattr(fn, "__name__", fn)} raised {exc!r}\n'
                      f'{traceback.format_exc()}')

    def _end(self, job, result=None, outcome=None, message='', error=''):
        """End ``job`` once (a second call is ignored): set its fields, report it."""
        with self._cond:
            if job.state == 'done':
                return False
            job.state = 'done'
        job.result, job.outcome, job.message, job.error = result, outcome, str(message), error
        self._call(self._on_done, job)
        job.done.set()
        return True

    def _take_in(self):
        """The intake thread: prepare the admitted jobs in arrival order, then submit them."""
        while True:
            with self._cond:
                while not self._intake and not self._closing:
                    self._cond.wait()
                if self._closing:
                    return
                job = self._intake.popleft()
                job.state = 'preparing'
            try:
                refused = self._prepare_fn(job) if self._prepare_fn is not None else None
            except Exception as exc:   # a validation bug must still answer the job
                self._log(f'{job.label}: preparing it raised {exc!r}\n{traceback.format_exc()}')
                refused = (Outcome.INTERNAL_ERROR, f'cannot validate the goal: {exc!r}')
            try:
                if refused is not None:
                    self._end(job, outcome=refused[0], message=refused[1])
                else:
                    self.submit(job)
            except Exception as exc:   # never lose a job, never kill the intake
                self._log(f'{job.label}: submitting it raised {exc!r}\n'
                          f'{traceback.format_exc()}')
                self._end(job, outcome=Outcome.INTERNAL_ERROR, message=f'internal error: {exc!r}')

    def _work(self):
        while True:
            with self._cond:
                while not self._queue and not self._closing:
                    self._cond.wait()
                if self._closing:
                    return
                job = self._queue.popleft()
                job.state = 'running'
                self._running = job
            try:
                self._call(self._on_start, job)
                if job.should_stop():
                    self._end(job, outcome=job.stop_outcome(),
                              message='canceled before its solve started')
                else:
                    self._end(job, result=self._solve_fn(job))
            except Exception as exc:   # never lose a result, never kill the worker
                text = traceback.format_exc()
                self._log(f'{job.label}: solve raised {exc!r}\n{text}')
                self._end(job, outcome=Outcome.INTERNAL_ERROR, message=f'solve failed: {exc!r}',
                          error=text)
            finally:
                with self._cond:
                    self._running = None
                    self._cond.notify_all()
