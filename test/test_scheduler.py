"""The planner's goal scheduler without a ROS graph: policies, queue bound, cancel, preempt,
close, a failing solve, and every job answered exactly once under concurrent submits."""
import threading
import time

import pytest

from ciscvx_core.outcome import Outcome
from ciscvx_ros.planner.scheduler import GOAL_POLICIES, Job, Scheduler, capped_time_limit


class Solver:
    """``solve_fn`` whose jobs run until released (``gate``) or asked to stop; records order."""

    def __init__(self):
        self.started, self.finished = [], []
        self.gate = threading.Event()
        self.running = threading.Event()

    def __call__(self, job):
        self.started.append(job.name)
        self.running.set()
        while not self.gate.is_set() and not job.should_stop():
            time.sleep(0.002)
        self.running.clear()
        self.finished.append(job.name)
        return ('stopped' if job.should_stop() else 'solved', job.name)


class Recorder:
    """``on_done`` callback: counts the ends of each job."""

    def __init__(self):
        self.lock = threading.Lock()
        self.ends = {}
        self.event_set_before = []            # on_done runs before job.done is set

    def __call__(self, job):
        with self.lock:
            self.event_set_before.append(job.done.is_set())
            self.ends.setdefault(job.name, []).append((job.outcome, job.result, job.message))


def make(policy='queue', queue_size=8, solver=None):
    solver = solver or Solver()
    done = Recorder()
    sched = Scheduler(solver, policy, queue_size, on_done=done)
    return sched, solver, done


def wait(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.002)
    return predicate()


def start_running(sched, solver, name='a'):
    job = Job(name)
    assert sched.submit(job) is None
    assert solver.running.wait(5.0) and sched.running is job
    return job


def test_policy_queue_runs_jobs_in_order_one_at_a_time():
    sched, solver, done = make('queue')
    a = start_running(sched, solver)
    b, c = Job('b'), Job('c')
    assert sched.submit(b) is None and sched.submit(c) is None
    assert sched.queued == (b, c) and b.state == 'queued'
    solver.gate.set()
    assert c.done.wait(5.0) and a.done.is_set() and b.done.is_set()
    assert solver.started == ['a', 'b', 'c'] and solver.finished == ['a', 'b', 'c']
    for job in (a, b, c):
        assert job.outcome is None and job.result == ('solved', job.name)
        assert done.ends[job.name] == [(None, job.result, '')]
    sched.close()


def test_policy_queue_full_answers_busy():
    sched, solver, done = make('queue', queue_size=2)
    start_running(sched, solver)
    waiting = [Job('w1'), Job('w2')]
    assert all(sched.submit(j) is None for j in waiting)
    over = Job('over')
    assert sched.submit(over) is Outcome.BUSY
    assert over.done.is_set() and over.outcome is Outcome.BUSY and 'queue full' in over.message
    assert sched.queued == tuple(waiting)
    sched.configure(queue_size=3)            # the bound applies to the next submit
    assert sched.submit(Job('fits')) is None
    solver.gate.set()
    assert wait(lambda: len(done.ends) == 5)
    sched.close()


def test_policy_reject_answers_busy_while_a_job_runs():
    sched, solver, done = make('reject')
    a = start_running(sched, solver)
    b = Job('b')
    assert sched.submit(b) is Outcome.BUSY
    assert b.outcome is Outcome.BUSY and 'a' in b.message and 'reject' in b.message
    assert not a.should_stop() and sched.running is a       # the running job is untouched
    solver.gate.set()
    assert a.done.wait(5.0) and a.result == ('solved', 'a')
    assert wait(lambda: sched.running is None)
    c = Job('c')
    assert sched.submit(c) is None and c.done.wait(5.0)    # idle again: accepted
    sched.close()


def test_policy_preempt_stops_the_running_job_and_drops_the_waiting_ones():
    sched, solver, done = make('preempt')
    a = start_running(sched, solver)
    b = Job('b')
    assert sched.submit(b) is None
    assert a.preempted and a.should_stop()
    c = Job('c')                               # b may still wait: it is preempted by c
    assert sched.submit(c) is None
    assert a.done.wait(5.0) and a.result == ('stopped', 'a')   # the solve returned its result
    assert b.done.wait(5.0)
    if b.outcome is not None:                  # dropped before it started
        assert b.outcome is Outcome.PREEMPTED and 'preempted by c' in b.message
    else:                                      # or it had started and was stopped
        assert b.result == ('stopped', 'b')
    solver.gate.set()
    assert c.done.wait(5.0) and c.result == ('solved', 'c') and not c.preempted
    sched.close()


