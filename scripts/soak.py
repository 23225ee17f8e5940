#!/usr/bin/env python3
"""Soak test of the planner (not in CI): a steady goal rate for minutes, bursts, oversized goals.

    .venv/bin/python scripts/soak.py --duration 240                 # planner in a subprocess
    .venv/bin/python scripts/soak.py --duration 60 --planner inprocess
    .venv/bin/python scripts/soak.py --result-timeout 60 --json benchmarks/results/soak.json

``--clients`` client threads send goals at ``--rate`` goals/s in all, without waiting for the
answers (they arrive in callbacks), each one of: a valid small goal (monopod, 5 nodes, a few SCP
iterations), a malformed goal (from a fixed, seeded set of bad fields), a long goal that is
canceled after a random delay, or a goal (valid or not) on the ``~/goal`` topic. On top of that:
every ``--burst-every`` s a burst of ``--burst-size`` tiny goals sent at once, and every
``--oversized-every`` s an oversized goal, in turn: ``--oversized-keys`` unknown solver
overrides, a request id of ``--oversized-id-bytes`` characters, an ``initial_qpos`` of
``--oversized-qpos`` entries. Every action goal must be answered within ``--answer-timeout``; the
answer is checked against what was sent:

* answered: a result arrived; it must carry an ErrorCode constant of the expected kind (a
  validation code for a malformed goal; a solve outcome, BUSY or PREEMPTED for a valid one;
  CANCELED or an outcome for a canceled one) and a plan never marked valid unless converged;
* failed: an unexpected code or an invalid plan, or lost: not accepted, or no result in time;
* topic goals: each must get exactly one Plan with its request id on ``~/plan`` (answered,
  lost, duplicates);
* crashed: the planner died (its process exited, or it stopped answering ``get_robot_info``).

RSS of the planner process is sampled every ``--sample-s`` seconds. A JSON report goes to
``--report`` (with the RSS samples and failure texts); ``--json FILE`` also writes the run's
figures alone (settings, counts, lost, answer-time percentiles and ``p99_answer_s``, codes, crash,
RSS at start/end/max), the file whose numbers the docs show (``benchmarks/results/soak.json``).
Traffic stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a private ROS_DOMAIN_ID).
Every loop is bounded by the deadline and ``--max-goals``; after the deadline the soak waits at
most ``--answer-timeout`` for the last answers (action results and topic goals' Plans).
"""
import argparse
import json
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.environ.setdefault('XLA_FLAGS', '--xla_cpu_enable_concurrency_optimized_scheduler=false')
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
sys.path.insert(0, REPO)

SOLVER = dict(nodes=5, substeps=4, verify_substeps=10, max_iterations=5)
Q0 = []      # the monopod's standing pose (from the core, in main)


def planner_args(policy, result_timeout, queue_size):
    args = ['-p', 'robots:=[monopod]', '-p', 'preload_terrains:=[flat]',
            '-p', f'goal_policy:={policy}', '-p', f'result_timeout_s:={float(result_timeout)}',
            '-p', f'queue_size:={int(queue_size)}', '-p', 'solver.time_limit_s:=30.0']
    for k, v in SOLVER.items():
        args += ['-p', f'solver.{k}:={v}']
    return args


class InProcessPlanner:
    def __init__(self, policy, result_timeout, queue_size):
        import rclpy
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.parameter import Parameter
        from ciscvx_ros.planner import PlannerNode
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        overrides = [Parameter('robots', value=['monopod']),
                     Parameter('preload_terrains', value=['flat']),
                     Parameter('goal_policy', value=policy),
                     Parameter('result_timeout_s', value=float(result_timeout)),
                     Parameter('queue_size', value=int(queue_size)),
                     Parameter('solver.time_limit_s', value=30.0)]
        overrides += [Parameter('solver.' + k, value=v) for k, v in SOLVER.items()]
        self.node = PlannerNode(context=self.context, parameter_overrides=overrides)
        self.executor = MultiThreadedExecutor(num_threads=int(queue_size) + 4,
                                              context=self.context)
        self.executor.add_node(self.node)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self.pid = os.getpid()

    def _spin(self):
        while not self._stop and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def alive(self):
        return self._thread.is_alive() and self.node.scheduler.alive

    def close(self):
        self._stop = True
        self._thread.join(10.0)
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown(timeout_sec=5.0)
        if self.context.ok():
            import rclpy
            rclpy.shutdown(context=self.context)


