"""The planner node in-process: action and topic goals, outputs, validation, cancel, goal policy.

Every solve is tiny (monopod, 5 nodes, 4 substeps). "Quick" goals use loose tolerances so the SCP
loop can meet them in a few iterations; "long" goals use zero tolerances and a large iteration
limit, so they run until canceled, preempted or timed out (with a time limit as a safety net).
"""
import math
import time

import pytest
from ciscvx_interfaces.action import PlanTrajectory
from ciscvx_interfaces.msg import ErrorCode, GoalState, Plan
from ciscvx_interfaces.srv import GetRobotInfo
from diagnostic_msgs.msg import KeyValue
from ciscvx_ros.action_client import SafeActionClient
from rcl_interfaces.msg import ParameterType
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from ciscvx_core.limits import MAX_ID_LENGTH
from ciscvx_core.outcome import Outcome
from ciscvx_ros import convert, qos

SOLVER = dict(nodes=5, substeps=4, verify_substeps=10, max_iterations=5)
LOOSE = dict(delta_min=0.5, eps_px=1.0, eps_ep=1e-2, max_iterations=40, tol_defect=1e3,
             tol_joint_drift=1.0, tol_penetration=1.0, tol_complementarity=1e6,
             tol_friction_cone=1.0, tol_goal=1e3)
LONG = dict(max_iterations=100000, eps_px=0.0, eps_ep=0.0, delta_min=1e-9, time_limit_s=60.0)
DEEP_PLAN = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


def make_planner(ros, **extra):
    from ciscvx_ros.planner import PlannerNode
    values = dict(robots=['monopod'], preload_terrains=['flat'])
    values.update({'solver.' + k: v for k, v in SOLVER.items()})
    values.update(extra)
    overrides = [Parameter(k, value=v) for k, v in values.items()]
    return ros.add(PlannerNode(context=ros.context, parameter_overrides=overrides))


def goal_msg(request_id='', dx=0.2, **overrides):
    from ciscvx_core.pipeline import robot_model
    q0 = list(robot_model('monopod').default_qpos)
    g = GoalState(request_id=request_id, robot='monopod', min_final_time=0.5,
                  max_final_time=1.0)
    g.terrain.type = 'flat'
    g.initial_qpos = q0
    g.goal_qpos = [q0[0] + dx, math.nan, math.nan, math.nan]
    g.solver_overrides = [KeyValue(key=k, value=str(v)) for k, v in overrides.items()]
    return g


class Client:
    """An action client node with helpers that wait on the harness executor."""

    def __init__(self, ros, name='client'):
        self.ros = ros
        self.node = ros.node(name)
        self.action = SafeActionClient(self.node, PlanTrajectory, '/planner/plan_trajectory',
                                       callback_group=ReentrantCallbackGroup())
        self.info = self.node.create_client(GetRobotInfo, '/planner/get_robot_info',
                                            callback_group=ReentrantCallbackGroup())
        assert self.action.wait_for_server(timeout_sec=10.0)
        assert self.info.wait_for_service(timeout_sec=10.0)

    def send(self, goal):
        """Send ``goal``; returns a dict that fills in: handle, feedback (list), result."""
        out = dict(feedback=[], handle=None, result=None, result_at=None, feedback_at=[])

        def on_feedback(msg):
            out['feedback'].append(msg.feedback)
            out['feedback_at'].append(time.monotonic())

        def on_result(fut):
            out['result'] = fut.result()
            out['result_at'] = time.monotonic()

        def on_goal(fut):
            out['handle'] = fut.result()
            if out['handle'].accepted:
                out['handle'].get_result_async().add_done_callback(on_result)

        self.action.send_goal_async(PlanTrajectory.Goal(goal=goal),
                                    feedback_callback=on_feedback).add_done_callback(on_goal)
        return out

    def wait_result(self, out, timeout=60.0):
        assert self.ros.wait_for(lambda: out['result'] is not None, timeout), 'no action result'
        return out['result']

    def robot_info(self, robot='monopod', timeout=5.0):
        fut = self.info.call_async(GetRobotInfo.Request(robot=robot))
        assert self.ros.wait_for(fut.done, timeout), 'get_robot_info did not answer'
        return fut.result()

    def close(self):
        self.action.destroy()


@pytest.fixture
def client_factory(ros):
    clients = []

    def make(name='client'):
        c = Client(ros, name)
        clients.append(c)
        return c
    yield make
    for c in clients:
        c.close()


def subscribe(ros, name, msg_type, topic, qos_profile=qos.PLAN):
    node = ros.node(name)
    got = []
    node.create_subscription(msg_type, topic, got.append, qos_profile)
    return got


