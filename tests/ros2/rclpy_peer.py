"""The pe_hybrid suite seen from ROS 2's own client library: rclpy (Jazzy, rmw_fastrtps_cpp)
with the pe_hybrid_msgs types that the real rosidl generated (tests/ros2/run_ros2.sh builds
them with colcon and starts the suite from that install).

  rclpy_peer.py [--namespace /pe_arm] [--timeout S]

Checks, one line each, "ok NAME" or "FAIL NAME: why" (then indented details):
  graph            every suite node is in rclpy's graph (ros_discovery_info), by name and namespace
  joint_states     /pe_arm/joint_states (sensor_msgs/msg/JointState, rclpy's default QoS)
                   arrives, one "knee" joint, finite, at about 250 Hz
  plan_swing       /pe_arm/planner/plan (pe_hybrid_msgs/srv/PlanTrajectory) answers a 2 Hz swing
  trajectory       /pe_arm/planner/trajectory (transient local) holds the plan the reply named,
                   with n_steps samples and 6 gains a step
  joint_trajectory /pe_arm/planner/joint_trajectory (trajectory_msgs) is the same plan, a point a step
  robot_description /robot_description (std_msgs/String, transient local) is a URDF with the knee
  bad_task         an unknown task is refused (success false, the message names `task`), and the
                   planner still answers afterwards
  params_<node>    rclpy's parameter client lists, gets and describes every parameter of the node,
                   sets a run-time one and reads the new value back (restoring the old one), and
                   has a read-only one refused with a reason naming it
Exit code 0 when every check passed, 1 otherwise, 2 when rclpy could not start.
"""
import argparse
import math
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterType
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from pe_hybrid_msgs.msg import HybridTrajectory
from pe_hybrid_msgs.srv import PlanTrajectory

from checks import exit_code, report

# Per node: a run-time parameter to set (name, new value from old) and a read-only one to be
# refused. The planner's run-time parameter (busy_goal) is set in rclpy_action_peer.py.
PARAM_CASES = {
    "plant_bridge": (("lockstep_timeout", lambda v: v + 0.25), "model.arm.mass"),
    "pam_converter": (("stale_periods", lambda v: v + 1), "model.arm.inertia"),
    "motor_stabilizer": (("stale_periods", lambda v: v + 1), "model.arm.length"),
    "planner": (None, "max_duration"),
}

def spin_until(node, done, timeout):
    end = time.monotonic() + timeout
    while not done() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    return done()


def wait_future(node, fut, timeout):
    spin_until(node, fut.done, timeout)
    return fut.result() if fut.done() else None


def check_graph(node, ns, timeout):
    want = {(n, ns) for n in PARAM_CASES}
    seen = set()

    def done():
        seen.clear()
        seen.update(node.get_node_names_and_namespaces())
        return want <= seen

    ok = spin_until(node, done, timeout)
    missing = sorted(f"{ns}/{n}" for n, _ in want - seen)
    report("graph", "" if ok else f"not in rclpy's graph: {', '.join(missing)}",
           f"nodes: {sorted(f'{s}/{n}'.replace('//', '/') for n, s in seen)}")


def check_joint_states(node, ns, timeout):
    got = []
    sub = node.create_subscription(JointState, f"{ns}/joint_states",
                                   lambda m: got.append((time.monotonic(), m)), 10)
    spin_until(node, lambda: bool(got), timeout)
    if not got:
        report("joint_states", f"no message on {ns}/joint_states in {timeout} s")
        node.destroy_subscription(sub)
        return
    t0, n0 = time.monotonic(), len(got)
    spin_until(node, lambda: False, 3.0)
    rate = (len(got) - n0) / (time.monotonic() - t0)
    node.destroy_subscription(sub)
    bad = [m for _, m in got if list(m.name) != ["knee"] or len(m.position) != 1
           or not all(math.isfinite(x) for x in list(m.position) + list(m.velocity))]
    why = []
    if bad:
        why.append(f"{len(bad)} of {len(got)} messages are not one finite `knee` joint")
    # rclpy's executor in Python takes the samples; a wide band, the rate itself is checked
    # from Cyclone DDS in tests/interop (250 Hz +-5 %).
    if not 150.0 <= rate <= 300.0:
        why.append(f"{rate:.1f} Hz, not about 250 Hz")
    last = got[-1][1]
    report("joint_states", "; ".join(why), f"{len(got)} messages, {rate:.1f} Hz over 3 s, "
           f"last: name={list(last.name)} position={list(last.position)}")


def call_plan(node, client, timeout, **fields):
    req = PlanTrajectory.Request(**fields)
    return wait_future(node, client.call_async(req), timeout)


