# shellcheck shell=bash
# Source me: keeps ROS 2 DDS traffic on this machine and picks a ROS_DOMAIN_ID.
#   . scripts/ros_env.sh
# DDS on loopback only (shell twin of rlga_ros/dds_env.py): the Fast DDS profile
# config/dds/fastdds_localhost.xml (shared memory + UDPv4 bound to 127.0.0.1, no multicast) with
# ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, so that the profile decides (LOCALHOST would make
# rmw_fastrtps add listening sockets on 0.0.0.0 and the LAN address). Without the profile, or with
# another RMW: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (discovery still on this machine).
# An existing ROS_DOMAIN_ID is respected; otherwise one in 1..101 is derived from the repo path,
# so two checkouts on one machine do not share a domain. The tests use ROS_DOMAIN_ID and the 3 ids
# after it, or RLGA_TEST_DOMAINS=A..B (docs/TOPICS.md).
_rlga_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
_rlga_profile="$_rlga_root/config/dds/fastdds_localhost.xml"
export ROS_STATIC_PEERS=""          # static peers would reach beyond localhost
unset ROS_LOCALHOST_ONLY            # deprecated in Jazzy; the range replaces it
case "${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}" in
  rmw_fastrtps_cpp|rmw_fastrtps_dynamic_cpp) _rlga_fastdds=1 ;;
  *) _rlga_fastdds=0 ;;
esac
# the profile is checked as rlga_ros/dds_env.py checks it (builtin transports off, every UDP transport
# whitelisted to 127.0.0.1), by that very function; without python3 the fail-safe LOCALHOST applies
_rlga_loopback() {
  command -v python3 >/dev/null 2>&1 || return 1
  python3 - "$_rlga_root/rlga_ros/dds_env.py" "$_rlga_profile" <<'PY'
import importlib.util, sys
from pathlib import Path
spec = importlib.util.spec_from_file_location("_rlga_dds_env", sys.argv[1])
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
sys.exit(0 if mod.profile_is_loopback(Path(sys.argv[2])) else 1)
PY
}
if [ "$_rlga_fastdds" = 1 ] && [ -f "$_rlga_profile" ] && _rlga_loopback; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$_rlga_profile" FASTDDS_DEFAULT_PROFILES_FILE="$_rlga_profile"
  export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
else
  unset FASTRTPS_DEFAULT_PROFILES_FILE FASTDDS_DEFAULT_PROFILES_FILE
  export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
fi
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  _rlga_sum="$(printf '%s' "$_rlga_root" | cksum | cut -d' ' -f1)"
  ROS_DOMAIN_ID=$(( _rlga_sum % 101 + 1 ))
  export ROS_DOMAIN_ID
  unset _rlga_sum
fi
unset _rlga_root _rlga_profile _rlga_fastdds
unset -f _rlga_loopback
