# Sourced by the test scripts (interop/run_interop.sh, interop/run_bag_interop.sh,
# soak_record.sh).
#   bins_and_python BIN_DIR PYTHON   sets BIN and PY (absolute): BIN_DIR defaults to
#                                    $PE_BIN_DIR, then target/release; PYTHON to $PYTHON,
#                                    then .venv/bin/python, then python3
#   verdict JSON CODE [ARG]          runs the Python CODE with r = the parsed JSON line (ARG in
#                                    sys.argv[3]); need(cond, msg) records a failure; prints
#                                    the failures, "" when none. A check that cannot run (bad
#                                    JSON, an exception, no Python) is a failure, never a pass
#   in_loopback_netns "$0" ARGS...   runs the calling script inside a private network
#                                    namespace that has only `lo`, so no DDS participant it
#                                    starts can send a packet anywhere but loopback
COMMON_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)

bins_and_python() {
  local want=${1:-${PE_BIN_DIR:-$COMMON_ROOT/target/release}}
  PY=${2:-${PYTHON:-$COMMON_ROOT/.venv/bin/python}}
  [ -n "${2:-${PYTHON:-}}" ] || [ -x "$PY" ] || PY=python3
  case $PY in */*) PY=$(cd "$(dirname "$PY")" && pwd)/$(basename "$PY") ;; esac  # scripts may cd
  BIN=$(cd "$want" 2>/dev/null && pwd) || { echo "error: no binary directory $want" >&2; exit 2; }
}

# Re-executes the script there (`unshare -n`, as root, or in a user namespace otherwise) unless
# it already runs where `lo` is the only interface; brings `lo` up.

only_lo() {
  [ "$(ip -o link show | awk -F': ' '{sub(/@.*/, "", $2); print $2}' | sort -u | tr '\n' ' ')" = "lo " ]
}

in_loopback_netns() {
  if only_lo; then
    ip link set lo up 2>/dev/null || true
    return 0
  fi
  [ -z "${PE_NETNS_ENTERED:-}" ] || { echo "error: still see interfaces other than lo after unshare" >&2; exit 2; }
  local ns=(unshare --net)
  [ "$(id -u)" -eq 0 ] || ns=(unshare --map-root-user --net)
  exec env PE_NETNS_ENTERED=1 "${ns[@]}" -- bash -c 'ip link set lo up && exec bash "$0" "$@"' "$@"
}

verdict() {
  "$PY" - "$@" <<'EOF' || echo "verdict did not run"
import json, sys
bad = []
def need(cond, msg):
    cond or bad.append(msg)
try:
    r = json.loads(sys.argv[1])
except ValueError:
    print("no JSON: %r" % sys.argv[1][-300:]); sys.exit()
try:
    exec(sys.argv[2])
except Exception as e:  # noqa: BLE001  the check itself failed: never a pass
    bad.append("the check could not run: %s: %s" % (type(e).__name__, e))
print("; ".join(bad))
EOF
}
