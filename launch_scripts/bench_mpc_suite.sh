#!/usr/bin/env bash
# The receding horizon at 250 Hz in real time with the whole suite running (docs/mpc.md):
# brings the four nodes and the recorder up with pe_launch (real-time simulated arm), runs
# the 0.5, 2 and 4 Hz swings and the swing-up by MPC (pe_request --mpc), and prints each
# execution's tracking and the planner's cycle-time distribution (p50, p99, max, cycles over
# the 4 ms period). The figures are the planner's own: it times every cycle on its MPC thread.
#   launch_scripts/bench_mpc_suite.sh        (DURATION=4 by default: each swing's task length)
# DDS stays on loopback: inside a private network namespace when one can be made.
set -euo pipefail
cd "$(dirname "$0")/.."
# Registries first (packages, crates, the build), then the namespace, which reaches none.
[ -n "${PE_HYBRID_NETNS:-}" ] || launch_scripts/prepare.sh
# shellcheck source=launch_scripts/loopback_only.sh
. launch_scripts/loopback_only.sh "$@"
B=target/release
mkdir -p out/bench_mpc
BAG=$PWD/out/bench_mpc/rosbag2_$(date +%Y_%m_%d-%H_%M_%S)
$B/pe_launch launch_scripts/pe_arm.launch.yaml plant:=sim lockstep:=false record:=true bag:="$BAG" > out/bench_mpc/launch.log 2>&1 &
launcher=$!
trap 'kill -INT $launcher 2>/dev/null; wait $launcher 2>/dev/null || true' EXIT
sleep 2
D=${DURATION:-4}
SUMMARY='
import json, sys
r = json.load(sys.stdin)
msg = r["message"]
i = msg.find(" MPC cycles")
tail = "while a cycle ran"
cycles = msg[msg.rfind(";", 0, i) + 2:msg.find(tail, i) + len(tail)] if i >= 0 else "no MPC cycles reported"
print("  %s: RMS %.4f rad, max %.4f rad, PAM share %.1f %%" % (r["end_reason"], r["rms_error"], r["max_abs_error"], 100 * r["pam_share"]))
print("  " + cycles)
' 
for args in "swing --freq 0.5 --duration $D" "swing --freq 2 --duration $D" "swing --freq 4 --duration $D" "swing-up"; do
  echo "== $args --mpc"
  # shellcheck disable=SC2086
  $B/pe_request $args --mpc --json --timeout 120 2>> out/bench_mpc/pe_request.log | tail -1 | python3 -c "$SUMMARY"
done
kill -INT $launcher; wait $launcher 2>/dev/null || true
trap - EXIT
echo "bag: $BAG"
