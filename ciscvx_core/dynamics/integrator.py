"""Fixed-step explicit Runge–Kutta with first-order-hold controls on the normalized interval,
and the interval sensitivities by forward-mode AD through the integrator (Internal Numerical
Differentiation).

The right-hand side is generic: ``rhs(x, u) -> x_dot``; on an interval the integrator solves
``dx/dtau = s rhs(x, u(tau))``, ``tau in [0, 1]``, ``u(tau) = (1 - tau) u0 + tau u1`` (paper
eqs. 14-15 with an FOH basis). ``substeps`` and ``order`` are static Python ints. Two schemes
(Butcher tableaus in :data:`TABLEAUS`): ``order=4`` classical RK4 (4 stages), ``order=5`` the
fifth-order weights of Fehlberg's RK4(5) pair (6 stages; the paper's transcription uses an RKF
integrator), whose error on the biped's swing-leg intervals is ~20x smaller than RK4's at the
same 10 substeps (measured: 6e-5 vs 1.4e-3 scaled).

``stage_loop`` (static) chooses how a step's stages enter the traced graph: unrolled (one copy of
``rhs`` per stage) or in a ``lax.fori_loop`` whose body evaluates ``rhs`` once. The loop's graph
is about a stage count smaller, and so is its compile; the arithmetic is the same (stage ``i``
still adds ``(h a_ij) k_j`` in order, where the tableau's zeros add exact zeros), but XLA cannot
fuse across the stages: forward-mode sensitivities through the loop run longer on the biped
(``benchmarks/results/compile_profile.json``). ``transcription.kernels`` loops everywhere but in
the linearization's sensitivities of a robot of more than ``rk_stage_loop_links`` links.
"""
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax


_CLASSICAL = dict(c=(0.0, 0.5, 0.5, 1.0),
                  a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
                  b=(1 / 6, 1 / 3, 1 / 3, 1 / 6))
_FEHLBERG5 = dict(c=(0.0, 1 / 4, 3 / 8, 12 / 13, 1.0, 1 / 2),
                  a=((), (1 / 4,), (3 / 32, 9 / 32), (1932 / 2197, -7200 / 2197, 7296 / 2197),
                     (439 / 216, -8.0, 3680 / 513, -845 / 4104),
                     (-8 / 27, 2.0, -3544 / 2565, 1859 / 4104, -11 / 40)),
                  b=(16 / 135, 0.0, 6656 / 12825, 28561 / 56430, -9 / 50, 2 / 55))
TABLEAUS = {4: _CLASSICAL, 5: _FEHLBERG5}


def _tableau(order):
    try:
        return TABLEAUS[int(order)]
    except KeyError:
        raise ValueError(f'no Runge-Kutta scheme of order {order!r}; have {sorted(TABLEAUS)}') \
            from None


def _step(rhs, x, u0, u1, s, tau, h, order=4, stage_loop=False):
    """One explicit RK step of ``dx/dtau = s rhs(x, u(tau))`` from ``tau`` with step ``h``."""
    if stage_loop:
        return _step_loop(rhs, x, u0, u1, s, tau, h, order)
    tab = _tableau(order)

    def f(xx, tt):
        return s * rhs(xx, (1.0 - tt) * u0 + tt * u1)
    ks = []
    for c, a in zip(tab['c'], tab['a']):
        xi = x
        for aj, kj in zip(a, ks):
            if aj:
                xi = xi + (h * aj) * kj
        ks.append(f(xi, tau + c * h))
    return x + h * sum(b * k for b, k in zip(tab['b'], ks) if b)


