# What the 1 kHz inner loop did on one tick, and why (paper Sec. IV).
uint8 QP_NOT_USED = 0
uint8 QP_SOLVED = 1
uint8 QP_MAX_ITERATIONS = 2
uint8 QP_FAILED = 3            # fallback command used (see status_message)

std_msgs/Header header         # stamp = time of the tick
string mode                    # none | tdc | tdcqp | indi
float64[6] nu                  # desired acceleration (12): [m/s^2 world (3); rad/s^2 body (3)]
float64[6] acceleration        # filtered measured x2_dot_0: [m/s^2 world (3); rad/s^2 body (3)]
float64[] u0                   # estimated applied input u_0, squared rotor speeds [(rad/s)^2]
float64[] du                   # input increment Delta u of (11)/(18) [(rad/s)^2]
float64[] command              # rotor speed command sent [rad/s]
bool[] at_limit                # rotor i's command is at u_min or u_max (or beyond, tdc)
uint8 qp_status                # QP_*
uint32 qp_iterations           # solver iterations this tick
float64 compute_time           # s, wall time of the law (estimation + law)
float64 horizon_age            # s, tick time minus the used horizon's stamp
bool holding_hover             # no valid horizon: holding a hover reference
string status_message          # empty, or why the tick was not nominal
