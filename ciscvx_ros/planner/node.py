"""The ``planner`` node: the ROS adapter of the solve.

Inputs: the action ``~/plan_trajectory`` (PlanTrajectory) and the topic ``~/goal`` (GoalState);
both go the same way: validation (``GoalState`` -> ``Task`` + ``SolverSettings``, a named
``ErrorCode`` when it fails), the :class:`~.scheduler.Scheduler` (goal policy, queue, one worker
thread), one solve, and the outputs ``~/plan`` (Plan) and ``~/joint_trajectory``
(JointTrajectory), transient local. The service ``~/get_robot_info`` answers from
``convert.fill_robot_info``.

Every goal gets exactly one answer: an action goal its result (solved, or with the ErrorCode of
why it was not: validation, BUSY, PREEMPTED, CANCELED, an internal error), a topic goal one
``Plan`` on ``~/plan`` with its request id, status and ErrorCode (a goal that was not solved gets
a plan without trajectory, and nothing on ``~/joint_trajectory``).

Threading: executor callbacks never solve and never validate. The goal, cancel and result
services keep a deep request queue (``qos.ACTION_SERVICES``) and accept every goal at once; the
accepted-goal callback (and the topic callback) only hands the goal to the scheduler's intake
(:meth:`~.scheduler.Scheduler.admit`), whose thread validates the goals in arrival order and
submits them, so a burst of goals is acknowledged at the rate the executor takes requests. The
goal stays ACCEPTED (and occupies no executor thread) while it waits; the scheduler's
``on_start`` starts its execution (``goal_handle.execute()``), and the execute callback waits for
the job's answer on one executor thread and sets the terminal state. A goal that ends before it
runs (rejected, canceled, preempted, shut down) is executed at once with its result ready.
Cancel, preemption and shutdown reach a running solve through the core's ``should_stop`` hook,
polled between SCP iterations; the per-goal time limit is the core's own ``time_limit_s``:
``solver.time_limit_s`` caps every goal, and a goal's override may only lower it
(:func:`~.scheduler.capped_time_limit`).

Logs: whatever came from outside (request ids, robot names, validation messages that quote
override keys, exception texts) goes through :func:`~ciscvx_ros.convert.messages.log_text` (cut,
control characters escaped), so every such log line stays one short line.
"""
import hashlib
import itertools
import math
import os
import threading
import time
import traceback

from ciscvx_interfaces.action import PlanTrajectory
from ciscvx_interfaces.msg import ErrorCode, GoalState, Plan
from ciscvx_interfaces.srv import GetRobotInfo
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.duration import Duration
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from ciscvx_core.io.paths import safe_name
from ciscvx_core.outcome import Outcome

from .. import bag, convert, params, qos
from ..convert.markers import plan_markers
from ..convert.messages import log_text
from ..spin import spin_node
from .scheduler import GOAL_POLICIES, Job, Scheduler, capped_time_limit

#: longest wait for the readers of ``~/plan`` to acknowledge a plan, s (see ``_publish_plan``)
ACK_WAIT_S = 0.5

#: default ``result_timeout_s``, s: chosen from the soak at 10 goals/s (docs/reliability.md)
RESULT_TIMEOUT_S = 60.0

#: outcomes of a goal that ended without a solve and was not rejected (logged at info level)
_ENDED = {Outcome.PREEMPTED: 'preempted', Outcome.CANCELED: 'canceled',
          Outcome.SHUTDOWN: 'ended by the shutdown', Outcome.INTERNAL_ERROR: 'failed'}


NAME_LIMIT = 120      # characters of a request id kept in a folder name


def output_folder(output_dir, request_id):
    """Where the planner writes the files of ``request_id`` under ``output_dir``: its
    ``safe_name``; one longer than ``NAME_LIMIT`` characters is cut and gets a hash of the
    whole id (a file name has at most 255 bytes)."""
    name = safe_name(request_id, 'goal')
    if len(name) > NAME_LIMIT:
        digest = hashlib.sha1(str(request_id).encode('utf-8', 'surrogatepass')).hexdigest()
        name = f'{name[:NAME_LIMIT]}-{digest[:12]}'
    return os.path.join(output_dir, name)


