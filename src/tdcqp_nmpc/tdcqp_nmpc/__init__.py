"""tdcqp_nmpc: NMPC outer loop of the paper (Sec. III) with casadi, ROS-free OCP and its ROS 2 node nmpc_node."""
