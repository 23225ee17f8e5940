"""The ``planner`` node: CI-SCvx trajectories on request.

Inputs: the action ``~/plan_trajectory`` (PlanTrajectory) and the topic ``~/goal`` (GoalState);
both go through the same path: validation (``GoalState`` -> ``Task`` + ``SolverSettings``, a
named ``ErrorCode`` when it fails), the goal policy, one solve on the worker thread, and the
outputs ``~/plan`` (Plan) and ``~/joint_trajectory`` (JointTrajectory), transient local.

Threading: exactly one worker thread runs solves, one at a time, from a FIFO of jobs. Executor
callbacks never solve. The topic callback validates and enqueues. For the action, the
accepted-goal callback validates and enqueues; the goal stays ACCEPTED (and occupies no executor
thread) while it waits; the worker starts its execution (``goal_handle.execute()``) when it takes
the job, and the execute callback then waits on the job's event on one executor thread and sets
the terminal state. A goal that is rejected, canceled or preempted before it runs is executed at
once with its result ready.
Cancel, preemption and node shutdown reach a running solve through the core's ``should_stop``
hook, polled between SCP iterations; the per-goal time limit is the core's own
``time_limit_s`` (the smaller of the planner's ``time_limit_s`` and ``solver.time_limit_s``).
"""
import collections
import itertools
import math
import os
import sys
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

from . import convert, params, qos
from .spin import spin_node

GOAL_POLICIES = ('reject', 'queue', 'preempt')


def output_folder(output_dir, request_id):
    """Where the planner writes the files of ``request_id`` under ``output_dir``."""
    safe = ''.join(c if c.isalnum() or c in '-_.' else '_' for c in request_id) or 'goal'
    return os.path.join(output_dir, safe)


class Job:
    """One goal on its way through the planner (validated, queued, running, finished)."""

    _ids = itertools.count(1)

    def __init__(self, goal, source, goal_handle=None):
        self.goal = goal
        self.source = source                 # 'action' | 'topic'
        self.goal_handle = goal_handle
        self.request_id = goal.request_id or f'{source}-{next(Job._ids)}'
        self.task = self.settings = self.model = None
        self.preempted = False               # stopped by a newer goal (policy preempt)
        self.aborted = False                 # stopped by node shutdown
        self.released = False                # goal_handle.execute() called
        self.canceled_in_queue = False
        self.iteration = 0                   # last SCP iteration reported by the running solve
        self.done = threading.Event()
        self.result = None                   # PlanTrajectory.Result
        self.received = time.monotonic()

    def cancel_requested(self):
        gh = self.goal_handle
        try:
            return bool(gh is not None and gh.is_cancel_requested)
        except Exception:   # a goal handle whose server is gone
            return True

    def should_stop(self):
        return self.preempted or self.aborted or self.cancel_requested()


