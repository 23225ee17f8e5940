"""The auxiliary system (12) and the time-dilated augmented system (14), for one interval.

Augmented state ``x̃ = (q, v, y)``, ``(nx̃,) = (2 nq + ny,)``. The auxiliary state ``y`` holds
integrals of normalized integrands divided by the nominal interval length T̄, so that its change
over one interval is O(1):

* per contact i, five integral cross-complementarity states (Sec. III, eqs. 9–11) for the
  pairs (φⁿ, sd), (φⁿ, λ), (γ, ρ):
  ``[φⁿ/F̄, sd/L̄, |λ/V̄|~, γ/V̄, ρ/F̄]`` — λ (eq. 4a) is signed, so its smooth absolute value
  is integrated (the pair needs a nonnegative integrand, Sec. III);
* ``N^g = 2`` path-constraint states ``M^g |g(x, u)|_⌉`` (Huber ramp): non-penetration
  ``Σ_i ramp(-sd_i/L̄)`` and joint limits ``Σ_j ramp(θ_j - θ_j^max) + ramp(θ_j^min - θ_j)``;
  their increase over an interval is bounded by ε (eq. 13);
* with the ``swing_clearance`` setting h > 0, a third path state (:func:`swing_integrand`),
  the minimum swing clearance ``Σ_i ramp(g_i/L̄)``, ``g_i = h tanh((vᵗ_i/v̄)²) − sd_i``: a foot
  moving along the terrain faster than about v̄ (``swing_speed``) must be about h above it, a
  stuck foot may touch it. With h = 0 the state does not exist (``N^g = 2``, the paper's
  problem, same layout);
* one cost state, cumulative squared joint torques ``Σ_j τ_j² / C̄`` (objective 17a).

Friction-cone, γ ≥ 0 and φⁿ ≥ 0 are convex in the first-order-hold coefficients, so they are
kept exactly in the set 𝒰 (17d) rather than as path constraints.
"""
from dataclasses import dataclass

import jax.numpy as jnp

from .. import dynamics as dyn

N_CC = 5            # integral cross-complementarity states per contact
CC_PHI, CC_SD, CC_LAMBDA, CC_GAMMA, CC_RHO = range(N_CC)
N_PATH = 2          # path-constraint states of the paper: penetration, joint limits
PATH_PENETRATION, PATH_JOINT_LIMITS, PATH_SWING = range(3)   # offsets in ``AugmentedLayout.path``


@dataclass(frozen=True, eq=False)
class AugmentedLayout:
    """Index ranges in the augmented state ``x̃ = (q, v, y)``; ``swing``: the swing-clearance
    path state exists (``n_path`` = 3, else 2)."""

    nq: int
    nc: int
    swing: bool = False

    @property
    def n_path(self):
        return N_PATH + int(bool(self.swing))

    @property
    def nx(self):
        return 2 * self.nq

    @property
    def ny(self):
        return N_CC * self.nc + self.n_path + 1

    @property
    def nxt(self):
        return self.nx + self.ny

    @property
    def cc(self):
        """Slice of the cross-complementarity states, ``(nc * 5,)`` contact-major."""
        return slice(self.nx, self.nx + N_CC * self.nc)

    @property
    def path(self):
        """Slice of the path-constraint states, ``(n_path,)`` in ``PATH_*`` order."""
        start = self.nx + N_CC * self.nc
        return slice(start, start + self.n_path)

    @property
    def cost(self):
        return self.nxt - 1


def swing_saturation(vt, speed):
    """σ(vᵗ) = tanh((vᵗ/v̄)²) ∈ [0, 1), ``vt (nc,)`` m/s, ``speed`` v̄ m/s: even and smooth,
    σ(0) = σ'(0) = 0 (a stuck or barely slipping foot needs no clearance), 0.76 at v̄, 0.98 at
    1.5 v̄."""
    return jnp.tanh((vt / speed) ** 2)


