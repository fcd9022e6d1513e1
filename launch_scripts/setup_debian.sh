#!/usr/bin/env bash
# Installs what pe_hybrid needs on Debian (only what is missing), builds the patched DDS stack
# (launch_scripts/patch_crates.sh: the published rustdds and ros2-client with
# third_party/patches applied), and with `--python` the Python venv (.venv) with the
# independent DDS and rosbag peers the interop tests use (and stress-ng, their load).
set -euo pipefail
cd "$(dirname "$0")/.."
need=()
pkgs=(patch pkg-config libfontconfig1-dev fonts-dejavu-core iproute2 util-linux python3-venv)
# The tests' load generator (tests/soak_record.sh).
[ "${1:-}" != "--python" ] || pkgs+=(stress-ng)
for pkg in "${pkgs[@]}"; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if ((${#need[@]})); then
  echo "== installing Debian packages: ${need[*]}"
  sudo_=""; [ "$(id -u)" -eq 0 ] || sudo_="sudo"
  $sudo_ apt-get update -q && $sudo_ apt-get install -y -q --no-install-recommends "${need[@]}"
fi
command -v cargo >/dev/null || { echo "error: cargo not found: install Rust 1.88 or newer (rustup) first" >&2; exit 1; }
launch_scripts/patch_crates.sh
if [ "${1:-}" = "--python" ]; then
  if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import cyclonedds, rosbags' 2>/dev/null; then
    echo "== creating .venv with cyclonedds and rosbags"
    python3 -m venv .venv
    .venv/bin/pip install -q 'cyclonedds==11.0.1' 'rosbags==0.11.9'
  fi
fi
