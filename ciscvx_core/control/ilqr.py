"""Model-predictive tracking of a plan by receding-horizon iLQR on MuJoCo's own dynamics.
ROS-free.

Every ``replan_steps`` physics steps, from the simulated state ``x(t)``, a few iterations of
iLQR (Li & Todorov 2004; the iLQG planner of MuJoCo MPC, Howell et al. 2022, without its
noise) minimize the tracking cost of :mod:`.tvlqr` (``TrackingCost``) over the next
``T = horizon_s / dt`` physics steps, against the plan's ``x̄(t + k dt), ū(t + k dt)``:

1. *nominal*: the last solution shifted by the steps since, its tail the plan's controls (the
   plan's controls at the first solve), rolled out from ``x(t)`` in MuJoCo;
2. *derivatives* ``A_k, B_k`` along the nominal from ``mujoco.mjd_transitionFD``, one-sided at
   contact onset (:func:`.derivatives.trajectory_transitions`);
3. *backward pass*: the Riccati recursion of the quadratic cost with Levenberg–Marquardt
   regularization ``μ I`` on ``Q_uu``: feed-forward steps ``k_k`` and gains ``K_k``; controls at a
   bound of ``ctrlrange`` that the step would push past it keep their value (their row of
   ``k`` and ``K`` is zero);
4. *forward pass*: rollouts of ``u_k + α k_k + K_k (x̂_k − x_k)``, clipped, for decreasing ``α``;
   the first that lowers the cost is kept (``μ`` shrinks), else the nominal stays (``μ`` grows).

Between solves the controller applies the last solution's policy ``u_j + K_j (x − x_j)`` (``j``:
steps since the solve), so the gains act at every control step.

Control period. By default one iLQR step is one physics step (``frame_skip`` 1, the tracker's
replay). With ``frame_skip`` F each control is held over F physics steps, as an env with a
coarser control period does (Gymnasium's ``HalfCheetah-v5``: F = 5 on 10 ms, a 50 ms control
step): the horizon, the cost's ``dt`` and ``replan_steps`` count control periods, and the
derivatives of one period are chained from the F physics steps it holds the control over,
``A = A_F ⋯ A_1``, ``B = Σ_s A_F ⋯ A_{s+1} B_s``, each one-sided at a contact onset.
"""
import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from .derivatives import near_contact_onset, set_state, state_of, trajectory_transitions
from .tvlqr import clip_limits, default_cost, plan_reference


@dataclass(frozen=True)
class MPCConfig:
    """Settings of :class:`ILQRTracker`.

    ``horizon_s``: planning horizon, s; ``replan_steps``: physics steps between solves;
    ``iterations``: iLQR iterations per solve (``first_iterations`` at the first, which has no
    warm start); ``eps``: finite-difference step of the derivatives; ``onset_band``: steps
    that start with a contact within this distance of switching, m, get one-sided derivatives
    (:func:`.derivatives.trajectory_transitions`); ``mu0``, ``mu_min``,
    ``mu_max``: regularization of ``Q_uu`` (start, floor, ceiling; ×10 on failure, ÷10 on
    success); ``alphas``: line-search step sizes, tried in order; ``feedback``: apply the gains
    ``K`` between solves (else the solution's controls alone); ``shrink``: end the horizon at the
    plan's end (its last state is then the terminal target) rather than past it, where the
    plan's end values would be held as the reference; ``frame_skip``: physics steps per control
    period, each control held over them (module docstring; ``horizon_s`` and ``replan_steps``
    then count control periods).
    """

    horizon_s: float = 0.3
    replan_steps: int = 4
    iterations: int = 2
    first_iterations: int = 4
    eps: float = 1e-6
    onset_band: float = 2e-3
    mu0: float = 1e-6
    mu_min: float = 1e-8
    mu_max: float = 1e4
    alphas: tuple = (1.0, 0.5, 0.25, 0.1, 0.03)
    feedback: bool = True
    shrink: bool = True
    frame_skip: int = 1

    def __post_init__(self):
        if not self.horizon_s > 0 or self.replan_steps < 1 or self.iterations < 1 \
                or self.first_iterations < 1 or not self.eps > 0 or not self.alphas \
                or self.frame_skip < 1:
            raise ValueError(f'invalid MPC settings {self}')


