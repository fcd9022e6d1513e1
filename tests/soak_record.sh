#!/usr/bin/env bash
# Nothing lost: the simulated arm in real time (plant bridge, both controllers, planner) with
# a recorder, for MINUTES (default 10) at 250 Hz, executing a 2 Hz swing every 30 s. Then the
# bag's count per topic is compared with what each publisher says it published (the bridge's
# stats file, the controllers' shutdown lines), and the plant-step stamps of the state
# streams are checked for gaps (with rosbags, an independent reader): a step may be missing
# only where the publisher says its publication was refused (rustdds' WouldBlock), never sent.
# All along, a bounded CPU and memory hog runs beside the suite (stress-ng: two CPU workers at
# 70 % load and one worker holding 256 MB, started and stopped here), so acknowledgements lag
# as on a loaded host. Every node's RSS is sampled every 10 s; none may grow by more than
# 2 MB after the first 2 minutes (judged in runs of 3 minutes or more).
#   tests/soak_record.sh [MINUTES] [BIN_DIR] [PYTHON]
# Prints one line per topic, one per node's memory, and `soak: ok` or `soak: FAIL ...`; exit
# code 0 only if nothing was lost and no node grew. Runs in a private network namespace with
# only lo. PE_SOAK_HOG=0 runs it without the hog.
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
MIN=${1:-10}
source "$ROOT/tests/interop/common.sh"
source "$ROOT/tests/common/rss.sh"
bins_and_python "${2:-}" "${3:-}"
in_loopback_netns "$0" "$MIN" "$BIN" "$PY"
export ROS_DOMAIN_ID=19 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_LOCALHOST_ONLY=1
W=$(mktemp -d /tmp/pe_soak.XXXXXX)
P="$ROOT/params/pe_arm.yaml"
declare -A PID
trap 'for p in "${PID[@]}" ${HOG:-} ${SAMPLER:-}; do kill -KILL "$p" 2>/dev/null; done' EXIT
if [ "${PE_SOAK_HOG:-1}" != 0 ]; then
  command -v stress-ng > /dev/null || { echo "soak: FAIL stress-ng is missing (launch_scripts/setup_debian.sh installs it)"; exit 1; }
  stress-ng --cpu 2 --cpu-load 70 --vm 1 --vm-bytes 256M --vm-keep --timeout $((MIN * 60 + 30))s \
    --quiet > "$W/stress-ng.log" 2>&1 & HOG=$!
fi
"$BIN/recorder" --ros-args -p "output:=$W/bag" -p progress_period:=60.0 > "$W/recorder.log" 2>&1 & PID[recorder]=$!
sleep 3  # matched before the first sample
for n in pam_converter motor_stabilizer planner; do
  "$BIN/$n" --ros-args --params-file "$P" > "$W/$n.log" 2>&1 & PID[$n]=$!
done
sleep 2
# Four subscribers on each state topic: both controllers, the planner and the recorder.
"$BIN/plant_bridge" --ros-args --params-file "$P" -p "stats_file:=$W/bridge.json" -p wait_for_subscribers:=4 > "$W/plant_bridge.log" 2>&1 & PID[plant_bridge]=$!
bridge_started=$SECONDS
end=$((SECONDS + MIN * 60))
rss_sampler "$bridge_started" > "$W/rss.txt" &
SAMPLER=$!
requests=0
while ((SECONDS < end - 10)); do
  "$BIN/pe_request" swing --freq 2 --json --timeout 45 >> "$W/requests.jsonl" 2>>"$W/requests.err" && requests=$((requests + 1))
  left=$((end - SECONDS)); ((left > 0)) && sleep $((left < 30 ? left : 30))
done
while ((SECONDS < end)); do sleep 1; done
kill "$SAMPLER" 2>/dev/null
[ -z "${HOG:-}" ] || { kill -INT "$HOG" 2>/dev/null; wait "$HOG" 2>/dev/null; }
# Stop the publishers first (the bridge, then the controllers), the recorder last.
stop() { kill -INT "${PID[$1]}"; wait "${PID[$1]}"; unset "PID[$1]"; }
stop plant_bridge; sleep 1
stop pam_converter; stop motor_stabilizer; stop planner; sleep 2
stop recorder
counts=$("$PY" "$ROOT/tests/interop/bag_peer.py" soak "$W/bag")
"$PY" "$ROOT/tests/interop/bag_verdict.py" "$W" "$counts" "$requests"
rc=$?
"$PY" "$ROOT/tests/interop/rss_verdict.py" "$W/rss.txt" 5 120 170 || rc=1
"$PY" -c 'import json,sys; b=json.load(open(sys.argv[1])); print("bridge:", {k: b.get(k) for k in ("publish_failures","periods_over_twice_nominal","period_us_max")})' "$W/bridge.json" 2>/dev/null
echo "(bag and logs: $W)"
exit $rc
