"""Kinematics in maximal coordinates (paper Sec. II).

``q`` (nq,) = per link ``(x_com, z_com, theta)``, link by link; ``v`` (nq,) the same layout.
A point ``r`` fixed in link ``l`` (body-frame offset from the COM) is at
``p = (x_l, z_l) + R(theta_l) r`` with ``R(th) = [[cos th, sin th], [-sin th, cos th]]``.
Everything is written for one point/joint and vmapped over contacts/joints.
"""
import jax
import jax.numpy as jnp
import numpy as np


def rot(th):
    """Body-to-world rotation on (x, z) for a rotation ``th`` about +y, (2, 2)."""
    c, s = jnp.cos(th), jnp.sin(th)
    return jnp.array([[c, s], [-s, c]])


def drot(th):
    """d R / d th, (2, 2)."""
    c, s = jnp.cos(th), jnp.sin(th)
    return jnp.array([[-s, c], [-c, -s]])


def rot_apply(th, r):
    """``R(th) r`` for r (2,), written elementwise (tiny batched matrix products are slow
    in XLA on CPU under the vmaps of the linearization)."""
    c, s = jnp.cos(th), jnp.sin(th)
    return jnp.stack([c * r[0] + s * r[1], c * r[1] - s * r[0]])


def drot_apply(th, r):
    """``R'(th) r`` for r (2,), elementwise."""
    c, s = jnp.cos(th), jnp.sin(th)
    return jnp.stack([c * r[1] - s * r[0], -c * r[0] - s * r[1]])


def _links(q):
    return jnp.reshape(q, (-1, 3))


def _take(idx, A):
    """Rows ``idx`` (static ints) of A (n, k): ``A[idx]``."""
    return A[np.asarray(idx, dtype=int)]


def _add_at(idx, B, n):
    """Scatter-add of the rows of B (len(idx), k) into an (n, k) zero array at rows ``idx``."""
    return jnp.zeros((n,) + B.shape[1:], B.dtype).at[np.asarray(idx, dtype=int)].add(B)


def _point(pose, r):
    return pose[:2] + rot_apply(pose[2], r)


def _point_vel(pose, vel, r):
    return vel[:2] + drot_apply(pose[2], r) * vel[2]