class ILQRTracker:
    """Receding-horizon iLQR tracking of ``plan`` on ``model`` (module docstring).

    :meth:`control` (``data``, the simulation's MjData, read only) → ``ctrl`` (nu,). Counters:
    ``solves``, ``iterations``, ``accepted`` (iterations whose line search lowered the cost),
    ``compute_time_s`` (wall time inside :meth:`control`), ``last_cost``.
    """

    def __init__(self, model, plan, config=None, cost=None):
        self.model, self.plan = model, plan
        self.config = config or MPCConfig()
        self.cost = cost or default_cost(model)
        self.fs = int(self.config.frame_skip)
        self.h = float(model.opt.timestep)         # physics step, s
        self.dt = self.fs * self.h                 # control period, s
        self.T = max(2, int(round(self.config.horizon_s / self.dt)))
        self.Q, self.R, self.Qf = self.cost.matrices(model)
        self.q_diag, self.r_diag = np.diag(self.Q).copy(), np.diag(self.R).copy()
        self.lo, self.hi = clip_limits(model)
        n, nu, T = 2 * model.nv, model.nu, self.T
        self.n, self.nu = n, nu
        self.scratch = mujoco.MjData(model)
        S = T * self.fs
        self._work = (np.zeros((S, n, n)), np.zeros((S, n, nu)), np.zeros((S, n, n)),
                      np.zeros((S, n, nu)))
        self.A, self.B = np.zeros((T, n, n)), np.zeros((T, n, nu))
        self.mu = self.config.mu0
        self.u = None            # (T, nu) controls of the last solution
        self.x = None            # (T+1, n) its states
        self.K = np.zeros((T, nu, n))
        self.t_solve = 0.0       # time of the last solve, s
        self.solves = self.iterations = self.accepted = 0
        self.compute_time_s = 0.0
        self.last_cost = math.nan

    # ------------------------------------------------------------------ pieces of one solve
    def _steps(self, t0):
        """Steps of the horizon from plan time ``t0``: ``T``, or fewer where the plan ends
        sooner (with ``shrink``), at least 2."""
        if not self.config.shrink:
            return self.T
        left = int(math.ceil((self.plan.duration - t0) / self.dt - 1e-9))
        return max(2, min(self.T, left))

    def _reference(self, t0, T):
        return plan_reference(self.plan, t0 + np.arange(T + 1) * self.dt)

    def _rollout(self, x0, t0, warm, u_nom, x_nom=None, k_ff=None, K=None, alpha=0.0):
        """Rollout from ``x0`` of the nominal controls, or of the policy
        ``u_nom + α k_ff + K (x − x_nom)``, each control held over ``frame_skip`` physics steps;
        returns ``(x (T+1, n), u (T, nu), sub)``, ``sub = (x_s (S, n), warm_s (S, nv), near_s
        (S,))`` at the S = T·frame_skip physics steps: the state each starts from, its solver
        warm start and whether it starts near a contact onset."""
        m, d, fs = self.model, self.scratch, self.fs
        T = len(u_nom)
        xs = np.empty((T + 1, self.n))
        us = np.empty((T, self.nu))
        x_s = np.empty((T * fs, self.n))
        warms = np.empty((T * fs, m.nv))
        near = np.zeros(T * fs, dtype=bool)
        set_state(m, d, x0, time=t0, warmstart=warm)
        xs[0] = x0
        lo, hi, band = self.lo, self.hi, self.config.onset_band
        closed = K is not None
        if closed:
            u_open = u_nom + alpha * k_ff
        x = x0
        for k in range(T):
            u = u_open[k] + K[k] @ (xs[k] - x_nom[k]) if closed else u_nom[k]
            u = np.minimum(np.maximum(u, lo), hi)
            us[k] = u
            d.ctrl[:] = u
            for s in range(fs):
                i = k * fs + s
                x_s[i] = x
                warms[i] = d.qacc_warmstart
                mujoco.mj_step(m, d)
                if d.ncon:
                    near[i] = near_contact_onset(d, band)
                x = np.concatenate([d.qpos, d.qvel])
            xs[k + 1] = x
        return xs, us, (x_s, warms, near)

    def _cost(self, xs, us, x_ref, u_ref):
        ex = xs - x_ref
        eu = us - u_ref[:-1]
        run = 0.5 * self.dt * (np.sum(ex[:-1] ** 2 @ self.q_diag) + np.sum(eu ** 2 @ self.r_diag))
        term = 0.5 * ex[-1] @ self.Qf @ ex[-1]
        total = run + term
        return total if np.isfinite(total) else math.inf

    def _derivatives(self, us, sub, t0):
        """``A`` (T, n, n), ``B`` (T, n, nu) of each control period along the rollout ``sub``
        (:meth:`_rollout`): one physics step's, or the chain over ``frame_skip`` of them."""
        x_s, warms, near = sub
        fs = self.fs
        A, B = trajectory_transitions(self.model, self.scratch, x_s, np.repeat(us, fs, axis=0),
                                      warms, t0, self.config.eps, self._work, near)
        if fs == 1:
            self.A, self.B = A, B
            return
        T = len(us)
        A, B = A.reshape(T, fs, self.n, self.n), B.reshape(T, fs, self.n, self.nu)
        Ac, Bc = A[:, 0].copy(), B[:, 0].copy()
        for s in range(1, fs):
            Bc = A[:, s] @ Bc + B[:, s]
            Ac = A[:, s] @ Ac
        self.A, self.B = Ac, Bc

    def _backward(self, xs, us, x_ref, u_ref):
        """Feed-forward steps (T, nu) and gains (T, nu, n), or None when ``Q_uu`` is not
        positive definite at the current regularization."""
        dt, T, nu = self.dt, len(us), self.nu
        ex = xs - x_ref
        gx = dt * self.q_diag * ex              # (T+1, n) running cost gradients
        gu = dt * self.r_diag * (us - u_ref[:-1])
        dQ, dR = dt * self.Q, dt * self.R
        At = np.ascontiguousarray(self.A.transpose(0, 2, 1))
        Bt = np.ascontiguousarray(self.B.transpose(0, 2, 1))
        vx = self.Qf @ ex[-1]
        vxx = self.Qf.copy()
        k_ff = np.empty((T, nu))
        K = np.empty((T, nu, self.n))
        reg = self.mu * np.eye(nu)
        lo_stuck = us <= self.lo + 1e-9
        hi_stuck = us >= self.hi - 1e-9
        for k in range(T - 1, -1, -1):
            a, at, bt = self.A[k], At[k], Bt[k]
            qx = gx[k] + at @ vx
            qu = gu[k] + bt @ vx
            bv = bt @ vxx                       # (nu, n)
            quu = dR + bv @ self.B[k]
            qux = bv @ a
            qxx = dQ + at @ vxx @ a
            h = quu + reg
            if nu == 1:
                if not h[0, 0] > 0:
                    return None
                kk, KK = -qu / h[0, 0], -qux / h[0, 0]
            else:
                if np.any(np.linalg.eigvalsh(h) <= 0):
                    return None
                sol = np.linalg.solve(h, np.column_stack([qu, qux]))
                kk, KK = -sol[:, 0], -sol[:, 1:]
            # controls at a bound that the step pushes past it stay there
            stuck = (lo_stuck[k] & (kk < 0)) | (hi_stuck[k] & (kk > 0))
            if stuck.any():
                kk = np.where(stuck, 0.0, kk)
                KK = np.where(stuck[:, None], 0.0, KK)
            k_ff[k], K[k] = kk, KK
            kt = KK.T
            vx = qx + kt @ (quu @ kk + qu) + qux.T @ kk
            vxx = qxx + kt @ (quu @ KK + qux) + qux.T @ KK
            vxx = 0.5 * (vxx + vxx.T)
        return k_ff, K

    # ------------------------------------------------------------------ the solve
    def solve(self, x0, t0, warm):
        """iLQR from state ``x0`` (n,) at plan time ``t0`` (s); ``warm``: the solver warm start
        (nv,). Updates the solution (``self.u``, ``self.x``, ``self.K``)."""
        cfg = self.config
        T = self._steps(t0)
        x_ref, u_ref = self._reference(t0, T)
        if self.u is None:
            u_nom = u_ref[:-1].copy()
            iterations = cfg.first_iterations
        else:
            shift = max(0, int(round((t0 - self.t_solve) / self.dt)))
            kept = self.u[shift:][:T]
            u_nom = np.concatenate([kept, u_ref[len(kept):T]])
            iterations = cfg.iterations
        xs, us, sub = self._rollout(x0, t0, warm, u_nom)
        cost = self._cost(xs, us, x_ref, u_ref)
        K = np.zeros((T, self.nu, self.n))
        for _ in range(iterations):
            self.iterations += 1
            self._derivatives(us, sub, t0)
            step = None
            while step is None and self.mu <= cfg.mu_max:
                step = self._backward(xs, us, x_ref, u_ref)
                if step is None:
                    self.mu *= 10.0
            if step is None:
                self.mu = cfg.mu_max
                break
            k_ff, K_new = step
            improved = False
            for alpha in cfg.alphas:
                xn, un, sn = self._rollout(x0, t0, warm, us, xs, k_ff, K_new, alpha)
                c = self._cost(xn, un, x_ref, u_ref)
                if c < cost:
                    xs, us, sub, cost, K = xn, un, sn, c, K_new
                    improved = True
                    break
            if improved:
                self.accepted += 1
                self.mu = max(cfg.mu_min, self.mu / 10.0)
            else:
                self.mu = min(cfg.mu_max, self.mu * 10.0)
                K = K_new    # the gains of the nominal are still the best local feedback
                break
        self.x, self.u, self.K = xs, us, K
        self.t_solve = t0
        self.solves += 1
        self.last_cost = cost

    def control(self, data):
        """``ctrl`` (nu,) for ``data``'s state: a new solve every ``replan_steps`` control
        periods, the last solution's policy in between (call it once per control period)."""
        t0 = time.perf_counter()
        x = state_of(data)
        j = int(round((data.time - self.t_solve) / self.dt)) if self.u is not None else None
        if j is None or j >= self.config.replan_steps or j >= len(self.u):
            self.solve(x, float(data.time), np.array(data.qacc_warmstart))
            j = 0
        u = self.u[j] + self.K[j] @ (x - self.x[j]) if self.config.feedback else self.u[j]
        if not np.all(np.isfinite(u)):      # a solve from a diverging state: the plan's controls
            u = plan_reference(self.plan, data.time)[1]
        u = np.clip(u, self.lo, self.hi)
        self.compute_time_s += time.perf_counter() - t0
        return u
