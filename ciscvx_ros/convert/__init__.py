"""Conversions between ciscvx_core values and ciscvx_interfaces messages, in one place.

* :mod:`.outcomes`: the one table ``Outcome`` -> (``Plan.STATUS_*``, ``ErrorCode``)
  (:func:`codes`, :func:`status_text`, :func:`error_name`);
* :mod:`.goals`: ``GoalState`` -> ``Task`` + ``SolverSettings`` (:func:`task_from_goal`) and a
  task file -> ``GoalState`` (:func:`goal_from_task_file`);
* :mod:`.plans`: ``SolveResult`` -> ``Plan`` message (:func:`plan_to_msg`, :func:`empty_plan`)
  and ``Plan`` message -> ``ciscvx_core.plan.Plan`` (:func:`plan_from_msg`);
* :mod:`.robot_info`: ``GetRobotInfo`` of a model (:func:`fill_robot_info`);
* :mod:`.markers`: ``MarkerArray`` of a plan (:func:`plan_markers`) and of the MuJoCo robot
  (:func:`robot_markers`), the root's ``TransformStamped`` (:func:`root_transform`);
* :mod:`.messages`: durations, multiarrays, joint trajectories, :func:`short`, :func:`log_text`.

Nothing here touches a node: every function is pure and unit-tested without a ROS graph.
"""
from .goals import (check_goal_size, goal_from_task_file, overrides_from_msg,  # noqa: F401
                    task_from_goal, terrain_from_msg)
from .messages import (MESSAGE_LIMIT, duration_to_seconds, joint_trajectory,  # noqa: F401
                       multiarray, multiarray_to_numpy, seconds_to_duration, short)
from .outcomes import (ERROR_NAMES, OUTCOME_CODES, PLAN_STATUS_TEXT, codes,  # noqa: F401
                       error_name, status_text)
from .plans import PlanError, empty_plan, plan_from_msg, plan_to_msg  # noqa: F401
from .markers import plan_markers, robot_markers, root_transform  # noqa: F401
from .robot_info import fill_robot_info  # noqa: F401
