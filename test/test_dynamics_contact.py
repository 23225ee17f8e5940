"""Contact kinematics, terrain, contact forces and the impact map."""
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from ciscvx_core import dynamics as D
from ciscvx_core.dynamics import check
from ciscvx_core.robots import ROBOT_NAMES, load_robot

SINE = D.Terrain('sinusoid', amplitude=0.1, wavelength=1.3)


@pytest.fixture(scope='module', params=ROBOT_NAMES)
def robot(request):
    return load_robot(request.param)


def test_contact_points_and_velocities_match_mujoco(robot):
    qpos, qvel, _ = check.sample_states(robot, np.random.default_rng(2), 25, qvel_scale=2.0)
    ep, ev = check.contact_kinematics_errors(robot, qpos, qvel)
    assert ep.max() < 1e-12 and ev.max() < 1e-12, (ep.max(), ev.max())


def test_contact_jacobian_is_gradient_of_points(robot):
    qpos, qvel, _ = check.sample_states(robot, np.random.default_rng(3), 1)
    q, v = D.from_mujoco(robot, qpos[0], qvel[0])
    lam = jnp.asarray(np.random.default_rng(4).standard_normal(2 * robot.n_joints))
    f = jnp.asarray(np.random.default_rng(5).standard_normal((robot.n_contacts, 2)))

    @jax.jit
    def compute(q, v):
        J = D.contact_jacobians(robot, q)
        G = D.joint_constraint_jacobian(robot, q)
        c = jax.jacfwd(lambda x: D.joint_constraints(robot, x))
        return dict(
            J=J, Jad=jax.jacfwd(lambda x: D.contact_points(robot, x))(q),
            Jv=jnp.einsum('cdq,q->cd', J, v), pv=D.contact_velocities(robot, q, v),
            JTf=jnp.einsum('cdq,cd->q', J, f),
            JTf_sparse=D.contact_jacobian_transpose(robot, q, f),
            G=G, Gad=c(q), Gv=G @ v, Gv_sparse=D.joint_constraint_times(robot, q, v),
            GTl=G.T @ lam, GTl_sparse=D.joint_constraint_transpose(robot, q, lam),
            bias=D.joint_constraint_bias(robot, q, v),
            vHv=jnp.einsum('iab,a,b->i', jax.jacfwd(c)(q), v, v))

    r = compute(q, v)
    for a, b in [('J', 'Jad'), ('Jv', 'pv'), ('JTf', 'JTf_sparse'), ('G', 'Gad'),
                 ('Gv', 'Gv_sparse'), ('GTl', 'GTl_sparse'), ('bias', 'vHv')]:
        np.testing.assert_allclose(r[a], r[b], atol=1e-12, err_msg=a)
    assert float(jnp.abs(r['bias']).max()) > 1e-3      # eq. (5b) term is exercised


def test_contact_forces_match_mujoco_applied_forces(robot):
    """Eq. (1b) with contact forces: our v_dot against MuJoCo's qacc with the same world force
    applied at the same body point (mj_applyFT after mj_forward)."""
    rng = np.random.default_rng(4)
    qpos, qvel, ctrl = check.sample_states(robot, rng, 5)
    m = check.mujoco_model(robot)
    d = mujoco.MjData(m)
    terrain = SINE
    phis = rng.uniform(-50, 200, (len(qpos), robot.n_contacts, 2))

    @jax.jit
    @jax.vmap
    def ours(qp, qv, c, phi):
        q, v = D.from_mujoco(robot, qp, qv)
        u = D.join_control(robot, robot.actuator_gear * c, phi, jnp.zeros(robot.n_contacts))
        return (D.qacc_to_mujoco(robot, q, v, D.accelerations(robot, terrain, q, v, u)),
                D.contact_forces_world(robot, terrain, q, phi))

    qacc, fws = (np.asarray(a) for a in ours(qpos, qvel, ctrl, phis))
    for i in range(len(qpos)):
        fw = fws[i]
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos[i], qvel[i], ctrl[i]
        d.qfrc_applied[:] = 0
        mujoco.mj_forward(m, d)
        qfrc = np.zeros(m.nv)
        for c, (lk, pl) in enumerate(zip(robot.contact_link, robot.contact_local)):
            b = int(robot.link_body_ids[lk])
            pw = d.xpos[b] + d.xmat[b].reshape(3, 3) @ pl
            mujoco.mj_applyFT(m, d, np.array([fw[c, 0], 0.0, fw[c, 1]]), np.zeros(3), pw, b,
                              qfrc)
        d.qfrc_applied[:] = qfrc
        mujoco.mj_forward(m, d)
        assert np.linalg.norm(qacc[i] - d.qacc) / np.linalg.norm(d.qacc) < 1e-10


