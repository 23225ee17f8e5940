"""Conversions between ciscvx_core values and ciscvx_interfaces messages, in one place.

* :mod:`.outcomes`: the one table ``Outcome`` -> (``Plan.STATUS_*``, ``ErrorCode``)
  (:func:`codes`, :func:`status_text`, :func:`error_name`);
* :mod:`.goals`: ``GoalState`` -> ``Task`` + ``SolverSettings`` (:func:`task_from_goal`) and a
  task file -> ``GoalState`` (:func:`goal_from_task_file`);
* :mod:`.plans`: ``SolveResult`` -> ``Plan`` message (:func:`plan_to_msg`, :func:`empty_plan`)
  and ``Plan`` message -> ``ciscvx_core.plan.Plan`` (:func:`plan_from_msg`);
* :mod:`.robot_info`: ``GetRobotInfo`` of a model (:func:`fill_robot_info`);
* :mod:`.messages`: durations, multiarrays, joint trajectories, :func:`short`.

Nothing here touches a node: every function is pure and unit-tested without a ROS graph.
The names under "deprecated" below keep the nodes of before this package working; they go once
the nodes call the functions above.
"""
from ciscvx_core.outcome import Outcome
from ciscvx_core.transcription.trajectory import joint_efforts  # noqa: F401
from ciscvx_interfaces.msg import ErrorCode, Plan

from .goals import (goal_from_task_file, overrides_from_msg, task_from_goal,  # noqa: F401
                    terrain_from_msg)
from .messages import (MESSAGE_LIMIT, duration_to_seconds, joint_trajectory,  # noqa: F401
                       multiarray, multiarray_to_numpy, seconds_to_duration, short)
from .outcomes import (ERROR_NAMES, OUTCOME_CODES, PLAN_STATUS_TEXT, codes,  # noqa: F401
                       error_name, status_text)
from .plans import PlanError, plan_from_msg, plan_to_msg  # noqa: F401
from .plans import empty_plan as _empty_plan
from .robot_info import fill_robot_info  # noqa: F401


# ------------------------------------------------------------------------------------------------
# deprecated: the API of ciscvx_ros/convert.py before the package (planner.py, tracker.py and
# demo.py call it until they are moved onto the functions above)
# ------------------------------------------------------------------------------------------------
def empty_plan(request_id, *args, **kwargs):
    """``empty_plan(request_id, outcome, message, robot='', stamp=None)`` (:mod:`.plans`); the
    deprecated form ``empty_plan(request_id, plan_status, code, message, robot='', stamp=None)``
    is still accepted."""
    if args and isinstance(args[0], Outcome) or 'outcome' in kwargs:
        return _empty_plan(request_id, *args, **kwargs)
    return _legacy_empty_plan(request_id, *args, **kwargs)


def _legacy_empty_plan(request_id, plan_status, code, message, robot='', stamp=None):
    plan = Plan(request_id=request_id, status=plan_status,
                status_text=PLAN_STATUS_TEXT.get(plan_status, ''), valid=False,
                message=message, robot=robot)
    plan.error_code = ErrorCode(value=code)
    if stamp is not None:
        plan.header.stamp = stamp
    return plan


class OverrideError(ValueError):
    """Deprecated: a malformed ``solver_overrides`` list (``task_from_goal`` raises
    ``TaskError(INVALID_SOLVER_OVERRIDE)`` instead)."""


def outcome(status, preempted=False):
    """Deprecated (use :func:`codes`): (``Plan.STATUS_*``, ``ErrorCode``) of a solve status;
    unknown statuses (NUMERICAL_ERROR, UNKNOWN)."""
    try:
        value = Outcome(str(status))
    except ValueError:
        return Plan.STATUS_NUMERICAL_ERROR, ErrorCode.UNKNOWN
    if preempted and value is Outcome.CANCELED:
        value = Outcome.PREEMPTED
    return codes(value)


def task_error_code(code):
    """Deprecated (use :func:`codes`): ``ErrorCode`` of a ``TaskError.code``."""
    try:
        return codes(code)[1]
    except ValueError:
        return ErrorCode.UNKNOWN


def goal_to_task_dict(goal):
    """Deprecated (use :func:`task_from_goal`): the task mapping of ``io.tasks.task_from_dict``
    of a ``GoalState``; overrides stay strings. Raises :class:`OverrideError`."""
    from ciscvx_core.transcription.task import TaskError
    try:
        overrides = overrides_from_msg(goal.solver_overrides)
    except TaskError as exc:
        raise OverrideError(exc.message) from None
    kind = (goal.terrain.type or 'flat').strip().lower()
    terrain = {'kind': 'flat'} if kind == 'flat' else {
        'kind': kind, 'amplitude': float(goal.terrain.amplitude),
        'wavelength': float(goal.terrain.wavelength)}

    def floats_or_none(values):
        values = [float(v) for v in values]
        return values if values else None
    return {
        'robot': goal.robot.strip(), 'terrain': terrain,
        'initial': {'qpos': [float(v) for v in goal.initial_qpos],
                    'qvel': floats_or_none(goal.initial_qvel)},
        'goal': {'qpos': floats_or_none(goal.goal_qpos), 'qvel': floats_or_none(goal.goal_qvel)},
        'horizon': {'min': float(goal.min_final_time), 'max': float(goal.max_final_time)},
        'solver': overrides,
    }


def goal_from_task_dict(d, request_id=''):
    """Deprecated name of :func:`goal_from_task_file` (a mapping)."""
    if not isinstance(d, dict):
        raise ValueError('a task must be a mapping')
    return goal_from_task_file(d, request_id)


def result_to_plan(result, request_id, *, stamp=None, frame_id='', preempted=False,
                   arrays=None):
    """Deprecated (use :func:`plan_to_msg`; ``arrays`` is ignored)."""
    return plan_to_msg(result, request_id, stamp=stamp, frame_id=frame_id, preempted=preempted)


def plan_to_arrays(plan):
    """Deprecated (use :func:`plan_from_msg`): the arrays the replay of before read."""
    from ciscvx_core.dynamics.terrain import terrain_to_dict
    p = plan_from_msg(plan)
    return dict(joint_names=list(p.joint_names), t=p.t, qpos=p.qpos, qvel=p.qvel,
                effort=p.effort, ctrl=p.ctrl, actuator_names=list(p.actuator_names),
                contact_names=list(p.contact_names), robot=p.robot, mjcf_path=p.mjcf_path,
                terrain=None if p.terrain is None else terrain_to_dict(p.terrain))