def check_plan_consistent(plan, nodes=SOLVER['nodes']):
    """Invariants that hold for every published plan, converged or not."""
    assert plan.valid == (plan.status == Plan.STATUS_CONVERGED)
    assert plan.valid == (plan.error_code.value == ErrorCode.NONE)
    assert plan.status_text == convert.PLAN_STATUS_TEXT[plan.status]
    assert Outcome(plan.status_text).kind == 'solve'
    assert convert.codes(plan.status_text)[0] == plan.status
    traj = plan.joint_trajectory
    assert list(traj.joint_names) == ['rootx', 'rootz', 'rooty', 'knee']
    M = len(traj.points)
    assert M >= nodes
    assert len(plan.t_nodes) == nodes
    assert convert.multiarray_to_numpy(plan.ctrl).shape == (M, 1)
    assert convert.multiarray_to_numpy(plan.xmax).shape == (M, 6)
    assert convert.multiarray_to_numpy(plan.contact_force).shape == (M, 1, 2)
    assert convert.multiarray_to_numpy(plan.contact_impulse).shape == (nodes, 1, 2)
    assert convert.multiarray_to_numpy(plan.sd).shape == (M, 1)
    assert len(plan.contact_mode) == nodes - 1 and len(plan.impact) == nodes
    assert plan.stats.nodes == nodes and plan.stats.substeps == SOLVER['substeps']
    times = [convert.duration_to_seconds(p.time_from_start) for p in traj.points]
    assert all(b >= a for a, b in zip(times, times[1:]))
    assert abs(times[-1] - plan.stats.final_time_s) < 1e-6
    assert 0.5 - 1e-6 <= plan.stats.final_time_s <= 1.0 + 1e-6
    for p in traj.points:   # effort only on the actuated knee
        assert list(p.effort[:3]) == [0.0, 0.0, 0.0]


def test_parameters_declared_with_ranges_and_validated(ros):
    from ciscvx_core.config import SOLVER_SETTINGS, SolverSettings
    planner = make_planner(ros)
    for name, spec in SOLVER_SETTINGS.items():
        assert planner.has_parameter('solver.' + name) == spec.exported
        if not spec.exported:
            continue
        desc = planner.describe_parameter('solver.' + name)
        if spec.type is bool:
            assert desc.type == ParameterType.PARAMETER_BOOL
            assert not desc.integer_range and not desc.floating_point_range
        else:
            rng = desc.integer_range if spec.type is int else desc.floating_point_range
            assert len(rng) == 1 and rng[0].from_value == spec.lo and rng[0].to_value == spec.hi
        assert desc.description
    assert planner.get_parameter('solver.nodes').value == 5
    assert planner.get_parameter('solver.w_px').value == SolverSettings().w_px
    for name in ('robots', 'goal_policy', 'result_timeout_s', 'queue_size', 'output_dir'):
        assert planner.has_parameter(name)
    assert not planner.has_parameter('time_limit_s')     # the cap is solver.time_limit_s
    assert planner.get_parameter('goal_policy').value == 'queue'
    assert planner.get_parameter('solver.refine_modes').value is True
    bad = [Parameter('goal_policy', value='lifo'), Parameter('solver.nodes', value=1),
           Parameter('solver.delta_min', value=2.0),   # delta_min must stay below delta0 = 1
           Parameter('solver.refine_modes', value=0)]  # a bool parameter takes no integer
    for p in bad:
        res = planner.set_parameters([p])[0]
        assert not res.successful and res.reason, p.name
    assert planner.get_parameter('solver.nodes').value == 5
    ok = planner.set_parameters([Parameter('goal_policy', value='preempt'),
                                 Parameter('solver.eps_px', value=1e-4),
                                 Parameter('solver.clamp_delta', value=False)])
    assert all(r.successful for r in ok)
    assert planner.get_parameter('goal_policy').value == 'preempt'
    assert planner._base_settings.clamp_delta is False and planner._base_settings.eps_px == 1e-4


def test_action_goal_feedback_result_and_late_subscriber(ros, client_factory):
    planner = make_planner(ros)
    client = client_factory()
    out = client.send(goal_msg('quick-1', **LOOSE))
    res = client.wait_result(out)
    r = res.result
    plan = r.plan
    assert plan.request_id == 'quick-1'
    check_plan_consistent(plan)
    # one feedback per SCP iteration, numbered 1..iterations
    assert plan.stats.iterations >= 1
    assert [f.iteration for f in out['feedback']] == list(range(1, plan.stats.iterations + 1))
    assert r.error_code.value == plan.error_code.value
    if plan.valid:
        assert res.status == 4   # GoalStatus.STATUS_SUCCEEDED
    else:   # the tiny solve did not converge: a failure with its status, never marked valid
        assert r.error_code.value != ErrorCode.NONE and res.status == 6   # ABORTED
    assert r.planning_time_s > 0
    assert planner.solves == 1
    # subscribers that join after the solve still get both outputs (transient local)
    plans = subscribe(ros, 'late_plan', Plan, '/planner/plan')
    trajs = subscribe(ros, 'late_traj', JointTrajectory, '/planner/joint_trajectory')
    assert ros.wait_for(lambda: plans and trajs, 10.0), 'late subscriber got no plan'
    assert plans[-1].request_id == 'quick-1'
    assert len(trajs[-1].points) == len(plan.joint_trajectory.points)
    assert list(trajs[-1].joint_names) == list(plan.joint_trajectory.joint_names)


