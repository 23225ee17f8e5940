"""Reference scales of a task: variable scaling, row scaling and the normalized aux integrands.

Every quantity that enters a Fischer–Burmeister function or a penalty is made dimensionless with
these scales, so that one δ and one ℓ1 weight mean the same thing for a 7 kg monopod and a
14 kg HalfCheetah.
"""
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Scales:
    length: float      # m, L̄
    velocity: float    # m/s, V̄ = sqrt(g L̄)
    force: float       # N, F̄ = m g
    impulse: float     # N s, Φ̄ = m V̄
    torque: np.ndarray  # (na,) N m, largest |bound| per actuator
    cost: float        # N² m², C̄ = Σ torque²
    t_nominal: float   # s, nominal interval length T̄ = mean horizon / (N - 1)
    smooth: float      # width of the smooth norm/abs of forces and impulses (times F̄, Φ̄)
    smooth_velocity: float  # width of the smooth abs of velocity residuals λ, (6c) (times V̄)
    ramp: float        # dimensionless width of the Huber ramp of the path constraints
    # minimum swing clearance (``augmented.swing_integrand``): ``swing`` is structural (one more
    # path state, part of the kernel key); the clearance h (m) and speed v̄ (m/s) are the values
    # of the problem's ``params`` (traced, ``kernels._bind``), stored here for the host side
    swing: bool = False
    swing_clearance: float = 0.0
    swing_speed: float = 1.0

    @property
    def angular_velocity(self):
        return self.velocity / self.length


def task_scales(model, task, nodes, smooth=1e-2, smooth_velocity=5e-2, ramp=1e-3,
                swing_clearance=0.0, swing_speed=1.0):
    """Scales from the robot's mass, size and gravity and the task's horizon; a
    ``swing_clearance`` > 0 (m) switches the swing-clearance path state on."""
    mass = float(np.sum(model.link_mass))
    g = float(np.linalg.norm(model.gravity)) or 9.81
    # Size: the largest distance from the root COM to a contact point in the default pose
    # (leg length), at least 0.1 m.
    length = max(0.1, float(np.max(np.linalg.norm(model.contact_local_com, axis=-1)))
                 if model.n_contacts else 0.5)
    length = max(length, 0.5 * float(np.sum(np.abs(model.joint_anchor_child), axis=None))
                 / max(model.n_joints, 1))
    velocity = float(np.sqrt(g * length))
    torque = np.maximum(np.abs(model.tau_min), np.abs(model.tau_max)).astype(float)
    torque = np.where(torque > 0, torque, 1.0)
    t_nominal = 0.5 * (task.t_min + task.t_max) / (nodes - 1)
    return Scales(length=length, velocity=velocity, force=mass * g, impulse=mass * velocity,
                  torque=torque, cost=float(np.sum(torque ** 2)), t_nominal=t_nominal,
                  smooth=smooth, smooth_velocity=smooth_velocity, ramp=ramp,
                  swing=float(swing_clearance) > 0.0, swing_clearance=float(swing_clearance),
                  swing_speed=float(swing_speed))
