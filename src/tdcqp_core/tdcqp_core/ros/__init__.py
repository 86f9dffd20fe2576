"""The ROS side of tdcqp_core: what only nodes import (rclpy, rcl_interfaces, message
packages, the CDR layouts of the graph's topics).  Everything else in tdcqp_core is ROS-free."""