class SubprocessPlanner:
    def __init__(self, policy, result_timeout, queue_size, log_path):
        env = dict(os.environ, PYTHONPATH=REPO, PYTHONUNBUFFERED='1')
        self.log = open(log_path, 'w')
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'ciscvx_ros.planner', '--ros-args',
             *planner_args(policy, result_timeout, queue_size), '--log-level', 'warn'],
            cwd=REPO, env=env, stdout=self.log, stderr=subprocess.STDOUT)
        self.pid = self.proc.pid

    def alive(self):
        return self.proc.poll() is None

    def close(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10.0)
        self.log.close()
        return self.proc.returncode


# ------------------------------------------------------------------------------------------------
# goals
# ------------------------------------------------------------------------------------------------
def valid_goal(rng, request_id, **overrides):
    from ciscvx_interfaces.msg import GoalState
    from diagnostic_msgs.msg import KeyValue
    g = GoalState(request_id=request_id, robot='monopod', min_final_time=0.5,
                  max_final_time=rng.choice([0.8, 1.0, 1.2]))
    g.terrain.type = 'flat'
    g.initial_qpos = list(Q0)
    g.goal_qpos = [Q0[0] + rng.uniform(0.05, 0.3), math.nan, math.nan, math.nan]
    overrides.setdefault('max_iterations', rng.randint(1, 5))
    overrides.setdefault('seed', rng.randint(0, 1000))
    g.solver_overrides = [KeyValue(key=k, value=str(v)) for k, v in overrides.items()]
    return g


def malformed_goal(rng, request_id):
    from diagnostic_msgs.msg import KeyValue
    g = valid_goal(rng, request_id)
    kind = rng.randrange(10)
    if kind == 0:
        g.robot = rng.choice(['hexapod', '', 'Monopod', 'x' * rng.randint(1, 2000)])
    elif kind == 1:
        g.terrain.type = rng.choice(['lava', 'sinus', '???'])
    elif kind == 2:
        g.initial_qpos = [0.0] * rng.choice([0, 1, 3, 5, 1000])
    elif kind == 3:
        g.initial_qpos = [Q0[0], rng.choice([math.inf, -math.inf, math.nan]), Q0[2], Q0[3]]
    elif kind == 4:
        g.goal_qpos = [0.0, math.nan, math.nan, rng.choice([3.0, -7.0, 1e9])]
    elif kind == 5:
        g.min_final_time, g.max_final_time = rng.choice([(0.0, 1.0), (1.0, 0.5), (-1.0, -2.0),
                                                         (math.nan, 1.0), (0.5, math.inf)])
    elif kind == 6:
        g.solver_overrides = [KeyValue(key=rng.choice(['speed', '', 'nodes ']),
                                       value=rng.choice(['1', 'x', 'nan']))] * 2
    elif kind == 7:
        g.solver_overrides = [KeyValue(key=rng.choice(['nodes', 'w_px', 'alpha']),
                                       value=rng.choice(['0', '-1', '1e999', '9' * 300, 'x']))]
    elif kind == 8:
        g.initial_qvel = [0.0] * rng.choice([1, 7])
    else:
        g.initial_qpos = [Q0[0], Q0[1] - rng.uniform(0.01, 5.0), Q0[2], Q0[3]]   # underground
    return g


OVERSIZED_KINDS = ('keys', 'request_id', 'qpos')