def test_cancel_of_a_queued_job_ends_it_at_once_and_of_the_running_one_stops_it():
    sched, solver, done = make('queue')
    a = start_running(sched, solver)
    b = Job('b')
    sched.submit(b)
    assert sched.cancel(b) == 'queued'
    assert b.done.is_set() and b.outcome is Outcome.CANCELED and 'queued' in b.message
    assert sched.running is a and not a.should_stop()
    assert sched.cancel(a) == 'running' and a.should_stop() and a.canceled
    assert a.done.wait(5.0) and a.result == ('stopped', 'a') and a.outcome is None
    assert sched.cancel(a) == 'done' and sched.cancel(b) == 'done'
    assert solver.started == ['a']
    assert [len(v) for v in done.ends.values()] == [1, 1]
    sched.close()


def test_a_job_stopped_before_its_solve_started_ends_with_the_reason():
    def on_start(job):
        job.preempted = True                   # as if a newer goal came between pop and start

    calls = []
    sched = Scheduler(lambda job: calls.append(job.name), on_start=on_start)
    x = Job('x')
    sched.submit(x)
    assert x.done.wait(5.0) and x.outcome is Outcome.PREEMPTED and calls == []
    assert 'before its solve started' in x.message
    sched.close()


def test_close_aborts_the_running_job_and_ends_the_waiting_ones():
    sched, solver, done = make('queue')
    a = start_running(sched, solver)
    waiting = [Job(f'w{k}') for k in range(3)]
    for j in waiting:
        sched.submit(j)
    t0 = time.monotonic()
    sched.close(timeout=5.0)
    assert time.monotonic() - t0 < 5.0 and not sched.alive and sched.closed
    assert a.done.is_set() and a.aborted and a.result == ('stopped', 'a')
    for j in waiting:
        assert j.outcome is Outcome.SHUTDOWN and j.aborted and 'shut down' in j.message
    late = Job('late')
    assert sched.submit(late) is Outcome.SHUTDOWN and 'shutting down' in late.message
    assert solver.started == ['a']
    assert all(len(v) == 1 for v in done.ends.values()) and len(done.ends) == 5
    sched.close()                              # idempotent


def test_an_exception_in_solve_fn_is_an_internal_error_and_the_worker_lives_on():
    logged = []

    def solve(job):
        if job.name == 'bug':
            raise RuntimeError('injected bug')
        return 'ok'

    sched = Scheduler(solve, log=logged.append)
    bug, after = Job('bug'), Job('after')
    sched.submit(bug)
    sched.submit(after)
    assert after.done.wait(5.0) and bug.done.is_set()
    assert bug.outcome is Outcome.INTERNAL_ERROR and 'injected bug' in bug.message
    assert 'Traceback' in bug.error and any('injected bug' in line for line in logged)
    assert after.result == 'ok' and sched.alive
    sched.close()


def test_a_failing_callback_loses_neither_the_job_nor_the_worker():
    logged = []

    def on_done(job):
        raise ValueError('callback bug')

    sched = Scheduler(lambda job: 'ok', on_start=on_done, on_done=on_done, log=logged.append)
    jobs = [Job('a'), Job('b')]
    for j in jobs:
        sched.submit(j)
    assert all(j.done.wait(5.0) for j in jobs) and [j.result for j in jobs] == ['ok', 'ok']
    assert len(logged) == 4 and sched.alive
    sched.close()


