"""An independent ROS 2 lifecycle client for a pe_hybrid managed node, built on Eclipse Cyclone
DDS (Python), the way `ros2 lifecycle` / rclcpp's client side talk to a lifecycle node.

  lifecycle_peer.py [--node /pe_arm/plant_bridge] [--mapping cyclone|enhanced]
                    [--expect-start STATE] [--clear-fault] [--steps LIST] [--shutdown]
                    [--watch SECONDS]

Against the node's ~/get_state, ~/get_available_states, ~/get_available_transitions,
~/get_transition_graph, ~/change_state, ~/clear_fault and ~/transition_event it:
  - reads the state it starts in (and, with --expect-start, checks it);
  - reads the available states (all eleven of rcl_lifecycle, ids and labels) and the
    transitions available from the start state, and the size of the transition graph;
  - asks for two transitions the state does not offer (a made-up label, then an id) and
    expects success false and no event;
  - with --clear-fault, calls ~/clear_fault first and reports its answer;
  - walks the public transitions, alternating requests by id and by label (id 0 with the
    label, as `ros2 service call` sends it) and back to the start state:
      unconfigured: configure, activate, deactivate, cleanup
      inactive:     activate, deactivate, cleanup, configure
      active:       deactivate, cleanup, configure, activate
    or the transitions named in --steps (comma-separated labels, or #ID for an id); after
    each it reads the state and collects the transition events (the public transition,
    then transition_success; a refusal: transition_failure back to the start);
  - with --shutdown, ends with `shutdown` (to finalized), then checks that configure is
    refused there;
  - with --watch S, then collects transition events for S more seconds (a node dropping
    itself out of active on a fault: deactivate, transition_success) and reads the state.
The walk stops at the first transition the node refuses (its events and state are still
reported), since the next one would not apply.

--mapping cyclone (default) frames requests and replies as rmw_cyclonedds_cpp does (start the
node with RMW_IMPLEMENTATION=rmw_cyclonedds_cpp); --mapping enhanced as rmw_fastrtps_cpp
does (the node without it): no header in the payload, so this peer, the only client, takes
any reply on the reply topic as the answer to its one outstanding request.

One JSON line goes to stdout: what was seen, and "failures" listing every check that did
not hold. The exit code is 0 when every call was answered and no check failed, 1 otherwise.
Domain: ROS_DOMAIN_ID. Runs only inside a network namespace that has no interface but lo,
and talks to 127.0.0.1 only (unicast discovery, no multicast), as peer.py.
"""
import argparse
import json
import sys
import time

import lo_only  # noqa: E402
lo_only.enter("lifecycle_peer.py")  # before anything imports cyclonedds

from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from cyclone_wire import ServiceClient, participant, ros_qos, waitset  # noqa: E402
from lifecycle_types import Transition, TransitionEvent, service_types  # noqa: E402

# rcl_lifecycle's default state machine: the states in registration order, and per primary
# state its transitions (id, label, start, goal) in order.
STATES = [(0, "unknown"), (1, "unconfigured"), (2, "inactive"), (3, "active"), (4, "finalized"),
          (10, "configuring"), (11, "cleaningup"), (12, "shuttingdown"), (13, "activating"),
          (14, "deactivating"), (15, "errorprocessing")]
LABEL = dict(STATES)
ID = {label: i for i, label in STATES}
AVAILABLE = {
    1: [(1, "configure", 1, 10), (5, "shutdown", 1, 12)],
    2: [(2, "cleanup", 2, 11), (3, "activate", 2, 13), (6, "shutdown", 2, 12)],
    3: [(4, "deactivate", 3, 14), (7, "shutdown", 3, 12)],
    4: [],
}
# transition state -> (success id, goal; failure id, back to)
RESULTS = {10: (10, 2, 11, 1), 11: (20, 1, 21, 2), 12: (50, 4, 51, 4), 13: (30, 3, 31, 2),
           14: (40, 2, 41, 3)}
WALK = {1: ["configure", "activate", "deactivate", "cleanup"],
        2: ["activate", "deactivate", "cleanup", "configure"],
        3: ["deactivate", "cleanup", "configure", "activate"]}
SERVICE_NAMES = ["change_state", "get_state", "get_available_states", "get_available_transitions",
                 "get_transition_graph", "clear_fault"]


