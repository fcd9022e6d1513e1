#!/usr/bin/env bash
# The hardware path against the simulation, through the whole suite: the same requests on
# plant:=sim and on plant:=emulator (the bridge over UDP to pe_board_emulator, the same
# arm inside, with the board's quantization and EMULATOR_ARGS, by default 2 counts of A/D
# noise), lockstep, recorded. Prints one Markdown row per execution: tracking, PAM share,
# and the size of the PAM converter's PI correction (from the bag's pressure commands).
#   launch_scripts/udp_vs_sim.sh          (EMULATOR_ARGS="--adc-noise 2" by default)
set -euo pipefail
cd "$(dirname "$0")/.."
# Registries first (packages, crates, the build), then the namespace, which reaches none.
[ -n "${PE_HYBRID_NETNS:-}" ] || launch_scripts/prepare.sh --python
# shellcheck source=launch_scripts/loopback_only.sh
. launch_scripts/loopback_only.sh "$@"
B=target/release
W=$(mktemp -d /tmp/pe_udp_vs_sim.XXXXXX)
EMULATOR_ARGS=${EMULATOR_ARGS:---adc-noise 2}
launcher=
stop() { [ -z "$launcher" ] || { kill -INT "$launcher" 2>/dev/null; wait "$launcher" 2>/dev/null || true; launcher=; }; }
trap stop EXIT
echo "| plant | execution | RMS [rad] | max [rad] | PAM share | PI correction RMS / max [MPa] |"
echo "|---|---|---|---|---|---|"
for plant in sim emulator; do
  bag=$W/$plant
  "$B/pe_launch" launch_scripts/pe_arm.launch.yaml plant:=$plant lockstep:=true record:=true \
    bag:="$bag" emulator_args:="$EMULATOR_ARGS" >> "$W/launch_$plant.log" 2>&1 &
  launcher=$!
  sleep 3
  : > "$W/results_$plant.jsonl"
  # The swing-up last: it ends held at the top, and the others start from the hanging arm.
  for task in "swing --freq 0.5" "swing --freq 2" "swing --freq 4" "excite --duration 40" "swing-up"; do
    # shellcheck disable=SC2086
    "$B/pe_request" $task --json --timeout 180 | tail -1 >> "$W/results_$plant.jsonl"
  done
  stop
  .venv/bin/python - "$plant" "$bag" "$W/results_$plant.jsonl" <<'PY'
import json, sys, math
from pathlib import Path
from rosbags.highlevel import AnyReader
plant, bag, results = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
corr = {}
with AnyReader([bag]) as r:
    conns = [c for c in r.connections if c.topic.endswith("pam/pressure_command")]
    for c, _, raw in r.messages(connections=conns):
        m = r.deserialize(raw, c.msgtype)
        if m.plan_id:
            corr.setdefault(m.plan_id, []).append(m.correction)
names = ["swing 0.5 Hz", "swing 2 Hz", "swing 4 Hz", "excite 40 s", "swing-up"]
for name, line in zip(names, open(results)):
    res = json.loads(line)
    c = corr.get(res.get("plan_id"), [])
    rms = math.sqrt(sum(x * x for x in c) / len(c)) if c else float("nan")
    mx = max((abs(x) for x in c), default=float("nan"))
    print(f"| {plant} | {name} | {res['rms_error']:.4f} | {res['max_abs_error']:.4f} | "
          f"{100 * res['pam_share']:.1f} % | {rms:.4f} / {mx:.4f} |")
PY
done
echo "(bags and logs in $W)"
