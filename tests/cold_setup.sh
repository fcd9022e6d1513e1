#!/usr/bin/env bash
# The set-up from nothing, as on a fresh machine: a fresh clone of this checkout's HEAD (no
# generated third_party/crates/, no .cargo/config.toml), CARGO_HOME an empty directory, then
# the main job's set-up steps (launch_scripts/prepare.sh without the build: the Debian
# packages, the patched DDS stack, cargo fetch). Then cargo must resolve the whole workspace
# offline, from what was fetched. Needs the registries: run it outside any network
# namespace. Prints `cold set-up: N passed, M failed`.
#   tests/cold_setup.sh
set -uo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
pass=0 fail=0
check() { # NAME, then a command that succeeds when the check passes
  local name=$1; shift
  if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAIL cold set-up: $name"; fi
}
git clone -q --no-local . "$tmp/repo"
mkdir "$tmp/cargo-home"
export CARGO_HOME=$tmp/cargo-home
cd "$tmp/repo"
check "the clone has no patched crates" test ! -e third_party/crates
start=$(date +%s)
check "launch_scripts/prepare.sh --no-build succeeds with an empty CARGO_HOME" launch_scripts/prepare.sh --no-build
echo "  (set-up took $(($(date +%s) - start)) s)"
check "the patched crates are unpacked" test -f third_party/crates/rustdds-0.15.1/Cargo.toml
check "cargo resolves every workspace crate offline" \
  cargo metadata --offline --locked --format-version 1 -q >/dev/null
echo "cold set-up: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
