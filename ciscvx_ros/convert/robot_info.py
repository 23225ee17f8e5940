"""``GetRobotInfo`` response of a ``RobotModel``: what a client needs to compose a GoalState."""
import math


def fill_robot_info(response, model):
    """Fill ``response`` (``GetRobotInfo.Response``) from ``model`` (a ``RobotModel``) and
    return it: joint and actuator names, the standing pose, joint ranges in qpos order (±inf
    where a joint is unlimited), torque bounds per actuator (N m) and contact names."""
    names = list(model.joint_names)
    lo = [-math.inf] * len(names)
    hi = [math.inf] * len(names)
    for j, hinge in enumerate(model.joint_names_hinge):
        if model.joint_limited[j]:
            k = names.index(hinge)
            lo[k], hi[k] = float(model.joint_range[j][0]), float(model.joint_range[j][1])
    response.success = True
    response.message = ''
    response.joint_names = names
    response.actuator_names = list(model.actuator_names)
    response.default_qpos = [float(v) for v in model.default_qpos]
    response.joint_range_min, response.joint_range_max = lo, hi
    response.torque_min = [float(v) for v in model.tau_min]
    response.torque_max = [float(v) for v in model.tau_max]
    response.contact_names = list(model.contact_names)
    return response
