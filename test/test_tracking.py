"""Closed-loop tracking in MuJoCo (``ciscvx_core.control``): the Riccati recursion of TVLQR
against a hand-computed one, receding-horizon iLQR recovering from a perturbed start that the
open loop does not, a solved reduced monopod plan tracked to its target, the one-sided
derivatives at contact onset, and a sinusoid plan replayed on that sinusoid."""
import json
import math
import os

import mujoco
import numpy as np
import pytest

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from ciscvx_core.control.derivatives import one_sided, transition
from ciscvx_core.control.ilqr import MPCConfig
from ciscvx_core.control.replay import ReplayError, ReplaySim
from ciscvx_core.control.terrain import check_terrain, model_for_plan, surface_height
from ciscvx_core.control.track_command import track_plan
from ciscvx_core.control.tvlqr import riccati
from ciscvx_core.dynamics.terrain import Terrain

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TASK = os.path.join(REPO, 'config', 'monopod_reduced.yaml')


def test_tvlqr_gains_of_a_scalar_system_match_the_hand_computed_riccati_recursion():
    # x' = 1.1 x + 0.5 u, stage cost dt (q x² + r u²) / 2 with dt = 1, q = 1, r = 0.1, qf = 2:
    # P2 = 2; K1 = -(0.1 + 0.25·2)⁻¹ · 0.5·2·1.1 = -11/6;
    # P1 = 1 + 1.21·2 - (0.5·2·1.1)² / 0.6 = 3.42 - 1.21/0.6;
    # K0 = -(0.1 + 0.25 P1)⁻¹ · 0.5·P1·1.1
    A = np.full((2, 1, 1), 1.1)
    B = np.full((2, 1, 1), 0.5)
    K, P = riccati(A, B, np.eye(1), 0.1 * np.eye(1), 2.0 * np.eye(1))
    p1 = 3.42 - 1.21 / 0.6
    assert K[1, 0, 0] == pytest.approx(-11.0 / 6.0, rel=1e-12)
    assert P[1, 0, 0] == pytest.approx(p1, rel=1e-12)
    assert K[0, 0, 0] == pytest.approx(-0.55 * p1 / (0.1 + 0.25 * p1), rel=1e-12)
    assert P[2, 0, 0] == 2.0


def test_tvlqr_gains_of_a_double_integrator_converge_to_the_discrete_riccati_solution():
    from scipy.linalg import solve_discrete_are
    dt = 0.01
    a = np.array([[1.0, dt], [0.0, 1.0]])
    b = np.array([[0.5 * dt * dt], [dt]])
    q, r = np.diag([10.0, 1.0]), np.array([[0.01]])
    T = 3000
    K, P = riccati(np.tile(a, (T, 1, 1)), np.tile(b, (T, 1, 1)), q, r, np.zeros((2, 2)), dt)
    p_inf = solve_discrete_are(a, b, dt * q, dt * r)
    k_inf = -np.linalg.solve(dt * r + b.T @ p_inf @ b, b.T @ p_inf @ a)
    np.testing.assert_allclose(P[0], p_inf, rtol=1e-8)
    np.testing.assert_allclose(K[0], k_inf, rtol=1e-8)
    assert np.all(np.abs(np.linalg.eigvals(a + b @ K[0])) < 1.0)     # closed loop stable


def test_one_sided_derivative_at_contact_onset_keeps_the_side_the_state_is_on():
    """A state whose foot sphere just touches the ground: the central difference of MuJoCo's
    step mixes the contact and the no-contact dynamics (a derivative of size jump / eps); the
    one-sided choice stays close to the derivative on one side."""
    from ciscvx_core.robots import mjcf_path
    m = mujoco.MjModel.from_xml_path(mjcf_path('monopod'))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    foot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, 'foot_sphere')
    d.qpos[1] -= d.geom_xpos[foot, 2] - m.geom_size[foot, 0] - 1e-8   # 10 nm above the floor
    d.qvel[1] = -0.3                                                    # coming down
    mujoco.mj_forward(m, d)
    n = 2 * m.nv
    fwd, bwd = (np.zeros((n, n)), np.zeros((n, m.nu))), (np.zeros((n, n)), np.zeros((n, m.nu)))
    mujoco.mjd_transitionFD(m, d, 1e-6, False, fwd[0], fwd[1], None, None)
    mujoco.mjd_transitionFD(m, d, -1e-6, False, bwd[0], bwd[1], None, None)
    central = 0.5 * (fwd[0] + bwd[0])
    A, _ = transition(m, d)
    assert np.linalg.norm(central[:, 1]) > 50.0 * min(np.linalg.norm(fwd[0][:, 1]),
                                                      np.linalg.norm(bwd[0][:, 1]))
    assert np.linalg.norm(A[:, 1]) == pytest.approx(min(np.linalg.norm(fwd[0][:, 1]),
                                                        np.linalg.norm(bwd[0][:, 1])))
    # where both sides agree the choice is the central difference
    np.testing.assert_allclose(one_sided(fwd[0][:, 4:], bwd[0][:, 4:]), central[:, 4:])


