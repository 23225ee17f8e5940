"""Impulsive impact map (paper eq. 6a) with the joint reaction impulse eliminated.

``M (v+ - v-) = J^T R Phi + G^T Phi^j`` and ``G v+ = 0`` (G = grad c^j(q)) give

    Phi^j = -(G M^-1 G^T)^-1 G (v- + M^-1 J^T R Phi),   v+ = v- + M^-1 (J^T R Phi + G^T Phi^j).

The complementarity conditions (6b)-(6e) belong to the transcription; it gets the contact
velocities before and after the impact from :func:`impact_velocities`.
"""
from typing import NamedTuple

import jax.numpy as jnp

from . import kinematics
from .contact import contact_kinematics
from .multibody import contact_generalized_forces


class ImpactVelocities(NamedTuple):
    vn_minus: jnp.ndarray  # (nc,)
    vt_minus: jnp.ndarray  # (nc,)
    vn_plus: jnp.ndarray   # (nc,)
    vt_plus: jnp.ndarray   # (nc,)


def impact_map(model, terrain, q, v_minus, Phi):
    """Post-impact velocity v+ (nq,) for contact impulses ``Phi`` (nc, 2) = [Phi_t, Phi_n]."""
    Minv = jnp.asarray(model.Minv)
    vfree = v_minus + Minv @ contact_generalized_forces(model, terrain, q, Phi)
    if model.n_joints == 0:
        return vfree
    G = kinematics.joint_constraint_jacobian(model, q)
    MiGt = Minv @ G.T
    Pj = -jnp.linalg.solve(G @ MiGt, G @ vfree)
    return vfree + MiGt @ Pj


def impact_velocities(model, terrain, q, v_minus, v_plus):
    """Normal and tangential contact velocities before and after an impact at pose q."""
    km = contact_kinematics(model, terrain, q, v_minus)
    kp = contact_kinematics(model, terrain, q, v_plus)
    return ImpactVelocities(vn_minus=km.vn, vt_minus=km.vt, vn_plus=kp.vn, vt_plus=kp.vt)
