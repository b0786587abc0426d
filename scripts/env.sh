# Source this file (bash or zsh) to use tv in the current shell:  source scripts/env.sh
# It activates .venv, sources the colcon workspace and sets the ROS 2 defaults of the project.
_tv_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
if [[ ! -f "$_tv_root/ros2_ws/install/setup.bash" ]]; then
  echo "tv: not bootstrapped yet: run scripts/bootstrap.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_tv_root/.venv/bin/activate"
# shellcheck disable=SC1091
source "$_tv_root/ros2_ws/install/setup.bash"
export AMENT_PREFIX_PATH="$AMENT_PREFIX_PATH:$_tv_root/.venv"
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
# Keep DDS traffic on this host unless the user asks otherwise (SPEC.md §9).
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
# Fast discovery of nodes that start seconds apart (announcements every 50 ms for 5 s).
export FASTRTPS_DEFAULT_PROFILES_FILE=${FASTRTPS_DEFAULT_PROFILES_FILE:-$_tv_root/ros2_ws/src/tv_common/config/fastdds.xml}
# Make rosidl check field types and fixed array lengths when a message is filled in Python.
export ROS_PYTHON_CHECK_FIELDS=${ROS_PYTHON_CHECK_FIELDS:-1}
export NUMBA_CACHE_DIR=${NUMBA_CACHE_DIR:-$_tv_root/.cache/numba}
export TV_ROOT=$_tv_root
unset _tv_root
