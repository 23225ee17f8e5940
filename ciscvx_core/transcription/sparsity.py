"""Structural sparsity patterns of the constraint groups of ``problem.py`` (``Term.pattern``).

Each function returns ``{term index: boolean pattern (r, w)}`` for one group (``stance``:
``(K, r, w)``, per interval), derived from the math of that group (every entry outside the
pattern is zero for every iterate, every terrain of the given kind and every goal of the task;
for ``stance``, for the modes the refinement holds). ``test/test_sparsity_patterns.py`` checks them
against the JAX Jacobians of real problems. Conventions (``dynamics/kinematics.py``): link ``l``
has ``q[3l:3l+3] = (x, z, θ)`` and ``v[3l:3l+3] = (ẋ, ż, ω)``; the control is
``u = (τ (na,), (φᵗ, φⁿ) per contact (2 nc,), γ (nc,))``; ``x̃ = (q, v, y)``.

Dependency facts used throughout (planar maximal coordinates, constant M):

* a contact point ``p = (x_l, z_l) + R(θ_l) r`` depends on its link's pose only; the signed
  distance on flat ground is ``p_z`` (``z_l, θ_l``), on the sinusoid ``h(p)/|∇h|`` (``x_l, z_l,
  θ_l``); the contact frame is constant on flat ground and a function of ``p_x`` (``x_l, θ_l``)
  on the sinusoid; the point velocity ``ṗ = (ẋ_l, ż_l) + R'(θ_l) r ω_l``, so on flat ground
  ``vᵗ = ṗ_x`` (``θ_l, ẋ_l, ω_l``) and ``vⁿ = ṗ_z`` (``θ_l, ż_l, ω_l``);
* the accelerations ``v̇ = P(θ) F − K(θ) b(θ, ω)`` (``multibody.py``) see the pose only through the
  pitches θ (joint Jacobian G(θ), hinge springs, contact moments) and, on the sinusoid, the
  contact links' ``x`` (the contact frame); the velocity only through ω (bias b, hinge dampers
  on ``E v``, E has pitch columns only); the control through τ and φ (γ is not a force);
* the integrands of y (``augmented.py``): per contact ``φⁿ/F̄`` (φⁿ_i), ``sd/L̄``, ``|λ|~`` with
  ``λ = vᵗ + γ φᵗ/√(φᵗ² + h²)`` (vᵗ, φᵗ_i, γ_i), ``γ/V̄`` (γ_i), ``ρ/F̄`` (φᵗ_i, φⁿ_i); the
  penetration state (all signed distances), the joint-limit state (the pitches of limited joints;
  identically zero without limits), the swing-clearance state when it exists (every contact's
  sd and vᵗ) and the cost state (τ). Nothing depends on y.

The state-transition pattern of an RK interval is then the reflexive-transitive closure of the
continuous-time dependency graph of ``x̃̇ = s (f, Ω/T̄)`` (any number of explicit RK stages, RK4's
or RKF5's, reaches at most the closure), and the control and dilation patterns follow by one more
step.
"""
import dataclasses

import numpy as np

from ..canonical import Term
from .augmented import (CC_GAMMA, CC_LAMBDA, CC_PHI, CC_RHO, CC_SD, N_CC, PATH_JOINT_LIMITS,
                        PATH_PENETRATION, PATH_SWING, AugmentedLayout)
from .nodes import (PSI_LAMBDA, PSI_PAIRS, PSI_RHO, PSI_ROWS, PSI_SD, THETA_CONE,
                    THETA_NONPENETRATION, THETA_RESTITUTION, THETA_ROWS, THETA_SD, THETA_SLIP,
                    endpoint_pair_count)

TERRAIN_KINDS = ('flat', 'sinusoid')
X, Z, TH = 0, 1, 2


def _kind(terrain_kind):
    if terrain_kind not in TERRAIN_KINDS:
        raise ValueError(f'terrain kind must be one of {TERRAIN_KINDS}, got {terrain_kind!r}')
    return terrain_kind


