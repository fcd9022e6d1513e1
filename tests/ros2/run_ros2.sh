#!/usr/bin/env bash
# pe_hybrid as a ROS 2 package, checked with ROS 2 Jazzy's own tools (PyPI wheels in
# .venv-jazzy: tests/ros2/setup_jazzy.sh):
#   colcon_build        `colcon build` of a workspace whose src/ holds this checkout builds
#                       pe_hybrid_msgs (real rosidl) and pe_hybrid (ament_cmake driving cargo)
#   index ... interfaces  check_install.py on the install, through ament_index_python
#   broken_install_*    the same check fails, naming what is missing, on copies of the install
#                       without an executable, without the launch file, without a params file
#   type_hashes         every RIHS01 hash rosidl wrote (share/pe_hybrid_msgs/msg/*.json) equals
#                       the one the suite records (pe_bag typehash)
#   launch_resolves     the installed pe_launch finds `pe_hybrid pe_arm.launch.yaml` through
#                       AMENT_PREFIX_PATH, and every executable and params file it would use is
#                       in the install
#   graph ... params_*  rclpy (rmw_fastrtps_cpp) with the generated types against the suite
#                       started from the install (rclpy_peer.py)
#   reject_bad_goals ... stop_swing_up  rclpy's ActionClient on ~/execute_task and ~/stop:
#                       rejections, feedback, cancel, stop (rclpy_action_peer.py)
#   refused_by_field ... within_range  a careless client: absurd and unreachable goals
#                       refused by field, a swing-up held short of the upright, a goal cut off
#                       by the bridge's deactivation, a goal waiting for a freely swinging arm
#                       to come to rest (rclpy_careless_client.py)
#   bag_*               the recorder's bag of all that, read with rosbags: /robot_description,
#                       /tf, and the arm brought to rest by each controlled end (bag_check.py)
#
#   tests/ros2/run_ros2.sh [CARGO_TARGET_DIR]
# CARGO_TARGET_DIR (default: the checkout's target/) is where colcon's cargo build goes; one
# that already holds the release build makes it a no-op. Runs in a private network namespace
# with only lo. Exit code 0 only if every check passes; the logs stay in /tmp/pe_ros2.* when
# one fails.
set -uo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
source "$ROOT/tests/interop/common.sh"
VENV=$ROOT/.venv-jazzy
[ -x "$VENV/bin/colcon" ] && [ -f "$VENV/setup.bash" ] || { echo "error: $VENV has no colcon: run tests/ros2/setup_jazzy.sh first" >&2; exit 2; }
in_loopback_netns "$0" "$@"
CARGO_TARGET=${1:-$ROOT/target}

WORK=$(mktemp -d /tmp/pe_ros2.XXXXXX)
passed=0 failed=0
report() {  # report NAME REASON DETAIL...
  local name=$1 reason=$2; shift 2
  if [ -z "$reason" ]; then echo "ok $name"; passed=$((passed + 1))
  else echo "FAIL $name: $reason"; failed=$((failed + 1)); fi
  local d; for d in "$@"; do echo "    $d"; done
}
count() {  # adds the ok/FAIL lines of a checker's output ($1) to the totals, and prints it
  echo "$1"
  passed=$((passed + $(grep -c '^ok ' <<<"$1")))
  failed=$((failed + $(grep -c '^FAIL ' <<<"$1")))
}
finish() {
  echo "ros2: $passed passed, $failed failed"
  if ((failed)); then echo "logs: $WORK"; else rm -rf "$WORK"; fi
  exit $((failed > 0))
}

# --- the workspace, as a ROS 2 user has it: this checkout in src/ ---------------------------------
# The environment /opt/ros/jazzy/setup.bash would give, with the wheels' prefix instead.
unset AMENT_PREFIX_PATH CMAKE_PREFIX_PATH
set +u; source "$VENV/setup.bash"; set -u
export ROS_DOMAIN_ID=29 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
mkdir -p "$WORK/ws/src"
ln -s "$ROOT" "$WORK/ws/src/pe_hybrid"
cd "$WORK/ws"
listed=$(colcon list 2>&1)
start=$(date +%s)
if colcon build --event-handlers console_cohesion+ \
    --cmake-args -DBUILD_TESTING=OFF "-DPython3_EXECUTABLE=$VENV/bin/python" \
    "-DPE_HYBRID_CARGO_TARGET_DIR=$CARGO_TARGET" > "$WORK/colcon_build.log" 2>&1; then
  why=""
