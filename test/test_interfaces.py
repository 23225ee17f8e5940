"""Every ciscvx_interfaces type round-trips through pub/sub, a service and an action in-process."""
import math
import time

import pytest
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def _filled(msg_cls):
    """A message with every numeric/string/array field set to a recognisable non-default value."""
    from ciscvx_interfaces.msg import ErrorCode, GoalState, Plan, TrackingState
    from diagnostic_msgs.msg import KeyValue
    from trajectory_msgs.msg import JointTrajectoryPoint
    from std_msgs.msg import MultiArrayDimension
    if msg_cls is GoalState:
        g = GoalState(request_id='req-7', robot='monopod', min_final_time=1.0, max_final_time=3.5)
        g.terrain.type = g.terrain.SINUSOID
        g.terrain.amplitude = 0.05
        g.terrain.wavelength = 1.0
        g.initial_qpos = [0.0, 1.0, 0.1, -0.3]
        g.initial_qvel = [0.5, 0.0, 0.0, 0.0]
        g.goal_qpos = [1.0, math.nan, math.nan, 0.0]
        g.solver_overrides = [KeyValue(key='nodes', value='11')]
        return g
    if msg_cls is Plan:
        p = Plan(request_id='req-7', status=Plan.STATUS_MAX_ITERATIONS,
                 status_text='max_iterations', valid=False, robot='biped',
                 message='iteration limit')
        p.error_code = ErrorCode(value=ErrorCode.NOT_CONVERGED)
        p.t_nodes = [0.0, 0.5, 1.0]
        p.joint_trajectory.joint_names = ['rootx', 'rootz', 'rooty', 'knee']
        p.joint_trajectory.points = [
            JointTrajectoryPoint(positions=[0.0, 1.0, 0.0, -0.5], velocities=[0.0] * 4,
                                 effort=[0.0, 0.0, 0.0, 12.5])]
        p.contact_force.layout.dim = [MultiArrayDimension(label='t', size=2, stride=4),
                                      MultiArrayDimension(label='contact', size=1, stride=2),
                                      MultiArrayDimension(label='component', size=2, stride=2)]
        p.contact_force.data = [0.0, 10.0, 1.5, 20.0]
        p.contact_mode = [Plan.MODE_STICK, Plan.MODE_SLIP]
        p.impact = [False, True, False]
        p.stats.iterations = 42
        p.verification.max_penetration = 1e-4
        return p
    if msg_cls is TrackingState:
        return TrackingState(request_id='req-7', status=TrackingState.STATUS_DONE, sim_time=1.25,
                             root_position_error=0.01, cumulative_torque_cost=3.0,
                             contact_names=['foot'], contact=[True], done=True)
    return msg_cls(value=ErrorCode.TIMEOUT)


def _same(a, b):
    """Field-by-field equality that treats NaN == NaN (goal_qpos carries NaN as 'free')."""
    for name in a.get_fields_and_field_types():
        x, y = getattr(a, name), getattr(b, name)
        if hasattr(x, 'get_fields_and_field_types'):
            if not _same(x, y):
                return False
        elif isinstance(x, (list, tuple)) or hasattr(x, 'tolist'):
            xs, ys = list(x), list(y)
            if len(xs) != len(ys):
                return False
            for u, w in zip(xs, ys):
                if hasattr(u, 'get_fields_and_field_types'):
                    if not _same(u, w):
                        return False
                elif not (u == w or (isinstance(u, float) and math.isnan(u) and math.isnan(w))):
                    return False
        elif not (x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))):
            return False
    return True


@pytest.mark.parametrize('type_name', ['GoalState', 'Plan', 'TrackingState', 'ErrorCode'])
def test_message_round_trip(ros, type_name):
    import ciscvx_interfaces.msg as msgs
    msg_cls = getattr(msgs, type_name)
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    sent = _filled(msg_cls)
    received = []
    pub_node = ros.node('pub_' + type_name.lower())
    sub_node = ros.node('sub_' + type_name.lower())
    pub = pub_node.create_publisher(msg_cls, 'round_trip', qos)
    pub.publish(sent)  # published before the subscriber exists: transient local delivers it
    sub_node.create_subscription(msg_cls, 'round_trip', received.append, qos)
    assert ros.wait_for(lambda: received), f'{type_name} not received'
    assert _same(sent, received[0])
    assert not _same(sent, msg_cls()), 'the filled message must differ from the default'


