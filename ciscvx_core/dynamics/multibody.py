"""Equations of motion in maximal coordinates (paper eqs. 1 and 5).

``M v_dot = W(q, v, tau) + J^c(q)^T R^c(q) phi^c + grad c^j(q)^T phi^j`` (1b), with the joint
reactions ``phi^j`` eliminated at the acceleration level (5b):
``grad c^j v_dot + b(q, v) = 0``, ``b = (v^T grad^2 c_[i] v)_i``. With ``M`` constant,

    S = G M^-1 G^T,   phi^j = -S^-1 (G M^-1 F + b),   v_dot = M^-1 (F + G^T phi^j),

where ``G = grad c^j(q)`` and ``F`` the applied generalized forces. ``S`` is (2 nj, 2 nj).
"""
import functools

import jax
import jax.numpy as jnp
import numpy as np

from . import kinematics
from .contact import contact_frames


def split_control(model, u):
    """``u`` (nu,) -> ``(tau (n_act,), phi (nc, 2) as [phi_t, phi_n], gamma (nc,))``."""
    na, nc = model.n_act, model.n_contacts
    return u[:na], jnp.reshape(u[na:na + 2 * nc], (nc, 2)), u[na + 2 * nc:na + 3 * nc]


def join_control(model, tau, phi, gamma):
    """Inverse of :func:`split_control`."""
    return jnp.concatenate([jnp.reshape(tau, (model.n_act,)),
                            jnp.reshape(phi, (2 * model.n_contacts,)),
                            jnp.reshape(gamma, (model.n_contacts,))])


def joint_torques(model, q, v, tau):
    """Torques (nj,) on the hinge coordinates: actuators plus MuJoCo's passive spring/damper
    ``-k (q_j - springref) - b q_j_dot``."""
    qj = kinematics.joint_angles(model, q)
    wj = kinematics.joint_rates(model, q, v)
    act = jnp.asarray(np.eye(model.n_joints)[model.actuator_joint].T) @ tau
    return (act - jnp.asarray(model.joint_stiffness) * (qj - jnp.asarray(model.joint_springref))
            - jnp.asarray(model.joint_damping) * wj)


def generalized_forces(model, q, v, tau):
    """W(q, v, tau, a_g) of eq. (1b), (nq,): gravity on every link COM and the hinge torques
    (actuator + passive), which act as +tau on the child and -tau on the parent pitch."""
    g = jnp.asarray(model.gravity)
    m = jnp.asarray(model.link_mass)
    grav = jnp.stack([m * g[0], m * g[1], jnp.zeros_like(m)], axis=1).reshape(-1)
    return grav + jnp.asarray(model.joint_E).T @ joint_torques(model, q, v, tau)


def contact_forces_world(model, terrain, q, phi):
    """World-frame contact forces (nc, 2): ``t phi_t + n phi_n``."""
    t, n = contact_frames(terrain, kinematics.contact_points(model, q))
    return t * phi[:, :1] + n * phi[:, 1:2]


def contact_generalized_forces(model, terrain, q, phi):
    """``sum_i J_i^T R_i phi_i`` of eq. (1b), (nq,), for ``phi`` (nc, 2) = [phi_t, phi_n]."""
    return kinematics.contact_jacobian_transpose(model, q,
                                                 contact_forces_world(model, terrain, q, phi))


ACCELERATION_METHODS = ('schur', 'plain')


def constrained_accelerations_plain(model, q, v, F):
    """``v_dot`` (nq,) for applied generalized forces ``F`` (nq,) with the joint constraints
    (5b) enforced: plain dense reference version (AD differentiates through the solve)."""
    Minv = jnp.asarray(model.Minv)
    a0 = Minv @ F
    if model.n_joints == 0:
        return a0
    G = kinematics.joint_constraint_jacobian(model, q)
    b = kinematics.joint_constraint_bias(model, q, v)
    MiGt = Minv @ G.T
    S = G @ MiGt
    lam = -jnp.linalg.solve(S, G @ a0 + b)
    return a0 + MiGt @ lam


