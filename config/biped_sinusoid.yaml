# Five-link biped on a sinusoidal surface: from standing, walk 1 m forward.
# Joint order: rootx, rootz, rooty, hip_left, knee_left, hip_right, knee_right.
name: biped_sinusoid
robot: biped
terrain: {type: sinusoid, amplitude: 0.05, wavelength: 1.0}
initial:
  qpos: [0.0, -0.24733772353316844, 0.0, -0.2, 0.2, -0.2, 0.2]   # feet on the sinusoid
  qvel: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
goal:
  qpos: [1.0, null, 0.0, null, null, null, null]   # forward 1 m, torso upright
# Final time at most 2 s: intervals can then last at most 2/14 s, i.e. RK4 substeps of <= 14 ms.
# With max 4 s (substeps up to 29 ms) the explicit RK4 of the biped's fast modes went unstable
# (non-finite linearization at iteration 20, measured).
horizon: {min: 1.0, max: 2.0}
solver: {nodes: 15, substeps: 10, seed: 0}
