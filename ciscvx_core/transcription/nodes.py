"""Constraints at one grid node and between the auxiliary states of one interval.

* :func:`impact_residual` — the velocity part of G̃ (17e): post-impact velocity from (6a) with the
  joint reaction impulse eliminated (pose and auxiliary-state continuity are linear, see
  ``problem.py``).
* :func:`theta` — Θ^δ (17f): the impact conditions (6b)–(6e) as relaxed complementarities (16),
  plus non-penetration at the node.
* :func:`psi` — the complementarity part of Ψ^{δ,ε} (17c): integral cross-complementarity (11)
  relaxed by (16). The path part of Ψ, ``Δy^g ≤ ε`` (13), is linear and lives in ``problem.py``.

Every argument of a Fischer–Burmeister function is dimensionless (see ``scales.py``).

Both groups are contact-major: contact i owns rows ``i·R … i·R + R − 1`` with R = ``THETA_ROWS``
or ``PSI_ROWS``, in the order of the named row kinds below; :func:`theta_rows` and
:func:`psi_rows` give the rows of one kind for nc contacts.
"""
import jax.numpy as jnp
import numpy as np

from .. import dynamics as dyn
from .augmented import CC_GAMMA, CC_LAMBDA, CC_PHI, CC_RHO, CC_SD, N_CC

# rows of Θ^δ per contact (``theta``), (6b)–(6e)
THETA_SD = 0                # FB^δ(Φⁿ, sd)
THETA_RESTITUTION = 1       # FB^δ(Φⁿ, |vⁿ(v⁺) + ε vⁿ(v⁻)|~)
THETA_SLIP = 2              # FB^δ(Φⁿ, |λ|~)
THETA_CONE = 3              # FB^δ(Γ, ρ)
THETA_NONPENETRATION = 4    # −sd ≤ 0
THETA_ROWS = 5

# rows of Ψ^δ per contact (``psi``): the integral pairs (11), each as (first, second) argument
PSI_SD = 0                  # (∫φⁿ, ∫sd)
PSI_LAMBDA = 1              # (∫φⁿ, ∫|λ|~)
PSI_RHO = 2                 # (∫γ, ∫ρ)
PSI_ROWS = 3
_PAIRS = {PSI_SD: (CC_PHI, CC_SD), PSI_LAMBDA: (CC_PHI, CC_LAMBDA), PSI_RHO: (CC_GAMMA, CC_RHO)}
PSI_PAIRS = tuple(_PAIRS[kind] for kind in range(PSI_ROWS))   # (CC_* first, CC_* second)


def theta_rows(kind, nc):
    """Indices of the ``theta`` rows of one ``kind`` (a ``THETA_*``) for nc contacts, ``(nc,)``
    (contact i's at ``i·THETA_ROWS + kind``)."""
    return kind + THETA_ROWS * np.arange(int(nc))


def psi_rows(kind, nc):
    """Indices of the ``psi`` rows of one ``kind`` (a ``PSI_*``) for nc contacts, ``(nc,)``
    (contact i's at ``i·PSI_ROWS + kind``)."""
    return kind + PSI_ROWS * np.arange(int(nc))


def impact_residual(model, terrain, x_minus, v_plus, Phi):
    """``v⁺ − v⁺(q, v⁻, Φ)`` (eq. 6a), ``(nq,)``; ``x_minus (nx,)``, ``v_plus (nq,)``,
    ``Phi (nc, 2)`` impulses (tangential, normal) in the contact frames."""
    q, v_minus = x_minus[:model.nq], x_minus[model.nq:]
    return v_plus - dyn.impact_map(model, terrain, q, v_minus, Phi)


