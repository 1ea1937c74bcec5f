# shellcheck shell=bash
# Source me: keeps ROS 2 DDS traffic on this machine and picks a ROS_DOMAIN_ID.
#   . scripts/ros_env.sh
# An existing ROS_DOMAIN_ID is respected; otherwise one in 1..101 is derived from the repo path,
# so two checkouts on one machine do not share a domain. (rlga_ros's Python side sets these too.)
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_STATIC_PEERS=""          # static peers would reach beyond localhost
unset ROS_LOCALHOST_ONLY            # deprecated in Jazzy; the range above replaces it
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  _rlga_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
  _rlga_sum="$(printf '%s' "$_rlga_root" | cksum | cut -d' ' -f1)"
  ROS_DOMAIN_ID=$(( _rlga_sum % 101 + 1 ))
  export ROS_DOMAIN_ID
  unset _rlga_root _rlga_sum
fi
