# Source this file: activates the venv, sources the colcon install space, and keeps DDS
# on this machine. Every other script sources it.
#   source scripts/env.sh
CONTIBOT_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export CONTIBOT_ROOT
# DDS stays on loopback: set before any node starts.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
if [ -f "$CONTIBOT_ROOT/.venv/bin/activate" ]; then
  # shellcheck disable=SC1091
  . "$CONTIBOT_ROOT/.venv/bin/activate"
  export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
if [ -f "$CONTIBOT_ROOT/ros2_ws/install/setup.bash" ]; then
  # colcon's setup scripts read unset variables; relax nounset around them.
  case $- in *u*) _contibot_u=1; set +u;; *) _contibot_u=0;; esac
  # shellcheck disable=SC1091
  . "$CONTIBOT_ROOT/ros2_ws/install/setup.bash"
  [ "$_contibot_u" = 1 ] && set -u
  unset _contibot_u
fi
