"""Nothing lost: compares a bag's counts per topic (bag_peer.py soak) with what each publisher
says it published, the plant bridge in its stats file (DIR/bridge.json), the controllers in
their shutdown lines (DIR/pam_converter.log, DIR/motor_stabilizer.log).

  bag_verdict.py DIR COUNTS_JSON REQUESTS

Prints one line per topic and `soak: ok` or `soak: FAIL ...`; exit code 0 only if nothing was
lost. Used by tests/soak_record.sh and tests/cross_host.sh.
"""
import json, re, sys
w, counts, requests = sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3])
bridge = json.load(open(f"{w}/bridge.json"))
def shutdown_count(node):
    m = re.findall(r"published (\d+) commands, (\d+) failed", open(f"{w}/{node}.log").read())
    return (int(m[-1][0]), int(m[-1][1])) if m else (None, None)
published = {
    "/pe_arm/joint_states": (bridge["joint_states_published"], bridge["publish_failures"]),
    "/pe_arm/pam/state": (bridge["pam_states_published"], bridge["publish_failures"]),
    "/pe_arm/pam/pressure_command": shutdown_count("pam_converter"),
    "/pe_arm/motor/torque_command": shutdown_count("motor_stabilizer"),
}
bad = []
for topic, (n, failed) in published.items():
    c = counts.get(topic, {"count": 0, "missing_steps": None})
    print(f"{topic}: published {n} (refused by the DDS writer, never sent: {failed}), "
          f"in the bag {c['count']}, plant steps without a message in the bag {c.get('missing_steps')}")
    # The recorder's job: every message that was published is in the bag.
    if n is None or c["count"] != n:
        bad.append(f"{topic}: {c['count']} in the bag, {n} published")
# The states carry one message per plant step: a step missing from the bag must be one whose
# publication was refused (counted above), never one lost on the way.
js, pam = counts.get("/pe_arm/joint_states", {}), counts.get("/pe_arm/pam/state", {})
refused = bridge["publish_failures"]
if (js.get("missing_steps") or 0) + (pam.get("missing_steps") or 0) > refused:
    bad.append(f"{js.get('missing_steps')} + {pam.get('missing_steps')} state steps missing, only {refused} publications refused")
for topic in ("/pe_arm/planner/trajectory", "/diagnostics"):
    print(f"{topic}: in the bag {counts.get(topic, {}).get('count', 0)}")
print(f"swing requests executed: {requests}")
print("soak: ok" if not bad else "soak: FAIL " + "; ".join(bad))
sys.exit(1 if bad else 0)
