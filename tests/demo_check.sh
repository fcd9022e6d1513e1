#!/usr/bin/env bash
# The main job, as a new user runs it: launch_scripts/run_demo.sh end to end (it re-uses the
# release build when there is one), and what it prints: the 2 Hz swing tracked within
# 0.02 rad RMS, the swing-up held within 0.059 rad of the upright (the paper's final error),
# no ERROR or WARN line, and the bag and its plot written. Prints `demo: N passed, M failed`.
#   tests/demo_check.sh
set -uo pipefail
cd "$(dirname "$0")/.."
log=$(mktemp)
trap 'rm -f "$log"' EXIT
pass=0 fail=0
check() { # NAME, then a command that succeeds when the check passes
  local name=$1; shift
  if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAIL demo $name"; fi
}
launch_scripts/run_demo.sh > "$log" 2>&1
status=$?
sed 's/^/  | /' "$log"
check "exits with status 0 (it was $status)" test "$status" -eq 0
rms=$(sed -n 's/.*closed-loop RMS tracking error \([0-9.]*\) rad.*/\1/p' "$log" | head -1)
check "2 Hz swing RMS ${rms:-missing} rad <= 0.02" awk -v v="${rms:-9}" 'BEGIN { exit !(v <= 0.02) }'
held=$(sed -n 's/.*then held [0-9.]* s within \([0-9.]*\) rad of the target.*/\1/p' "$log" | head -1)
check "swing-up held within ${held:-missing} rad <= 0.059" awk -v v="${held:-9}" 'BEGIN { exit !(v <= 0.059) }'
noisy=$(grep -cE '\[(ERROR|WARN)\]|^(error|warning)' "$log")
check "prints no ERROR or WARN line ($noisy printed)" test "$noisy" -eq 0
bag=$(sed -n 's/^bag:  //p' "$log" | tail -1)
check "bag ${bag:-missing} written" test -f "${bag:-/nonexistent}/metadata.yaml"
check "plot ${bag:-missing}_plot.png written" test -s "${bag:-/nonexistent}_plot.png"
echo "demo: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
