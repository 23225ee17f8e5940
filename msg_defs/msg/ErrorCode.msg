# Outcome of a planning request, in the spirit of nav2's and MoveIt's error codes.
# 0 is success; 200-299 are planner errors. Every rejected or failed goal carries one of these.
uint16 NONE = 0
uint16 UNKNOWN = 200
# --- goal validation (nothing was solved, nothing changed)
uint16 UNKNOWN_ROBOT = 201
uint16 UNKNOWN_TERRAIN = 202
uint16 INVALID_STATE = 203            # wrong length or non-finite initial/goal state
uint16 GOAL_OUTSIDE_LIMITS = 204      # a goal or initial joint position outside the MJCF range
uint16 INVALID_HORIZON = 205          # empty, inverted or non-positive final-time bounds
uint16 INVALID_SOLVER_OVERRIDE = 206  # unknown solver setting or value out of range
# --- solve outcomes (a plan with the best iterate is still returned, never marked valid)
uint16 NOT_CONVERGED = 210            # iteration limit reached
uint16 SUBPROBLEM_FAILED = 211        # Clarabel could not solve a convex subproblem
uint16 TIMEOUT = 212                  # per-goal time limit reached
uint16 NUMERICAL_ERROR = 213          # NaN/Inf in the linearization
uint16 VERIFICATION_FAILED = 214      # converged at the nodes but failed the continuous-time check
# --- scheduling
uint16 CANCELED = 220
uint16 PREEMPTED = 221                # replaced by a newer goal (goal policy `preempt`)
uint16 BUSY = 222                     # rejected because a solve is running (goal policy `reject`)

uint16 value
