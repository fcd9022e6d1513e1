#!/usr/bin/env bash
# Lifecycle (managed-node) interoperability with an independent DDS implementation (Eclipse
# Cyclone DDS, Python; see lifecycle_peer.py). Each check starts a fresh managed node and runs
# the peer against it:
#   walk_cyclone        from inactive, configure/activate/deactivate/cleanup by id and by label,
#                       two refusals, every query; rmw_cyclonedds service mapping
#   walk_enhanced       the same from unconfigured, ending with shutdown (finalized, where
#                       configure is refused); rmw_fastrtps (Enhanced) mapping
#   fault               activate refused while a fault is latched; clear_fault; activate; the
#                       node drops itself to inactive on a new fault (deactivate events)
# The node is the example nodes/examples/managed_node.rs under the bridge's name, or with
# PE_LIFECYCLE_NODE=bridge the plant bridge itself (walk checks only; the start state it must
# be in: PE_LIFECYCLE_START, default inactive).
#
#   tests/interop/run_lifecycle_interop.sh [BIN_DIR] [PYTHON]
# BIN_DIR defaults to $PE_BIN_DIR, then target/release (the example: BIN_DIR/examples/
# managed_node, from `cargo build --release -p pe_hybrid_nodes --example managed_node`);
# PYTHON (with cyclonedds==11.0.1) to $PYTHON, then .venv/bin/python, then python3. Everything
# runs in a private network namespace with only lo. Exit code 0 only if every check passes;
# the logs are kept in /tmp/pe_lifecycle.* (named on failure).
set -uo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
source "$HERE/common.sh"
bins_and_python "${1:-}" "${2:-}"
in_loopback_netns "$0" "$BIN" "$PY"

BRIDGE=0; [ "${PE_LIFECYCLE_NODE:-}" = bridge ] && BRIDGE=1
if ((BRIDGE)); then
  [ -x "$BIN/plant_bridge" ] || { echo "error: $BIN/plant_bridge is missing" >&2; exit 2; }
else
  [ -x "$BIN/examples/managed_node" ] || {
    echo "error: $BIN/examples/managed_node is missing (cargo build --release -p pe_hybrid_nodes --example managed_node)" >&2; exit 2; }
fi
"$PY" -c 'import cyclonedds' 2>/dev/null || { echo "error: $PY cannot import cyclonedds" >&2; exit 2; }

export ROS_DOMAIN_ID=18 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
LOGS=$(mktemp -d /tmp/pe_lifecycle.XXXXXX)
NODE_PID=""
stop_node() {
  [ -n "$NODE_PID" ] || return 0
  kill -INT "$NODE_PID" 2>/dev/null
  for _ in $(seq 30); do kill -0 "$NODE_PID" 2>/dev/null || break; sleep 0.1; done
  kill -KILL "$NODE_PID" 2>/dev/null; wait "$NODE_PID" 2>/dev/null; NODE_PID=""
}
trap stop_node EXIT
# start_node NAME RMW ARGS...: a fresh managed node at /pe_arm/plant_bridge
start_node() {
  local name=$1 rmw=$2; shift 2
  if ((BRIDGE)); then
    RMW_IMPLEMENTATION=$rmw "$BIN/plant_bridge" --ros-args --params-file "$ROOT/params/pe_arm.yaml" \
      > "$LOGS/$name.node.log" 2>&1 &
  else
    RMW_IMPLEMENTATION=$rmw "$BIN/examples/managed_node" --ros-args -r __node:=plant_bridge "$@" \
      > "$LOGS/$name.node.log" 2>&1 &
  fi
  NODE_PID=$!
  sleep 1
}
peer() { (cd "$HERE" && "$PY" lifecycle_peer.py --node /pe_arm/plant_bridge "$@" 2>>"$LOGS/peer.err"); }
# lverdict JSON CODE: common.sh's verdict, where the peer's own "failures" and "error"
# always count.
PEER_CHECKS='bad += r.get("failures", [])
need("error" not in r, r.get("error", ""))
'
lverdict() { verdict "$1" "$PEER_CHECKS$2"; }
passed=0 failed=0
report() {  # report NAME REASON JSON...
  local name=$1 reason=$2; shift 2
  if [ -z "$reason" ]; then echo "ok $name"; passed=$((passed + 1))
  else echo "FAIL $name: $reason"; failed=$((failed + 1)); fi
  for d in "$@"; do echo "    $d"; done
}
WALKED='
steps = r.get("steps", [])
need(len(steps) >= 4 and all(s.get("success") for s in steps),
     "not every transition succeeded: %s" % [(s["transition"], s.get("success")) for s in steps])
need(r.get("end_state") == r.get("start_state") or r.get("end_state", [0])[0] == 4,
     "ends in %s" % r.get("end_state"))'

# (a) the walk, Cyclone mapping
start=${PE_LIFECYCLE_START:-inactive}
start_node walk_cyclone rmw_cyclonedds_cpp -p start:=inactive
out=$(peer --mapping cyclone --expect-start "$start")
stop_node
report walk_cyclone "$(lverdict "$out" "$WALKED")" "$out"

# (b) the walk, Enhanced mapping, from unconfigured to finalized
if ((BRIDGE)); then
  start_node walk_enhanced rmw_fastrtps_cpp
  out=$(peer --mapping enhanced --expect-start "$start")
  code=$WALKED
else
  start_node walk_enhanced rmw_fastrtps_cpp -p start:=unconfigured
  out=$(peer --mapping enhanced --expect-start unconfigured --shutdown)
  code="$WALKED"'
need(r.get("end_state") == [4, "finalized"], "not finalized: %s" % r.get("end_state"))
need(r.get("configure_when_finalized") is False, "configure from finalized: %s" % r.get("configure_when_finalized"))'
fi
stop_node
report walk_enhanced "$(lverdict "$out" "$code")" "$out"

# (c) a latched fault: activate refused; clear_fault; activate; the node drops to inactive
if ((! BRIDGE)); then
  start_node fault rmw_cyclonedds_cpp -p start:=inactive -p fault:=true -p fault_after:=1.0
  refused=$(peer --steps activate)
  cleared=$(peer --clear-fault --steps activate --watch 2.5)
  stop_node
  r1=$(lverdict "$refused" '
s = r.get("steps", [{}])[0]
need(s.get("success") is False and s.get("state_after") == [2, "inactive"], "activate with a fault: %s" % s)
need(s.get("events") == [[3, "activate", 2, 13], [31, "transition_failure", 13, 2]], "events %s" % s.get("events"))')
  r2=$(lverdict "$cleared" '
need(r.get("clear_fault", {}).get("success") is True, "clear_fault: %s" % r.get("clear_fault"))
need(r.get("steps", [{}])[0].get("success") is True, "activate after clear_fault: %s" % r.get("steps"))
need(r.get("watched_events") == [[4, "deactivate", 3, 14], [40, "transition_success", 14, 2]],
     "on the fault: events %s" % r.get("watched_events"))
need(r.get("end_state") == [2, "inactive"], "after the fault: %s" % r.get("end_state"))')
  report fault "$r1${r2:+; $r2}" "$refused" "$cleared"
fi

echo "lifecycle interop: $passed passed, $failed failed"
if ((failed == 0)); then rm -rf "$LOGS"; else echo "(logs: $LOGS)"; fi
exit $((failed > 0))