def Service(dp, node, name, cyclone):
    """A client of one of the node's lifecycle services."""
    return ServiceClient(dp, node, name, *service_types(name, cyclone), cyclone)


def describe(ds):
    return [(d.transition.id, d.transition.label, d.start_state.id, d.goal_state.id) for d in ds]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--node", default="/pe_arm/plant_bridge", help="the managed node's full name")
    ap.add_argument("--mapping", choices=["cyclone", "enhanced"], default="cyclone")
    ap.add_argument("--expect-start", choices=[label for _, label in STATES],
                    help="the state the node must be in at first")
    ap.add_argument("--clear-fault", action="store_true", help="call ~/clear_fault before the walk")
    ap.add_argument("--steps", help="transitions to take instead of the walk: labels, or #ID")
    ap.add_argument("--shutdown", action="store_true", help="end with shutdown (finalized)")
    ap.add_argument("--watch", type=float, default=0.0, help="collect events this much longer [s]")
    ap.add_argument("--timeout", type=float, default=30.0, help="for discovery, and for each call")
    a = ap.parse_args()
    node, cyclone = a.node.rstrip("/"), a.mapping == "cyclone"
    out = {"node": node, "mapping": a.mapping, "failures": []}
    fail = out["failures"].append

    def finish(code=None):
        out["events"] = [list(e) for e in all_events]
        if code is None:
            code = 1 if out["failures"] else 0
        print(json.dumps(out), flush=True)
        sys.exit(code)

    dp = participant()
    srv = {n: Service(dp, node, n, cyclone) for n in SERVICE_NAMES}
    ev_reader = DataReader(dp, Topic(dp, f"rt{node}/transition_event", TransitionEvent),
                           qos=ros_qos(depth=100))
    ev_ws, ev_cond = waitset(dp, ev_reader)
    all_events = []  # (id, label, start, goal, timestamp) in arrival order

    def take_events(n, within):
        """The events that arrive within `within` s, or until n have (n > 0)."""
        got, t_end = [], time.monotonic() + within
        while True:
            for e in ev_reader.take(N=32, condition=ev_cond):
                if isinstance(e, TransitionEvent):
                    got.append((e.transition.id, e.transition.label, e.start_state.id,
                                e.goal_state.id, e.timestamp))
            if (n > 0 and len(got) >= n) or time.monotonic() >= t_end:
                break
            ev_ws.wait(duration(milliseconds=50))
        all_events.extend(got)
        return got

    t_end = time.monotonic() + a.timeout
    while not (all(s.ready() for s in srv.values()) and ev_reader.get_matched_publications()):
        if time.monotonic() > t_end:
            out["error"] = "not matched within %s s: %s" % (
                a.timeout, [n for n, s in srv.items() if not s.ready()] or ["transition_event"])
            all_events = []
            finish(1)
        time.sleep(0.05)

    def query(name, **fields):
        r, _ = srv[name].call(a.timeout, retry=2.0, **fields)
        if r is None:
            out["error"] = f"no reply from {node}/{name} within {a.timeout} s"
            finish(1)
        return r

    def state():
        s = query("get_state").current_state
        return s.id, s.label

    # --- queries ---------------------------------------------------------------------------
    start = state()
    out["start_state"] = list(start)
    if LABEL.get(start[0]) != start[1]:
        fail(f"state {start} does not carry rcl's label {LABEL.get(start[0])!r}")
    if a.expect_start:
        out["expect_start"] = a.expect_start
        out["start_as_expected"] = start[1] == a.expect_start
        if not out["start_as_expected"]:
            fail(f"start state {start[1]}, expected {a.expect_start}")
    states = [(s.id, s.label) for s in query("get_available_states").available_states]
    out["available_states"] = [list(s) for s in states]
    if states != STATES:
        fail("available states differ from rcl_lifecycle's")
    avail = describe(query("get_available_transitions").available_transitions)
    out["available_transitions"] = [list(t) for t in avail]
    if start[0] in AVAILABLE and avail != AVAILABLE[start[0]]:
        fail(f"available transitions from {start[1]}: {avail}, expected {AVAILABLE[start[0]]}")
    graph = describe(query("get_transition_graph").available_transitions)
    out["transition_graph_len"] = len(graph)
    if len(graph) != 25:
        fail(f"transition graph has {len(graph)} transitions, rcl_lifecycle's 25")
    take_events(0, 0.2)  # anything from before (a start-up transition) is not ours

    # --- refusals (repeatable, so resent on silence: they also make sure change_state's
    #     replies reach us before a real transition is asked for) ----------------------------
    offered = {t[0] for t in AVAILABLE.get(start[0], [])}
    bad_id = next(i for i in (3, 1, 4, 2) if i not in offered)
    out["invalid"] = []
    for tid, label in ((0, "no_such_transition"), (bad_id, "")):
        r = query("change_state", transition=Transition(tid, label))
        out["invalid"].append({"id": tid, "label": label, "success": r.success})
        if r.success:
            fail(f"change_state id {tid} label {label!r} from {start[1]} succeeded")
    if take_events(0, 0.5):
        fail("a refused change_state published transition events")
    if state() != start:
        fail("a refused change_state changed the state")

    if a.clear_fault:
        r = query("clear_fault")
        out["clear_fault"] = {"success": r.success, "message": r.message}

    # --- transitions -----------------------------------------------------------------------
    if a.steps:
        plan = [s.strip() for s in a.steps.split(",") if s.strip()]
    else:
        plan = list(WALK.get(start[0], []))
    by_label = set()
    if a.shutdown:
        plan.append("shutdown")
        by_label.add(len(plan) - 1)  # `shutdown` names a different id in each state
    out["steps"] = []
    current = start
    for k, step in enumerate(plan):
        ours = [t for t in AVAILABLE.get(current[0], [])
                if (step.startswith("#") and t[0] == int(step[1:])) or t[1] == step]
        if step.startswith("#"):
            tid, label = int(step[1:]), ""
        elif ours and not a.steps and k % 2 == 0 and k not in by_label:
            tid, label = ours[0][0], ""
        else:
            tid, label = 0, step
        rec = {"transition": step, "id": tid, "label": label}
        out["steps"].append(rec)
        r, _ = srv["change_state"].call(a.timeout, transition=Transition(tid, label))  # sent once
        now = state()
        rec["state_after"] = list(now)
        # ros2-client can lose a reply (docs/known-limits.md); the state tells what happened
        rec["success"] = None if r is None else r.success
        if r is None:
            rec["reply_lost"] = True
        if not ours:
            rec["events"] = [list(e[:4]) for e in take_events(0, 0.5)]
            if r is not None and r.success:
                fail(f"{step} from {current[1]} is not offered but succeeded")
            if rec["events"] or now != current:
                fail(f"{step} from {current[1]} is not offered but changed something")
            break
        t = ours[0]
        ok_id, goal, failure_id, back = RESULTS[t[3]]
        want_ok = [t, (ok_id, "transition_success", t[3], goal)]
        want_failure = [t, (failure_id, "transition_failure", t[3], back)]
        reached = now[0] == goal
        if r is not None and r.success != reached:
            fail(f"{step}: the reply says success {r.success}, the state is {now[1]}")
        if reached:
            events = [e[:4] for e in take_events(2, 3.0)]
            rec["events"] = [list(e) for e in events]
            if events != want_ok:
                fail(f"{step}: events {events}, expected {want_ok}")
            current = now
            continue
        # Refused: failure goes back to the start, an error through errorprocessing.
        events = [e[:4] for e in take_events(3, 1.5)]
        rec["events"] = [list(e) for e in events]
        rec["refused"] = True
        if now[0] == back:
            if events != want_failure:
                fail(f"{step} refused: events {events}, expected {want_failure}")
        elif now[0] != ID["unconfigured"] or events[:1] != want_ok[:1] or events[-1][3] != now[0]:
            fail(f"{step} refused: state {now[1]}, events {events}")
        break

    if a.shutdown and state()[0] == 4:
        r = query("change_state", transition=Transition(0, "configure"))
        out["configure_when_finalized"] = r.success
        if r.success:
            fail("configure succeeded from finalized")
    if a.watch > 0:
        out["watched_events"] = [list(e[:4]) for e in take_events(0, a.watch)]
    out["end_state"] = list(state())
    out["requests_sent"] = {n: s.sent for n, s in srv.items()}
    finish()


if __name__ == "__main__":
    main()
