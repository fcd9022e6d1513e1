#!/usr/bin/env bash
# The suite split over two hosts, as a lab deploys it: the planner and the recorder on the
# workstation (192.0.2.1), the controllers and the plant bridge on the robot's computer
# (192.0.2.2), joined by a veth pair at MTU 1500 (tests/common/two_hosts.sh). The Cyclone DDS
# peer (tests/interop/xhost_peer.py) works from either side. For MINUTES (default 10; CI runs
# 8) the simulated arm streams at 250 Hz in real time, while this script checks:
#   swing_across_link   a 2 Hz swing planned on the workstation, executed on the robot
#   params_<node>       every node's parameters listed, got, typed, described and set (or the
#                       set refused, naming the key) from the other host, with no resend:
#                       the robot's nodes under the rmw_cyclonedds mapping
#                       (RMW_IMPLEMENTATION=rmw_cyclonedds_cpp), the workstation's under the
#                       Enhanced one (rmw_fastrtps_cpp), so both mappings cross the link
#   new_clients         50 new clients in a row, each answered on its first request
#   late_subscriber     a subscriber joining after 62 s of streaming (15,500 samples): no
#                       publication refused in the whole run, no step missing for it, and (in
#                       runs over 6 minutes; reported otherwise) around the join, no bridge
#                       period of 16 ms or more that a DDS-free loop beside it did not see too
#                       (the stall blocks 20 ms); the periods over 8 ms against the rest of
#                       the run are printed
#   memory              each node's RSS every 10 s; in a loop, a new parameter client, 15 s,
#                       a plan from a new client, 15 s (one of each every 40 s or so); no
#                       node grows by more than 2 MB after the first 5 minutes (judged only
#                       when the run is over 6 minutes)
#   nothing_lost        the bag (recorded on the workstation) holds every message published
#
#   tests/cross_host.sh [MINUTES] [BIN_DIR] [PYTHON]
# Needs real root (ip netns; a user namespace's root is not enough). Runs in a private network
# namespace of its own; the two host namespaces are removed at exit, and every peer call is
# bounded by `timeout`. Logs, figures and the bag stay in /tmp/pe_xhost.* (removed when
# every check passed).
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
MIN=${1:-10}
source "$ROOT/tests/interop/common.sh"
source "$ROOT/tests/common/two_hosts.sh"
source "$ROOT/tests/common/rss.sh"
bins_and_python "${2:-}" "${3:-}"
[ "$(id -u)" -eq 0 ] || { echo "error: tests/cross_host.sh needs root (ip netns)" >&2; exit 2; }
# Stale test hosts of an earlier run that was killed: their nodes would still stream.
for old in $(ip netns list 2>/dev/null | awk '/^pex[0-9]+_(ws|robot)/ { print $1 }'); do
  pids=$(ip netns pids "$old" 2>/dev/null); [ -z "$pids" ] || kill -KILL $pids 2>/dev/null
  ip netns del "$old" 2>/dev/null
done
in_loopback_netns "$0" "$MIN" "$BIN" "$PY"
for n in planner plant_bridge pam_converter motor_stabilizer recorder pe_request; do
  [ -x "$BIN/$n" ] || { echo "error: $BIN/$n is missing" >&2; exit 2; }
done

W=$(mktemp -d /tmp/pe_xhost.XXXXXX)
H=pex$$
WS=${H}_ws ROBOT=${H}_robot
declare -A PID
cleanup() {
  for p in "${PID[@]}"; do kill -KILL "$p" 2>/dev/null; done
  jobs -p | xargs -r kill -KILL 2>/dev/null
  two_hosts_down "$H"
}
trap cleanup EXIT
two_hosts_up "$H" || exit 2

# Each host's DDS settings, as docs/two-hosts.md gives them.
unset ROS_LOCALHOST_ONLY ROS_AUTOMATIC_DISCOVERY_RANGE
export ROS_DOMAIN_ID=47 ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
# The nodes' logs (kept when a check fails) say when a server sent a reply before it saw the
# client's reply reader (ros2-client 0001), besides the DDS stack's errors.
export PE_HYBRID_DDS_LOG=${PE_HYBRID_DDS_LOG:-error,ros2_client::service=info}
# (Commands, not functions: `ip netns exec` and `env` exec the node, so $! is the node's pid,
# the one to measure and to stop with SIGINT.)
ON_WS=(ip netns exec "$WS" env PE_HYBRID_DDS_INTERFACES=$WS_ADDR RMW_IMPLEMENTATION=rmw_fastrtps_cpp)
ON_ROBOT=(ip netns exec "$ROBOT" env PE_HYBRID_DDS_INTERFACES=$ROBOT_ADDR RMW_IMPLEMENTATION=rmw_cyclonedds_cpp)
peer_ws() { timeout 300 ip netns exec "$WS" env PE_PEER_ADDRESS=$WS_ADDR PE_PEER_PEERS=$ROBOT_ADDR "$PY" "$ROOT/tests/interop/xhost_peer.py" "$@" 2>>"$W/peer.err"; }
peer_robot() { timeout 300 ip netns exec "$ROBOT" env PE_PEER_ADDRESS=$ROBOT_ADDR PE_PEER_PEERS=$WS_ADDR "$PY" "$ROOT/tests/interop/xhost_peer.py" "$@" 2>>"$W/peer.err"; }

