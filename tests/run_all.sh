#!/usr/bin/env bash
# Runs every test of pe_hybrid: formatting, lints, unit, property, integration and
# command-line tests. Installs what the tests need first. The test processes run inside a
# private network namespace that has only `lo`, so nothing they start (DDS participants in
# particular) can send a packet anywhere but loopback.
#   tests/run_all.sh            (as root, or with unprivileged user namespaces)
set -euo pipefail
cd "$(dirname "$0")/.."

# --- what the tests need -------------------------------------------------------------
need=()
for pkg in pkg-config libfontconfig1-dev fonts-dejavu-core iproute2 util-linux; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if ((${#need[@]})); then
  echo "== installing Debian packages: ${need[*]}"
  sudo_=""; [ "$(id -u)" -eq 0 ] || sudo_="sudo"
  $sudo_ apt-get update -q && $sudo_ apt-get install -y -q --no-install-recommends "${need[@]}"
fi
command -v cargo >/dev/null || { echo "error: cargo not found: install Rust (https://rustup.rs) first" >&2; exit 1; }

# --- loopback-only sandbox -------------------------------------------------------------
# Every test runs as `isolated CMD...`: a new network namespace with only `lo` up.
isolated() {
  local ns=(unshare --net)
  [ "$(id -u)" -eq 0 ] || ns=(unshare --map-root-user --net)
  "${ns[@]}" -- sh -c 'ip link set lo up && exec "$@"' sh "$@"
}
export ROS_LOCALHOST_ONLY=1 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets -q -- -D warnings
echo "== build"
cargo build --workspace --all-targets -q
echo "== tests (network namespace with loopback only)"
log=$(mktemp)
status=0
if ! isolated cargo test --workspace -q 2>&1 | tee "$log"; then status=1; fi
# One closing line over every test binary.
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
rm -f "$log"
exit "$status"
