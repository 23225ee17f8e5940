"""Time-varying LQR on a plan (the cheap tracking baseline), and the tracking cost it shares
with the iLQR tracker (:mod:`.ilqr`). ROS-free.

Tracking cost of a trajectory ``x_0 … x_T`` (``x = (qpos, qvel)``, n = 2 nv) under controls
``u_0 … u_{T-1}`` (MuJoCo ``ctrl``, nu) against the plan's ``x̄_k, ū_k``::

    J = Σ_k dt [ ½ (x_k − x̄_k)ᵀ Q (x_k − x̄_k) + ½ (u_k − ū_k)ᵀ R (u_k − ū_k) ]
        + ½ (x_T − x̄_T)ᵀ Q_f (x_T − x̄_T),

``Q = diag(q)``, ``R = diag(r_τ g²)`` (a weight per squared joint torque ``τ = g u``, ``g`` the
actuator gears), ``Q_f = terminal · Q``. :func:`riccati` is the discrete Riccati recursion of
that cost on the linearization ``δx_{k+1} = A_k δx_k + B_k δu_k``; :class:`TVLQRTracker`
linearizes MuJoCo along the plan once (:func:`.derivatives.transition` at the plan's states)
and applies ``u = ū(t) + K_k (x − x̄(t))``, clipped to the control range.

The linearization sits on the plan, where the foot touches the ground within a fraction of a
millimetre: MuJoCo's contact switches on and off from one step to the next there, and the gains
mix stance and flight. That is why this is the baseline and :mod:`.ilqr` the default.
"""
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from .derivatives import set_state, state_of, transition


@dataclass(frozen=True)
class TrackingCost:
    """Diagonal weights of the tracking cost (module docstring), per second of tracking.

    ``qpos`` (nq,), ``qvel`` (nv,): per squared coordinate error; ``torque`` (nu,): per squared
    joint-torque deviation from the plan, 1/(N m)²; ``terminal``: ``Q_f = terminal · Q``.
    """

    qpos: tuple
    qvel: tuple
    torque: tuple
    terminal: float = 0.5

    def matrices(self, model):
        """``(Q (n, n), R (nu, nu), Q_f (n, n))`` of ``model`` (R on ``ctrl``: ``r_τ g²``)."""
        gear = np.asarray(model.actuator_gear[:, 0], dtype=float)
        q = np.diag(np.concatenate([self.qpos, self.qvel]).astype(float))
        r = np.diag(np.asarray(self.torque, dtype=float) * gear ** 2)
        return q, r, self.terminal * q


def default_cost(model):
    """Root x, z and pitch weighted 300 per m² (rad²), actuated joints 10, the root's velocities
    1, the joints' 0.1, and torques 1e-4 per (N m)² (10 N m off the plan cost as much as 5.8 mm
    of root error held for the same time); the terminal weight 0.5 (``TrackingCost``). Chosen
    by tracking the shipped plans (docs/tracking.md)."""
    nq, nv, nu = model.nq, model.nv, model.nu
    wq = np.full(nq, 10.0)
    wq[:min(3, nq)] = 300.0
    wv = np.full(nv, 0.1)
    wv[:min(3, nv)] = 1.0
    return TrackingCost(qpos=tuple(wq), qvel=tuple(wv), torque=tuple(np.full(nu, 1e-4)))


def riccati(A, B, Q, R, Qf, dt=1.0):
    """Finite-horizon discrete LQR: gains ``K`` (T, nu, n) and cost-to-go ``P`` (T+1, n, n).

    ``A`` (T, n, n), ``B`` (T, n, nu); stage cost ``dt (½ xᵀQx + ½ uᵀRu)`` (``Q`` (n, n) or
    (T, n, n), ``R`` (nu, nu)), terminal ``½ xᵀ Q_f x``. Backwards from ``P_T = Q_f``::

        K_k = −(dt R + B_kᵀ P_{k+1} B_k)⁻¹ B_kᵀ P_{k+1} A_k,
        P_k = dt Q_k + A_kᵀ P_{k+1} (A_k + B_k K_k),

    and the optimal control is ``u_k = K_k x_k``.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    T, n = A.shape[0], A.shape[1]
    Q = np.broadcast_to(np.asarray(Q, dtype=float), (T, n, n))
    P = np.empty((T + 1, n, n))
    K = np.empty((T, B.shape[2], n))
    P[T] = Qf
    for k in range(T - 1, -1, -1):
        a, b, p = A[k], B[k], P[k + 1]
        pb = p @ b
        K[k] = -np.linalg.solve(dt * R + b.T @ pb, pb.T @ a)
        pk = dt * Q[k] + a.T @ p @ (a + b @ K[k])
        P[k] = 0.5 * (pk + pk.T)
    return K, P


def plan_reference(plan, times):
    """``(x̄ (T, n), ū (T, nu))`` of ``plan`` at ``times`` (T,), relative to its start."""
    q, v, u, _ = plan.at(np.asarray(times, dtype=float))
    return np.concatenate([q, v], axis=-1), u


def clip_limits(model):
    """``(lo, hi)`` (nu,) of the controls: the ``ctrlrange`` of limited actuators, else ±inf."""
    limited = model.actuator_ctrllimited.astype(bool)
    return (np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf),
            np.where(limited, model.actuator_ctrlrange[:, 1], np.inf))


class TVLQRTracker:
    """TVLQR on ``plan`` (a core :class:`~ciscvx_core.plan.Plan` whose ``ctrl`` fits ``model``).

    At construction: the plan's states and controls at every physics step ``k dt`` of its
    duration, MuJoCo's one-step derivatives there (:func:`.derivatives.transition`) and the
    Riccati gains (:func:`riccati`); ``gain_time_s`` is what that took.
    :meth:`control` (``data``) → ``ctrl`` (nu,) at ``data.time``.
    """

    def __init__(self, model, plan, cost=None, eps=1e-6):
        t0 = time.perf_counter()
        self.model, self.plan = model, plan
        self.cost = cost or default_cost(model)
        self.dt = float(model.opt.timestep)
        n_steps = max(1, int(np.ceil(plan.duration / self.dt - 1e-9)))
        self.times = np.arange(n_steps + 1) * self.dt
        self.x_ref, self.u_ref = plan_reference(plan, self.times)
        data = mujoco.MjData(model)
        n, nu = 2 * model.nv, model.nu
        A, B = np.empty((n_steps, n, n)), np.empty((n_steps, n, nu))
        work = (np.zeros((n, n)), np.zeros((n, nu)), np.zeros((n, n)), np.zeros((n, nu)))
        for k in range(n_steps):
            set_state(model, data, self.x_ref[k], self.u_ref[k], self.times[k])
            mujoco.mj_forward(model, data)     # the constraint solver's warm start of x̄_k
            A[k], B[k] = transition(model, data, eps, out=work)
        Q, R, Qf = self.cost.matrices(model)
        self.K, self.P = riccati(A, B, Q, R, Qf, self.dt)
        self.lo, self.hi = clip_limits(model)
        self.gain_time_s = time.perf_counter() - t0
        self.compute_time_s = 0.0

    def control(self, data):
        """``ū(t) + K_k (x − x̄(t))`` clipped (k: the physics step of ``data.time``)."""
        t0 = time.perf_counter()
        k = min(int(round(data.time / self.dt)), len(self.K) - 1)
        x_ref, u_ref = plan_reference(self.plan, data.time)
        u = np.clip(u_ref + self.K[k] @ (state_of(data) - x_ref), self.lo, self.hi)
        self.compute_time_s += time.perf_counter() - t0
        return u