def test_loose_tolerances_pass_as_converged_and_valid(ros, client_factory):
    make_planner(ros)
    client = client_factory()
    r = client.wait_result(client.send(goal_msg('loose', **LOOSE))).result
    check_plan_consistent(r.plan)
    # LOOSE has 1 m penetration (and 1e3 defect) tolerances: this checks the bookkeeping of a
    # converged goal (status, valid, error code, verification), not the quality of the plan.
    # The SCP loop meets its stopping rule within 40 iterations; the plan is valid exactly when
    # the core says converged (checked above), and here it does.
    assert r.plan.status_text == 'converged', r.plan.message
    assert r.plan.valid and r.error_code.value == ErrorCode.NONE
    assert r.plan.verification.passed


def test_goal_topic_publishes_plan(ros):
    planner = make_planner(ros)
    plans = subscribe(ros, 'plan_listener', Plan, '/planner/plan')
    pub_node = ros.node('goal_publisher')
    pub = pub_node.create_publisher(GoalState, '/planner/goal', qos.GOAL)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0, 10.0)
    pub.publish(goal_msg('from-topic'))
    assert ros.wait_for(lambda: any(p.request_id == 'from-topic' for p in plans), 60.0)
    plan = [p for p in plans if p.request_id == 'from-topic'][-1]
    check_plan_consistent(plan)
    assert plan.stats.iterations <= SOLVER['max_iterations']
    assert planner.solves == 1


def test_invalid_goals_get_error_codes_and_change_nothing(ros, client_factory):
    planner = make_planner(ros)
    client = client_factory()
    plans = subscribe(ros, 'plan_listener', Plan, '/planner/plan')

    def edit(fn):
        g = goal_msg()
        fn(g)
        return g

    cases = [
        (ErrorCode.UNKNOWN_ROBOT, edit(lambda g: setattr(g, 'robot', 'hexapod'))),
        (ErrorCode.INVALID_STATE, edit(lambda g: setattr(g, 'initial_qpos', [0.0, 1.0]))),
        (ErrorCode.INVALID_STATE, edit(lambda g: setattr(g, 'initial_qvel', [0.0] * 7))),
        (ErrorCode.INVALID_STATE, edit(lambda g: setattr(g, 'goal_qpos', [0.0] * 3))),
        (ErrorCode.INVALID_STATE,
         edit(lambda g: setattr(g, 'initial_qpos', [0.0, math.inf, 0.0, 0.0]))),
        (ErrorCode.GOAL_OUTSIDE_LIMITS,
         edit(lambda g: setattr(g, 'goal_qpos', [0.0, math.nan, math.nan, 3.0]))),
        (ErrorCode.INVALID_HORIZON, edit(lambda g: setattr(g, 'max_final_time', 0.1))),
        (ErrorCode.INVALID_HORIZON, edit(lambda g: setattr(g, 'min_final_time', 0.0))),
        (ErrorCode.UNKNOWN_TERRAIN, edit(lambda g: setattr(g.terrain, 'type', 'lava'))),
        (ErrorCode.INVALID_SOLVER_OVERRIDE,
         edit(lambda g: setattr(g, 'solver_overrides', [KeyValue(key='speed', value='1')]))),
        (ErrorCode.INVALID_SOLVER_OVERRIDE,
         edit(lambda g: setattr(g, 'solver_overrides', [KeyValue(key='nodes', value='1')]))),
        (ErrorCode.INVALID_SOLVER_OVERRIDE,
         edit(lambda g: setattr(g, 'solver_overrides', [KeyValue(key='nodes', value='x')]))),
    ]
    for code, goal in cases:
        res = client.wait_result(client.send(goal), timeout=10.0)
        r = res.result
        assert r.error_code.value == code, (convert.error_name(r.error_code), r.error_msg)
        assert r.error_msg, 'a rejected goal needs a readable message'
        assert r.plan.status == Plan.STATUS_INVALID_GOAL and not r.plan.valid
        assert res.status == 6   # ABORTED
        info = client.robot_info()   # the node keeps serving
        assert info.success and list(info.joint_names) == ['rootx', 'rootz', 'rooty', 'knee']
    assert planner.solves == 0
    time.sleep(0.2)
    assert plans == [], 'a rejected action goal is answered by its result, not on ~/plan'
    # a bad goal on the topic is answered with one Plan on ~/plan; the node still serves
    pub = ros.node('goal_publisher').create_publisher(GoalState, '/planner/goal', qos.GOAL)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0, 10.0)
    cases[0][1].request_id = 'bad-topic'
    pub.publish(cases[0][1])
    assert ros.wait_for(lambda: plans, 10.0)
    time.sleep(0.3)
    assert [(p.request_id, p.status, p.error_code.value, p.valid) for p in plans] == [
        ('bad-topic', Plan.STATUS_INVALID_GOAL, ErrorCode.UNKNOWN_ROBOT, False)]
    assert client.robot_info().success and planner.solves == 0
    unknown = client.robot_info('hexapod')
    assert not unknown.success and 'hexapod' in unknown.message


