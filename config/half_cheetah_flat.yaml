# Gymnasium HalfCheetah-v5 on flat ground (paper Sec. VI-C): from the env's initial pose, lowered
# onto the ground (the env's init_qpos is all zeros, 7.8 cm above it; default_qpos of
# load_robot('half_cheetah')), at rest, run 3.2 m forward in exactly 3.2 s, minimizing squared
# joint torques. The MJCF's gear, ctrlrange, joint ranges, stiffness, damping and armature are all
# in the model. Joint order (MuJoCo qpos): rootx, rootz, rooty, bthigh, bshin, bfoot, fthigh,
# fshin, ffoot.
name: half_cheetah_flat
robot: half_cheetah
terrain: {type: flat}
initial:
  qpos: [0.0, -0.07807207450877526, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  qvel: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
goal:
  qpos: [3.2, null, null, null, null, null, null, null, null]   # forward 3.2 m; the rest free
horizon: {min: 3.2, max: 3.2}
# Solver (measured 2026-12-12; ciscvx_core/experiments/README.md): with the paper's N = 15, J_px
# cycles at 0.07-0.5 at delta_min on this 14 kg, 7-link model. N = 29 (0.11 s intervals), started
# from a baseline run (the experiment's --init rollout). ramp 1e-2 (default 1e-3): with the narrow
# Huber ramp of the non-penetration path constraint (13), a loaded foot resting at sd ~ 0 sits on
# the ramp's kink, and at delta_min every full step restored the linearized rows only to land at a
# new violation of the same size (period two, the same interval's penetration row each time):
# Algorithm 1 needed 2101 iterations for J_px <= 1e-4 and the refinement did not converge in
# 1000. With 1e-2 both converge (751 + 130 iterations from that slow warm start; 629 + 23 from
# the experiment's warm-start rule) and the plan still passes the 1 mm penetration check
# (0.55 / 0.66 mm). eps_px 1e-4 (the default 1e-6 is a step of 1e-3 of the scales).
# The mode-fixed refinement holds its stance bounds on 20 RK substeps per interval
# (refine_substeps; on the 10 of the dynamics the loaded feet slipped at twice the bound).
# Intervals may stretch to 1.5x nominal (with t_min = t_max, dilation_max = 1 would freeze every
# interval at 3.2/28 s); 10 RKF5 substeps for the longest ones. Friction 0.4 is the MJCF's (geom
# default and floor), so that MuJoCo can follow the plan.
solver:
  nodes: 29
  substeps: 10
  seed: 0
  friction: 0.4
  dilation_max: 1.5
  smooth_velocity: 0.05
  ramp: 1.0e-2
  eps_px: 1.0e-4
  max_iterations: 3000
  refine_substeps: 20
  refine_max_iterations: 1000
  refine_eps_px: 1.0e-4
