"""tdcqp_inner: Inner-loop laws of the paper (Sec. IV: none, TDC (11), TDC-QP (15) with ProxQP, INDI (13)), state estimator, and the ROS 2 node inner_node."""
