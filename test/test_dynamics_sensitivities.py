"""Interval sensitivities (AD through RK4 with FOH controls) against finite differences."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from ciscvx_core import dynamics as D
from ciscvx_core.dynamics import check
from ciscvx_core.robots import load_robot

SUBSTEPS = 10
SINE = D.Terrain('sinusoid', amplitude=0.05, wavelength=1.5)


def _interval_data(model, seed):
    rng = np.random.default_rng(seed)
    qpos, qvel, ctrl = check.sample_states(model, rng, 2)
    q, v = D.from_mujoco(model, qpos[0], qvel[0])
    x0 = jnp.concatenate([q, v])
    us = []
    for k in range(2):
        phi = np.column_stack([rng.uniform(-30, 30, model.n_contacts),
                               rng.uniform(20, 120, model.n_contacts)])
        us.append(D.join_control(model, model.actuator_gear * ctrl[k], phi,
                                 rng.uniform(0.0, 1.0, model.n_contacts)))
    return x0, us[0], us[1], 0.08


@pytest.mark.parametrize('name, order, loop', [('monopod', 4, False), ('biped', 4, False),
                                               ('biped', 5, False), ('biped', 5, True)])
def test_interval_sensitivities_match_central_differences(name, order, loop):
    model = load_robot(name)
    rhs = D.make_rhs(model, SINE)
    x0, u0, u1, s = _interval_data(model, 7)
    nx, nu = model.nx, model.nu
    x1, A, B0, B1, S = jax.jit(lambda *a: D.interval_sensitivities(rhs, *a, SUBSTEPS, order,
                                                                   loop))(x0, u0, u1, s)
    z0 = jnp.concatenate([x0, u0, u1, jnp.array([s])])

    def flow(z):
        return D.rk_foh(rhs, z[:nx], z[nx:nx + nu], z[nx + nu:nx + 2 * nu], z[-1], SUBSTEPS,
                        order, loop)

    eps = 1e-6 * jnp.maximum(1.0, jnp.abs(z0))
    E = jnp.diag(eps)
    fd = jax.jit(jax.vmap(lambda e: (flow(z0 + e) - flow(z0 - e))))(E).T / (2 * eps)
    ad = jnp.concatenate([A, B0, B1, S[:, None]], axis=1)
    np.testing.assert_allclose(x1, flow(z0), rtol=0, atol=1e-13)
    rel = float(jnp.linalg.norm(ad - fd) / jnp.linalg.norm(ad))
    print("relative error AD vs central FD: %.2e" % rel)
    assert rel < 1e-7, rel
    # the contact forces matter here (B is not blind to phi)
    assert float(jnp.abs(B1[:, model.n_act:model.n_act + 2 * model.n_contacts]).max()) > 1e-4


@pytest.mark.parametrize('loop', [False, True])
def test_trajectory_sensitivities_hold_every_substep_points_jacobian(loop):
    """``trajectory_sensitivities`` on the biped (RKF5): its points are ``rk_foh_trajectory``'s,
    its last entries ``interval_sensitivities``' (to rounding), and the Jacobian of a middle
    point, the one the refinement's stance rows are chained through, matches central
    differences of that point."""
    model = load_robot('biped')
    rhs = D.make_rhs(model, SINE)
    x0, u0, u1, s = _interval_data(model, 5)
    nx, nu, mid = model.nx, model.nu, SUBSTEPS // 2
    xs, A, B0, B1, S = jax.jit(lambda *a: D.trajectory_sensitivities(rhs, *a, SUBSTEPS, 5,
                                                                     loop))(x0, u0, u1, s)
    assert xs.shape == (SUBSTEPS + 1, nx) and A.shape == (SUBSTEPS + 1, nx, nx)
    assert B0.shape == B1.shape == (SUBSTEPS + 1, nx, nu) and S.shape == (SUBSTEPS + 1, nx)
    np.testing.assert_allclose(xs, D.rk_foh_trajectory(rhs, x0, u0, u1, s, SUBSTEPS, 5, loop),
                               rtol=0, atol=1e-13)
    end = jax.jit(lambda *a: D.interval_sensitivities(rhs, *a, SUBSTEPS, 5, loop))(x0, u0, u1,
                                                                                   s)
    for a, b in zip(end, (xs[-1], A[-1], B0[-1], B1[-1], S[-1])):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * max(1.0, float(jnp.abs(a).max())))
    np.testing.assert_array_equal(A[0], np.eye(nx))          # the first point is x0 itself
    z0 = jnp.concatenate([x0, u0, u1, jnp.array([s])])

    def point(z):
        return D.rk_foh_trajectory(rhs, z[:nx], z[nx:nx + nu], z[nx + nu:nx + 2 * nu], z[-1],
                                   SUBSTEPS, 5, loop)[mid]

    eps = 1e-6 * jnp.maximum(1.0, jnp.abs(z0))
    fd = jax.jit(jax.vmap(lambda e: point(z0 + e) - point(z0 - e)))(jnp.diag(eps)).T / (2 * eps)
    ad = jnp.concatenate([A[mid], B0[mid], B1[mid], S[mid][:, None]], axis=1)
    rel = float(jnp.linalg.norm(ad - fd) / jnp.linalg.norm(ad))
    assert rel < 1e-7, rel


def _eqn_count(jaxpr):
    """Equations of a jaxpr, counting those of every sub-jaxpr (loop bodies) once."""
    n = 0
    for eqn in jaxpr.eqns:
        n += 1
        for p in eqn.params.values():
            for sub in (p if isinstance(p, (tuple, list)) else (p,)):
                inner = getattr(sub, 'jaxpr', None)
                if inner is not None:
                    n += _eqn_count(getattr(inner, 'jaxpr', inner))
    return n


@pytest.mark.parametrize('order', [4, 5])
def test_stage_loop_is_the_unrolled_step_in_a_graph_a_stage_count_smaller(order):
    """The stages in a loop (``stage_loop``) give the unrolled scheme's end state and
    sensitivities on the biped (to rounding), from a traced graph of one right-hand side: at
    least (stages − 1) times fewer equations than the unrolled one."""
    model = load_robot('biped')
    rhs = D.make_rhs(model, SINE)
    x0, u0, u1, s = _interval_data(model, 3)

    def sens(loop):
        return jax.jit(lambda *a: D.interval_sensitivities(rhs, *a, SUBSTEPS, order, loop))(
            x0, u0, u1, s)
    for a, b in zip(sens(False), sens(True)):
        scale = max(1.0, float(jnp.abs(a).max()))
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * scale)
    stages = len(D.integrator.TABLEAUS[order]['c'])
    size = {loop: _eqn_count(jax.make_jaxpr(
        lambda *a: D.rk_foh(rhs, *a, SUBSTEPS, order, loop))(x0, u0, u1, s).jaxpr)
        for loop in (False, True)}
    assert size[True] * (stages - 1) < size[False], size


def test_integrator_exact_cases():
    # dx/dtau = s u(tau) with FOH u: RK4 integrates the linear-in-tau input exactly
    x1 = D.rk4_foh(lambda x, u: u, jnp.array([1.0]), jnp.array([2.0]), jnp.array([4.0]), 0.5, 3)
    assert float(x1[0]) == pytest.approx(1.0 + 0.5 * 3.0, abs=1e-14)
    # linear decay: RK4 error O(h^4)
    x1 = D.rk4_foh(lambda x, u: -x, jnp.array([1.0]), jnp.zeros(1), jnp.zeros(1), 1.0, 20)
    assert float(x1[0]) == pytest.approx(np.exp(-1.0), abs=1e-7)
    traj = D.rk4_foh_trajectory(lambda x, u: -x, jnp.array([1.0]), jnp.zeros(1), jnp.zeros(1),
                                1.0, 20)
    assert traj.shape == (21, 1)
    assert float(traj[0, 0]) == 1.0 and float(traj[-1, 0]) == pytest.approx(float(x1[0]))


@pytest.mark.parametrize('order, loop', [(4, False), (5, False), (4, True), (5, True)])
def test_integrator_order_of_accuracy(order, loop):
    """On dx/dτ = −x + τ² (FOH cannot hold τ², so the input enters through x), halving the
    step divides the end-point error by ~2^order: each tableau is the scheme it claims."""
    def rhs(x, u):
        return -x + u[0] * u[1]                 # u(τ) = (τ, τ): τ²

    def exact(t):
        return (2.0 - 2.0 * t + t * t) - np.exp(-t)   # x(0) = 1

    u0, u1 = jnp.zeros(2), jnp.ones(2)
    errs = [abs(float(D.rk_foh(rhs, jnp.array([1.0]), u0, u1, 1.0, n, order, loop)[0])
                - exact(1.0)) for n in (4, 8, 16)]
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > order - 0.3), rates
    assert np.all(rates < order + 0.7), rates


def test_unknown_integrator_order_is_a_clear_error():
    with pytest.raises(ValueError, match='order 3'):
        D.rk_foh(lambda x, u: -x, jnp.array([1.0]), jnp.zeros(1), jnp.zeros(1), 1.0, 2, 3)


def test_check_grads_dynamics():
    model = load_robot('monopod')
    x0, u0, _, _ = _interval_data(model, 8)
    f = jax.jit(lambda x, u: D.state_derivative(model, SINE, x, u))
    check_grads(f, (x0, u0), order=1, modes=('fwd', 'rev'))
    q = x0[:model.nq]
    Phi = jnp.array([[3.0, 10.0]])
    check_grads(jax.jit(lambda qq, vv: D.impact_map(model, SINE, qq, vv, Phi)),
                (q, x0[model.nq:]), order=1, modes=('fwd', 'rev'))


@pytest.mark.parametrize('name', ['half_cheetah'])
def test_schur_jvp_matches_plain_reference(name):
    """The custom JVP of the acceleration (reusing the Schur factor) against AD through the
    plain dense solve: values, first and second derivatives."""
    model = load_robot(name)
    x0, u0, _, _ = _interval_data(model, 9)

    def f(method):
        return lambda x, u: D.state_derivative(model, SINE, x, u, method=method)
    fast, plain = f('schur'), f('plain')
    d = jnp.asarray(np.random.default_rng(10).standard_normal(model.nx))

    def hvp(g):
        return jax.jvp(lambda x: jax.jvp(lambda y: g(y, u0), (x,), (d,))[1], (x0,), (d,))[1]

    @jax.jit
    def compute():
        out = {}
        for k, g in (('fast', fast), ('plain', plain)):
            out[k] = (g(x0, u0),) + tuple(jax.jacfwd(g, argnums=(0, 1))(x0, u0)) + (hvp(g),)
        out['rev'] = jax.jacrev(fast)(x0, u0)
        return out

    r = compute()
    for a, b, what in zip(r['fast'], r['plain'], ('value', 'd/dx', 'd/du', 'second order')):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9 * float(jnp.abs(b).max()),
                                   err_msg=what)
    np.testing.assert_allclose(r['rev'], r['plain'][1], rtol=1e-10,
                               atol=1e-9 * float(jnp.abs(r['plain'][1]).max()))
