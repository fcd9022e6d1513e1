#!/usr/bin/env bash
# rosbag2 interoperability of the recorder and pe_bag with the pure-Python `rosbags` library
# (bag_peer.py), over DDS on loopback:
#   record_<kind>     one replay of a rosbags-written MCAP bag, recorded at once into every kind
#                     of bag we write (mcap; mcap+zstd split by size; sqlite3; sqlite3 split by
#                     duration; and mcap from a --fast replay): rosbags opens each with no
#                     types registered and decodes exactly the values that were published,
#                     every message of them
#   replay_remapped   a rosbags-written sqlite3 bag replayed with topic remapping into a
#                     recorder in another namespace: same values, on the new names
#   corrupt_bags      truncated MCAP and sqlite3 files: pe_bag fails with exit 2 naming the file
#   unwritable_output the recorder refuses an output it cannot create, naming it
#   full_disk         with the simulated arm running, a recorder on a full (16 KiB tmpfs) disk
#                     stops with "No space left on device"; the other nodes keep running and
#                     joint states keep flowing
#
#   tests/interop/run_bag_interop.sh [BIN_DIR] [PYTHON]
# As run_interop.sh: everything inside a private network namespace with only lo.
set -uo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
source "$HERE/common.sh"
bins_and_python "${1:-}" "${2:-}"
in_loopback_netns "$0" "$BIN" "$PY"
for n in recorder pe_bag plant_bridge pam_converter motor_stabilizer; do
  [ -x "$BIN/$n" ] || { echo "error: $BIN/$n is missing" >&2; exit 2; }
done
"$PY" -c 'import rosbags' 2>/dev/null || { echo "error: $PY cannot import rosbags" >&2; exit 2; }

export ROS_DOMAIN_ID=18 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_LOCALHOST_ONLY=1
W=$(mktemp -d /tmp/pe_bag_interop.XXXXXX)
declare -A PID
stop_all() { for p in "${PID[@]}"; do kill -INT "$p" 2>/dev/null; done; sleep 1; for p in "${PID[@]}"; do kill -KILL "$p" 2>/dev/null; done; wait 2>/dev/null; }
trap stop_all EXIT
passed=0 failed=0
report() {  # report NAME REASONS DETAIL...
  local name=$1 reason=$2; shift 2
  if [ -z "$reason" ]; then echo "ok $name"; passed=$((passed + 1)); else echo "FAIL $name: $reason"; failed=$((failed + 1)); fi
  for d in "$@"; do [ -z "$d" ] || echo "    $d"; done
}
peer() { "$PY" "$HERE/bag_peer.py" "$@"; }
recorder() {  # recorder KEY ARGS...: starts a recorder node named rec_KEY
  local key=$1; shift
  "$BIN/recorder" --ros-args -r "__node:=rec_$key" "$@" > "$W/rec_$key.log" 2>&1 &
  PID[rec_$key]=$!
}
stop() {  # stop KEY: SIGINT to recorder rec_KEY, wait for it; its exit code in $RC
  local p=${PID[rec_$1]}; kill -INT "$p" 2>/dev/null
  RC=0; wait "$p" || RC=$?; unset "PID[rec_$1]"
}

peer write "$W/src_mcap" --storage mcap --expect "$W/src.json" > /dev/null || { echo "error: rosbags could not write the source bag" >&2; exit 1; }
peer write "$W/src_sql" --storage sqlite3 --expect "$W/src_sql.json" > /dev/null || exit 1

# --- every kind of bag we write, from one replay ---------------------------------------------
recorder mcap -p "output:=$W/b_mcap"
recorder zstd -p "output:=$W/b_zstd" -p compression:=zstd -p max_bag_size:=30000
recorder sql -p "output:=$W/b_sql" -p storage:=sqlite3
recorder sqlsplit -p "output:=$W/b_sqlsplit" -p storage:=sqlite3 -p max_bag_duration:=0.5
sleep 2
play=$("$BIN/pe_bag" play "$W/src_mcap" --delay 2 --json 2>"$W/play1.err")
sleep 1
check_kind() {  # check_kind KEY: stops recorder KEY and checks its bag against src.json
  local k=$1 opts out why
  stop "$k"; local rc=$RC
  case $k in mcap | fast) opts=(--storage mcap) ;; zstd) opts=(--storage mcap --min-files 3) ;;
    sql) opts=(--storage sqlite3) ;; sqlsplit) opts=(--storage sqlite3 --min-files 3) ;; esac
  out=$(peer check "$W/b_$k" --expect "$W/src.json" --our-layout "${opts[@]}")
  why=""
  [ "$rc" = 0 ] || why="recorder exited $rc: $(tail -2 "$W/rec_$k.log")"
  echo "$out" | grep -q '"failures": \[\]' || why="${why:+$why; }$(echo "$out" | "$PY" -c 'import json,sys; print("; ".join(json.load(sys.stdin)["failures"])[:600])')"
  report "record_$k" "$why" "$out" "$(grep -h 'closed' "$W/rec_$k.log" | tail -1)"
}
for k in mcap zstd sql sqlsplit; do check_kind "$k"; done
echo "    play: $play"
# ... and the same bag as fast as the subscriber acknowledges.
recorder fast -p "output:=$W/b_fast"
sleep 2
fast=$("$BIN/pe_bag" play "$W/src_mcap" --fast --delay 2 --json 2>"$W/play_fast.err")
sleep 1
check_kind fast
echo "    play --fast: $fast"

