"""Dense trajectories of a solution, the plan built from them, and their continuous-time
verification.

:func:`fine_trajectory` re-integrates every interval from its post-impact node state with the
plan's own first-order-hold controls and dilation, returning every substep state; a node with an
impact appears twice (pre-, then post-impact). :func:`plan_from_solution` makes the solve's one
:class:`~ciscvx_core.plan.Plan` of it. :func:`verify` re-integrates on a much finer grid and
reports the largest violations between nodes (the figures of ``summary.json``).
"""
from dataclasses import asdict, dataclass

import numpy as np

from .. import dynamics as dyn
from ..plan import Plan
from .augmented import CC_GAMMA, CC_PHI, N_CC, swing_clearance_violation


def _dense(problem, sol, fine=False):
    """Per interval: states ``(N−1, substeps+1, nx̃)`` and FOH controls at the same τ."""
    fn = problem.kernels.dense_verify if fine else problem.kernels.dense
    xs, us = fn(problem.params, sol['Xp'][:-1], sol['U'], sol['S'])
    return np.asarray(xs), np.asarray(us)


def impact_nodes(problem, sol, threshold=1e-3):
    """``(N, nc)`` bool: a normal impulse above ``threshold``·Φ̄ acts at that node and contact."""
    return sol['Phi'][:, :, 1] > threshold * problem.scales.impulse


def contact_modes(problem, sol, dense_u=None, threshold=1e-3):
    """Contact mode per interval and contact, ``(N−1, nc)``: 0 none, 1 stick, 2 slip.

    In contact when the interval integral of φⁿ is above ``threshold`` (normalized); slipping
    when, in contact, the integral of γ (the max-dissipation multiplier) is above it too.
    """
    aug = problem.aug
    d = (sol['Xm'][1:, aug.cc] - sol['Xp'][:-1, aug.cc]).reshape(problem.N - 1, -1, N_CC)
    contact = d[:, :, CC_PHI] > threshold
    slip = d[:, :, CC_GAMMA] > threshold
    return np.where(contact, np.where(slip, 2, 1), 0).astype(np.uint8)


def fine_trajectory(problem, sol):
    """The solution on the fine grid (every RK substep), as ``{name: array}`` with the
    :class:`~ciscvx_core.plan.Plan` field names of the fine-grid arrays (``t``, ``t_nodes``,
    ``qpos``, ..., ``com``) plus ``xt (M, nx̃)``, the augmented states. ``sol``: the node blocks
    of ``layout.unpack`` (``Xm, Xp (N, nx̃)``, ``U (N, nũ)``, ``S (N−1,)``, ``Phi (N, nc, 2)``,
    ...). :func:`plan_from_solution` is what a solve uses."""
    model, N = problem.model, problem.N
    substeps = int(problem.settings.substeps)
    xs, us = _dense(problem, sol)
    imp = impact_nodes(problem, sol).any(axis=1)
    t_nodes = np.concatenate([[0.0], np.cumsum(sol['S'])])
    taus = np.linspace(0.0, 1.0, substeps + 1)
    T, X, Uf = [], [], []
    for k in range(N - 1):
        if k > 0 and imp[k]:   # pre-impact copy of node k: end of the previous interval
            T.append(t_nodes[k])
            X.append(xs[k - 1, -1])
            Uf.append(us[k - 1, -1])
        T.extend(t_nodes[k] + sol['S'][k] * taus[:-1])
        X.extend(xs[k, :-1])
        Uf.extend(us[k, :-1])
    T.append(t_nodes[-1])
    X.append(xs[-1, -1])
    Uf.append(us[-1, -1])
    if imp[-1]:
        T.append(t_nodes[-1])
        X.append(sol['Xp'][-1])
        Uf.append(us[-1, -1])
    X, Uf = np.array(X), np.array(Uf)
    nq, nx = model.nq, model.nx
    q, v = X[:, :nq], X[:, nq:nx]
    qpos, qvel, qacc, sd, cp, vt, com, seg = (
        np.asarray(a) for a in problem.kernels.pointwise(problem.params, q, v, Uf))
    na, nc = model.n_act, model.n_contacts
    tau = Uf[:, :na]
    force = Uf[:, na:na + 2 * nc].reshape(-1, nc, 2)
    return dict(t=np.array(T), t_nodes=t_nodes, qpos=qpos, qvel=qvel, qacc=qacc,
                tau=tau, ctrl=tau / model.actuator_gear, contact_force=force,
                gamma=Uf[:, na + 2 * nc:], contact_impulse=sol['Phi'], sd=sd, xmax=q, xt=X,
                contact_point=cp, contact_vt=vt, com=com, link_segments=seg,
                friction_margin=model.mu * force[:, :, 1] - np.abs(force[:, :, 0]))


