"""``visualization_msgs/MarkerArray`` of a plan and of the simulated robot (RViz, Foxglove).

:func:`plan_markers` draws a :class:`ciscvx_core.plan.Plan` in the x-z plane of ``frame_id``
(world x forward, z up, the plan's y = 0): the links at every node, the root and contact-point
paths over the fine grid, the contact forces at the nodes as arrows (length
``force_scale`` m per N, :data:`FORCE_SCALE` by default), the impacts and the terrain profile.
:func:`robot_markers` draws a MuJoCo model in its current ``data`` (the tracker's replay), and
:func:`root_transform` is the ``world`` -> ``<robot>/root`` transform of its root body.

Marker namespaces (``ns``) and ids, one array per plan; the first marker is a ``DELETEALL`` so
that a plan with fewer nodes replaces the markers of the previous one:

========================  ==============  ==========================================
``links``                 ``LINE_LIST``   one per node ``k`` (id ``k``): each link's drawing
                                          segment (``Plan.link_segments``), colour ramp
                                          over time (viridis, :func:`ramp`)
``root_path``             ``LINE_STRIP``  id 0: the root link's COM, ``xmax[:, :2]``
``contact_paths``         ``LINE_STRIP``  one per contact ``c`` (id ``c``)
``contact_forces``        ``ARROW``       id ``k * nc + c``: the force of contact ``c`` at node
                                          ``k`` (post-impact sample), from the contact point,
                                          world frame; none below ``min_force`` N
``impacts``               ``SPHERE_LIST`` id 0: the contact points where an impulse acts
``terrain``               ``LINE_STRIP``  id 0: z(x) over the plan's x range
========================  ==============  ==========================================

A plan read from a ``Plan`` message has no ``link_segments`` or ``contact_point`` (the message
carries ``xmax``, the maximal coordinates): :func:`with_geometry` computes them from ``xmax`` and
the robot model, so markers of a recorded plan equal those of the solve's plan.
Everything here is pure (no node, no graph).
"""
import numpy as np
from geometry_msgs.msg import Point, TransformStamped
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

#: Arrow length per newton of contact force, m/N (a 64 N monopod weight: a 13 cm arrow).
FORCE_SCALE = 0.002
#: Forces below this norm, N, get no arrow.
MIN_FORCE = 1e-3

#: viridis at 0, 0.25, 0.5, 0.75, 1 (RGB in [0, 1]), interpolated by :func:`ramp`.
_VIRIDIS = np.array([[0.267, 0.005, 0.329], [0.229, 0.322, 0.546], [0.128, 0.567, 0.551],
                     [0.369, 0.789, 0.383], [0.993, 0.906, 0.144]])
ROOT_COLOR = (1.0, 0.5, 0.05, 1.0)          # orange, as the gait figure's root COM trace
CONTACT_COLOR = (0.0, 0.75, 0.85, 1.0)      # cyan
FORCE_COLOR = (0.85, 0.15, 0.15, 0.9)
IMPACT_COLOR = (0.9, 0.0, 0.9, 1.0)
TERRAIN_COLOR = (0.55, 0.43, 0.39, 1.0)
ROBOT_COLOR = (0.75, 0.55, 0.35, 1.0)

LINK_WIDTH, PATH_WIDTH, TERRAIN_WIDTH = 0.012, 0.008, 0.015
ARROW_SHAFT, ARROW_HEAD = 0.012, 0.03
IMPACT_SIZE = 0.04


def ramp(n, top=0.9):
    """``(n, 3)`` RGB in [0, 1]: viridis from 0 to ``top`` (early nodes dark, late ones light)."""
    s = np.linspace(0.0, top, n) if n > 1 else np.zeros(max(n, 0))
    x = np.linspace(0.0, 1.0, len(_VIRIDIS))
    return np.stack([np.interp(s, x, _VIRIDIS[:, i]) for i in range(3)], axis=-1)