class PlannerNode(Node):
    """rclpy node ``planner`` (see the module docstring)."""

    def __init__(self, node_name='planner', **kwargs):
        super().__init__(node_name, **kwargs)
        t_start = time.perf_counter()
        self._cond = threading.Condition()   # guards the queue, the running job, settings
        self._declare_parameters()
        self._base_settings = params.solver_settings(self)   # raises on inconsistent files
        self._check_static()
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._queue = collections.deque()
        self._running = None
        self._closing = False
        self._inflight = 0                   # execute callbacks currently inside
        self._jobs = {}                      # goal id (bytes) -> Job, until its execute runs
        self.solves = 0                      # finished solves (tests, diagnostics)

        self._preload()

        group = ReentrantCallbackGroup()
        self._plan_pub = self.create_publisher(Plan, '~/plan', qos.PLAN)
        self._traj_pub = self.create_publisher(JointTrajectory, '~/joint_trajectory', qos.PLAN)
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
            result_timeout=int(math.ceil(self.get_parameter('result_timeout_s').value)))
        self._worker = threading.Thread(target=self._work, name='planner-solve', daemon=True)
        self._worker.start()
        self.get_logger().info(
            f'planner ready in {time.perf_counter() - t_start:.1f} s '
            f'(robots {", ".join(self._robots) or "none"} preloaded; goal policy '
            f'{self.get_parameter("goal_policy").value})')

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
        params.declare(self, 'time_limit_s', 0.0, 'wall-clock limit of each solve, s (0 = none); '
                       'the smaller of this and solver.time_limit_s applies', lo=0.0, hi=1e6)
        params.declare(self, 'result_timeout_s', 3600.0, 'how long the action server keeps a '
                       'finished goal\'s result, s (longer than the longest solve)', lo=1.0,
                       hi=1e7, read_only=True)
        params.declare(self, 'output_dir', '', 'write summary.json, solution.npz and figures of '
                       'each solve under <output_dir>/<request_id>/ (empty = none)')
        params.declare(self, 'write_figures', True, 'with output_dir: also write the HTML figures')
        params.declare(self, 'frame_id', '', 'header.frame_id of the published plans')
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
        policy = self.get_parameter('goal_policy').value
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
        for p in changed:
            if p.name == 'goal_policy' and p.value not in GOAL_POLICIES:
                return SetParametersResult(
                    successful=False,
                    reason=f'goal_policy must be one of {", ".join(GOAL_POLICIES)}, got '
                           f'{p.value!r}')
        if any(p.name.startswith(params.SOLVER_PREFIX) for p in changed):
            try:
                settings = params.solver_settings(self, changed)
            except (ValueError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            with self._cond:
                self._base_settings = settings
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
        """Fill ``job.task/settings/model``; returns None, or (ErrorCode, message)."""
        from ciscvx_core.io.tasks import task_from_dict
        from ciscvx_core.pipeline import robot_model
        from ciscvx_core.transcription.task import TaskError
        try:
            d = convert.goal_to_task_dict(job.goal)
            with self._cond:
                base = self._base_settings
            task, settings, model = task_from_dict(d, robot_model, base)
        except convert.OverrideError as exc:
            return ErrorCode.INVALID_SOLVER_OVERRIDE, convert.short(exc)
        except TaskError as exc:
            return convert.task_error_code(exc.code), convert.short(exc.message)
        except (ValueError, TypeError, ArithmeticError) as exc:
            return ErrorCode.UNKNOWN, convert.short(f'invalid goal: {exc}')
        except Exception as exc:   # a validation bug must still answer the goal, and say so
            self.get_logger().error(f'{convert.short(job.request_id, 80)}: validation raised '
                                    f'{exc!r}\n{traceback.format_exc()}')
            return ErrorCode.UNKNOWN, convert.short(f'cannot validate the goal: {exc!r}')
        limit = float(self._param('time_limit_s'))
        if limit > 0 and (settings.time_limit_s == 0 or limit < settings.time_limit_s):
            settings = settings.replace(time_limit_s=limit)
        job.task, job.settings, job.model = task, settings, model
        return None

    # -------------------------------------------------------------------------------- scheduling
    def _submit(self, job):
        """Apply the goal policy; returns None when queued, else (ErrorCode, message)."""
        policy = self._param('goal_policy')
        with self._cond:
            if self._closing:
                return ErrorCode.UNKNOWN, 'planner is shutting down'
            busy = self._running is not None or bool(self._queue)
            if policy == 'reject' and busy:
                running = self._running.request_id if self._running else self._queue[0].request_id
                return ErrorCode.BUSY, f'planner busy with {running} (goal policy reject)'
            if policy == 'preempt':
                for old in self._queue:
                    old.preempted = True
                    self._finish_unsolved(old, ErrorCode.PREEMPTED,
                                          f'preempted by {job.request_id} before it started')
                    self._release(old)
                self._queue.clear()
                if self._running is not None:
                    self._running.preempted = True
            elif len(self._queue) >= int(self._param('queue_size')):
                return ErrorCode.BUSY, f'queue full ({len(self._queue)} goals waiting)'
            self._queue.append(job)
            self._cond.notify_all()
        return None

    def _release(self, job):
        """Start the action execution of ``job`` (once); its execute callback then waits for
        ``job.done``. No-op for topic goals."""
        with self._cond:
            if job.goal_handle is None or job.released:
                return
            job.released = True
        try:
            job.goal_handle.execute()
        except Exception as exc:   # a goal handle of a server being destroyed
            self.get_logger().warning(f'{job.request_id}: cannot start its execution: {exc!r}')

    def _dequeue(self, job):
        """Remove a job that has not started; True when it was still waiting."""
        with self._cond:
            if job in self._queue:
                self._queue.remove(job)
                return True
        return False

    def _finish_unsolved(self, job, code, message, status=None):
        """End a job that has no solve result (rejected, canceled before it ran, or failed)."""
        if status is None:
            status = Plan.STATUS_CANCELED if code in (ErrorCode.CANCELED, ErrorCode.PREEMPTED) \
                else Plan.STATUS_INVALID_GOAL
        plan = convert.empty_plan(job.request_id, status, code, message, job.goal.robot,
                                  self.get_clock().now().to_msg())
        job.result = PlanTrajectory.Result(error_code=ErrorCode(value=code), error_msg=message,
                                           planning_time_s=time.monotonic() - job.received,
                                           plan=plan)
        job.done.set()

    def _work(self):
        while True:
            with self._cond:
                while not self._queue and not self._closing:
                    self._cond.wait()
                if self._closing:
                    return
                job = self._queue.popleft()
                self._running = job
            self._release(job)
            try:
                if job.should_stop():
                    code = ErrorCode.PREEMPTED if job.preempted else ErrorCode.CANCELED
                    self._finish_unsolved(job, code, 'canceled before its solve started')
                else:
                    self._run(job)
            except Exception as exc:   # never lose a result, never kill the worker
                self.get_logger().error(f'{job.request_id}: {exc!r}\n{traceback.format_exc()}')
                if not job.done.is_set():
                    self._finish_unsolved(job, ErrorCode.UNKNOWN, f'internal error: {exc!r}',
                                          status=Plan.STATUS_NUMERICAL_ERROR)
            finally:
                with self._cond:
                    self._running = None
                    self._cond.notify_all()

    def _run(self, job):
        from ciscvx_core.io.outputs import solution_arrays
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
        try:
            result = solve(job.task, job.settings, model=job.model, callback=feedback,
                           should_stop=job.should_stop)
        except Exception as exc:
            log.error(f'{job.request_id}: solve raised {exc!r}\n{traceback.format_exc()}')
            self._finish_unsolved(job, ErrorCode.UNKNOWN, f'solve failed: {exc!r}',
                                  status=Plan.STATUS_NUMERICAL_ERROR)
            return
        arrays = solution_arrays(result)
        plan = convert.result_to_plan(result, job.request_id,
                                      stamp=self.get_clock().now().to_msg(),
                                      frame_id=self._param('frame_id'),
                                      preempted=job.preempted, arrays=arrays)
        self._plan_pub.publish(plan)
        self._traj_pub.publish(plan.joint_trajectory)
        self.solves += 1
        code = plan.error_code.value
        msg = plan.message
        text = (f'{job.request_id}: {result.status} after {result.iterations} iterations, '
                f'{result.solve_time_s:.2f} s (compile {result.compile_time_s:.1f} s), final '
                f'time {result.final_time_s:.3f} s, valid {plan.valid}: {msg}')
        if code == ErrorCode.NONE:
            log.info(text)
        else:
            log.warning(text)
        self._write_outputs(job, result)      # before the result: it names files that exist
        job.result = PlanTrajectory.Result(error_code=ErrorCode(value=code), error_msg=msg,
                                           planning_time_s=time.perf_counter() - t0, plan=plan)
        job.done.set()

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
            job = Job(msg, 'topic')
            err = self._validate(job) or self._submit(job)
            if err:
                self.get_logger().warning(f'goal {convert.short(job.request_id, 80)} on ~/goal '
                                          f'rejected: {convert.error_name(err[0])}: {err[1]}')
        except Exception as exc:
            self.get_logger().error(f'~/goal callback failed: {exc!r}')

    def _on_goal_request(self, goal_request):
        # Validation happens after acceptance so that a rejected goal still gets its error code.
        return GoalResponse.ACCEPT

    def _on_accepted(self, goal_handle):
        """Validate and enqueue an accepted action goal (no executor thread waits for it)."""
        job = None
        try:
            job = Job(goal_handle.request.goal, 'action', goal_handle)
            with self._cond:
                self._jobs[bytes(goal_handle.goal_id.uuid)] = job
            err = self._validate(job) or self._submit(job)
            if err:
                self.get_logger().warning(f'goal {convert.short(job.request_id, 80)} rejected: '
                                          f'{convert.error_name(err[0])}: {err[1]}')
                self._finish_unsolved(job, *err)
                self._release(job)
        except Exception as exc:
            self.get_logger().error(f'accepting a goal failed: {exc!r}\n'
                                    f'{traceback.format_exc()}')
            if job is not None and not job.done.is_set():
                self._finish_unsolved(job, ErrorCode.UNKNOWN, f'internal error: {exc!r}')
            if job is not None:
                self._release(job)
            else:
                goal_handle.execute()

    def _on_cancel(self, goal_handle):
        try:
            with self._cond:
                job = self._jobs.get(bytes(goal_handle.goal_id.uuid))
            if job is not None and self._dequeue(job):   # still waiting: end it now
                job.canceled_in_queue = True
                self._finish_unsolved(job, ErrorCode.CANCELED, 'canceled while queued')
                self._release(job)
        except Exception as exc:
            self.get_logger().error(f'cancel callback failed: {exc!r}')
        return CancelResponse.ACCEPT   # a running solve stops at its next iteration

    def _execute(self, goal_handle):
        with self._cond:
            self._inflight += 1
            job = self._jobs.pop(bytes(goal_handle.goal_id.uuid), None)
        try:
            if job is None:
                raise RuntimeError('no job for this goal')
            while not job.done.wait(0.05):
                pass
            if job.canceled_in_queue:
                # the cancel callback ran just before rclpy marks the goal CANCELING
                deadline = time.monotonic() + 2.0
                while not job.cancel_requested() and time.monotonic() < deadline:
                    time.sleep(0.005)
            result = job.result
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
            with self._cond:
                self._inflight -= 1
                self._cond.notify_all()

    def _on_info(self, request, response):
        try:
            from ciscvx_core.pipeline import robot_model
            from ciscvx_core.robots import ROBOT_NAMES
            if request.robot not in ROBOT_NAMES:
                response.success = False
                response.message = (f'unknown robot {request.robot!r}; known: '
                                    f'{", ".join(ROBOT_NAMES)}')
                return response
            with self._cond:
                base = self._base_settings
            m = robot_model(request.robot, base)
            names = list(m.joint_names)
            lo = [-math.inf] * len(names)
            hi = [math.inf] * len(names)
            for j, hinge in enumerate(m.joint_names_hinge):
                if m.joint_limited[j]:
                    k = names.index(hinge)
                    lo[k], hi[k] = float(m.joint_range[j][0]), float(m.joint_range[j][1])
            response.success = True
            response.message = ''
            response.joint_names = names
            response.actuator_names = list(m.actuator_names)
            response.default_qpos = [float(v) for v in m.default_qpos]
            response.joint_range_min, response.joint_range_max = lo, hi
            response.torque_min = [float(v) for v in m.tau_min]
            response.torque_max = [float(v) for v in m.tau_max]
            response.contact_names = list(m.contact_names)
        except Exception as exc:
            response.success = False
            response.message = f'internal error: {exc!r}'
        return response

    # -------------------------------------------------------------------------------- shutdown
    def close(self, timeout=30.0):
        """Stop the worker (the running solve stops at its next iteration, queued goals end
        CANCELED) and wait for the execute callbacks to hand their results back. Idempotent."""
        with self._cond:
            if self._closing and not self._worker.is_alive() and self._inflight == 0:
                return
            self._closing = True
            if self._running is not None:
                self._running.aborted = True
            pending = list(self._queue)
            self._queue.clear()
            self._cond.notify_all()
        for job in pending:
            job.aborted = True
            self._finish_unsolved(job, ErrorCode.CANCELED, 'planner shut down')
            self._release(job)
        self._worker.join(timeout)
        deadline = time.monotonic() + 5.0
        with self._cond:
            waited = self._inflight > 0
            while self._inflight and time.monotonic() < deadline:
                self._cond.wait(0.05)
        if waited:   # let the action server store the results the callbacks just returned
            time.sleep(0.2)

    def destroy_node(self):
        self.close()
        try:
            self._action.destroy()
        except Exception:
            pass
        return super().destroy_node()


def main(args=None):
    return spin_node(PlannerNode, 'planner',
                     lambda node: int(node.get_parameter('queue_size').value) + 4, args)


if __name__ == '__main__':
    sys.exit(main())
