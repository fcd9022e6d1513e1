#!/usr/bin/env bash
# Everything that needs a registry, for the scripts that start DDS participants: they call it
# before they enter their loopback-only network namespace, where no registry can be reached. The Debian packages and the patched DDS stack
# (launch_scripts/setup_debian.sh), every crate the workspace needs (cargo fetch), then the
# release build of the nodes. Each step does nothing when it is already done.
#   launch_scripts/prepare.sh [--python] [--no-build]
set -euo pipefail
cd "$(dirname "$0")/.."
python=() build=true
for a in "$@"; do
  case "$a" in
    --python) python=(--python) ;;
    --no-build) build=false ;;
    *) echo "error: prepare.sh: unknown option '$a' (use --python, --no-build)" >&2; exit 2 ;;
  esac
done
launch_scripts/setup_debian.sh "${python[@]}"
cargo fetch --locked -q || { echo "error: prepare.sh: cargo could not fetch the workspace's crates (is crates.io reachable?)" >&2; exit 1; }
if [ "$build" = true ]; then
  if [ ! -x target/release/pe_launch ]; then
    echo "== building the suite (release; the first build takes about 5 minutes on 2 cores)"
  fi
  cargo build --release --locked -q -p pe_hybrid_nodes --bins
fi
