# Each rotor's effectiveness as the inner loop estimates it (tdcqp_inner.effectiveness.RotorEffectiveness):
# rotor i gives effectiveness[i] of its nominal thrust and drag, relative to the median rotor (a chipped
# propeller < 1). Motors numbered as in RotorSpeeds. Published with each odometry when rotor_adapt is on.
std_msgs/Header header     # stamp: the inner loop's tick it was estimated at (sim time)
float64[] effectiveness    # dimensionless, one per rotor
