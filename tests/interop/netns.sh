# Sourced by the test scripts: run the calling script inside a private network namespace that
# has only `lo`, so no DDS participant it starts can send a packet anywhere but loopback.
#   source tests/interop/netns.sh; in_loopback_netns "$0" ARGS...
# Re-executes the script there (`unshare -n`, as root, or in a user namespace otherwise) unless
# it already runs where `lo` is the only interface; brings `lo` up.

only_lo() {
  [ "$(ip -o link show | awk -F': ' '{sub(/@.*/, "", $2); print $2}' | sort -u | tr '\n' ' ')" = "lo " ]
}

in_loopback_netns() {
  if only_lo; then
    ip link set lo up 2>/dev/null || true
    return 0
  fi
  [ -z "${PE_NETNS_ENTERED:-}" ] || { echo "error: still see interfaces other than lo after unshare" >&2; exit 2; }
  local ns=(unshare --net)
  [ "$(id -u)" -eq 0 ] || ns=(unshare --map-root-user --net)
  exec env PE_NETNS_ENTERED=1 "${ns[@]}" -- bash -c 'ip link set lo up && exec bash "$0" "$@"' "$@"
}
