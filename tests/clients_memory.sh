#!/usr/bin/env bash
# The planner's memory against its clients: the suite on the simulated arm (plant bridge,
# both controllers, planner), then CLIENTS (default 300) `pe_request swing --freq 2
# --no-execute` in a row, each a new DDS participant that plans once and leaves. The
# planner's RSS is sampled every 20 clients. Of the samples from client 60 on (its caches and
# glibc's arenas warm), the median of the last third may exceed that of the first third by at
# most 1536 kB: the heap steps up and down by some 1000 kB on its own, and what each client
# leaves behind (its discovery announcements, its endpoints' instances, its goal) must be
# freed. Before rustdds 0011 the planner grew some 70 kB a client, 15 MB over such a run.
#   tests/clients_memory.sh [CLIENTS] [BIN_DIR]
# Prints the samples and `clients memory: 1 passed, 0 failed` (or `... 0 passed, 1 failed`
# with the reason). Runs in a private network namespace with only lo.
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
N=${1:-300}
BIN=${2:-$ROOT/target/release}
case "$BIN" in /*) ;; *) BIN=$ROOT/$BIN ;; esac
source "$ROOT/launch_scripts/loopback_only.sh" "$@"
for n in planner plant_bridge pam_converter motor_stabilizer pe_request; do
  [ -x "$BIN/$n" ] || { echo "error: $BIN/$n is missing: build the release binaries first, outside the namespace (launch_scripts/prepare.sh)" >&2; exit 2; }
done
((N >= 120)) || { echo "error: CLIENTS must be 120 or more (the judged span starts at 60)" >&2; exit 2; }
export ROS_DOMAIN_ID=23 ROS_LOCALHOST_ONLY=1 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
W=$(mktemp -d /tmp/pe_clients.XXXXXX)
P="$ROOT/params/pe_arm.yaml"
pids=()
trap 'kill -KILL "${pids[@]}" 2>/dev/null' EXIT
for n in pam_converter motor_stabilizer planner; do
  "$BIN/$n" --ros-args --params-file "$P" > "$W/$n.log" 2>&1 & pids+=($!)
done
planner=${pids[2]}
sleep 2
"$BIN/plant_bridge" --ros-args --params-file "$P" > "$W/plant_bridge.log" 2>&1 & pids+=($!)
sleep 5
rss() { awk '/^VmRSS:/ { print $2 }' "/proc/$planner/status"; }
declare -A at
ok=0
for i in $(seq 1 "$N"); do
  timeout 60 "$BIN/pe_request" swing --freq 2 --no-execute --no-settle --json --timeout 50 \
    >> "$W/requests.jsonl" 2>> "$W/requests.err" && ok=$((ok + 1))
  if ((i % 20 == 0)); then
    at[$i]=$(rss)
    echo "after $i clients: planner RSS ${at[$i]} kB"
  fi
done
last=$((N / 20 * 20))
# The median of the last third of the samples from client 60 on, less that of the first.
median() { sort -n | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : int((v[NR / 2] + v[NR / 2 + 1]) / 2) }'; }
judged=(); for ((i = 60; i <= last; i += 20)); do judged+=("${at[$i]}"); done
third=$((${#judged[@]} / 3))
first=$(printf '%s\n' "${judged[@]:0:third}" | median)
final=$(printf '%s\n' "${judged[@]: -third}" | median)
growth=$((final - first))
why=""
((ok == N)) || why="$((N - ok)) of $N requests failed ($W/requests.err)"
((growth <= 1536)) || why="${why:+$why; }the planner grew $growth kB between the first and the last third of clients 60 to $last (medians $first -> $final kB)"
if [ -z "$why" ]; then
  echo "ok   clients memory: $N clients, all planned; the planner's RSS, medians of the first and the last third of clients 60 to $last: $first -> $final kB ($growth kB)"
  echo "clients memory: 1 passed, 0 failed"
  rm -rf "$W"
else
  echo "FAIL clients memory: $why (logs: $W)"
  echo "clients memory: 0 passed, 1 failed"
  exit 1
fi
