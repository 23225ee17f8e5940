"""Predictive sampling (Howell et al., "Predictive Sampling: Real-time Behaviour Synthesis with
MuJoCo", arXiv 2212.00541) on MuJoCo's batched rollouts (``mujoco.rollout``). ROS-free.

The algorithm, as in MuJoCo MPC:

1. the policy is a spline over the planning horizon: ``P`` knots (``n_knots``) at uniformly spaced
   times ``t0 + i H / (P - 1)``, one value per actuator, interpolated with zero-order hold,
   linear or cubic (finite-difference slopes, an interpolating Hermite spline);
2. each planning step, the nominal knots (the best of the last step, re-sampled on a knot grid
   that starts at the current time: the receding horizon) and ``n_samples - 1`` candidates —
   optional extra candidates (e.g. a feed-forward plan) and Gaussian perturbations of the
   nominal knots, ``knots + noise * half_range * N(0, I)``, clipped to the control range — are
   rolled out from the current state with MuJoCo;
3. the candidate with the lowest objective is kept (the nominal is candidate 0, so the kept plan
   is never worse than the nominal on the sampled objective) and its first control is applied.

Controls are held constant over one control period (``frame_skip`` physics steps), as an
environment with a frame skip applies them, so a rollout predicts exactly what the environment
does with the same model.

Two objectives ship here: :class:`TrackingObjective` (LQR-style: state error and torque deviation
from a reference plan) used by :class:`PlanTracker`; task rewards live with their task (e.g.
``experiments.cheetah_env.BaselineObjective``). An objective is a callable
``objective(rollouts) -> (B,)`` costs over a :class:`Rollouts` batch. The reference is a core
:class:`~ciscvx_core.plan.Plan`, read through :meth:`Plan.at <ciscvx_core.plan.Plan.at>` (the one
interpolation of a plan in the code base; :class:`PlanReference` is a view over it).
"""
from dataclasses import dataclass, field

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from ..dynamics.terrain import Terrain
from ..plan import Plan

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS

SPLINE_KINDS = ('zero', 'linear', 'cubic')


# ------------------------------------------------------------------------------------------------
# Spline policy
# ------------------------------------------------------------------------------------------------
def spline_eval(knot_times, knots, times, kind='cubic'):
    """Evaluate splines through ``knots`` at ``times``.

    ``knot_times`` (P,) increasing; ``knots`` (..., P, nu); ``times`` (T,). Returns (..., T, nu).
    Times outside ``[knot_times[0], knot_times[-1]]`` take the end values (constant
    extrapolation). ``zero``: the value of the last knot at or before ``t``; ``linear``: piecewise
    linear; ``cubic``: Hermite with finite-difference slopes (one-sided at the ends), which
    interpolates the knots and is C1.
    """
    if kind not in SPLINE_KINDS:
        raise ValueError(f'unknown spline kind {kind!r}; known: {", ".join(SPLINE_KINDS)}')
    kt = np.asarray(knot_times, dtype=float)
    kn = np.asarray(knots, dtype=float)
    t = np.clip(np.asarray(times, dtype=float), kt[0], kt[-1])
    P = kt.shape[0]
    if P == 1:
        return np.repeat(kn, t.shape[0], axis=-2)
    i = np.clip(np.searchsorted(kt, t, side='right') - 1, 0, P - 2)      # segment of each t
    h = kt[i + 1] - kt[i]
    s = ((t - kt[i]) / h)[:, None]                                         # (T, 1) in [0, 1]
    p0, p1 = kn[..., i, :], kn[..., i + 1, :]
    if kind == 'zero':
        return np.where(s >= 1.0, p1, p0)
    if kind == 'linear':
        return p0 + s * (p1 - p0)
    slope = np.diff(kn, axis=-2) / np.diff(kt)[:, None]                    # (..., P-1, nu)
    m = np.concatenate([slope[..., :1, :], 0.5 * (slope[..., 1:, :] + slope[..., :-1, :]),
                        slope[..., -1:, :]], axis=-2)                      # (..., P, nu)
    m0, m1 = m[..., i, :] * h[:, None], m[..., i + 1, :] * h[:, None]
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * p1
            + (s3 - s2) * m1)


