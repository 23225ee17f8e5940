"""The one table from the core's :class:`~ciscvx_core.outcome.Outcome` to the messages'
``Plan.STATUS_*`` and ``ErrorCode`` (its completeness is tested in ``test/test_convert.py``)."""
from ciscvx_core.outcome import Outcome
from ciscvx_interfaces.msg import ErrorCode, Plan

#: ``Outcome`` -> (``Plan.STATUS_*``, ``ErrorCode``), every member. Only CONVERGED is valid
#: (STATUS_CONVERGED, NONE). Task outcomes are STATUS_INVALID_GOAL with the ErrorCode of the same
#: name; INVALID_TASK (a malformed task mapping or file, which has no ErrorCode of its own) gets
#: INVALID_STATE, the closest typed code: UNKNOWN is kept for bugs (INTERNAL_ERROR).
OUTCOME_CODES = {
    # solve
    Outcome.CONVERGED: (Plan.STATUS_CONVERGED, ErrorCode.NONE),
    Outcome.MAX_ITERATIONS: (Plan.STATUS_MAX_ITERATIONS, ErrorCode.NOT_CONVERGED),
    Outcome.SUBPROBLEM_FAILED: (Plan.STATUS_SUBPROBLEM_FAILED, ErrorCode.SUBPROBLEM_FAILED),
    Outcome.TIME_LIMIT: (Plan.STATUS_TIME_LIMIT, ErrorCode.TIMEOUT),
    Outcome.CANCELED: (Plan.STATUS_CANCELED, ErrorCode.CANCELED),
    Outcome.NUMERICAL_ERROR: (Plan.STATUS_NUMERICAL_ERROR, ErrorCode.NUMERICAL_ERROR),
    Outcome.VERIFICATION_FAILED: (Plan.STATUS_VERIFICATION_FAILED,
                                  ErrorCode.VERIFICATION_FAILED),
    # task validation
    Outcome.UNKNOWN_ROBOT: (Plan.STATUS_INVALID_GOAL, ErrorCode.UNKNOWN_ROBOT),
    Outcome.UNKNOWN_TERRAIN: (Plan.STATUS_INVALID_GOAL, ErrorCode.UNKNOWN_TERRAIN),
    Outcome.INVALID_STATE: (Plan.STATUS_INVALID_GOAL, ErrorCode.INVALID_STATE),
    Outcome.GOAL_OUTSIDE_LIMITS: (Plan.STATUS_INVALID_GOAL, ErrorCode.GOAL_OUTSIDE_LIMITS),
    Outcome.INVALID_HORIZON: (Plan.STATUS_INVALID_GOAL, ErrorCode.INVALID_HORIZON),
    Outcome.INVALID_SOLVER_OVERRIDE: (Plan.STATUS_INVALID_GOAL,
                                      ErrorCode.INVALID_SOLVER_OVERRIDE),
    Outcome.INVALID_TASK: (Plan.STATUS_INVALID_GOAL, ErrorCode.INVALID_STATE),
    # scheduling
    Outcome.PREEMPTED: (Plan.STATUS_CANCELED, ErrorCode.PREEMPTED),
    Outcome.BUSY: (Plan.STATUS_INVALID_GOAL, ErrorCode.BUSY),
    Outcome.SHUTDOWN: (Plan.STATUS_CANCELED, ErrorCode.CANCELED),
    Outcome.INTERNAL_ERROR: (Plan.STATUS_NUMERICAL_ERROR, ErrorCode.UNKNOWN),
}

#: ``Plan.STATUS_*`` value -> its text (``Plan.status_text``): the constant's name in lower case
#: (``STATUS_MAX_ITERATIONS`` -> ``'max_iterations'``), so a solve status reads as its Outcome.
PLAN_STATUS_TEXT = {getattr(Plan, n): n[len('STATUS_'):].lower()
                    for n in dir(Plan) if n.startswith('STATUS_')}

#: ``ErrorCode`` value -> its constant's name.
ERROR_NAMES = {getattr(ErrorCode, n): n for n in dir(ErrorCode)
               if n.isupper() and isinstance(getattr(ErrorCode, n), int)}


def codes(outcome):
    """``(Plan.STATUS_*, ErrorCode value)`` of an :class:`Outcome` (or its string value)."""
    return OUTCOME_CODES[Outcome(outcome)]


def status_text(outcome):
    """``Plan.status_text`` of an outcome: the text of its plan status (a solve outcome's own
    value; ``'invalid_goal'`` for a rejected goal, ``'canceled'`` for a preempted one)."""
    return PLAN_STATUS_TEXT[codes(outcome)[0]]


def error_name(code):
    """``'UNKNOWN_ROBOT'`` for ``ErrorCode.UNKNOWN_ROBOT`` (an int, an ErrorCode message, or an
    :class:`Outcome`, named by its ErrorCode)."""
    if isinstance(code, Outcome):
        value = codes(code)[1]
    else:
        value = code.value if isinstance(code, ErrorCode) else int(code)
    return ERROR_NAMES.get(value, f'ERROR_{value}')