class _Index:
    """Column indices of the model's coordinates (state, control) and per-contact helpers."""

    def __init__(self, model, terrain_kind):
        self.m = model
        self.kind = _kind(terrain_kind)
        self.nq, self.nc, self.na = int(model.nq), int(model.n_contacts), int(model.n_act)
        self.nu = int(model.nu)
        self.links = int(model.n_links)
        self.flat = self.kind == 'flat'

    def q(self, link, comp):
        return 3 * int(link) + comp

    def v(self, link, comp):
        """Index in the velocity vector (add nq for the state x = (q, v))."""
        return 3 * int(link) + comp

    def link(self, i):
        return int(self.m.contact_link[i])

    def sd_q(self, i):
        """q columns of the signed distance of contact i."""
        lk = self.link(i)
        cols = [self.q(lk, Z), self.q(lk, TH)]
        return cols if self.flat else cols + [self.q(lk, X)]

    def frame_q(self, i):
        """q columns of contact i's frame (t, n)."""
        lk = self.link(i)
        return [] if self.flat else [self.q(lk, X), self.q(lk, TH)]

    def vel_cols(self, i, which):
        """(q columns, v columns) of vᵗ ('t') or vⁿ ('n') of contact i."""
        lk = self.link(i)
        q = sorted(set(self.frame_q(i)) | {self.q(lk, TH)})
        if self.flat:
            v = [self.v(lk, X if which == 't' else Z), self.v(lk, TH)]
        else:
            v = [self.v(lk, X), self.v(lk, Z), self.v(lk, TH)]
        return q, v

    def phi_t(self, i):
        return self.na + 2 * i

    def phi_n(self, i):
        return self.na + 2 * i + 1

    def gamma(self, i):
        return self.na + 2 * self.nc + i

    def tau(self):
        return list(range(self.na))

    def phis(self):
        return list(range(self.na, self.na + 2 * self.nc))

    def pitches(self):
        return [self.q(lk, TH) for lk in range(self.links)]

    def omegas(self):
        return [self.v(lk, TH) for lk in range(self.links)]

    def limited_pitches(self):
        m = self.m
        if not (m.n_joints and bool(np.any(m.joint_limited))):
            return []
        cols = set()
        for j in np.flatnonzero(m.joint_limited):
            cols |= {self.q(m.joint_child[j], TH), self.q(m.joint_parent[j], TH)}
        return sorted(cols)

    def acc_q(self):
        """q columns the accelerations v̇ depend on."""
        cols = set(self.pitches())
        for i in range(self.nc):
            cols |= set(self.frame_q(i))
        return sorted(cols)


def _closure(adj):
    """Reflexive-transitive closure of a boolean adjacency ``adj[i, j]`` (i depends on j)."""
    R = adj | np.eye(adj.shape[0], dtype=bool)
    while True:
        R2 = (R.astype(np.int64) @ R.astype(np.int64)) > 0
        if np.array_equal(R2, R):
            return R
        R = R2