def _rgba(rgba):
    """``ColorRGBA`` of 4 numbers in [0, 1], held as float32 (what the wire carries, so a
    message reads back from CDR or a bag equal to the one published)."""
    r, g, b, a = (float(np.float32(v)) for v in rgba)
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _pt(x, z, y=0.0):
    return Point(x=float(x), y=float(y), z=float(z))


def _marker(ns, mid, mtype, frame_id, stamp, color, width):
    m = Marker(ns=ns, id=int(mid), type=mtype, action=Marker.ADD)
    m.header.frame_id = frame_id
    if stamp is not None:
        m.header.stamp = stamp
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = float(width)
    m.color = _rgba(color)
    return m


def _delete_all(frame_id, stamp):
    m = Marker(action=Marker.DELETEALL)
    m.header.frame_id = frame_id
    if stamp is not None:
        m.header.stamp = stamp
    return m


# ------------------------------------------------------------------------------------------------
# geometry of a plan from its maximal coordinates
# ------------------------------------------------------------------------------------------------
def _rotate(th, r):
    """``R(th) r`` with ``R = [[c, s], [-s, c]]`` (body (x, z) to world, kinematics.rot);
    ``th (...,)``, ``r (..., 2)``."""
    c, s = np.cos(th), np.sin(th)
    return np.stack([c * r[..., 0] + s * r[..., 1], c * r[..., 1] - s * r[..., 0]], axis=-1)


def link_geometry(model, xmax):
    """``(link_segments (M, L, 2, 2), contact_point (M, nc, 2))`` of the maximal coordinates
    ``xmax (M, 3 L)`` (per link ``(x_com, z_com, theta)``): the drawing points of each link
    (``transcription.kernels.link_segment_points``) and the contact points, in world (x, z)."""
    from ciscvx_core.transcription.kernels import link_segment_points
    pose = np.asarray(xmax, dtype=float).reshape(len(xmax), -1, 3)
    local = link_segment_points(model)                                     # (L, 2, 2)
    seg = pose[:, :, None, :2] + _rotate(pose[:, :, None, 2], local[None])
    link = np.asarray(model.contact_link, dtype=int)
    cp = pose[:, link, :2] + _rotate(pose[:, link, 2],
                                     np.asarray(model.contact_local_com, dtype=float)[None])
    return seg, cp


def with_geometry(plan, model=None):
    """``plan`` with ``link_segments``, ``contact_point``, ``link_names`` and ``contact_body``
    filled from ``xmax`` and the robot model (``pipeline.robot_model(plan.robot)`` unless
    ``model`` is given) where they are None; ``plan`` itself when it has them, has no ``xmax``,
    or its robot is unknown."""
    if plan.link_segments is not None and plan.contact_point is not None:
        return plan
    if plan.xmax is None:
        return plan
    if model is None:
        from ciscvx_core.pipeline import robot_model
        from ciscvx_core.robots import ROBOT_NAMES
        if plan.robot not in ROBOT_NAMES:
            return plan
        model = robot_model(plan.robot)
    if np.shape(plan.xmax)[1] != model.nq:
        raise ValueError(f'plan xmax has {np.shape(plan.xmax)[1]} columns, robot '
                         f'{model.name} has {model.nq} maximal coordinates')
    seg, cp = link_geometry(model, plan.xmax)
    changes = {}
    if plan.link_segments is None:
        changes['link_segments'] = seg
    if plan.contact_point is None and len(plan.contact_names) == model.n_contacts:
        changes['contact_point'] = cp
    if plan.link_names is None:
        changes['link_names'] = tuple(model.link_names)
    if plan.contact_body is None:
        changes['contact_body'] = tuple(model.link_names[i] for i in model.contact_link)
    return plan.replace(**changes)


def contact_frame(terrain, x):
    """World tangent and normal ``(t (..., 2), n (..., 2))`` of the terrain at ``x (...)``
    (the numpy twin of ``dynamics.terrain.contact_frame`` on the surface)."""
    x = np.asarray(x, dtype=float)
    if terrain is None or terrain.kind == 'flat':
        slope = np.zeros_like(x)
    else:
        k = 2.0 * np.pi / terrain.wavelength
        slope = terrain.amplitude * k * np.cos(k * x)
    g = np.stack([-slope, np.ones_like(x)], axis=-1)
    n = g / np.linalg.norm(g, axis=-1, keepdims=True)
    return np.stack([n[..., 1], -n[..., 0]], axis=-1), n


