"""An independent ROS 2 wire peer for the pe_hybrid nodes, built on Eclipse Cyclone DDS (Python).

  peer.py joint-states --seconds S
      Subscribes /pe_arm/joint_states (reliable, volatile, depth 10), counts samples for S
      seconds after the first one and checks that each decodes as a one-joint "knee" state.
      Prints {"samples", "rate_hz", "names", "decode_errors"}.
  peer.py plan --task swing --freq 2 [--execute] [--duration D] [...]
      Calls /pe_arm/planner/plan the way rmw_cyclonedds_cpp does, then waits on
      /pe_arm/planner/trajectory (transient local) for the plan the reply names.
      Prints the reply fields plus {"trajectory_received", "trajectory_len", "gains_len", "dt"}.
  peer.py host-ticker --seconds S
      No DDS: the rate a plain 250 Hz loop gets on this host (for judging a low joint-state rate).

One JSON line goes to stdout; the exit code is 0 when the peer got its answer (the caller
judges the content). Domain: ROS_DOMAIN_ID. Runs only inside a network namespace that has no
interface but lo, and talks to 127.0.0.1 only (unicast discovery, no multicast).
"""
import argparse
import math
import os
import time
import uuid

import lo_only  # noqa: E402
lo_only.enter("peer.py")  # before anything imports cyclonedds

from cyclonedds._clayer import ddspy_take  # noqa: E402  raw CDR, so we decode (and count) ourselves
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from cyclone_wire import emit, missing_steps, participant, ros_qos, service_ready, tick, waitset  # noqa: E402
from ros2_types import HybridTrajectory, JointState, PlanTrajectoryRequest, PlanTrajectoryResponse  # noqa: E402

NS = "/pe_arm"


def joint_states(a):
    dp = participant()
    # A deep reader history: this Python reader polls every 20 ms and may itself stall; with
    # the default depth of 10 its own cache would drop samples and the count would measure it.
    reader = DataReader(dp, Topic(dp, f"rt{NS}/joint_states", JointState), qos=ros_qos(depth=a.depth))
    ws, cond = waitset(dp, reader)
    arrivals, sources, stamps, names, errors = [], [], [], None, 0
    first_deadline, t_end = time.monotonic() + a.timeout, None
    while True:
        now = time.monotonic()
        if t_end is None and now > first_deadline:
            emit({"samples": 0, "rate_hz": 0.0, "names": None, "decode_errors": 0,
                  "error": f"no joint state within {a.timeout} s"}, 1)
        if t_end is not None and now >= t_end:
            break
        ws.wait(duration(milliseconds=20))
        got = ddspy_take(reader._ref, cond.mask, 256)
        if isinstance(got, int):
            raise SystemExit(f"take failed: {got}")
        for data, info in got:
            if not info.valid_data:
                continue
            t = time.monotonic()
            if t_end is None:
                t_end = t + a.seconds  # the window starts at the first sample
            elif t > t_end:
                continue
            arrivals.append(t)
            sources.append(info.source_timestamp * 1e-9)  # the writer's clock, for diagnosis
            try:
                m = JointState.deserialize(data)
                names = list(m.name)
                stamps.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
                ok = (names == ["knee"]
                      and len(m.position) == len(m.velocity) == len(m.effort) == 1
                      and all(math.isfinite(v) for v in (*m.position, *m.velocity, *m.effort)))
            except Exception:  # noqa: BLE001  any undecodable sample counts
                ok = False
            errors += not ok

    def rate(ts):
        return round((len(ts) - 1) / (ts[-1] - ts[0]), 2) if len(ts) > 1 and ts[-1] > ts[0] else 0.0

    gaps = [b - a_ for a_, b in zip(arrivals, arrivals[1:])]
    emit({"samples": len(arrivals), "rate_hz": rate(arrivals), "names": names, "decode_errors": errors,
          # the same samples timed by the publisher
          "source_rate_hz": rate(sources), "max_gap_ms": round(max(gaps, default=0) * 1e3, 1),
          # plant steps (4 ms stamps) inside the received span that never arrived: lost on the way
          "missing_steps": missing_steps(stamps, 4_000_000)})


# --- host-ticker ----------------------------------------------------------------------------

def host_ticker(a):
    """No DDS: a plain 250 Hz loop beside joint-states (cyclone_wire.tick)."""
    t = tick(a.seconds, 1.0 / a.rate)
    emit({"rate_hz": t["rate_hz"], "stalls_over_20ms": t["stalls_over_20ms"]})


# --- plan -----------------------------------------------------------------------------------

