# Continuous-time verification: each interval re-integrated on a fine grid with the plan's own
# controls. All figures are maxima over the trajectory; `passed` is true when each is within its
# tolerance (penetration <= 1 mm among them).
bool passed
float64 max_shooting_defect       # state mismatch at nodes after fine re-integration
float64 max_joint_drift           # m, joint constraint |c^j(q)| between nodes
float64 max_penetration           # m, max(0, -sd) between nodes
float64 max_complementarity       # largest complementarity product between nodes
float64 max_friction_cone         # max(0, |phi_t| - mu phi_n) between nodes (N)
float64 goal_distance             # largest |q - q_goal| over the fixed goal coordinates
string report                     # human-readable summary of what failed, if anything
