"""``GetRobotInfo`` of a robot model, in one pure function."""
import math

from ciscvx_interfaces.srv import GetRobotInfo


def robot_info(model):
    """The ``GetRobotInfo.Response`` (success) of ``model`` (``ciscvx_core.robots.RobotModel``).

    ``joint_names`` (nq,) in MuJoCo qpos order with ``joint_range_min``/``max`` (nq,) (±inf for
    the root coordinates and unlimited hinges), ``actuator_names`` (nu,) with ``torque_min``/
    ``max`` (nu,) in N m, ``default_qpos`` (nq,) the standing pose, ``contact_names`` (nc,).
    """
    names = [str(n) for n in model.joint_names]
    lo = [-math.inf] * len(names)
    hi = [math.inf] * len(names)
    for j, hinge in enumerate(model.joint_names_hinge):
        if model.joint_limited[j]:
            k = names.index(hinge)
            lo[k], hi[k] = float(model.joint_range[j][0]), float(model.joint_range[j][1])
    return GetRobotInfo.Response(
        success=True, message='', joint_names=names,
        actuator_names=[str(n) for n in model.actuator_names],
        default_qpos=[float(v) for v in model.default_qpos],
        joint_range_min=lo, joint_range_max=hi,
        torque_min=[float(v) for v in model.tau_min],
        torque_max=[float(v) for v in model.tau_max],
        contact_names=[str(n) for n in model.contact_names])