def world_forces(plan, contact_point, rows):
    """``(len(rows), nc, 2)`` world (x, z) contact forces at the fine-grid ``rows``: the plan's
    (tangential, normal) ``contact_force`` rotated by the terrain's frame at each point."""
    f = np.asarray(plan.contact_force, dtype=float)[rows]
    t, n = contact_frame(plan.terrain, np.asarray(contact_point, dtype=float)[rows][..., 0])
    return f[..., :1] * t + f[..., 1:2] * n


# ------------------------------------------------------------------------------------------------
# the plan
# ------------------------------------------------------------------------------------------------
def plan_markers(plan, frame_id='world', stamp=None, *, model=None, force_scale=FORCE_SCALE,
                 min_force=MIN_FORCE, terrain_points=200):
    """The ``MarkerArray`` of ``plan`` (see the module docstring for namespaces and ids).

    ``plan``: a core Plan (from a solve, or ``plan_from_msg`` of a message: then the geometry
    comes from :func:`with_geometry`, ``model`` as there). ``stamp``: a
    ``builtin_interfaces/Time`` for every header. A part the plan lacks (no ``t_nodes``, no
    contact arrays, an unknown robot) is left out.
    """
    from ciscvx_core.plots._data import node_fine_indices, terrain_height
    plan = with_geometry(plan, model)
    out = MarkerArray()
    out.markers.append(_delete_all(frame_id, stamp))
    t = np.asarray(plan.t, dtype=float)
    nodes = (node_fine_indices(t, plan.t_nodes) if plan.t_nodes is not None
             else np.zeros(0, dtype=int))
    seg, cp = plan.link_segments, plan.contact_point
    if seg is not None:
        seg = np.asarray(seg, dtype=float)
        for k, (i, rgb) in enumerate(zip(nodes, ramp(len(nodes)))):
            m = _marker('links', k, Marker.LINE_LIST, frame_id, stamp, (*rgb, 0.9), LINK_WIDTH)
            m.points = [_pt(x, z) for pair in seg[i] for x, z in pair]
            out.markers.append(m)
    xs = []
    if plan.xmax is not None:
        root = np.asarray(plan.xmax, dtype=float)[:, :2]
        m = _marker('root_path', 0, Marker.LINE_STRIP, frame_id, stamp, ROOT_COLOR, PATH_WIDTH)
        m.points = [_pt(x, z) for x, z in root]
        out.markers.append(m)
        xs.append(root[:, 0])
    if cp is not None:
        cp = np.asarray(cp, dtype=float)
        for c in range(cp.shape[1]):
            m = _marker('contact_paths', c, Marker.LINE_STRIP, frame_id, stamp, CONTACT_COLOR,
                        PATH_WIDTH)
            m.points = [_pt(x, z) for x, z in cp[:, c]]
            out.markers.append(m)
        xs.append(cp[..., 0].ravel())
        if plan.contact_force is not None and len(nodes):
            nc = cp.shape[1]
            forces = world_forces(plan, cp, nodes)
            for k, i in enumerate(nodes):
                for c in range(nc):
                    f = forces[k, c]
                    if not np.linalg.norm(f) >= min_force:
                        continue
                    m = _marker('contact_forces', k * nc + c, Marker.ARROW, frame_id, stamp,
                                FORCE_COLOR, ARROW_SHAFT)
                    m.scale.y, m.scale.z = ARROW_HEAD, 0.0
                    p = cp[i, c]
                    q = p + force_scale * f
                    m.points = [_pt(*p), _pt(*q)]
                    out.markers.append(m)
        if plan.impact is not None and len(nodes):
            hits = [cp[nodes[k], c] for k, c in zip(*np.nonzero(np.asarray(plan.impact)))]
            if hits:
                m = _marker('impacts', 0, Marker.SPHERE_LIST, frame_id, stamp, IMPACT_COLOR,
                            IMPACT_SIZE)
                m.points = [_pt(x, z) for x, z in hits]
                out.markers.append(m)
    if seg is not None:
        xs.append(seg[..., 0].ravel())
    x = np.concatenate(xs) if xs else np.zeros(0)
    x = x[np.isfinite(x)]
    if x.size:
        lo, hi = float(x.min()), float(x.max())
        pad = 0.1 * max(hi - lo, 0.5)
        xt = np.linspace(lo - pad, hi + pad, int(terrain_points))
        m = _marker('terrain', 0, Marker.LINE_STRIP, frame_id, stamp, TERRAIN_COLOR,
                    TERRAIN_WIDTH)
        m.points = [_pt(a, b) for a, b in zip(xt, terrain_height(plan, xt))]
        out.markers.append(m)
    return out


