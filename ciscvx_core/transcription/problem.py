"""Problem (17) transcribed for the prox-linear SCP: variables, constraint groups, linearization.

Decision variables (physical units; the layout carries the affine scaling of Sec. VI):

==========  ===================  ================================================================
block       shape                meaning
==========  ===================  ================================================================
``Xm``      (N, nx̃)              pre-impact augmented states x̃ₖ⁻ = (qₖ⁻, vₖ⁻, yₖ⁻)
``Xp``      (N, nx̃)              post-impact augmented states x̃ₖ⁺
``U``       (N−1, 2, nu)         first-order-hold control at the start/end of each interval
                                 (C¹ inside an interval, free to jump at nodes)
``S``       (N−1,)               dilation s = dt/dτ per interval (= interval duration, s)
``Phi``     (N, nc, 2)           contact impulses (tangential, normal) at the nodes
``Gam``     (N, nc)              impulse friction multipliers Γ
==========  ===================  ================================================================

Constraint groups and the equation each implements:

* ``dynamics``   (17b) x̃ₖ₊₁⁻ = F̃(x̃ₖ⁺, Uₖ, Sₖ), multiple shooting, linearized, ℓ1-penalized
* ``impact``     (17e) velocity part of G̃: v⁺ from the impact map (6a), linearized, penalized
* ``continuity`` (17e) pose and auxiliary-state continuity across a node (linear, hard)
* ``theta``      (17f) Θ^δ: (6b)–(6e) relaxed by (16), linearized, penalized
* ``psi``        (17c) integral cross-complementarity (11) relaxed by (16), linearized, penalized
* ``cc_nonneg``  (16)  the integrals of each complementarity pair are ≥ 0 (linear, hard)
* ``path``       (13)  Δyᵍ ≤ ε per interval (linear, hard): penetration, joint limits and, with
  ``swing_clearance`` > 0, the minimum swing clearance (``augmented.swing_integrand``)
* ``swing``      with ``swing_clearance`` > 0: the clearance at both ends of each interval
  (``augmented.swing_node_rows``, linearized, penalized)
* ``start_impulse`` with ``start_no_impulse`` and a start at rest: the first node's impulses
  and impulse multipliers are zero (the solution of (6) at v⁻ = 0; linear, hard)
* ``initial``, ``goal`` (17g) boundary states; the goal is given in MuJoCo qpos (nonlinear in
  maximal coordinates), so it is linearized and penalized
* ``horizon``    final-time bounds Σ Sₖ ∈ [t_min, t_max] (linear, hard)
* ``friction_u``, ``friction_impulse`` — friction cones (SOC, hard); bounds: torque limits
  (ctrlrange × gear), γ ≥ 0, Γ ≥ 0, φⁿ ≥ 0, Sₖ ∈ 𝒮 (17d)

Objective (17a): cumulative squared joint torques via the cost state, plus an optional final-time
term.
"""
import time

import jax
import numpy as np

from .. import dynamics as dyn
from ..canonical import (Block, Bounds, ConvexSubproblem, GroupData, LinearEquality,
                         LinearInequality, LinearizedEquality, LinearizedInequality, Objective,
                         SecondOrderCone, SubproblemSettings, VariableLayout)
from ..scp import Linearization
from .augmented import N_CC, AugmentedLayout
from .kernels import kernels_for, stance_row_count, terrain_params
from .modes import ModeFix
from .nodes import (PSI_ROWS, THETA_NONPENETRATION, THETA_ROWS, endpoint_pair_count,
                    theta_rows)
from .scales import task_scales
from .sparsity import group_patterns, with_patterns


def stage_loop(model, settings):
    """Whether the linearization's interval sensitivities loop their RK stages
    (``kernels.kernels_for``): on a robot of at most ``rk_stage_loop_links`` links (0: never).
    Measured in ``benchmarks/compile_profile.py``: looped, the linearization compiles in about
    half the time; the monopod (2 links) then runs each call as fast, the biped (5 links) slower,
    and that call is paid on every SCP iteration."""
    return 0 < int(model.n_links) <= int(settings.rk_stage_loop_links)


