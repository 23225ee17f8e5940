"""Every way a goal can end, as one enum (the core's counterpart of
``ciscvx_interfaces/ErrorCode``).

Failures are values: the SCP loop, the pipeline, task validation and the rclpy-free scheduler all
return an :class:`Outcome`; the ROS layer maps it to ``Plan.STATUS_*`` and ``ErrorCode`` in one
table (``ciscvx_ros.convert``), whose completeness is tested. The string values are stable: they
are ``summary.json``'s ``status`` and the ``Plan.status_text`` of a message.
"""
from enum import Enum


class Outcome(str, Enum):
    """Why a goal ended. ``kind`` groups the members: ``solve`` (an SCP run ended; a plan with the
    best iterate exists), ``task`` (validation rejected the goal; nothing was solved) and
    ``schedule`` (the planner's scheduler ended the goal before or around its solve)."""

    # -- solve (SCP loop, Algorithm 1 and the refinement; then the continuous-time check)
    CONVERGED = 'converged'
    MAX_ITERATIONS = 'max_iterations'
    SUBPROBLEM_FAILED = 'subproblem_failed'
    TIME_LIMIT = 'time_limit'
    CANCELED = 'canceled'
    NUMERICAL_ERROR = 'numerical_error'
    VERIFICATION_FAILED = 'verification_failed'   # converged at the nodes, not between them
    # -- task validation (transcription.task.TaskError.code)
    UNKNOWN_ROBOT = 'unknown_robot'
    UNKNOWN_TERRAIN = 'unknown_terrain'
    INVALID_STATE = 'invalid_state'
    GOAL_OUTSIDE_LIMITS = 'goal_outside_limits'
    INVALID_HORIZON = 'invalid_horizon'
    INVALID_SOLVER_OVERRIDE = 'invalid_solver_override'
    INVALID_TASK = 'invalid_task'                 # a malformed task mapping or file
    # -- scheduling (ciscvx_ros.planner.scheduler)
    PREEMPTED = 'preempted'                       # replaced by a newer goal (policy preempt)
    BUSY = 'busy'                                 # policy reject, or the queue is full
    SHUTDOWN = 'shutdown'                         # the planner is shutting down
    INTERNAL_ERROR = 'internal_error'             # a bug: an exception where none is expected

    def __str__(self):
        return self.value

    @property
    def kind(self):
        """``'solve'``, ``'task'`` or ``'schedule'``."""
        return _KIND[self]

    @property
    def valid(self):
        """Only a converged (and verified) solve is a valid plan."""
        return self is Outcome.CONVERGED


_KIND = {o: ('solve' if i < 7 else 'task' if i < 14 else 'schedule')
         for i, o in enumerate(Outcome)}

#: The outcomes that end an SCP run (``scp.solve``); VERIFICATION_FAILED comes after it.
SCP_OUTCOMES = (Outcome.CONVERGED, Outcome.MAX_ITERATIONS, Outcome.SUBPROBLEM_FAILED,
                Outcome.TIME_LIMIT, Outcome.CANCELED, Outcome.NUMERICAL_ERROR)
