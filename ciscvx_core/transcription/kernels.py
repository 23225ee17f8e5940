"""The compiled (jitted) kernels of a transcription, shared by every task of the same structure.

A kernel set is keyed by what changes the computation graph — the robot model, the substep
counts and the smoothing widths — while everything a goal changes (the terrain, the nominal
interval length, the goal values and which coordinates are fixed) and whether the refinement's
stance rows are on enters as traced arguments (``params``). So the planner compiles once per
robot (or loads from JAX's persistent cache) and every later goal, on either terrain kind, in
Algorithm 1 or in the refinement, runs without compiling.

One kernel set serves both terrain kinds: every kind of ``dynamics.terrain`` is a sinusoid of its
parameters (:func:`terrain_params`; flat ground has amplitude 0, where ``0 · sin(kx) = 0`` and
every derivative of the height is an exact zero, so the values and Jacobians are flat ground's).
"""
import threading
from dataclasses import dataclass, replace
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .. import dynamics as dyn
from ..dynamics.integrator import (interval_sensitivities, rk_foh_trajectory,
                                   trajectory_sensitivities)
from . import nodes
from .augmented import (N_CC, AugmentedLayout, augmented_rhs, interval_integrands,
                        swing_node_rows)


#: the surface the kernels are traced for: a sinusoid of traced amplitude and wavelength
SURFACE = 'sinusoid'


@dataclass(frozen=True)
class TracedTerrain:
    """Terrain with traced parameters (``kind`` stays static); duck-types ``dynamics.Terrain``."""

    kind: str
    amplitude: object
    wavelength: object


def terrain_params(terrain):
    """``{'amplitude', 'wavelength'}`` of ``terrain`` (a ``dynamics.Terrain``) as the kernels'
    sinusoid: its own for ``sinusoid``, amplitude 0 for ``flat`` (whatever it carries)."""
    amplitude = float(terrain.amplitude) if terrain.kind == SURFACE else 0.0
    return dict(amplitude=amplitude, wavelength=float(terrain.wavelength))


def _bind(model, sc, params):
    """The traced terrain and scales of ``params``: t_nominal and, when the swing-clearance
    state exists (``sc.swing``, structural), its clearance and speed (a goal may change them
    without a recompile)."""
    terrain = TracedTerrain(SURFACE, params['amplitude'], params['wavelength'])
    traced = dict(t_nominal=params['t_nominal'])
    if sc.swing:
        traced.update(swing_clearance=params['swing_clearance'],
                      swing_speed=params['swing_speed'])
    return terrain, replace(sc, **traced)


def _foh_points(u0, u1, substeps):
    """The first-order-hold controls at the RK substep instants, ``(substeps + 1, nu)``."""
    tau = jnp.linspace(0.0, 1.0, substeps + 1)[:, None]
    return (1.0 - tau) * u0 + tau * u1


def _group(value, *jac):
    """One group's entry of :func:`linearize_all`: its value and its terms' Jacobians in term
    order (a pytree of string keys only, so it sorts under jit)."""
    return {'value': value, 'jac': tuple(jac)}