P="$ROOT/params/pe_arm.yaml"
"${ON_WS[@]}" "$BIN/recorder" --ros-args -p "output:=$W/bag" -p progress_period:=60.0 > "$W/recorder.log" 2>&1 & PID[recorder]=$!
sleep 3
for n in pam_converter motor_stabilizer; do
  "${ON_ROBOT[@]}" "$BIN/$n" --ros-args --params-file "$P" > "$W/$n.log" 2>&1 & PID[$n]=$!
done
"${ON_WS[@]}" "$BIN/planner" --ros-args --params-file "$P" > "$W/planner.log" 2>&1 & PID[planner]=$!
sleep 2
# Four subscribers on each state topic before the first step: both controllers, the
# planner and the recorder, two of them across the link.
"${ON_ROBOT[@]}" "$BIN/plant_bridge" --ros-args --params-file "$P" -p "stats_file:=$W/bridge.json" \
  -p wait_for_subscribers:=4 > "$W/plant_bridge.log" 2>&1 & PID[plant_bridge]=$!
bridge_started=$SECONDS
end=$((SECONDS + MIN * 60))

# --- memory: every node's RSS every 10 s ---------------------------------------------------
rss_sampler "$bridge_started" > "$W/rss.txt" &
sampler=$!

passed=0 failed=0
dead_nodes() { local n d=""; for n in "${!PID[@]}"; do kill -0 "${PID[$n]}" 2>/dev/null || d="${d:+$d; }node $n exited"; done; printf '%s' "$d"; }
report() { # NAME REASON DETAIL...: while the nodes run, a dead node fails the check too
  local name=$1 reason=$2; shift 2
  if ((${#PID[@]})); then local dead; dead=$(dead_nodes); reason=${reason:+$reason${dead:+; }}$dead; fi
  if [ -z "$reason" ]; then echo "ok $name"; passed=$((passed + 1))
  else echo "FAIL $name: $reason"; failed=$((failed + 1)); fi
  local d; for d in "$@"; do echo "    $d"; done
}

# --- a 2 Hz swing across the link ------------------------------------------------------------
sleep 5
swing=$("${ON_WS[@]}" "$BIN/pe_request" swing --freq 2 --json --timeout 60 2>>"$W/requests.err")
report swing_across_link "$(verdict "$swing" '
need(r.get("success") is True and r.get("executed") is True, "not executed: %s" % r.get("message"))
need(r.get("samples") == 2500, "%s of 2500 samples" % r.get("samples"))
need((r.get("rms_error") or 9) < 0.06, "RMS tracking error %s rad (0.044 on one host)" % r.get("rms_error"))')" "$swing"
requests=1

# A plan from a new client every 30 s, a new parameter client every 30 s, until the end.
(
  n=0
  while ((SECONDS < end - 60)); do
    sleep 15
    peer_ws clients --count 1 --node /pe_arm/motor_stabilizer --service list_parameters --mapping cyclone >> "$W/param_clients.jsonl"
    sleep 15
    timeout 80 "${ON_WS[@]}" "$BIN/pe_request" swing --freq 2 --no-settle --json --timeout 60 >> "$W/requests.jsonl" 2>>"$W/requests.err" && n=$((n + 1))
    echo "$n" > "$W/requests.count"
  done
) &
background=$!

# --- parameters from the other host ----------------------------------------------------------
PARAMS_OK='
need(r.get("error") is None, "error: %s" % r.get("error"))
n = r.get("n_names") or 0
need(n > 0, "no names listed")
need(r.get("got") == n and r.get("types") == n and r.get("described") == n,
     "listed %s, got %s, typed %s, described %s" % (n, r.get("got"), r.get("types"), r.get("described")))
need(r.get("resends") == 0, "%s requests resent (a first request lost)" % r.get("resends"))
want_ok = sys.argv[3] == "settable"
for s in r.get("set") or [{"name": "?", "successful": None}]:
    if want_ok:
        need(s.get("successful") is True and str(s.get("read_back")) == str(s.get("value")),
             "set %s=%s: %s (read back %s)" % (s.get("name"), s.get("value"), s.get("reason"), s.get("read_back")))
    else:
        need(s.get("successful") is False and s.get("name") in (s.get("reason") or ""),
             "set %s: successful=%s, reason %r does not name the key" % (s.get("name"), s.get("successful"), s.get("reason")))'
check_params() { # SIDE NODE MAPPING settable|refused KEY=VALUE
  local out
  out=$("peer_$1" params --node "/pe_arm/$2" --mapping "$3" --set "$5")
  report "params_$2" "$(verdict "$out" "$PARAMS_OK" "$4")" "$(printf '%s' "$out" | cut -c1-400)"
}
check_params ws plant_bridge cyclone settable lockstep_timeout=0.5
check_params ws pam_converter cyclone settable pi.kp=0.0012
check_params ws motor_stabilizer cyclone settable stale_periods=4
check_params robot planner enhanced refused max_duration=25.0
check_params robot recorder enhanced refused progress_period=30.0

# --- 50 new clients in a row -----------------------------------------------------------------
out=$(peer_ws clients --count 50 --node /pe_arm/plant_bridge --service list_parameters --mapping cyclone --timeout 5)
report new_clients "$(verdict "$out" '
need(r.get("answered_first") == 50, "%s of 50 first requests answered (unanswered: %s, never matched: %s)"
     % (r.get("answered_first"), r.get("unanswered"), r.get("never_matched")))')" "$out"

# --- a late subscriber, after 60 s of streaming ----------------------------------------------
while ((SECONDS - bridge_started < 62)); do sleep 1; done
on_host "$ROBOT" "$PY" "$ROOT/tests/interop/xhost_peer.py" host-ticker --seconds 14 --gap-over 1.5 > "$W/ticker.json" 2>>"$W/peer.err" &
ticker=$!
sleep 1
# Depth 1000: a reader that keeps only 10 (rclpy's default) drops its own oldest samples
# whenever this Python loop falls 40 ms behind; that is not the link losing them.
late=$(peer_ws late-subscriber --topic /pe_arm/joint_states --seconds 10 --depth 1000)
wait $ticker
echo "$late" > "$W/late.json"

# --- the rest of the run, then stop: publishers first, the recorder last ----------------------
while ((SECONDS < end)); do sleep 2; done
wait $background 2>/dev/null  # it ends by itself before the end (its calls are bounded)
kill $sampler 2>/dev/null; wait $sampler 2>/dev/null
stop() { # SIGINT, as Ctrl-C would; SIGKILL (said in the log) if it is still there after 10 s
  local p=${PID[$1]} _
  kill -INT "$p" 2>/dev/null
  for _ in $(seq 100); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
  kill -0 "$p" 2>/dev/null && { echo "(node $1 ignored SIGINT for 10 s: killed)"; kill -KILL "$p"; }
  wait "$p" 2>/dev/null; unset "PID[$1]"
}
stop plant_bridge; sleep 1
stop pam_converter; stop motor_stabilizer; stop planner; sleep 2
stop recorder

# The period criterion is judged in runs over 6 minutes (by hand): on this 2-core VM the plain
# loop beside the bridge does not always see the hiccups that stretch a bridge period.
export PE_XHOST_JUDGE_PERIODS=$((MIN > 6 ? 1 : 0))
report late_subscriber "$(verdict "$late" '
bridge = json.load(open(sys.argv[3] + "/bridge.json"))
ticker = json.load(open(sys.argv[3] + "/ticker.json"))
need(r.get("samples", 0) >= 2400, "the late subscriber got %s samples in 10 s (2500 due)" % r.get("samples"))
need(r.get("stamps_missing") == 0, "the late subscriber missed %s steps" % r.get("stamps_missing"))
need(bridge["publish_failures"] == 0, "%s publications refused by the DDS writer" % bridge["publish_failures"])
t0 = r.get("join_wall_time") or 0
kept = bridge.get("slow_periods_unix_us", [])
need(bridge["periods_over_twice_nominal"] == len(kept) or (kept and kept[0][0] <= t0 - 1),
     "the bridge kept too few slow periods to judge the join (%s, %s kept)" % (bridge["periods_over_twice_nominal"], len(kept)))
# A slow period ends at t (its step start) and lasted us; a ticker gap starts at g and lasted
# ms. A slow period is explained when the DDS-free loop beside the bridge stalled meanwhile
# (its intervals over 6 ms are recorded: a host hiccup that stretches a plain loop by 2 ms is
# what turns a 4 ms period into 8.6; a writer stall blocks 20 ms and refuses the sample).
gaps = [(g, g + ms / 1e3) for g, ms in ticker.get("gaps", [])]
def unexplained_in(lo, hi):
    slow = [(t - us / 1e6, t) for t, us in kept if lo <= t <= hi]
    return [(round(b - t0, 3), round((b - a) * 1e3, 1)) for a, b in slow
            if not any(a < g1 + 0.002 and g0 < b + 0.002 for g0, g1 in gaps)]
unexplained = unexplained_in(t0 - 1, t0 + 11)
# The bridge has slow periods the plain loop does not see at any time (the bridge alone
# descheduled on 2 cores, beside 5 nodes and the peers). What the join must not do is add
# to them: the writer stall it guards against (rustdds 0002) blocks for 20 ms and refuses
# the sample. So: no unexplained period of 16 ms (4 periods) or more around the join. How
# many periods over 8 ms there are against the rate of the rest of the run (the Poisson
# 99.9 % quantile over the 12 s window) is printed: one more reader adds load on 2 cores.
import math, os
if kept:
    first, last = kept[0][0], kept[-1][0]
    span = max(last - first - 12.0, 1.0)
    rest = [u for u in unexplained_in(first, last) if not (-1 <= u[0] <= 11)]
    expected = len(rest) / span * 12.0
else:
    expected = 0.0
limit, cdf, k = 0, 0.0, 0
while True:
    cdf += math.exp(-expected) * expected ** k / math.factorial(k)
    if cdf >= 0.999:
        limit = k
        break
    k += 1
long_ones = [u for u in unexplained if u[1] >= 16.0]
if os.environ.get("PE_XHOST_JUDGE_PERIODS") == "1":
    need(not long_ones, "bridge periods of 16 ms or more after the join (s after join, ms) that a plain loop beside it did not see: %s" % long_ones)
    # More of the shorter ones is the load of one more reader on 2 cores, not a stall:
    # reported (docs/known-limits.md), not judged.
    if len(unexplained) > limit:
        print("(more bridge periods over 8 ms around the join than the rest of the run: %d, %.1f expected, at most %d by chance; none of 16 ms or more)" % (len(unexplained), expected, limit), file=sys.stderr)
elif unexplained:
    print("(not judged in runs of 6 minutes or less: bridge periods over 8 ms after the join that the plain loop did not see: %s; %.1f expected)" % (unexplained, expected), file=sys.stderr)
print("unexplained slow periods around the join: %s; expected from the rest of the run %.2f (at most %d)" % (unexplained, expected, limit), file=sys.stderr)' "$W")" \
  "$late" "bridge: $(python3 -c 'import json,sys; b=json.load(open(sys.argv[1])); print({k: b[k] for k in ("publish_failures","periods_over_twice_nominal","period_us_max","joint_states_published")})' "$W/bridge.json" 2>&1)" \
  "host ticker: $(cut -c1-300 "$W/ticker.json")"

mem=$("$PY" - "$W/rss.txt" "$MIN" <<'EOF'
import json, sys
rows = [l.split() for l in open(sys.argv[1]) if len(l.split()) == 3]
by = {}
for t, n, kb in rows:
    by.setdefault(n, []).append((int(t), int(kb)))
out = {}
for n, s in sorted(by.items()):
    after5 = [kb for t, kb in s if t >= 300]
    out[n] = {"first_kB": s[0][1], "at_5min_kB": after5[0] if after5 else None, "last_kB": s[-1][1],
              "max_kB": max(kb for _, kb in s), "growth_after_5min_kB": (s[-1][1] - after5[0]) if after5 else None}
print(json.dumps(out))
EOF
)
echo "$mem" > "$W/memory.json"
if ((MIN > 6)); then
  report memory "$(verdict "$mem" '
need(len(r) == 5, "RSS of %d nodes recorded, 5 running" % len(r))
for n, m in r.items():
    g = m["growth_after_5min_kB"]
    need(g is not None and g <= 2048, "%s grew %s kB after the first 5 minutes (%s -> %s kB)" % (n, g, m["at_5min_kB"], m["last_kB"]))')" "$mem"
else
  echo "memory (not judged: the run is not over 6 minutes): $mem"
fi

requests=$((requests + $(cat "$W/requests.count" 2>/dev/null || echo 0)))
counts=$("$PY" "$ROOT/tests/interop/bag_peer.py" soak "$W/bag")
if lost=$("$PY" "$ROOT/tests/interop/bag_verdict.py" "$W" "$counts" "$requests"); then
  report nothing_lost "" "$lost"
else
  why=$(echo "$lost" | tail -1)
  report nothing_lost "${why:-bag_verdict.py failed without a word}" "$lost"
fi

echo "cross-host: $passed passed, $failed failed"
if ((failed == 0)); then rm -rf "$W"; else echo "(logs, figures and bag: $W)"; fi
exit $((failed > 0))
