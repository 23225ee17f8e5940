# Gait library of the monopod on flat ground (`make library`, `python -m ciscvx_core batch`):
# 12 goals, step length (goal rootx) 0.3 to 1.4 m, 0.1 m apart, each the task of
# config/monopod_flat.yaml (from standing; horizon 1-3 s; 15 nodes, 10 substeps) with that goal.
# Keys are dotted paths into the task file (see ciscvx_core/batch/grid.py).
name: library_monopod
base: config/monopod_flat.yaml
mode: product
vary:
  goal.qpos.0: [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4]
