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
solver: {nodes: 15, substeps: 10, seed: 0}
