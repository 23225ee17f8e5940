# Statistics of one CI-SCvx solve.
uint32 iterations
float64 solve_time_s        # wall time of the SCP iterations (compile excluded)
float64 compile_time_s      # JAX compile / cache load time paid by this solve
float64 delta               # final Fischer-Burmeister relaxation (homotopy) parameter
float64 j_px                # final proximal term
float64 j_ep                # final exact-penalty term
float64 cost                # final objective value (cumulative squared joint torques by default)
float64 final_time_s
uint32 nodes
uint32 substeps
string warm_start           # the request_id of the earlier plan the solve started from, or "naive"