def test_robot_info_service(ros, client_factory):
    make_planner(ros)
    info = client_factory().robot_info()
    assert info.success
    assert list(info.actuator_names) == ['knee'] and list(info.contact_names) == ['foot']
    assert len(info.default_qpos) == 4
    assert math.isinf(info.joint_range_min[0]) and info.joint_range_min[3] == -2.5
    assert info.torque_max[0] == pytest.approx(100.0)


def wait_feedback(ros, out, n=1, timeout=60.0):
    assert ros.wait_for(lambda: len(out['feedback']) >= n, timeout), 'no feedback'


def test_cancel_mid_solve_and_service_answers_during_solve(ros, client_factory):
    planner = make_planner(ros)
    client = client_factory()
    out = client.send(goal_msg('long', **LONG))
    wait_feedback(ros, out, 3)
    t0 = time.monotonic()
    info = client.robot_info(timeout=2.0)    # answered while the worker solves
    assert info.success and time.monotonic() - t0 < 2.0
    assert out['result'] is None
    n_at_cancel = len(out['feedback'])
    cancel = out['handle'].cancel_goal_async()
    t_cancel = time.monotonic()
    res = client.wait_result(out, timeout=20.0)
    r = res.result
    assert r.error_code.value == ErrorCode.CANCELED, r.error_msg
    assert res.status == 5   # GoalStatus.STATUS_CANCELED
    assert ros.wait_for(cancel.done, 5.0)
    # honoured between iterations: at most a couple more iterations ran after the request
    # (the one in flight plus feedback still in transit), well under a second
    assert r.plan.stats.iterations <= n_at_cancel + 3
    assert out['result_at'] - t_cancel < 5.0
    assert r.plan.status == Plan.STATUS_CANCELED and not r.plan.valid
    check_plan_consistent(r.plan)
    assert planner.solves == 1
    # and the planner serves the next goal
    r2 = client.wait_result(client.send(goal_msg('after-cancel'))).result
    assert r2.plan.request_id == 'after-cancel' and r2.error_code.value != ErrorCode.CANCELED


def test_solver_time_limit_caps_the_goal_and_gives_timeout(ros, client_factory):
    make_planner(ros, **{'solver.time_limit_s': 0.5})     # the goal asks for 60 s: capped
    client = client_factory()
    t0 = time.monotonic()
    r = client.wait_result(client.send(goal_msg('timed', **LONG))).result
    assert r.error_code.value == ErrorCode.TIMEOUT, r.error_msg
    assert r.plan.status == Plan.STATUS_TIME_LIMIT and not r.plan.valid
    assert r.plan.stats.iterations >= 1
    check_plan_consistent(r.plan)
    assert time.monotonic() - t0 < 30.0


def test_goal_policy_reject(ros, client_factory):
    make_planner(ros, goal_policy='reject')
    client = client_factory()
    first = client.send(goal_msg('first', **LONG))
    wait_feedback(ros, first)
    second = client.wait_result(client.send(goal_msg('second')), timeout=10.0).result
    assert second.error_code.value == ErrorCode.BUSY and 'first' in second.error_msg
    assert first['result'] is None       # the running solve is untouched
    first['handle'].cancel_goal_async()
    assert client.wait_result(first, 20.0).result.error_code.value == ErrorCode.CANCELED


