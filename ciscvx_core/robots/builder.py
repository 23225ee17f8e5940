"""Build a :class:`RobotModel` (static data for the maximal-coordinate dynamics) from an MJCF file.

The planar robot is a kinematic tree of MuJoCo bodies. The root body carries three joints that
move it in the x-z plane (``rootx``/``rootz`` slides along world x/z, ``rooty`` hinge about +y);
every other body with mass (a *link*) hangs on its parent through exactly one hinge about the
body y axis. Each link gets maximal coordinates ``(x_com, z_com, theta)``, where theta is the
absolute pitch (MuJoCo's rotation about +y). With these coordinates the mass matrix is constant
(paper Sec. II): ``diag(m, m, I_yy)`` per link plus the rotor inertia (armature) ``a_j`` of
hinge ``j`` on its relative joint angle, ``a_j e_j e_j^T``.

Conventions shared by the dynamics package:

* ``R(th) = [[cos th, sin th], [-sin th, cos th]]`` maps body (x, z) to world (x, z).
* Joint angle of hinge ``j``: ``s_j (theta_child - theta_parent - theta0_j)`` with
  ``theta0_j`` the pitch of the child's ``body_quat`` and ``s_j = +-1`` the sign of the hinge
  axis along body y.
* The root body frame origin is ``COM - R(theta) ipos``.

Only the x and z components of body-frame offsets enter the planar dynamics; the y offsets
(e.g. the biped's legs at y = +-0.1) do not.
"""
import os
from dataclasses import dataclass

import mujoco
import numpy as np

ROBOT_NAMES = ('monopod', 'biped', 'half_cheetah')

_HERE = os.path.dirname(os.path.abspath(__file__))

# Per-robot defaults. HalfCheetah's MJCF has no foot sites: its contact points are the tips of
# the foot capsules ``bfoot`` and ``ffoot`` (see :func:`capsule_tip`).
# bfoot: geom pos (0.03, 0, -0.097), axisangle y -0.27, half-length 0.094, radius 0.046 ->
#   far end-sphere centre (0.05507, 0, -0.18763), tip (centre + radius along the axis)
#   (0.06734, 0, -0.23196) in the bfoot body frame;
# ffoot: geom pos (0.045, 0, -0.07), axisangle y -0.6, half-length 0.07, radius 0.046 ->
#   far end-sphere centre (0.08453, 0, -0.12777), tip (0.11051, 0, -0.16573) in the ffoot frame.
ROBOT_CONFIG = {
    'monopod': {},
    'biped': {},
    'half_cheetah': {'contact_geoms': ('bfoot', 'ffoot')},
}


def mjcf_path(name):
    """Absolute path of the MJCF of a known robot (``ROBOT_NAMES``)."""
    if name == 'half_cheetah':
        import gymnasium
        return os.path.join(os.path.dirname(gymnasium.__file__),
                            'envs', 'mujoco', 'assets', 'half_cheetah.xml')
    if name in ('monopod', 'biped'):
        return os.path.join(_HERE, name + '.xml')
    raise ValueError('unknown robot %r; known robots: %s' % (name, ', '.join(ROBOT_NAMES)))


