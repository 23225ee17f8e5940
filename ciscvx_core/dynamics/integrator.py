"""Fixed-step RK4 with first-order-hold controls on the normalized interval, and the interval
sensitivities by forward-mode AD through the integrator (Internal Numerical Differentiation).

The right-hand side is generic: ``rhs(x, u) -> x_dot``; on an interval the integrator solves
``dx/dtau = s rhs(x, u(tau))``, ``tau in [0, 1]``, ``u(tau) = (1 - tau) u0 + tau u1`` (paper
eqs. 14-15 with an FOH basis). ``substeps`` is a static Python int.
"""
import jax
import jax.numpy as jnp
from jax import lax


def _step(rhs, x, u0, u1, s, tau, h):
    def f(xx, tt):
        return s * rhs(xx, (1.0 - tt) * u0 + tt * u1)
    k1 = f(x, tau)
    k2 = f(x + 0.5 * h * k1, tau + 0.5 * h)
    k3 = f(x + 0.5 * h * k2, tau + 0.5 * h)
    k4 = f(x + h * k3, tau + h)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_foh(rhs, x0, u0, u1, s, substeps):
    """State at tau = 1, (nx,), after ``substeps`` RK4 steps from ``x0`` (nx,)."""
    h = 1.0 / substeps

    def body(i, x):
        return _step(rhs, x, u0, u1, s, i * h, h)
    return lax.fori_loop(0, substeps, body, x0)


def rk4_foh_trajectory(rhs, x0, u0, u1, s, substeps):
    """All substep states, (substeps + 1, nx), the first being ``x0``."""
    h = 1.0 / substeps

    def body(x, i):
        x1 = _step(rhs, x, u0, u1, s, i * h, h)
        return x1, x1
    _, xs = lax.scan(body, x0, jnp.arange(substeps))
    return jnp.concatenate([x0[None], xs], axis=0)


def interval_sensitivities(rhs, x0, u0, u1, s, substeps):
    """``(x1, A, B0, B1, S)``: the end state (nx,) and its Jacobians with respect to x0
    (nx, nx), u0 (nx, nu), u1 (nx, nu) and the dilation s (nx,), by ``jax.jacfwd``."""
    def f(x0_, u0_, u1_, s_):
        x1 = rk4_foh(rhs, x0_, u0_, u1_, s_, substeps)
        return x1, x1
    (A, B0, B1, S), x1 = jax.jacfwd(f, argnums=(0, 1, 2, 3), has_aux=True)(
        x0, u0, u1, jnp.asarray(s, dtype=jnp.result_type(float)))
    return x1, A, B0, B1, S