def linearize_all(model, sc, substeps, order, stage_loop, cc_average, weight_lambda,
                  lambda_switch, endpoints, stance_substeps, params, modes, Xm, Xp, U, S, Phi,
                  Gam, delta):
    """Values and Jacobians of every nonconvex constraint of (17) at one iterate.

    The math is written for one interval / one node (``augmented.py``, ``nodes.py``) and vmapped
    here, in one place; this is the single jit boundary of an SCP iteration ("linearize all
    intervals"). Shapes: ``Xm, Xp (N, nx̃)``, ``U (N−1, 2, nu)``, ``S (N−1,)``,
    ``Phi (N, nc, 2)``, ``Gam (N, nc)``; ``delta`` scalar; ``modes`` the traced arrays of the
    problem's variant (``modes.ModeFix.kernel_arrays``: ``branch (N−1, 3 nc)`` of ``psi``,
    ``stance_mask (N−1, nc)``). Returns ``{group: {'value': (K, r), 'jac': (J₀, J₁, …)}}`` for
    the linearized groups of ``problem.py``, ``J_t (K, r, w_t)`` the Jacobian of the group's
    term t (``problem.py`` adds the constant ones). ``cc_average``: the
    integral cross-complementarity compares interval averages (see ``nodes.psi``);
    ``weight_lambda`` weights its ∫|λ|~ argument (switched on late in the homotopy when
    ``lambda_switch`` > 0, see ``nodes.psi``). ``'stance'``: the mode-fixed stance rows
    (``nodes.stance_rows``) at every RK point, masked by ``modes['stance_mask']``, computed when
    the traced ``params['stance']`` is 1 (the refinement) and zeros of the same shapes when it
    is 0 (Algorithm 1, whose problem has no stance group): a ``lax.cond``, so one compiled
    kernel serves both and Algorithm 1 does not pay for the rows; ``stance_substeps``: the RK
    substeps of the integration those points come from. At the dynamics' own ``substeps`` (the
    default) the points are those of the dynamics' integration, and their Jacobians come from
    its forward-mode pass (``trajectory_sensitivities``), chained through the rows by one JVP
    per column (``stance_from_points``): the interval is integrated once per call. A finer
    count integrates each interval again for the rows (``stance_fn``), and so holds them
    between the dynamics' substep points too.
    """
    terrain, sc = _bind(model, sc, params)
    nq, nx, nc = model.nq, model.nx, model.n_contacts
    aug = AugmentedLayout(nq, nc, sc.swing)
    rhs = partial(augmented_rhs, model, terrain, sc)

    # the stance rows sit on the dynamics' own substep points, whose Jacobians come from the
    # dynamics' pass, unless refine_substeps asks for a finer integration of their own
    shared = stance_substeps == substeps
    if shared:
        def one_interval(x0, u0, u1, s):
            return trajectory_sensitivities(rhs, x0, u0, u1, s, substeps, order, stage_loop)

        pts = jax.vmap(one_interval)(Xp[:-1], U[:, 0], U[:, 1], S)   # (K, P, ...) each
        x1, A, B0, B1, Sv = (a[:, -1] for a in pts)
    else:
        def one_interval(x0, u0, u1, s):
            return interval_sensitivities(rhs, x0, u0, u1, s, substeps, order, stage_loop)

        x1, A, B0, B1, Sv = jax.vmap(one_interval)(Xp[:-1], U[:, 0], U[:, 1], S)
    out = {'dynamics': _group(Xm[1:] - x1, -A, -jnp.concatenate([B0, B1], axis=-1),
                              -Sv[..., None])}

    def impact(xm, vp, phi):
        return nodes.impact_residual(model, terrain, xm, vp, phi)

    def theta(xm, vp, phi, gam):
        return nodes.theta(model, terrain, sc, xm, vp, phi, gam, delta)

    xm, vp = Xm[:, :nx], Xp[:, nq:nx]
    jimp = jax.vmap(jax.jacfwd(impact, argnums=(0, 1, 2)))(xm, vp, Phi)
    out['impact'] = _group(jax.vmap(impact)(xm, vp, Phi), jimp[0], jimp[1],
                           jimp[2].reshape(jimp[2].shape[:2] + (2 * nc,)))
    jth = jax.vmap(jax.jacfwd(theta, argnums=(0, 1, 2, 3)))(xm, vp, Phi, Gam)
    out['theta'] = _group(jax.vmap(theta)(xm, vp, Phi, Gam), jth[0], jth[1],
                          jth[2].reshape(jth[2].shape[:2] + (2 * nc,)), jth[3])

    def psi(y_next, y_start, s, branch):
        scale = sc.t_nominal / s if cc_average else 1.0
        return nodes.psi(nc, y_next, y_start, delta, scale, weight_lambda, lambda_switch,
                         branch, params['cc_eps'])

    yn, ys, br = Xm[1:, aug.cc], Xp[:-1, aug.cc], modes['branch']
    jpsi = jax.vmap(jax.jacfwd(psi, argnums=(0, 1, 2)))(yn, ys, S, br)
    out['psi'] = _group(jax.vmap(psi)(yn, ys, S, br), jpsi[0], jpsi[1], jpsi[2][..., None])

    if endpoints:
        nu = U.shape[-1]
        w = nodes.lambda_weight(delta, weight_lambda, lambda_switch)
        all_pairs = nodes.endpoint_pair_count(endpoints) == 3

        def ends(xs, u01, xe):
            u = u01.reshape(2, nu)
            c0 = interval_integrands(model, terrain, sc, xs, u[0])[:N_CC * nc]
            c1 = interval_integrands(model, terrain, sc, xe, u[1])[:N_CC * nc]
            return nodes.endpoint_pairs(c0, c1, delta, w, all_pairs)

        xs_, u01_, xe_ = Xp[:-1, :nx], U.reshape(U.shape[0], 2 * nu), Xm[1:, :nx]
        jen = jax.vmap(jax.jacfwd(ends, argnums=(0, 1, 2)))(xs_, u01_, xe_)
        out['endpoints'] = _group(jax.vmap(ends)(xs_, u01_, xe_), *jen)

    if sc.swing:
        def swing_ends(xs, xe):
            return jnp.concatenate([swing_node_rows(model, terrain, sc, xs),
                                    swing_node_rows(model, terrain, sc, xe)])

        xs_, xe_ = Xp[:-1, :nx], Xm[1:, :nx]
        jsw = jax.vmap(jax.jacfwd(swing_ends, argnums=(0, 1)))(xs_, xe_)
        out['swing'] = _group(jax.vmap(swing_ends)(xs_, xe_), *jsw)

    h_f = sc.smooth * sc.force

    def physical_rhs(x, u):          # y never feeds back: integrate (q, v) alone
        return dyn.state_derivative(model, terrain, x, u)

    def lam_sd(x, u):
        _, phi, gamma = dyn.split_control(model, u)
        ck = dyn.contact_kinematics(model, terrain, x[:nq], x[nq:nx])
        return (dyn.lambda_c(ck.vt, phi[:, 0], gamma, h_f) / sc.velocity, ck.sd / sc.length)

    def rows_at(xs, us, mask):         # xs (P, nx), us (P, nu): the rows of one interval
        lam, sd = jax.vmap(lam_sd)(xs, us)                                  # 2 × (P, nc)
        return nodes.stance_rows(lam, sd, mask, params['stance_eps'], params['stance_lift'])

    def stance_fn(x0, u01, s, mask):
        u = u01.reshape(2, -1)
        xs = rk_foh_trajectory(physical_rhs, x0, u[0], u[1], s, stance_substeps, order, True)
        return rows_at(xs, _foh_points(u[0], u[1], stance_substeps), mask)

    def stance_group(xs_, u01_, S_, mask):
        if shared:
            return stance_from_points(u01_, mask)
        jst = jax.vmap(jax.jacfwd(stance_fn, argnums=(0, 1, 2)))(xs_, u01_, S_, mask)
        return _group(jax.vmap(stance_fn)(xs_, u01_, S_, mask), jst[0], jst[1],
                      jst[2][..., None])

    def stance_from_points(u01_, mask):
        # chain rule through the dynamics' points: d rows = (∂rows/∂x_p) dx_p + (∂rows/∂u_p)
        # du_p, with dx_p = [A_p B0_p B1_p S_p] d(x0, u0, u1, s) (physical rows and x0 columns;
        # y never feeds back) and the FOH du_p = (1 − τ_p) du0 + τ_p du1
        xs, A_p, B0_p, B1_p, S_p = pts
        nu = u01_.shape[1] // 2
        tx = jnp.concatenate([A_p[..., :nx, :nx], B0_p[..., :nx, :], B1_p[..., :nx, :],
                              S_p[..., :nx, None]], axis=-1)          # (K, P, nx, w)
        tau = jnp.linspace(0.0, 1.0, substeps + 1)[:, None, None]
        eye = jnp.eye(nu)
        tu = jnp.concatenate([jnp.zeros((substeps + 1, nu, nx)), (1.0 - tau) * eye, tau * eye,
                              jnp.zeros((substeps + 1, nu, 1))], axis=-1)  # (P, nu, w)
        us = jax.vmap(lambda u: _foh_points(u[:nu], u[nu:], substeps))(u01_)   # (K, P, nu)

        def one(x, u, m, t):
            value, push = jax.linearize(lambda a, b: rows_at(a, b, m), x[:, :nx], u)
            return value, jax.vmap(push, in_axes=(-1, -1), out_axes=-1)(t, tu)
        value, jac = jax.vmap(one)(xs, us, mask, tx)                 # (K, r), (K, r, w)
        return _group(value, jac[..., :nx], jac[..., nx:nx + 2 * nu], jac[..., -1:])

    def no_stance(xs_, u01_, S_, mask):
        K, rows = S_.shape[0], stance_row_count(nc, stance_substeps)
        z = jnp.zeros((K, rows), dtype=xs_.dtype)
        return _group(z, jnp.zeros((K, rows, xs_.shape[1]), xs_.dtype),
                      jnp.zeros((K, rows, u01_.shape[1]), xs_.dtype),
                      jnp.zeros((K, rows, 1), xs_.dtype))

    ops = (Xp[:-1, :nx], U.reshape(U.shape[0], -1), S, modes['stance_mask'])
    out['stance'] = jax.lax.cond(params['stance'] > 0.5, stance_group, no_stance, *ops)

    def goal_fn(x):
        return nodes.goal_residual(model, x, params['goal_q'], params['mask_q'],
                                   params['goal_v'], params['mask_v'])
    out['goal'] = _group(goal_fn(Xp[-1, :nx])[None], jax.jacfwd(goal_fn)(Xp[-1, :nx])[None])
    return out


