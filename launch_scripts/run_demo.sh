#!/usr/bin/env bash
# The main job: the whole suite on the simulated arm. Builds it, brings the four nodes up with
# pe_launch (lockstep simulation), asks the planner for the 2 Hz swing through its service,
# executes it and prints the closed-loop tracking result; then the same for the swing-up.
# The run is recorded into a rosbag2 bag (MCAP) and plotted from it; both paths are printed.
#   launch_scripts/run_demo.sh            (LOCKSTEP=false for real time, RECORD=false for no bag)
#   PLANT=emulator launch_scripts/run_demo.sh   the same over UDP: the hardware bridge and
#                                               pe_board_emulator with the simulated arm inside
# DDS stays on loopback: inside a private network namespace when one can be made, and with
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST in any case.
set -euo pipefail
cd "$(dirname "$0")/.."
# Registries first (packages, crates, the build), then the namespace, which reaches none.
[ -n "${PE_HYBRID_NETNS:-}" ] || launch_scripts/prepare.sh
# shellcheck source=launch_scripts/loopback_only.sh
. launch_scripts/loopback_only.sh "$@"
B=target/release
mkdir -p out/demo
RECORD=${RECORD:-true}
BAG=$PWD/out/demo/rosbag2_$(date +%Y_%m_%d-%H_%M_%S)
PLANT=${PLANT:-sim}
case "$PLANT" in sim|emulator) ;; *) echo "error: PLANT=$PLANT: use sim or emulator (a real arm: the launch file with plant:=hardware)" >&2; exit 2;; esac
echo "== bringing the suite up on plant:=$PLANT (log: out/demo/launch.log)"
$B/pe_launch launch_scripts/pe_arm.launch.yaml plant:="$PLANT" lockstep:="${LOCKSTEP:-true}" record:="$RECORD" bag:="$BAG" > out/demo/launch.log 2>&1 &
launcher=$!
trap 'kill -INT $launcher 2>/dev/null; wait $launcher 2>/dev/null || true' EXIT
sleep 2  # the recorder subscribes before the run starts
echo "== 2 Hz swing (preset paper-deg)"
$B/pe_request swing --freq 2 --timeout 120
echo "== swing-up (preset paper-swing-up), then 2 s held by the LQR"
$B/pe_request swing-up --timeout 120
echo "== stopping the suite"
kill -INT $launcher; wait $launcher 2>/dev/null || true
trap - EXIT
if [ "$RECORD" = true ]; then
  echo "== the recorded run"
  $B/pe_bag info "$BAG"
  $B/pe_bag plot "$BAG" -o "$BAG"_plot
  # The README's picture of the demo (docs/figures/demo.png): this run's plot.
  cp "${BAG}_plot.png" docs/figures/demo.png
  echo "bag:  $BAG"
  echo "plot: ${BAG}_plot.png (and .svg; also docs/figures/demo.png)"
fi