class SplinePolicy:
    """Open-loop control spline over a receding horizon: ``n_knots`` knots spread uniformly over
    ``[t0, t0 + horizon]``; values clipped to ``[lower, upper]`` per actuator."""

    def __init__(self, n_knots, horizon, lower, upper, kind='cubic', t0=0.0, knots=None):
        if n_knots < 1:
            raise ValueError(f'n_knots must be >= 1, got {n_knots}')
        if horizon <= 0:
            raise ValueError(f'horizon must be > 0, got {horizon}')
        if kind not in SPLINE_KINDS:
            raise ValueError(f'unknown spline kind {kind!r}; known: {", ".join(SPLINE_KINDS)}')
        self.n_knots, self.horizon, self.kind = int(n_knots), float(horizon), kind
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.t0 = float(t0)
        nu = self.lower.shape[0]
        self.knots = (np.zeros((self.n_knots, nu)) if knots is None
                      else np.clip(np.asarray(knots, dtype=float), self.lower, self.upper))

    @property
    def knot_times(self):
        if self.n_knots == 1:
            return np.array([self.t0])
        return self.t0 + np.linspace(0.0, self.horizon, self.n_knots)

    def __call__(self, times, knots=None):
        """Controls at absolute ``times`` (T,) → (T, nu); or, for a batch of knots (B, P, nu),
        (B, T, nu)."""
        k = self.knots if knots is None else knots
        return np.clip(spline_eval(self.knot_times, k, times, self.kind), self.lower, self.upper)

    def shift(self, t0):
        """Receding horizon: move the knot grid to start at ``t0``, the new knot values being the
        old spline at the new knot times (held constant past the old horizon)."""
        t0 = float(t0)
        new_times = t0 + (np.linspace(0.0, self.horizon, self.n_knots) if self.n_knots > 1
                          else np.zeros(1))
        self.knots = self(new_times)
        self.t0 = t0

    def set_from(self, fn, t0=None):
        """Knots from a function of time ``fn(times) -> (P, nu)`` (e.g. a plan's controls)."""
        if t0 is not None:
            self.t0 = float(t0)
        self.knots = np.clip(np.asarray(fn(self.knot_times), dtype=float), self.lower, self.upper)


# ------------------------------------------------------------------------------------------------
# Sampler
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SamplerConfig:
    """Parameters of predictive sampling.

    Attributes:
        n_samples: rollouts per planning step, the nominal included (MJPC default: 10; we use
            64-128 for HalfCheetah).
        horizon_s: planning horizon, s (rounded to whole control periods).
        n_knots: spline points over the horizon.
        spline: ``zero`` | ``linear`` | ``cubic``.
        noise: standard deviation of the Gaussian knot perturbations, as a fraction of each
            actuator's half control range.
        frame_skip: physics steps per control period (controls are held over it).
        nthread: threads of ``mujoco.rollout`` (0 or 1: the calling thread).
        seed: seed of the perturbations.
    """

    n_samples: int = 64
    horizon_s: float = 0.5
    n_knots: int = 4
    spline: str = 'cubic'
    noise: float = 0.3
    frame_skip: int = 1
    nthread: int = 1
    seed: int = 0

    def __post_init__(self):
        if self.n_samples < 1:
            raise ValueError(f'n_samples must be >= 1, got {self.n_samples}')
        if self.horizon_s <= 0 or self.noise < 0 or self.frame_skip < 1:
            raise ValueError('horizon_s must be > 0, noise >= 0 and frame_skip >= 1')
        if self.spline not in SPLINE_KINDS:
            raise ValueError(f'unknown spline {self.spline!r}; known: {", ".join(SPLINE_KINDS)}')

    def as_dict(self):
        return dict(n_samples=self.n_samples, horizon_s=self.horizon_s, n_knots=self.n_knots,
                    spline=self.spline, noise=self.noise, frame_skip=self.frame_skip,
                    nthread=self.nthread, seed=self.seed)


