# Rotor speeds of a multirotor, one entry per rotor. Motor 1 is on the
# positive x_R axis, numbered counter-clockwise seen from above (paper Sec. V-C).
std_msgs/Header header     # stamp: time of measurement (sim) or of the command (inner loop)
float64[] speeds           # rad/s, non-negative