# --- a rosbags sqlite3 bag, replayed remapped into /replay --------------------------------------
remaps=() renames=()
for t in joint_states pam/state pam/pressure_command motor/torque_command planner/trajectory; do
  remaps+=(--remap "/pe_arm/$t:=/replay/$t"); renames+=(--rename "/pe_arm/$t=/replay/$t")
done
recorder remap -r __ns:=/replay -p "output:=$W/b_remap"
sleep 2
play=$("$BIN/pe_bag" play "$W/src_sql" "${remaps[@]}" --delay 2 --json 2>"$W/play2.err")
sleep 1
stop remap; rc=$RC
out=$(peer check "$W/b_remap" --expect "$W/src_sql.json" "${renames[@]}" --our-layout)
why=""; [ "$rc" = 0 ] || why="recorder exited $rc"
echo "$out" | grep -q '"failures": \[\]' || why="${why:+$why; }$(echo "$out" | "$PY" -c 'import json,sys; print("; ".join(json.load(sys.stdin)["failures"])[:600])')"
report replay_remapped "$why" "$out" "play: $play"

# --- truncated and corrupt bags --------------------------------------------------------------------
why=""
cp -r "$W/b_mcap" "$W/cut_mcap" && f=$(ls "$W"/cut_mcap/*.mcap) && truncate -s $(( $(stat -c %s "$f") / 2 )) "$f"
err=$("$BIN/pe_bag" info "$W/cut_mcap" 2>&1 >/dev/null); rc=$?
{ [ $rc = 2 ] && [[ $err == *cut_mcap/b_mcap_0.mcap* ]] && [[ $err == *truncated* ]]; } || why="truncated mcap: exit $rc: $err"
d1=$err
cp -r "$W/b_sql" "$W/cut_sql" && f=$(ls "$W"/cut_sql/*.db3) && truncate -s $(( $(stat -c %s "$f") / 3 )) "$f"
err=$("$BIN/pe_bag" plot "$W/cut_sql" 2>&1 >/dev/null); rc=$?
{ [ $rc = 2 ] && [[ $err == *cut_sql/b_sql_0.db3* ]] && [[ $err == *"not a readable bag"* ]]; } || why="${why:+$why; }truncated sqlite3: exit $rc: $err"
report corrupt_bags "$why" "$d1" "$err"

# --- an output the recorder cannot create ------------------------------------------------------------
err=$(timeout 20 "$BIN/recorder" --ros-args -p output:=/proc/pe_bag_here 2>&1); rc=$?
why=""; { [ $rc = 2 ] && [[ $err == */proc/pe_bag_here* ]]; } || why="exit $rc: $err"
report unwritable_output "$why" "$err"

# --- a full disk while the simulated arm runs -------------------------------------------------------
for n in plant_bridge pam_converter motor_stabilizer; do
  "$BIN/$n" --ros-args --params-file "$ROOT/params/pe_arm.yaml" > "$W/$n.log" 2>&1 &
  PID[$n]=$!
done
mkdir -p "$W/full"
unshare -m bash -c 'mount -t tmpfs -o size=16k pe_full "$0" && exec "$1" --ros-args -r __node:=rec_full -p output:="$0/bag"' \
  "$W/full" "$BIN/recorder" > "$W/rec_full.log" 2>&1 &
full=$!
rc=""
for _ in $(seq 60); do kill -0 $full 2>/dev/null || { wait $full; rc=$?; break; }; sleep 0.5; done
[ -n "$rc" ] || { kill -INT $full; wait $full; rc="still running after 30 s"; }
why=""
[ "$rc" = 1 ] || why="recorder exit $rc"
grep -q "No space left on device" "$W/rec_full.log" || why="${why:+$why; }no 'No space left on device' in its log"
for n in plant_bridge pam_converter motor_stabilizer; do kill -0 "${PID[$n]}" 2>/dev/null || why="${why:+$why; }$n stopped"; done
recorder after -p "output:=$W/b_after" -p "topics:=[joint_states]"
sleep 3
stop after; rc2=$RC
after=$("$BIN/pe_bag" info "$W/b_after" --json 2>&1)
n=$(echo "$after" | "$PY" -c 'import json,sys; print(json.load(sys.stdin)["topics"][0]["count"])' 2>/dev/null || echo 0)
[ "${n:-0}" -ge 100 ] || why="${why:+$why; }after the full disk, a new recorder got $n joint states in 3 s (exit $rc2)"
report full_disk "$why" "$(grep -h 'error' "$W/rec_full.log" | tail -2)" "then: $n joint states recorded in 3 s"

echo "bag interop: $passed passed, $failed failed"
if ((failed == 0)); then rm -rf "$W"; else echo "(files and logs: $W)"; fi
exit $((failed > 0))
