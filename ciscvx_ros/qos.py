"""Named QoS profiles of every ciscvx_ros topic (one place, so publishers and subscribers agree).

``PLAN``: reliable, transient local, keep last 1 — a late subscriber (a tracker started after the
planner solved) still receives the latest plan. ``GOAL``: reliable, volatile, a small queue so a
burst of goals from several publishers is not dropped. ``STATE``: reliable, volatile, depth 10 for
the tracker's joint states. ``TRACKING``: reliable, volatile, depth 200, so that a replay run
as fast as possible (``real_time_factor`` 0) does not overwrite tracking states, above all the
last one (``done``), before a reliable reader took them.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

PLAN = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)

GOAL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=16,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)

STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)

TRACKING = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

__all__ = ['PLAN', 'GOAL', 'STATE', 'TRACKING']
