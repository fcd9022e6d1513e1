#!/usr/bin/env bash
# The Rust solver beside the plain C99 iLQG of the same problem (the yardstick in
# ../shared/anchors/ilqg-c, or ILQG_C=<its directory>), on this machine in one run: the C one
# and `cargo bench --bench anchor` alternately (best of REPS full solves each, twice), then
# criterion's per-iteration figures at N = 250 and 2500 and the MPC cycle. Prints one table.
#   launch_scripts/bench_vs_c.sh          (REPS=20)
set -euo pipefail
cd "$(dirname "$0")/.."
C_DIR=${ILQG_C:-../shared/anchors/ilqg-c}
if [ ! -x "$C_DIR/run.sh" ]; then
  echo "error: no C anchor at $C_DIR (set ILQG_C to the directory holding run.sh)" >&2
  exit 2
fi
REPS=${REPS:-20}
OUT=out/bench_vs_c; mkdir -p "$OUT"
cargo bench -q --bench anchor --no-run 2>/dev/null
run_c() {
  "$C_DIR/run.sh" follow -r "$REPS" 2>/dev/null | awk '{print $1, ($1=="swing-up" ? 1250 : 2500), $2, $3, $4, $5}'
  "$C_DIR/run.sh" follow -r "$REPS" -N 250 swing@0.5 swing@2 swing@4 2>/dev/null | awk '{print $1, 250, $2, $3, $4, $5}'
}
run_rust() { cargo bench -q --bench anchor -- -r "$REPS" 2>/dev/null | grep -E '^swing'; }
echo "== round 1: C, then Rust"; run_c > "$OUT/c1"; run_rust > "$OUT/r1"
echo "== round 2: Rust, then C"; run_rust > "$OUT/r2"; run_c > "$OUT/c2"
echo "== criterion: one iteration (N = 250, 1250, 2500) and the MPC cycle"
cargo bench -q --bench ilqg -- --warm-up-time 1 --measurement-time 3 "iteration/|mpc/" 2>/dev/null \
  > "$OUT/criterion"
python3 - "$OUT" <<'PY'
import sys, collections
out = sys.argv[1]
def load(name):
    d = {}
    for line in open(f"{out}/{name}"):
        t, n, it, cost, ms, us = line.split()
        d[(t, int(n))] = (int(it), float(cost), float(ms), float(us))
    return d
c = [load("c1"), load("c2")]; r = [load("r1"), load("r2")]
print("\n| task | N | C: iterations | C: cost | C: best solve [ms] | C: us/iteration | Rust: iterations | Rust: cost | Rust: best solve [ms] | Rust: us/iteration | Rust/C solve |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for key in r[0]:
    cb = min((x[key] for x in c), key=lambda v: v[2]); rb = min((x[key] for x in r), key=lambda v: v[2])
    print(f"| {key[0]} | {key[1]} | {cb[0]} | {cb[1]:.6g} | {cb[2]:.3f} | {cb[3]:.1f} | {rb[0]} | {rb[1]:.6g} | {rb[2]:.3f} | {rb[3]:.1f} | {rb[2] / cb[2]:.2f} |")
print("\n(best of two rounds of best-of-REPS each; the stopping rules differ, so compare solve times to the costs beside them; raw figures in", out + ")")
print("\ncriterion, one iteration of the 2 Hz swing's second iteration and one MPC cycle (median):")
name = None
for line in open(f"{out}/criterion"):
    words = line.split()
    if words and (words[0].startswith("iteration/") or words[0].startswith("mpc/")):
        name = words[0]
    if "time:" in words and name:
        i = words.index("time:")
        # [low median high]: the median is the 3rd and 4th words after "time:"
        print(f"  {name:32s} {words[i + 3]} {words[i + 4]}")
        name = None
PY