def joint_efforts(model, tau):
    """(M, n_joints) joint efforts in MuJoCo joint order from actuator torques ``tau (M, nu)``:
    each actuated joint gets its actuator's torque (N m), unactuated joints 0."""
    tau = np.asarray(tau, dtype=float).reshape(len(tau), -1)
    names = list(model.joint_names)
    effort = np.zeros((tau.shape[0], len(names)))
    for a, hinge in enumerate(np.asarray(model.actuator_joint, dtype=int)):
        effort[:, names.index(model.joint_names_hinge[hinge])] += tau[:, a]
    return effort


def plan_from_solution(problem, sol):
    """The :class:`~ciscvx_core.plan.Plan` of the node blocks ``sol`` (``layout.unpack`` of an
    iterate): :func:`fine_trajectory` (M points), :func:`contact_modes` (N−1, nc),
    :func:`impact_nodes` (N, nc), the model's names and contact bodies, the task's terrain and
    the joint efforts (M, nq) of the torques. Every field is filled."""
    model = problem.model
    tr = fine_trajectory(problem, sol)
    return Plan(
        robot=model.name, mjcf_path=model.mjcf_path, terrain=problem.task.terrain,
        joint_names=tuple(model.joint_names), actuator_names=tuple(model.actuator_names),
        contact_names=tuple(model.contact_names), t_nodes=tr['t_nodes'], t=tr['t'],
        qpos=tr['qpos'], qvel=tr['qvel'], ctrl=tr['ctrl'], tau=tr['tau'],
        contact_force=tr['contact_force'], contact_impulse=tr['contact_impulse'], sd=tr['sd'],
        xmax=tr['xmax'], contact_mode=contact_modes(problem, sol),
        impact=impact_nodes(problem, sol), qacc=tr['qacc'], contact_point=tr['contact_point'],
        contact_vt=tr['contact_vt'], gamma=tr['gamma'], friction_margin=tr['friction_margin'],
        link_segments=tr['link_segments'], com=tr['com'], link_names=tuple(model.link_names),
        contact_body=tuple(model.link_names[i] for i in model.contact_link),
        contact_local=np.asarray(model.contact_local, dtype=float),
        effort=joint_efforts(model, tr['tau']))


@dataclass(frozen=True)
class Verification:
    """Largest continuous-time violations of a plan (see ``summary.json``'s ``verification``)."""

    passed: bool
    max_shooting_defect: float     # scaled state units, fine re-integration vs node state
    max_joint_drift: float         # m
    max_penetration: float         # m
    max_complementarity: float     # normalized cross products of the pairs between nodes
    max_friction_cone: float       # N
    goal_distance: float           # MuJoCo coordinate units (m or rad)
    report: str
    # Physical reading of the complementarity figures (reported, not gated): over the points
    # where a contact carries more than 1 % of m g, the largest distance of that contact from
    # the terrain (m) and the largest stationarity residual |λ| = |vᵗ + γ ∂|φᵗ|/∂φᵗ| (m/s),
    # i.e. tangential motion not explained by maximum dissipation.
    max_loaded_lift: float = 0.0
    max_loaded_slip: float = 0.0
    # Minimum swing clearance (only with the ``swing_clearance`` setting h > 0; None and left
    # out of ``as_dict`` otherwise): the largest g = h tanh((vᵗ/v̄)²) − sd over the fine grid
    # (m, gated by tol_penetration: the swing constraint sd ≥ h σ generalizes sd ≥ 0), and the
    # lowest sd of a contact point moving along the terrain faster than v̄ (m, reported; None
    # when no point does).
    max_swing_violation: float = None
    min_swing_clearance: float = None

    def as_dict(self):
        d = asdict(self)
        if self.max_swing_violation is None:     # the setting is off: the paper's figures only
            d.pop('max_swing_violation')
            d.pop('min_swing_clearance')
        return d