def test_goal_policy_queue_runs_goals_in_order(ros, client_factory):
    planner = make_planner(ros, goal_policy='queue')
    client = client_factory()
    a = client.send(goal_msg('a', max_iterations=60))
    wait_feedback(ros, a)
    b = client.send(goal_msg('b'))
    c = client.send(goal_msg('c'))
    ra, rb, rc = (client.wait_result(x).result for x in (a, b, c))
    assert [r.plan.request_id for r in (ra, rb, rc)] == ['a', 'b', 'c']
    for r in (ra, rb, rc):
        assert r.error_code.value not in (ErrorCode.BUSY, ErrorCode.PREEMPTED)
        check_plan_consistent(r.plan)
    assert ra.plan.stats.iterations == 60     # a was not cut short by the goals behind it
    assert a['result_at'] <= b['result_at'] <= c['result_at']
    # b's solve started only after a finished
    assert b['feedback_at'] and min(b['feedback_at']) >= a['result_at'] - 0.05
    assert planner.solves == 3


def test_goal_policy_preempt(ros, client_factory):
    make_planner(ros, goal_policy='preempt')
    client = client_factory()
    old = client.send(goal_msg('old', **LONG))
    wait_feedback(ros, old, 2)
    new = client.send(goal_msg('new'))
    r_old = client.wait_result(old, 20.0).result
    r_new = client.wait_result(new, 60.0).result
    assert r_old.error_code.value == ErrorCode.PREEMPTED, r_old.error_msg
    assert r_old.plan.status == Plan.STATUS_CANCELED and not r_old.plan.valid
    assert 'preempted' in r_old.plan.message
    assert r_new.plan.request_id == 'new'
    assert r_new.error_code.value not in (ErrorCode.PREEMPTED, ErrorCode.CANCELED)
    check_plan_consistent(r_new.plan)


def test_shipped_config_files_load_into_the_nodes(ros):
    import os
    from rclpy.parameter import parameter_dict_from_yaml_file
    from conftest import REPO
    from ciscvx_ros.planner import PlannerNode
    from ciscvx_ros.tracker import TrackerNode
    path = os.path.join(REPO, 'config', 'planner.yaml')
    loaded = parameter_dict_from_yaml_file(path, target_nodes=['planner'])
    overrides = [Parameter.from_parameter_msg(p) for p in loaded.values()]
    by_name = {p.name: p.value for p in overrides}
    assert by_name['goal_policy'] in ('reject', 'queue', 'preempt')
    # keep the test's compile small: preload only what the other tests use
    overrides = [p for p in overrides if p.name not in ('robots', 'preload_terrains')]
    overrides += [Parameter('robots', value=['monopod']),
                  Parameter('preload_terrains', value=['flat'])]
    overrides += [Parameter('solver.' + k, value=v) for k, v in SOLVER.items()]
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=overrides))
    for name, value in by_name.items():
        if name not in ('robots', 'preload_terrains'):
            assert planner.get_parameter(name).value == value, name
    path = os.path.join(REPO, 'config', 'tracker.yaml')
    loaded = parameter_dict_from_yaml_file(path, target_nodes=['tracker'])
    overrides = [Parameter.from_parameter_msg(p) for p in loaded.values()]
    tracker = ros.add(TrackerNode(context=ros.context, parameter_overrides=overrides))
    for p in overrides:
        assert tracker.get_parameter(p.name).value == p.value, p.name