def rhs_dependencies(model, aug, terrain_kind='sinusoid'):
    """Continuous-time dependencies of the augmented right-hand side ``(f, Ω/T̄)``.

    Returns ``(Fx (nx̃, nx̃), Fu (nx̃, nu), nonzero (nx̃,))``: ``Fx[i, j]`` / ``Fu[i, k]`` whether
    component i may depend on state j / control k, ``nonzero[i]`` whether component i is not
    identically zero.
    """
    ix = _Index(model, terrain_kind)
    nq, nc, nx, nxt = ix.nq, ix.nc, aug.nx, aug.nxt
    Fx = np.zeros((nxt, nxt), bool)
    Fu = np.zeros((nxt, ix.nu), bool)
    nonzero = np.ones(nxt, bool)
    # q̇ = v
    Fx[np.arange(nq), nq + np.arange(nq)] = True
    # v̇ = a(θ, ω, [x of contact links], τ, φ), coupled through P (dense rows)
    rows = slice(nq, nx)
    Fx[rows, ix.acc_q()] = True
    Fx[rows, [nq + c for c in ix.omegas()]] = True
    Fu[rows, ix.tau() + ix.phis()] = True
    # integrands
    for i in range(nc):
        base = aug.cc.start + N_CC * i
        Fu[base + CC_PHI, ix.phi_n(i)] = True
        Fx[base + CC_SD, ix.sd_q(i)] = True
        q, v = ix.vel_cols(i, 't')
        Fx[base + CC_LAMBDA, q + [nq + c for c in v]] = True
        Fu[base + CC_LAMBDA, [ix.phi_t(i), ix.gamma(i)]] = True
        Fu[base + CC_GAMMA, ix.gamma(i)] = True
        Fu[base + CC_RHO, [ix.phi_t(i), ix.phi_n(i)]] = True
    pen, lim = aug.path.start + PATH_PENETRATION, aug.path.start + PATH_JOINT_LIMITS
    for i in range(nc):
        Fx[pen, ix.sd_q(i)] = True
    if aug.swing:           # Σ_i ramp((h σ(vᵗ_i) − sd_i)/L̄)
        sw = aug.path.start + PATH_SWING
        for i in range(nc):
            q, v = ix.vel_cols(i, 't')
            Fx[sw, ix.sd_q(i) + q + [nq + c for c in v]] = True
    lp = ix.limited_pitches()
    if lp:
        Fx[lim, lp] = True
    else:
        nonzero[lim] = False
    Fu[aug.cost, ix.tau()] = True
    return Fx, Fu, nonzero


def transition_patterns(model, aug, terrain_kind='sinusoid'):
    """Patterns of one interval's end state: ``(A (nx̃, nx̃), B (nx̃, nu), S (nx̃,))`` for
    ∂x̃₁/∂x̃₀, ∂x̃₁/∂u₀ (= that of ∂x̃₁/∂u₁) and ∂x̃₁/∂s.

    ``A`` is the closure of the dependency graph (with the identity: x̃₁ = x̃₀ + ...); its y
    columns are the identity (y never feeds back), its y rows are those of the integrands.
    """
    Fx, Fu, nonzero = rhs_dependencies(model, aug, terrain_kind)
    A = _closure(Fx)
    Ai = A.astype(np.int64)
    B = (Ai @ Fu.astype(np.int64)) > 0
    S = (Ai @ nonzero.astype(np.int64)) > 0
    return A, B, S


def dynamics_pattern(model, aug, terrain_kind='sinusoid'):
    """``dynamics`` group (rows x̃ₖ₊₁⁻ − F̃): terms Xp[k] (A), U[k] as (u₀, u₁) (B, B), S (column),
    Xm[k+1] (identity)."""
    A, B, S = transition_patterns(model, aug, terrain_kind)
    return {0: A, 1: np.concatenate([B, B], axis=1), 2: S[:, None],
            3: np.eye(aug.nxt, dtype=bool)}


def impact_pattern(model, aug=None, terrain_kind='sinusoid'):
    """``impact`` group ``v⁺ − v⁺(q, v⁻, Φ)`` (nq rows): terms (q, v⁻), v⁺, Φ.

    ``v⁺(q, v⁻, Φ) = P(θ)(v⁻ + M⁻¹ Jᵀ R Φ)`` with the constrained projection ``P`` (dense over
    the coupled links): q enters only through the pitches (G(θ), contact moments) and, on the
    sinusoid, the contact links' x (the contact frame R). ∂/∂v⁺ = I; ∂/∂Φ dense.
    """
    ix = _Index(model, terrain_kind)
    nq = ix.nq
    t0 = np.zeros((nq, 2 * nq), bool)
    t0[:, ix.acc_q()] = True
    t0[:, nq:] = True
    return {0: t0, 1: np.eye(nq, dtype=bool), 2: np.ones((nq, 2 * ix.nc), bool)}


