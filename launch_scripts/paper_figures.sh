#!/usr/bin/env bash
# Plans the paper's tasks offline with `pe_plan` and prints a table of the results
# (the table and plots of docs/performance.md come from this script).
#   launch_scripts/paper_figures.sh [OUT_DIR]     (default: out/paper)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/paper}
cargo build --release -q -p pe_hybrid_nodes --bin pe_plan
plan=target/release/pe_plan
runs=()
for f in 0.5 2 4; do
  "$plan" swing --freq "$f" --preset paper-deg --out "$out/swing-deg-${f}hz" --quiet
  runs+=("$out/swing-deg-${f}hz")
done
for f in 0.5 2 4; do
  "$plan" swing --freq "$f" --preset paper-rad --out "$out/swing-rad-${f}hz" --quiet
  runs+=("$out/swing-rad-${f}hz")
done
for a in both pam-only motor-only; do
  "$plan" swing-up --actuators "$a" --out "$out/swing-up-$a" --quiet
  runs+=("$out/swing-up-$a")
done
python3 - "${runs[@]}" <<'PY'
import json, sys
print()
print("| task | preset | actuators | RMS error [rad] | PAM share | final angle error [rad] | final velocity [rad/s] | cost | iterations | solve [ms] | converged |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for d in sys.argv[1:]:
    s = json.load(open(f"{d}/summary.json"))
    p = s["parameters"]
    task = f"swing {p['frequency']} Hz" if s["task"] == "swing" else "swing-up"
    print(f"| {task} | {s['preset']} | {s['actuators']} | {s['rms_error']:.4f} | {s['pam_share']:.3f} | "
          f"{s['final_angle_error']:.4f} | {s['final_state'][1]:.3f} | {s['cost']:.4g} | {s['iterations']} | "
          f"{s['solve_ms']:.1f} | {s['converged']} |")
PY
echo
echo "plots: $out/*/plot.png"