def _run_main(module, *ros_args, ready=None):
    """Run ``python -m module --ros-args ...``; with ``ready``, SIGINT once a line containing
    it was printed (a start-up under load may take long). Returns (exit code, output)."""
    import os
    import signal
    import subprocess
    import sys
    from conftest import REPO
    env = dict(os.environ, PYTHONPATH=REPO)
    proc = subprocess.Popen([sys.executable, '-m', module, '--ros-args', *ros_args], cwd=REPO,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    if ready is not None:
        for line in proc.stdout:           # ends when the process closes its output
            lines.append(line)
            if ready in line:
                break
        time.sleep(2.0)                    # the line comes from the constructor: let it spin
        deadline = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < deadline:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                pass
    out, _ = proc.communicate(timeout=120.0)
    return proc.returncode, ''.join(lines) + out


def test_main_refuses_bad_parameters_with_a_readable_message():
    rc, out = _run_main('ciscvx_ros.planner', '-p', 'robots:=[]', '-p', 'goal_policy:=lifo')
    assert rc == 1 and 'cannot start' in out and 'goal_policy' in out, out
    rc, out = _run_main('ciscvx_ros.planner', '-p', 'robots:=[hexapod]')
    assert rc == 1 and 'hexapod' in out, out


def test_main_serves_until_sigint_and_exits_cleanly():
    rc, out = _run_main('ciscvx_ros.planner', '-p', 'robots:=[]', '-r',
                        '__node:=planner_main_test', ready='planner ready')
    assert 'planner ready' in out, out
    assert rc == 0, out
    assert 'terminate called' not in out and 'Traceback' not in out, out


def test_cancel_of_a_queued_goal_does_not_wait_for_the_running_one(ros, client_factory):
    planner = make_planner(ros, goal_policy='queue')
    client = client_factory()
    running = client.send(goal_msg('running', **LONG))
    wait_feedback(ros, running)
    queued = client.send(goal_msg('queued'))
    assert ros.wait_for(lambda: queued['handle'] is not None, 10.0)
    queued['handle'].cancel_goal_async()
    res = client.wait_result(queued, 10.0)
    assert res.result.error_code.value == ErrorCode.CANCELED and res.status == 5
    assert queued['feedback'] == [] and running['result'] is None   # never ran; A untouched
    running['handle'].cancel_goal_async()
    assert client.wait_result(running, 20.0).result.error_code.value == ErrorCode.CANCELED
    assert planner.solves == 1


def test_close_during_a_solve_still_answers_every_goal(ros, client_factory):
    planner = make_planner(ros, goal_policy='queue')
    client = client_factory()
    running = client.send(goal_msg('running', **LONG))
    wait_feedback(ros, running)
    queued = client.send(goal_msg('queued'))
    assert ros.wait_for(lambda: len(planner.scheduler.queued) == 1, 10.0)   # waiting
    t0 = time.monotonic()
    planner.close()
    assert time.monotonic() - t0 < 10.0
    for out in (running, queued):
        res = client.wait_result(out, 10.0)
        assert res.result.error_code.value == ErrorCode.CANCELED
        assert res.status == 6     # aborted: nobody asked for the cancel
    # after close, new goals are answered (not queued forever)
    late = client.wait_result(client.send(goal_msg('late')), 10.0).result
    assert late.error_code.value == ErrorCode.CANCELED and 'shutting down' in late.error_msg


def test_burst_of_queued_goals_leaves_the_executor_free(ros, client_factory):
    """Queued goals wait without holding executor threads (the harness has only 4): the service
    answers, cancel reaches the running solve, and every goal gets its answer."""
    from action_msgs.msg import GoalStatus
    planner = make_planner(ros, goal_policy='queue', queue_size=7)
    c1, c2 = client_factory('client1'), client_factory('client2')
    running = c1.send(goal_msg('running', **LONG))
    wait_feedback(ros, running)
    burst = [(c1 if k % 2 else c2).send(goal_msg(f'burst-{k}')) for k in range(7)]
    assert ros.wait_for(lambda: len(planner.scheduler.queued) == 7, 10.0)
    t0 = time.monotonic()
    assert c2.robot_info(timeout=2.0).success and time.monotonic() - t0 < 2.0
    # waiting, not executing (the server's state: a client's handle learns it from the status
    # topic, whose last message may have come before the handle existed)
    assert all(job.goal_handle.status == GoalStatus.STATUS_ACCEPTED
               for job in planner.scheduler.queued)
    over = c1.wait_result(c1.send(goal_msg('one-too-many')), 10.0).result
    assert over.error_code.value == ErrorCode.BUSY and 'queue full' in over.error_msg
    n = len(running['feedback'])
    running['handle'].cancel_goal_async()
    r = c1.wait_result(running, 10.0).result
    assert r.error_code.value == ErrorCode.CANCELED and r.plan.stats.iterations <= n + 3
    results = [(c1 if k % 2 else c2).wait_result(b, 60.0).result for k, b in enumerate(burst)]
    assert [x.plan.request_id for x in results] == [f'burst-{k}' for k in range(7)]
    assert all(x.error_code.value not in (ErrorCode.BUSY, ErrorCode.CANCELED,
                                          ErrorCode.UNKNOWN) for x in results)
    assert planner.solves == 8


# ------------------------------------------------------------------------------------------------
# topic goals: each ends in exactly one Plan on ~/plan (issue 19, point 4)
# ------------------------------------------------------------------------------------------------
def test_every_topic_goal_ends_in_exactly_one_plan_with_its_code(ros, monkeypatch):
    """Rejected (validation, BUSY), preempted, failed (the solve raises) and shut-down topic
    goals each get one Plan with their request id, status and ErrorCode; a solved one its plan
    with the trajectory."""
    import ciscvx_core.pipeline as pipeline
    real_solve = pipeline.solve

    def solve(task, settings=None, **kw):
        if settings.seed == 99:
            raise RuntimeError('injected bug in the solve')
        return real_solve(task, settings, **kw)
    monkeypatch.setattr(pipeline, 'solve', solve)
    planner = make_planner(ros, goal_policy='reject')
    plans = subscribe(ros, 'plan_log', Plan, '/planner/plan', DEEP_PLAN)
    pub = ros.node('goal_publisher').create_publisher(GoalState, '/planner/goal', qos.GOAL)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0, 10.0)

    def running(rid):
        return ros.wait_for(lambda: planner.scheduler.running is not None
                            and planner.scheduler.running.request_id == rid, 30.0)

    pub.publish(goal_msg('long', **LONG))
    assert running('long')
    pub.publish(goal_msg('busy'))                      # policy reject: BUSY
    bad = goal_msg('bad')
    bad.robot = 'hexapod'
    pub.publish(bad)                                   # validation: UNKNOWN_ROBOT
    assert ros.wait_for(lambda: len(plans) == 2, 10.0)
    assert planner.set_parameters([Parameter('goal_policy', value='preempt')])[0].successful
    pub.publish(goal_msg('boom', seed=99))             # preempts 'long'; its solve raises
    assert ros.wait_for(lambda: len(plans) == 4, 30.0)
    assert planner.set_parameters([Parameter('goal_policy', value='queue')])[0].successful
    pub.publish(goal_msg('long2', **LONG))
    assert running('long2')
    pub.publish(goal_msg('queued'))
    assert ros.wait_for(lambda: len(planner.scheduler.queued) == 1, 10.0)
    planner.close()                                    # both end: CANCELED
    assert ros.wait_for(lambda: len(plans) == 6, 10.0)
    time.sleep(0.3)
    got = {p.request_id: p for p in plans}
    assert len(plans) == len(got) == 6, [p.request_id for p in plans]
    expected = {'busy': (Plan.STATUS_INVALID_GOAL, ErrorCode.BUSY, False),
                'bad': (Plan.STATUS_INVALID_GOAL, ErrorCode.UNKNOWN_ROBOT, False),
                'long': (Plan.STATUS_CANCELED, ErrorCode.PREEMPTED, True),
                'boom': (Plan.STATUS_NUMERICAL_ERROR, ErrorCode.UNKNOWN, False),
                'long2': (Plan.STATUS_CANCELED, ErrorCode.CANCELED, True),
                'queued': (Plan.STATUS_CANCELED, ErrorCode.CANCELED, False)}
    for rid, (status, code, solved) in expected.items():
        p = got[rid]
        assert (p.status, p.error_code.value) == (status, code), (rid, p.status_text, p.message)
        assert not p.valid and p.message and p.status_text == convert.PLAN_STATUS_TEXT[status]
        assert (len(p.joint_trajectory.points) > 0) == solved, rid
    assert 'busy with long' in got['busy'].message
    assert 'injected bug' in got['boom'].message
    assert 'shut' in got['queued'].message