@pytest.mark.parametrize('policy', GOAL_POLICIES)
def test_every_job_is_answered_exactly_once_under_concurrent_submits(policy):
    """100 jobs from 5 threads, with cancels of some of them and a close at the end: each job
    ends once, with a result or an outcome of the schedule."""
    def solve(job):
        time.sleep(0.001)
        return job.name

    done = Recorder()
    sched = Scheduler(solve, policy, queue_size=10, on_done=done)
    jobs = [Job(f'j{k}') for k in range(100)]

    def client(part):
        for k, job in enumerate(part):
            sched.submit(job)
            if k % 4 == 3:
                sched.cancel(part[k - 1])

    threads = [threading.Thread(target=client, args=(jobs[i::5],)) for i in range(5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30.0)
    sched.close(timeout=10.0)
    assert all(j.done.is_set() for j in jobs)
    assert sorted(done.ends) == sorted(j.name for j in jobs)
    assert all(len(ends) == 1 for ends in done.ends.values())
    assert not any(done.event_set_before)
    allowed = {None, Outcome.BUSY, Outcome.PREEMPTED, Outcome.CANCELED, Outcome.SHUTDOWN}
    for j in jobs:
        assert j.outcome in allowed, (j.name, j.outcome)
        assert (j.result == j.name) == (j.outcome is None)
    if policy == 'reject':
        assert any(j.outcome is Outcome.BUSY for j in jobs)
    if policy == 'preempt':
        assert not any(j.outcome is Outcome.BUSY for j in jobs)


# ------------------------------------------------------------------------------------------------
# the intake: admit() does no work in the caller; prepare_fn runs on the intake thread
# ------------------------------------------------------------------------------------------------
class Preparer:
    """``prepare_fn``: records the thread and order; jobs named ``bad*`` fail validation,
    ``bug*`` raise; each takes ``delay`` s, or waits for ``gate`` when one is given."""

    def __init__(self, delay=0.0, gate=None):
        self.delay, self.gate = delay, gate
        self.seen, self.threads = [], set()
        self.preparing = threading.Event()

    def __call__(self, job):
        self.seen.append(job.name)
        self.threads.add(threading.current_thread().name)
        self.preparing.set()
        if self.gate is not None:
            assert self.gate.wait(10.0)
        time.sleep(self.delay)
        if job.name.startswith('bad'):
            return Outcome.INVALID_STATE, f'{job.name} is not a goal'
        if job.name.startswith('bug'):
            raise RuntimeError('injected validation bug')
        return None


def test_admit_returns_at_once_and_prepares_in_arrival_order_on_the_intake_thread():
    prep = Preparer(delay=0.05)
    solver, done = Solver(), Recorder()
    solver.gate.set()
    sched = Scheduler(solver, 'queue', 8, on_done=done, prepare_fn=prep)
    jobs = [Job(n) for n in ('a', 'bad1', 'b', 'c')]
    t0 = time.monotonic()
    assert all(sched.admit(j) is None for j in jobs)
    assert time.monotonic() - t0 < 0.05        # four 50 ms validations ran elsewhere
    assert all(j.done.wait(5.0) for j in jobs)
    assert prep.seen == ['a', 'bad1', 'b', 'c'] and prep.threads == {'planner-solve-intake'}
    assert jobs[1].outcome is Outcome.INVALID_STATE and 'not a goal' in jobs[1].message
    assert solver.started == ['a', 'b', 'c']
    assert all(len(v) == 1 for v in done.ends.values()) and len(done.ends) == 4
    with pytest.raises(ValueError, match='submitted before'):
        sched.admit(jobs[0])
    sched.close()


def test_the_policy_applies_after_preparation():
    solver, done = Solver(), Recorder()
    sched = Scheduler(solver, 'reject', on_done=done, prepare_fn=Preparer())
    a = Job('a')
    assert sched.admit(a) is None and solver.running.wait(5.0)
    b = Job('b')
    assert sched.admit(b) is None and b.done.wait(5.0)
    assert b.outcome is Outcome.BUSY and 'busy with a' in b.message
    solver.gate.set()
    assert a.done.wait(5.0) and a.result == ('solved', 'a')
    sched.close()


def test_a_prepare_fn_that_raises_is_an_internal_error_and_the_intake_lives_on():
    logged = []
    sched = Scheduler(lambda job: 'ok', prepare_fn=Preparer(), log=logged.append)
    bug, after = Job('bug'), Job('after')
    sched.admit(bug)
    sched.admit(after)
    assert after.done.wait(5.0) and after.result == 'ok'
    assert bug.outcome is Outcome.INTERNAL_ERROR and 'injected validation bug' in bug.message
    assert any('injected validation bug' in line for line in logged) and sched.alive
    sched.close()


def test_cancel_reaches_jobs_waiting_for_or_in_the_intake():
    gate = threading.Event()
    prep = Preparer(gate=gate)
    solver, done = Solver(), Recorder()
    solver.gate.set()
    sched = Scheduler(solver, 'queue', on_done=done, prepare_fn=prep)
    a, b = Job('a'), Job('b')
    sched.admit(a)
    sched.admit(b)
    assert prep.preparing.wait(5.0) and a.state == 'preparing'
    assert sched.admitted == (b,)
    assert sched.cancel(b) == 'admitted'
    assert b.done.is_set() and b.outcome is Outcome.CANCELED and 'admitted' in b.message
    assert sched.cancel(a) == 'preparing' and not a.done.is_set()
    gate.set()
    assert a.done.wait(5.0) and a.outcome is Outcome.CANCELED
    assert solver.started == [] and prep.seen == ['a']
    assert all(len(v) == 1 for v in done.ends.values())
    sched.close()


def test_close_ends_the_jobs_of_the_intake_and_a_full_intake_answers_busy():
    gate = threading.Event()
    prep = Preparer(gate=gate)
    done = Recorder()
    sched = Scheduler(lambda job: 'ok', on_done=done, prepare_fn=prep, intake_size=2)
    first, w1, w2, over = Job('first'), Job('w1'), Job('w2'), Job('over')
    for j in (first, w1, w2):
        assert sched.admit(j) is None
        if j is first:
            assert prep.preparing.wait(5.0)     # taken by the intake: no longer waiting
    assert sched.admit(over) is Outcome.BUSY and 'intake full' in over.message
    closer = threading.Thread(target=sched.close, kwargs=dict(timeout=5.0))
    closer.start()
    assert wait(lambda: w1.done.is_set() and w2.done.is_set())
    assert w1.outcome is Outcome.SHUTDOWN and w2.outcome is Outcome.SHUTDOWN
    gate.set()                                   # the one being prepared ends SHUTDOWN too
    closer.join(10.0)
    assert first.outcome is Outcome.SHUTDOWN and not sched.alive
    late = Job('late')
    assert sched.admit(late) is Outcome.SHUTDOWN and 'shutting down' in late.message
    assert all(len(v) == 1 for v in done.ends.values()) and len(done.ends) == 5


@pytest.mark.parametrize('policy', GOAL_POLICIES)
def test_a_burst_of_admitted_jobs_is_answered_exactly_once(policy):
    """100 jobs admitted from 4 threads at once (some invalid, some canceled), a close at the
    end: each ends once, with a result or a typed outcome; none is lost."""
    def solve(job):
        time.sleep(0.002)
        return job.name

    done = Recorder()
    sched = Scheduler(solve, policy, queue_size=4, on_done=done,
                      prepare_fn=Preparer(delay=0.0005))
    jobs = [Job(f'bad{k}' if k % 7 == 0 else f'j{k}') for k in range(100)]
    barrier = threading.Barrier(4)

    def client(part):
        barrier.wait()
        for k, job in enumerate(part):
            assert sched.admit(job) is None
            if k % 5 == 4:
                sched.cancel(part[k - 2])

    threads = [threading.Thread(target=client, args=(jobs[i::4],)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30.0)
    assert wait(lambda: all(j.done.is_set() for j in jobs), 30.0)
    sched.close(timeout=10.0)
    assert sorted(done.ends) == sorted(j.name for j in jobs)
    assert all(len(ends) == 1 for ends in done.ends.values())
    allowed = {None, Outcome.BUSY, Outcome.PREEMPTED, Outcome.CANCELED, Outcome.INVALID_STATE}
    for j in jobs:
        assert j.outcome in allowed, (j.name, j.outcome)
        invalid = j.name.startswith('bad') and j.outcome is not Outcome.CANCELED
        assert (j.outcome is Outcome.INVALID_STATE) == invalid
        assert (j.result == j.name) == (j.outcome is None)


def test_configure_rejects_unknown_policies():
    sched = Scheduler(lambda job: None)
    with pytest.raises(ValueError, match='goal policy'):
        sched.configure(policy='lifo')
    with pytest.raises(ValueError, match='queue size'):
        sched.configure(queue_size=0)
    with pytest.raises(ValueError, match='goal policy'):
        Scheduler(lambda job: None, policy='fifo')
    assert sched.policy == 'queue'
    sched.close()


def test_a_goal_may_lower_the_time_limit_never_raise_or_lift_it():
    assert capped_time_limit(10.0, 3.0) == 3.0
    assert capped_time_limit(10.0, 60.0) == 10.0
    assert capped_time_limit(10.0, 0.0) == 10.0      # 0 = none: not allowed past the cap
    assert capped_time_limit(0.0, 3.0) == 3.0        # no cap: the goal's own limit
    assert capped_time_limit(0.0, 0.0) == 0.0


def test_the_scheduler_imports_without_rclpy():
    import subprocess
    import sys
    from conftest import REPO
    code = ('import sys; import ciscvx_ros.planner.scheduler; '
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "ciscvx_interfaces")); assert not bad, bad; print("ok")')
    proc = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == 'ok', proc.stderr[-2000:]
