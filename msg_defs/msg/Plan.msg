# A CI-SCvx plan. Published on /planner/plan (transient local, depth 1) after every finished solve,
# valid or not: `valid` is true only for a converged plan that passed the continuous-time check.
# Arrays use a fine time grid of M points over every RK substep; a node with an impact appears
# twice on it (pre-, then post-impact).
uint8 STATUS_CONVERGED = 0
uint8 STATUS_MAX_ITERATIONS = 1
uint8 STATUS_SUBPROBLEM_FAILED = 2
uint8 STATUS_TIME_LIMIT = 3
uint8 STATUS_CANCELED = 4
uint8 STATUS_NUMERICAL_ERROR = 5
uint8 STATUS_VERIFICATION_FAILED = 6
uint8 STATUS_INVALID_GOAL = 7

uint8 MODE_NO_CONTACT = 0
uint8 MODE_STICK = 1
uint8 MODE_SLIP = 2

std_msgs/Header header
string request_id
uint8 status
string status_text                 # e.g. "converged", "max_iterations"
bool valid
ErrorCode error_code
string message

string robot
string mjcf_path
string terrain_json
float64[] t_nodes                  # (N,) node times, s
# MJCF joints (qpos order): positions, velocities and efforts (N m / N; 0 for unactuated).
trajectory_msgs/JointTrajectory joint_trajectory
string[] actuator_names
std_msgs/Float64MultiArray ctrl              # (M, nu) MuJoCo actuator controls
std_msgs/Float64MultiArray xmax              # (M, 3*links) maximal coordinates (x, z, theta)
string[] contact_names
std_msgs/Float64MultiArray contact_force     # (M, nc, 2) (tangential, normal), contact frame
std_msgs/Float64MultiArray contact_impulse   # (N, nc, 2) (tangential, normal) at nodes
std_msgs/Float64MultiArray sd                # (M, nc) signed distance, m
uint8[] contact_mode               # (N-1, nc) flattened, MODE_* per interval and contact
bool[] impact                      # (N, nc) flattened: an impulse acts at that node and contact

SolveStats stats
Verification verification
