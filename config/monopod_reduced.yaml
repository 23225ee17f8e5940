# Reduced monopod task (the CI-sized solve of test/test_reduced_solve.py): from standing, 0.2 m
# forward with 8 nodes and 8 RK substeps per interval; every other setting is the default.
# Joint order (MuJoCo qpos): rootx, rootz, rooty, knee. The standing pose puts the foot on z = 0.
name: monopod_reduced
robot: monopod
terrain: {type: flat}
initial:
  qpos: [0.0, -0.07875855920988695, 0.15, -0.3]
  qvel: [0.0, 0.0, 0.0, 0.0]
goal:
  qpos: [0.2, null, null, null]     # forward 0.2 m; height, pitch and knee free
horizon: {min: 0.4, max: 1.0}
solver: {nodes: 8, substeps: 8, seed: 0}
