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
# from a baseline rollout (the experiment's --init), reaches J_ep ~1e-7 at delta_min, but J_px
# creeps from 1e-3 to 1e-4 over 1500 iterations with a fixed proximal weight: with eps_px = 1e-6
# it had not converged after 3000; with eps_px = 1e-4 it converges after 2101. The mode-fixed
# refinement holds its stance bounds on 20 RK substeps per interval (refine_substeps; on the 10
# of the dynamics the loaded feet slipped at twice the bound between them); it did not converge
# in 1000 iterations (J_px 1e-3 -> 5e-4), though its iterate passed every continuous-time check
# from iteration 200 on (measured to 400).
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
  eps_px: 1.0e-4
  max_iterations: 3000
  refine_substeps: 20
  refine_max_iterations: 1000
  refine_eps_px: 1.0e-4