# ------------------------------------------------------------------ a solved plan in MuJoCo
@pytest.fixture(scope='module')
def reduced_plan():
    """The reduced monopod plan (config/monopod_reduced.yaml, as test_reduced_solve solves it)
    and its MuJoCo model."""
    from ciscvx_core.io.tasks import load_task_file
    from ciscvx_core.pipeline import robot_model, solve
    task, settings, model = load_task_file(TASK, robot_model)
    result = solve(task, settings, model=model)
    assert result.valid, result.message
    plan = result.plan
    return plan, model_for_plan(plan)


#: A cheaper MPC for the tests, one iLQR iteration per solve (the benchmark runs the defaults
#: of MPCConfig).
TEST_MPC = MPCConfig(iterations=1)


def test_mpc_tracks_the_reduced_monopod_plan_in_mujoco_to_the_target(reduced_plan):
    plan, model = reduced_plan
    row = track_plan(model, plan, 'mpc', mpc=TEST_MPC)
    ff = track_plan(model, plan, 'feedforward')
    assert not row['fell'] and not row['diverged']
    assert row['final_root_error_m'] <= 0.05 and row['final_pitch_error_rad'] <= 0.1, row
    assert row['final_root_error_m'] < 0.5 * ff['final_root_error_m']
    assert row['torque_executed'] <= 5.0 * row['torque_planned']
    assert row['gain_time_s'] > 0 and row['steps'] == math.ceil(plan.duration / 0.002 - 1e-9)


def test_mpc_stabilizes_a_perturbed_start_that_open_loop_does_not(reduced_plan):
    """The plan started 3 cm behind and tipping forward at 0.5 rad/s: the planned controls alone
    end far from the plan; receding-horizon iLQR brings the root back."""
    plan, model = reduced_plan
    qvel = np.array(plan.qvel, dtype=float)
    qpos = np.array(plan.qpos, dtype=float)
    qpos[0, 0] -= 0.03
    qvel[0, 2] += 0.5
    perturbed = plan.replace(qpos=qpos, qvel=qvel)
    open_loop = track_plan(model, perturbed, 'feedforward')
    closed = track_plan(model, perturbed, 'mpc', mpc=TEST_MPC)
    assert open_loop['final_root_error_m'] > 0.2
    assert closed['final_root_error_m'] < 0.1 and not closed['fell']
    assert closed['final_pitch_error_rad'] < 0.5 * open_loop['final_pitch_error_rad']


def test_tvlqr_mode_replays_the_plan_with_gains_computed_once(reduced_plan):
    plan, model = reduced_plan
    row = track_plan(model, plan, 'tvlqr')
    assert not row['diverged'] and row['gain_time_s'] > 0
    assert math.isfinite(row['final_root_error_m']) and row['torque_executed'] > 0


