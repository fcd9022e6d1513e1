"""The planner's ~/execute_task action and ~/stop seen from rclpy (Jazzy, rmw_fastrtps_cpp):
ROS 2's own action client, with the ExecuteTask types the real rosidl generated.

  rclpy_action_peer.py [--namespace /pe_arm] [--timeout S]

Checks, one line each, "ok NAME" or "FAIL NAME: why":
  reject_bad_goals    goals with an unknown task or a NaN field are rejected, and the planner's
                      reason, naming the field, is on /diagnostics
  swing_feedback      a 2 Hz swing goal is accepted; feedback comes at 10 Hz or more and goes
                      lead_in -> tracking, with the tracking error and the PAM share
  reject_while_busy   a second goal while the swing runs is rejected, and the swing goes on
  cancel_mid_swing    a cancel in the swing's task is accepted; the result is CANCELED with a
                      stop plan, and once that end takes over the arm comes to rest hanging,
                      never faster than in the second before or than the end asks
  stop_swing_up       ~/stop (std_srvs/Trigger) during a swing-up answers success; the result
                      is ABORTED "stopped", and the arm comes to rest hanging
  preempt             with busy_goal := preempt (set at run time), a second goal is accepted,
                      the first ends ABORTED "preempted", and the second runs to its end
Exit code 0 when every check passed.
"""
import argparse
import sys
import time

import rclpy
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from pe_hybrid_msgs.action import ExecuteTask
from pe_hybrid_msgs.msg import HybridTrajectory

from checks import exit_code, report

class Peer:
    def __init__(self, node, ns, timeout):
        self.node, self.ns, self.timeout = node, ns, timeout
        self.client = ActionClient(node, ExecuteTask, f"{ns}/planner/execute_task")
        self.stop = node.create_client(Trigger, f"{ns}/planner/stop")
        self.js = []  # (wall time, plant t, theta, theta_dot)
        self.diag = []
        node.create_subscription(JointState, f"{ns}/joint_states", self._js, 50)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._diag, 50)
        self.starts = {}  # plan id -> execution start (plant time)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(HybridTrajectory, f"{ns}/planner/trajectory", self._traj, latched)
        self.feedback = []  # (wall time, feedback)

    def _js(self, m):
        if m.position and m.velocity:
            t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            self.js.append((time.monotonic(), t, m.position[0], m.velocity[0]))

    def _traj(self, m):
        start = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        self.starts[m.plan_id] = (start, max((abs(v) for v in m.theta_dot_ref), default=0.0))

    def _diag(self, m):
        self.diag.extend(s.message for s in m.status)

    def _fb(self, msg):
        self.feedback.append((time.monotonic(), msg.feedback))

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

    def latest(self):
        return self.js[-1] if self.js else None


