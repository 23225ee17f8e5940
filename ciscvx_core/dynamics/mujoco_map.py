"""Maps between maximal coordinates (q, v) and MuJoCo's generalized coordinates (qpos, qvel).

qpos -> q is the forward kinematics of the tree (root frame origin ``body_pos + (rootx,
rootz)``, pitch ``rooty``; child pitch ``th_p + th0 + s q_j``; child COM = joint anchor minus
``R(th_c) a_c``). q -> qpos inverts it (hinge angles from relative pitches), which is exact on the
constraint manifold c^j(q) = 0. Velocities and accelerations follow by forward-mode AD.
"""
import jax
import jax.numpy as jnp

from .kinematics import joint_angles, rot_apply


def qpos_to_q(model, qpos):
    """Maximal coordinates q (nq,) of the MuJoCo pose qpos (nq_mj,)."""
    rx, rz, ry = (int(a) for a in model.root_qposadr)
    ipos = jnp.asarray(model.link_ipos)
    th = [None] * model.n_links
    com = [None] * model.n_links
    th[0] = qpos[ry]
    origin = jnp.asarray(model.root_body_pos) + jnp.stack([qpos[rx], qpos[rz]])
    com[0] = origin + rot_apply(th[0], ipos[0])
    for k in range(model.n_joints):
        p, c = int(model.joint_parent[k]), int(model.joint_child[k])
        th[c] = th[p] + model.joint_theta0[k] + model.joint_sign[k] * qpos[
            int(model.joint_qposadr[k])]
        anchor = com[p] + rot_apply(th[p], jnp.asarray(model.joint_anchor_parent[k]))
        com[c] = anchor - rot_apply(th[c], jnp.asarray(model.joint_anchor_child[k]))
    return jnp.concatenate([jnp.stack([com[i][0], com[i][1], th[i]])
                            for i in range(model.n_links)])


def q_to_qpos(model, q):
    """MuJoCo qpos (nq_mj,) of the maximal-coordinate pose q (nq,)."""
    rx, rz, ry = (int(a) for a in model.root_qposadr)
    th0 = q[2]
    origin = q[:2] - rot_apply(th0, jnp.asarray(model.link_ipos[0]))
    root = origin - jnp.asarray(model.root_body_pos)
    qpos = jnp.zeros(model.nq_mj, dtype=q.dtype)
    qpos = qpos.at[rx].set(root[0]).at[rz].set(root[1]).at[ry].set(th0)
    if model.n_joints:
        qpos = qpos.at[model.joint_qposadr].set(joint_angles(model, q))
    return qpos


def from_mujoco(model, qpos, qvel):
    """``(q (nq,), v (nq,))`` from MuJoCo's ``qpos (nq_mj,)``, ``qvel (nv_mj,)``."""
    qpos = jnp.asarray(qpos, dtype=float)
    qvel = jnp.asarray(qvel, dtype=float)
    return jax.jvp(lambda p: qpos_to_q(model, p), (qpos,), (qvel,))


def to_mujoco(model, q, v):
    """``(qpos (nq_mj,), qvel (nv_mj,))`` from maximal coordinates ``(q, v)``."""
    q = jnp.asarray(q, dtype=float)
    v = jnp.asarray(v, dtype=float)
    return jax.jvp(lambda x: q_to_qpos(model, x), (q,), (v,))


def qacc_to_mujoco(model, q, v, vdot):
    """MuJoCo qacc (nv_mj,) of the maximal-coordinate acceleration: d^2 qpos / dt^2 =
    D(q_to_qpos)(q) vdot + D^2(q_to_qpos)(q)[v, v]."""
    def qvel(x, xd):
        return jax.jvp(lambda y: q_to_qpos(model, y), (x,), (xd,))[1]
    return jax.jvp(qvel, (q, v), (v, vdot))[1]
