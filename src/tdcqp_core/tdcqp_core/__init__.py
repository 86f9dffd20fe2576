"""tdcqp_core: the ROS-free library shared by every node of tdcqp.

vehicle (description, allocation matrix G), quaternion (the one convention
converter), units (rad/s <-> Hz^2), model (nominal dynamics (2)), filters
(Butterworth, actuator lag), trajectories (chirp (19), ...), metrics.
"""