def theta(model, terrain, sc, x_minus, v_plus, Phi, Gam, delta):
    """Θ^δ ≤ 0 at one node, ``(THETA_ROWS nc,)`` = ``(5 nc,)``, contact-major rows per contact:

    ``THETA_SD``              FB^δ(Φⁿ, sd)                              (6b)
    ``THETA_RESTITUTION``     FB^δ(Φⁿ, |vⁿ(v⁺) + ε vⁿ(v⁻)|~)           (6c) as a complementarity
    ``THETA_SLIP``            FB^δ(Φⁿ, |vᵗ(v⁺) + Γ ∂|Φᵗ|~/∂Φᵗ|~)      (6d) as a complementarity
    ``THETA_CONE``            FB^δ(Γ, |μΦⁿ|~ − |Φᵗ|~)                  (6e)
    ``THETA_NONPENETRATION``  −sd ≤ 0                                   (6b), sd ≥ 0 at the node
    Φⁿ ≥ 0, Γ ≥ 0 and the friction cone on Φ are convex and kept exactly elsewhere.
    """
    nq = model.nq
    q, v_minus = x_minus[:nq], x_minus[nq:]
    pre = dyn.contact_kinematics(model, terrain, q, v_minus)
    post = dyn.contact_kinematics(model, terrain, q, v_plus)
    Pt, Pn = Phi[:, 0], Phi[:, 1]
    h_i = sc.smooth * sc.impulse
    a = Pn / sc.impulse
    sd = pre.sd / sc.length
    restitution = dyn.smooth_abs((post.vn + model.restitution * pre.vn) / sc.velocity,
                                 sc.smooth_velocity)
    lam = dyn.lambda_c(post.vt, Pt, Gam, h_i) / sc.velocity
    rho = dyn.rho_c(Pt, Pn, model.mu, h_i) / sc.impulse
    rows = [None] * THETA_ROWS
    rows[THETA_SD] = dyn.fischer_burmeister(a, sd, delta)
    rows[THETA_RESTITUTION] = dyn.fischer_burmeister(a, restitution, delta)
    rows[THETA_SLIP] = dyn.fischer_burmeister(a, dyn.smooth_abs(lam, sc.smooth_velocity), delta)
    rows[THETA_CONE] = dyn.fischer_burmeister(Gam / sc.velocity, rho, delta)
    rows[THETA_NONPENETRATION] = -sd
    return jnp.stack(rows, axis=-1).reshape(-1)


def psi(nc, y_next_minus, y_plus, delta, scale=1.0, weight_lambda=1.0, lambda_switch=0.0,
        branch=None, eps=0.0):
    """Relaxed integral cross-complementarity Ψ^δ ≤ 0 over one interval, ``(PSI_ROWS nc,)``.

    ``y_next_minus, y_plus (5 nc,)`` are the cross-complementarity states at the end and start of
    the interval; their difference is the interval integral of each integrand (eq. 11), in units
    of T̄. ``scale`` multiplies the differences before the FB functions: ``T̄/S`` turns them into
    interval averages (the integrals in normalized time τ), so the relaxation bounds the product
    of the averages by δ/2 whatever the interval length (Proposition 1 holds for any positive
    weight of the integrals). Rows per contact (``PSI_PAIRS``): ``PSI_SD`` FB^δ(∫φⁿ, ∫sd),
    ``PSI_LAMBDA`` FB^δ(∫φⁿ, ∫|λ|~), ``PSI_RHO`` FB^δ(∫γ, ∫ρ). The nonnegativity of each
    integral, the other half of (16), is a linear constraint (``problem.py``).
    ``weight_lambda`` multiplies the ∫|λ|~ argument (any positive weight keeps
    Proposition 1): the pair's bound becomes ∫φⁿ·∫|λ|~ ≤ δ/(2 w). The smooth abs
    is ≈ λ²/(2h) for |λ| < h, so w > 1 tightens the slip of a loaded foot by √w without
    sharpening the kink that the RK substeps would have to resolve. ``lambda_switch`` δ_w > 0
    makes the weight switch on late in the homotopy, w(δ) = clip(δ_w/δ, 1, weight_lambda), with
    the traced δ (no recompile per δ): the early iterates see w = 1.

    ``branch (3 nc,)`` (traced, same row order; None = all 0) fixes a pair on one side of its
    complementarity, for the mode-fixed refinement (``transcription.modes``): 0 keeps FB^δ,
    1 writes the row ``a − ε ≤ 0`` and 2 the row ``b − ε ≤ 0`` with ``a, b`` the pair's two
    (weighted, averaged) integrals and ``ε = eps`` — the relaxed path-constraint form (13) of
    the side that must vanish. The rows depend on the same variables in every case, so the
    sparsity pattern does not change.
    """
    d = ((y_next_minus - y_plus) * scale).reshape(nc, N_CC)
    d = d.at[:, CC_LAMBDA].multiply(lambda_weight(delta, weight_lambda, lambda_switch))
    a = jnp.stack([d[:, first] for first, _ in PSI_PAIRS], axis=-1).reshape(-1)
    b = jnp.stack([d[:, second] for _, second in PSI_PAIRS], axis=-1).reshape(-1)
    rows = dyn.fischer_burmeister(a, b, delta)
    if branch is None:
        return rows
    return jnp.where(branch == 1, a - eps, jnp.where(branch == 2, b - eps, rows))


