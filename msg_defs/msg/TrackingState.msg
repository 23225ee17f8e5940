# What the MuJoCo replay of a plan reports (published on /tracker/tracking).
uint8 STATUS_TRACKING = 0
uint8 STATUS_DONE = 1
uint8 STATUS_REJECTED = 2     # the plan cannot be replayed (names, times, values)
uint8 STATUS_DIVERGED = 3     # the simulation became unstable or non-finite

std_msgs/Header header
string request_id
uint8 status
string message
string mode                   # feedforward | pd | predictive_sampling
float64 sim_time              # s since the start of the replay
float64 plan_duration         # s
float64 root_position_error   # m, |(x, z) - planned| of the root
float64 root_pitch_error      # rad
float64 joint_position_error_rms  # rad, over actuated joints
float64 joint_position_error_max  # rad
float64 cumulative_torque_cost    # sum of tau^2 dt, N^2 m^2 s
string[] contact_names
bool[] contact                # MuJoCo reports contact at that point
bool done
