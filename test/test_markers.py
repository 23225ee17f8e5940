"""The MarkerArray of a plan and of the simulated robot (ciscvx_ros.convert.markers), without a
ROS graph: counts, frames, colours, arrow lengths against the forces, the geometry of a plan
read back from its message, and a PNG of the markers drawn by matplotlib."""
import types

import numpy as np
import pytest
from visualization_msgs.msg import Marker

from ciscvx_ros import convert
from ciscvx_ros.convert import markers as mk

N_NODES, SUBSTEPS = 6, 3
IMPACT_NODE = 3


def hop_plan():
    """A monopod plan that hops forward, with realistic kinematics: ``xmax`` is the forward
    kinematics of ``qpos``, link segments and contact points are those of the kinematics;
    the foot is loaded (tangential 5 N, normal 70 N) on nodes 0-1 and from the impact at node
    ``IMPACT_NODE`` (its time twice on the fine grid) on, in flight between."""
    import jax

    from ciscvx_core.dynamics.mujoco_map import qpos_to_q
    from ciscvx_core.dynamics.terrain import Terrain
    from ciscvx_core.pipeline import robot_model
    from ciscvx_core.plan import Plan
    from ciscvx_core.transcription.trajectory import joint_efforts
    model = robot_model('monopod')
    t_nodes = np.linspace(0.0, 0.5, N_NODES)
    t = [t_nodes[0]]
    for k in range(N_NODES - 1):
        t += list(np.linspace(t_nodes[k], t_nodes[k + 1], SUBSTEPS + 1)[1:])
        if k + 1 == IMPACT_NODE:
            t.append(t_nodes[k + 1])          # the post-impact copy
    t = np.array(t)
    M = len(t)
    s = t / t[-1]
    qpos = np.tile(model.default_qpos, (M, 1))
    qpos[:, 0] = 0.2 * s
    qpos[:, 1] += 0.05 * np.sin(np.pi * s)
    qpos[:, 3] += 0.3 * np.sin(np.pi * s)
    xmax = np.asarray(jax.vmap(lambda q: qpos_to_q(model, q))(qpos))
    seg, cp = mk.link_geometry(model, xmax)
    node_rows = np.searchsorted(t, t_nodes, side='right') - 1
    loaded = np.zeros(M, dtype=bool)
    loaded[:node_rows[1] + 1] = True
    loaded[node_rows[IMPACT_NODE]:] = True
    force = np.zeros((M, 1, 2))
    force[loaded, 0] = (5.0, 70.0)
    impact = np.zeros((N_NODES, 1), dtype=bool)
    impact[IMPACT_NODE] = True
    tau = np.linspace(-5, 5, M).reshape(M, 1)
    plan = Plan(
        robot=model.name, mjcf_path=model.mjcf_path, terrain=Terrain('flat'),
        joint_names=tuple(model.joint_names), actuator_names=tuple(model.actuator_names),
        contact_names=tuple(model.contact_names), t_nodes=t_nodes, t=t, qpos=qpos,
        qvel=np.zeros((M, 4)), ctrl=tau / 100, tau=tau, contact_force=force,
        contact_impulse=np.zeros((N_NODES, 1, 2)), sd=cp[..., 1], xmax=xmax,
        contact_mode=np.ones((N_NODES - 1, 1), dtype=np.uint8), impact=impact,
        link_segments=seg, contact_point=cp, link_names=tuple(model.link_names),
        effort=joint_efforts(model, tau))
    return plan.check(), model


def hop_result(status=None):
    """A stand-in for a ``SolveResult`` of :func:`hop_plan` (what ``plan_to_msg`` reads)."""
    from ciscvx_core.outcome import Outcome
    plan, model = hop_plan()
    status = status or Outcome.CONVERGED
    ver = dict(passed=True, max_shooting_defect=1e-6, max_joint_drift=0.0,
               max_penetration=1e-4, max_complementarity=1e-3, max_friction_cone=0.0,
               goal_distance=1e-4, report='')
    return types.SimpleNamespace(
        status=status, valid=status.valid, message='converged', plan=plan, model=model,
        iterations=12, solve_time_s=0.5, compile_time_s=0.0, delta=1e-7, J_px=1e-3,
        J_ep=1e-9, cost=63.0, final_time_s=0.5,
        settings=types.SimpleNamespace(nodes=N_NODES, substeps=SUBSTEPS),
        verification=types.SimpleNamespace(as_dict=lambda: ver))


def by_ns(array):
    out = {}
    for m in array.markers:
        out.setdefault(m.ns, []).append(m)
    return out


def arrow_length(m):
    a, b = m.points
    return float(np.hypot(b.x - a.x, b.z - a.z))