def _step_loop(rhs, x, u0, u1, s, tau, h, order=4):
    """:func:`_step` with its stages in a ``lax.fori_loop`` (one ``rhs`` in the graph). A
    tableau whose stages read only the stage before (classical RK4) carries that stage and
    Σ b_j k_j, summed in stage order; a full one (RKF5) keeps every stage and forms
    Σ_j (h a_ij) k_j over them (the stages not yet computed are zero)."""
    tab = _tableau(order)
    n = len(tab['c'])
    ha = np.zeros((n, n))
    for i, a in enumerate(tab['a']):
        ha[i, :len(a)] = np.multiply(h, a)
    hc, b = jnp.asarray(np.multiply(h, tab['c'])), jnp.asarray(tab['b'])
    zero = jnp.zeros(jnp.shape(x), jnp.result_type(x, float))

    def k(i, xi):
        t = tau + hc[i]
        return s * rhs(xi, (1.0 - t) * u0 + t * u1)

    if not np.any(np.tril(ha, -2)):
        sub = jnp.asarray(np.concatenate([[0.0], np.diag(ha, -1)]))

        def stage(i, carry):
            k_prev, acc = carry
            ki = k(i, x + sub[i] * k_prev)
            return ki, acc + b[i] * ki
        _, acc = lax.fori_loop(0, n, stage, (zero, zero))
    else:
        full = jnp.asarray(ha)

        def stage(i, ks):
            return ks.at[i].set(k(i, x + jnp.tensordot(full[i], ks, axes=1)))
        ks = lax.fori_loop(0, n, stage, jnp.zeros((n,) + zero.shape, zero.dtype))
        acc = jnp.tensordot(b, ks, axes=1)
    return x + h * acc


def rk_foh(rhs, x0, u0, u1, s, substeps, order=4, stage_loop=False):
    """State at tau = 1, (nx,), after ``substeps`` RK steps of ``order`` from ``x0`` (nx,)."""
    h = 1.0 / substeps

    def body(i, x):
        return _step(rhs, x, u0, u1, s, i * h, h, order, stage_loop)
    return lax.fori_loop(0, substeps, body, x0)


def rk_foh_trajectory(rhs, x0, u0, u1, s, substeps, order=4, stage_loop=False):
    """All substep states, (substeps + 1, nx), the first being ``x0``."""
    h = 1.0 / substeps

    def body(x, i):
        x1 = _step(rhs, x, u0, u1, s, i * h, h, order, stage_loop)
        return x1, x1
    _, xs = lax.scan(body, x0, jnp.arange(substeps))
    return jnp.concatenate([x0[None], xs], axis=0)


def rk4_foh(rhs, x0, u0, u1, s, substeps):
    """:func:`rk_foh` with classical RK4."""
    return rk_foh(rhs, x0, u0, u1, s, substeps, 4)


def rk4_foh_trajectory(rhs, x0, u0, u1, s, substeps):
    """:func:`rk_foh_trajectory` with classical RK4."""
    return rk_foh_trajectory(rhs, x0, u0, u1, s, substeps, 4)


def _sensitivities(flow, x0, u0, u1, s):
    """``flow(x0, u0, u1, s)`` (an array of states, the last axis x's) and its Jacobians with
    respect to the four arguments, by ``jax.jacfwd``."""
    def f(x0_, u0_, u1_, s_):
        xs = flow(x0_, u0_, u1_, s_)
        return xs, xs
    (A, B0, B1, S), xs = jax.jacfwd(f, argnums=(0, 1, 2, 3), has_aux=True)(
        x0, u0, u1, jnp.asarray(s, dtype=jnp.result_type(float)))
    return xs, A, B0, B1, S


def interval_sensitivities(rhs, x0, u0, u1, s, substeps, order=4, stage_loop=False):
    """``(x1, A, B0, B1, S)``: the end state (nx,) and its Jacobians with respect to x0
    (nx, nx), u0 (nx, nu), u1 (nx, nu) and the dilation s (nx,), by ``jax.jacfwd``."""
    def flow(x0_, u0_, u1_, s_):
        return rk_foh(rhs, x0_, u0_, u1_, s_, substeps, order, stage_loop)
    return _sensitivities(flow, x0, u0, u1, s)


def trajectory_sensitivities(rhs, x0, u0, u1, s, substeps, order=4, stage_loop=False):
    """``(xs, A, B0, B1, S)``: every substep state ``xs (substeps + 1, nx)`` (the first being
    ``x0``, as :func:`rk_foh_trajectory`) and its Jacobians with respect to x0
    ``(substeps + 1, nx, nx)``, u0 and u1 ``(substeps + 1, nx, nu)`` and the dilation s
    ``(substeps + 1, nx)``, by ``jax.jacfwd``. Forward mode carries the tangents through every
    step anyway, so over :func:`interval_sensitivities` (the last entry of each) the points'
    Jacobians cost their storage only."""
    def flow(x0_, u0_, u1_, s_):
        return rk_foh_trajectory(rhs, x0_, u0_, u1_, s_, substeps, order, stage_loop)
    return _sensitivities(flow, x0, u0, u1, s)
