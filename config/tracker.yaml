# Overrides for the tracker node:  ros2 run ciscvx_ros tracker --ros-args --params-file
#   <share>/ciscvx_ros/config/tracker.yaml
# Defaults live in ciscvx_ros/tracker/node.py; `ros2 param describe /tracker <name>` shows ranges.
tracker:
  ros__parameters:
    mode: mpc                 # mpc | tvlqr | feedforward | pd | predictive_sampling
    mpc_horizon_s: 0.3        # iLQR horizon, s
    mpc_replan_steps: 4       # physics steps between iLQR solves
    kp: 100.0                 # N m / rad
    kd: 5.0                   # N m s / rad
    real_time_factor: 1.0     # 0 = as fast as possible
    publish_rate_hz: 50.0
    render_dir: ''            # e.g. /tmp/ciscvx_replay for PNG frames + a video
