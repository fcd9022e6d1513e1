# Sourced by the scripts that start DDS participants: re-executes the calling script in a
# private network namespace with only `lo` up, when one can be made, and sets the ROS 2
# loopback-only discovery in any case. Usage, at the top of a script, from the repository
# root:   . launch_scripts/loopback_only.sh "$@"
if [ -z "${PE_HYBRID_NETNS:-}" ] && unshare --net --map-root-user true 2>/dev/null; then
  userns=(--map-root-user); [ "$(id -u)" -eq 0 ] && userns=()
  exec env PE_HYBRID_NETNS=1 unshare --net "${userns[@]}" -- bash -c 'ip link set lo up && exec "$0" "$@"' "$0" "$@"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_LOCALHOST_ONLY=1
