# A planning request. Publish it on /planner/goal or send it as the PlanTrajectory action goal.
string request_id                  # echoed in the Plan; empty: the planner makes one
string robot                       # monopod | biped | half_cheetah
Terrain terrain
float64[] initial_qpos             # MuJoCo qpos order of the robot's MJCF (length nq)
float64[] initial_qvel             # MuJoCo qvel order (length nv); empty: zeros
float64[] goal_qpos                # length nq; NaN entries are free coordinates
float64[] goal_qvel                # length nv; NaN entries free; empty: all free
float64 min_final_time             # s, > 0
float64 max_final_time             # s, >= min_final_time
# Solver settings to override for this goal only, e.g. {key: "nodes", value: "11"}.
# Keys are the names of ciscvx_core's SolverSettings; values are parsed as YAML scalars.
diagnostic_msgs/KeyValue[] solver_overrides
