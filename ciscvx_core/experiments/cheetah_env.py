"""Gymnasium HalfCheetah-v5 helpers for the Sec. VI-C study: the planning model, the standalone
baseline objective, closed-loop runs on the real env and scoring with the env's own reward.

The env: ``gymnasium.make('HalfCheetah-v5')``, frame_skip 5 on a 0.01 s timestep (control
period dt = 0.05 s, 64 env steps in 3.2 s); reward per step ``(x_after - x_before)/dt -
0.1 |a|^2`` (forward_reward_weight 1, ctrl_cost_weight 0.1); ``env.reset(seed=s)`` draws
``init_qpos + U(-0.1, 0.1)`` and ``init_qvel + 0.1 N(0, 1)``. The env never terminates.
"""
import os
import warnings
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np

from ..control.predictive_sampling import get_state

ENV_ID = 'HalfCheetah-v5'
FEET = ('bfoot', 'ffoot')
# Metrics (fixed, independent of the planner's discard thresholds): a fall is an onset of
# |torso pitch| > FALL_PITCH or torso height < FALL_HEIGHT (torso frame origin z; 0.62 m standing).
FALL_PITCH = 1.0
FALL_HEIGHT = 0.3
CONTACT_EPS = 0.005     # a foot is in contact when its capsule's lowest point is below this, m


def xml_path():
    """Gymnasium's own half_cheetah.xml (the model of the env and of ``robots``)."""
    return os.path.join(os.path.dirname(gym.__file__), 'envs', 'mujoco', 'assets',
                        'half_cheetah.xml')


def make_env(**kwargs):
    """``gymnasium.make('HalfCheetah-v5', **kwargs)`` (the real env, default settings)."""
    return gym.make(ENV_ID, **kwargs)


def planning_model():
    """The env's MJCF compiled with extra sensors (position and z axis of each foot capsule) for
    the gait term; sensors do not change the dynamics, so rollouts match the env step for step.
    """
    spec = mujoco.MjSpec.from_file(xml_path())
    for g in FEET:
        spec.add_sensor(name=g + '_pos', type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=g)
        spec.add_sensor(name=g + '_zaxis', type=mujoco.mjtSensor.mjSENS_FRAMEZAXIS,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=g)
    with warnings.catch_warnings():     # the MJCF's deprecated settotalmass (harmless here)
        warnings.filterwarnings('ignore', message='.*settotalmass.*')
        return spec.compile()


def foot_clearance(model, sensordata):
    """Lowest point of each foot capsule above z = 0, (..., 2), from :func:`planning_model`'s
    sensors: ``z_centre - half_length |axis_z| - radius``."""
    out = []
    for i, g in enumerate(FEET):
        gid = model.geom(g).id
        r, h = model.geom_size[gid, 0], model.geom_size[gid, 1]
        pz = sensordata[..., 6 * i + 2]
        az = sensordata[..., 6 * i + 5]
        out.append(pz - h * np.abs(az) - r)
    return np.stack(out, axis=-1)


def torso_z0(model):
    """z of the torso frame at rootz = 0 (body_pos of the torso)."""
    return float(model.body_pos[model.body('torso').id, 2])


@dataclass(frozen=True)
class BaselineWeights:
    """The standalone baseline reward (paper Sec. VI-C), per control period:
    ``forward * v_x - ctrl * |a|^2 + gait * g``, summed over the horizon and negated as a cost.
    ``v_x = (x_after - x_before)/dt`` and ``ctrl = 0.1`` reproduce the env's own reward; ``g`` in
    [-1, 1] is the gait-phasing term: the fraction of physics steps where each foot's contact
    matches an alternating clock (back foot down while ``sin(2 pi gait_hz t) >= 0``, front foot
    down otherwise), mapped to [-1, 1]. A rollout whose state passes ``|pitch| > pitch_crit`` or
    torso height ``< height_crit`` at any control period is discarded: its cost gets
    ``discard`` (more the earlier it fails, so that a choice remains if all fail).
    """

    forward: float = 1.0
    ctrl: float = 0.1
    gait: float = 0.5
    gait_hz: float = 3.0
    pitch_crit: float = 0.8
    height_crit: float = 0.35
    discard: float = 1e4

    def as_dict(self):
        return dict(forward=self.forward, ctrl=self.ctrl, gait=self.gait, gait_hz=self.gait_hz,
                    pitch_crit=self.pitch_crit, height_crit=self.height_crit,
                    discard=self.discard)


