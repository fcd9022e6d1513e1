#!/usr/bin/env bash
# Nothing lost: the simulated arm in real time (plant bridge, both controllers, planner) with
# a recorder, for MINUTES (default 10) at 250 Hz, executing a 2 Hz swing every 30 s. Then the
# bag's count per topic is compared with what each publisher says it published (the bridge's
# stats file, the controllers' shutdown lines), and the plant-step stamps of the state
# streams are checked for gaps (with rosbags, an independent reader): a step may be missing
# only where the publisher says its publication was refused (rustdds' WouldBlock), never sent.
#   tests/soak_record.sh [MINUTES] [BIN_DIR] [PYTHON]
# Prints one line per topic and `soak: ok` or `soak: FAIL ...`; exit code 0 only if nothing
# was lost. Runs in a private network namespace with only lo.
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
MIN=${1:-10}
source "$ROOT/tests/interop/common.sh"
bins_and_python "${2:-}" "${3:-}"
in_loopback_netns "$0" "$MIN" "$BIN" "$PY"
export ROS_DOMAIN_ID=19 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_LOCALHOST_ONLY=1
W=$(mktemp -d /tmp/pe_soak.XXXXXX)
P="$ROOT/params/pe_arm.yaml"
declare -A PID
trap 'for p in "${PID[@]}"; do kill -KILL "$p" 2>/dev/null; done' EXIT
"$BIN/recorder" --ros-args -p "output:=$W/bag" -p progress_period:=60.0 > "$W/recorder.log" 2>&1 & PID[recorder]=$!
sleep 3  # matched before the first sample
for n in pam_converter motor_stabilizer planner; do
  "$BIN/$n" --ros-args --params-file "$P" > "$W/$n.log" 2>&1 & PID[$n]=$!
done
sleep 2
# Four subscribers on each state topic: both controllers, the planner and the recorder.
"$BIN/plant_bridge" --ros-args --params-file "$P" -p "stats_file:=$W/bridge.json" -p wait_for_subscribers:=4 > "$W/plant_bridge.log" 2>&1 & PID[plant_bridge]=$!
end=$((SECONDS + MIN * 60))
requests=0
while ((SECONDS < end - 10)); do
  "$BIN/pe_request" swing --freq 2 --json --timeout 45 >> "$W/requests.jsonl" 2>>"$W/requests.err" && requests=$((requests + 1))
  left=$((end - SECONDS)); ((left > 0)) && sleep $((left < 30 ? left : 30))
done
while ((SECONDS < end)); do sleep 1; done
# Stop the publishers first (the bridge, then the controllers), the recorder last.
stop() { kill -INT "${PID[$1]}"; wait "${PID[$1]}"; unset "PID[$1]"; }
stop plant_bridge; sleep 1
stop pam_converter; stop motor_stabilizer; stop planner; sleep 2
stop recorder
counts=$("$PY" "$ROOT/tests/interop/bag_peer.py" soak "$W/bag")
"$PY" "$ROOT/tests/interop/bag_verdict.py" "$W" "$counts" "$requests"
rc=$?
echo "(bag and logs: $W)"
exit $rc