def theta_pattern(model, aug=None, terrain_kind='sinusoid'):
    """``theta`` group (5 rows per contact, contact-major): terms (q, v⁻), v⁺, Φ (2 nc), Γ (nc).

    Contact i's rows use only its own Φᵢ, Γᵢ and its link's pose/velocity:
    FB(Φⁿ, sd) (sd; Φⁿ), FB(Φⁿ, |vⁿ⁺ + ε vⁿ⁻|~) (vⁿ at v⁺, and at v⁻ when ε ≠ 0; Φⁿ),
    FB(Φⁿ, |λ|~) (vᵗ at v⁺; Φᵗ, Φⁿ, Γ), FB(Γ, ρ) (Φᵗ, Φⁿ, Γ), −sd (sd).
    """
    ix = _Index(model, terrain_kind)
    nq, nc = ix.nq, ix.nc
    rest = np.broadcast_to(np.asarray(model.restitution, dtype=float), (nc,))
    t0 = np.zeros((THETA_ROWS * nc, 2 * nq), bool)
    t1 = np.zeros((THETA_ROWS * nc, nq), bool)
    t2 = np.zeros((THETA_ROWS * nc, 2 * nc), bool)
    t3 = np.zeros((THETA_ROWS * nc, nc), bool)
    for i in range(nc):
        r = THETA_ROWS * i
        pt, pn = 2 * i, 2 * i + 1
        t0[r + THETA_SD, ix.sd_q(i)] = True
        t2[r + THETA_SD, pn] = True
        qn, vn = ix.vel_cols(i, 'n')
        t0[r + THETA_RESTITUTION, qn] = True
        if rest[i] != 0.0:
            t0[r + THETA_RESTITUTION, [nq + c for c in vn]] = True
        t1[r + THETA_RESTITUTION, vn] = True
        t2[r + THETA_RESTITUTION, pn] = True
        qt, vt = ix.vel_cols(i, 't')
        t0[r + THETA_SLIP, qt] = True
        t1[r + THETA_SLIP, vt] = True
        t2[r + THETA_SLIP, [pt, pn]] = True
        t3[r + THETA_SLIP, i] = True
        t2[r + THETA_CONE, [pt, pn]] = True
        t3[r + THETA_CONE, i] = True
        t0[r + THETA_NONPENETRATION, ix.sd_q(i)] = True
    return {0: t0, 1: t1, 2: t2, 3: t3}


def psi_pattern(nc, with_dilation=True, cc_average=True):
    """``psi`` group (3 rows per contact): terms y_cc at Xm[k+1], y_cc at Xp[k] (5 nc each) and,
    when the group has it, S (a column; zero unless the integrals are averaged).

    Rows of contact i: FB(Δφⁿ, Δsd), FB(Δφⁿ, Δ|λ|~), FB(Δγ, Δρ) of its own five states.
    """
    nc = int(nc)
    p = np.zeros((PSI_ROWS * nc, N_CC * nc), bool)
    for i in range(nc):
        r, c = PSI_ROWS * i, N_CC * i
        for kind in (PSI_SD, PSI_LAMBDA, PSI_RHO):
            p[r + kind, [c + cc for cc in PSI_PAIRS[kind]]] = True
    out = {0: p, 1: p.copy()}
    if with_dilation:
        out[2] = np.full((PSI_ROWS * nc, 1), bool(cc_average))
    return out


def endpoints_pattern(model, terrain_kind='sinusoid', all_pairs=True):
    """``endpoints`` group (6 rows per contact: three pairs at the interval start, three at its
    end): terms (q, v) at Xp[k], (u₀, u₁) of the interval (2 nu), (q, v) at Xm[k+1]. Contact
    i's rows at one end use that end's state and control only: FB(φⁿ, sd) (sd; φⁿ),
    FB(φⁿ, |λ|~) (vᵗ of its link; φᵗ, φⁿ, γ), FB(γ, ρ) (φᵗ, φⁿ, γ). ``all_pairs=False``: the
    (φⁿ, |λ|~) rows only (2 per contact).
    """
    ix = _Index(model, terrain_kind)
    nq, nc, nu = ix.nq, ix.nc, ix.nu
    pairs = (0, 1, 2) if all_pairs else (1,)
    n = len(pairs)
    t0 = np.zeros((2 * n * nc, 2 * nq), bool)
    t1 = np.zeros((2 * n * nc, 2 * nu), bool)
    t2 = np.zeros((2 * n * nc, 2 * nq), bool)
    for i in range(nc):
        qt, vt = ix.vel_cols(i, 't')
        state = [ix.sd_q(i), qt + [nq + c for c in vt], []]
        ctrl = [[ix.phi_n(i)], [ix.phi_t(i), ix.phi_n(i), ix.gamma(i)],
                [ix.phi_t(i), ix.phi_n(i), ix.gamma(i)]]
        for end, (ts, off) in enumerate(((t0, 0), (t2, nu))):
            for j, pair in enumerate(pairs):
                r = 2 * n * i + n * end + j
                ts[r, state[pair]] = True
                t1[r, [off + c for c in ctrl[pair]]] = True
    return {0: t0, 1: t1, 2: t2}