class Oversized:
    """Oversized goals, built once (their big fields are shared between sends): ``keys``
    ``--oversized-keys`` unknown solver overrides, ``request_id`` a request id of
    ``--oversized-id-bytes`` characters, ``qpos`` an ``initial_qpos`` of ``--oversized-qpos``
    entries. A ``request_id`` goal is otherwise valid."""

    def __init__(self, args):
        import array
        from diagnostic_msgs.msg import KeyValue
        self.keys = [KeyValue(key=f'no_such_setting_{k}', value='1')
                     for k in range(args.oversized_keys)]
        self.qpos = array.array('d', bytes(8 * args.oversized_qpos))
        self.id_tail = 'r' * max(0, args.oversized_id_bytes - 32)

    def goal(self, rng, kind, request_id):
        g = valid_goal(rng, request_id, max_iterations=1)
        if kind == 'keys':
            g.solver_overrides = self.keys
        elif kind == 'qpos':
            g.initial_qpos = self.qpos
        else:
            g.request_id = request_id + '-' + self.id_tail
        return g


# ------------------------------------------------------------------------------------------------
# the run
# ------------------------------------------------------------------------------------------------
class Tally:
    """What was sent and how it was answered. An action goal is ``answered`` once its result
    arrived (right or wrong), ``failed`` when the answer was wrong or never came, ``lost`` when
    it never came (not accepted, or no result within ``--answer-timeout``). A topic goal is
    answered by one Plan on ``~/plan`` with its request id."""

    def __init__(self):
        self.lock = threading.Lock()
        self.counts = dict(sent=0, answered=0, failed=0, lost=0, topic=0, topic_answered=0,
                           topic_lost=0, topic_duplicates=0, bursts=0, client_errors=0)
        self.by_kind = {}
        self.codes = {}
        self.failures = []
        self.answer_s = []            # seconds from send to result, every answered action goal
        self.topic_ids = {}           # request id -> plans received

    def sent(self, kind):
        with self.lock:
            k = self.by_kind.setdefault(kind, dict(sent=0, answered=0, failed=0, lost=0))
            self.counts['sent'] += 1
            k['sent'] += 1

    def add(self, kind, ok, code=None, why='', seconds=None):
        from ciscvx_ros import convert
        with self.lock:
            k = self.by_kind[kind]
            if seconds is not None:
                self.counts['answered'] += 1
                k['answered'] += 1
                self.answer_s.append(seconds)
            else:
                self.counts['lost'] += 1
                k['lost'] += 1
            if not ok:
                self.counts['failed'] += 1
                k['failed'] += 1
            if code is not None:
                name = convert.error_name(code)
                self.codes[name] = self.codes.get(name, 0) + 1
            if not ok and len(self.failures) < 50:
                self.failures.append(f'{kind}: {why}'[:300])

    def topic_unanswered(self):
        with self.lock:
            return sum(1 for n in self.topic_ids.values() if n == 0)

    def on_plan(self, plan):
        rid = plan.request_id[:64]
        with self.lock:
            if rid in self.topic_ids:
                self.topic_ids[rid] += 1


def check_answer(kind, res, expected):
    """(ok, code, why) of one action result."""
    from ciscvx_interfaces.msg import ErrorCode, Plan
    from ciscvx_ros import convert
    r = res.result
    code = r.error_code.value
    if code not in convert.ERROR_NAMES:
        return False, None, f'unknown error code {code}'
    if code not in expected:
        return False, code, f'{convert.error_name(code)} for a {kind} goal: {r.error_msg[:200]}'
    if code != ErrorCode.NONE and not r.error_msg:
        return False, code, 'no error message'
    p = r.plan
    if p.valid != (p.status == Plan.STATUS_CONVERGED and code == ErrorCode.NONE):
        return False, code, f'plan valid={p.valid} with status {p.status_text}'
    return True, code, ''


