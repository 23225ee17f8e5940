"""The ``planner`` node: the ROS adapter of the solve.

Inputs: the action ``~/plan_trajectory`` (PlanTrajectory) and the topic ``~/goal`` (GoalState);
both go the same way: validation (``GoalState`` -> ``Task`` + ``SolverSettings``, a named
``ErrorCode`` when it fails), the :class:`~.scheduler.Scheduler` (goal policy, queue, one worker
thread), one solve, and the outputs ``~/plan`` (Plan) and ``~/joint_trajectory``
(JointTrajectory), transient local. The service ``~/get_robot_info`` answers from
``convert.fill_robot_info``.

Threading: executor callbacks never solve. For the action, the accepted-goal callback validates
and submits; the goal stays ACCEPTED (and occupies no executor thread) while it waits; the
scheduler's ``on_start`` starts its execution (``goal_handle.execute()``), and the execute
callback waits for the job's answer on one executor thread and sets the terminal state. A goal
that ends before it runs (rejected, canceled, preempted, shut down) is executed at once with its
result ready. Cancel, preemption and shutdown reach a running solve through the core's
``should_stop`` hook, polled between SCP iterations; the per-goal time limit is the core's own
``time_limit_s``: ``solver.time_limit_s`` caps every goal, and a goal's override may only lower it
(:func:`~.scheduler.capped_time_limit`).
"""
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
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from ciscvx_core.io.paths import safe_name
from ciscvx_core.outcome import Outcome

from .. import bag, convert, params, qos
from ..convert.markers import plan_markers
from ..spin import spin_node
from .scheduler import GOAL_POLICIES, Job, Scheduler, capped_time_limit


def output_folder(output_dir, request_id):
    """Where the planner writes the files of ``request_id`` under ``output_dir``."""
    return os.path.join(output_dir, safe_name(request_id, 'goal'))


