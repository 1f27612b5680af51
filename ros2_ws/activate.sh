# shellcheck shell=bash
# Source this from bash (from any directory):   source ros2_ws/activate.sh
#
# - activates <repo>/.venv (made by `make setup`)
# - prepends $VIRTUAL_ENV to AMENT_PREFIX_PATH (the ROS 2 PyPI wheels install
#   their ament index into the venv prefix)
# - sources ros2_ws/install/setup.bash (tolerates `set -u` in the caller)
# - exports ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless already set
# - puts ros2_ws/bin (the `maglev` wrapper) on PATH
#
# Processes that start ROS nodes should also pick their own ROS_DOMAIN_ID;
# this script leaves ROS_DOMAIN_ID alone.

if [ -z "${BASH_VERSION:-}" ]; then
    echo "ros2_ws/activate.sh: source this from bash" >&2
    return 1 2>/dev/null || exit 1
fi

_maglev_ws="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)"
_maglev_repo="$(dirname "$_maglev_ws")"

if [ ! -f "$_maglev_repo/.venv/bin/activate" ]; then
    echo "ros2_ws/activate.sh: $_maglev_repo/.venv missing; run 'make setup' first" >&2
    unset _maglev_ws _maglev_repo
    return 1
fi

# The venv activate script and colcon's setup.bash both read unset variables;
# relax `set -u` while they run and restore the caller's setting afterwards.
case $- in *u*) _maglev_had_u=1 ;; *) _maglev_had_u= ;; esac
set +u

# shellcheck disable=SC1091
. "$_maglev_repo/.venv/bin/activate"

case ":${AMENT_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac

if [ -f "$_maglev_ws/install/setup.bash" ]; then
    # shellcheck disable=SC1091
    . "$_maglev_ws/install/setup.bash"
else
    echo "ros2_ws/activate.sh: $_maglev_ws/install/setup.bash missing; run 'make build'" >&2
fi

[ -n "$_maglev_had_u" ] && set -u

export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

case ":$PATH:" in
    *":$_maglev_ws/bin:"*) ;;
    *) export PATH="$_maglev_ws/bin:$PATH" ;;
esac

unset _maglev_ws _maglev_repo _maglev_had_u
