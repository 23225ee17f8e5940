"""Per-contact quantities: signed distance, contact frame, contact-frame velocities, and the
friction terms lambda (eq. 4a) and rho (eq. 4b).

In the planar case the tangential force ``phi_t`` is a scalar per contact, so the smooth norm
``|phi_t|~`` is the smooth absolute value; ``lambda_c`` and ``rho_c`` act elementwise and
broadcast over contacts.
"""
from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import kinematics, terrain as terrain_mod
from .smooth import smooth_abs


class ContactKinematics(NamedTuple):
    p: jnp.ndarray    # (nc, 2) contact points (world)
    sd: jnp.ndarray   # (nc,) signed distance, eq. (18)
    t: jnp.ndarray    # (nc, 2) unit tangent
    n: jnp.ndarray    # (nc, 2) unit normal
    vt: jnp.ndarray   # (nc,) tangential velocity t^T J v
    vn: jnp.ndarray   # (nc,) normal velocity n^T J v


def contact_frames(terrain, p):
    """Contact frames at points p (nc, 2): ``(t (nc, 2), n (nc, 2))``."""
    return jax.vmap(lambda pi: terrain_mod.contact_frame(terrain, pi))(p)


def contact_kinematics(model, terrain, q, v):
    """Signed distances, frames and contact-frame velocities of all contacts."""
    p = kinematics.contact_points(model, q)
    pv = kinematics.contact_velocities(model, q, v)
    sd = jax.vmap(lambda pi: terrain_mod.signed_distance(terrain, pi))(p)
    t, n = contact_frames(terrain, p)
    return ContactKinematics(p=p, sd=sd, t=t, n=n, vt=jnp.sum(t * pv, axis=-1),
                             vn=jnp.sum(n * pv, axis=-1))


def lambda_c(vt, phi_t, gamma, h):
    """Stationarity residual of maximum dissipation (eq. 4a without the phi_n factor):
    ``vt + gamma d|phi_t|~/d phi_t`` with ``d|x|~/dx = x / sqrt(x^2 + h^2)``."""
    return vt + gamma * phi_t / jnp.sqrt(phi_t * phi_t + h * h)


def rho_c(phi_t, phi_n, mu, h):
    """Smoothed friction-cone margin (eq. 4b): ``|mu phi_n|~ - |phi_t|~`` (>= 0 inside)."""
    return smooth_abs(mu * phi_n, h) - smooth_abs(phi_t, h)
