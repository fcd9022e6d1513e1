#!/usr/bin/env python3
"""The pure-Python `rosbags` library as an independent rosbag2 peer of the pe_hybrid suite.

  bag_peer.py write BAG --storage mcap|sqlite3 --expect OUT.json
      writes a 2 s run of the suite's topics (250 Hz states and commands, a plan, diagnostics,
      a clock) with our message types registered from msgs/msg/*.msg; OUT.json holds every
      message's values, per topic, in order.
  bag_peer.py check BAG --expect EXP.json [--rename FROM=TO ...] [--storage S] [--min-files N]
      opens BAG with NO types registered beforehand (only what the bag embeds), decodes every
      message and compares the values with EXP.json (topics renamed by --rename first);
      checks metadata version 9, the storage, (--our-layout) `<dir>_<n>.<ext>` file names, and that each
      topic's type hash equals what rosbags computes from the embedded definition.
Prints one JSON line; exit code 0 only if every check passed.
"""
import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

MSGS = Path(__file__).resolve().parents[2] / "msgs" / "msg"
NS = "/pe_arm"
INF = QosTime(sec=9223372036, nsec=854775807)


def qos(transient_local, depth):
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               INF, INF, QosLiveliness.AUTOMATIC, INF, False)


def plain(v):
    """A decoded message as JSON-able values (field names as in the .msg)."""
    if isinstance(v, np.ndarray):
        return [plain(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if hasattr(v, "__dataclass_fields__"):
        return {k: plain(getattr(v, k)) for k in v.__dataclass_fields__ if k != "__msgtype__"}
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    return v


def typestore_with_ours():
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for f in sorted(MSGS.glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"pe_hybrid_msgs/msg/{f.stem}"))
    ts.register(types)
    return ts


def write(a):
    ts = typestore_with_ours()
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    def hdr(k):
        ns = k * 4_000_000
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="")
    f64 = lambda xs: np.array(xs, dtype=np.float64)  # noqa: E731
    topics = {  # name: (type, qos)
        f"{NS}/joint_states": ("sensor_msgs/msg/JointState", qos(False, 250)),
        f"{NS}/pam/state": ("pe_hybrid_msgs/msg/PamState", qos(False, 250)),
        f"{NS}/pam/pressure_command": ("pe_hybrid_msgs/msg/PressureCommand", qos(False, 250)),
        f"{NS}/motor/torque_command": ("pe_hybrid_msgs/msg/MotorCommand", qos(False, 250)),
        f"{NS}/planner/trajectory": ("pe_hybrid_msgs/msg/HybridTrajectory", qos(True, 1)),
        "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", qos(False, 10)),
    }
    n, t0 = 500, 1_765_000_000_000_000_000
    out = {name: [] for name in topics}
    plugin = StoragePlugin.MCAP if a.storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(a.bag, version=9, storage_plugin=plugin) as w:
        conns = {name: w.add_connection(name, ty, typestore=ts, offered_qos_profiles=[q])
                 for name, (ty, q) in topics.items()}
        def put(name, log_time, msg):
            w.write(conns[name], log_time, ts.serialize_cdr(msg, topics[name][0]))
            out[name].append(plain(msg))
        m = 400
        put(f"{NS}/planner/trajectory", t0, T["pe_hybrid_msgs/msg/HybridTrajectory"](
            header=hdr(10), plan_id=42, dt=0.004, t=f64([k * 0.004 for k in range(m)]),
            theta=f64([math.sin(k / 50) for k in range(m)]), theta_dot=f64([0.5] * m),
            tau_pam=f64([1.5] * m), u_pam=f64([0.0] * m), tau_motor=f64([-0.25] * m),
            theta_ref=f64([math.sin(k / 50) for k in range(m)]), theta_dot_ref=f64([0.0] * m),
            feedback_gains=f64([0.125] * (6 * m)), tracking_start=50, tracking_end=350,
            gentle_motor_limit=30.0, hold_at_end=False))
        for k in range(n):
            lt = t0 + 1_000_000 + k * 4_000_000
            put(f"{NS}/joint_states", lt, T["sensor_msgs/msg/JointState"](
                header=hdr(k), name=["knee"], position=f64([0.001 * k]),
                velocity=f64([math.cos(k / 10)]), effort=f64([k / 7])))
            put(f"{NS}/pam/state", lt + 1, T["pe_hybrid_msgs/msg/PamState"](
                header=hdr(k), pressure=0.3 + k * 1e-4, pressure_command=0.31, force=100.0 + k,
                torque=2.0 + k / 1000, contraction=0.125))
            put(f"{NS}/pam/pressure_command", lt + 2, T["pe_hybrid_msgs/msg/PressureCommand"](
                header=hdr(k), plan_id=42, pressure=0.2 + k * 1e-4, feedforward=0.19,
                correction=k * 1e-5, desired_torque=1.5, saturated=(k % 7 == 0)))
            put(f"{NS}/motor/torque_command", lt + 3, T["pe_hybrid_msgs/msg/MotorCommand"](
                header=hdr(k), plan_id=42, torque=-0.25 + k * 1e-3, feedforward=-0.25,
                feedback=k * 1e-3, mode=1, saturated=False))
            if k % 250 == 0:
                KV, DS = T["diagnostic_msgs/msg/KeyValue"], T["diagnostic_msgs/msg/DiagnosticStatus"]
                put("/diagnostics", lt + 4, T["diagnostic_msgs/msg/DiagnosticArray"](
                    header=hdr(k), status=[DS(level=1, name="/pe_arm/test", message=f"step {k}",
                                              hardware_id="pe_arm", values=[KV(key="k", value=str(k))])]))
    Path(a.expect).write_text(json.dumps(out))
    print(json.dumps({"written": a.bag, "messages": sum(len(v) for v in out.values())}))


