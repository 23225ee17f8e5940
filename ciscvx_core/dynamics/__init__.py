"""Maximal-coordinate multibody dynamics with contact and impact (paper Sec. II), in JAX."""
from .contact import ContactKinematics, contact_frames, contact_kinematics, lambda_c, rho_c
from .impact import ImpactVelocities, impact_map, impact_velocities
from .integrator import (interval_sensitivities, rk4_foh, rk4_foh_trajectory, rk_foh,
                         rk_foh_trajectory, trajectory_sensitivities)
from .kinematics import (contact_jacobian_transpose, contact_jacobians, contact_points,
                         contact_velocities, joint_angles, joint_constraint_bias,
                         joint_constraint_jacobian, joint_constraint_times,
                         joint_constraint_transpose, joint_constraints, joint_rates)
from .mujoco_map import from_mujoco, q_to_qpos, qacc_to_mujoco, qpos_to_q, to_mujoco
from .multibody import (ACCELERATION_METHODS, accelerations, applied_forces,
                        constrained_accelerations, constrained_accelerations_plain,
                        contact_forces_world, contact_generalized_forces, generalized_forces,
                        join_control, joint_reactions, joint_torques, make_rhs, split_control,
                        state_derivative)
from .smooth import fischer_burmeister, smooth_abs, smooth_norm, smooth_ramp
from .terrain import (Terrain, contact_frame, height, signed_distance, terrain_from_dict,
                      terrain_to_dict)

__all__ = [
    'ACCELERATION_METHODS', 'ContactKinematics', 'ImpactVelocities', 'Terrain', 'accelerations',
    'applied_forces', 'constrained_accelerations', 'constrained_accelerations_plain',
    'contact_forces_world', 'contact_frame', 'contact_frames', 'contact_generalized_forces',
    'contact_jacobian_transpose', 'contact_jacobians', 'contact_kinematics', 'contact_points',
    'contact_velocities', 'fischer_burmeister', 'from_mujoco', 'generalized_forces', 'height',
    'impact_map', 'impact_velocities', 'interval_sensitivities', 'join_control', 'joint_angles',
    'joint_constraint_bias', 'joint_constraint_jacobian', 'joint_constraint_times',
    'joint_constraint_transpose', 'joint_constraints', 'joint_rates', 'joint_reactions',
    'joint_torques', 'lambda_c', 'make_rhs', 'q_to_qpos', 'qacc_to_mujoco', 'qpos_to_q', 'rho_c',
    'rk4_foh', 'rk4_foh_trajectory', 'rk_foh', 'rk_foh_trajectory',
    'signed_distance', 'smooth_abs', 'smooth_norm', 'smooth_ramp',
    'split_control', 'state_derivative', 'terrain_from_dict', 'terrain_to_dict', 'to_mujoco',
    'trajectory_sensitivities',
]
