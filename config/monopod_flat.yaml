# Monopod on flat ground: from standing, move 1 m forward; the solver finds the hopping gait.
# Joint order (MuJoCo qpos): rootx, rootz, rooty, knee. The standing pose puts the foot on z = 0.
name: monopod_flat
robot: monopod
terrain: {type: flat}
initial:
  qpos: [0.0, -0.07875855920988695, 0.15, -0.3]
  qvel: [0.0, 0.0, 0.0, 0.0]
goal:
  qpos: [1.0, null, null, null]     # forward 1 m; height, pitch and knee free
horizon: {min: 1.0, max: 3.0}
solver: {nodes: 15, substeps: 10, seed: 0}