def stance_row_count(nc, stance_substeps):
    """Rows of the stance group per interval: 3 per contact and RK point (``nodes.stance_rows``
    on the ``stance_substeps + 1`` points)."""
    return 3 * (int(stance_substeps) + 1) * int(nc)


def aux_increments(dense_fn, nx, params, X0, U, S):
    """Auxiliary-state increments of each interval from zero, ``(N−1, ny)`` (initial guess),
    from the compiled ``dense`` kernel: no right-hand side reads y, so the trajectory from
    ``y = 0`` ends at the increments (one compile fewer than a kernel of their own)."""
    X0 = np.array(X0, dtype=float)
    X0[:, nx:] = 0.0
    xs, _ = dense_fn(params, X0, U, S)
    return np.asarray(xs)[:, -1, nx:]


def dense(model, sc, substeps, order, params, X0, U, S):
    """Every substep state of each interval ``(N−1, substeps+1, nx̃)`` and the FOH controls at
    the same instants ``(N−1, substeps+1, nu)``, with the RK scheme of ``order``."""
    terrain, sc = _bind(model, sc, params)
    rhs = partial(augmented_rhs, model, terrain, sc)

    def one(x0, u0, u1, s):
        return (rk_foh_trajectory(rhs, x0, u0, u1, s, substeps, order, True),
                _foh_points(u0, u1, substeps))
    return jax.vmap(one)(X0, U[:, 0], U[:, 1], S)