def rest_after(peer, stop_plan_id):
    """The arm once the controlled end (plan `stop_plan_id`, its start on the trajectory
    topic) took over: at rest hanging at the end, and never faster than it moved in the second
    before, or than the end's reference asks, by more than 0.5 rad/s (a dropped arm speeds up)."""
    peer.spin_until(lambda: stop_plan_id in peer.starts, 5.0)
    if stop_plan_id not in peer.starts:
        return f"plan {stop_plan_id} not seen on the trajectory topic", ""
    t0, ref_speed = peer.starts[stop_plan_id]
    before_speed = max((abs(s[3]) for s in peer.js if t0 - 1.0 <= s[1] <= t0), default=0.0)
    after = [s for s in peer.js if s[1] >= t0]
    if not after:
        return "no joint states after the end took over", ""
    top = max(abs(s[3]) for s in after)
    last = after[-1]
    why = []
    if abs(last[2]) > 0.05 or abs(last[3]) > 0.05:
        why.append(f"not at rest hanging at the end: theta {last[2]:.4f}, rate {last[3]:.4f}")
    if top > max(before_speed, ref_speed) + 0.5:
        why.append(f"sped up to {top:.3f} rad/s (the second before: {before_speed:.3f}, "
                   f"the end's reference: {ref_speed:.3f}): dropped")
    return "; ".join(why), (f"plan {stop_plan_id} from t = {t0:.3f} s: max speed {top:.3f} rad/s "
                            f"(the second before {before_speed:.3f}, its reference {ref_speed:.3f}), "
                            f"last theta {last[2]:.4f} rate {last[3]:.4f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--namespace", default="/pe_arm")
    ap.add_argument("--timeout", type=float, default=20.0)
    a = ap.parse_args()
    rclpy.init()
    node = Node("pe_hybrid_rclpy_action_peer")
    peer = Peer(node, a.namespace, a.timeout)
    if not peer.client.wait_for_server(timeout_sec=a.timeout):
        report("action_server", f"{a.namespace}/planner/execute_task not available")
        return 1
    peer.spin_until(lambda: len(peer.js) > 50, a.timeout)
    time.sleep(0.3)  # a request sent the instant a server is discovered can be lost

    # --- bad goals: rejected, the reason naming the field on /diagnostics ------------------
    why, details = [], []
    for fields, field in [(dict(task="jump"), "task"),
                          (dict(task="swing", frequency=float("nan")), "frequency")]:
        h = peer.send(**fields)
        if h is None:
            why.append(f"{fields}: no answer")
            continue
        if h.accepted:
            why.append(f"{fields}: accepted")
            peer.wait(h.cancel_goal_async())
            continue
        peer.spin_until(lambda: any(field in m and "rejected goal" in m for m in peer.diag), 3.0)
        said = [m for m in peer.diag if "rejected goal" in m and field in m]
        if not said:
            why.append(f"{fields}: no reason naming `{field}` on /diagnostics")
        details.append(f"{fields}: {said[-1] if said else None}")
    report("reject_bad_goals", "; ".join(why), *details)

    # --- a swing: feedback, a busy rejection, a cancel in its task --------------------------
    peer.feedback.clear()
    h = peer.send(task="swing", frequency=2.0, duration=6.0)
    if h is None or not h.accepted:
        report("swing_feedback", "the 2 Hz swing goal was not accepted")
        return 1
    result_fut = h.get_result_async()
    in_task = lambda: any(f.phase == "tracking" for _, f in peer.feedback)  # noqa: E731
    peer.spin_until(in_task, 30.0)
    t_track = time.monotonic()
    peer.spin_until(lambda: time.monotonic() - t_track > 1.5, 5.0)
    window = [w for w, _ in peer.feedback if w >= t_track]
    rate = (len(window) - 1) / (window[-1] - window[0]) if len(window) > 2 else 0.0
    phases = []
    for _, f in peer.feedback:
        if not phases or phases[-1] != f.phase:
            phases.append(f.phase)
    last = peer.feedback[-1][1] if peer.feedback else None
    why = []
    if phases[:2] != ["lead_in", "tracking"]:
        why.append(f"phases {phases}")
    if rate < 9.5:
        why.append(f"feedback at {rate:.1f} Hz")
    if last is None or not (abs(last.tracking_error) < 0.1 and 0.0 < last.pam_share <= 1.0):
        why.append(f"feedback {last}")
    report("swing_feedback", "; ".join(why), f"phases {phases}, {rate:.1f} Hz in the task",
           f"last: {last}")

    h2 = peer.send(task="swing", frequency=1.0)
    before = len(peer.feedback)
    peer.spin_until(lambda: len(peer.feedback) > before + 5, 3.0)
    still = [f.phase for _, f in peer.feedback[before:]]
    why = []
    if h2 is None or h2.accepted:
        why.append("the second goal was not rejected")
    if not still or still[-1] != "tracking":
        why.append(f"the running swing's feedback after it: {still[-3:]}")
    busy = [m for m in peer.diag if "rejected goal" in m and "busy_goal" in m]
    report("reject_while_busy", "; ".join(why), f"reason: {busy[-1] if busy else None}")

    cancel = peer.wait(h.cancel_goal_async())
    res = peer.wait(result_fut, 30.0)
    why = []
    if cancel is None or cancel.return_code != 0 or not cancel.goals_canceling:
        why.append(f"cancel response {cancel}")
    if res is None:
        why.append("no result")
    else:
        if res.status != GoalStatus.STATUS_CANCELED:
            why.append(f"status {res.status}, not CANCELED")
        if res.result.end_reason != "canceled" or res.result.stop_plan_id == 0:
            why.append(f"result {res.result.end_reason!r}, stop plan {res.result.stop_plan_id}")
    peer.spin_until(lambda: False, 1.0)
    w, d = rest_after(peer, res.result.stop_plan_id if res else 0)
    if w:
        why.append(w)
    report("cancel_mid_swing", "; ".join(why),
           f"result: {None if res is None else (res.status, res.result.end_reason, res.result.message)}", d)

    # --- a swing-up, stopped through ~/stop --------------------------------------------------
    peer.feedback.clear()
    h = peer.send(task="swing_up")
    why = []
    if h is None or not h.accepted:
        report("stop_swing_up", "the swing-up goal was not accepted")
        return 1
    result_fut = h.get_result_async()
    peer.spin_until(lambda: any(f.progress >= 0.6 for _, f in peer.feedback), 30.0)
    if not peer.stop.wait_for_service(timeout_sec=a.timeout):
        why.append("~/stop not available")
    stop = peer.wait(peer.stop.call_async(Trigger.Request()))
    res = peer.wait(result_fut, 40.0)
    if stop is None or not stop.success:
        why.append(f"~/stop answered {stop}")
    if res is None:
        why.append("no result")
    elif res.status != GoalStatus.STATUS_ABORTED or res.result.end_reason != "stopped":
        why.append(f"result status {res.status}, {res.result.end_reason!r}")
    peer.spin_until(lambda: False, 1.0)
    w, d = rest_after(peer, int(stop.message.split()[1]) if stop and stop.message.startswith("plan ") else 0)
    if w:
        why.append(w)
    report("stop_swing_up", "; ".join(why), f"~/stop: {None if stop is None else stop.message!r}",
           f"result: {None if res is None else (res.status, res.result.end_reason)}", d)
    # --- busy_goal: preempt, set at run time: a second goal takes over from the first -------
    pc = AsyncParameterClient(node, f"{a.namespace}/planner")
    why = []
    if not pc.wait_for_services(timeout_sec=a.timeout):
        why.append("the planner's parameter services are not available")
    else:
        res = peer.wait(pc.set_parameters([Parameter("busy_goal", value="preempt")]))
        if res is None or not res.results[0].successful:
            why.append(f"busy_goal := preempt refused: {res}")
    peer.feedback.clear()
    first = peer.send(task="swing", frequency=2.0, duration=4.0)
    first_result = first.get_result_async() if first and first.accepted else None
    peer.spin_until(lambda: any(f.phase == "tracking" for _, f in peer.feedback), 30.0)
    second = peer.send(task="swing", frequency=1.0, duration=2.0)
    r1 = peer.wait(first_result, 10.0) if first_result else None
    if second is None or not second.accepted:
        why.append("the second goal was not accepted")
    if r1 is None or r1.status != GoalStatus.STATUS_ABORTED or r1.result.end_reason != "preempted":
        why.append(f"the first goal's result: {None if r1 is None else (r1.status, r1.result.end_reason)}")
    r2 = peer.wait(second.get_result_async(), 60.0) if second and second.accepted else None
    if r2 is None or r2.status != GoalStatus.STATUS_SUCCEEDED:
        why.append(f"the second goal's result: {None if r2 is None else (r2.status, r2.result.end_reason)}")
    peer.wait(pc.set_parameters([Parameter("busy_goal", value="reject")]))
    report("preempt", "; ".join(why),
           f"first: {None if r1 is None else (r1.status, r1.result.end_reason, r1.result.message)}",
           f"second: {None if r2 is None else (r2.status, r2.result.end_reason, r2.result.rms_error)}")
    node.destroy_node()
    rclpy.shutdown()
    return exit_code()


if __name__ == "__main__":
    sys.exit(main())
