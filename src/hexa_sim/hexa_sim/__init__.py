"""hexa_sim: MuJoCo simulator of a fully-actuated tilted hexarotor (HexaSim, ROS-free) and its ROS 2 node sim_node."""