def test_plan_markers_counts_frames_and_ids():
    plan, _ = hop_plan()
    from builtin_interfaces.msg import Time
    stamp = Time(sec=12, nanosec=34)
    array = mk.plan_markers(plan, 'odom', stamp)
    first = array.markers[0]
    assert first.action == Marker.DELETEALL                   # a new plan replaces the old one
    ns = by_ns(array)
    assert sorted(ns) == ['', 'contact_forces', 'contact_paths', 'impacts', 'links',
                          'root_path', 'terrain']
    assert len(ns['links']) == N_NODES and all(m.type == Marker.LINE_LIST for m in ns['links'])
    assert [m.id for m in ns['links']] == list(range(N_NODES))
    assert all(len(m.points) == 2 * 2 for m in ns['links'])  # two links, two points each
    assert len(ns['root_path']) == 1 and len(ns['root_path'][0].points) == len(plan.t)
    assert len(ns['contact_paths']) == 1 and len(ns['contact_paths'][0].points) == len(plan.t)
    # forces on nodes 0-1 (stance) and from the impact node on; none in flight (node 2)
    assert sorted(m.id for m in ns['contact_forces']) == [0, 1] + list(range(IMPACT_NODE,
                                                                             N_NODES))
    assert len(ns['impacts']) == 1 and len(ns['impacts'][0].points) == 1
    assert ns['terrain'][0].type == Marker.LINE_STRIP
    assert all(p.z == 0.0 for p in ns['terrain'][0].points)   # flat ground
    ids = [(m.ns, m.id) for m in array.markers[1:]]
    assert len(ids) == len(set(ids))
    for m in array.markers:
        assert m.header.frame_id == 'odom'
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 34)
        if m.action == Marker.ADD:
            assert m.pose.orientation.w == 1.0 and m.scale.x > 0
            assert all(p.y == 0.0 for p in m.points)          # the plan's plane is y = 0


def test_plan_marker_colours_are_in_range_and_ramp_over_time():
    plan, _ = hop_plan()
    array = mk.plan_markers(plan)
    for m in array.markers:
        for c in [m.color] + list(m.colors):
            assert all(0.0 <= v <= 1.0 for v in (c.r, c.g, c.b, c.a)), (m.ns, c)
    links = by_ns(array)['links']
    rgb = np.array([(m.color.r, m.color.g, m.color.b) for m in links])
    assert len({tuple(c) for c in rgb}) == N_NODES                     # one colour per node
    brightness = rgb.sum(axis=1)
    assert np.all(np.diff(brightness) > 0)                              # dark early, light late
    assert mk.ramp(1).shape == (1, 3) and mk.ramp(0).shape == (0, 3)


def test_force_arrows_start_at_the_contact_and_are_proportional_to_the_force():
    plan, _ = hop_plan()
    nodes = np.searchsorted(plan.t, plan.t_nodes, side='right') - 1    # post-impact rows
    for scale in (mk.FORCE_SCALE, 0.01):
        arrows = by_ns(mk.plan_markers(plan, force_scale=scale))['contact_forces']
        for m in arrows:
            k = m.id                                                     # nc = 1
            f = plan.contact_force[nodes[k], 0]
            assert arrow_length(m) == pytest.approx(scale * np.hypot(*f), rel=1e-9)
            a, b = m.points
            p = plan.contact_point[nodes[k], 0]
            assert (a.x, a.z) == pytest.approx(tuple(p))
            assert (b.x - a.x, b.z - a.z) == pytest.approx(tuple(scale * f))   # flat: t=x, n=z
    # twice the force, twice the arrow
    double = plan.replace(contact_force=2 * plan.contact_force)
    one = {m.id: arrow_length(m) for m in by_ns(mk.plan_markers(plan))['contact_forces']}
    two = {m.id: arrow_length(m) for m in by_ns(mk.plan_markers(double))['contact_forces']}
    assert one.keys() == two.keys()
    assert all(two[k] == pytest.approx(2 * one[k]) for k in one)


def test_forces_on_a_sinusoid_are_rotated_into_the_terrain_frame():
    from ciscvx_core.dynamics.terrain import Terrain, contact_frame
    terrain = Terrain('sinusoid', 0.05, 0.4)
    x = np.array([0.0, 0.07, 0.13])
    t, n = mk.contact_frame(terrain, x)
    for i, xi in enumerate(x):
        tj, nj = contact_frame(terrain, np.array([xi, float(0.05 * np.sin(2 * np.pi * xi / 0.4))]))
        np.testing.assert_allclose(t[i], np.asarray(tj), atol=1e-12)
        np.testing.assert_allclose(n[i], np.asarray(nj), atol=1e-12)
    plan, _ = hop_plan()
    plan = plan.replace(terrain=terrain)
    terr = by_ns(mk.plan_markers(plan))['terrain'][0]
    zs = np.array([p.z for p in terr.points])
    assert zs.min() == pytest.approx(-0.05, abs=2e-3) and zs.max() == pytest.approx(0.05, abs=2e-3)
    for m in by_ns(mk.plan_markers(plan))['contact_forces']:
        assert arrow_length(m) == pytest.approx(mk.FORCE_SCALE * np.hypot(5.0, 70.0))


