# The NMPC's optimal trajectory over its horizon (paper (3)), published every solve.
# State order (core): p [m, world ENU] (3), q [w, x, y, z] body->world (4),
#                     v [m/s, world] (3), omega [rad/s, body FLU] (3).
uint8 STATUS_OK = 0            # QP of the iteration solved (RTI) / NLP converged
uint8 STATUS_MAX_ITERATIONS = 1
uint8 STATUS_FAILED = 2        # solver failed; states/inputs are the bounded fallback
uint8 STATUS_INVALID_INPUT = 3 # the state estimate was rejected; fallback published

std_msgs/Header header         # stamp = time of shooting node 0; frame_id = world frame
float64 dt                     # s, interval between shooting nodes
uint32 nx                      # state size (13)
uint32 nu                      # input size (number of rotors)
float64[] states               # (N+1) x nx, row-major, units as above
float64[] inputs               # N x nu, row-major, squared rotor speeds [(rad/s)^2]
uint8 status                   # STATUS_*
string status_message          # solver's own word on the solve
float64 cost                   # value of (3a) at the solution [-]
float64 solve_time             # s, wall time of the solve
uint32 iterations              # SQP iterations of this solve (1 for RTI)