# ------------------------------------------------------------------------------------------------
# the simulated robot (MuJoCo)
# ------------------------------------------------------------------------------------------------
def root_body(model):
    """MuJoCo id of the planar root body: the one jointed body attached to the world (body 1
    when there is none)."""
    roots = [b for b in range(1, model.nbody)
             if model.body_parentid[b] == 0 and model.body_jntnum[b] > 0]
    return roots[0] if roots else min(1, model.nbody - 1)


def robot_markers(model, data, frame_id='world', stamp=None, ns='robot'):
    """The ``MarkerArray`` of a MuJoCo ``model`` in its current ``data`` (after
    ``mj_forward``/``mj_step``; world coordinates, y kept): ``<ns>`` a ``LINE_LIST`` (id 0) of
    the axis of every capsule and cylinder geom of a body, with the geoms' colours (``colors``,
    two per segment), and ``<ns>_joints`` a ``SPHERE_LIST`` (id 1) of the body frame origins.
    Other geoms (the floor plane, boxes, spheres) are not drawn."""
    import mujoco
    axial = {int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)}
    out = MarkerArray()
    links = _marker(ns, 0, Marker.LINE_LIST, frame_id, stamp, ROBOT_COLOR, 2 * LINK_WIDTH)
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 or int(model.geom_type[g]) not in axial:
            continue
        c = np.asarray(data.geom_xpos[g], dtype=float)
        axis = np.asarray(data.geom_xmat[g], dtype=float).reshape(3, 3)[:, 2]
        half = float(model.geom_size[g, 1])
        a, b = c - half * axis, c + half * axis
        links.points += [Point(x=a[0], y=a[1], z=a[2]), Point(x=b[0], y=b[1], z=b[2])]
        rgba = np.clip(np.asarray(model.geom_rgba[g], dtype=float), 0.0, 1.0)
        links.colors += [_rgba(rgba), _rgba(rgba)]
    out.markers.append(links)
    joints = _marker(ns + '_joints', 1, Marker.SPHERE_LIST, frame_id, stamp, ROOT_COLOR,
                     2.5 * LINK_WIDTH)
    joints.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                     for p in np.asarray(data.xpos)[1:]]
    out.markers.append(joints)
    return out


def root_transform(model, data, robot, frame_id='world', stamp=None):
    """``TransformStamped`` ``frame_id`` -> ``<robot>/root``: the root body's position and
    orientation in ``data`` (MuJoCo's ``xquat`` is (w, x, y, z))."""
    b = root_body(model)
    tf = TransformStamped(child_frame_id=f'{robot or "robot"}/root')
    tf.header.frame_id = frame_id
    if stamp is not None:
        tf.header.stamp = stamp
    p, q = np.asarray(data.xpos[b], dtype=float), np.asarray(data.xquat[b], dtype=float)
    tf.transform.translation.x, tf.transform.translation.y, tf.transform.translation.z = (
        float(p[0]), float(p[1]), float(p[2]))
    r = tf.transform.rotation
    r.w, r.x, r.y, r.z = (float(v) for v in q)
    return tf