def _trace(lines=30, width=300):
    """The current exception's traceback for a log: its last ``lines`` lines, each escaped and
    cut to ``width`` characters (an exception text can quote a client's input)."""
    text = traceback.format_exc().splitlines()[-lines:]
    return '\n'.join(log_text(line, width) for line in text)


class GoalJob(Job):
    """A scheduler job that carries one goal (validated, then queued, running, answered)."""

    _ids = itertools.count(1)

    def __init__(self, goal, source, goal_handle=None):
        name = goal.request_id or f'{source}-{next(GoalJob._ids)}'
        super().__init__(name, label=log_text(name))
        self.goal = goal
        self.source = source                 # 'action' | 'topic'
        self.goal_handle = goal_handle
        self.task = self.settings = self.model = None
        self.released = False                # goal_handle.execute() called
        self.iteration = 0                   # last SCP iteration reported by the running solve
        self.answer = None                   # PlanTrajectory.Result
        self.published = False               # a Plan of this goal went out on ~/plan
        self.answered = threading.Event()
        self.received = time.monotonic()

    @property
    def request_id(self):
        return self.name

    def cancel_requested(self):
        gh = self.goal_handle
        try:
            return bool(gh is not None and gh.is_cancel_requested)
        except Exception:   # a goal handle whose server is gone
            return True

    def should_stop(self):
        return super().should_stop() or self.cancel_requested()