def goal_pattern(model, mask_q=None, mask_v=None):
    """``goal`` group ``[mask_q (qpos − q_goal), mask_v (qvel − v_goal)]``: one term, (q, v) at
    the final node. ``qpos``: root x (x₀, θ₀), root z (z₀, θ₀), root pitch (θ₀), hinge j
    (θ_child, θ_parent); ``qvel`` = d qpos/dt: root x (θ₀; ẋ₀, ω₀), root z (θ₀; ż₀, ω₀),
    root pitch (ω₀), hinge j (ω_child, ω_parent). Rows of free coordinates (mask 0) are empty;
    ``mask_q``/``mask_v`` None keep every row.
    """
    nq = int(model.nq)
    nqm, nvm = int(model.nq_mj), int(model.nv_mj)
    if nqm != nvm:
        raise ValueError(f'goal pattern assumes nq_mj == nv_mj (planar), got {nqm}, {nvm}')
    pq = np.zeros((nqm, 2 * nq), bool)
    pv = np.zeros((nvm, 2 * nq), bool)
    rx, rz, ry = (int(a) for a in model.root_qposadr)
    pq[rx, [X, TH]] = pq[rz, [Z, TH]] = pq[ry, TH] = True
    pv[rx, [TH, nq + X, nq + TH]] = pv[rz, [TH, nq + Z, nq + TH]] = pv[ry, nq + TH] = True
    for j in range(int(model.n_joints)):
        c, p = int(model.joint_child[j]), int(model.joint_parent[j])
        a = int(model.joint_qposadr[j])
        pq[a, [3 * c + TH, 3 * p + TH]] = True
        pv[a, [nq + 3 * c + TH, nq + 3 * p + TH]] = True
    if mask_q is not None:
        pq &= (np.asarray(mask_q) != 0)[:, None]
    if mask_v is not None:
        pv &= (np.asarray(mask_v) != 0)[:, None]
    return {0: np.concatenate([pq, pv], axis=0)}


def identity_pattern(n, n_terms):
    """``n_terms`` identity patterns (n, n): continuity, cc_nonneg, path (±I), initial and
    start_impulse (I)."""
    return {t: np.eye(int(n), dtype=bool) for t in range(n_terms)}


def swing_pattern(model, terrain_kind='sinusoid'):
    """``swing`` group (``augmented.swing_node_rows``, one row per contact at the interval's
    start, then one per contact at its end): terms (q, v) at Xp[k] and (q, v) at Xm[k+1];
    contact i's row at one end sees sd (its link's pose) and vᵗ (its link's pose and velocity)
    at that end."""
    ix = _Index(model, terrain_kind)
    nq, nc = ix.nq, ix.nc
    t0 = np.zeros((2 * nc, 2 * nq), bool)
    t1 = np.zeros((2 * nc, 2 * nq), bool)
    for i in range(nc):
        qt, vt = ix.vel_cols(i, 't')
        cols = ix.sd_q(i) + qt + [nq + c for c in vt]
        t0[i, cols] = True
        t1[nc + i, cols] = True
    return {0: t0, 1: t1}