@dataclass
class Rollouts:
    """A batch of rollouts at the control rate.

    ``qpos`` (B, K+1, nq) and ``qvel`` (B, K+1, nv): the initial state, then the state after each
    control period; ``ctrl`` (B, K, nu) the control held over period k; ``times`` (K+1,) absolute
    times of those states; ``dt`` the control period; ``sensordata`` (B, K·frame_skip, ns) per
    physics step (as recorded by ``mujoco.rollout``); ``model`` the MjModel.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    times: np.ndarray
    dt: float
    sensordata: np.ndarray
    model: object


@dataclass
class PlanStep:
    """Outcome of one planning step: the applied control, the kept candidate and all costs."""

    action: np.ndarray
    best: int
    costs: np.ndarray
    knots: np.ndarray
    rollouts: Rollouts = field(repr=False, default=None)

    @property
    def nominal_cost(self):
        return float(self.costs[0])

    @property
    def best_cost(self):
        return float(self.costs[self.best])


class PredictiveSampler:
    """Predictive sampling with a spline policy on ``mujoco.rollout``.

    ``model``: the MjModel used for planning (the same as the plant's for an exact prediction;
    it may carry extra sensors for the objective). ``objective(rollouts) -> (B,)`` costs.
    Call :meth:`plan` once per control period with the current full physics state; use as a
    context manager (or call :meth:`close`) to release the rollout thread pool.
    """

    def __init__(self, model, objective, config=SamplerConfig()):
        self.model, self.objective, self.config = model, objective, config
        self.dt = config.frame_skip * model.opt.timestep
        self.n_steps = max(1, int(round(config.horizon_s / self.dt)))
        lower = np.full(model.nu, -np.inf)
        upper = np.full(model.nu, np.inf)
        limited = model.actuator_ctrllimited.astype(bool)
        lower[limited] = model.actuator_ctrlrange[limited, 0]
        upper[limited] = model.actuator_ctrlrange[limited, 1]
        self.half_range = np.where(limited, 0.5 * (upper - lower), 1.0)
        self.policy = SplinePolicy(config.n_knots, self.n_steps * self.dt, lower, upper,
                                   kind=config.spline)
        self.rng = np.random.default_rng(config.seed)
        nthread = max(0, int(config.nthread))
        self._pool = mj_rollout.Rollout(nthread=nthread if nthread > 1 else 0)
        self._datas = [mujoco.MjData(model) for _ in range(max(1, nthread))]
        self.nstate = mujoco.mj_stateSize(model, STATE_SPEC)

    # -- lifetime --------------------------------------------------------------------------------
    def close(self):
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:      # interpreter shutdown
            pass

    # -- planning --------------------------------------------------------------------------------
    def reset(self, knots=None, t0=0.0, seed=None):
        """Nominal knots (default zeros) at ``t0``; optionally reseed the perturbations."""
        self.policy.t0 = float(t0)
        self.policy.knots = (np.zeros_like(self.policy.knots) if knots is None
                             else np.clip(knots, self.policy.lower, self.policy.upper))
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def control_times(self, t0):
        """Start times of the K control periods of the horizon from ``t0``."""
        return t0 + self.dt * np.arange(self.n_steps)

    def candidates(self, extra=()):
        """(B, P, nu) knots: nominal, the ``extra`` ones, then Gaussian perturbations."""
        nominal = self.policy.knots
        cands = [nominal] + [np.clip(np.asarray(e, dtype=float), self.policy.lower,
                                     self.policy.upper) for e in extra]
        n_pert = max(0, self.config.n_samples - len(cands))
        eps = self.rng.standard_normal((n_pert,) + nominal.shape)
        pert = nominal + self.config.noise * self.half_range * eps
        pert = np.clip(pert, self.policy.lower, self.policy.upper)
        return np.concatenate([np.stack(cands), pert], axis=0)

    def rollout(self, state, knots, warmstart=None):
        """Roll every knot set (B, P, nu) out from ``state`` (full physics state)."""
        t0 = float(state[0])
        ctrl = self.policy(self.control_times(t0), knots)                       # (B, K, nu)
        phys = np.repeat(ctrl, self.config.frame_skip, axis=1)                   # (B, S, nu)
        B = ctrl.shape[0]
        init = np.tile(np.asarray(state, dtype=float), (B, 1))
        kw = {}
        if warmstart is not None:
            kw['initial_warmstart'] = np.tile(np.asarray(warmstart, dtype=float), (B, 1))
        states, sens = self._pool.rollout(self.model, self._datas, init, phys, **kw)
        nq, nv = self.model.nq, self.model.nv
        fs = self.config.frame_skip
        at_ctrl = states[:, fs - 1::fs, :]                                       # (B, K, ns)
        qpos = np.concatenate([init[:, None, 1:1 + nq], at_ctrl[:, :, 1:1 + nq]], axis=1)
        qvel = np.concatenate([init[:, None, 1 + nq:1 + nq + nv],
                               at_ctrl[:, :, 1 + nq:1 + nq + nv]], axis=1)
        times = t0 + self.dt * np.arange(self.n_steps + 1)
        return Rollouts(qpos=qpos, qvel=qvel, ctrl=ctrl, times=times, dt=self.dt,
                        sensordata=sens, model=self.model)

    def plan(self, state, extra=(), warmstart=None, keep_rollouts=False):
        """One predictive-sampling step from ``state`` (``mj_getState`` with
        ``mjSTATE_FULLPHYSICS``; its first entry is the time). Returns a :class:`PlanStep`; the
        kept knots become the nominal of the next step."""
        state = np.asarray(state, dtype=float)
        self.policy.shift(state[0])
        knots = self.candidates(extra)
        ro = self.rollout(state, knots, warmstart)
        costs = np.asarray(self.objective(ro), dtype=float)
        costs = np.where(np.isfinite(costs), costs, np.inf)
        best = int(np.argmin(costs))              # ties keep the lowest index: the nominal first
        self.policy.knots = knots[best]
        return PlanStep(action=ro.ctrl[best, 0].copy(), best=best, costs=costs,
                        knots=knots[best].copy(), rollouts=ro if keep_rollouts else None)


def get_state(model, data):
    """The full physics state of ``data`` (time first), as :meth:`PredictiveSampler.plan`
    expects."""
    s = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
    mujoco.mj_getState(model, data, s, STATE_SPEC)
    return s


# ------------------------------------------------------------------------------------------------
# Reference plan and tracking
# ------------------------------------------------------------------------------------------------
def plan_from_trajectory(t, qpos, qvel, ctrl, tau):
    """A :class:`~ciscvx_core.plan.Plan` that carries only a trajectory (no robot, terrain or
    contact quantities): ``t`` (M,) non-decreasing (an impact node appears twice: pre, then
    post), ``qpos`` (M, nq), ``qvel`` (M, nv), ``ctrl`` (M, nu), ``tau`` (M, nu) joint torques.
    Raises ValueError for times that decrease or arrays of another length."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 1 or np.any(np.diff(t) < 0):
        raise ValueError('plan times must be a non-empty non-decreasing 1-D array')
    arrays = {k: np.asarray(v, dtype=float) for k, v in
              zip(PlanReference.FIELDS, (qpos, qvel, ctrl, tau))}
    for k, v in arrays.items():
        if v.shape[0] != t.size:
            raise ValueError(f'plan field {k} has {v.shape[0]} rows, t has {t.size}')
    return Plan(robot='', mjcf_path='', terrain=Terrain(), joint_names=(), actuator_names=(),
                contact_names=(), t_nodes=None, t=t, contact_force=None, contact_impulse=None,
                sd=None, xmax=None, contact_mode=None, impact=None, **arrays)


