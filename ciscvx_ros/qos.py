"""Named QoS profiles of every ciscvx_ros topic and of the planner's action services (one place,
so both ends agree).

``PLAN``: reliable, transient local, keep last 1 — a late subscriber (a tracker started after the
planner solved) still receives the latest plan. ``GOAL``: reliable, volatile, keep last
``BURST_DEPTH``, so a burst of goals from several publishers is not dropped (the planner's
callback only queues a goal). ``STATE``: reliable, volatile, depth 10 for the tracker's joint
states. ``TRACKING``: reliable, volatile, depth 200, so that a replay run as fast as possible
(``real_time_factor`` 0) does not overwrite tracking states, above all the last one (``done``),
before a reliable reader took them.

``SERVICES`` / ``ACTION_SERVICES``: the goal, cancel and result services of
``~/plan_trajectory``, on the server and on :class:`~ciscvx_ros.action_client.SafeActionClient`.
rclpy's default service profile keeps the last 10 requests, so a burst of more goals than that,
sent at once, lost the ones the action server had not taken yet (it takes one request per
executor wake-up); keep last ``BURST_DEPTH`` holds a burst of hundreds. ``ACTION_SERVICES`` is
the keyword arguments of ``rclpy.action.ActionServer`` and ``ActionClient`` that set them.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

BURST_DEPTH = 1000    # requests (goals) held before the planner takes them

PLAN = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)

GOAL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=BURST_DEPTH,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)

STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)

TRACKING = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

SERVICES = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=BURST_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

ACTION_SERVICES = dict(goal_service_qos_profile=SERVICES, cancel_service_qos_profile=SERVICES,
                       result_service_qos_profile=SERVICES)

__all__ = ['ACTION_SERVICES', 'BURST_DEPTH', 'GOAL', 'PLAN', 'SERVICES', 'STATE', 'TRACKING']