# ---- terrain

def test_flat_terrain():
    t = D.Terrain()
    p = jnp.array([0.3, 0.25])
    assert float(D.signed_distance(t, p)) == pytest.approx(0.25, abs=1e-15)
    assert float(D.signed_distance(t, jnp.array([0.3, -0.1]))) == pytest.approx(-0.1, abs=1e-15)
    tt, n = D.contact_frame(t, p)
    np.testing.assert_allclose(n, [0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(tt, [1.0, 0.0], atol=1e-15)


def test_sinusoid_terrain_frame_and_sign():
    k = 2 * np.pi / SINE.wavelength
    for x in np.linspace(-1.0, 1.0, 7):
        zs = SINE.amplitude * np.sin(k * x)
        slope = SINE.amplitude * k * np.cos(k * x)
        p = jnp.array([x, zs])
        t, n = D.contact_frame(SINE, p)
        tangent = np.array([1.0, slope]) / np.hypot(1.0, slope)
        np.testing.assert_allclose(t, tangent, atol=1e-14)           # t along +x, on the surface
        np.testing.assert_allclose(n, [-tangent[1], tangent[0]], atol=1e-14)
        np.testing.assert_allclose(t, [n[1], -n[0]], atol=1e-15)      # t = (n_z, -n_x)
        assert float(np.linalg.det(np.column_stack([t, n]))) == pytest.approx(1.0)
        assert abs(float(D.signed_distance(SINE, p))) < 1e-15
        # sign and near-surface accuracy of eq. (18) against the true distance
        for off in (1e-3, -1e-3):
            pp = np.asarray(p) + off * np.asarray(n)
            xs = np.linspace(x - 0.05, x + 0.05, 200001)
            dist = np.min(np.hypot(xs - pp[0], SINE.amplitude * np.sin(k * xs) - pp[1]))
            sd = float(D.signed_distance(SINE, jnp.asarray(pp)))
            assert np.sign(sd) == np.sign(off)
            assert abs(abs(sd) - dist) < 1e-5


def test_terrain_validation_and_dict():
    with pytest.raises(ValueError, match='kind'):
        D.Terrain('stairs')
    with pytest.raises(ValueError, match='wavelength'):
        D.terrain_from_dict({'kind': 'sinusoid', 'wavelength': 0.0})
    with pytest.raises(ValueError, match='unknown terrain keys'):
        D.terrain_from_dict({'kind': 'flat', 'height': 1})
    assert D.terrain_from_dict(D.terrain_to_dict(SINE)) == SINE


# ---- friction terms and smooth functions

def test_friction_terms():
    h = 0.1
    vt, pt, g = jnp.array([0.3, -1.0]), jnp.array([2.0, -0.5]), jnp.array([0.7, 0.2])
    grad = jax.vmap(jax.grad(lambda x: D.smooth_norm(x, h)))(pt)
    np.testing.assert_allclose(D.lambda_c(vt, pt, g, h), vt + g * grad, rtol=1e-14)
    mu, pn = 0.8, jnp.array([3.0, 1.0])
    np.testing.assert_allclose(D.rho_c(pt, pn, mu, h),
                               jnp.sqrt((mu * pn) ** 2 + h * h) - jnp.sqrt(pt ** 2 + h * h),
                               rtol=1e-14)


def test_smooth_functions():
    h = 0.2
    x = jnp.linspace(-1.0, 1.0, 41)
    r = D.smooth_ramp(x, h)
    assert np.all(np.asarray(r)[np.asarray(x) <= 0] == 0.0)
    np.testing.assert_allclose(D.smooth_ramp(jnp.array([0.1, 0.5]), h), [0.025, 0.4])
    dr = jax.vmap(jax.grad(lambda y: D.smooth_ramp(y, h)))
    eps = 1e-9
    for x0 in (0.0, h):                                   # C^1 at the breakpoints
        assert float(dr(jnp.array([x0 - eps]))[0]) == pytest.approx(
            float(dr(jnp.array([x0 + eps]))[0]), abs=1e-7)
    assert float(D.smooth_norm(jnp.array([3.0, 4.0]), 0.0)) == pytest.approx(5.0)
    assert float(D.smooth_abs(-2.0, 1.0)) == pytest.approx(np.sqrt(5.0) - 1.0)
    assert float(D.fischer_burmeister(0.0, 0.0, 0.0)) == 0.0
    assert float(D.fischer_burmeister(1.0, 0.0, 0.0)) == pytest.approx(0.0)
    assert float(D.fischer_burmeister(1.0, 1.0, 0.0)) > 0.0


# ---- impact map

def _falling_state(model, rng):
    q, _ = D.from_mujoco(model, model.default_qpos, np.zeros(model.nv_mj))
    qvel = 0.3 * rng.standard_normal(model.nv_mj)
    qvel[model.root_dofadr[1]] = -1.5   # falling: feet move down
    qvel[model.root_dofadr[0]] = 0.4
    _, v = D.from_mujoco(model, model.default_qpos, qvel)
    return q, v


@pytest.mark.parametrize('name', ['monopod', 'biped', 'half_cheetah'])
@pytest.mark.parametrize('terrain', [D.Terrain(), SINE], ids=['flat', 'sine'])
def test_inelastic_impact(name, terrain):
    model = load_robot(name)
    q, vm = _falling_state(model, np.random.default_rng(5))
    nc = model.n_contacts
    G = D.joint_constraint_jacobian(model, q)
    assert np.abs(G @ vm).max() < 1e-12

    def vn_plus(pn):
        Phi = jnp.stack([jnp.zeros(nc), pn], axis=1)
        return D.impact_velocities(model, terrain, q, vm,
                                   D.impact_map(model, terrain, q, vm, Phi)).vn_plus

    @jax.jit
    def solve_and_check():
        vn0 = vn_plus(jnp.zeros(nc))
        K = jax.jacfwd(vn_plus)(jnp.zeros(nc))       # vn+ is affine in Phi_n
        pn = jnp.linalg.solve(K, -vn0)
        Phi = jnp.stack([jnp.zeros(nc), pn], axis=1)
        vp = D.impact_map(model, terrain, q, vm, Phi)
        iv = D.impact_velocities(model, terrain, q, vm, vp)
        r = model.M @ (vp - vm) - D.contact_generalized_forces(model, terrain, q, Phi)
        vn_m = D.contact_kinematics(model, terrain, q, vm).vn
        return vn0, pn, vp, iv, r, vn_m

    vn0, pn, vp, iv, r, vn_m = solve_and_check()
    assert np.all(vn0 < 0)                       # the feet approach the surface
    assert np.all(pn > 0)
    assert np.abs(iv.vn_plus).max() < 1e-12      # (6c) with epsilon = 0
    np.testing.assert_allclose(iv.vn_minus, vn_m, atol=1e-15)
    assert np.abs(G @ vp).max() < 1e-12          # joint constraints hold after the impact
    # momentum balance (6a): M (v+ - v-) - J^T R Phi lies in the range of grad c^T
    coef, *_ = np.linalg.lstsq(np.asarray(G.T), np.asarray(r), rcond=None)
    assert np.linalg.norm(G.T @ coef - r) < 1e-10 * max(1.0, np.linalg.norm(r))
    assert np.linalg.norm(r) > 1e-6              # the joint impulse is not trivially zero


def test_impact_with_zero_impulse_keeps_velocity():
    model = load_robot('biped')
    q, vm = _falling_state(model, np.random.default_rng(6))
    vp = D.impact_map(model, D.Terrain(), q, vm, jnp.zeros((model.n_contacts, 2)))
    np.testing.assert_allclose(vp, vm, atol=1e-12)