class PlanReference:
    """The reference of the tracking objective: a thin view over :meth:`Plan.at
    <ciscvx_core.plan.Plan.at>` (the one interpolation of a plan; times relative to the plan's
    start, right-continuous at impacts, end values held) that returns a dict.

    ``plan``: a :class:`~ciscvx_core.plan.Plan` (e.g. from a solve, or the tracker's replay).
    """

    FIELDS = ('qpos', 'qvel', 'ctrl', 'tau')

    def __init__(self, plan):
        self.plan = plan

    @classmethod
    def from_arrays(cls, arrays, gear=None):
        """From a mapping with ``t, qpos, qvel, ctrl, tau`` (``solution.npz``,
        ``io.outputs.npz_arrays``); without ``tau``, ``gear * ctrl`` (needs ``gear``)."""
        if arrays.get('tau') is None:
            if gear is None:
                raise ValueError('the plan has no tau: pass the actuator gears')
            arrays = dict(arrays, tau=np.asarray(arrays['ctrl']) * np.asarray(gear))
        return cls(plan_from_trajectory(*(np.asarray(arrays[k]) for k in ('t',) + cls.FIELDS)))

    @property
    def duration(self):
        return self.plan.duration

    def at(self, times):
        """Dict of (T, ·) arrays (``qpos``, ``qvel``, ``ctrl``, ``tau``) at ``times`` (T,)."""
        return dict(zip(self.FIELDS, self.plan.at(np.asarray(times, dtype=float))))