def check_plan(node, ns, timeout):
    client = node.create_client(PlanTrajectory, f"{ns}/planner/plan")
    if not client.wait_for_service(timeout_sec=timeout):
        report("plan_swing", f"{ns}/planner/plan not available in {timeout} s")
        return
    # The trajectory is transient local (depth 1): a late reader gets the newest plan.
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    trajs = []
    sub = node.create_subscription(HybridTrajectory, f"{ns}/planner/trajectory",
                                   trajs.append, qos)
    jts = []
    jsub = node.create_subscription(JointTrajectory, f"{ns}/planner/joint_trajectory",
                                    jts.append, qos)
    r = call_plan(node, client, timeout, task="swing", frequency=2.0)
    if r is None:
        report("plan_swing", f"no reply in {timeout} s")
        return
    summary = (f"success={r.success} plan_id={r.plan_id} cost={r.cost:.4g} "
               f"iterations={r.iterations} n_steps={r.n_steps} message={r.message!r}")
    report("plan_swing", "" if r.success and r.plan_id > 0 and r.n_steps > 0
           else "the swing was not planned", summary)
    if r.success:
        spin_until(node, lambda: any(t.plan_id == r.plan_id for t in trajs), timeout)
        mine = [t for t in trajs if t.plan_id == r.plan_id]
        if not mine:
            report("trajectory", f"no trajectory with plan_id {r.plan_id} in {timeout} s",
                   f"received plan ids: {[t.plan_id for t in trajs]}")
        else:
            t = mine[-1]
            n = r.n_steps
            lens = {k: len(getattr(t, k)) for k in ("t", "theta", "theta_dot", "tau_pam",
                                                    "u_pam", "tau_motor", "theta_ref")}
            why = [f"{k} has {v} samples, not {n}" for k, v in lens.items() if v != n]
            if len(t.feedback_gains) != 6 * n:
                why.append(f"{len(t.feedback_gains)} gains, not 6 x {n}")
            if not 0 <= t.tracking_start <= t.tracking_end <= n:
                why.append(f"phase bounds {t.tracking_start}..{t.tracking_end} outside 0..{n}")
            report("trajectory", "; ".join(why), f"plan_id={t.plan_id} dt={t.dt} steps={n} "
                   f"tracking={t.tracking_start}..{t.tracking_end}")
        # The same plan in the standard layout: one point a step, joint knee, effort the
        # planned total torque.
        spin_until(node, lambda: len(jts) > 0 and len(jts[-1].points) == r.n_steps, timeout)
        why = []
        if not jts:
            why.append(f"nothing on {ns}/planner/joint_trajectory")
        else:
            jt = jts[-1]
            if list(jt.joint_names) != ["knee"] or len(jt.points) != r.n_steps:
                why.append(f"joint_names {list(jt.joint_names)}, {len(jt.points)} points, not {r.n_steps}")
            elif mine:
                t = mine[-1]
                k = r.n_steps // 2
                p = jt.points[k]
                if abs(p.positions[0] - t.theta[k]) > 1e-12 or \
                        abs(p.effort[0] - (t.tau_pam[k] + t.tau_motor[k])) > 1e-9 or \
                        abs(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 - k * t.dt) > 1e-6:
                    why.append(f"point {k} is not the plan's step: {p}")
        report("joint_trajectory", "; ".join(why),
               f"{len(jts[-1].points) if jts else 0} points, joint_names {list(jts[-1].joint_names) if jts else None}")
    node.destroy_subscription(jsub)
    bad = call_plan(node, client, timeout, task="jump")
    good = call_plan(node, client, timeout, task="swing", frequency=2.0)
    why = []
    if bad is None or bad.success or "task" not in bad.message:
        why.append("the unknown task was not refused naming `task`: %r"
                   % (None if bad is None else (bad.success, bad.message)))
    if good is None or not good.success:
        why.append("no good answer after the refusal")
    report("bad_task", "; ".join(why), f"refusal: {None if bad is None else bad.message!r}")
    node.destroy_subscription(sub)
    node.destroy_client(client)


def check_description(node, timeout):
    import xml.etree.ElementTree as ET
    got = []
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    sub = node.create_subscription(String, "/robot_description", got.append, qos)
    spin_until(node, lambda: bool(got), timeout)
    node.destroy_subscription(sub)
    if not got:
        report("robot_description", f"nothing on /robot_description in {timeout} s")
        return
    try:
        robot = ET.fromstring(got[-1].data)
        joints = [(j.get("name"), j.get("type")) for j in robot.iter("joint")]
        mass = [float(m.get("value")) for m in robot.iter("mass")]
        why = "" if joints == [("knee", "revolute")] and mass else f"joints {joints}, masses {mass}"
        report("robot_description", why, f"robot {robot.get('name')}: joints {joints}, link mass {mass}")
    except ET.ParseError as e:
        report("robot_description", f"not XML: {e}")