class GoalJob(Job):
    """A scheduler job that carries one goal (validated, then queued, running, answered)."""

    _ids = itertools.count(1)

    def __init__(self, goal, source, goal_handle=None):
        super().__init__(goal.request_id or f'{source}-{next(GoalJob._ids)}')
        self.goal = goal
        self.source = source                 # 'action' | 'topic'
        self.goal_handle = goal_handle
        self.task = self.settings = self.model = None
        self.released = False                # goal_handle.execute() called
        self.iteration = 0                   # last SCP iteration reported by the running solve
        self.answer = None                   # PlanTrajectory.Result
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
        self._preload()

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
        # Goal, cancel and result requests are handled one at a time (goals are queued in the
        # order they arrive); the execute callbacks run as executor tasks outside this group.
        self._action = ActionServer(
            self, PlanTrajectory, '~/plan_trajectory', execute_callback=self._execute,
            goal_callback=self._on_goal_request, cancel_callback=self._on_cancel,
            handle_accepted_callback=self._on_accepted,
            callback_group=MutuallyExclusiveCallbackGroup(),
            result_timeout=int(math.ceil(self._param('result_timeout_s'))))
        self.scheduler = Scheduler(self._solve, self._param('goal_policy'),
                                   self._param('queue_size'), on_start=self._release,
                                   on_done=self._on_job_done, log=self.get_logger().error)
        self.get_logger().info(
            f'planner ready in {time.perf_counter() - t_start:.1f} s '
            f'(robots {", ".join(self._robots) or "none"} preloaded; goal policy '
            f'{self._param("goal_policy")})')

    # -------------------------------------------------------------------------------- parameters
    def _declare_parameters(self):
        from ciscvx_core.robots import ROBOT_NAMES
        params.declare(self, 'robots', ['monopod'],
                       'robots whose solver kernels are compiled at start', read_only=True,
                       choices=ROBOT_NAMES)
        params.declare(self, 'preload_terrains', ['flat', 'sinusoid'],
                       'terrain kinds compiled at start for each robot', read_only=True,
                       choices=('flat', 'sinusoid'))
        params.declare(self, 'goal_policy', 'queue',
                       'what a goal that arrives during a solve gets', choices=GOAL_POLICIES)
        params.declare(self, 'queue_size', 8, 'most goals waiting behind the running one '
                       '(policy queue); more are answered BUSY', lo=1, hi=1000)
        params.declare(self, 'result_timeout_s', 3600.0, 'how long the action server keeps a '
                       'finished goal\'s result, s (longer than the longest solve)', lo=1.0,
                       hi=1e7, read_only=True)
        params.declare(self, 'output_dir', '', 'write summary.json, solution.npz and figures of '
                       'each solve under <output_dir>/<request_id>/ (empty = none)')
        params.declare(self, 'write_figures', True, 'with output_dir: also write the HTML figures')
        params.declare(self, 'frame_id', 'world', 'header.frame_id of the published plans and '
                       'plan markers')
        params.declare(self, 'record_bag', '', 'write every published plan, joint trajectory '
                       'and marker array to a rosbag2 (MCAP) bag in this folder (empty = off)',
                       read_only=True)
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
        from ciscvx_core.pipeline import preload
        for robot in self._robots:
            try:
                spent = preload(robot, self._base_settings, tuple(self._terrains))
            except Exception as exc:   # a broken kernel must not keep the node from serving
                self.get_logger().error(f'preloading {robot} failed (goals for it will compile '
                                        f'on demand): {exc!r}')
                continue
            self.get_logger().info(
                f'preloaded {robot}: ' + ', '.join(f'{k} {v:.1f} s' for k, v in spent.items()))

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
            self.get_logger().error(f'{convert.short(job.request_id, 80)}: validation raised '
                                    f'{exc!r}\n{traceback.format_exc()}')
            return Outcome.INTERNAL_ERROR, convert.short(f'cannot validate the goal: {exc!r}')
        limit = capped_time_limit(base.time_limit_s, settings.time_limit_s)
        job.task, job.settings, job.model = task, settings.replace(time_limit_s=limit), model
        return None

    # -------------------------------------------------------------------------------- answers
    def _submit(self, job):
        """Validate and hand ``job`` to the scheduler; None when it waits for the worker, else
        (ErrorCode, message) of its answer."""
        err = self._validate(job)
        if err is not None:
            self._answer(job, self._unsolved(job, *err))
            return job.answer.error_code.value, err[1]
        if self.scheduler.submit(job) is not None:
            return job.answer.error_code.value, job.answer.error_msg
        return None

    def _unsolved(self, job, outcome, message):
        """The action result of a goal that ends without a solve (``outcome`` says why)."""
        plan = convert.empty_plan(job.request_id, outcome, message,
                                  convert.short(job.goal.robot, 80),
                                  self.get_clock().now().to_msg())
        return PlanTrajectory.Result(error_code=plan.error_code, error_msg=message,
                                     planning_time_s=time.monotonic() - job.received, plan=plan)

    def _on_job_done(self, job):
        """Scheduler callback: answer a job that ended (solved, or with an Outcome)."""
        if job.outcome is None:
            self._answer(job, job.result)
            return
        self._answer(job, self._unsolved(job, job.outcome, convert.short(job.message)))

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
            self.get_logger().warning(f'{job.request_id}: cannot start its execution: {exc!r}')

    # -------------------------------------------------------------------------------- the solve
    def _solve(self, job):
        """The scheduler's ``solve_fn``: solve, publish, write the files; the action result."""
        from ciscvx_core.pipeline import solve
        log = self.get_logger()
        log.info(f'{job.request_id}: solving {job.task.robot} on {job.task.terrain.kind} '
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
                log.debug(f'{job.request_id}: feedback failed: {exc!r}')

        t0 = time.perf_counter()
        result = solve(job.task, job.settings, model=job.model, callback=feedback,
                       should_stop=job.should_stop)
        plan = convert.plan_to_msg(result, job.request_id, stamp=self.get_clock().now().to_msg(),
                                   frame_id=self._param('frame_id'), preempted=job.preempted)
        self._plan_pub.publish(plan)
        self._traj_pub.publish(plan.joint_trajectory)
        self._publish_extras(plan, result.plan)
        self.solves += 1
        code = plan.error_code.value
        (log.info if code == ErrorCode.NONE else log.warning)(
            f'{job.request_id}: {result.status} after {result.iterations} iterations, '
            f'{result.solve_time_s:.2f} s (compile {result.compile_time_s:.1f} s), final time '
            f'{result.final_time_s:.3f} s, valid {plan.valid}: {plan.message}')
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
            self.get_logger().info(f'{job.request_id}: wrote {", ".join(paths)}')
        except Exception as exc:
            self.get_logger().warning(f'{job.request_id}: writing outputs failed: {exc!r}')

    # -------------------------------------------------------------------------------- inputs
    def _on_goal(self, msg):
        try:
            job = GoalJob(msg, 'topic')
            err = self._submit(job)
            if err:
                self.get_logger().warning(f'goal {convert.short(job.request_id, 80)} on ~/goal '
                                          f'rejected: {convert.error_name(err[0])}: {err[1]}')
        except Exception as exc:
            self.get_logger().error(f'~/goal callback failed: {exc!r}')

    def _on_goal_request(self, goal_request):
        # Validation happens after acceptance so that a rejected goal still gets its error code.
        return GoalResponse.ACCEPT

    def _on_accepted(self, goal_handle):
        """Validate and submit an accepted action goal (no executor thread waits for it)."""
        job = None
        try:
            job = GoalJob(goal_handle.request.goal, 'action', goal_handle)
            with self._lock:
                self._jobs[bytes(goal_handle.goal_id.uuid)] = job
            err = self._submit(job)
            if err:
                self.get_logger().warning(f'goal {convert.short(job.request_id, 80)} rejected: '
                                          f'{convert.error_name(err[0])}: {err[1]}')
        except Exception as exc:
            self.get_logger().error(f'accepting a goal failed: {exc!r}\n'
                                    f'{traceback.format_exc()}')
            if job is None:
                goal_handle.execute()
            elif not job.answered.is_set():
                self._answer(job, self._unsolved(job, Outcome.INTERNAL_ERROR,
                                                 f'internal error: {exc!r}'))

    def _on_cancel(self, goal_handle):
        try:
            with self._lock:
                job = self._jobs.get(bytes(goal_handle.goal_id.uuid))
            if job is not None:
                self.scheduler.cancel(job)   # queued: answered now; running: stops next iteration
        except Exception as exc:
            self.get_logger().error(f'cancel callback failed: {exc!r}')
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
            self.get_logger().error(f'execute failed: {exc!r}\n{traceback.format_exc()}')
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