@dataclass(frozen=True)
class TrackingWeights:
    """Weights of :class:`TrackingObjective` (per control period, times the period dt):
    ``qpos`` and ``qvel`` per coordinate (diagonal Q), ``torque`` per actuator (diagonal R, on
    joint torques in N·m), ``terminal``: multiplier of the state term at the horizon's end."""

    qpos: tuple
    qvel: tuple
    torque: tuple
    terminal: float = 1.0


def default_tracking_weights(model):
    """Root (x, z, pitch) errors weighted 30, joint angles 1, velocities 0.1, torques 1e-5 per
    (N·m)^2 (100 N·m off the plan costs as much as 0.32 rad of joint error)."""
    nq, nv, nu = model.nq, model.nv, model.nu
    wq = np.ones(nq)
    wq[:min(3, nq)] = 30.0
    return TrackingWeights(qpos=tuple(wq), qvel=tuple(0.1 * np.ones(nv)),
                           torque=tuple(1e-5 * np.ones(nu)), terminal=1.0)


class TrackingObjective:
    """LQR-style tracking cost of a plan:
    ``Σ_k dt [ (q_k - q̄_k)ᵀ Q_q (q_k - q̄_k) + (v_k - v̄_k)ᵀ Q_v (v_k - v̄_k)
    + (g∘u_k - τ̄_k)ᵀ R (g∘u_k - τ̄_k) ]`` over the horizon (states after each control period,
    the last one times ``terminal``), ``g`` the actuator gears (joint torque = g ∘ u).
    Hinge coordinates' errors are not wrapped (planar robots with joint limits)."""

    def __init__(self, reference, model, weights=None):
        self.reference = reference
        self.weights = weights or default_tracking_weights(model)
        self.gear = np.asarray(model.actuator_gear[:, 0], dtype=float)
        self.wq = np.asarray(self.weights.qpos, dtype=float)
        self.wv = np.asarray(self.weights.qvel, dtype=float)
        self.wu = np.asarray(self.weights.torque, dtype=float)

    def __call__(self, ro):
        ref_x = self.reference.at(ro.times[1:])                      # states after each period
        ref_u = self.reference.at(ro.times[:-1])                     # torques over each period
        eq = ro.qpos[:, 1:] - ref_x['qpos']
        ev = ro.qvel[:, 1:] - ref_x['qvel']
        state = (eq * eq) @ self.wq + (ev * ev) @ self.wv           # (B, K)
        state[:, -1] *= self.weights.terminal
        eu = ro.ctrl * self.gear - ref_u['tau']
        torque = (eu * eu) @ self.wu
        return ro.dt * np.sum(state + torque, axis=1)