def verify(problem, sol):
    """Re-integrate each interval with ``verify_substeps`` and measure what holds between nodes.

    Tolerances come from the settings (``tol_*``); ``passed`` needs all of them.
    """
    model, sc, s = problem.model, problem.scales, problem.settings
    nq, nx = model.nq, model.nx
    xs, us = _dense(problem, sol, fine=True)
    defect = (xs[:, -1, :nx] - sol['Xm'][1:, :nx]) * problem.xt_row_scale[:nx]
    drift, sd, phin, lam, gamma, rho, cone, vt = (
        np.asarray(a) for a in problem.kernels.verification_points(problem.params, xs, us))
    pen = float(max(0.0, -sd.min()))
    # cross-complementarity (8): for each interval, (max a)·(max b) over the interval
    pos = lambda a: np.maximum(a, 0.0)  # noqa: E731
    pairs = [(pos(phin) / sc.force, pos(sd) / sc.length),
             (pos(phin) / sc.force, np.abs(lam) / sc.velocity),
             (pos(gamma) / sc.velocity, pos(rho) / sc.force)]
    comp = max(float(np.max(a.max(axis=1) * b.max(axis=1))) for a, b in pairs)
    loaded = phin > 0.01 * sc.force
    lift = float(sd[loaded].max()) if loaded.any() else 0.0
    slip = float(np.abs(lam)[loaded].max()) if loaded.any() else 0.0
    qpos_f, qvel_f = dyn.to_mujoco(model, sol['Xp'][-1, :nq], sol['Xp'][-1, nq:nx])
    p = problem.params
    gd = np.concatenate([np.abs(np.asarray(qpos_f) - p['goal_q'])[p['mask_q'] > 0],
                         np.abs(np.asarray(qvel_f) - p['goal_v'])[p['mask_v'] > 0]])
    figures = dict(max_shooting_defect=float(np.abs(defect).max()),
                   max_joint_drift=float(drift.max()), max_penetration=pen,
                   max_complementarity=comp,
                   max_friction_cone=float(max(0.0, cone.max())),
                   goal_distance=float(gd.max()) if gd.size else 0.0)
    tols = dict(max_shooting_defect=s.tol_defect, max_joint_drift=s.tol_joint_drift,
                max_penetration=s.tol_penetration, max_complementarity=s.tol_complementarity,
                max_friction_cone=s.tol_friction_cone * sc.force, goal_distance=s.tol_goal)
    swing = {}
    if sc.swing:
        g = np.asarray(swing_clearance_violation(sd, vt, sc.swing_clearance, sc.swing_speed))
        figures['max_swing_violation'] = float(max(0.0, g.max()))
        tols['max_swing_violation'] = s.tol_penetration
        fast = np.abs(vt) >= sc.swing_speed
        swing['min_swing_clearance'] = float(sd[fast].min()) if fast.any() else None
    failed = [f'{k} = {v:.3g} > {tols[k]:.3g}' for k, v in figures.items()
              if not np.isfinite(v) or v > tols[k]]
    report = 'all continuous-time checks passed' if not failed else '; '.join(failed)
    return Verification(passed=not failed, report=report, max_loaded_lift=max(lift, 0.0),
                        max_loaded_slip=slip, **figures, **swing)