# ------------------------------------------------------------------------------------------------
# preload (issue 19, point 5)
# ------------------------------------------------------------------------------------------------
def sinusoid_goal(request_id, amplitude=0.03, wavelength=1.3, **overrides):
    """A goal on sinusoidal terrain from the standing pose lifted onto it."""
    from ciscvx_core.dynamics.terrain import Terrain
    from ciscvx_core.pipeline import preload_qpos, robot_model
    q0 = [float(v) for v in preload_qpos(robot_model('monopod'),
                                         Terrain('sinusoid', amplitude, wavelength))]
    g = goal_msg(request_id, **overrides)
    g.terrain.type, g.terrain.amplitude, g.terrain.wavelength = 'sinusoid', amplitude, wavelength
    g.initial_qpos = q0
    g.goal_qpos = [q0[0] + 0.2, math.nan, math.nan, math.nan]
    return g


def test_after_preload_a_sinusoid_goal_pays_no_compile(ros, client_factory):
    planner = make_planner(ros, preload_terrains=['flat', 'sinusoid'])
    assert planner.preload_failed == {}
    assert set(planner.preloaded) == {('monopod', 'flat'), ('monopod', 'sinusoid')}
    preload_s = planner.preloaded[('monopod', 'sinusoid')]
    client = client_factory()
    r = client.wait_result(client.send(sinusoid_goal('sine', max_iterations=1)), 120.0).result
    assert r.error_code.value not in (ErrorCode.UNKNOWN, ErrorCode.INVALID_STATE), r.error_msg
    compile_s = r.plan.stats.compile_time_s
    print(f'\nsinusoid preload {preload_s:.2f} s; the first sinusoid goal compiled '
          f'{compile_s:.3f} s')
    # kernels already in this process (an earlier test) make the preload itself quick
    assert compile_s < max(0.25 * preload_s, 0.5), (compile_s, preload_s)


