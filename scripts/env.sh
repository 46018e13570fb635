# Source this file (bash) to use pmeds_ros from this checkout:  source scripts/env.sh
# It puts the venv (ROS 2 wheels) first, then the colcon workspace, and keeps DDS on this host
# unless you already chose otherwise (see README "Running across machines").
_pmeds_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ "${ROS_DISTRO:-}" != "jazzy" ]; then
  # the wheels' own prefix must be on AMENT_PREFIX_PATH or our messages fail to load
  export AMENT_PREFIX_PATH="$_pmeds_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$_pmeds_root/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
fi
export PATH="$_pmeds_root/.venv/bin:$PATH"
# colcon's setup scripts read unset variables: relax `set -u` of a calling script meanwhile
case $- in *u*) _pmeds_nounset=1; set +u ;; *) _pmeds_nounset=0 ;; esac
# shellcheck disable=SC1091
source "$_pmeds_root/install/setup.bash"
[ "$_pmeds_nounset" = 1 ] && set -u
# the executables, as `ros2 run pmeds_ros <name>` would find them
export PATH="$_pmeds_root/install/pmeds_ros/lib/pmeds_ros:$PATH"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# LOCALHOST only limits where discovery is sent; Fast DDS still listens on every interface.
# To bind its sockets to 127.0.0.1 too (slower discovery, ~3 s for a late joiner), use
#   export FASTRTPS_DEFAULT_PROFILES_FILE="$_pmeds_root/config/dds/fastdds_localhost.xml"
unset _pmeds_root _pmeds_nounset
