# Sourced: two test hosts on this machine, as network namespaces joined by a veth pair at the
# Ethernet MTU, with addresses that exist only inside them (TEST-NET-1, 192.0.2.0/24) and a
# multicast route on the veth (DDS discovery). Nothing is attached to any other network.
#   two_hosts_up NAME      makes NAME_ws (192.0.2.1, the workstation) and NAME_robot
#                          (192.0.2.2, the robot's computer); needs root (ip netns)
#   on_host NAME_x CMD...  runs CMD in that namespace
#   two_hosts_down NAME    removes both namespaces (and so the veth pair)
# A caller traps two_hosts_down on EXIT.
WS_ADDR=192.0.2.1
ROBOT_ADDR=192.0.2.2
HOSTS_MTU=${HOSTS_MTU:-1500}

two_hosts_up() {
  local n=$1 h
  [ "$(id -u)" -eq 0 ] || { echo "error: two_hosts_up needs root (ip netns add)" >&2; return 2; }
  ip netns add "${n}_ws" && ip netns add "${n}_robot" || return 2
  ip link add "${n:0:6}w" type veth peer name "${n:0:6}r" || return 2
  ip link set "${n:0:6}w" netns "${n}_ws" && ip link set "${n:0:6}r" netns "${n}_robot" || return 2
  for h in ws robot; do
    local dev addr
    if [ $h = ws ]; then dev=${n:0:6}w addr=$WS_ADDR; else dev=${n:0:6}r addr=$ROBOT_ADDR; fi
    ip -n "${n}_$h" link set lo up
    # IPv4 only: no IPv6 link-local address either, so 192.0.2.x is all the veth has.
    ip netns exec "${n}_$h" sysctl -q -w "net.ipv6.conf.$dev.disable_ipv6=1" 2>/dev/null
    ip -n "${n}_$h" link set "$dev" mtu "$HOSTS_MTU" up
    ip -n "${n}_$h" addr add "$addr/24" dev "$dev"
    ip -n "${n}_$h" route add 224.0.0.0/4 dev "$dev"
  done
  # The link is up when both ends have a carrier.
  for _ in $(seq 50); do
    ip -n "${n}_ws" -o link show "${n:0:6}w" | grep -q LOWER_UP \
      && ip -n "${n}_robot" -o link show "${n:0:6}r" | grep -q LOWER_UP && return 0
    sleep 0.1
  done
  echo "error: the veth link between ${n}_ws and ${n}_robot did not come up" >&2
  return 2
}

on_host() {
  local h=$1; shift
  ip netns exec "$h" "$@"
}

two_hosts_down() {
  local n=$1 h
  for h in ws robot; do
    # Anything still running in a namespace keeps it: end it first.
    local pids
    pids=$(ip netns pids "${n}_$h" 2>/dev/null)
    [ -z "$pids" ] || kill -KILL $pids 2>/dev/null
    ip netns del "${n}_$h" 2>/dev/null
  done
  return 0
}