class BaselineObjective:
    """Cost of a ``control.predictive_sampling.Rollouts`` batch under :class:`BaselineWeights`
    (needs :func:`planning_model`'s sensors when ``gait != 0``)."""

    def __init__(self, model, weights=BaselineWeights()):
        self.model, self.w = model, weights
        self.z0 = torso_z0(model)

    def failed(self, ro):
        """(B, K) bool: state after period k past the critical pitch or height."""
        pitch = ro.qpos[:, 1:, 2]
        height = ro.qpos[:, 1:, 1] + self.z0
        return (np.abs(pitch) > self.w.pitch_crit) | (height < self.w.height_crit)

    def gait_term(self, ro):
        """(B, K) gait-phasing term in [-1, 1]."""
        B, K = ro.ctrl.shape[:2]
        fs = ro.sensordata.shape[1] // K
        contact = foot_clearance(self.model, ro.sensordata) < CONTACT_EPS          # (B, S, 2)
        t = ro.times[0] + self.model.opt.timestep * np.arange(K * fs)
        back = np.sin(2 * np.pi * self.w.gait_hz * t) >= 0
        want = np.stack([back, ~back], axis=-1)                                    # (S, 2)
        match = (contact == want).mean(axis=-1).reshape(B, K, fs).mean(axis=-1)
        return 2.0 * match - 1.0

    def reward(self, ro):
        """(B, K) reward per control period (without the discard)."""
        vx = np.diff(ro.qpos[:, :, 0], axis=1) / ro.dt
        r = self.w.forward * vx - self.w.ctrl * np.sum(ro.ctrl ** 2, axis=-1)
        if self.w.gait:
            r = r + self.w.gait * self.gait_term(ro)
        return r

    def __call__(self, ro):
        cost = -np.sum(self.reward(ro), axis=1)
        fail = self.failed(ro)
        K = fail.shape[1]
        first = np.where(fail.any(axis=1), np.argmax(fail, axis=1), K)
        return cost + np.where(first < K, self.w.discard * (1.0 + (K - first) / K), 0.0)


# ------------------------------------------------------------------------------------------------
# Running and scoring with the real env
# ------------------------------------------------------------------------------------------------
def clip_action(env, a):
    space = env.action_space
    return np.clip(np.asarray(a, dtype=np.float64), space.low, space.high)


def run_closed_loop(controller, seed, duration_s=3.2, env=None, on_step=None):
    """Run ``controller(state, data) -> action`` on the real env for ``duration_s`` (one call per
    env step, ``state`` the full physics state of the env's MjData, time first) from
    ``env.reset(seed=seed)``. Returns ``(actions, rewards)``: the actions passed to
    ``env.step`` and the rewards it returned."""
    own = env is None
    env = env or make_env()
    try:
        env.reset(seed=seed)
        u = env.unwrapped
        n = int(round(duration_s / u.dt))
        actions, rewards = [], []
        for k in range(n):
            a = clip_action(env, controller(get_state(u.model, u.data), u.data))
            r = env.step(a)[1]
            actions.append(a)
            rewards.append(float(r))
            if on_step is not None:
                on_step(k, a)
        return actions, rewards
    finally:
        if own:
            env.close()


def evaluate_actions(actions, seed, env=None):
    """Replay ``actions`` on a fresh ``HalfCheetah-v5`` from ``env.reset(seed=seed)`` and score
    them with the env itself. Returns ``(metrics, trace)``:

    metrics: ``env_reward`` (sum of the env's rewards), ``torque_cost`` (Σ_k Σ_j (gear_j a_kj)^2
    dt, N²m²s, dt the env step), ``distance_m`` (root x travelled), ``max_abs_pitch`` (rad),
    ``min_height`` (torso z, m), ``falls`` (onsets of |pitch| > FALL_PITCH or height <
    FALL_HEIGHT), ``seed``, ``n_steps``, ``dt``, ``actions`` (lists, as passed to env.step);
    trace: ``t``, ``qpos``, ``qvel`` (n+1 rows, the reset state first), ``reward``, ``x_velocity``
    and ``foot_clearance`` per step.
    """
    own = env is None
    env = env or make_env()
    try:
        env.reset(seed=seed)
        u = env.unwrapped
        m, d = u.model, u.data
        gear = m.actuator_gear[:, 0].copy()
        tid = m.body('torso').id
        fids = [m.geom(g).id for g in FEET]
        qpos, qvel, height, rewards, vx, clear = [d.qpos.copy()], [d.qvel.copy()], [], [], [], []
        height.append(float(d.xpos[tid, 2]))
        torque = 0.0
        acts = []
        for a in actions:
            a = clip_action(env, a)
            _, r, term, trunc, info = env.step(a)
            acts.append(a.tolist())
            rewards.append(float(r))
            vx.append(float(info['x_velocity']))
            torque += float(np.sum((gear * a) ** 2) * u.dt)
            qpos.append(d.qpos.copy())
            qvel.append(d.qvel.copy())
            height.append(float(d.xpos[tid, 2]))
            clear.append([_geom_clearance(m, d, g) for g in fids])
        qpos, height = np.array(qpos), np.array(height)
        pitch = qpos[:, 2]
        fallen = (np.abs(pitch) > FALL_PITCH) | (height < FALL_HEIGHT)
        falls = int(fallen[0]) + int(np.sum(fallen[1:] & ~fallen[:-1]))
        metrics = dict(env_reward=float(np.sum(rewards)), torque_cost=torque,
                       distance_m=float(qpos[-1, 0] - qpos[0, 0]),
                       max_abs_pitch=float(np.max(np.abs(pitch))),
                       min_height=float(np.min(height)), falls=falls, seed=int(seed),
                       n_steps=len(acts), dt=float(u.dt), actions=acts)
        trace = dict(t=u.dt * np.arange(len(acts) + 1), qpos=qpos, qvel=np.array(qvel),
                     height=height, reward=np.array(rewards), x_velocity=np.array(vx),
                     foot_clearance=np.array(clear).reshape(-1, len(FEET)))
        return metrics, trace
    finally:
        if own:
            env.close()


def _geom_clearance(m, d, gid):
    """Lowest point of a capsule geom above z = 0."""
    r, h = m.geom_size[gid, 0], m.geom_size[gid, 1]
    az = d.geom_xmat[gid].reshape(3, 3)[2, 2]
    return float(d.geom_xpos[gid, 2] - h * abs(az) - r)