def plan(a):
    dp = participant()
    t_end = time.monotonic() + a.timeout
    # Trajectory reader first, so every plan published from now on reaches us.
    traj_reader = DataReader(dp, Topic(dp, f"rt{NS}/planner/trajectory", HybridTrajectory),
                             qos=ros_qos(transient_local=True, depth=10))
    # The client's endpoints, as rmw_cyclonedds makes them (USER_DATA clientid=...;).
    ud = f"clientid=py.{uuid.uuid4().hex[:16]}.{os.getpid()};".encode()
    svc = f"{NS}/planner/plan"
    rq_writer = DataWriter(dp, Topic(dp, f"rq{svc}Request", PlanTrajectoryRequest), qos=ros_qos(user_data=ud))
    rr_reader = DataReader(dp, Topic(dp, f"rr{svc}Reply", PlanTrajectoryResponse), qos=ros_qos(user_data=ud))

    def fail(why):
        emit({"success": None, "error": why}, 1)

    while not (service_ready(rq_writer, rr_reader) and traj_reader.get_matched_publications()):
        if time.monotonic() > t_end:
            fail(f"service {svc} / trajectory topic not matched within {a.timeout} s")
        time.sleep(0.05)

    guid = rq_writer.instance_handle & (2 ** 64 - 1)  # what rmw_cyclonedds puts in the header
    req = dict(task=a.task, preset=a.preset, frequency=a.freq, amplitude=a.amplitude, offset=a.offset,
               duration=a.duration, target_angle=a.target_angle, execute=a.execute)
    rr_ws, rr_cond = waitset(dp, rr_reader)
    tr_ws, tr_cond = waitset(dp, traj_reader)
    trajectories = {}  # plan_id -> HybridTrajectory

    def drain_trajectories():
        for s in traj_reader.take(N=16, condition=tr_cond):
            if isinstance(s, HybridTrajectory):
                trajectories[s.plan_id] = s

    # Send; if no reply within retry_s, send again under a new seq (an earlier reply still counts).
    reply, sent, t_sent = None, set(), 0.0
    while reply is None:
        now = time.monotonic()
        if now > t_end:
            fail(f"no reply within {a.timeout} s ({len(sent)} request(s) sent)")
        if now - t_sent >= a.retry:
            seq = len(sent) + 1
            rq_writer.write(PlanTrajectoryRequest(client_guid=guid, seq=seq, **req))
            sent.add(seq)
            t_sent = now
        rr_ws.wait(duration(milliseconds=50))
        for s in rr_reader.take(N=16, condition=rr_cond):
            # replies go to every client of the service: keep only ours (rmw filters on guid)
            if isinstance(s, PlanTrajectoryResponse) and s.client_guid == guid and s.seq in sent:
                reply = s
                break
        drain_trajectories()
    rtt = time.monotonic() - t_sent

    # The planner publishes the trajectory before it replies; wait for the one with our plan_id.
    if reply.success:
        while reply.plan_id not in trajectories and time.monotonic() < t_end:
            tr_ws.wait(duration(milliseconds=50))
            drain_trajectories()
    tr = trajectories.get(reply.plan_id) if reply.success else None
    n = len(tr.t) if tr else 0
    arrays = [tr.t, tr.theta, tr.theta_dot, tr.tau_pam, tr.u_pam, tr.tau_motor, tr.theta_ref,
              tr.theta_dot_ref] if tr else []
    emit({"success": reply.success, "message": reply.message, "plan_id": reply.plan_id,
          "cost": reply.cost, "iterations": reply.iterations, "solve_time": reply.solve_time,
          "n_steps": reply.n_steps, "seq": reply.seq, "requests_sent": len(sent),
          "reply_after_s": round(rtt, 3),
          "trajectory_received": tr is not None, "trajectory_len": n,
          "gains_len": len(tr.feedback_gains) if tr else 0, "dt": tr.dt if tr else None,
          "arrays_same_len": all(len(x) == n for x in arrays),
          "stamp": [tr.header.stamp.sec, tr.header.stamp.nanosec] if tr else None})


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    js = sub.add_parser("joint-states", help="receive rate and decoding of /pe_arm/joint_states")
    js.add_argument("--seconds", type=float, default=4.0, help="measuring window after the first sample")
    js.add_argument("--timeout", type=float, default=15.0, help="wait this long for the first sample")
    js.add_argument("--depth", type=int, default=1000, help="reader history depth (keep last)")
    ht = sub.add_parser("host-ticker", help="reference: a plain 250 Hz sleep loop, no DDS")
    ht.add_argument("--seconds", type=float, default=4.0)
    ht.add_argument("--rate", type=float, default=250.0)
    pl = sub.add_parser("plan", help="call /pe_arm/planner/plan (rmw_cyclonedds mapping)")
    pl.add_argument("--task", default="swing")
    pl.add_argument("--preset", default="")
    pl.add_argument("--freq", type=float, default=0.0)
    pl.add_argument("--amplitude", type=float, default=0.0)
    pl.add_argument("--offset", type=float, default=0.0)
    pl.add_argument("--duration", type=float, default=0.0)
    pl.add_argument("--target-angle", type=float, default=0.0)
    pl.add_argument("--execute", action="store_true")
    pl.add_argument("--retry", type=float, default=3.0, help="resend when no reply after this long")
    pl.add_argument("--timeout", type=float, default=60.0, help="total time allowed")
    a = ap.parse_args()
    {"joint-states": joint_states, "host-ticker": host_ticker, "plan": plan}[a.cmd](a)


if __name__ == "__main__":
    main()