class Expect:
    """The ErrorCodes each kind of goal may be answered with."""

    def __init__(self):
        from ciscvx_interfaces.msg import ErrorCode
        from ciscvx_ros import convert
        self.validation = {ErrorCode.UNKNOWN_ROBOT, ErrorCode.UNKNOWN_TERRAIN,
                           ErrorCode.INVALID_STATE, ErrorCode.GOAL_OUTSIDE_LIMITS,
                           ErrorCode.INVALID_HORIZON, ErrorCode.INVALID_SOLVER_OVERRIDE}
        self.outcomes = {code for o, (_, code) in convert.OUTCOME_CODES.items()
                         if o.kind == 'solve'} | {ErrorCode.BUSY, ErrorCode.PREEMPTED}
        self.by_kind = dict(
            valid=self.outcomes, burst=self.outcomes | self.validation,
            malformed=self.validation, cancel=self.outcomes | {ErrorCode.CANCELED},
            oversized_keys={ErrorCode.INVALID_SOLVER_OVERRIDE},
            oversized_qpos={ErrorCode.INVALID_STATE},
            oversized_request_id=self.outcomes | self.validation)


class Sender:
    """Sends action goals without waiting for them: the answer arrives in callbacks (the soak
    client executor); ``cancel`` goals are canceled after a random delay by :meth:`tick`."""

    def __init__(self, args, tally, expect):
        self.args, self.tally, self.expect = args, tally, expect
        self.lock = threading.Lock()
        self.pending = {}              # request id -> (kind, t_sent)
        self.cancels = []              # (t, handle)

    def send(self, client, kind, goal, cancel_after=None):
        from ciscvx_interfaces.action import PlanTrajectory
        rid = goal.request_id[:64]
        t_sent = time.monotonic()
        with self.lock:
            self.pending[rid] = (kind, t_sent)
        self.tally.sent(kind)
        fut = client.send_goal_async(PlanTrajectory.Goal(goal=goal))

        def on_result(rf):
            with self.lock:
                if self.pending.pop(rid, None) is None:
                    return                 # already counted lost
            try:
                ok, code, why = check_answer(kind, rf.result(), self.expect.by_kind[kind])
            except Exception as exc:
                ok, code, why = False, None, f'result raised {exc!r}'
            self.tally.add(kind, ok, code, f'{rid}: {why}', time.monotonic() - t_sent)

        def on_goal(gf):
            try:
                handle = gf.result()
            except Exception:
                handle = None
            if handle is None or not handle.accepted:
                with self.lock:
                    self.pending.pop(rid, None)
                self.tally.add(kind, False, why=f'{rid}: goal not accepted')
                return
            handle.get_result_async().add_done_callback(on_result)
            if cancel_after is not None:
                with self.lock:
                    self.cancels.append((time.monotonic() + cancel_after, handle))

        fut.add_done_callback(on_goal)

    def tick(self):
        """Send the cancels that are due; count as lost the goals older than the answer
        timeout."""
        now = time.monotonic()
        with self.lock:
            due = [h for t, h in self.cancels if t <= now]
            self.cancels = [(t, h) for t, h in self.cancels if t > now]
            old = [(rid, kind) for rid, (kind, t) in self.pending.items()
                   if now - t > self.args.answer_timeout]
            for rid, _ in old:
                del self.pending[rid]
        for h in due:
            h.cancel_goal_async()
        for rid, kind in old:
            self.tally.add(kind, False, why=f'{rid}: no result in {self.args.answer_timeout:g} s')

    def outstanding(self):
        with self.lock:
            return len(self.pending)