def pointwise(model, sc, seg_local, params, q, v, u):
    """Outputs at many points, ``q, v (M, nq)``, ``u (M, nu)``: MuJoCo qpos/qvel/qacc, signed
    distances, contact points and tangential velocities, whole-body COM and link segments
    (``seg_local (links, 2, 2)``: two points per link in its COM frame, for drawing)."""
    terrain, sc = _bind(model, sc, params)
    mass = model.link_mass / model.link_mass.sum()

    def point(qi, vi, ui):
        qpos, qvel = dyn.to_mujoco(model, qi, vi)
        vdot = dyn.accelerations(model, terrain, qi, vi, ui)
        ck = dyn.contact_kinematics(model, terrain, qi, vi)
        pose = qi.reshape(-1, 3)
        com = mass @ pose[:, :2]
        c, s_ = jnp.cos(pose[:, 2]), jnp.sin(pose[:, 2])
        R = jnp.stack([jnp.stack([c, s_], -1), jnp.stack([-s_, c], -1)], -2)   # (links, 2, 2)
        seg = pose[:, None, :2] + jnp.einsum('lij,lkj->lki', R, seg_local)
        return (qpos, qvel, dyn.qacc_to_mujoco(model, qi, vi, vdot), ck.sd, ck.p, ck.vt, com,
                seg)
    return jax.vmap(point)(q, v, u)


def verification_points(model, sc, params, X, U):
    """Per point of a dense grid ``X (..., nx̃)``, ``U (..., nu)``: joint drift, sd, φⁿ, λ, γ,
    ρ, the friction-cone margin |φᵗ| − μφⁿ and the tangential velocity vᵗ (each ``(..., nc)``
    or scalar)."""
    terrain, sc = _bind(model, sc, params)
    nq, nx = model.nq, model.nx
    h_f = sc.smooth * sc.force

    def point(x, u):
        q, v = x[:nq], x[nq:nx]
        _, phi, gamma = dyn.split_control(model, u)
        ck = dyn.contact_kinematics(model, terrain, q, v)
        lam = dyn.lambda_c(ck.vt, phi[:, 0], gamma, h_f)
        rho = dyn.rho_c(phi[:, 0], phi[:, 1], model.mu, h_f)
        drift = (jnp.max(jnp.abs(dyn.joint_constraints(model, q))) if model.n_joints
                 else jnp.zeros(()))
        cone = jnp.abs(phi[:, 0]) - model.mu * phi[:, 1]
        return drift, ck.sd, phi[:, 1], lam, gamma, rho, cone, ck.vt
    flat = X.reshape((-1, X.shape[-1])), U.reshape((-1, U.shape[-1]))
    out = jax.vmap(point)(*flat)
    return tuple(o.reshape(X.shape[:-1] + o.shape[1:]) for o in out)


