"""The bag the suite recorded during tests/ros2/run_ros2.sh, read with rosbags (the pure-Python
rosbag2 library): the robot description and /tf decode, and every controlled end (a plan
whose steps are all "end": a cancel's or a stop's) brought the arm to rest, not dropped.

  bag_check.py BAG

Checks, one line each, "ok NAME" or "FAIL NAME: why":
  bag_robot_description  /robot_description: one message, a URDF with the revolute joint knee
  bag_tf                 /tf: base_link -> shank, the rotation about y by the joint's angle
  bag_controlled_ends    each controlled end in the bag (a cancel's, a stop's, a bring-to-rest),
                         while it is in force (until its end or the next plan): the arm
                         follows its reference within 0.1 rad more than it was off it when it
                         took over, never faster than in the second before it or than its
                         reference asks (+0.5 rad/s), and, when it runs to its end, hangs at
                         rest (< 0.05 rad, < 0.05 rad/s) there
"""
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from checks import exit_code, report

def stamp(h):
    return h.stamp.sec + h.stamp.nanosec * 1e-9


def main():
    bag = Path(sys.argv[1])
    msgs = {"/robot_description": [], "/tf": [], "/pe_arm/joint_states": [],
            "/pe_arm/planner/trajectory": []}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [c for c in r.connections if c.topic in msgs]
        for c, _, raw in r.messages(connections=conns):
            msgs[c.topic].append(r.deserialize(raw, c.msgtype))

    d = msgs["/robot_description"]
    why = ""
    try:
        robot = ET.fromstring(d[0].data) if d else None
        joints = [(j.get("name"), j.get("type")) for j in robot.iter("joint")] if robot is not None else []
        if len(d) != 1 or joints != [("knee", "revolute")]:
            why = f"{len(d)} messages, joints {joints}"
    except ET.ParseError as e:
        why = f"not XML: {e}"
    report("bag_robot_description", why, f"{len(d)} message(s)")

    js = [(stamp(m.header), m.position[0], m.velocity[0]) for m in msgs["/pe_arm/joint_states"]]
    by_t = {round(t, 3): th for t, th, _ in js}
    tf = msgs["/tf"]
    worst, matched = 0.0, 0
    why = []
    for m in tf:
        for t in m.transforms:
            if (t.header.frame_id, t.child_frame_id) != ("base_link", "shank"):
                why.append(f"frames {t.header.frame_id} -> {t.child_frame_id}")
                break
            q = t.transform.rotation
            angle = 2.0 * math.atan2(q.y, q.w)
            th = by_t.get(round(stamp(t.header), 3))
            if th is not None:
                matched += 1
                err = math.remainder(angle - th, 2 * math.pi)
                worst = max(worst, abs(err))
    if not tf or matched == 0:
        why.append(f"{len(tf)} /tf messages, {matched} matched to a joint state")
    if worst > 1e-9:
        why.append(f"rotation off the joint angle by {worst} rad")
    report("bag_tf", "; ".join(why[:3]), f"{len(tf)} messages, {matched} matched to a joint state, worst {worst:.2e} rad")

    # Each plan is in force from its start until it ends or the next plan starts. A plan is
    # its first publication: an MPC's later policies of it, under the same id, have phases
    # relative to their own window. A release (one step, no gains: the controllers drop what
    # they follow because the bridge stopped applying commands) moves nothing, so it is not
    # judged.
    firsts = {}
    for p in msgs["/pe_arm/planner/trajectory"]:
        if stamp(p.header) > 0:
            firsts.setdefault(p.plan_id, p)
    takeovers = sorted(stamp(p.header) for p in firsts.values())
    def superseded_at(t0):
        return next((t for t in takeovers if t > t0 + 1e-6), math.inf)
    def is_release(p):
        return len(p.t) == 1 and not any(p.feedback_gains)
    ends = [p for p in firsts.values() if p.tracking_start == 0 and p.tracking_end == 0]
    releases = [p for p in ends if is_release(p)]
    ends = [p for p in ends if not is_release(p)]
    why, details = [], [f"{len(releases)} release(s) not judged"] if releases else []
    if not ends:
        why.append("no controlled end in the bag")
    for p in ends:
        t0, n, dt = stamp(p.header), len(p.t), p.dt
        until = min(t0 + n * dt, superseded_at(t0))
        ran_to_end = until >= t0 + n * dt
        inside = [(t, th, v) for t, th, v in js if t0 <= t < until]
        at_start = max((abs(v) for t, _, v in js if t0 - 1.0 <= t <= t0), default=0.0)
        ref_speed = max((abs(v) for v in p.theta_dot_ref), default=0.0)
        if not inside:
            why.append(f"plan {p.plan_id}: no joint states during it")
            continue
        ref = lambda t: p.theta_ref[min(int((t - t0) / dt + 1e-6), n - 1)]  # noqa: E731
        err = max(abs(th - ref(t)) for t, th, _ in inside)
        # Where the arm was when it took over, against where the planner predicted it.
        start_off = abs(inside[0][1] - ref(inside[0][0]))
        top = max(abs(v) for _, _, v in inside)
        last = inside[-1]
        details.append(f"plan {p.plan_id} from t = {t0:.3f} s, {n * dt:.1f} s"
                       f"{'' if ran_to_end else f' (taken over at {until:.3f} s)'}: max |theta - ref| {err:.4f} rad (at its start {start_off:.4f}), "
                       f"max speed {top:.3f} (the second before {at_start:.3f}, its reference {ref_speed:.3f}) rad/s, "
                       f"end [{last[1]:.4f}, {last[2]:.4f}]")
        if err > start_off + 0.1:
            why.append(f"plan {p.plan_id}: {err:.3f} rad off its reference (at its start {start_off:.3f})")
        if top > max(at_start, ref_speed) + 0.5:
            why.append(f"plan {p.plan_id}: sped up to {top:.3f} rad/s")
        if ran_to_end and (abs(last[1]) > 0.05 or abs(last[2]) > 0.05):
            why.append(f"plan {p.plan_id}: not at rest at its end {last}")
    report("bag_controlled_ends", "; ".join(why), *details)
    return exit_code()


if __name__ == "__main__":
    sys.exit(main())