def client_loop(k, args, deadline, tally, stop, budget, sender, oversized):
    """Client ``k``: goals at ``--rate / --clients`` per second until the deadline; one
    oversized goal (kinds in turn) every ``--oversized-every`` s (client 0)."""
    rng = random.Random(args.seed * 1000 + k)
    client, pub = args.endpoints[k]     # made in the main thread (see main)
    if not client.wait_for_server(timeout_sec=60.0):
        with tally.lock:
            tally.failures.append(f'client {k}: no action server')
        return
    period = args.clients / args.rate
    next_t = time.monotonic() + rng.uniform(0.0, period)
    next_big = time.monotonic() + args.oversized_every / 2 if args.oversized_every > 0 else None
    n = 0
    while time.monotonic() < deadline and not stop.is_set():
        with tally.lock:
            if budget[0] <= 0:
                break
            budget[0] -= 1
        n += 1
        time.sleep(max(0.0, next_t - time.monotonic()))
        next_t += period
        try:
            if k == 0 and next_big is not None and time.monotonic() >= next_big:
                kind = OVERSIZED_KINDS[(n // 7) % len(OVERSIZED_KINDS)]
                sender.send(client, 'oversized_' + kind, oversized.goal(rng, kind, f'c{k}-{n}'))
                next_big += args.oversized_every
            else:
                one_goal(k, n, rng, client, pub, tally, sender)
        except Exception as exc:   # a client-side error is counted, not a planner failure
            with tally.lock:
                tally.counts['client_errors'] += 1
                if len(tally.failures) < 50:
                    tally.failures.append(f'client {k}: {exc!r}'[:300])
            time.sleep(0.1)


def one_goal(k, n, rng, client, pub, tally, sender):
    rid = f'c{k}-{n}'
    roll = rng.random()
    if roll < 0.10:                      # topic goal: answered by one Plan on ~/plan
        rid = 't' + rid
        with tally.lock:
            tally.counts['topic'] += 1
            tally.topic_ids[rid] = 0
        pub.publish(valid_goal(rng, rid) if rng.random() < 0.5 else malformed_goal(rng, rid))
    elif roll < 0.50:
        sender.send(client, 'valid', valid_goal(rng, rid))
    elif roll < 0.85:
        sender.send(client, 'malformed', malformed_goal(rng, rid))
    else:
        goal = valid_goal(rng, rid, max_iterations=100000, eps_px=0.0, eps_ep=0.0,
                          delta_min=1e-9, time_limit_s=20.0)
        sender.send(client, 'cancel', goal, cancel_after=rng.uniform(0.05, 0.6))


def burst_loop(args, deadline, tally, stop, sender):
    """Every ``--burst-every`` s, ``--burst-size`` tiny goals (one SCP iteration; every tenth
    malformed) sent at once, spread over the clients."""
    rng = random.Random(args.seed + 77)
    t_next = time.monotonic() + args.burst_every / 2
    b = 0
    while not stop.is_set():
        time.sleep(max(0.0, min(t_next, deadline) - time.monotonic()))
        if time.monotonic() >= deadline or stop.is_set():
            return
        b += 1
        goals = [malformed_goal(rng, f'b{b}-{i}') if i % 10 == 9
                 else valid_goal(rng, f'b{b}-{i}', max_iterations=1)
                 for i in range(args.burst_size)]
        for i, g in enumerate(goals):
            sender.send(args.endpoints[i % args.clients][0], 'burst', g)
        with tally.lock:
            tally.counts['bursts'] += 1
        t_next += args.burst_every


class Ros:
    """A context + executor in a thread for the soak's client nodes."""

    def __init__(self):
        import rclpy
        from rclpy.executors import MultiThreadedExecutor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.nodes = []
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def node(self, name):
        n = self.rclpy.create_node(name, context=self.context)
        self.nodes.append(n)
        self.executor.add_node(n)
        return n

    @staticmethod
    def wait(predicate, timeout):
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            time.sleep(0.005)
        return predicate()

    def close(self):
        self._stop = True
        self._thread.join(10.0)
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown(timeout_sec=5.0)
        if self.context.ok():
            self.rclpy.shutdown(context=self.context)


def health(ros, node, timeout=10.0):
    from ciscvx_interfaces.srv import GetRobotInfo
    if not hasattr(health, 'clients'):
        health.clients = {}
    cli = health.clients.get(id(node))
    if cli is None:
        cli = node.create_client(GetRobotInfo, '/planner/get_robot_info')
        health.clients[id(node)] = cli
    if not cli.wait_for_service(timeout_sec=timeout):
        return False
    fut = cli.call_async(GetRobotInfo.Request(robot='monopod'))
    return ros.wait(fut.done, timeout) and fut.result() is not None and fut.result().success


def percentiles(values):
    """p50, p99 and max of ``values`` (s), rounded; None each when empty."""
    if not values:
        return dict(p50=None, p99=None, max=None)
    v = sorted(values)

    def q(f):
        return round(v[min(len(v) - 1, int(math.ceil(f * len(v))) - 1)], 3)
    return dict(p50=q(0.50), p99=q(0.99), max=round(v[-1], 3))


def write_figures(path, args, report):
    """The soak's figures as JSON: the settings of the run, what was sent, answered and lost,
    the answer times, the error codes seen, whether the planner crashed, and its RSS (MiB) at
    start, end and max."""
    rss = report['rss_mib']
    c = report['counts']
    growth = (None if rss['start'] is None or rss['end'] is None or not c['sent']
              else round(1024.0 * (rss['end'] - rss['start']) / c['sent'], 2))
    figures = dict(
        settings=dict(duration_s=args.duration, planner=args.planner, clients=args.clients,
                      rate=args.rate, policy=args.policy, queue_size=args.queue_size,
                      result_timeout_s=args.result_timeout, answer_timeout_s=args.answer_timeout,
                      burst_every_s=args.burst_every, burst_size=args.burst_size,
                      oversized_every_s=args.oversized_every,
                      oversized_keys=args.oversized_keys,
                      oversized_id_bytes=args.oversized_id_bytes,
                      oversized_qpos=args.oversized_qpos,
                      max_goals=args.max_goals, seed=args.seed, solver=dict(SOLVER),
                      cores=os.cpu_count()),
        duration_s=report['duration_s'], traffic_s=report['traffic_s'],
        startup_s=report['startup_s'], counts=c,
        lost=c['lost'], p99_answer_s=report['answer_s']['p99'], answer_s=report['answer_s'],
        goals_per_s=report['goals_per_s'],
        by_kind=report['by_kind'], codes=report['codes'], crashed=report['crashed'],
        crash_reason=report['crash_reason'], planner_exit_code=report['planner_exit_code'],
        rss_mib=rss, rss_growth_kib_per_goal=growth)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as f:
        json.dump(figures, f, indent=1, sort_keys=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--duration', type=float, default=240.0, help='seconds of traffic')
    p.add_argument('--planner', choices=('subprocess', 'inprocess'), default='subprocess')
    p.add_argument('--clients', type=int, default=3)
    p.add_argument('--rate', type=float, default=10.0,
                   help='goals per second from all clients together (bursts come on top)')
    p.add_argument('--policy', choices=('reject', 'queue', 'preempt'), default='queue')
    p.add_argument('--queue-size', type=int, default=8)
    p.add_argument('--result-timeout', type=float, default=60.0,
                   help='planner result_timeout_s (results are kept that long after a goal)')
    p.add_argument('--answer-timeout', type=float, default=120.0)
    p.add_argument('--burst-every', type=float, default=60.0,
                   help='seconds between bursts (0: none)')
    p.add_argument('--burst-size', type=int, default=100, help='goals sent at once per burst')
    p.add_argument('--oversized-every', type=float, default=30.0,
                   help='seconds between oversized goals (0: none)')
    p.add_argument('--oversized-keys', type=int, default=100000,
                   help='solver overrides of an oversized goal')
    p.add_argument('--oversized-id-bytes', type=int, default=1 << 20,
                   help='characters of an oversized request id')
    p.add_argument('--oversized-qpos', type=int, default=1000000,
                   help='entries of an oversized initial_qpos')
    p.add_argument('--max-goals', type=int, default=200000)
    p.add_argument('--sample-s', type=float, default=10.0)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--report', default=os.path.join(REPO, 'out', 'soak', 'report.json'))
    p.add_argument('--json', default=None, metavar='FILE',
                   help="write the run's figures (no time series) to FILE")
    args = p.parse_args(argv)
    import psutil
    from ciscvx_core.pipeline import robot_model
    Q0[:] = [float(v) for v in robot_model('monopod').default_qpos]
    os.makedirs(os.path.dirname(os.path.abspath(args.report)), exist_ok=True)
    t_start = time.monotonic()
    if args.planner == 'subprocess':
        planner = SubprocessPlanner(args.policy, args.result_timeout, args.queue_size,
                                    os.path.splitext(args.report)[0] + '.planner.log')
    else:
        planner = InProcessPlanner(args.policy, args.result_timeout, args.queue_size)
    ros = Ros()
    args.ros = ros
    # Clients and publishers are made here, before any thread uses them: the first use of a
    # message type imports its type support, and doing that from several threads at once
    # raced in rosidl_generator_py here ("Object of type 'NoneType' is not an instance of
    # 'capsule'" from send_goal_async). Goals are sent from the client threads while the
    # executor spins, hence SafeActionClient (see ciscvx_ros/action_client.py), which also
    # sizes the action's services for bursts (qos.ACTION_SERVICES).
    from ciscvx_interfaces.action import PlanTrajectory
    from ciscvx_interfaces.msg import GoalState, Plan
    from ciscvx_ros import qos
    from ciscvx_ros.action_client import SafeActionClient
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    tally = Tally()
    args.endpoints = []
    for k in range(args.clients):
        node = ros.node(f'soak_client_{k}')
        args.endpoints.append((SafeActionClient(node, PlanTrajectory,
                                                '/planner/plan_trajectory'),
                               node.create_publisher(GoalState, '/planner/goal', qos.GOAL)))
    ros.node('soak_plans').create_subscription(
        Plan, '/planner/plan', tally.on_plan,
        QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos.BURST_DEPTH,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE))
    PlanTrajectory.Goal(goal=malformed_goal(random.Random(0), 'warm-up'))
    oversized = Oversized(args)
    sender = Sender(args, tally, Expect())
    watch = ros.node('soak_watch')
    crashed, crash_reason = False, ''
    if not health(ros, watch, timeout=180.0):
        crashed, crash_reason = True, 'planner never became ready'
    t_ready = time.monotonic()
    proc = psutil.Process(planner.pid)
    samples = []
    stop, budget = threading.Event(), [args.max_goals]
    deadline = time.monotonic() + args.duration
    threads = [threading.Thread(target=client_loop, daemon=True,
                                args=(k, args, deadline, tally, stop, budget, sender, oversized))
               for k in range(args.clients)] if not crashed else []
    if threads and args.burst_every > 0 and args.burst_size > 0:
        threads.append(threading.Thread(target=burst_loop, daemon=True,
                                        args=(args, deadline, tally, stop, sender)))
    for t in threads:
        t.start()
    next_sample = time.monotonic()
    drain_until, t_sending = None, args.duration
    while True:
        now = time.monotonic()
        sender.tick()
        sending = any(t.is_alive() for t in threads)
        if not sending:           # the traffic ended: wait for the last answers
            if drain_until is None:
                drain_until = now + args.answer_timeout + 5.0
                t_sending = now - t_ready
            # topic goals queue behind the action goals: their Plans may come after the last
            # action result
            if ((sender.outstanding() == 0 and tally.topic_unanswered() == 0)
                    or now > drain_until):
                break
        if now >= next_sample:
            try:
                rss = proc.memory_info().rss / 2 ** 20
            except psutil.Error:
                rss = float('nan')
            with tally.lock:
                counts = dict(tally.counts)
            samples.append(dict(t=round(now - t_ready, 1), rss_mib=round(rss, 1), **counts))
            print(f'[soak] t={now - t_ready:6.0f} s rss={rss:7.1f} MiB ' +
                  ' '.join(f'{k}={v}' for k, v in counts.items()) +
                  f' outstanding={sender.outstanding()}', flush=True)
            next_sample = now + args.sample_s
            if not planner.alive() or not health(ros, watch):
                crashed, crash_reason = True, ('planner process exited' if not planner.alive()
                                               else 'planner stopped answering get_robot_info')
                stop.set()
                break
        time.sleep(0.1)
    t_traffic = time.monotonic() - t_ready
    for t in threads:
        t.join(10.0)
    time.sleep(1.0)               # the last topic answers
    with sender.lock:
        left = list(sender.pending.items())
        sender.pending.clear()
    for rid, (kind, _) in left:
        tally.add(kind, False, why=f'{rid}: no result by the end')
    with tally.lock:
        tally.counts['topic_answered'] = sum(1 for n in tally.topic_ids.values() if n >= 1)
        tally.counts['topic_lost'] = sum(1 for n in tally.topic_ids.values() if n == 0)
        tally.counts['topic_duplicates'] = sum(n - 1 for n in tally.topic_ids.values() if n > 1)
    if not crashed and not (planner.alive() and health(ros, watch)):
        crashed, crash_reason = True, 'planner dead at the end'
    try:
        samples.append(dict(t=round(time.monotonic() - t_ready, 1),
                            rss_mib=round(proc.memory_info().rss / 2 ** 20, 1), **tally.counts))
    except psutil.Error:
        pass
    for client, _ in args.endpoints:
        client.destroy()
    ros.close()
    rc = planner.close()
    rss = [s['rss_mib'] for s in samples if not math.isnan(s['rss_mib'])]
    c = tally.counts
    report = dict(
        duration_s=round(t_traffic, 1), traffic_s=round(t_sending, 1),
        startup_s=round(t_ready - t_start, 1),
        planner=args.planner, policy=args.policy, clients=args.clients,
        result_timeout_s=args.result_timeout, counts=c, by_kind=tally.by_kind,
        answer_s=percentiles(tally.answer_s),
        goals_per_s=round((c['sent'] + c['topic']) / max(t_sending, 1e-9), 2),
        codes=tally.codes, crashed=int(crashed), crash_reason=crash_reason,
        planner_exit_code=rc, failures=tally.failures,
        rss_mib=dict(start=rss[0] if rss else None, end=rss[-1] if rss else None,
                     max=max(rss) if rss else None), samples=samples)
    with open(args.report, 'w') as f:
        json.dump(report, f, indent=1)
    if args.json:
        write_figures(args.json, args, report)
    print(f'[soak] {report["duration_s"]:.0f} s, {c["sent"]} action goals ({c["bursts"]} bursts) '
          f'+ {c["topic"]} topic goals ({report["goals_per_s"]} goals/s): answered '
          f'{c["answered"]}, failed {c["failed"]}, lost {c["lost"]}; topic answered '
          f'{c["topic_answered"]}, lost {c["topic_lost"]}; answer time {report["answer_s"]} s; '
          f'crashed {int(crashed)}{" (" + crash_reason + ")" if crashed else ""}; planner RSS '
          f'start {report["rss_mib"]["start"]} / end {report["rss_mib"]["end"]} / max '
          f'{report["rss_mib"]["max"]} MiB; report {args.report}')
    print(f'[soak] by kind {tally.by_kind}')
    for line in tally.failures[:10]:
        print('[soak] failure:', line)
    ok = c['failed'] == 0 and c['topic_lost'] == 0 and c['topic_duplicates'] == 0
    return 0 if ok and not crashed else 1


if __name__ == '__main__':
    sys.exit(main())