class CitoProblem:
    """Problem (17) for one robot, terrain and task; implements ``scp.ScpProblem``.

    Built once per (robot, task structure): the layout, the constraint groups and their fixed
    sparsity pattern, the jitted linearization. ``settings`` is a ``SolverSettings``.

    ``modes``: None for Algorithm 1's problem; a ``modes.ModeFix`` for the mode-fixed
    refinement's variant, which adds the stance rows (``nodes.stance_rows``) and fixes the
    pairs of Ψ on the sides it names (``ModeFix.free``: the stance rows' structure, no mode
    fixed). The variant's arrays are traced arguments of the shared compiled linearization, so
    every fix of one structure runs on one kernel set. Nothing changes ``params`` or ``modes``
    after construction; a new fix is a new problem.
    """

    def __init__(self, model, task, settings, modes=None):
        self.model, self.task, self.settings = model, task, settings
        self.terrain = task.terrain
        N = self.N = int(settings.nodes)
        nq, nx, nc, nu = model.nq, model.nx, model.n_contacts, model.nu
        self.scales = sc = task_scales(model, task, N, smooth=settings.smooth,
                                       smooth_velocity=settings.smooth_velocity,
                                       ramp=settings.ramp,
                                       swing_clearance=settings.swing_clearance,
                                       swing_speed=settings.swing_speed)
        self.aug = aug = AugmentedLayout(nq, nc, sc.swing)
        nxt = aug.nxt
        self.x_init = np.concatenate(dyn.from_mujoco(model, task.initial_qpos,
                                                     task.initial_qvel)).astype(float)
        mask_q = (~np.isnan(task.goal_qpos)).astype(float)
        mask_v = (~np.isnan(task.goal_qvel)).astype(float)
        self.stance = modes is not None
        self.params = dict(**terrain_params(task.terrain),
                           t_nominal=float(sc.t_nominal),
                           goal_q=np.nan_to_num(task.goal_qpos), mask_q=mask_q,
                           goal_v=np.nan_to_num(task.goal_qvel), mask_v=mask_v,
                           cc_eps=float(settings.eps_path),
                           stance_eps=float(settings.refine_slip),
                           stance_lift=float(settings.refine_lift),
                           stance=float(self.stance))     # traced switch of the stance rows
        if sc.swing:       # traced values of the swing-clearance state (kernels._bind)
            self.params.update(swing_clearance=float(sc.swing_clearance),
                               swing_speed=float(sc.swing_speed))
        # Sec. VI's start, at rest: no impulse at the first node (``start_no_impulse``)
        self.start_at_rest = bool(settings.start_no_impulse) and not np.any(
            np.asarray(task.initial_qvel, dtype=float))
        self.modes = ModeFix.free(N - 1, nc) if modes is None else modes
        if self.modes.contact.shape != (N - 1, nc):
            raise ValueError(f'modes are of {self.modes.contact.shape} (interval, contact), '
                             f'the problem has {(N - 1, nc)}')
        self._mode_arrays = self.modes.kernel_arrays()
        self.stance_substeps = int(settings.refine_substeps or settings.substeps)

        # --- variable scaling (Sec. VI): physical = scale * scaled
        ang = np.tile([sc.length, sc.length, 1.0], model.n_links)
        vel = np.tile([sc.velocity, sc.velocity, sc.angular_velocity], model.n_links)
        y_interval = np.ones(aug.ny)
        self.xt_row_scale = 1.0 / np.concatenate([ang, vel, y_interval])
        x_scale = np.concatenate([ang, vel, y_interval * max(N - 1, 1)])
        tau_s, _ = sc.torque, None
        u_scale = np.concatenate([tau_s, np.tile([sc.force, sc.force], nc),
                                  np.full(nc, sc.velocity)])
        blocks = [Block('Xm', (N, nxt), x_scale), Block('Xp', (N, nxt), x_scale),
                  Block('U', (N - 1, 2, nu), np.broadcast_to(u_scale, (2, nu))),
                  Block('S', (N - 1,), sc.t_nominal),
                  Block('Phi', (N, nc, 2), sc.impulse), Block('Gam', (N, nc), sc.velocity)]
        self.layout = layout = VariableLayout(tuple(blocks))
        iXm, iXp = layout.index('Xm'), layout.index('Xp')
        iU, iS = layout.index('U'), layout.index('S')
        iPhi, iGam = layout.index('Phi'), layout.index('Gam')
        self.idx = dict(Xm=iXm, Xp=iXp, U=iU, S=iS, Phi=iPhi, Gam=iGam)

        groups, const = [], {}
        # (17b) multiple shooting
        groups.append(LinearizedEquality(
            'dynamics', N - 1, nxt,
            (iXp[:-1], iU.reshape(N - 1, 2 * nu), iS[:, None], iXm[1:]),
            row_scale=self.xt_row_scale))
        const['dynamics'] = {3: np.broadcast_to(np.eye(nxt), (N - 1, nxt, nxt))}
        # (17e) impact map, velocity part
        groups.append(LinearizedEquality(
            'impact', N, nq, (iXm[:, :nx], iXp[:, nq:nx], iPhi.reshape(N, 2 * nc)),
            row_scale=1.0 / vel))
        # (17e) continuity of pose and aux states across a node
        keep = np.concatenate([np.arange(nq), np.arange(nx, nxt)])
        eye = np.eye(keep.size)
        groups.append(LinearEquality(
            'continuity', N, keep.size, (iXp[:, keep], iXm[:, keep]),
            row_scale=1.0 / np.concatenate([ang, x_scale[nx:]]),
            data=GroupData(value=None, jac={0: np.broadcast_to(eye, (N,) + eye.shape),
                                            1: np.broadcast_to(-eye, (N,) + eye.shape)})))
        # (17f) impact complementarity
        groups.append(LinearizedInequality(
            'theta', N, THETA_ROWS * nc,
            (iXm[:, :nx], iXp[:, nq:nx], iPhi.reshape(N, 2 * nc), iGam),
            row_scale=settings.row_scale_complementarity))
        # (17c) integral cross-complementarity, and (16) nonnegativity of each integral
        ncc = N_CC * nc
        groups.append(LinearizedInequality('psi', N - 1, PSI_ROWS * nc,
                                           (iXm[1:, aug.cc], iXp[:-1, aug.cc], iS[:, None]),
                                           row_scale=settings.row_scale_complementarity))
        if settings.complementarity_endpoints:
            # pointwise (8) at both ends of each interval (``nodes.endpoint_pairs``)
            rows = 2 * endpoint_pair_count(settings.complementarity_endpoints) * nc
            groups.append(LinearizedInequality(
                'endpoints', N - 1, rows, (iXp[:-1, :nx], iU.reshape(N - 1, 2 * nu), iXm[1:, :nx]),
                row_scale=settings.row_scale_complementarity))
        if self.stance:
            # mode-fixed refinement: |λ| ≤ ε_λ, sd ≤ ε_sd at every RK point of a stance interval
            # (the dynamics' substep points, or refine_substeps of their own per interval)
            rows = stance_row_count(nc, self.stance_substeps)
            groups.append(LinearizedInequality(
                'stance', N - 1, rows, (iXp[:-1, :nx], iU.reshape(N - 1, 2 * nu), iS[:, None]),
                row_scale=settings.row_scale_complementarity))
        if sc.swing:
            # the minimum swing clearance pointwise at both ends of each interval
            # (``augmented.swing_node_rows``); between them the path integral (13) holds it
            groups.append(LinearizedInequality(
                'swing', N - 1, 2 * nc, (iXp[:-1, :nx], iXm[1:, :nx])))
        eye = np.eye(ncc)
        groups.append(LinearInequality(
            'cc_nonneg', N - 1, ncc, (iXm[1:, aug.cc], iXp[:-1, aug.cc]),
            data=GroupData(value=None, jac={0: np.broadcast_to(-eye, (N - 1, ncc, ncc)),
                                            1: np.broadcast_to(eye, (N - 1, ncc, ncc))})))
        # (13) continuous-time path constraints: Δyᵍ ≤ ε
        npath = aug.path.stop - aug.path.start
        eye = np.eye(npath)
        groups.append(LinearInequality(
            'path', N - 1, npath, (iXm[1:, aug.path], iXp[:-1, aug.path]),
            data=GroupData(value=np.full((N - 1, npath), -settings.eps_path),
                           jac={0: np.broadcast_to(eye, (N - 1, npath, npath)),
                                1: np.broadcast_to(-eye, (N - 1, npath, npath))})))
        # (17g) initial state (aux states start at zero)
        xt0 = np.concatenate([self.x_init, np.zeros(aug.ny)])
        groups.append(LinearEquality(
            'initial', 1, nxt, (iXm[:1],), row_scale=1.0 / x_scale,
            data=GroupData(value=-xt0[None], jac={0: np.eye(nxt)[None]})))
        if self.start_at_rest:
            # the start at rest has no impact: its impulses and multipliers are zero
            cols = np.concatenate([iPhi[0].reshape(-1), iGam[0]])
            rs = np.concatenate([np.full(2 * nc, 1.0 / sc.impulse),
                                 np.full(nc, 1.0 / sc.velocity)])
            groups.append(LinearEquality(
                'start_impulse', 1, cols.size, (cols[None],), row_scale=rs,
                data=GroupData(value=np.zeros((1, cols.size)), jac={0: np.eye(cols.size)[None]})))
        goal_scale = np.concatenate([[1.0 / self._qpos_scale(i) for i in range(model.nq_mj)],
                                     [1.0 / self._qvel_scale(i) for i in range(model.nv_mj)]])
        groups.append(LinearizedEquality('goal', 1, goal_scale.size, (iXp[-1:, :nx],),
                                         row_scale=goal_scale))
        # final-time bounds
        ones = np.ones((1, N - 1))
        groups.append(LinearInequality(
            'horizon', 1, 2, (iS[None, :],), row_scale=1.0 / task.t_max,
            data=GroupData(value=np.array([[-task.t_max, task.t_min]]),
                           jac={0: np.concatenate([ones, -ones])[None]})))
        # (17d) friction cones on the FOH coefficients and on the impulses
        na = model.n_act
        phi_t = iU[:, :, na:na + 2 * nc:2].reshape(-1)
        phi_n = iU[:, :, na + 1:na + 2 * nc:2].reshape(-1)
        mu_u = np.tile(model.mu, 2 * (N - 1))
        groups.append(SecondOrderCone('friction_u', phi_t.size, phi_t[:, None], phi_n, mu_u))
        groups.append(SecondOrderCone('friction_impulse', N * nc,
                                      iPhi[:, :, 0].reshape(-1, 1), iPhi[:, :, 1].reshape(-1),
                                      np.tile(model.mu, N)))
        s_lo = min(settings.dilation_min * sc.t_nominal, task.t_min / (N - 1))
        s_hi = max(settings.dilation_max * sc.t_nominal, task.t_max / (N - 1))
        groups += [
            Bounds(iU[:, :, :na].reshape(-1), np.tile(model.tau_min, 2 * (N - 1)),
                   np.tile(model.tau_max, 2 * (N - 1)), name='torque'),
            Bounds(iU[:, :, na + 2 * nc:].reshape(-1), 0.0, np.inf, name='gamma'),
            Bounds(phi_n, 0.0, np.inf, name='phi_n'),
            Bounds(iPhi[:, :, 1].reshape(-1), 0.0, np.inf, name='impulse_n'),
            Bounds(iGam.reshape(-1), 0.0, np.inf, name='Gamma'),
            Bounds(iS, s_lo, s_hi, name='dilation')]
        self.groups = groups
        # fixed structural sparsity of every Jacobian block (derived in sparsity.py)
        self.groups = with_patterns(groups, group_patterns(self))
        self._const = const          # {group: {term: constant Jacobian}}

        # (17a) objective: Σ_k Δ(cost state) = y_cost(N⁻) − y_cost(1⁺), plus final time.
        linear = np.zeros(layout.n)
        linear[iXm[-1, aug.cost]] += settings.w_torque
        linear[iXp[0, aug.cost]] -= settings.w_torque
        if settings.w_time:
            linear[iS] += settings.w_time / sc.t_nominal
        self.objective = Objective(diag=np.zeros(layout.n), linear=linear)

        self.kernels = kernels_for(model, sc, settings.substeps, settings.verify_substeps,
                                   bool(settings.complementarity_average),
                                   float(settings.complementarity_weight_lambda),
                                   float(settings.complementarity_weight_switch),
                                   int(settings.complementarity_endpoints),
                                   int(settings.integrator_order), self.stance_substeps,
                                   stage_loop(model, settings))
        self._linearized = frozenset(g.name for g in self.groups)
        self._sub = None

    # -- scales of MuJoCo coordinates for the goal rows
    def _qpos_scale(self, i):
        return self.scales.length if i in tuple(self.model.root_qposadr[:2]) else 1.0

    def _qvel_scale(self, i):
        if i in tuple(self.model.root_dofadr[:2]):
            return self.scales.velocity
        return self.scales.angular_velocity

    # -- ScpProblem protocol
    def subproblem(self):
        if self._sub is None:
            s = self.settings
            self._sub = ConvexSubproblem(self.layout, self.groups, settings=SubproblemSettings(
                tol_feas=s.clarabel_tol, tol_gap_abs=s.clarabel_tol, tol_gap_rel=s.clarabel_tol,
                max_iter=s.clarabel_max_iter))
        return self._sub

    def linearize(self, zbar, delta):
        """``scp.ScpProblem.linearize``: the ``GroupData`` of every linearized group at
        ``(zbar, delta)``, from the one jitted kernel (``kernels.linearize_all``) evaluated with
        this problem's ``params`` and mode variant."""
        t0 = time.perf_counter()
        b = self.layout.unpack(np.asarray(zbar, dtype=float))
        out = jax.device_get(self.kernels.linearize(
            self.params, self._mode_arrays, b['Xm'], b['Xp'], b['U'], b['S'], b['Phi'],
            b['Gam'], float(delta)))
        data = {g: GroupData(value=np.asarray(e['value']),
                             jac={**{t: np.asarray(j) for t, j in enumerate(e['jac'])},
                                  **self._const.get(g, {})})
                for g, e in out.items() if g in self._linearized}
        data = self._fix_initial_nonpenetration(data)
        finite = all(bool(np.all(np.isfinite(a)))
                     for d in data.values() for a in (d.value, *d.jac.values()))
        ms = 1e3 * (time.perf_counter() - t0)
        return Linearization(data=data, objective=self.objective,
                             timings={'linearize_ms': ms}, finite=finite)

    def _fix_initial_nonpenetration(self, data):
        """The row −sd(q₁⁻) ≤ 0 of Θ at node 1 depends only on the given initial state (x₁⁻ is
        fixed by ``initial``), so it is data, not a constraint on the decisions: a start a few
        µm below the surface (rounded task files) would otherwise add a constant to J_ep that no
        iterate can remove, and Algorithm 1 would compare noise around that constant. The row is
        clamped to ``min(value, 0)`` with a zero Jacobian; the start's penetration is the task's
        (``make_task``/verification report it). Returns ``data`` with a new ``theta`` entry."""
        rows = theta_rows(THETA_NONPENETRATION, self.model.n_contacts)
        th = data['theta']
        val = np.array(th.value)
        val[0, rows] = np.minimum(val[0, rows], 0.0)
        jac = {}
        for t, j in th.jac.items():
            jac[t] = np.array(j)
            jac[t][0, rows] = 0.0
        return {**data, 'theta': GroupData(value=val, jac=jac)}

    def warmup(self, z=None):
        """Compile (or load from the persistent cache) the linearization, evaluating it at ``z``
        (default: the initial guess); returns seconds."""
        t0 = time.perf_counter()
        self.linearize(self.initial_guess() if z is None else z, self.settings.delta0)
        return time.perf_counter() - t0

    # -- initialization (Sec. VI): interpolated poses, zero velocities and torques, contact
    #    forces and impulses sampled from the friction cone (seeded); or a reference motion
    def initial_guess(self, seed=None, reference=None):
        """The SCP's starting iterate z (physical units).

        Without ``reference``: Sec. VI's naive guess. With a
        :class:`~.reference.ReferenceMotion` (warm start): node states are the reference's at
        the nominal node times ``k T̄``, the FOH torques its torques at each interval's ends, the
        normal force of each contact the weight shared among the contacts the reference has on
        the ground (tangential forces, impulses and multipliers zero). Either way the dilations
        are nominal, the first node is the task's initial state and the auxiliary states are
        integrated from the guess.
        """
        model, task, N, sc = self.model, self.task, self.N, self.scales
        nc = model.n_contacts
        U = np.zeros((N - 1, 2, model.nu))
        S = np.full(N - 1, sc.t_nominal)
        S *= np.clip(np.sum(S), task.t_min, task.t_max) / np.sum(S)
        if reference is None:
            xs, Phi = self._naive_guess(U, seed)
        else:
            xs, Phi = self._reference_guess(U, S, reference.validate(model))
        xs[0] = self.x_init
        if self.start_at_rest:
            Phi[0] = 0.0
        # auxiliary states: integrate the guess interval by interval and accumulate
        xt = np.concatenate([xs, np.zeros((N, self.aug.ny))], axis=1)
        dy = np.asarray(self.kernels.aux_increments(self.params, xt[:-1], U, S))
        xt[1:, self.aug.nx:] = np.cumsum(dy, axis=0)
        return self.layout.pack(dict(Xm=xt, Xp=xt.copy(), U=U, S=S, Phi=Phi,
                                     Gam=np.zeros((N, nc))))

    def _naive_guess(self, U, seed):
        """Interpolated poses, zero velocities; fills U's forces from the friction cone."""
        model, task, N, sc = self.model, self.task, self.N, self.scales
        rng = np.random.default_rng(self.settings.seed if seed is None else seed)
        q0 = task.initial_qpos
        qf = np.where(np.isnan(task.goal_qpos), q0, task.goal_qpos)
        xs = []
        for k in range(N):
            a = k / (N - 1)
            q, _ = dyn.from_mujoco(model, (1 - a) * q0 + a * qf, np.zeros(model.nv_mj))
            xs.append(np.concatenate([np.asarray(q), np.zeros(model.nq)]))
        nc, na = model.n_contacts, model.n_act
        mu = model.mu

        def cone_samples(shape, scale):
            n = rng.uniform(0.0, scale, size=shape + (nc,))
            t = rng.uniform(-1.0, 1.0, size=shape + (nc,)) * mu * n
            return np.stack([t, n], axis=-1)

        U[:, :, na:na + 2 * nc] = cone_samples((N - 1, 2), sc.force / nc).reshape(N - 1, 2, -1)
        Phi = cone_samples((N,), 0.1 * sc.impulse / nc)
        if self.settings.guess_start_load:
            # the contacts on the ground at the start carry the weight over the first interval
            # (normal force m g shared, no tangential force), and no impulse at the first node
            q, v = xs[0][:model.nq], xs[0][model.nq:]
            ck = dyn.contact_kinematics(model, self.terrain, q, v)
            on = np.asarray(ck.sd) <= 1e-3 * sc.length
            if on.any():
                share = np.where(on, sc.force / on.sum(), 0.0)
                U[0, :, na:na + 2 * nc:2] = 0.0
                U[0, :, na + 1:na + 2 * nc:2] = share
                Phi[0] = 0.0
        if self.settings.guess_start_static:
            U[0, :, :] = self._static_start_control()
            Phi[0] = 0.0
        return np.array(xs), Phi

    def _static_start_control(self):
        """The control ``(nu,)`` that holds the task's start pose at rest: the joint torques
        and the forces of the contacts on the ground (sd ≤ 10⁻³ L̄) that minimize the
        generalized accelerations of eq. (1b) at ``(q₀, v = 0)``, in the scaled least-squares
        sense (``‖diag(L̄/g, …) v̇(u)‖²``, the minimum-norm one among equals; v̇ is affine in
        u), with each contact force projected onto its friction cone and γ = 0. Shapes:
        ``v̇ (nq,)`` in the maximal coordinates, ``u = (τ (n_act,), φ (nc, 2), γ (nc,))``."""
        model, sc = self.model, self.scales
        nq, na, nc, nu = model.nq, model.n_act, model.n_contacts, model.nu
        q = np.asarray(self.x_init[:nq])
        v = np.zeros(nq)
        ck = dyn.contact_kinematics(model, self.terrain, q, v)
        on = np.asarray(ck.sd) <= 1e-3 * sc.length

        def acc(u):
            return dyn.accelerations(model, self.terrain, q, v, u)
        u0 = np.zeros(nu)
        a0 = np.asarray(acc(u0))
        B = np.asarray(jax.jacfwd(acc)(u0))                       # (nq, nu), v̇ affine in u
        g = float(np.linalg.norm(model.gravity)) or 9.81
        row = np.tile([1.0, 1.0, sc.length], model.n_links) / g   # v̇ made dimensionless
        col = np.concatenate([sc.torque, np.tile([sc.force, sc.force], nc), np.ones(nc)])
        free = np.zeros(nu, dtype=bool)
        free[:na] = True
        free[na:na + 2 * nc] = np.repeat(on, 2)
        sol = np.linalg.lstsq((row[:, None] * B * col)[:, free], -row * a0, rcond=None)[0]
        u = np.zeros(nu)
        u[free] = sol * col[free]
        u[:na] = np.clip(u[:na], model.tau_min, model.tau_max)
        phi = u[na:na + 2 * nc].reshape(nc, 2)
        phi[:, 1] = np.maximum(phi[:, 1], 0.0)
        phi[:, 0] = np.clip(phi[:, 0], -model.mu * phi[:, 1], model.mu * phi[:, 1])
        u[na:na + 2 * nc] = phi.reshape(-1)
        return u

    def _reference_guess(self, U, S, ref):
        """Node states, FOH torques and contact loads from ``ref``; fills U in place."""
        model, N, sc = self.model, self.N, self.scales
        nc, na = model.n_contacts, model.n_act
        nodes = np.concatenate([[0.0], np.cumsum(S)])
        at = ref.sample(nodes)
        xs = np.array([np.concatenate([np.asarray(a) for a in
                                       dyn.from_mujoco(model, at['qpos'][k], at['qvel'][k])])
                       for k in range(N)])
        ends = np.stack([nodes[:-1], np.maximum(nodes[1:] - 1e-9, nodes[:-1])], axis=1)
        ends = ref.sample(ends.reshape(-1))
        if ends['tau'] is not None:
            lo, hi = model.tau_min, model.tau_max
            U[:, :, :na] = np.clip(ends['tau'], lo, hi).reshape(N - 1, 2, na)
        if ends['contact'] is not None:
            on = ends['contact'].reshape(N - 1, 2, nc)
            share = sc.force / np.maximum(on.sum(axis=-1, keepdims=True), 1)
            U[:, :, na + 1:na + 2 * nc:2] = np.where(on, share, 0.0)
        return xs, np.zeros((N, nc, 2))