class PlanTracker:
    """Closed-loop tracking of a plan by predictive sampling (a tracker mode besides PD).

    ``plan``: a :class:`~ciscvx_core.plan.Plan`, a :class:`PlanReference` or a mapping with
    ``t, qpos, qvel, ctrl, tau``.
    Each call to :meth:`control` replans from the current state: the nominal (last kept knots,
    at the start the plan's own controls), the plan's feed-forward controls on the current knot
    grid, and Gaussian perturbations are rolled out and scored with :class:`TrackingObjective`.
    Call it once per control period of ``config.frame_skip`` physics steps of ``model``; a loop
    that steps one physics step at a time (the tracker node) calls it every ``frame_skip`` steps
    and holds the control in between.
    """

    def __init__(self, model, plan, config=SamplerConfig(), weights=None, feedforward=True):
        if isinstance(plan, Plan):
            plan = PlanReference(plan)
        self.reference = plan if isinstance(plan, PlanReference) else \
            PlanReference.from_arrays(plan, gear=model.actuator_gear[:, 0])
        self.objective = TrackingObjective(self.reference, model, weights)
        self.sampler = PredictiveSampler(model, self.objective, config)
        self.feedforward = bool(feedforward)
        self.model = model
        self.reset()

    def reset(self, t0=0.0, seed=None):
        """Start over at time ``t0`` with the plan's controls as the nominal."""
        self.sampler.reset(self._plan_knots(t0), t0=t0, seed=seed)
        self.last = None

    def _plan_knots(self, t0):
        pol = self.sampler.policy
        times = t0 + (np.linspace(0.0, pol.horizon, pol.n_knots) if pol.n_knots > 1
                      else np.zeros(1))
        return self.reference.at(times)['ctrl']

    def control(self, state, warmstart=None):
        """Control for the next period from a full physics state (time first)."""
        extra = (self._plan_knots(float(state[0])),) if self.feedforward else ()
        self.last = self.sampler.plan(state, extra=extra, warmstart=warmstart)
        return self.last.action

    def control_from_data(self, data):
        """:meth:`control` from an ``MjData`` of the same model."""
        return self.control(get_state(self.model, data), warmstart=data.qacc_warmstart)

    def close(self):
        self.sampler.close()


def rollout_reference(model, qpos, qvel, controls, frame_skip=1, t0=0.0):
    """A feasible reference plan: roll the control sequence ``controls`` (K, nu), each held for
    ``frame_skip`` physics steps, out in MuJoCo from ``(qpos, qvel)`` at ``t0``. Returns the
    arrays of a plan (``t``, ``qpos``, ``qvel``, ``ctrl``, ``tau``; K+1 rows at the control
    period, the control of the last row repeated) for :meth:`PlanReference.from_arrays`."""
    d = mujoco.MjData(model)
    d.time, d.qpos[:], d.qvel[:] = t0, qpos, qvel
    mujoco.mj_forward(model, d)
    state = get_state(model, d)
    ctrl = np.clip(np.asarray(controls, dtype=float), model.actuator_ctrlrange[:, 0],
                   model.actuator_ctrlrange[:, 1])
    phys = np.repeat(ctrl, frame_skip, axis=0)[None]
    states, _ = mj_rollout.rollout(model, d, state[None], phys)
    at = states[0, frame_skip - 1::frame_skip]
    nq, nv = model.nq, model.nv
    u = np.concatenate([ctrl, ctrl[-1:]], axis=0)
    return dict(t=np.concatenate([[t0], at[:, 0]]),
                qpos=np.concatenate([state[None, 1:1 + nq], at[:, 1:1 + nq]]),
                qvel=np.concatenate([state[None, 1 + nq:1 + nq + nv], at[:, 1 + nq:1 + nq + nv]]),
                ctrl=u, tau=u * model.actuator_gear[:, 0])