# ------------------------------------------------------------------ terrain
def test_sinusoid_plan_is_replayed_on_that_sinusoid(tmp_path):
    """A monopod standing on the crest of a 5 cm sinusoid: the MuJoCo model's ground is the
    sinusoid (ray casts), the replayed foot rests on it at 5 cm and is in contact, and a flat
    model is refused for that plan."""
    from ciscvx_core.control.predictive_sampling import plan_from_trajectory
    from ciscvx_core.pipeline import robot_model
    terrain = Terrain('sinusoid', amplitude=0.05, wavelength=1.0)
    robot = robot_model('monopod')
    n = 21
    qpos = np.tile(robot.default_qpos, (n, 1))
    m0 = mujoco.MjModel.from_xml_path(robot.mjcf_path)
    d0 = mujoco.MjData(m0)
    d0.qpos[:] = qpos[0]
    mujoco.mj_kinematics(m0, d0)
    site = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_SITE, 'foot')
    foot_x = d0.site_xpos[site, 0]
    qpos[:, 0] += 0.25 - foot_x          # foot on the crest, x = 0.25
    qpos[:, 1] += 0.05
    zeros = np.zeros((n, 1))
    plan = plan_from_trajectory(np.linspace(0.0, 0.2, n), qpos, np.zeros((n, 4)), zeros,
                                zeros).replace(robot='monopod', mjcf_path=robot.mjcf_path,
                                               joint_names=tuple(robot.joint_names),
                                               actuator_names=('knee',),
                                               contact_names=('foot',), terrain=terrain)
    model = model_for_plan(plan)
    for x in (-0.3, 0.1, 0.25, 0.6, 0.75, 1.3):
        assert surface_height(model, x) == pytest.approx(0.05 * math.sin(2 * math.pi * x),
                                                         abs=5e-4)
    assert check_terrain(model, terrain, (-1.0, 1.5)) is None
    sim = ReplaySim(model, plan, 'pd')
    while not sim.done():
        assert sim.step() is None
    assert sim.contacts() == [True]
    site_z = sim.data.site_xpos[site, 2]
    assert site_z == pytest.approx(0.05, abs=3e-3)         # resting on the crest, not on z = 0
    with pytest.raises(ReplayError, match='sinusoid'):
        ReplaySim(m0, plan, 'pd')


def test_track_command_writes_the_row_of_a_plan(tmp_path):
    """``python -m ciscvx_core track --plan … --json …`` on a hand-made standing plan."""
    from ciscvx_core.cli import main
    from ciscvx_core.control.predictive_sampling import plan_from_trajectory
    from ciscvx_core.io.outputs import write_npz
    from ciscvx_core.pipeline import robot_model
    robot = robot_model('monopod')
    n = 11
    zeros = np.zeros((n, 1))
    plan = plan_from_trajectory(np.linspace(0.0, 0.1, n), np.tile(robot.default_qpos, (n, 1)),
                                np.zeros((n, 4)), zeros, zeros).replace(
        robot='monopod', mjcf_path=robot.mjcf_path, joint_names=tuple(robot.joint_names),
        actuator_names=('knee',), contact_names=('foot',))
    write_npz(plan, tmp_path / 'solution.npz')
    out = tmp_path / 'track.json'
    assert main(['track', '--plan', str(tmp_path / 'solution.npz'), '--mode', 'tvlqr',
                 '--json', str(out)]) == 0
    row = json.loads(out.read_text())
    for key in ('mode', 'final_root_error_m', 'max_root_error_m', 'final_pitch_error_rad',
                'joint_rms_rad', 'torque_executed', 'torque_planned', 'fell', 'gain_time_s'):
        assert key in row, key
    assert row['mode'] == 'tvlqr' and row['fell'] is False
    assert row['final_root_error_m'] < 0.02          # TVLQR holds the standing pose


#: Two hinged links driven by two motors, no contact: smooth dynamics for derivative checks.
ARM_XML = """
<mujoco>
  <option timestep="0.01"/>
  <worldbody>
    <body name="upper">
      <joint name="shoulder" type="hinge" axis="0 1 0" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04" mass="1"/>
      <body name="lower" pos="0 0 -0.4">
        <joint name="elbow" type="hinge" axis="0 1 0" damping="0.1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="0.5"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="shoulder" ctrlrange="-5 5"/>
    <motor joint="elbow" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
"""


def _held_map(model, x, u, steps):
    """State after ``steps`` physics steps from ``x`` with the control ``u`` held."""
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:] = x[:model.nq], x[model.nq:]
    d.ctrl[:] = u
    for _ in range(steps):
        mujoco.mj_step(model, d)
    return np.concatenate([d.qpos, d.qvel])


