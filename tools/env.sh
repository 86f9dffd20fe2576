# Source this file (bash) to get tdcqp's environment: the project venv, the
# ROS 2 Jazzy underlay (the venv's wheels, or /opt/ros/jazzy when sourced
# before), and the built workspace ros_ws/install.
_tdcqp_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_tdcqp_venv="${TDCQP_VENV:-$_tdcqp_root/.venv}"
if [ -z "${ROS_DISTRO:-}" ] || [ "${ROS_DISTRO}" != "jazzy" ] || [ -n "${TDCQP_WHEEL_ROS:-}" ]; then
  # ROS 2 from the ros-jazzy-* wheels inside the venv
  export TDCQP_WHEEL_ROS=1
  export AMENT_PREFIX_PATH="$_tdcqp_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$_tdcqp_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
fi
export VIRTUAL_ENV="$_tdcqp_venv"
export PATH="$_tdcqp_venv/bin:$PATH"
# Discovery stays on this machine unless the user says otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
# Faster Fast DDS discovery (why: src/tdcqp_bringup/config/fastdds.xml), unless the user has a profile.
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_tdcqp_root/src/tdcqp_bringup/config/fastdds.xml}"
if [ -f "$_tdcqp_root/ros_ws/install/setup.bash" ]; then
  # colcon's scripts read unset variables; relax nounset while sourcing
  case $- in *u*) set +u; . "$_tdcqp_root/ros_ws/install/setup.bash"; set -u;; *) . "$_tdcqp_root/ros_ws/install/setup.bash";; esac
fi
unset _tdcqp_root _tdcqp_venv