@dataclass(frozen=True, eq=False)
class RobotModel:
    """Static description of a planar robot in maximal coordinates (hashes by identity).

    Shapes: ``nl = n_links``, ``nj = n_joints`` (non-root hinges), ``na = n_act``,
    ``nc = n_contacts``, ``nq = 3 nl``. Link-frame 2-vectors are (x, z) in the body frame.
    """
    name: str
    mjcf_path: str
    n_links: int
    nq: int
    nx: int
    n_act: int
    n_contacts: int
    nu: int
    n_joints: int
    link_names: tuple
    link_body_ids: np.ndarray      # (nl,) MuJoCo body ids
    link_parent: np.ndarray        # (nl,) parent link index, -1 for the root
    link_mass: np.ndarray          # (nl,)
    link_inertia: np.ndarray       # (nl,) I_yy about the COM
    link_ipos: np.ndarray          # (nl, 2) COM in the body frame
    root_body_pos: np.ndarray      # (2,) root body_pos (x, z): frame origin at zero root qpos
    root_qposadr: np.ndarray       # (3,) qpos addresses of rootx, rootz, rooty
    root_dofadr: np.ndarray        # (3,)
    joint_names_hinge: tuple       # (nj,) names of the non-root hinges
    joint_parent: np.ndarray       # (nj,) parent link index
    joint_child: np.ndarray        # (nj,) child link index
    joint_anchor_parent: np.ndarray  # (nj, 2) anchor relative to the parent COM, parent frame
    joint_anchor_child: np.ndarray   # (nj, 2) anchor relative to the child COM, child frame
    joint_theta0: np.ndarray       # (nj,) child pitch relative to the parent at zero angle
    joint_sign: np.ndarray         # (nj,) +1 for axis +y, -1 for axis -y
    joint_stiffness: np.ndarray    # (nj,)
    joint_springref: np.ndarray    # (nj,)
    joint_damping: np.ndarray      # (nj,)
    joint_armature: np.ndarray     # (nj,)
    joint_range: np.ndarray        # (nj, 2) in MuJoCo (generalized) coordinates
    joint_limited: np.ndarray      # (nj,) bool
    joint_qposadr: np.ndarray      # (nj,)
    joint_dofadr: np.ndarray       # (nj,)
    joint_E: np.ndarray            # (nj, nq) joint angle rate = E v
    actuator_names: tuple          # (na,) MuJoCo order
    actuator_joint: np.ndarray     # (na,) hinge index driven by each actuator
    actuator_gear: np.ndarray      # (na,)
    ctrlrange: np.ndarray          # (na, 2)
    tau_min: np.ndarray            # (na,) N m
    tau_max: np.ndarray            # (na,) N m
    contact_names: tuple           # (nc,)
    contact_link: np.ndarray       # (nc,) link index
    contact_local: np.ndarray      # (nc, 3) point in the body frame (as given)
    contact_local_com: np.ndarray  # (nc, 2) point relative to the link COM, body frame (x, z)
    mu: np.ndarray                 # (nc,)
    restitution: np.ndarray        # (nc,)
    gravity: np.ndarray            # (2,) (g_x, g_z)
    M: np.ndarray                  # (nq, nq) constant mass matrix
    Minv: np.ndarray               # (nq, nq)
    joint_names: tuple             # all MuJoCo joints, MuJoCo order
    nq_mj: int
    nv_mj: int
    default_qpos: np.ndarray       # (nq_mj,) standing pose, lowest contact point on z = 0
    timestep: float


def _quat_pitch(quat, what):
    """Pitch of a unit quaternion that must be a pure rotation about y."""
    w, x, y, z = (float(c) for c in quat)
    if abs(x) > 1e-9 or abs(z) > 1e-9:
        raise ValueError('%s is not a rotation about the y axis (quat %s): the robot must be '
                         'planar in the x-z plane' % (what, np.round(quat, 6).tolist()))
    return 2.0 * np.arctan2(y, w)


def _rot(th):
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, s], [-s, c]])


def _xz(v):
    return np.array([v[0], v[2]], dtype=float)


def capsule_tip(m, geom_id, joint_pos=(0.0, 0.0, 0.0)):
    """Tip of a capsule geom in its body frame: the end of the segment farther from
    ``joint_pos`` plus the radius along the capsule axis (the extreme point of the capsule)."""
    if m.geom_type[geom_id] != mujoco.mjtGeom.mjGEOM_CAPSULE:
        raise ValueError('geom %d is not a capsule' % geom_id)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, m.geom_quat[geom_id])
    axis = mat.reshape(3, 3)[:, 2]
    radius, half = m.geom_size[geom_id, 0], m.geom_size[geom_id, 1]
    pos = m.geom_pos[geom_id]
    ends = [pos + half * axis, pos - half * axis]
    d = [np.linalg.norm(e - np.asarray(joint_pos)) for e in ends]
    k = int(np.argmax(d))
    sign = 1.0 if k == 0 else -1.0
    return ends[k] + sign * radius * axis