class PlannerNode(Node):
    """rclpy node ``planner`` (see the module docstring)."""

    def __init__(self, node_name='planner', **kwargs):
        super().__init__(node_name, **kwargs)
        t_start = time.perf_counter()
        self._lock = threading.Lock()        # guards the settings and the goal table
        self._declare_parameters()
        self._base_settings = params.solver_settings(self)   # raises on inconsistent files
        self._check_static()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._inflight = 0                   # execute callbacks currently inside
        self._inflight_cond = threading.Condition(self._lock)
        self._jobs = {}                      # goal id (bytes) -> job, until its execute runs
        self.solves = 0                      # finished solves (tests, diagnostics)
        self.preloaded = {}                  # (robot, terrain kind) -> seconds, preloaded
        self.preload_failed = {}             # (robot, terrain kind) -> why it failed
        self._preload()
        self.plan_cache = self._plan_cache()  # warm starts (ciscvx_core.warm_start)

        group = ReentrantCallbackGroup()
        self._plan_pub = self.create_publisher(Plan, '~/plan', qos.PLAN)
        self._traj_pub = self.create_publisher(JointTrajectory, '~/joint_trajectory', qos.PLAN)
        self._markers_pub = self.create_publisher(MarkerArray, '~/plan_markers', qos.PLAN)
        self._bag = bag.recorder(self._param('record_bag'))
        if self._bag is not None:
            self.get_logger().info(f'recording what the planner publishes to {self._bag.path}')
        self._goal_sub = self.create_subscription(GoalState, '~/goal', self._on_goal, qos.GOAL,
                                                  callback_group=group)
        self._info_srv = self.create_service(GetRobotInfo, '~/get_robot_info', self._on_info,
                                             callback_group=group)
        self.scheduler = Scheduler(self._solve, self._param('goal_policy'),
                                   self._param('queue_size'), on_start=self._release,
                                   on_done=self._on_job_done, log=self._log_error,
                                   prepare_fn=self._validate, intake_size=qos.BURST_DEPTH)
        # Goal, cancel and result requests are handled one at a time (goals are queued in the
        # order they arrive), each in well under a millisecond of Python; the execute callbacks
        # run as executor tasks outside this group.
        self._action = ActionServer(
            self, PlanTrajectory, '~/plan_trajectory', execute_callback=self._execute,
            goal_callback=self._on_goal_request, cancel_callback=self._on_cancel,
            handle_accepted_callback=self._on_accepted,
            callback_group=MutuallyExclusiveCallbackGroup(),
            result_timeout=int(math.ceil(self._param('result_timeout_s'))),
            **qos.ACTION_SERVICES)
        self.get_logger().info(
            f'planner ready in {time.perf_counter() - t_start:.1f} s ({self._preload_summary()}'
            f'; goal policy {self._param("goal_policy")})')

    # -------------------------------------------------------------------------------- parameters
    def _declare_parameters(self):
        from ciscvx_core.robots import ROBOT_NAMES
        params.declare(self, 'robots', ['monopod'],
                       'robots whose solver kernels are compiled at start', read_only=True,
                       choices=ROBOT_NAMES)
        params.declare(self, 'preload_terrains', ['flat', 'sinusoid'],
                       'terrain kinds warmed up at start for each robot (one compile serves '
                       'all)', read_only=True,
                       choices=('flat', 'sinusoid'))
        params.declare(self, 'goal_policy', 'queue',
                       'what a goal that arrives during a solve gets', choices=GOAL_POLICIES)
        params.declare(self, 'queue_size', 8, 'most goals waiting behind the running one '
                       '(policy queue); more are answered BUSY', lo=1, hi=1000)
        params.declare(self, 'result_timeout_s', RESULT_TIMEOUT_S, 'how long the action '
                       'server keeps a goal\'s result, s from its acceptance (a client that '
                       'asks for the result later gets none; memory grows with goal rate x '
                       'this)', lo=1.0, hi=1e7, read_only=True)
        params.declare(self, 'output_dir', '', 'write summary.json, solution.npz and figures of '
                       'each solve under <output_dir>/<request_id>/ (empty = none)')
        params.declare(self, 'write_figures', True, 'with output_dir: also write the HTML figures')
        params.declare(self, 'frame_id', 'world', 'header.frame_id of the published plans and '
                       'plan markers')
        params.declare(self, 'record_bag', '', 'write every published plan, joint trajectory '
                       'and marker array to a rosbag2 (MCAP) bag in this folder (empty = off)',
                       read_only=True)
        from ciscvx_core.warm_start import DEFAULT_RADIUS, DEFAULT_SIZE
        params.declare(self, 'plan_cache_size', DEFAULT_SIZE, 'valid plans kept to warm-start '
                       'later goals from (least recently used out; 0 = off)', lo=0, hi=100000)
        params.declare(self, 'warm_start_radius', DEFAULT_RADIUS, 'largest scaled distance '
                       '(start and goal states, ~m; ciscvx_core.warm_start.task_distance) of '
                       'a cached plan a goal starts from; farther: a naive start', lo=0.0,
                       hi=1e6)
        params.declare(self, 'plan_library', '', 'a gait library directory (index.json of '
                       'ciscvx_core batch) whose valid plans join the warm-start cache at start '
                       '(empty = none)', read_only=True)
        params.declare_solver_parameters(self)

    def _check_static(self):
        from ciscvx_core.robots import ROBOT_NAMES
        self._robots = self._string_list('robots')
        unknown = [r for r in self._robots if r not in ROBOT_NAMES]
        if unknown:
            raise ValueError(f'parameter robots: unknown robot(s) {", ".join(unknown)}; known: '
                             f'{", ".join(ROBOT_NAMES)}')
        self._terrains = self._string_list('preload_terrains')
        bad = [t for t in self._terrains if t not in ('flat', 'sinusoid')]
        if bad:
            raise ValueError(f'parameter preload_terrains: unknown terrain(s) {", ".join(bad)}')
        policy = self._param('goal_policy')
        if policy not in GOAL_POLICIES:
            raise ValueError(f'parameter goal_policy must be one of {", ".join(GOAL_POLICIES)}, '
                             f'got {policy!r}')

    def _string_list(self, name):
        """A string-array parameter; an empty list given as an override (``robots:=[]``) leaves
        the parameter unset in rclpy, which means empty here."""
        try:
            return [str(v) for v in (self.get_parameter(name).value or [])]
        except ParameterUninitializedException:
            return []

    def _on_set_parameters(self, changed):
        new = {p.name: p.value for p in changed}
        if new.get('goal_policy', GOAL_POLICIES[0]) not in GOAL_POLICIES:
            return SetParametersResult(
                successful=False, reason=f'goal_policy must be one of {", ".join(GOAL_POLICIES)}'
                f', got {new["goal_policy"]!r}')
        settings = None
        if any(name.startswith(params.SOLVER_PREFIX) for name in new):
            try:
                settings = params.solver_settings(self, changed)
            except (ValueError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if settings is not None:
            with self._lock:
                self._base_settings = settings
        if hasattr(self, 'plan_cache') and ('plan_cache_size' in new
                                            or 'warm_start_radius' in new):
            try:
                self.plan_cache.configure(new.get('plan_cache_size'),
                                          new.get('warm_start_radius'))
            except (ValueError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if hasattr(self, 'scheduler'):
            try:
                self.scheduler.configure(new.get('goal_policy'), new.get('queue_size'))
            except (ValueError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _param(self, name):
        return self.get_parameter(name).value

    # -------------------------------------------------------------------------------- start-up
    def _preload(self):
        """Compile the kernels of every robot x terrain kind (``pipeline.preload``), each on its
        own: one that fails is logged as an error naming both, and the others still load."""
        from ciscvx_core.pipeline import preload
        for robot in self._robots:
            for kind in self._terrains:
                try:
                    spent = preload(robot, self._base_settings, (kind,))[kind]
                except Exception as exc:   # a broken kernel must not keep the node from serving
                    why = log_text(repr(exc), 300)
                    self.preload_failed[(robot, kind)] = why
                    self.get_logger().error(
                        f'preloading {robot} on {kind} terrain FAILED (its goals will compile '
                        f'on demand): {why}\n{_trace()}')
                    continue
                self.preloaded[(robot, kind)] = spent
                self.get_logger().info(f'preloaded {robot} on {kind} terrain in {spent:.1f} s')

    def _plan_cache(self):
        """The warm-start cache (``plan_cache_size``, ``warm_start_radius``), with the valid
        plans of ``plan_library`` when set; a library that cannot be read is logged as an error
        and the node serves without it."""
        from ciscvx_core.warm_start import PlanCache
        cache = PlanCache(self._param('plan_cache_size'), self._param('warm_start_radius'))
        library = self._param('plan_library')
        if library:
            try:
                added, skipped = cache.load_library(library)
            except ValueError as exc:
                self.get_logger().error(f'plan_library: {log_text(str(exc), 300)}')
                return cache
            self.get_logger().info(f'plan_library: {added} valid plans of '
                                   f'{log_text(library, 200)} loaded for warm starts')
            for gid, why in skipped:
                self.get_logger().warning(f'plan_library: goal {log_text(gid, 80)} skipped: '
                                          f'{log_text(why, 200)}')
        return cache

    def _preload_summary(self):
        """What the ready line says about the preload: what was loaded and what failed."""
        def names(keys):
            return ', '.join(f'{r}/{k}' for r, k in keys)
        if not self._robots or not self._terrains:
            return 'nothing preloaded'
        text = f'preloaded {names(self.preloaded) or "nothing"}'
        if self.preload_failed:
            text += f'; preload FAILED for {names(self.preload_failed)} (see the errors above)'
        return text

    # -------------------------------------------------------------------------------- validation
    def _validate(self, job):
        """Fill ``job.task/settings/model``; returns None, or (Outcome, message)."""
        from ciscvx_core.pipeline import robot_model
        from ciscvx_core.transcription.task import TaskError
        try:
            with self._lock:
                base = self._base_settings
            task, settings, model = convert.task_from_goal(job.goal, robot_model, base)
        except TaskError as exc:
            return exc.code, convert.short(exc.message)
        except Exception as exc:   # a validation bug must still answer the goal, and say so
            self.get_logger().error(f'{job.label}: validation raised '
                                    f'{log_text(repr(exc), 300)}\n{_trace()}')
            return Outcome.INTERNAL_ERROR, convert.short(f'cannot validate the goal: {exc!r}')
        limit = capped_time_limit(base.time_limit_s, settings.time_limit_s)
        job.task, job.settings, job.model = task, settings.replace(time_limit_s=limit), model
        return None

    def _log_error(self, text):
        """The scheduler's error log: a message and a traceback, each line escaped and cut."""
        lines = str(text).splitlines() or ['']
        lines = lines[:1] + lines[1:][-30:]
        self.get_logger().error('\n'.join(log_text(line, 300) for line in lines))

    # -------------------------------------------------------------------------------- answers
    def _unsolved(self, job, outcome, message):
        """The action result of a goal that ends without a solve (``outcome`` says why)."""
        plan = convert.empty_plan(job.request_id, outcome, message,
                                  convert.short(job.goal.robot, 80),
                                  self.get_clock().now().to_msg())
        return PlanTrajectory.Result(error_code=plan.error_code, error_msg=message,
                                     planning_time_s=time.monotonic() - job.received, plan=plan)

    def _on_job_done(self, job):
        """Scheduler callback: answer a job that ended (solved, or with an Outcome); a topic goal
        that was not solved gets its plan without trajectory on ``~/plan``."""
        if job.outcome is None:
            self._answer(job, job.result)
            return
        result = self._unsolved(job, job.outcome, convert.short(job.message))
        self._log_unsolved(job, result)
        if job.source == 'topic' and not job.published:
            job.published = True
            self._publish_plan(result.plan)
        self._answer(job, result)

    def _publish_plan(self, plan):
        """Publish ``plan`` on ``~/plan`` and wait (at most ``ACK_WAIT_S``) until every reader
        acknowledged it: the topic keeps the last plan only (transient local, depth 1), so a
        burst of answers would otherwise overwrite one a reader had not received yet."""
        self._plan_pub.publish(plan)
        try:
            self._plan_pub.wait_for_all_acked(Duration(seconds=ACK_WAIT_S))
        except Exception as exc:   # a publisher being destroyed
            self.get_logger().debug(f'waiting for ~/plan acknowledgements failed: {exc!r}')

    def _log_unsolved(self, job, result):
        where = ' on ~/goal' if job.source == 'topic' else ''
        text = (f'goal {job.label}{where} {_ENDED.get(job.outcome, "rejected")}: '
                f'{convert.error_name(result.error_code)}: '
                f'{log_text(result.error_msg, convert.MESSAGE_LIMIT)}')
        if job.outcome is Outcome.INTERNAL_ERROR:
            self.get_logger().error(text)
        elif job.outcome in _ENDED:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def _answer(self, job, result):
        job.answer = result
        job.answered.set()
        self._release(job)

    def _release(self, job):
        """Start the action execution of ``job`` (once); its execute callback then waits for
        the answer. No-op for topic goals."""
        with self._lock:
            if job.goal_handle is None or job.released:
                return
            job.released = True
        try:
            job.goal_handle.execute()
        except Exception as exc:   # a goal handle of a server being destroyed
            self.get_logger().warning(f'{job.label}: cannot start its execution: '
                                      f'{log_text(repr(exc), 300)}')

    # -------------------------------------------------------------------------------- the solve
    def _solve(self, job):
        """The scheduler's ``solve_fn``: solve, publish, write the files; the action result."""
        from ciscvx_core.pipeline import solve
        log = self.get_logger()
        log.info(f'{job.label}: solving {job.task.robot} on {job.task.terrain.kind} '
                 f'(nodes {job.settings.nodes}, substeps {job.settings.substeps}, horizon '
                 f'[{job.task.t_min:g}, {job.task.t_max:g}] s)')

        def feedback(rec):
            job.iteration = int(rec.iteration)
            if job.goal_handle is None:
                return
            try:
                job.goal_handle.publish_feedback(PlanTrajectory.Feedback(
                    iteration=int(rec.iteration), delta=float(rec.delta),
                    j_px=float(rec.J_px), j_ep=float(rec.J_ep), cost=float(rec.cost),
                    elapsed_s=float(rec.elapsed_s)))
            except Exception as exc:   # a vanished client must not end the solve
                log.debug(f'{job.label}: feedback failed: {log_text(repr(exc), 300)}')

        t0 = time.perf_counter()
        warm = self.plan_cache.warm_start(job.task, nodes=job.settings.nodes)
        if warm is not None:
            log.info(f'{job.label}: warm start from {log_text(warm.source)} (distance '
                     f'{warm.distance:.3g})')
        result = solve(job.task, job.settings, model=job.model, callback=feedback,
                       should_stop=job.should_stop, warm_start=warm)
        self.plan_cache.add_result(job.request_id, result)
        plan = convert.plan_to_msg(result, job.request_id, stamp=self.get_clock().now().to_msg(),
                                   frame_id=self._param('frame_id'), preempted=job.preempted)
        job.published = True
        self.solves += 1                      # counted before a listener can see the plan
        self._publish_plan(plan)
        self._traj_pub.publish(plan.joint_trajectory)
        self._publish_extras(plan, result.plan)
        code = plan.error_code.value
        line = (f'{job.label}: {result.status} after {result.iterations} iterations, '
                f'{result.solve_time_s:.2f} s (compile {result.compile_time_s:.1f} s), final '
                f'time {result.final_time_s:.3f} s, valid {plan.valid}: '
                f'{log_text(plan.message, convert.MESSAGE_LIMIT)}')
        # one call site per severity: rclpy refuses another severity from the same line
        if code == ErrorCode.NONE:
            log.info(line)
        else:
            log.warning(line)
        self._write_outputs(job, result)      # before the answer: it names files that exist
        return PlanTrajectory.Result(error_code=ErrorCode(value=code), error_msg=plan.message,
                                     planning_time_s=time.perf_counter() - t0, plan=plan)

    def _publish_extras(self, msg, core_plan):
        """After a plan is published: its markers on ``~/plan_markers`` (``convert.markers``,
        frame ``frame_id``), and with ``record_bag`` the plan, the joint trajectory and the
        markers in the bag (``ciscvx_ros.bag``). Never fails the solve."""
        sent = [(self._plan_pub, msg), (self._traj_pub, msg.joint_trajectory)]
        try:
            markers = plan_markers(core_plan, msg.header.frame_id, msg.header.stamp)
            self._markers_pub.publish(markers)
            sent.append((self._markers_pub, markers))
        except Exception as exc:
            self.get_logger().warning(f'{msg.request_id}: plan markers failed: {exc!r}')
        rec = self._bag
        if rec is None:
            return
        try:
            now = self.get_clock().now().nanoseconds
            for pub, m in sent:
                rec.write(pub.topic_name, m, qos.PLAN, now)
        except Exception as exc:
            self.get_logger().warning(f'{msg.request_id}: recording to {rec.path} failed: '
                                      f'{exc!r}')

    def _write_outputs(self, job, result):
        out = self._param('output_dir')
        if not out:
            return
        try:
            from ciscvx_core.io.outputs import write_outputs
            paths = write_outputs(result, output_folder(out, job.request_id),
                                  figures=bool(self._param('write_figures')))
            self.get_logger().info(f'{job.label}: wrote '
                                   f'{log_text(", ".join(paths), 1000)}')
        except Exception as exc:
            self.get_logger().warning(f'{job.label}: writing outputs failed: '
                                      f'{log_text(repr(exc), 300)}')

    # -------------------------------------------------------------------------------- inputs
    def _on_goal(self, msg):
        """A ``~/goal`` message: to the intake (its answer is one Plan on ``~/plan``)."""
        job = None
        try:
            job = GoalJob(msg, 'topic')
            self.scheduler.admit(job)
        except Exception as exc:
            self.get_logger().error(f'~/goal callback failed: {log_text(repr(exc), 300)}'
                                    f'\n{_trace()}')
            if job is not None and not job.published:
                job.published = True
                self._publish_plan(self._unsolved(
                    job, Outcome.INTERNAL_ERROR, convert.short(f'internal error: {exc!r}')).plan)

    def _on_goal_request(self, goal_request):
        # Every goal is accepted at once; validation runs after acceptance (on the scheduler's
        # intake thread), so that a rejected goal still gets its error code.
        return GoalResponse.ACCEPT

    def _on_accepted(self, goal_handle):
        """Hand an accepted action goal to the scheduler's intake (validation and the goal
        policy run there; no executor thread waits for it)."""
        job = None
        try:
            job = GoalJob(goal_handle.request.goal, 'action', goal_handle)
            with self._lock:
                self._jobs[bytes(goal_handle.goal_id.uuid)] = job
            self.scheduler.admit(job)
        except Exception as exc:
            self.get_logger().error(f'accepting a goal failed: '
                                    f'{log_text(repr(exc), 300)}\n{_trace()}')
            if job is None:
                goal_handle.execute()
            elif not job.answered.is_set():
                self._answer(job, self._unsolved(job, Outcome.INTERNAL_ERROR,
                                                 convert.short(f'internal error: {exc!r}')))

    def _on_cancel(self, goal_handle):
        try:
            with self._lock:
                job = self._jobs.get(bytes(goal_handle.goal_id.uuid))
            if job is not None:
                self.scheduler.cancel(job)   # queued: answered now; running: stops next iteration
        except Exception as exc:
            self.get_logger().error(f'cancel callback failed: {log_text(repr(exc), 300)}')
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle):
        with self._lock:
            self._inflight += 1
            job = self._jobs.pop(bytes(goal_handle.goal_id.uuid), None)
        try:
            if job is None:
                raise RuntimeError('no job for this goal')
            while not job.answered.wait(0.05):
                pass
            if job.canceled or job.outcome is Outcome.CANCELED:
                # the cancel callback ran just before rclpy marks the goal CANCELING
                deadline = time.monotonic() + 2.0
                while not job.cancel_requested() and time.monotonic() < deadline:
                    time.sleep(0.005)
            result = job.answer
            code = result.error_code.value
            if code == ErrorCode.NONE:
                goal_handle.succeed()
            elif code == ErrorCode.CANCELED and job.cancel_requested():
                goal_handle.canceled()
            else:
                goal_handle.abort()
            return result
        except Exception as exc:
            self.get_logger().error(f'execute failed: {log_text(repr(exc), 300)}\n'
                                    f'{_trace()}')
            try:
                goal_handle.abort()
            except Exception:
                pass
            return PlanTrajectory.Result(error_code=ErrorCode(value=ErrorCode.UNKNOWN),
                                         error_msg=f'internal error: {exc!r}')
        finally:
            with self._lock:
                self._inflight -= 1
                self._inflight_cond.notify_all()

    def _on_info(self, request, response):
        try:
            from ciscvx_core.pipeline import robot_model
            from ciscvx_core.robots import ROBOT_NAMES
            if request.robot not in ROBOT_NAMES:
                response.success = False
                response.message = (f'unknown robot {convert.short(request.robot, 80)!r}; '
                                    f'known: {", ".join(ROBOT_NAMES)}')
                return response
            with self._lock:
                base = self._base_settings
            return convert.fill_robot_info(response, robot_model(request.robot, base))
        except Exception as exc:
            response.success = False
            response.message = f'internal error: {exc!r}'
        return response

    # -------------------------------------------------------------------------------- shutdown
    def close(self, timeout=30.0):
        """Stop the scheduler (the running solve stops at its next iteration, queued goals end
        CANCELED) and wait for the execute callbacks to hand their results back. Idempotent."""
        self.scheduler.close(timeout)
        deadline = time.monotonic() + 5.0
        with self._lock:
            waited = self._inflight > 0
            while self._inflight and time.monotonic() < deadline:
                self._inflight_cond.wait(0.05)
        if waited:   # let the action server store the results the callbacks just returned
            time.sleep(0.2)

    def destroy_node(self):
        self.close()
        try:
            self._action.destroy()
        except Exception:
            pass
        if getattr(self, '_bag', None) is not None:
            self._bag.release()
            self._bag = None
        return super().destroy_node()


def main(args=None):
    return spin_node(PlannerNode, 'planner',
                     lambda node: int(node.get_parameter('queue_size').value) + 4, args)