def stance_pattern(contact, points, widths):
    """``stance`` group (``nodes.stance_rows``, rows ``(b P + p) nc + i`` for block b of
    ``m λ − ε``, ``−m λ − ε``, ``m sd − ε``, RK point p of P and contact i): per interval k, the
    rows of a contact the refinement holds there (``contact[k, i]``) see every column of the
    interval's three terms (x at Xp[k], its FOH controls, its dilation: the RK points couple
    them all); a contact it does not hold has mask 0, so its rows are the constant ``−ε`` and
    keep no entry. Returns ``{term: (K, r, w_term)}`` patterns, per instance.

    Args:
        contact: ``(N−1, nc)`` bool (``ModeFix.contact``); points: P, the RK points per
            interval; widths: the column counts of the three terms.
    """
    contact = np.asarray(contact, bool)
    K, nc = contact.shape
    rows = np.broadcast_to(contact[:, None, :], (K, 3 * int(points), nc)).reshape(K, -1)
    return {t: np.repeat(rows[:, :, None], int(w), axis=2) for t, w in enumerate(widths)}


def group_patterns(problem):
    """``{group name: {term index: pattern}}`` for the term groups of a ``CitoProblem``.

    Groups not listed (``horizon``) stay dense. The patterns use the problem's terrain kind,
    goal masks and ``complementarity_average``; the refinement's ``stance`` group's use its
    fixed modes, per interval (:func:`stance_pattern`). A term count other than expected (the
    transcription changed) raises a ``ValueError`` instead of returning a wrong pattern.
    """
    model, aug = problem.model, problem.aug
    if not isinstance(aug, AugmentedLayout):
        raise TypeError('problem.aug must be an AugmentedLayout')
    kind = problem.terrain.kind
    groups = {g.name: g for g in problem.groups}
    nc = int(model.n_contacts)
    cc_average = bool(getattr(problem.settings, 'complementarity_average', True))
    psi_terms = len(groups['psi'].terms) if 'psi' in groups else 2
    out = {
        'dynamics': dynamics_pattern(model, aug, kind),
        'impact': impact_pattern(model, aug, kind),
        'continuity': identity_pattern(aug.nq + aug.ny, 2),
        'theta': theta_pattern(model, aug, kind),
        'psi': psi_pattern(nc, with_dilation=psi_terms == 3, cc_average=cc_average),
        'endpoints': endpoints_pattern(
            model, kind, endpoint_pair_count(problem.settings.complementarity_endpoints) == 3),
        'swing': swing_pattern(model, kind),
        'cc_nonneg': identity_pattern(N_CC * nc, 2),
        'path': identity_pattern(aug.path.stop - aug.path.start, 2),
        'initial': identity_pattern(aug.nxt, 1),
        'start_impulse': identity_pattern(3 * nc, 1),
        'goal': goal_pattern(model, problem.params.get('mask_q'), problem.params.get('mask_v')),
    }
    if 'stance' in groups:
        out['stance'] = stance_pattern(problem.modes.contact, problem.stance_substeps + 1,
                                       [t.cols.shape[1] for t in groups['stance'].terms])
    for name, pats in out.items():
        g = groups.get(name)
        if g is None:
            continue
        if len(pats) != len(g.terms):
            raise ValueError(f'sparsity: group {name!r} has {len(g.terms)} terms, the patterns '
                             f'describe {len(pats)}')
        for t, pat in pats.items():
            w = g.terms[t].cols.shape[1]
            if pat.shape[-2:] != (g.r, w) or pat.shape[:-2] not in ((), (g.K,)):
                raise ValueError(f'sparsity: group {name!r} term {t}: pattern {pat.shape}, '
                                 f'block (r, w) = ({g.r}, {w})')
    return {name: pats for name, pats in out.items() if name in groups}


def with_patterns(groups, patterns):
    """Copies of ``groups`` whose terms carry ``patterns`` (``{name: {term: pattern}}``); the
    other groups are returned as they are."""
    out = []
    for g in groups:
        pats = patterns.get(getattr(g, 'name', None))
        if not pats:
            out.append(g)
            continue
        terms = tuple(Term(t.cols, pattern=pats.get(i, t.pattern)) for i, t in enumerate(g.terms))
        out.append(dataclasses.replace(g, terms=terms))
    return out