def test_service_round_trip(ros):
    from ciscvx_interfaces.srv import GetRobotInfo
    server_node = ros.node('robot_info_server')

    def handle(request, response):
        response.success = request.robot == 'monopod'
        response.joint_names = ['rootx', 'rootz', 'rooty', 'knee']
        response.joint_range_min = [-math.inf, -math.inf, -math.inf, -2.0]
        return response

    server_node.create_service(GetRobotInfo, 'robot_info', handle)
    client = ros.node('robot_info_client').create_client(GetRobotInfo, 'robot_info')
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(GetRobotInfo.Request(robot='monopod'))
    assert ros.wait_for(future.done)
    result = future.result()
    assert result.success and list(result.joint_names)[-1] == 'knee'
    assert math.isinf(result.joint_range_min[0]) and result.joint_range_min[3] == -2.0


class _CountingServer:
    """A PlanTrajectory server that 'iterates' a fixed number of times, honouring cancel."""

    def __init__(self, node, iterations, period):
        from ciscvx_interfaces.action import PlanTrajectory
        self.iterations, self.period = iterations, period
        self.canceled_at = None
        self.server = ActionServer(
            node, PlanTrajectory, 'plan_trajectory', self.execute,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda handle: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup(), result_timeout=600)

    def execute(self, handle):
        from ciscvx_interfaces.action import PlanTrajectory
        from ciscvx_interfaces.msg import ErrorCode
        result = PlanTrajectory.Result()
        start = time.monotonic()
        for i in range(self.iterations):
            if handle.is_cancel_requested:
                self.canceled_at = i
                handle.canceled()
                result.error_code.value = ErrorCode.CANCELED
                result.error_msg = f'canceled after {i} iterations'
                return result
            handle.publish_feedback(PlanTrajectory.Feedback(
                iteration=i + 1, delta=0.85 ** i, j_px=1.0 / (i + 1), j_ep=0.0, cost=10.0 - i,
                elapsed_s=time.monotonic() - start))
            time.sleep(self.period)
        handle.succeed()
        result.error_code.value = ErrorCode.NONE
        result.plan.request_id = handle.request.goal.request_id
        result.planning_time_s = time.monotonic() - start
        return result


def _send(ros, client, goal_msg, feedback):
    from ciscvx_interfaces.action import PlanTrajectory
    assert client.wait_for_server(timeout_sec=5.0)
    future = client.send_goal_async(PlanTrajectory.Goal(goal=goal_msg),
                                    feedback_callback=lambda fb: feedback.append(fb.feedback))
    assert ros.wait_for(future.done)
    handle = future.result()
    assert handle.accepted
    return handle


def test_action_feedback_and_result(ros):
    from ciscvx_interfaces.action import PlanTrajectory
    from ciscvx_interfaces.msg import ErrorCode, GoalState
    _CountingServer(ros.node('fake_planner'), iterations=5, period=0.02)
    client = ActionClient(ros.node('action_client'), PlanTrajectory, 'plan_trajectory')
    feedback = []
    handle = _send(ros, client, GoalState(request_id='abc', robot='monopod'), feedback)
    result_future = handle.get_result_async()
    assert ros.wait_for(result_future.done, timeout=10)
    result = result_future.result().result
    assert result.error_code.value == ErrorCode.NONE
    assert result.plan.request_id == 'abc'
    assert ros.wait_for(lambda: len(feedback) == 5)
    assert [f.iteration for f in feedback] == [1, 2, 3, 4, 5]
    assert feedback[-1].delta == pytest.approx(0.85 ** 4)
    client.destroy()


def test_action_cancel(ros):
    from action_msgs.msg import GoalStatus
    from ciscvx_interfaces.action import PlanTrajectory
    from ciscvx_interfaces.msg import ErrorCode, GoalState
    server = _CountingServer(ros.node('slow_planner'), iterations=1000, period=0.01)
    client = ActionClient(ros.node('cancel_client'), PlanTrajectory, 'plan_trajectory')
    feedback = []
    handle = _send(ros, client, GoalState(robot='monopod'), feedback)
    assert ros.wait_for(lambda: len(feedback) >= 3)
    cancel_future = handle.cancel_goal_async()
    assert ros.wait_for(cancel_future.done)
    result_future = handle.get_result_async()
    assert ros.wait_for(result_future.done, timeout=10)
    wrapped = result_future.result()
    assert wrapped.status == GoalStatus.STATUS_CANCELED
    assert wrapped.result.error_code.value == ErrorCode.CANCELED
    assert server.canceled_at is not None and server.canceled_at < 1000
    client.destroy()
