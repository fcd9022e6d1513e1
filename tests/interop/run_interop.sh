#!/usr/bin/env bash
# Wire interoperability of the pe_hybrid nodes with an independent DDS implementation
# (Eclipse Cyclone DDS, Python binding; see peer.py). Starts the four nodes in real time,
# then checks, from the Cyclone side:
#   joint_states      /pe_arm/joint_states arrives at 250 Hz +-5% over 8 s and decodes
#   plan_swing        the planner answers a swing request over the rmw_cyclonedds service
#                     mapping, and its trajectory (transient local) has the reply's plan_id
#   bad_task_then_ok  an unknown task gets success=false naming `task`; a good request after
#                     it is still answered
#   type_hashes       every suite topic's writer announces USER_DATA typehash=RIHS01_...; equal
#                     to the hash rosbags computes for its type (ros2-client patch 0004)
#   params_cyclone    the bridge's parameters listed, got, described and set under the
#                     rmw_cyclonedds mapping, no request resent (ros2-client patch 0003)
#   first_reply_late_reader  40 new clients whose reply reader appears 10 ms after their
#                     request: each is answered (the server waits until that reader is
#                     matched, ros2-client 0001, and has sent an ACKNACK, ros2-client 0006
#                     with rustdds 0008; without 0006, 7 of 180 were lost)
#   request_seq       a pe_hybrid client's Cyclone request header carries its sequence number
#                     as rmw_cyclonedds reads it: 1, 2, 3 (ros2-client patch 0002)
#
#   tests/interop/run_interop.sh [BIN_DIR] [PYTHON]
# BIN_DIR defaults to $PE_BIN_DIR, then target/release; PYTHON (with cyclonedds==11.0.1) to
# $PYTHON, then .venv/bin/python, then python3. Everything runs in a private network
# namespace with only lo (made here with unshare -n when needed). Exit code 0 only if every
# check passes; the nodes' logs are kept in /tmp/pe_interop.* (named on failure).
set -uo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
source "$HERE/common.sh"
bins_and_python "${1:-}" "${2:-}"
in_loopback_netns "$0" "$BIN" "$PY"

for n in planner plant_bridge pam_converter motor_stabilizer; do
  [ -x "$BIN/$n" ] || { echo "error: $BIN/$n is missing" >&2; exit 2; }
done
"$PY" -c 'import cyclonedds' 2>/dev/null || { echo "error: $PY cannot import cyclonedds" >&2; exit 2; }

# --- the suite, real time ----------------------------------------------------------------------
export ROS_DOMAIN_ID=17 RMW_IMPLEMENTATION=rmw_cyclonedds_cpp ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# The nodes' logs (kept when a check fails) say when a server sent a reply before it saw the
# client's reply reader (ros2-client 0001), besides the DDS stack's errors.
export PE_HYBRID_DDS_LOG=${PE_HYBRID_DDS_LOG:-error,ros2_client::service=info}
LOGS=$(mktemp -d /tmp/pe_interop.XXXXXX)
declare -A PID
for n in plant_bridge pam_converter motor_stabilizer planner; do
  "$BIN/$n" --ros-args --params-file "$ROOT/params/pe_arm.yaml" > "$LOGS/$n.log" 2>&1 &
  PID[$n]=$!
done
stop_nodes() {
  for n in "${!PID[@]}"; do kill -INT "${PID[$n]}" 2>/dev/null; done
  for _ in $(seq 30); do
    alive=0; for n in "${!PID[@]}"; do kill -0 "${PID[$n]}" 2>/dev/null && alive=1; done
    ((alive)) || break; sleep 0.1
  done
  for n in "${!PID[@]}"; do kill -KILL "${PID[$n]}" 2>/dev/null; done
  wait 2>/dev/null
}
trap stop_nodes EXIT
sleep 2

# --- checks ------------------------------------------------------------------------------------
passed=0 failed=0
peer() { (cd "$HERE" && "$PY" peer.py "$@" 2>>"$LOGS/peer.err"); }
join() { local out="" x; for x in "$@"; do [ -z "$x" ] || out="${out:+$out; }$x"; done; printf '%s' "$out"; }
dead_nodes() { local d=() n; for n in "${!PID[@]}"; do kill -0 "${PID[$n]}" 2>/dev/null || d+=("node $n exited"); done; join "${d[@]}"; }
report() {  # report NAME REASON DETAIL...: one line of verdict, then the peer's JSON lines
  local name=$1 reason; reason=$(join "$2" "$(dead_nodes)"); shift 2
  if [ -z "$reason" ]; then echo "ok $name"; passed=$((passed + 1))
  else echo "FAIL $name: $reason"; failed=$((failed + 1)); fi
  for d in "$@"; do echo "    $d"; done
}

# (a) joint states: rate and decoding, over 8 s. A DDS-free 250 Hz loop runs alongside as a
#     yardstick of what this machine's scheduling allows. The rate is judged on an attempt whose
#     yardstick held 250 Hz +-5% (or on any attempt the node passes); an attempt during which
#     the machine itself could not run a plain 250 Hz loop says nothing about the node and is
#     measured again, up to 3 attempts. Three disturbed attempts are a failure, not a pass.
JS_OK='
ref = json.loads(sys.argv[3] or "{}").get("rate_hz")
need(r["samples"] > 0, "no samples")
need(abs(r["rate_hz"] - 250.0) <= 12.5, "rate %s Hz (publisher side %s Hz) not within 250 Hz +-5%%"
     " (a plain 250 Hz loop got %s Hz here meanwhile)" % (r["rate_hz"], r.get("source_rate_hz"), ref))