def value_of(pv):
    return {ParameterType.PARAMETER_BOOL: pv.bool_value,
            ParameterType.PARAMETER_INTEGER: pv.integer_value,
            ParameterType.PARAMETER_DOUBLE: pv.double_value,
            ParameterType.PARAMETER_STRING: pv.string_value,
            ParameterType.PARAMETER_BYTE_ARRAY: list(pv.byte_array_value),
            ParameterType.PARAMETER_BOOL_ARRAY: list(pv.bool_array_value),
            ParameterType.PARAMETER_INTEGER_ARRAY: list(pv.integer_array_value),
            ParameterType.PARAMETER_DOUBLE_ARRAY: list(pv.double_array_value),
            ParameterType.PARAMETER_STRING_ARRAY: list(pv.string_array_value)}.get(pv.type)


def check_params(node, ns, name, timeout):
    runtime, read_only = PARAM_CASES[name]
    pc = AsyncParameterClient(node, f"{ns}/{name}")
    if not pc.wait_for_services(timeout_sec=timeout):
        report(f"params_{name}", f"the parameter services of {ns}/{name} not available in {timeout} s")
        return
    why, details = [], []
    listed = wait_future(node, pc.list_parameters(), timeout)
    names = list(listed.result.names) if listed else []
    if not names:
        why.append("list_parameters gave no names")
    got = wait_future(node, pc.get_parameters(names), timeout) if names else None
    values = dict(zip(names, got.values)) if got else {}
    unset = [n for n, v in values.items() if v.type == ParameterType.PARAMETER_NOT_SET]
    if names and len(values) != len(names):
        why.append(f"get_parameters answered {len(values)} of {len(names)}")
    if unset:
        why.append(f"listed but not set: {unset}")
    desc = wait_future(node, pc.describe_parameters(names), timeout) if names else None
    if names and (desc is None or [d.name for d in desc.descriptors] != names):
        why.append("describe_parameters did not describe each listed parameter")
    details.append(f"{len(names)} parameters, e.g. " + ", ".join(
        f"{n}={value_of(values[n])}" for n in names[:4] if n in values))
    if read_only not in values:
        why.append(f"`{read_only}` is not among the listed parameters")
    if runtime:
        key, change = runtime
        if key not in values:
            why.append(f"`{key}` is not among the listed parameters")
        else:
            old = value_of(values[key])
            new = change(old)
            res = wait_future(node, pc.set_parameters([Parameter(key, value=new)]), timeout)
            ok = res is not None and res.results[0].successful
            back = wait_future(node, pc.get_parameters([key]), timeout)
            back = value_of(back.values[0]) if back else None
            if not ok or back != new:
                why.append(f"set {key}={new}: successful={ok and res.results[0].successful} "
                           f"reason={res.results[0].reason if res else None!r}, read back {back}")
            details.append(f"set {key}: {old} -> {new}, read back {back}")
            wait_future(node, pc.set_parameters([Parameter(key, value=old)]), timeout)
    if read_only in values:
        old = value_of(values[read_only])
        attempt = old + 1.0 if isinstance(old, float) else old
        res = wait_future(node, pc.set_parameters([Parameter(read_only, value=attempt)]), timeout)
        back = wait_future(node, pc.get_parameters([read_only]), timeout)
        back = value_of(back.values[0]) if back else None
        if res is None:
            why.append(f"no answer to setting read-only `{read_only}`")
        else:
            r0 = res.results[0]
            if r0.successful or read_only not in r0.reason:
                why.append(f"setting read-only `{read_only}` was not refused naming it: "
                           f"successful={r0.successful} reason={r0.reason!r}")
            if back != old:
                why.append(f"`{read_only}` changed to {back} although refused")
            details.append(f"refused {read_only}={attempt}: {r0.reason!r}")
    report(f"params_{name}", "; ".join(why), *details)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--namespace", default="/pe_arm")
    ap.add_argument("--timeout", type=float, default=15.0)
    a = ap.parse_args()
    try:
        rclpy.init()
        node = Node("pe_hybrid_rclpy_peer")
    except Exception as e:  # noqa: BLE001
        print(f"FAIL rclpy_start: {type(e).__name__}: {e}", flush=True)
        return 2
    print(f"# rclpy with {rclpy.utilities.get_rmw_implementation_identifier()}", flush=True)
    check_graph(node, a.namespace, a.timeout)
    check_joint_states(node, a.namespace, a.timeout)
    check_plan(node, a.namespace, a.timeout)
    check_description(node, a.timeout)
    for name in PARAM_CASES:
        check_params(node, a.namespace, name, a.timeout)
    node.destroy_node()
    rclpy.shutdown()
    return exit_code()


if __name__ == "__main__":
    sys.exit(main())