def load_robot(name_or_path, *, contacts=None, friction=1.0, restitution=0.0):
    """Build a :class:`RobotModel` from a robot name (``ROBOT_NAMES``) or an MJCF path.

    ``contacts``: optional list of ``(body_name, (x, y, z))`` contact points in body frames;
    by default the MJCF sites whose name starts with ``foot`` (or, for known robots, the
    configured contact geoms' capsule tips). ``friction`` and ``restitution``: scalars or
    per-contact sequences (the paper's mu_i and epsilon_i).
    """
    if name_or_path in ROBOT_NAMES:
        name, path = name_or_path, mjcf_path(name_or_path)
        config = ROBOT_CONFIG[name]
    else:
        path = os.path.abspath(name_or_path)
        if not os.path.isfile(path):
            raise ValueError('robot %r is neither a known robot (%s) nor an MJCF file'
                             % (name_or_path, ', '.join(ROBOT_NAMES)))
        name = os.path.splitext(os.path.basename(path))[0]
        config = {}
    m = mujoco.MjModel.from_xml_path(path)
    return _build(m, name, path, config, contacts, friction, restitution)


def _name(m, obj, i):
    return mujoco.mj_id2name(m, obj, i) or ''


def _build(m, name, path, config, contacts, friction, restitution):
    OBJ = mujoco.mjtObj
    JT = mujoco.mjtJoint
    if m.nq != m.nv:
        raise ValueError('%s: only slide and hinge joints are supported (nq != nv)' % name)
    if np.any(m.dof_frictionloss != 0):
        raise ValueError('%s: joint frictionloss is not modelled' % name)

    # ---- the root: the body with the planar slide/slide/hinge joints
    roots = [b for b in range(1, m.nbody) if m.body_parentid[b] == 0 and m.body_jntnum[b] > 0]
    if len(roots) != 1:
        raise ValueError('%s: expected exactly one jointed body attached to the world, found %d'
                         % (name, len(roots)))
    root = roots[0]
    rj = list(range(m.body_jntadr[root], m.body_jntadr[root] + m.body_jntnum[root]))
    root_adr = {}
    for j in rj:
        ax = m.jnt_axis[j]
        t = m.jnt_type[j]
        if t == JT.mjJNT_SLIDE and np.allclose(ax, [1, 0, 0]):
            key = 'x'
        elif t == JT.mjJNT_SLIDE and np.allclose(ax, [0, 0, 1]):
            key = 'z'
        elif t == JT.mjJNT_HINGE and np.allclose(ax, [0, 1, 0]):
            key = 'y'
        else:
            raise ValueError('%s: root joint %r must be a slide along x or z or a hinge about +y'
                             % (name, _name(m, OBJ.mjOBJ_JOINT, j)))
        if key in root_adr:
            raise ValueError('%s: duplicate root joint along %s' % (name, key))
        d = m.jnt_dofadr[j]
        if m.dof_armature[d] != 0 or m.dof_damping[d] != 0 or m.jnt_stiffness[j] != 0:
            raise ValueError('%s: root joint %r must have zero armature, damping and stiffness'
                             % (name, _name(m, OBJ.mjOBJ_JOINT, j)))
        if not np.allclose(m.jnt_pos[j], 0):
            raise ValueError('%s: root joints must sit at the root body origin' % name)
        root_adr[key] = j
    if sorted(root_adr) != ['x', 'y', 'z']:
        raise ValueError('%s: the root needs rootx, rootz (slides) and rooty (hinge)' % name)
    # MuJoCo applies the root joints in order; with zero joint positions a hinge before or
    # after the slides gives the same frame, but the root body_quat must be the identity.
    if not np.allclose(m.body_quat[root], [1, 0, 0, 0]):
        raise ValueError('%s: the root body must not be rotated (body_quat)' % name)

    # ---- links: bodies with mass in the root's subtree; massless jointless leaves are merged
    link_of_body = {root: 0}
    links = [root]
    merged = {}   # massless body -> (link, frame offset pos (3,), pitch)
    hinges = []
    for b in range(root + 1, m.nbody):
        p = m.body_parentid[b]
        if p not in link_of_body and p not in merged:
            if p == 0:
                raise ValueError('%s: a second body tree hangs from the world (body %r)'
                                 % (name, _name(m, OBJ.mjOBJ_BODY, b)))
            raise ValueError('%s: body %r has an unsupported parent' % (name,
                             _name(m, OBJ.mjOBJ_BODY, b)))
        nj = m.body_jntnum[b]
        th_rel = _quat_pitch(m.body_quat[b], 'body_quat of %r' % _name(m, OBJ.mjOBJ_BODY, b))
        if nj == 0:
            if m.body_mass[b] > 0:
                raise ValueError('%s: body %r is welded to its parent with mass; merging massive '
                                 'welded bodies is not supported' % (name,
                                                                     _name(m, OBJ.mjOBJ_BODY, b)))
            # massless and welded: contributes nothing; keep its frame for contact points
            if p in merged:
                lk, off, th = merged[p]
            else:
                lk, off, th = link_of_body[p], np.zeros(3), 0.0
            off_b = off + _rot3(th) @ m.body_pos[b]
            merged[b] = (lk, off_b, th + th_rel)
            continue
        if p in merged:
            raise ValueError('%s: jointed body %r hangs from a massless welded body'
                             % (name, _name(m, OBJ.mjOBJ_BODY, b)))
        if m.body_mass[b] <= 0:
            raise ValueError('%s: body %r has a joint but no mass: the maximal-coordinate mass '
                             'matrix would be singular' % (name, _name(m, OBJ.mjOBJ_BODY, b)))
        if nj != 1:
            raise ValueError('%s: body %r must have exactly one hinge joint'
                             % (name, _name(m, OBJ.mjOBJ_BODY, b)))
        j = m.body_jntadr[b]
        if m.jnt_type[j] != JT.mjJNT_HINGE:
            raise ValueError('%s: joint %r is not a hinge' % (name, _name(m, OBJ.mjOBJ_JOINT, j)))
        ax = m.jnt_axis[j]
        if abs(ax[0]) > 1e-9 or abs(ax[2]) > 1e-9:
            raise ValueError('%s: hinge %r is not about the y axis'
                             % (name, _name(m, OBJ.mjOBJ_JOINT, j)))
        link_of_body[b] = len(links)
        links.append(b)
        hinges.append((j, link_of_body[p], link_of_body[b], th_rel, float(np.sign(ax[1]))))

    nl = len(links)
    nq = 3 * nl
    body_names = tuple(_name(m, OBJ.mjOBJ_BODY, b) for b in links)
    mass = np.array([m.body_mass[b] for b in links])
    ipos3 = np.array([m.body_ipos[b] for b in links])
    ipos = ipos3[:, [0, 2]]
    inertia = np.zeros(nl)
    for k, b in enumerate(links):
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, m.body_iquat[b])
        R = mat.reshape(3, 3)
        inertia[k] = (R @ np.diag(m.body_inertia[b]) @ R.T)[1, 1]
    parent = np.full(nl, -1)
    for (_, lp, lc, _, _) in hinges:
        parent[lc] = lp

    # ---- hinges
    nj = len(hinges)
    jid = np.array([h[0] for h in hinges], dtype=int)
    jpar = np.array([h[1] for h in hinges], dtype=int)
    jch = np.array([h[2] for h in hinges], dtype=int)
    th0 = np.array([h[3] for h in hinges])
    sign = np.array([h[4] for h in hinges])
    anc_p = np.zeros((nj, 2))
    anc_c = np.zeros((nj, 2))
    for k, (j, lp, lc, t0, _) in enumerate(hinges):
        b = links[lc]
        jp = m.jnt_pos[j]
        anc_c[k] = _xz(jp) - ipos[lc]
        # anchor in the parent body frame: body_pos + R(theta0) jnt_pos (about y)
        anc_p[k] = _xz(m.body_pos[b]) + _rot(t0) @ _xz(jp) - ipos[lp]
    dof = m.jnt_dofadr[jid] if nj else np.zeros(0, int)
    E = np.zeros((nj, nq))
    for k in range(nj):
        E[k, 3 * jch[k] + 2] = sign[k]
        E[k, 3 * jpar[k] + 2] = -sign[k]
    arm = m.dof_armature[dof].copy() if nj else np.zeros(0)
    Mdiag = np.zeros(nq)
    Mdiag[0::3] = mass
    Mdiag[1::3] = mass
    Mdiag[2::3] = inertia
    M = np.diag(Mdiag) + E.T @ np.diag(arm) @ E
    Minv = np.linalg.inv(M)

    # ---- actuators
    hinge_of_joint = {int(j): k for k, j in enumerate(jid)}
    act_joint, gear, crange = [], [], []
    for a in range(m.nu):
        aname = _name(m, OBJ.mjOBJ_ACTUATOR, a)
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise ValueError('%s: actuator %r must drive a joint' % (name, aname))
        j = int(m.actuator_trnid[a, 0])
        if j not in hinge_of_joint:
            raise ValueError('%s: actuator %r must drive a non-root hinge' % (name, aname))
        if (m.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_FIXED
                or m.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_NONE
                or m.actuator_gainprm[a, 0] != 1.0 or m.actuator_dyntype[a] != 0):
            raise ValueError('%s: actuator %r must be a plain motor' % (name, aname))
        act_joint.append(hinge_of_joint[j])
        gear.append(float(m.actuator_gear[a, 0]))
        crange.append(m.actuator_ctrlrange[a].copy() if m.actuator_ctrllimited[a]
                      else np.array([-np.inf, np.inf]))
    gear = np.array(gear)
    crange = np.array(crange).reshape(-1, 2)
    tb = np.sort(crange * gear[:, None], axis=1) if m.nu else np.zeros((0, 2))

    # ---- contacts
    if contacts is None:
        contacts = []
        for s in range(m.nsite):
            sname = _name(m, OBJ.mjOBJ_SITE, s)
            if sname.startswith('foot'):
                contacts.append((_name(m, OBJ.mjOBJ_BODY, m.site_bodyid[s]),
                                 tuple(m.site_pos[s]), sname))
        for gname in config.get('contact_geoms', ()):
            g = mujoco.mj_name2id(m, OBJ.mjOBJ_GEOM, gname)
            b = m.geom_bodyid[g]
            jp = m.jnt_pos[m.body_jntadr[b]] if m.body_jntnum[b] else np.zeros(3)
            contacts.append((_name(m, OBJ.mjOBJ_BODY, b), tuple(capsule_tip(m, g, jp)), gname))
        if not contacts:
            raise ValueError('%s: no contact points: add sites named foot* or pass contacts='
                             % name)
    cl, cloc, ccom, cnames = [], [], [], []
    for k, c in enumerate(contacts):
        bname, pt = c[0], np.asarray(c[1], dtype=float)
        cname = c[2] if len(c) > 2 else '%s_%d' % (bname, k)
        b = mujoco.mj_name2id(m, OBJ.mjOBJ_BODY, bname)
        if b < 0:
            raise ValueError('%s: contact body %r does not exist' % (name, bname))
        if pt.shape != (3,):
            raise ValueError('%s: contact point of %r must be (x, y, z)' % (name, bname))
        if b in merged:
            lk, off, th = merged[b]
            pl = off + _rot3(th) @ pt
        elif b in link_of_body:
            lk, pl = link_of_body[b], pt
        else:
            raise ValueError('%s: contact body %r is not part of the robot' % (name, bname))
        cl.append(lk)
        cloc.append(pl)
        ccom.append(_xz(pl) - ipos[lk])
        cnames.append(cname)
    nc = len(cl)
    mu = np.broadcast_to(np.asarray(friction, dtype=float), (nc,)).copy()
    eps = np.broadcast_to(np.asarray(restitution, dtype=float), (nc,)).copy()
    if np.any(mu < 0) or np.any(eps < 0) or np.any(eps > 1):
        raise ValueError('%s: friction must be >= 0 and restitution in [0, 1]' % name)

    joint_names = tuple(_name(m, OBJ.mjOBJ_JOINT, j) for j in range(m.njnt))
    n_act = m.nu
    model = RobotModel(
        name=name, mjcf_path=path, n_links=nl, nq=nq, nx=2 * nq, n_act=n_act, n_contacts=nc,
        nu=n_act + 3 * nc, n_joints=nj, link_names=body_names,
        link_body_ids=np.array(links), link_parent=parent, link_mass=mass,
        link_inertia=inertia, link_ipos=ipos, root_body_pos=_xz(m.body_pos[root]),
        root_qposadr=np.array([m.jnt_qposadr[root_adr[k]] for k in 'xzy']),
        root_dofadr=np.array([m.jnt_dofadr[root_adr[k]] for k in 'xzy']),
        joint_names_hinge=tuple(joint_names[j] for j in jid),
        joint_parent=jpar, joint_child=jch, joint_anchor_parent=anc_p,
        joint_anchor_child=anc_c, joint_theta0=th0, joint_sign=sign,
        joint_stiffness=m.jnt_stiffness[jid].copy(),
        joint_springref=m.qpos_spring[m.jnt_qposadr[jid]].copy(),
        joint_damping=m.dof_damping[dof].copy(), joint_armature=arm,
        joint_range=m.jnt_range[jid].copy(), joint_limited=m.jnt_limited[jid].astype(bool),
        joint_qposadr=m.jnt_qposadr[jid].copy(), joint_dofadr=np.asarray(dof).copy(),
        joint_E=E, actuator_names=tuple(_name(m, OBJ.mjOBJ_ACTUATOR, a) for a in range(n_act)),
        actuator_joint=np.array(act_joint, dtype=int), actuator_gear=gear, ctrlrange=crange,
        tau_min=tb[:, 0].copy(), tau_max=tb[:, 1].copy(), contact_names=tuple(cnames),
        contact_link=np.array(cl, dtype=int), contact_local=np.array(cloc).reshape(nc, 3),
        contact_local_com=np.array(ccom).reshape(nc, 2), mu=mu, restitution=eps,
        gravity=np.array([m.opt.gravity[0], m.opt.gravity[2]]), M=M, Minv=Minv,
        joint_names=joint_names, nq_mj=m.nq, nv_mj=m.nv,
        default_qpos=np.zeros(m.nq), timestep=float(m.opt.timestep))
    object.__setattr__(model, 'default_qpos', _standing_qpos(m, model))
    for f in model.__dataclass_fields__:
        v = getattr(model, f)
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    return model


def _rot3(th):
    """3x3 rotation about +y by ``th`` (MuJoCo convention)."""
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _standing_qpos(m, model):
    """Keyframe ``stand`` (or qpos0) with rootz shifted so the lowest contact point is on z=0."""
    kid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, 'stand')
    qpos = m.key_qpos[kid].copy() if kid >= 0 else m.qpos0.copy()
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    zmin = np.inf
    for lk, pl in zip(model.contact_link, model.contact_local):
        b = model.link_body_ids[lk]
        p = d.xpos[b] + d.xmat[b].reshape(3, 3) @ pl
        zmin = min(zmin, p[2])
    qpos[model.root_qposadr[1]] -= zmin
    return qpos