def endpoint_pair_count(mode):
    """Pairs per contact and interval end for the ``complementarity_endpoints`` setting ``mode``
    (1: the (φⁿ, |λ|~) pair, 2: all three pairs)."""
    return 3 if int(mode) == 2 else 1


def endpoint_pairs(cc_start, cc_end, delta, weight=1.0, all_pairs=True):
    """Pointwise cross-complementarity (8) at the two ends of one interval, ``(6 nc,)`` (or
    ``(2 nc,)`` with ``all_pairs=False``: the (φⁿ, |λ|~) pair only).

    ``cc_start, cc_end (5 nc,)`` are the cross-complementarity integrands (``augmented.py``) at
    the interval's start (x⁺ of its first node, u₀) and end (x⁻ of its last node, u₁). The
    integral pairs (17c) bound only the products of the interval averages, so a loaded foot may
    still lift or slide right after or right before a node, where the force is largest or
    smallest in the interval; (8) holds at every instant, so in particular at these two.
    Rows per contact, contact-major: FB^δ(φⁿ/F̄, sd/L̄), FB^δ(φⁿ/F̄, w |λ|~), FB^δ(γ/V̄, ρ/F̄)
    at the start, then the same at the end (``w`` is the λ weight of ``psi``).
    """
    rows = []
    for c in (cc_start.reshape(-1, N_CC), cc_end.reshape(-1, N_CC)):
        lam = dyn.fischer_burmeister(c[:, CC_PHI], weight * c[:, CC_LAMBDA], delta)
        if all_pairs:
            rows += [dyn.fischer_burmeister(c[:, CC_PHI], c[:, CC_SD], delta), lam,
                     dyn.fischer_burmeister(c[:, CC_GAMMA], c[:, CC_RHO], delta)]
        else:
            rows.append(lam)
    return jnp.stack(rows, axis=-1).reshape(-1)


def stance_rows(lam, sd, mask, eps_lam, eps_sd):
    """Mode-fixed stance rows at the RK points of one interval, ``(3 P nc,)``.

    ``lam (P, nc)`` is λ (eq. 4a) over V̄ and ``sd (P, nc)`` the signed distance over L̄ at the
    P substep points of the interval; ``mask (nc,)`` is 1 for the contacts the refinement holds
    in contact on this interval (0 leaves the rows inactive: ``−ε ≤ 0``). Rows, blockwise:
    ``m λ − ε_λ ≤ 0``, ``−m λ − ε_λ ≤ 0`` (max dissipation (4a) pointwise, |λ| ≤ ε_λ) and
    ``m sd − ε_sd ≤ 0`` (the foot stays on the ground; sd ≥ 0 is the path constraint). Linear
    in λ and sd, so the linearized set is not degenerate at λ = 0 as the smooth |λ|~ of the
    integral pair is, and it holds at every instant the integrator sees, not on average.
    """
    m = mask[None, :]
    return jnp.concatenate([m * lam - eps_lam, -m * lam - eps_lam, m * sd - eps_sd],
                           axis=0).reshape(-1)


def lambda_weight(delta, weight_lambda=1.0, lambda_switch=0.0):
    """The weight of |λ|~ in its complementarity pairs: constant, or ``clip(δ_w/δ, 1, w)``."""
    if lambda_switch > 0.0:
        return jnp.clip(lambda_switch / delta, 1.0, max(float(weight_lambda), 1.0))
    return weight_lambda


def goal_residual(model, x, goal_q, mask_q, goal_v, mask_v):
    """Goal (17g) in MuJoCo's qpos/qvel, ``(nq_mj + nv_mj,)``; ``x (nx,)``.

    ``mask_q (nq_mj,)``, ``mask_v (nv_mj,)`` are 1 for fixed and 0 for free coordinates (free
    rows are identically zero), so one compiled function serves every goal of a robot.
    """
    qpos, qvel = dyn.to_mujoco(model, x[:model.nq], x[model.nq:])
    return jnp.concatenate([mask_q * (qpos - goal_q), mask_v * (qvel - goal_v)])