def test_a_failed_preload_is_logged_and_the_ready_line_says_so(ros, monkeypatch, capfd):
    import ciscvx_core.pipeline as pipeline
    real_preload = pipeline.preload

    def preload(robot, settings=None, terrain_kinds=('flat', 'sinusoid')):
        if 'sinusoid' in terrain_kinds:
            raise RuntimeError('injected kernel failure')
        return real_preload(robot, settings, terrain_kinds)
    monkeypatch.setattr(pipeline, 'preload', preload)
    planner = make_planner(ros, preload_terrains=['flat', 'sinusoid'])
    assert set(planner.preloaded) == {('monopod', 'flat')}
    assert 'injected kernel failure' in planner.preload_failed[('monopod', 'sinusoid')]
    text = ''.join(capfd.readouterr())
    assert 'preloading monopod on sinusoid terrain FAILED' in text, text[-3000:]
    ready = [line for line in text.splitlines() if 'planner ready' in line]
    assert len(ready) == 1, text[-3000:]
    assert 'preloaded monopod/flat' in ready[0]
    assert 'preload FAILED for monopod/sinusoid' in ready[0]
    assert 'preloaded monopod/flat, monopod/sinusoid' not in ready[0]


def test_preload_tasks_start_on_the_terrain_for_every_robot():
    from ciscvx_core import dynamics as dyn
    from ciscvx_core.pipeline import PRELOAD_CLEARANCE, preload_task, robot_model
    from ciscvx_core.robots import ROBOT_NAMES
    for robot in ROBOT_NAMES:
        model = robot_model(robot)
        for kind in ('flat', 'sinusoid'):
            task = preload_task(model, kind)          # make_task validated it
            q, v = dyn.from_mujoco(model, task.initial_qpos, task.initial_qvel)
            sd = dyn.contact_kinematics(model, task.terrain, q, v).sd
            assert float(min(sd)) > 0.5 * PRELOAD_CLEARANCE, (robot, kind, sd)
            assert float(min(sd)) < 0.05, (robot, kind, sd)     # lifted just enough


# ------------------------------------------------------------------------------------------------
# logs (issue 19, point 6)
# ------------------------------------------------------------------------------------------------
def test_log_text_escapes_control_characters_and_cuts():
    from ciscvx_ros.convert.messages import LOG_LIMIT, log_text
    assert log_text('plain id') == 'plain id'
    assert log_text('a\nb\r\tc\x1b[31m') == 'a\\nb\\r\\tc\\x1b[31m'
    assert log_text('line\u2028sep\udc80') == 'line\\u2028sep\\udc80'
    assert log_text('x' * 100, 10) == 'xxxxxxx...'
    t0 = time.perf_counter()
    out = log_text('\n' * 10 ** 6)
    assert time.perf_counter() - t0 < 0.05
    assert len(out) <= LOG_LIMIT and '\n' not in out and out.endswith('...')


def test_outside_text_in_log_lines_is_cut_and_escaped(ros, client_factory, capfd):
    """A request id, robot name and override key with newlines, carriage returns, terminal
    escapes and 100 kB each (the solved goal's id: the 256 characters allowed): every log line
    of their goals (action and topic; rejected and solved) stays one short line."""
    planner = make_planner(ros)
    client = client_factory()
    evil = 'EVIL-ID\nINJECTED line\r\x1b[31m' + 'x' * 100_000
    bad_robot = goal_msg(evil)
    bad_robot.robot = 'hexa\nINJECTED robot' + 'y' * 100_000
    bad_key = goal_msg(evil)
    bad_key.solver_overrides = [KeyValue(key='speed\nINJECTED key' + 'z' * 100_000, value='1')]
    capfd.readouterr()
    # the solved goal's id stays within the request-id limit (longer ids are rejected as
    # INVALID_TASK, ciscvx_core.limits.MAX_ID_LENGTH) but carries the same escapes
    solved = goal_msg(evil[:MAX_ID_LENGTH], max_iterations=1)
    for goal in (bad_robot, bad_key, solved):
        client.wait_result(client.send(goal), 60.0)
    plans = subscribe(ros, 'plan_log', Plan, '/planner/plan', DEEP_PLAN)
    pub = ros.node('goal_publisher').create_publisher(GoalState, '/planner/goal', qos.GOAL)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0, 10.0)
    pub.publish(bad_robot)
    assert ros.wait_for(lambda: any(p.status == Plan.STATUS_INVALID_GOAL for p in plans), 10.0)
    time.sleep(0.3)
    text = ''.join(capfd.readouterr())
    lines = text.splitlines()
    ours = [line for line in lines if 'EVIL-ID' in line]
    assert len(ours) >= 4, text[-3000:]       # two rejections, the solve, the topic goal
    assert not [line for line in lines if line.lstrip().startswith('INJECTED')], \
        'a newline of the input split a log line'
    assert max(len(line) for line in lines) < 1000, max(len(line) for line in lines)
    assert '\x1b' not in text and '\r' not in text
    assert 'x' * 100 not in text and 'y' * 600 not in text and 'z' * 600 not in text
    assert planner.solves == 1 and client.robot_info().success