def check(a):
    bad = []
    need = lambda c, m: c or bad.append(m)  # noqa: E731
    expect = json.loads(Path(a.expect).read_text())
    rename = dict(r.split("=", 1) for r in a.rename)
    expect = {rename.get(k, k): v for k, v in expect.items()}
    bag = Path(a.bag)
    meta = {}
    try:
        from ruamel.yaml import YAML
        meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except Exception as e:  # noqa: BLE001
        bad.append(f"metadata.yaml: {e}")
    if meta:
        need(meta.get("version") == 9, f"metadata version {meta.get('version')}")
        if a.storage:
            need(meta.get("storage_identifier") == a.storage, f"storage {meta.get('storage_identifier')}")
        ext = {"mcap": "mcap", "sqlite3": "db3"}.get(meta.get("storage_identifier"), "?")
        paths = meta.get("relative_file_paths", [])
        if a.our_layout:
            need(paths == [f"{bag.name}_{i}.{ext}" for i in range(len(paths))], f"file names {paths}")
        need(len(paths) >= a.min_files, f"{len(paths)} files, expected at least {a.min_files}")
        need(bool(meta.get("ros_distro")), "no ros_distro")
    got, hashes = {}, {}
    try:
        with AnyReader([bag]) as reader:  # no default_typestore: only the embedded definitions
            for c in reader.connections:
                want = reader.typestore.hash_rihs01(c.msgtype)
                hashes[c.topic] = c.digest == want
                need(c.digest == want, f"{c.topic}: type hash {c.digest} != {want} from its definition")
            for c, _t, raw in reader.messages():
                got.setdefault(c.topic, []).append(plain(reader.deserialize(raw, c.msgtype)))
    except Exception as e:  # noqa: BLE001
        bad.append(f"rosbags could not read the bag: {type(e).__name__}: {e}")
    counts = {k: len(v) for k, v in got.items()}
    for topic, msgs in expect.items():
        have = got.get(topic, [])
        need(len(have) == len(msgs), f"{topic}: {len(have)} messages, published {len(msgs)}")
        diff = next((i for i, (x, y) in enumerate(zip(have, msgs)) if x != y), None)
        need(diff is None, f"{topic}: message {diff} decodes to {have[diff] if diff is not None else ''}"
                           f" but {msgs[diff] if diff is not None else ''} was published")
    print(json.dumps({"bag": str(bag), "counts": counts, "hash_ok": hashes, "failures": bad}))
    sys.exit(1 if bad else 0)


def soak(a):
    """Counts per topic, and gaps: the 250 Hz streams carry plant-step stamps (4 ms), so a
    message lost between two recorded ones shows as a missing step."""
    stamps = {}
    with AnyReader([Path(a.bag)]) as reader:
        for c, _t, raw in reader.messages():
            m = reader.deserialize(raw, c.msgtype)
            if hasattr(m, "header"):
                stamps.setdefault(c.topic, []).append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            else:
                stamps.setdefault(c.topic, []).append(None)
    out = {}
    for topic, s in stamps.items():
        steps = sorted({round(x / 4_000_000) for x in s if x is not None})
        out[topic] = {"count": len(s), "distinct_steps": len(steps),
                      "missing_steps": (steps[-1] - steps[0] + 1 - len(steps)) if steps else 0,
                      "first_step": steps[0] if steps else None, "last_step": steps[-1] if steps else None}
    print(json.dumps(out))


def main():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("bag")
    w.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    w.add_argument("--expect", required=True)
    c = sub.add_parser("check")
    c.add_argument("bag")
    c.add_argument("--expect", required=True)
    c.add_argument("--rename", action="append", default=[])
    c.add_argument("--storage", default="")
    c.add_argument("--min-files", type=int, default=1)
    c.add_argument("--our-layout", action="store_true", help="files named <dir>_<n>.<ext>, as ros2 bag names them")
    s = sub.add_parser("soak")
    s.add_argument("bag")
    a = p.parse_args()
    {"write": write, "check": check, "soak": soak}[a.cmd](a)


if __name__ == "__main__":
    main()
