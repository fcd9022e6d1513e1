#!/usr/bin/env bash
# How often the board's watchdog would trip on a lossy link: the suite over UDP to the board
# emulator (real time, the arm hanging, the bridge answering every sensor packet), with
# random loss of 1 %, 5 % and 10 % of the datagrams both ways, for SECONDS (60) each, the
# emulator's own watchdog out of the way (60 s). From its log: the runs of periods in which
# no new command was accepted, and so the trips a watchdog of W periods would have had
# (each run of W periods or more trips it once). Prints one Markdown row per loss.
#   launch_scripts/watchdog_loss.sh          (SECONDS_EACH=60)
set -euo pipefail
cd "$(dirname "$0")/.."
# Registries first (packages, crates, the build), then the namespace, which reaches none.
[ -n "${PE_HYBRID_NETNS:-}" ] || launch_scripts/prepare.sh
# shellcheck source=launch_scripts/loopback_only.sh
. launch_scripts/loopback_only.sh "$@"
B=target/release
W=$(mktemp -d /tmp/pe_watchdog.XXXXXX)
S=${SECONDS_EACH:-60}
launcher=
stop() { [ -z "$launcher" ] || { kill -INT "$launcher" 2>/dev/null; wait "$launcher" 2>/dev/null || true; launcher=; }; }
trap stop EXIT
echo "| loss (each way) | periods | longest run without a command [periods] | trips of a 3-period (12 ms) watchdog | 5 (20 ms) | 10 (40 ms) | 25 (100 ms) |"
echo "|---|---|---|---|---|---|---|"
for loss in 0.01 0.05 0.10; do
  log=$W/emulator_$loss.jsonl
  "$B/pe_launch" launch_scripts/pe_arm.launch.yaml plant:=emulator \
    emulator_args:="--loss $loss --watchdog-ms 60000 --seed 3 --log $log" >> "$W/launch.log" 2>&1 &
  launcher=$!
  sleep "$((S + 5))"
  stop
  python3 - "$loss" "$log" <<'PY'
import json, sys
loss, path = sys.argv[1], sys.argv[2]
rows = [json.loads(l) for l in open(path)]
# Skip the start (the bridge configures and activates), then count the periods since the
# last new command.
seqs = [r.get("command_sequence") for r in rows][1250:]
runs, run, last = [], 0, None
for s in seqs:
    if s is not None and s != last:
        if run:
            runs.append(run)
        run, last = 0, s
    else:
        run += 1
if run:
    runs.append(run)
trips = lambda w: sum(1 for r in runs if r >= w)
print(f"| {float(loss) * 100:.0f} % | {len(seqs)} | {max(runs, default=0)} | {trips(3)} | {trips(5)} | {trips(10)} | {trips(25)} |")
PY
done
echo "(logs in $W)"