def test_mpc_derivatives_of_a_held_control_period_match_finite_differences_of_its_map():
    """With ``frame_skip`` F, ``A = A_F ⋯ A_1`` and ``B = Σ_s A_F ⋯ A_{s+1} B_s`` are the Jacobians
    of the F-step map with the control held: checked against central differences of that map."""
    from ciscvx_core.control.ilqr import ILQRTracker
    from ciscvx_core.control.predictive_sampling import plan_from_trajectory
    model = mujoco.MjModel.from_xml_string(ARM_XML)
    fs = 5
    t = np.linspace(0.0, 0.5, 6)
    plan = plan_from_trajectory(t, np.zeros((6, 2)), np.zeros((6, 2)), np.zeros((6, 2)),
                                np.zeros((6, 2)))
    tracker = ILQRTracker(model, plan, MPCConfig(frame_skip=fs, horizon_s=0.15))
    assert tracker.T == 3 and tracker.dt == pytest.approx(0.05)
    x0 = np.array([0.4, -0.7, 1.0, -0.5])
    us = np.array([[1.5, -0.8], [0.3, 2.0], [-1.0, 0.5]])
    xs, us_out, sub = tracker._rollout(x0, 0.0, np.zeros(model.nv), us)
    np.testing.assert_allclose(us_out, us)
    np.testing.assert_allclose(xs[1], _held_map(model, x0, us[0], fs), atol=1e-12)
    tracker._derivatives(us_out, sub, 0.0)
    eps = 1e-6
    for k in range(3):
        A_fd = np.column_stack([
            (_held_map(model, xs[k] + eps * e, us[k], fs)
             - _held_map(model, xs[k] - eps * e, us[k], fs)) / (2 * eps) for e in np.eye(4)])
        B_fd = np.column_stack([
            (_held_map(model, xs[k], us[k] + eps * e, fs)
             - _held_map(model, xs[k], us[k] - eps * e, fs)) / (2 * eps) for e in np.eye(2)])
        np.testing.assert_allclose(tracker.A[k], A_fd, atol=2e-5, rtol=1e-4)
        np.testing.assert_allclose(tracker.B[k], B_fd, atol=2e-5, rtol=1e-4)


def test_mpc_at_the_env_control_step_brings_halfcheetah_back_to_a_rollout_open_loop_leaves():
    """Gymnasium's HalfCheetah-v5 (50 ms control step, 5 physics steps): a 1.2 s open-loop
    rollout from the env's reset state becomes the plan. From another reset (seed 7) with the
    torso pitched 0.15 rad, replaying the plan's actions ends more than 20 cm from the plan's
    root; the receding-horizon iLQR on the env's model (frame_skip 5) ends within 3 cm."""
    from ciscvx_core.control.ilqr import ILQRTracker
    from ciscvx_core.control.predictive_sampling import plan_from_trajectory
    from ciscvx_core.experiments import cheetah_env as ce
    model = ce.planning_model()
    env = ce.make_env()
    try:
        env.reset(seed=0)
        u = env.unwrapped
        assert u.frame_skip == 5 and u.dt == pytest.approx(0.05)
        n = 24
        k = np.arange(n)[:, None]
        actions = np.clip(0.8 * np.sin(2 * np.pi * 2.5 * 0.05 * k + np.arange(6)), -1, 1)
        qpos, qvel = [u.data.qpos.copy()], [u.data.qvel.copy()]
        for a in actions:
            env.step(a)
            qpos.append(u.data.qpos.copy())
            qvel.append(u.data.qvel.copy())
        ctrl = np.concatenate([actions, actions[-1:]])
        plan = plan_from_trajectory(0.05 * np.arange(n + 1), np.array(qpos), np.array(qvel),
                                    ctrl, ctrl * model.actuator_gear[:, 0])

        def final_error(controller):
            env.reset(seed=7)
            d = u.data
            d.qpos[2] += 0.15
            mujoco.mj_forward(u.model, d)
            for i in range(n):
                env.step(np.clip(controller(i, d), -1, 1))
            return abs(d.qpos[0] - plan.qpos[-1, 0]), abs(d.qpos[2] - plan.qpos[-1, 2])

        open_x, open_pitch = final_error(lambda i, d: actions[i])
        tracker = ILQRTracker(model, plan, MPCConfig(frame_skip=5, horizon_s=0.5,
                                                     replan_steps=1, iterations=2))
        mpc_x, mpc_pitch = final_error(lambda i, d: tracker.control(d))
    finally:
        env.close()
    assert tracker.dt == pytest.approx(0.05) and tracker.solves == n
    assert open_x > 0.2, (open_x, open_pitch)       # measured 0.45 m
    assert mpc_x < 0.03 and mpc_pitch < 0.05, (mpc_x, mpc_pitch)     # measured 4 mm, 0.014 rad