def test_geometry_from_xmax_matches_mujoco():
    """The contact point computed from xmax is MuJoCo's foot site, and each link segment lies
    on its capsule's axis."""
    import mujoco
    plan, model = hop_plan()
    m = mujoco.MjModel.from_xml_path(plan.mjcf_path)
    d = mujoco.MjData(m)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, 'foot')
    for i in (0, len(plan.t) // 2, len(plan.t) - 1):
        d.qpos[:] = plan.qpos[i]
        mujoco.mj_kinematics(m, d)
        foot = d.site_xpos[site]
        np.testing.assert_allclose(plan.contact_point[i, 0], foot[[0, 2]], atol=1e-9)
        for link, name in enumerate(plan.link_names):
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
            c, axis = d.geom_xpos[g][[0, 2]], d.geom_xmat[g].reshape(3, 3)[[0, 2], 2]
            for p in plan.link_segments[i, link]:
                r = p - c
                assert abs(r[0] * axis[1] - r[1] * axis[0]) < 1e-9      # on the axis line


def test_markers_of_a_plan_read_from_its_message_equal_the_solves():
    """The message has no link segments or contact points: with_geometry rebuilds them from
    xmax and the robot model, and the markers are the same."""
    result = hop_result()
    back = convert.plan_from_msg(convert.plan_to_msg(result, 'hop'))
    assert back.link_segments is None and back.contact_point is None
    full = mk.with_geometry(back)
    np.testing.assert_allclose(full.link_segments, result.plan.link_segments, atol=1e-12)
    np.testing.assert_allclose(full.contact_point, result.plan.contact_point, atol=1e-12)
    a, b = mk.plan_markers(result.plan), mk.plan_markers(back)
    assert [(m.ns, m.id, m.type) for m in a.markers] == [(m.ns, m.id, m.type) for m in b.markers]
    for ma, mb in zip(a.markers, b.markers):
        pa = np.array([(p.x, p.y, p.z) for p in ma.points]).reshape(-1, 3)
        pb = np.array([(p.x, p.y, p.z) for p in mb.points]).reshape(-1, 3)
        np.testing.assert_allclose(pa, pb, atol=1e-12, err_msg=ma.ns)


def test_a_plan_with_only_a_trajectory_gets_the_markers_it_can():
    traj = convert.joint_trajectory(['a', 'b'], [0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 2)),
                                    np.zeros((2, 2)))
    from ciscvx_interfaces.msg import Plan
    plan = convert.plan_from_msg(Plan(joint_trajectory=traj, robot='nobody'))
    array = mk.plan_markers(plan)
    assert [m.action for m in array.markers] == [Marker.DELETEALL]


def test_robot_markers_and_root_transform_follow_mujoco():
    import mujoco
    plan, _ = hop_plan()
    m = mujoco.MjModel.from_xml_path(plan.mjcf_path)
    d = mujoco.MjData(m)
    d.qpos[:] = plan.qpos[-1]
    mujoco.mj_forward(m, d)
    array = mk.robot_markers(m, d, 'world')
    links, joints = array.markers
    assert links.ns == 'robot' and links.type == Marker.LINE_LIST
    assert len(links.points) == 4 and len(links.colors) == 4     # two capsules
    assert joints.ns == 'robot_joints' and len(joints.points) == m.nbody - 1
    for c in list(links.colors) + [links.color, joints.color]:
        assert all(0.0 <= v <= 1.0 for v in (c.r, c.g, c.b, c.a))
    tip = max(links.points, key=lambda p: -p.z)                   # the lower leg's low end
    foot = plan.contact_point[-1, 0]                              # 0.03 m on along the axis
    assert np.hypot(tip.x - foot[0], tip.z - foot[1]) == pytest.approx(0.03, abs=1e-9)
    tf = mk.root_transform(m, d, 'monopod')
    assert tf.header.frame_id == 'world' and tf.child_frame_id == 'monopod/root'
    root = mk.root_body(m)
    assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, root) == 'upper_leg'
    assert (tf.transform.translation.x, tf.transform.translation.z) == pytest.approx(
        (d.xpos[root][0], d.xpos[root][2]))
    q = tf.transform.rotation
    assert (q.w, q.x, q.y, q.z) == pytest.approx(tuple(d.xquat[root]))
    assert q.w ** 2 + q.x ** 2 + q.y ** 2 + q.z ** 2 == pytest.approx(1.0)


def test_markers_render_to_a_png(tmp_path):
    """What RViz would draw, as a picture (docs/plan_markers.png is one from the demo)."""
    pytest.importorskip('matplotlib')
    from ciscvx_ros.marker_png import draw, render_png
    plan, _ = hop_plan()
    array = mk.plan_markers(plan)
    path = render_png(array, str(tmp_path / 'markers.png'), title='hop')
    data = open(path, 'rb').read()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 5000
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    try:
        assert draw(ax, array) == len(array.markers) - 1           # all but the DELETEALL
    finally:
        plt.close(fig)
