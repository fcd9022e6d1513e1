#!/usr/bin/env bash
# The table of docs/mismatched-arm.md, "Tracking an arm that is not the model", through the node suite: the
# simulated arm is params/arms/mismatched.yaml (sim_model:=), the suite plans with
# params/model.yaml. The paper's tasks from the hanging arm (0.5, 2 and 4 Hz swings, the
# swing-up) on the nominal model; then an excite run recorded and identified with
# pe_identify; then the same tasks with the whole suite on the identified model (model:=).
# Lockstep, noiseless (tests/mismatched_arm.rs runs the same with sensor noise, in-process).
# Prints one Markdown row per run; the bags, logs and the identified model stay in the
# directory it names.
#   launch_scripts/mismatched_table.sh
set -euo pipefail
cd "$(dirname "$0")/.."
# Registries first (packages, crates, the build), then the namespace, which reaches none.
[ -n "${PE_HYBRID_NETNS:-}" ] || launch_scripts/prepare.sh
# shellcheck source=launch_scripts/loopback_only.sh
. launch_scripts/loopback_only.sh "$@"
B=target/release
W=$(mktemp -d /tmp/pe_mismatched.XXXXXX)
ARM=params/arms/mismatched.yaml
launcher=
start() { # pe_launch arguments
  "$B/pe_launch" launch_scripts/pe_arm.launch.yaml lockstep:=true sim_model:="$ARM" "$@" >> "$W/launch.log" 2>&1 &
  launcher=$!
  sleep 3
}
stop() { kill -INT "$launcher" 2>/dev/null; wait "$launcher" 2>/dev/null || true; launcher=; }
trap 'stop' EXIT
rows() { # LABEL
  local task out
  for task in "swing --freq 0.5" "swing --freq 2" "swing --freq 4" "swing-up"; do
    # shellcheck disable=SC2086
    out=$("$B/pe_request" $task --json --timeout 120 2>> "$W/requests.err" | tail -1)
    echo "$out" >> "$W/requests.jsonl"
    python3 - "$1" "$task" "$out" <<'EOF'
import json, math, sys
label, task, r = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
if not r.get("success"):
    print("| %s | %s | failed: %s |" % (task, label, r.get("message")))
elif task == "swing-up":
    print("| swing-up | %s | | | %+.4f | %.1f %% | (none) | (none) | held within %.4f rad of pi for %.1f s | |"
          % (label, r["final_theta"] - math.pi, 100 * r["pam_share"], r["hold_max_abs_error"], r["hold_seconds"]))
else:
    print("| %s | %s | %.4f | %.4f | | %.1f %% | %.1f | %.1f | %.2f of %.2f | %.3f, %.4f |"
          % (task.replace("swing --freq ", "swing ") + " Hz", label, r["rms_error"], r["max_abs_error"],
             100 * r["pam_share"], r["lead_in_max_motor"], r["end_max_motor"], r["rest_after"],
             r["end_seconds"], r["after_max_speed"], r["after_max_drift"]))
EOF
  done
}
echo "| task | model | RMS [rad] | max [rad] | final error [rad] | PAM share | lead-in motor peak [N m] | end motor peak [N m] | at rest after the task [s] | after the plan: speed [rad/s], moved [rad] |"
echo "|---|---|---|---|---|---|---|---|---|---|"
start
rows nominal
stop
start record:=true bag:="$W/excite"
"$B/pe_request" excite --duration 40 --json --timeout 180 2>> "$W/requests.err" | tail -1 >> "$W/requests.jsonl"
stop
"$B/pe_identify" "$W/excite" --out "$W/identified.yaml" > "$W/identify.log" 2>&1
start model:="$W/identified.yaml"
rows identified
stop
trap - EXIT
echo "(runs, bags and the identified model: $W)"