@dataclass(frozen=True, eq=False)
class Kernels:
    linearize: object
    aux_increments: object
    dense: object
    dense_verify: object
    pointwise: object
    verification_points: object


_CACHE = {}
_LOCK = threading.Lock()


def link_segment_points(model):
    """Two drawing points per link in its COM frame ``(links, 2, 2)``: the farthest pair among
    its joint anchors and contact points (the COM and one point for a leaf link)."""
    segs = []
    for link in range(model.n_links):
        pts = [model.joint_anchor_child[j] for j in range(model.n_joints)
               if model.joint_child[j] == link]
        pts += [model.joint_anchor_parent[j] for j in range(model.n_joints)
                if model.joint_parent[j] == link]
        pts += [model.contact_local_com[i] for i in range(model.n_contacts)
                if model.contact_link[i] == link]
        pts = [np.asarray(p, dtype=float) for p in pts] or [np.zeros(2)]
        if len(pts) == 1:
            pts.append(-pts[0] if np.any(pts[0]) else np.array([0.05, 0.0]))
        best = max(((a, b) for a in pts for b in pts), key=lambda ab: np.sum((ab[0] - ab[1]) ** 2))
        segs.append(np.stack(best))
    return np.array(segs)


def kernels_for(model, sc, substeps, verify_substeps, cc_average=True, weight_lambda=1.0,
                lambda_switch=0.0, endpoints=0, order=4, stance_substeps=0, stage_loop=False):
    """The jitted kernels for this structure, built once per process (thread-safe), for either
    terrain kind (:data:`SURFACE`) and for Algorithm 1 and the refinement alike.

    ``order``: the RK scheme of the transcription (``dynamics.integrator``); the verification
    re-integrates with classical RK4 on ``verify_substeps`` whatever it is (an independent
    reference). ``stance_substeps``: the RK substeps of the stance rows' points (0: ``substeps``).
    ``stage_loop``: the interval sensitivities of the linearization run their RK stages in a
    loop too (``dynamics.integrator``): the smallest graph and compile, but slower calls on the
    larger robots (``problem.stage_loop`` picks it by the robot's link count). Every other
    integration here (the finer stance rows', the plan's and the verification's) always loops:
    none of them is on Algorithm 1's path, where a call's time counts every iteration.
    """
    stance_substeps = int(stance_substeps) or int(substeps)
    # sc.swing (the swing-clearance state) changes the graph; its h and v̄ are traced params
    key = (id(model), sc.length, sc.smooth, sc.smooth_velocity, sc.ramp, bool(sc.swing),
           int(substeps), int(verify_substeps), bool(cc_average), float(weight_lambda),
           float(lambda_switch), int(endpoints), int(order), stance_substeps, bool(stage_loop))
    with _LOCK:
        k = _CACHE.get(key)
        if k is None:
            args, loop = (model, sc), bool(stage_loop)
            dense_fn = jax.jit(partial(dense, *args, int(substeps), int(order)))
            k = Kernels(
                linearize=jax.jit(partial(linearize_all, *args, int(substeps), int(order), loop,
                                          bool(cc_average), float(weight_lambda),
                                          float(lambda_switch), int(endpoints),
                                          stance_substeps)),
                aux_increments=partial(aux_increments, dense_fn, int(model.nx)),
                dense=dense_fn,
                dense_verify=jax.jit(partial(dense, *args, int(verify_substeps), 4)),
                pointwise=jax.jit(partial(pointwise, *args, link_segment_points(model))),
                verification_points=jax.jit(partial(verification_points, *args)))
            _CACHE[key] = (model, k)   # keep the model alive so its id stays unique
        else:
            k = k[1]
    return k
