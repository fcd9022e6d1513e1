"""A careless client against the suite, from rclpy (Jazzy): goals and plan requests with
absurd, non-finite, unreachable or out-of-range fields, a swing-up to an angle short of the
upright, a goal cut off by the plant bridge's deactivation, and a goal sent while the arm
still swings freely. Never a dropped arm.

  rclpy_careless_client.py [--namespace /pe_arm] [--timeout S]

Checks, one line each, "ok NAME" or "FAIL NAME: why":
  refused_by_field     goals and ~/plan requests with an absurd field (used by the task or not),
                       an unreachable swing-up target, a swing-up too long, a swing past the
                       joint's range: refused, the reason naming the field or the range
  swing_up_held        a swing-up to 2.72 rad by MPC succeeds, and the arm is held there
                       afterwards, not dropped
  swing_from_held      a 2 Hz swing from the held arm succeeds, its lead-in within 30 N m
  deactivated_aborts   the bridge deactivated during a swing: the goal ends ABORTED, naming the
                       bridge
  waits_for_rest       the bridge active again while the arm swings freely: a 2 Hz swing goal
                       waits (feedback "waiting_for_rest") while the planner brings the arm to
                       rest, then runs to its end, its lead-in within 30 N m
  within_range         over the whole session the arm stayed inside its range
Exit code 0 when every check passed.
"""
import argparse
import math
import sys
import time

import rclpy
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.action import ActionClient
from rclpy.node import Node
from sensor_msgs.msg import JointState

from pe_hybrid_msgs.action import ExecuteTask
from pe_hybrid_msgs.srv import PlanTrajectory

from checks import exit_code, report

RANGE = (-1.0, math.pi + 0.3)


class Peer:
    def __init__(self, node, ns, timeout):
        self.node, self.ns, self.timeout = node, ns, timeout
        self.client = ActionClient(node, ExecuteTask, f"{ns}/planner/execute_task")
        self.plan = node.create_client(PlanTrajectory, f"{ns}/planner/plan")
        self.change = node.create_client(ChangeState, f"{ns}/plant_bridge/change_state")
        self.js = []  # (plant t, theta, theta_dot)
        self.diag = []
        self.feedback = []
        node.create_subscription(JointState, f"{ns}/joint_states", self._js, 50)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._diag, 50)

    def _js(self, m):
        if m.position and m.velocity:
            t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            self.js.append((t, m.position[0], m.velocity[0]))

    def _diag(self, m):
        self.diag.extend(s.message for s in m.status)

    def _fb(self, msg):
        self.feedback.append(msg.feedback)

    def spin_until(self, done, timeout):
        end = time.monotonic() + timeout
        while not done() and time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.02)
        return done()

    def wait(self, fut, timeout=None):
        self.spin_until(fut.done, timeout or self.timeout)
        return fut.result() if fut.done() else None

    def send(self, **fields):
        goal = ExecuteTask.Goal(**fields)
        return self.wait(self.client.send_goal_async(goal, feedback_callback=self._fb))

    def run(self, timeout=90.0, **fields):
        """A goal to its result: (goal handle, result) or (handle, None)."""
        h = self.send(**fields)
        if h is None or not h.accepted:
            return h, None
        return h, self.wait(h.get_result_async(), timeout)

    def transition(self, tid):
        return self.wait(self.change.call_async(ChangeState.Request(transition=Transition(id=tid))))

    def settle(self, seconds=1.0):
        self.spin_until(lambda: False, seconds)