def _schur_solve(model, q, v, F):
    """Primal solve: ``(v_dot, lam, K, P)`` with ``K = M^-1 G^T S^-1`` (nq, 2 nj) and the
    constrained inverse inertia ``P = M^-1 - K G M^-1`` (nq, nq), from one Cholesky of S."""
    Minv = jnp.asarray(model.Minv)
    G = kinematics.joint_constraint_jacobian(model, q)
    b = kinematics.joint_constraint_bias(model, q, v)
    MiGt = Minv @ G.T
    cho = jax.scipy.linalg.cho_factor(G @ MiGt)
    K = jax.scipy.linalg.cho_solve(cho, MiGt.T).T
    P = Minv - K @ MiGt.T
    vdot = P @ F - K @ b
    lam = -jax.scipy.linalg.cho_solve(cho, MiGt.T @ F + b)
    return vdot, lam, K, P


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _acc_schur(model, q, v, F):
    return _schur_solve(model, q, v, F)[0]


@_acc_schur.defjvp
def _acc_schur_jvp(model, primals, tangents):
    """Tangent of v_dot from the factors of the primal solve. Differentiating
    ``M v_dot = F + G^T lam`` and ``G v_dot + b = 0`` gives

        dv_dot = P (dF + dG^T lam) - K (dG v_dot + db),

    with ``P``, ``K`` from :func:`_schur_solve`; per tangent direction this is two small
    matrix-vector products plus the sparse products dG^T lam, dG v_dot and db (no solve).
    """
    q, v, F = primals
    dq, dv, dF = tangents
    vdot, lam, K, P = _schur_solve(model, q, v, F)
    # dG v_dot and dG^T lam through the sparse products (no tangent of the dense G)
    dGa = jax.jvp(lambda x: kinematics.joint_constraint_times(model, x, vdot), (q,), (dq,))[1]
    dGtl = jax.jvp(lambda x: kinematics.joint_constraint_transpose(model, x, lam), (q,),
                   (dq,))[1]
    db = jax.jvp(lambda x, y: kinematics.joint_constraint_bias(model, x, y), (q, v),
                 (dq, dv))[1]
    return vdot, P @ (dF + dGtl) - K @ (dGa + db)


def constrained_accelerations(model, q, v, F, *, method='schur'):
    """``v_dot`` (nq,) for applied generalized forces ``F`` (nq,) under the joint constraints,
    eq. (1b) with (5b). ``method='schur'`` (default): Cholesky of the (2 nj, 2 nj) Schur
    complement with a custom JVP that reuses it; ``'plain'``: dense reference version."""
    if method == 'plain' or model.n_joints == 0:
        return constrained_accelerations_plain(model, q, v, F)
    if method != 'schur':
        raise ValueError('acceleration method must be one of %s' % (ACCELERATION_METHODS,))
    return _acc_schur(model, q, v, F)


def joint_reactions(model, q, v, F):
    """Joint reaction forces phi^j (2 nj,) in the world frame for applied forces ``F``."""
    Minv = jnp.asarray(model.Minv)
    G = kinematics.joint_constraint_jacobian(model, q)
    b = kinematics.joint_constraint_bias(model, q, v)
    return -jnp.linalg.solve(G @ Minv @ G.T, G @ (Minv @ F) + b)


def applied_forces(model, terrain, q, v, u):
    """All applied generalized forces (nq,): W + J^T R phi."""
    tau, phi, _ = split_control(model, u)
    return generalized_forces(model, q, v, tau) + contact_generalized_forces(model, terrain, q,
                                                                             phi)


def accelerations(model, terrain, q, v, u, *, method='schur'):
    """Generalized accelerations v_dot (nq,) of eq. (1b) with (5) eliminating phi^j."""
    return constrained_accelerations(model, q, v, applied_forces(model, terrain, q, v, u),
                                     method=method)


def state_derivative(model, terrain, x, u, *, method='schur'):
    """State-space form of eq. (1): ``x_dot = f(x, u)`` with ``x = (q, v)`` (nx,) and
    ``u = (tau, phi, gamma)`` (nu,). ``method``: see :func:`constrained_accelerations`."""
    q, v = x[:model.nq], x[model.nq:]
    return jnp.concatenate([v, accelerations(model, terrain, q, v, u, method=method)])


def make_rhs(model, terrain, *, acceleration='schur'):
    """``rhs(x, u) = state_derivative(model, terrain, x, u)`` for the integrators."""
    def rhs(x, u):
        return state_derivative(model, terrain, x, u, method=acceleration)
    return rhs
