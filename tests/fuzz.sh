#!/usr/bin/env bash
# Coverage-guided fuzzing of every parser (fuzz/src/bin/*.rs), each for SECONDS (default 20),
# with AFL++ through cargo-afl on the stable toolchain. Each target starts from its corpus
# (fuzz/corpus/<target>/) and fails on any crash (a panic, an abort, memory beyond the
# limit) or hang it finds; what it found is copied to target/fuzz-findings/<target>/, to go
# into fuzz/regressions/<target>/ once fixed (nodes/tests/fuzz_corpus.rs replays it).
#   tests/fuzz.sh [SECONDS] [TARGET...]
#   tests/fuzz.sh --prepare     (only install and build: needs crates.io, so outside a
#                               network namespace; the fuzzers themselves need no network)
# Prints one line per target (execs per second, edges found, new inputs) and
# `fuzz: N passed, M failed`. cargo-afl and its AFL++ are installed on first use (crates.io).
set -uo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PREPARE=0
if [ "${1:-}" = "--prepare" ]; then PREPARE=1; shift; fi
SECS=${1:-20}
shift || true
TARGETS=("$@")
if [ ${#TARGETS[@]} -eq 0 ]; then
  for f in fuzz/src/bin/*.rs; do TARGETS+=("$(basename "$f" .rs)"); done
fi
mkdir -p target
CARGO_HOME=${CARGO_HOME:-$HOME/.cargo}
export PATH="$CARGO_HOME/bin:$PATH"

# cargo-afl, and the AFL++ it bundles (built once per rustc version, without LLVM plugins:
# the stable toolchain's sanitizer-coverage instrumentation).
if ! command -v cargo-afl > /dev/null; then
  echo "installing cargo-afl (once)"
  cargo install cargo-afl --version 0.18.2 --locked -q || { echo "fuzz: 0 passed, 1 failed (cargo-afl did not install)"; exit 1; }
fi
if ! cargo afl --version 2>/dev/null | grep -q 'AFL++'; then
  echo "building AFL++ for cargo-afl (once)"
  cargo afl config --build > target/afl-config.log 2>&1 || { echo "fuzz: 0 passed, 1 failed (AFL++ did not build: target/afl-config.log)"; exit 1; }
fi

# The instrumented targets: a target dir of their own (other compiler flags).
export CARGO_TARGET_DIR="$ROOT/target/afl"
(cd fuzz && cargo afl build --release --locked -q) || { echo "fuzz: 0 passed, 1 failed (the targets did not build)"; exit 1; }
((PREPARE == 0)) || exit 0

export AFL_NO_UI=1 AFL_SKIP_CPUFREQ=1 AFL_I_DONT_CARE_ABOUT_MISSING_CRASHES=1 AFL_NO_AFFINITY=1
export AFL_FAST_CAL=1 AFL_QUIET=1
passed=0
failed=0
out_root="$ROOT/target/afl-out"
findings="$ROOT/target/fuzz-findings"
rm -rf "$out_root" "$findings"
mkdir -p "$out_root"
for t in "${TARGETS[@]}"; do
  out="$out_root/$t"
  # -V: stop after SECS; -m: 1 GB of address space at most (an allocation sized by the input is
  # a crash); -t: 200 ms a run at most (a hang); -c -: no second CMPLOG run.
  timeout -k 10 $((SECS + 60)) cargo afl fuzz -V "$SECS" -m 1024 -t 200 -c - \
    -i "fuzz/corpus/$t" -o "$out" "$CARGO_TARGET_DIR/release/$t" > "$out.log" 2>&1
  code=$?
  stats="$out/default/fuzzer_stats"
  if [ ! -f "$stats" ]; then
    echo "FAIL fuzz $t: AFL++ did not run (exit $code): $(tail -n 3 "$out.log" | tr '\n' ' ')"
    failed=$((failed + 1))
    continue
  fi
  stat() { awk -F' *: *' -v k="$1" '$1 == k { print $2 }' "$stats"; }
  crashes=$(stat saved_crashes)
  hangs=$(stat saved_hangs)
  line="$t: $(stat execs_done) execs, $(stat execs_per_sec) execs/s, $(stat edges_found) of $(stat total_edges) edges ($(stat bitmap_cvg)), corpus $(stat corpus_count), $crashes crashes, $hangs hangs"
  if [ "${crashes:-0}" != 0 ] || [ "${hangs:-0}" != 0 ]; then
    mkdir -p "$findings/$t"
    cp "$out"/default/crashes/id:* "$out"/default/hangs/id:* "$findings/$t/" 2> /dev/null
    echo "FAIL fuzz $line (inputs in target/fuzz-findings/$t)"
    failed=$((failed + 1))
  else
    echo "ok   fuzz $line"
    passed=$((passed + 1))
  fi
done
echo "fuzz: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