def refused_by_field(peer):
    why, details = [], []
    cases = [
        (dict(task="swing_up", offset=1e300), "offset"),
        (dict(task="swing", frequency=1e6), "frequency"),
        (dict(task="swing", frequency=2.0, amplitude=float("inf")), "amplitude"),
        (dict(task="swing_up", target_angle=-0.38, duration=5.0), "target_angle"),
        (dict(task="swing_up", target_angle=3.0, duration=18.3), "duration"),
        (dict(task="swing", frequency=1.0, offset=3.0, amplitude=1.0), "leaves"),
    ]
    for fields, named in cases:
        h = peer.send(**fields)
        if h is None:
            why.append(f"goal {fields}: no answer")
        elif h.accepted:
            why.append(f"goal {fields}: accepted")
            peer.wait(h.cancel_goal_async())
        else:
            peer.spin_until(lambda: any("rejected goal" in m and named in m for m in peer.diag), 3.0)
            if not any("rejected goal" in m and named in m for m in peer.diag):
                why.append(f"goal {fields}: no reason naming `{named}` on /diagnostics")
        req = PlanTrajectory.Request(**fields)
        r = peer.wait(peer.plan.call_async(req))
        if r is None:
            why.append(f"~/plan {fields}: no answer")
        elif r.success or named not in r.message:
            why.append(f"~/plan {fields}: {r.success}, {r.message!r}")
        else:
            details.append(f"{fields}: {r.message}")
    report("refused_by_field", "; ".join(why), *details)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--namespace", default="/pe_arm")
    ap.add_argument("--timeout", type=float, default=20.0)
    a = ap.parse_args()
    rclpy.init()
    node = Node("pe_hybrid_rclpy_careless_client")
    peer = Peer(node, a.namespace, a.timeout)
    if not peer.client.wait_for_server(timeout_sec=a.timeout) or \
            not peer.plan.wait_for_service(timeout_sec=a.timeout) or \
            not peer.change.wait_for_service(timeout_sec=a.timeout):
        report("services", "the planner's action, ~/plan or the bridge's change_state is not available")
        return 1
    peer.spin_until(lambda: len(peer.js) > 50, a.timeout)
    time.sleep(0.3)  # a request sent the instant a server is discovered can be lost

    refused_by_field(peer)

    # --- a swing-up short of the upright: held there ------------------------------------------
    h, res = peer.run(task="swing_up", target_angle=2.72, mpc=True)
    why = []
    if res is None or res.status != GoalStatus.STATUS_SUCCEEDED:
        why.append(f"result {None if res is None else (res.status, res.result.message)}")
    t_end = peer.js[-1][0] if peer.js else 0.0
    peer.settle(3.0)
    after = [s for s in peer.js if s[0] >= t_end]
    worst = max((abs(s[1] - 2.72) for s in after), default=math.inf)
    if worst > 0.1:
        why.append(f"after the result the arm was up to {worst:.3f} rad from 2.72: not held")
    report("swing_up_held", "; ".join(why),
           f"{len(after)} joint states after the result, within {worst:.4f} rad of 2.72")

    # --- from the held arm, a 2 Hz swing ------------------------------------------------------
    h, res = peer.run(task="swing", frequency=2.0, duration=4.0)
    why = []
    if res is None or res.status != GoalStatus.STATUS_SUCCEEDED:
        why.append(f"result {None if res is None else (res.status, res.result.message)}")
    elif res.result.lead_in_max_motor > 30.0 + 1e-6:
        why.append(f"lead-in motor peak {res.result.lead_in_max_motor:.1f} N m")
    report("swing_from_held", "; ".join(why),
           f"result: {None if res is None else (res.result.rms_error, res.result.lead_in_max_motor)}")

    # --- the bridge deactivated during a swing: aborted, naming it ----------------------------
    peer.feedback.clear()
    h = peer.send(task="swing", frequency=1.0, duration=8.0)
    why = []
    res = None
    if h is None or not h.accepted:
        why.append("the swing was not accepted")
    else:
        fut = h.get_result_async()
        peer.spin_until(lambda: any(f.phase == "tracking" for f in peer.feedback), 30.0)
        ch = peer.transition(Transition.TRANSITION_DEACTIVATE)
        if ch is None or not ch.success:
            why.append(f"deactivate: {ch}")
        res = peer.wait(fut, 30.0)
        if res is None or res.status != GoalStatus.STATUS_ABORTED:
            why.append(f"result {None if res is None else (res.status, res.result.end_reason)}")
        elif "plant bridge" not in res.result.message:
            why.append(f"the result does not name the bridge: {res.result.message!r}")
    report("deactivated_aborts", "; ".join(why),
           f"result: {None if res is None else (res.status, res.result.message)}")

    # --- active again while the arm swings freely: the goal waits for rest --------------------
    peer.settle(0.5)
    ch = peer.transition(Transition.TRANSITION_ACTIVATE)
    peer.settle(0.5)  # the planner hears of it on /diagnostics
    peer.feedback.clear()
    moving = abs(peer.js[-1][2]) if peer.js else 0.0
    h, res = peer.run(task="swing", frequency=2.0, duration=3.0, timeout=120.0)
    phases = []
    for f in peer.feedback:
        if not phases or phases[-1] != f.phase:
            phases.append(f.phase)
    why = []
    if ch is None or not ch.success:
        why.append(f"activate: {ch}")
    if res is None or res.status != GoalStatus.STATUS_SUCCEEDED:
        why.append(f"result {None if res is None else (res.status, res.result.message)}")
    elif res.result.lead_in_max_motor > 30.0 + 1e-6:
        why.append(f"lead-in motor peak {res.result.lead_in_max_motor:.1f} N m")
    if "waiting_for_rest" not in phases:
        why.append(f"no waiting_for_rest in the feedback: {phases}")
    report("waits_for_rest", "; ".join(why),
           f"moving at {moving:.3f} rad/s when sent; phases {phases}",
           f"result: {None if res is None else (res.status, res.result.rms_error, res.result.lead_in_max_motor)}")

    lo, hi = RANGE
    out = [s for s in peer.js if not lo <= s[1] <= hi]
    report("within_range", f"{len(out)} joint states outside [{lo}, {hi:.3f}], e.g. {out[:1]}" if out else "",
           f"{len(peer.js)} joint states, theta in [{min(s[1] for s in peer.js):.3f}, "
           f"{max(s[1] for s in peer.js):.3f}]")
    node.destroy_node()
    rclpy.shutdown()
    return exit_code()


if __name__ == "__main__":
    sys.exit(main())