else
  why="colcon build failed: $(grep -E 'error|Error|Failed' "$WORK/colcon_build.log" | head -3 | tr '\n' ' ')"
fi
[ "$(awk '{print $1}' <<<"$listed" | sort | tr '\n' ' ')" = "pe_hybrid pe_hybrid_msgs " ] \
  || why="${why:+$why; }colcon finds other packages than pe_hybrid and pe_hybrid_msgs: $listed"
report colcon_build "$why" "$(tr '\n' ';' <<<"$listed")" "built in $(($(date +%s) - start)) s (log $WORK/colcon_build.log)"
[ -z "$why" ] || finish

# --- the install, through ament_index_python -------------------------------------------------------
set +u; source install/setup.bash; set -u
exes=$(cd "$ROOT" && cargo metadata --no-deps --offline --format-version 1 | python3 -c '
import json, sys
m = json.load(sys.stdin)
print(" ".join(sorted(t["name"] for p in m["packages"] if p["name"] == "pe_hybrid_nodes"
                      for t in p["targets"] if "bin" in t["kind"])))')
[ -n "$exes" ] || { report executables_listed "cargo metadata listed no executable of pe_hybrid_nodes"; finish; }
ifaces=$(cd "$ROOT/msgs" && ls msg/*.msg srv/*.srv action/*.action | tr '\n' ' ')
check() { python3 "$HERE/check_install.py" --executables "$exes" --interfaces "$ifaces" 2>&1; }
count "$(check)"

# A broken install must fail: copies of it with one piece removed.
broken() {  # broken NAME PATH_IN_PE_HYBRID_PREFIX EXPECTED_FAIL_LINE_PATTERN
  local copy=$WORK/$1 out
  rm -rf "$copy"; cp -a install "$copy"
  rm -f "$copy/pe_hybrid/$2"
  out=$(AMENT_PREFIX_PATH="$copy/pe_hybrid:$copy/pe_hybrid_msgs:$VENV" check)
  if [ $? -ne 0 ] && grep -qE "$3" <<<"$out"; then
    report "$1" "" "without $2: $(grep '^FAIL' <<<"$out" | head -2 | tr '\n' ' ')"
  else
    report "$1" "the check did not fail on an install without $2 (expected a line matching '$3')" "$out"
  fi
  rm -rf "$copy"
}
broken broken_install_executable lib/pe_hybrid/planner '^FAIL executables: planner: not installed'
broken broken_install_launch_file share/pe_hybrid/launch/pe_arm.launch.yaml '^FAIL launch_file: no pe_arm.launch.yaml'
broken broken_install_params share/pe_hybrid/params/plant_emulator.yaml '^FAIL launch_file: .*params/plant_emulator.yaml, not installed'

# --- type hashes: the real rosidl's against ours ------------------------------------------------
LIB=$WORK/ws/install/pe_hybrid/lib/pe_hybrid
MSHARE=$WORK/ws/install/pe_hybrid_msgs/share/pe_hybrid_msgs
ours=$("$LIB/pe_bag" typehash 2>&1)
out=$(python3 - "$MSHARE" "$ours" <<'EOF'
import glob, json, os, sys
share, ours = sys.argv[1], dict(l.split() for l in sys.argv[2].splitlines() if l.startswith(("pe_", "std_", "builtin_", "sensor_")))
bad, n, files = [], 0, sorted(glob.glob(os.path.join(share, "msg", "*.json")))
for f in files:
    for th in json.load(open(f))["type_hashes"]:
        name, h = th["type_name"], th["hash_string"]
        if name not in ours:
            if name.startswith("pe_hybrid_msgs/"):
                bad.append(f"{name}: no hash of ours")
            continue
        n += 1
        if ours[name] != h:
            bad.append(f"{name}: rosidl {h}, ours {ours[name]}")
mine = sorted(k for k in ours if k.startswith("pe_hybrid_msgs/msg/"))
gen = sorted("pe_hybrid_msgs/msg/" + os.path.basename(f)[:-5] for f in files)
if mine != gen:
    bad.append(f"our types {mine} are not rosidl's {gen}")
print(json.dumps({"compared": n, "files": len(files), "bad": bad}))
EOF
)
why=$(python3 -c 'import json,sys; r=json.loads(sys.argv[1]); print("; ".join(r["bad"]) if r["bad"] or r["compared"] == 0 else "")' "$out" 2>&1)
report type_hashes "$why" "$out"

# --- the suite from the install, as `ros2 launch pe_hybrid pe_arm.launch.yaml` --------------------
plan=$("$LIB/pe_launch" --print pe_hybrid pe_arm.launch.yaml 2>&1)
prefix=$WORK/ws/install/pe_hybrid
why=""
[ "$(head -1 <<<"$plan")" = "# $prefix/share/pe_hybrid/launch/pe_arm.launch.yaml" ] \
  || why="resolved to $(head -1 <<<"$plan")"
for f in $(grep -v '^#' <<<"$plan" | tr ' ' '\n' | grep '^/'); do
  case $f in "$prefix"/*) [ -e "$f" ] || why="${why:+$why; }$f does not exist" ;;
    *) why="${why:+$why; }$f is outside the install" ;; esac
done
nodes=$(grep -vc '^#' <<<"$plan")
[ "$nodes" -ge 4 ] || why="${why:+$why; }$nodes nodes"
report launch_resolves "$why" "$(head -1 <<<"$plan")" "$nodes nodes, every executable and params file in $prefix"

# In real time: the lockstep overrides replaced by the main file again (execute_lead 0.2 s).
"$LIB/pe_launch" pe_hybrid pe_arm.launch.yaml record:=true "bag:=$WORK/bag" \
  "lockstep_params:=$prefix/share/pe_hybrid/params/pe_arm.yaml" > "$WORK/suite.log" 2>&1 &
SUITE=$!
stop_suite() { kill -INT $SUITE 2>/dev/null; for _ in $(seq 150); do kill -0 $SUITE 2>/dev/null || break; sleep 0.1; done; kill -KILL $SUITE 2>/dev/null; wait $SUITE 2>/dev/null; }
trap stop_suite EXIT
sleep 2
out=$(timeout 300 python3 "$HERE/rclpy_peer.py" --timeout 20 2>&1)
rc=$?
count "$out"
if ! grep -q '^ok\|^FAIL' <<<"$out" || { [ $rc -ne 0 ] && ! grep -q '^FAIL' <<<"$out"; }; then
  report rclpy_peer "the peer ended with status $rc without its checks" "$(tail -5 <<<"$out")"
fi
out=$(timeout 300 python3 "$HERE/rclpy_action_peer.py" --timeout 20 2>&1)
rc=$?
count "$out"
if ! grep -q '^ok\|^FAIL' <<<"$out" || { [ $rc -ne 0 ] && ! grep -q '^FAIL' <<<"$out"; }; then
  report rclpy_action_peer "the action peer ended with status $rc without its checks" "$(tail -5 <<<"$out")"
fi
out=$(timeout 400 python3 "$HERE/rclpy_careless_client.py" --timeout 20 2>&1)
rc=$?
count "$out"
if ! grep -q '^ok\|^FAIL' <<<"$out" || { [ $rc -ne 0 ] && ! grep -q '^FAIL' <<<"$out"; }; then
  report rclpy_careless_client "the careless client ended with status $rc without its checks" "$(tail -5 <<<"$out")"
fi
kill -0 $SUITE 2>/dev/null || report suite_alive "pe_launch ended during the checks" "$(tail -5 "$WORK/suite.log")"
stop_suite; trap - EXIT
# The recorder's bag, read with rosbags: the description, /tf, and the controlled ends.
out=$("$ROOT/.venv/bin/python" "$HERE/bag_check.py" "$WORK/bag" 2>&1)
rc=$?
count "$out"
if ! grep -q '^ok\|^FAIL' <<<"$out"; then
  report bag_check "bag_check.py ended with status $rc without its checks" "$(tail -5 <<<"$out")"
fi
finish