def _point_jac(nq, link, pose, r):
    """Jacobian (2, nq) of a point fixed in ``link``: ``[I_2, R'(th) r]`` in the link's
    three columns (placed with a one-hot so ``link`` may be traced under vmap)."""
    block = jnp.concatenate([jnp.eye(2), drot_apply(pose[2], r)[:, None]], axis=1)   # (2, 3)
    onehot = jax.nn.one_hot(link, nq // 3, dtype=block.dtype)                       # (nl,)
    return jnp.reshape(block[:, None, :] * onehot[None, :, None], (2, nq))


def contact_points(model, q):
    """World positions (nc, 2) of the contact points p_i^c(q)."""
    Q = _links(q)
    return jax.vmap(_point)(_take(model.contact_link, Q), jnp.asarray(model.contact_local_com))


def contact_jacobians(model, q):
    """Contact Jacobians J_i^c(q) = d p_i^c / d q, (nc, 2, nq)."""
    Q = _links(q)
    f = jax.vmap(lambda lk, pose, r: _point_jac(model.nq, lk, pose, r))
    return f(jnp.asarray(model.contact_link), _take(model.contact_link, Q),
             jnp.asarray(model.contact_local_com))


def contact_velocities(model, q, v):
    """World velocities (nc, 2) of the contact points, J_i^c(q) v."""
    Q, V = _links(q), _links(v)
    lk = model.contact_link
    return jax.vmap(_point_vel)(_take(lk, Q), _take(lk, V), jnp.asarray(model.contact_local_com))


def joint_constraints(model, q):
    """Revolute joint constraints c^j(q) (2 nj,): parent anchor minus child anchor (world),
    stacked joint by joint as [c_0x, c_0z, c_1x, ...]."""
    Q = _links(q)
    c = (jax.vmap(_point)(_take(model.joint_parent, Q), jnp.asarray(model.joint_anchor_parent))
         - jax.vmap(_point)(_take(model.joint_child, Q), jnp.asarray(model.joint_anchor_child)))
    return jnp.reshape(c, (-1,))


def joint_constraint_jacobian(model, q):
    """grad c^j(q), (2 nj, nq)."""
    Q = _links(q)
    f = jax.vmap(lambda lk, pose, r: _point_jac(model.nq, lk, pose, r))
    G = (f(jnp.asarray(model.joint_parent), _take(model.joint_parent, Q),
           jnp.asarray(model.joint_anchor_parent))
         - f(jnp.asarray(model.joint_child), _take(model.joint_child, Q),
             jnp.asarray(model.joint_anchor_child)))
    return jnp.reshape(G, (-1, model.nq))


def joint_constraint_bias(model, q, v):
    """The velocity-product term of eq. (5b), (v^T grad^2 c_[i](q) v)_i, (2 nj,).

    For a point fixed in a link, d^2 (R(th) r)/dt^2 = R'(th) r th_ddot - R(th) r th_dot^2, so the
    term is ``-R(th_p) a_p w_p^2 + R(th_c) a_c w_c^2`` per joint.
    """
    Q, V = _links(q), _links(v)

    def one(pose, w, r):
        return rot_apply(pose[2], r) * w * w

    bp = jax.vmap(one)(_take(model.joint_parent, Q), _take(model.joint_parent, V)[:, 2],
                       jnp.asarray(model.joint_anchor_parent))
    bc = jax.vmap(one)(_take(model.joint_child, Q), _take(model.joint_child, V)[:, 2],
                       jnp.asarray(model.joint_anchor_child))
    return jnp.reshape(bc - bp, (-1,))


def joint_angles(model, q):
    """Hinge angles in MuJoCo's convention, (nj,): s_j (th_child - th_parent - th0_j)."""
    Q = _links(q)
    th = Q[:, 2]
    return jnp.asarray(model.joint_sign) * (th[model.joint_child] - th[model.joint_parent]
                                            - jnp.asarray(model.joint_theta0))


def joint_rates(model, q, v):
    """Hinge angle rates (nj,) = E v."""
    del q
    return jnp.asarray(model.joint_E) @ v


def _scatter_point_forces(model, q, links, r, f):
    """Generalized force (nq,) of world forces ``f`` (k, 2) at body points ``r`` (k, 2) of
    ``links`` (k,): ``sum_i J_i^T f_i`` without forming the Jacobians (sparse scatter)."""
    Q = _links(q)
    links = np.asarray(links)

    def moment(pose, ri, fi):
        return jnp.sum(drot_apply(pose[2], ri) * fi)
    moment = jax.vmap(moment)(_take(links, Q), r, f)
    gen = jnp.concatenate([f, moment[:, None]], axis=1)                 # (k, 3)
    return _add_at(links, gen, model.n_links).reshape(-1)


def contact_jacobian_transpose(model, q, f):
    """``sum_i J_i^c(q)^T f_i`` (nq,) for world-frame contact forces ``f`` (nc, 2)."""
    return _scatter_point_forces(model, q, model.contact_link,
                                 jnp.asarray(model.contact_local_com), f)


def joint_constraint_times(model, q, w):
    """``grad c^j(q) w`` (2 nj,) without forming the Jacobian (relative anchor velocity)."""
    Q, W = _links(q), _links(w)
    vp = jax.vmap(_point_vel)(_take(model.joint_parent, Q), _take(model.joint_parent, W),
                              jnp.asarray(model.joint_anchor_parent))
    vc = jax.vmap(_point_vel)(_take(model.joint_child, Q), _take(model.joint_child, W),
                              jnp.asarray(model.joint_anchor_child))
    return jnp.reshape(vp - vc, (-1,))


def joint_constraint_transpose(model, q, lam):
    """``grad c^j(q)^T lam`` (nq,) for joint reactions ``lam`` (2 nj,) (sparse scatter)."""
    f = jnp.reshape(lam, (-1, 2))
    return (_scatter_point_forces(model, q, model.joint_parent,
                                  jnp.asarray(model.joint_anchor_parent), f)
            - _scatter_point_forces(model, q, model.joint_child,
                                    jnp.asarray(model.joint_anchor_child), f))