need(r["names"] == ["knee"], "names %s" % r["names"])
need(r["decode_errors"] == 0, "%s samples did not decode as a knee joint state" % r["decode_errors"])'
js_details=()
for attempt in 1 2 3; do
  peer host-ticker --seconds 9 > "$LOGS/ticker.json" & ticker=$!
  out=$(peer joint-states --seconds 8)
  wait $ticker; ref=$(cat "$LOGS/ticker.json")
  js_reason=$(verdict "$out" "$JS_OK" "$ref")
  js_details+=("attempt $attempt: $out" "  host-ticker: $ref")
  [ -n "$js_reason" ] || break
  clean=$("$PY" -c 'import json,sys; print(int(abs(json.loads(sys.argv[1] or "{}").get("rate_hz", 0) - 250) <= 12.5))' "$ref")
  ((clean)) && break
  js_reason="$js_reason (the machine could not hold 250 Hz in any of $attempt attempts)"
done
report joint_states "$js_reason" "${js_details[@]}"

# (b) swing plan over the Cyclone-mapped service, and its trajectory
SWING_OK='
need(r.get("success") is True, "no success: %s" % (r.get("message") or r.get("error")))
need(r.get("n_steps") == 2500, "n_steps %s != 2500" % r.get("n_steps"))
need(r.get("trajectory_received") is True, "no trajectory with plan_id %s" % r.get("plan_id"))
need(r.get("trajectory_len") == 2500 and r.get("gains_len") == 15000 and r.get("arrays_same_len"),
     "trajectory has %s steps / %s gains (arrays of equal length: %s)"
     % (r.get("trajectory_len"), r.get("gains_len"), r.get("arrays_same_len")))'
out=$(peer plan --task swing --freq 2)
report plan_swing "$(verdict "$out" "$SWING_OK")" "$out"

# (c) an unknown task is refused, naming the field; the planner still serves afterwards
bad=$(peer plan --task jump)
good=$(peer plan --task swing --freq 2)
r1=$(verdict "$bad" '
need(r.get("success") is False, "unknown task: success %s (%s)" % (r.get("success"), r.get("error")))
need("task" in (r.get("message") or ""), "message does not name task: %r" % r.get("message"))')
r2=$(verdict "$good" "$SWING_OK")
report bad_task_then_ok "$(join "$r1" "${r2:+then: $r2}")" "$bad" "$good"

# (d) type hashes in USER_DATA
xpeer() { (cd "$HERE" && "$PY" xhost_peer.py "$@" 2>>"$LOGS/peer.err"); }
out=$(xpeer type-hashes --topics /pe_arm/joint_states=sensor_msgs/msg/JointState,/pe_arm/pam/state=pe_hybrid_msgs/msg/PamState,/pe_arm/planner/trajectory=pe_hybrid_msgs/msg/HybridTrajectory,/pe_arm/pam/pressure_command=pe_hybrid_msgs/msg/PressureCommand,/pe_arm/motor/torque_command=pe_hybrid_msgs/msg/MotorCommand,/diagnostics=diagnostic_msgs/msg/DiagnosticArray,/pe_arm/suite=std_msgs/msg/String)
report type_hashes "$(verdict "$out" '
need(not r.get("missing"), "no writer seen for %s" % r.get("missing"))
for t, d in (r.get("topics") or {}).items():
    need(d["announced"] == d["expected"], "%s (%s): announced %s, expected %s" % (t, d["type"], d["announced"], d["expected"]))')" "$out"

# (e) the bridge's parameters under the Cyclone mapping
out=$(xpeer params --node /pe_arm/plant_bridge --mapping cyclone --set lockstep_timeout=0.5)
report params_cyclone "$(verdict "$out" '
n = r.get("n_names") or 0
need(r.get("error") is None and n > 0, "error: %s" % r.get("error"))
need(r.get("got") == n and r.get("types") == n and r.get("described") == n, "listed %s, got %s, typed %s, described %s" % (n, r.get("got"), r.get("types"), r.get("described")))
need(r.get("resends") == 0, "%s requests resent" % r.get("resends"))
s = (r.get("set") or [{}])[0]
need(s.get("successful") is True and s.get("read_back") == 0.5, "set lockstep_timeout: %s" % s)')" "$(printf '%s' "$out" | cut -c1-300)"

# (f) a new client's reply reader discovered after its request reached the server
out=$(xpeer late-reply-reader --node /pe_arm/plant_bridge --service get_state --count 40 --delay-ms 10)
report first_reply_late_reader "$(verdict "$out" '
need(r.get("answered") == 40, "%s of 40 answered (unanswered: %s)" % (r.get("answered"), r.get("unanswered")))')" "$out"

# (g) the request sequence number, as a Cyclone DDS server reads it
xpeer seq-server --node /xfix --count 3 --timeout 25 > "$LOGS/seq.json" & seq_pid=$!
sleep 1
"$BIN/pe_lifecycle" --node /xfix --timeout 10 wait active > "$LOGS/seq_client.log" 2>&1
wait $seq_pid
out=$(cat "$LOGS/seq.json")
report request_seq "$(verdict "$out" '
s = r.get("seqs") or []
need(len(s) == 3 and s == list(range(s[0], s[0] + 3)) and 1 <= s[0] <= 10, "the server read sequence numbers %s (want 3 in a row from a small one: 1, 2, 3 or so; 2^32 and up means halves swapped)" % s)')" "$out"

echo "interop: $passed passed, $failed failed"
if ((failed == 0)); then rm -rf "$LOGS"; else echo "(node logs: $LOGS)"; fi
exit $((failed > 0))