def swing_clearance_violation(sd, vt, clearance, speed):
    """g_i = h σ(vᵗ_i) − sd_i (m), ``(nc,)``: positive where foot i is lower than the clearance
    its tangential speed needs (``sd, vt (nc,)``, h = ``clearance`` m, v̄ = ``speed`` m/s)."""
    return clearance * swing_saturation(vt, speed) - sd


def swing_integrand(sc, sd, vt):
    """The swing-clearance path integrand Σ_i ramp(g_i/L̄) (a scalar; eq. 13's M^g |g|_⌉),
    ``sd, vt (nc,)``, h and v̄ from ``sc.swing_clearance``, ``sc.swing_speed``."""
    g = swing_clearance_violation(sd, vt, sc.swing_clearance, sc.swing_speed)
    return jnp.sum(dyn.smooth_ramp(g / sc.length, sc.ramp))


def swing_node_rows(model, terrain, sc, x):
    """The minimum swing clearance at one state, ``(nc,)``: g_i/L̄ ≤ 0 with
    g_i = h σ(vᵗ_i) − sd_i (``x (nx,)`` the physical state). Imposed pointwise at both ends of
    every interval (``problem.py``'s ``swing`` group): the path integral (13) over an interval
    bounds only the integral of the violation, which leaves a foot free to reach the ground at
    a touchdown (the pre-impact state x⁻ of a node) sliding fast; these rows require the
    landing and the lift-off themselves to be slow along the terrain."""
    ck = dyn.contact_kinematics(model, terrain, x[:model.nq], x[model.nq:])
    return swing_clearance_violation(ck.sd, ck.vt, sc.swing_clearance,
                                     sc.swing_speed) / sc.length


def interval_integrands(model, terrain, sc, x, u):
    """Normalized integrands of the auxiliary system Ω(x, u) of eq. (12), ``(ny,)``.

    ``x (nx,)`` state, ``u (nu,)`` control ``(τ, φ, γ)``. Order: the 5 nc cross-complementarity
    integrands, penetration, joint limits, [swing clearance when ``sc.swing``], cost.
    """
    nq = model.nq
    q, v = x[:nq], x[nq:]
    tau, phi, gamma = dyn.split_control(model, u)
    ck = dyn.contact_kinematics(model, terrain, q, v)
    phi_t, phi_n = phi[:, 0], phi[:, 1]
    h_f = sc.smooth * sc.force
    lam = dyn.lambda_c(ck.vt, phi_t, gamma, h_f)                    # eq. (4a), (nc,)
    rho = dyn.rho_c(phi_t, phi_n, model.mu, h_f)                    # eq. (4b), (nc,)
    cc = jnp.stack([phi_n / sc.force,
                    ck.sd / sc.length,
                    dyn.smooth_abs(lam / sc.velocity, sc.smooth_velocity),
                    gamma / sc.velocity,
                    rho / sc.force], axis=-1).reshape(-1)          # (5 nc,)
    pen = jnp.sum(dyn.smooth_ramp(-ck.sd / sc.length, sc.ramp))
    if model.n_joints and bool(model.joint_limited.any()):
        ang = dyn.joint_angles(model, q)
        lo, hi = model.joint_range[:, 0], model.joint_range[:, 1]
        lim = jnp.where(model.joint_limited,
                        dyn.smooth_ramp(ang - hi, sc.ramp) + dyn.smooth_ramp(lo - ang, sc.ramp),
                        0.0)
        lim = jnp.sum(lim)
    else:
        lim = jnp.zeros(())
    cost = jnp.sum(tau ** 2) / sc.cost
    path = [pen, lim] + ([swing_integrand(sc, ck.sd, ck.vt)] if sc.swing else [])
    return jnp.concatenate([cc, jnp.stack(path + [cost])])


def augmented_rhs(model, terrain, sc, xt, u):
    """Physical-time derivative of the augmented state, ``(nx̃,)``: ``(f(x, u), Ω(x, u)/T̄)``.

    The integrator multiplies it by the dilation s = dt/dτ, which gives eq. (14).
    """
    x = xt[:model.nx]
    xdot = dyn.state_derivative(model, terrain, x, u)
    return jnp.concatenate([xdot, interval_integrands(model, terrain, sc, x, u) / sc.t_nominal])
