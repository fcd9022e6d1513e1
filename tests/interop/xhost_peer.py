"""An independent ROS 2 wire peer for the pe_hybrid nodes across two hosts (two test network
namespaces joined by a veth pair), built on Eclipse Cyclone DDS (Python).

  xhost_peer.py params --node /pe_arm/plant_bridge --mapping cyclone|enhanced [--set KEY=VALUE ...]
      What `ros2 param dump` / `describe` / `set` do against the node's parameter services:
      ~/list_parameters (no prefixes, depth 0 = recursive), ~/get_parameters (all names),
      ~/get_parameter_types, ~/describe_parameters (all names); then per --set, ~/set_parameters
      with VALUE typed like the current value (double, integer, bool, string; a name the node
      does not list is typed from VALUE's spelling), and ~/get_parameters of it again.
      Each call waits up to --timeout for its reply and is resent (counted in "resends") after
      --retry s of silence. Prints {"node", "mapping", "names", "n_names", "got", "types",
      "described", "set": [{"name", "value", "successful", "reason", "read_back"}], "resends",
      "mismatched" (names whose type differs between the three answers, or whose descriptor
      names another parameter), "error"}.
  xhost_peer.py clients --count 50 --node N --service list_parameters --mapping M [--timeout 5]
      COUNT times in a row a brand-new DomainParticipant (a new GUID prefix) waits until its
      request writer and reply reader have matched the server (publication / subscription
      matched status, up to --match-timeout s), sends ONE request (never resent), waits up to
      --timeout for the reply and deletes the participant: is a server's first reply to each
      new client delivered? Prints {"count", "answered_first", "unanswered": [indices],
      "never_matched": [indices], "never_matched_endpoints": [[index, "request_writer" |
      "reply_reader" | "both"], ...], "rtt_ms_p50", "rtt_ms_p99", "rtt_ms_max", "match_s_p50"}.
  xhost_peer.py rtt --node N --service list_parameters --mapping M [--count 500]
      One participant; after one untimed warm-up call, COUNT sequential calls, each sent once.
      Prints {"count", "rtt_us_p50", "rtt_us_p99", "rtt_us_max", "unanswered"}.
  xhost_peer.py late-subscriber --topic /pe_arm/joint_states [--seconds 10]
      Joins a sensor_msgs/JointState topic as rclpy's default subscription does (reliable,
      volatile, keep last 10) and counts for --seconds after the first sample. Prints
      {"join_wall_time" (time.time() when the reader was created), "matched_wall_time",
      "first_sample_wall_time", "samples", "rate_hz", "max_gap_ms", "stamps_missing" (steps of
      --period-ms missing between the first and the last header stamp)}.
  xhost_peer.py host-ticker --seconds S [--period-ms 4]
      No DDS: a plain sleep loop at 250 Hz (a tick whose deadline has passed is skipped).
      Prints {"rate_hz", "gaps": [[wall_time, gap_ms], ...]}, one entry per interval between
      two ticks longer than --gap-over periods (default 2; wall_time: time.time() at the tick
      before it).

  xhost_peer.py type-hashes --topics /pe_arm/joint_states=sensor_msgs/msg/JointState,... [--timeout 15]
      Subscribes each TOPIC=TYPE until a writer matches, then compares that writer's USER_DATA
      `typehash=RIHS01_...;` (from its discovery data) with the hash the rosbags library
      computes for TYPE (ROS 2 Jazzy's type store; pe_hybrid_msgs types are registered from
      msgs/msg/*.msg). Prints {"topics": {topic: {"type", "announced",
      "expected"}}, "missing": [topics without a writer]}.
  xhost_peer.py late-reply-reader --node N --service get_state [--count 10] [--delay-ms 20]
      The race a new client can lose, made certain: COUNT times, a new participant creates only
      its request writer, waits until it matches the server, sends one request, and only
      DELAY ms later creates its reply reader (rmw_cyclonedds framing). A server that replies
      before that reader is discovered loses the reply (volatile); one that waits for it, as
      rmw_cyclonedds and rmw_fastrtps do, does not. Prints {"count", "answered", "unanswered":
      [indices]}.
  xhost_peer.py seq-server --node /xfix [--count 3] [--timeout 20]
      Serves NODE/get_state (lifecycle_msgs/GetState) in the rmw_cyclonedds framing, as a
      Cyclone DDS server reads its header: the client's sequence numbers as one int64. Answers
      COUNT requests and prints {"seqs": [...], "client_guids": [...]}.

--service (clients, rtt) is one of the node's parameter services (list_parameters,
get_parameters, get_parameter_types, describe_parameters, set_parameters: empty requests but
list_parameters') or a read-only lifecycle one (get_state, get_available_states,
get_available_transitions, get_transition_graph).
--mapping cyclone frames requests and replies as rmw_cyclonedds_cpp does (the header
{client_guid = the request writer's instance handle, truncated to 64 bits; seq from 1}, replies
filtered on it); --mapping enhanced as rmw_fastrtps_cpp does (ros2-client's Enhanced): no
header, so this peer takes any reply on its reply reader as the answer to its one outstanding
request (a late reply to a resent request could answer the next call to the same service:
resends are counted for that reason).

One JSON line goes to stdout; the exit code is 0 when every call was answered (params, rtt),
every client answered (clients), a sample arrived (late-subscriber), 1 otherwise (the caller
judges the content).

Network, from the environment, set before any DDS entity exists:
  PE_PEER_ADDRESS  this host's address (e.g. 192.0.2.1): Cyclone uses that interface only,
                   with multicast (SPDP on the veth) and
  PE_PEER_PEERS    comma-separated peer addresses (e.g. 192.0.2.2) for unicast discovery too;
  neither set: loopback only, as peer.py (127.0.0.1, no multicast; CYCLONEDDS_URI, if set, wins).
  Domain: ROS_DOMAIN_ID.
Guard: the peer refuses to run unless every address of every interface in its network
namespace is loopback or inside 192.0.2.0/24 (TEST-NET-1; an IPv6 link-local address is
accepted only on an interface that also has a 192.0.2.0/24 one: the veth), and unless
PE_PEER_ADDRESS and PE_PEER_PEERS are in 192.0.2.0/24 too, so it can never reach a real
network. (What the peers share is in cyclone_wire.py.)
"""
import argparse
import ipaddress
import os
import socket
import subprocess
import sys
import time
import uuid

# --- test-network guard and Cyclone configuration (before any DDS entity exists) ----------
TEST_NET = ipaddress.ip_network("192.0.2.0/24")


def _refuse(why):
    sys.exit(f"xhost_peer.py: refusing to run: {why} (run it in a test network namespace with "
             "only lo and a veth in 192.0.2.0/24, or: unshare -n bash -c 'ip link set lo up; ...')")


def _namespace_addresses():
    """{interface: [address, ...]} of this network namespace, from `ip -o addr`."""
    try:
        r = subprocess.run(["ip", "-o", "addr", "show"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired) as e:
        _refuse(f"cannot list the interface addresses ({e})")
    if r.returncode != 0:
        _refuse(f"`ip -o addr show` failed: {r.stderr.strip()}")
    out = {}
    for line in r.stdout.splitlines():
        # "3: veth0    inet 192.0.2.1/24 brd 192.0.2.255 scope global veth0\       valid_lft ..."
        parts = line.split()
        if len(parts) < 4:
            continue
        name = parts[1].rstrip(":").split("@")[0]
        if parts[2] not in ("inet", "inet6"):
            _refuse(f"unexpected address family {parts[2]!r} on {name}")
        addrs = [parts[3]] + ([parts[5]] if len(parts) > 5 and parts[4] == "peer" else [])
        try:
            out.setdefault(name, []).extend(ipaddress.ip_interface(x).ip for x in addrs)
        except ValueError:
            _refuse(f"cannot parse the address line {line!r}")
    return out


def _guard():
    names = {n for _, n in socket.if_nameindex()}  # the netns's view, unlike /sys
    addrs = _namespace_addresses()
    if set(addrs) - names:
        _refuse(f"`ip` lists interfaces {sorted(set(addrs) - names)} this process does not see")
    for name, ips in sorted(addrs.items()):
        on_test_net = any(ip.version == 4 and ip in TEST_NET for ip in ips)
        for ip in ips:
            if not (ip.is_loopback or (ip.version == 4 and ip in TEST_NET)
                    or (ip.version == 6 and ip.is_link_local and on_test_net)):
                _refuse(f"interface {name} has address {ip}, neither loopback nor in {TEST_NET}")
    return {ip for ips in addrs.values() for ip in ips}


def _test_address(text, what):
    try:
        ip = ipaddress.ip_address(text.strip())
    except ValueError:
        _refuse(f"{what} {text!r} is not an IP address")
    if ip.version != 4 or ip not in TEST_NET:
        _refuse(f"{what} {ip} is not in {TEST_NET}")
    return ip


_ours = _guard()
ADDRESS = os.environ.get("PE_PEER_ADDRESS", "").strip()
if ADDRESS:
    _ip = _test_address(ADDRESS, "PE_PEER_ADDRESS")
    if _ip not in _ours:
        _refuse(f"PE_PEER_ADDRESS {_ip} is not an address of this network namespace")
    PEERS = [str(_test_address(p, "PE_PEER_PEERS entry"))
             for p in os.environ.get("PE_PEER_PEERS", "").split(",") if p.strip()]
    os.environ["CYCLONEDDS_URI"] = f"""<CycloneDDS><Domain id="any">
  <General><Interfaces><NetworkInterface address="{_ip}" multicast="true"/></Interfaces>
    <AllowMulticast>true</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
    <Peers>{''.join(f'<Peer address="{p}"/>' for p in PEERS)}</Peers></Discovery>
</Domain></CycloneDDS>"""
else:
    os.environ.setdefault("CYCLONEDDS_URI", """<CycloneDDS><Domain id="any">
  <General><Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
    <AllowMulticast>false</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
    <Peers><Peer address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>""")

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from cyclone_wire import (ServiceClient, close, emit, missing_steps, participant,  # noqa: E402
                          percentile, ros_qos, tick, user_data, waitset)
import lifecycle_types  # noqa: E402
import rcl_types  # noqa: E402
from rcl_types import Parameter, ParameterType, from_value, to_value  # noqa: E402
from ros2_types import JointState  # noqa: E402

LIFECYCLE_QUERIES = ["get_state", "get_available_states", "get_available_transitions",
                     "get_transition_graph"]
SERVICE_CHOICES = list(rcl_types.SERVICES) + LIFECYCLE_QUERIES


# --- services --------------------------------------------------------------------------------

def service_types(srv, cyclone):
    if srv in LIFECYCLE_QUERIES:
        return lifecycle_types.service_types(srv, cyclone)
    return rcl_types.service_types(srv, cyclone)


def default_request(srv):
    """The fields of the request `clients` and `rtt` send: list everything, ask for nothing."""
    return dict(prefixes=[], depth=rcl_types.DEPTH_RECURSIVE) if srv == "list_parameters" else {}


def Service(dp, node, name, cyclone):
    """A client of one of the node's parameter or lifecycle services."""
    return ServiceClient(dp, node, name, *service_types(name, cyclone), cyclone)


def wait_matched(svc, timeout):
    """Seconds until both endpoints matched, or (None, which never matched)."""
    t0 = time.monotonic()
    while True:
        w, r = svc.matched()
        if w and r:
            return time.monotonic() - t0, None
        if time.monotonic() - t0 > timeout:
            return None, "both" if not (w or r) else ("request_writer" if not w else "reply_reader")
        time.sleep(0.005)


# --- params -----------------------------------------------------------------------------------

PARAM_SERVICES = ["list_parameters", "get_parameters", "get_parameter_types", "describe_parameters",
                  "set_parameters"]
TRUE, FALSE = ("true", "yes", "on"), ("false", "no", "off")


def typed(ptype, text):
    """(ptype, value) for the command-line VALUE: typed like the current value, or, when the node
    has none, from the spelling (bool, integer, double, else string). Raises ValueError."""
    if ptype == ParameterType.PARAMETER_NOT_SET:
        low = text.strip().lower()
        if low in TRUE + FALSE:
            return ParameterType.PARAMETER_BOOL, low in TRUE
        for t, conv in ((ParameterType.PARAMETER_INTEGER, int), (ParameterType.PARAMETER_DOUBLE, float)):
            try:
                return t, conv(text)
            except ValueError:
                pass
        return ParameterType.PARAMETER_STRING, text
    if ptype == ParameterType.PARAMETER_DOUBLE:
        return ptype, float(text)
    if ptype == ParameterType.PARAMETER_INTEGER:
        return ptype, int(text)
    if ptype == ParameterType.PARAMETER_BOOL:
        low = text.strip().lower()
        if low not in TRUE + FALSE:
            raise ValueError(f"not a bool: {text!r}")
        return ptype, low in TRUE
    if ptype == ParameterType.PARAMETER_STRING:
        return ptype, text
    raise ValueError(f"a {rcl_types.TYPE_NAME.get(ptype, ptype)} parameter is not settable here")


def params(a):
    node, cyclone = a.node.rstrip("/"), a.mapping == "cyclone"
    out = {"node": node, "mapping": a.mapping, "names": None, "n_names": None, "got": None,
           "types": None, "described": None, "mismatched": None, "set": [], "resends": 0,
           "error": None}
    sets = []
    for kv in a.set or []:
        key, eq, value = kv.partition("=")
        if not eq or not key:
            emit(dict(out, error=f"--set {kv!r}: not KEY=VALUE"), 2)
        sets.append((key, value))

    dp = participant()
    srv = {n: Service(dp, node, n, cyclone) for n in PARAM_SERVICES}

    def finish(error=None):
        out["resends"] = sum(s.resends for s in srv.values())
        out["error"] = error
        emit(out, 1 if error else 0)

    t_end = time.monotonic() + a.match_timeout
    while not all(all(s.matched()) for s in srv.values()):
        if time.monotonic() > t_end:
            finish(f"not matched within {a.match_timeout} s: "
                   f"{[n for n, s in srv.items() if not all(s.matched())]}")
        time.sleep(0.02)

    def query(name, **fields):
        r, _ = srv[name].call(a.timeout, retry=a.retry, **fields)
        if r is None:
            finish(f"no reply from {node}/{name} within {a.timeout} s")
        return r

    names = list(query("list_parameters", prefixes=[], depth=rcl_types.DEPTH_RECURSIVE).result.names)
    out["names"], out["n_names"] = names, len(names)
    values = list(query("get_parameters", names=names).values)
    out["got"] = len(values)
    types = list(query("get_parameter_types", names=names).types)
    out["types"] = len(types)
    descriptors = list(query("describe_parameters", names=names).descriptors)
    out["described"] = len(descriptors)
    out["mismatched"] = [n for n, v, t, d in zip(names, values, types, descriptors)
                         if not (v.type == t == d.type and d.name == n)]

    current = dict(zip(names, values))
    for key, text in sets:
        rec = {"name": key, "value": text, "successful": None, "reason": None, "read_back": None}
        out["set"].append(rec)
        v = current.get(key)
        if v is None:  # not listed: what does the node say about it?
            got = list(query("get_parameters", names=[key]).values)
            v = got[0] if got else rcl_types.ParameterValue()
        try:
            ptype, x = typed(v.type, text)
        except ValueError as e:
            rec["reason"] = f"not sent: {e}"
            finish(f"--set {key}={text}: {e}")
        rec["value"] = x
        results = list(query("set_parameters", parameters=[Parameter(key, from_value(ptype, x))]).results)
        if results:
            rec["successful"], rec["reason"] = results[0].successful, results[0].reason
        back = list(query("get_parameters", names=[key]).values)
        rec["read_back"] = to_value(back[0]) if back else None
    finish()


# --- clients, rtt -----------------------------------------------------------------------------

def clients(a):
    node, cyclone = a.node.rstrip("/"), a.mapping == "cyclone"
    req = default_request(a.service)
    unanswered, never, which, rtts, match_s = [], [], [], [], []
    for i in range(a.count):
        dp = participant()
        svc = Service(dp, node, a.service, cyclone)
        m, missing = wait_matched(svc, a.match_timeout)
        if m is None:
            never.append(i)
            which.append([i, missing])
        else:
            match_s.append(m)
            r, rtt = svc.call(a.timeout, **req)  # sent once
            if r is None:
                unanswered.append(i)
            else:
                rtts.append(rtt)
        del svc
        close(dp)

    def ms(x):
        return None if x is None else round(x * 1e3, 2)

    answered = a.count - len(unanswered) - len(never)
    emit({"count": a.count, "answered_first": answered, "unanswered": unanswered,
          "never_matched": never, "never_matched_endpoints": which,
          "rtt_ms_p50": ms(percentile(rtts, 50)), "rtt_ms_p99": ms(percentile(rtts, 99)),
          "rtt_ms_max": ms(max(rtts, default=None)),
          "match_s_p50": None if not match_s else round(percentile(match_s, 50), 3)},
         0 if answered == a.count else 1)


def rtt(a):
    node, cyclone = a.node.rstrip("/"), a.mapping == "cyclone"
    req = default_request(a.service)
    dp = participant()
    svc = Service(dp, node, a.service, cyclone)
    out = {"count": a.count, "rtt_us_p50": None, "rtt_us_p99": None, "rtt_us_max": None,
           "unanswered": None}
    if wait_matched(svc, a.match_timeout)[0] is None:
        emit(dict(out, error=f"{node}/{a.service} not matched within {a.match_timeout} s"), 1)
    if svc.call(a.timeout, retry=a.retry, **req)[0] is None:  # warm-up, untimed
        emit(dict(out, error=f"no reply from {node}/{a.service} to the warm-up call"), 1)
    times, lost = [], 0
    for _ in range(a.count):
        r, t = svc.call(a.timeout, **req)
        if r is None:
            lost += 1
        else:
            times.append(t * 1e6)
    out.update(rtt_us_p50=round(percentile(times, 50), 1) if times else None,
               rtt_us_p99=round(percentile(times, 99), 1) if times else None,
               rtt_us_max=round(max(times), 1) if times else None, unanswered=lost)
    emit(out, 0 if lost == 0 else 1)


# --- late-subscriber --------------------------------------------------------------------------

def late_subscriber(a):
    dp = participant()
    topic = Topic(dp, "rt" + a.topic if a.topic.startswith("/") else "rt/" + a.topic, JointState)
    reader = DataReader(dp, topic, qos=ros_qos(depth=a.depth))
    join = time.time()
    ws, cond = waitset(dp, reader)
    matched, first, arrivals, stamps = None, None, [], []
    first_deadline, t_end = time.monotonic() + a.timeout, None
    while True:
        now = time.monotonic()
        if matched is None and reader.get_subscription_matched_status().current_count > 0:
            matched = time.time()
        if t_end is None and now > first_deadline:
            break
        if t_end is not None and now >= t_end:
            break
        ws.wait(duration(milliseconds=5))
        for s in reader.take(N=256, condition=cond):
            if not isinstance(s, JointState):
                continue
            t = time.monotonic()
            if t_end is None:
                first, t_end = time.time(), t + a.seconds  # the window starts at the first sample
            elif t > t_end:
                continue
            arrivals.append(t)
            stamps.append(s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec)
    gaps = [b - a_ for a_, b in zip(arrivals, arrivals[1:])]
    out = {"join_wall_time": join, "matched_wall_time": matched, "first_sample_wall_time": first,
           "samples": len(arrivals),
           "rate_hz": round((len(arrivals) - 1) / (arrivals[-1] - arrivals[0]), 2)
           if len(arrivals) > 1 and arrivals[-1] > arrivals[0] else 0.0,
           "max_gap_ms": round(max(gaps, default=0) * 1e3, 1),
           "stamps_missing": missing_steps(stamps, round(a.period_ms * 1e6))}
    if not arrivals:
        out["error"] = f"no sample within {a.timeout} s" + ("" if matched else " (never matched)")
    emit(out, 0 if arrivals else 1)


# --- host-ticker ------------------------------------------------------------------------------

def host_ticker(a):
    """No DDS: a plain loop beside the nodes (cyclone_wire.tick)."""
    t = tick(a.seconds, a.period_ms * 1e-3, a.gap_over)
    emit({"rate_hz": t["rate_hz"], "gaps": t["gaps"]})


# --- type-hashes ------------------------------------------------------------------------------

def _expected_hashes():
    """Type name (pkg/msg/Name) -> RIHS01, from rosbags (Jazzy), with pe_hybrid_msgs added."""
    from pathlib import Path
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    store = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = Path(__file__).resolve().parents[2] / "msgs" / "msg"
    add = {}
    for f in sorted(msg_dir.glob("*.msg")):
        add.update(get_types_from_msg(f.read_text(), f"pe_hybrid_msgs/msg/{f.stem}"))
    store.register(add)
    return store


def _probe_type(ros_type):
    """An IDL struct with the DDS type name of `ros_type` (pkg/msg/Name) and no members that
    matter: enough for a reader to match the topic's writers (the names must agree) and read
    their discovery data; never used to decode a sample."""
    from dataclasses import dataclass
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.types import uint8
    import types as _types
    pkg, _, name = ros_type.split("/")
    def body(ns):
        ns["__annotations__"] = {"unused": uint8}
        ns["unused"] = 0
    return dataclass(_types.new_class(f"Probe_{pkg}_{name}", (IdlStruct,),
                                      {"typename": f"{pkg}::msg::dds_::{name}_"}, body))


def type_hashes(a):
    """(The built-in DCPSPublication reader of cyclonedds 11's Python binding aborts in take();
    the matched-publication data of a reader of each topic carries the same USER_DATA.)"""
    store = _expected_hashes()
    want = dict(t.split("=", 1) for t in a.topics.split(",") if t)
    dp = participant()
    best_effort = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(1))
    readers = {t: DataReader(dp, Topic(dp, f"rt{t}", _probe_type(ty)), qos=best_effort) for t, ty in want.items()}
    found = {}
    t_end = time.monotonic() + a.timeout
    while time.monotonic() < t_end and len(found) < len(want):
        for t, rd in readers.items():
            if t in found:
                continue
            for h in rd.get_matched_publications():
                d = rd.get_matched_publication_data(h)
                if d is None:
                    continue
                try:
                    expected = store.hash_rihs01(want[t])
                except Exception as e:  # noqa: BLE001  a type rosbags does not know
                    expected = f"unknown to rosbags: {e}"
                found[t] = {"type": want[t], "announced": user_data(d.qos).get("typehash"),
                            "expected": expected}
                break
        time.sleep(0.05)
    close(dp)
    emit({"topics": found, "missing": [t for t in want if t not in found]}, 0 if len(found) == len(want) else 1)


# --- late-reply-reader ----------------------------------------------------------------------

def late_reply_reader(a):
    node = a.node.rstrip("/")
    Req, Resp = service_types(a.service, True)
    unanswered = []
    for i in range(a.count):
        dp = participant()
        ud = f"clientid=py.{uuid.uuid4().hex[:16]}.{os.getpid()};".encode()
        rq = DataWriter(dp, Topic(dp, f"rq{node}/{a.service}Request", Req), qos=ros_qos(user_data=ud))
        t_end = time.monotonic() + 20
        while rq.get_publication_matched_status().current_count == 0 and time.monotonic() < t_end:
            time.sleep(0.005)
        guid = rq.instance_handle & (2 ** 64 - 1)
        rq.write(Req(client_guid=guid, seq=1, **default_request(a.service)))
        time.sleep(a.delay_ms / 1000)
        rr = DataReader(dp, Topic(dp, f"rr{node}/{a.service}Reply", Resp), qos=ros_qos(user_data=ud))
        ws, cond = waitset(dp, rr)
        got = False
        t_end = time.monotonic() + a.timeout
        while not got and time.monotonic() < t_end:
            ws.wait(duration(milliseconds=50))
            got = any(isinstance(r, Resp) and r.client_guid == guid for r in rr.take(N=16, condition=cond))
        if not got:
            unanswered.append(i)
        close(dp)
    emit({"count": a.count, "answered": a.count - len(unanswered), "unanswered": unanswered},
         0 if not unanswered else 1)


# --- seq-server -------------------------------------------------------------------------------

def seq_server(a):
    Req, Resp = lifecycle_types.service_types("get_state", True)
    from lifecycle_types import State
    dp = participant()
    svc = f"{a.node.rstrip('/')}/get_state"
    ud = f"serviceid=py.{uuid.uuid4().hex[:16]};".encode()
    rq = DataReader(dp, Topic(dp, f"rq{svc}Request", Req), qos=ros_qos(user_data=ud))
    rr = DataWriter(dp, Topic(dp, f"rr{svc}Reply", Resp), qos=ros_qos(user_data=ud))
    ws, cond = waitset(dp, rq)
    seqs, guids = [], []
    t_end = time.monotonic() + a.timeout
    while len(seqs) < a.count and time.monotonic() < t_end:
        ws.wait(duration(milliseconds=50))
        for r in rq.take(N=16, condition=cond):
            if not isinstance(r, Req):
                continue
            seqs.append(r.seq)
            guids.append(r.client_guid)
            time.sleep(0.2)  # the client's reply reader is matched by now
            rr.write(Resp(client_guid=r.client_guid, seq=r.seq,
                          current_state=State(id=2, label="inactive")))
    time.sleep(0.5)
    close(dp)
    emit({"seqs": seqs, "client_guids": guids}, 0 if len(seqs) >= a.count else 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)

    def service_args(p, timeout):
        p.add_argument("--node", default="/pe_arm/plant_bridge", help="the node's full name")
        p.add_argument("--mapping", choices=["cyclone", "enhanced"], default="cyclone")
        p.add_argument("--timeout", type=float, default=timeout, help="wait this long for each reply [s]")
        p.add_argument("--match-timeout", type=float, default=20.0,
                       help="wait this long for the endpoints to match the server [s]")

    pa = sub.add_parser("params", help="list, get, types, describe, then set and read back")
    service_args(pa, 10.0)
    pa.add_argument("--set", action="append", metavar="KEY=VALUE", help="set a parameter (repeatable)")
    pa.add_argument("--retry", type=float, default=3.0, help="resend after this long without a reply [s]")
    cl = sub.add_parser("clients", help="COUNT new participants, one request each")
    service_args(cl, 5.0)
    cl.add_argument("--count", type=int, default=50)
    cl.add_argument("--service", choices=SERVICE_CHOICES, default="list_parameters")
    rt = sub.add_parser("rtt", help="round-trip times of sequential calls")
    service_args(rt, 5.0)
    rt.add_argument("--count", type=int, default=500)
    rt.add_argument("--service", choices=SERVICE_CHOICES, default="list_parameters")
    rt.add_argument("--retry", type=float, default=3.0, help="resend the warm-up call after this long [s]")
    ls = sub.add_parser("late-subscriber", help="join a JointState topic late, as rclpy would")
    ls.add_argument("--topic", default="/pe_arm/joint_states")
    ls.add_argument("--seconds", type=float, default=10.0, help="measuring window after the first sample")
    ls.add_argument("--timeout", type=float, default=20.0, help="wait this long for the first sample")
    ls.add_argument("--depth", type=int, default=10, help="reader history depth (keep last)")
    ls.add_argument("--period-ms", type=float, default=4.0, help="the publisher's stamp step")
    ht = sub.add_parser("host-ticker", help="reference: a plain 250 Hz sleep loop, no DDS")
    ht.add_argument("--seconds", type=float, default=4.0)
    ht.add_argument("--period-ms", type=float, default=4.0)
    ht.add_argument("--gap-over", type=float, default=2.0,
                    help="record intervals longer than this many periods (default 2)")
    th = sub.add_parser("type-hashes", help="USER_DATA typehash of each topic's writers")
    th.add_argument("--topics", default="/pe_arm/joint_states=sensor_msgs/msg/JointState")
    th.add_argument("--timeout", type=float, default=15.0)
    lr = sub.add_parser("late-reply-reader", help="request first, reply reader DELAY ms later")
    lr.add_argument("--node", default="/pe_arm/plant_bridge")
    lr.add_argument("--service", choices=SERVICE_CHOICES, default="get_state")
    lr.add_argument("--count", type=int, default=10)
    lr.add_argument("--delay-ms", type=float, default=20.0)
    lr.add_argument("--timeout", type=float, default=3.0, help="wait this long for each reply [s]")
    ss = sub.add_parser("seq-server", help="serve NODE/get_state, recording the request sequence numbers")
    ss.add_argument("--node", default="/xfix")
    ss.add_argument("--count", type=int, default=3)
    ss.add_argument("--timeout", type=float, default=20.0)
    a = ap.parse_args()
    {"late-reply-reader": late_reply_reader, "type-hashes": type_hashes, "seq-server": seq_server, "params": params, "clients": clients, "rtt": rtt, "late-subscriber": late_subscriber,
     "host-ticker": host_ticker}[a.cmd](a)


if __name__ == "__main__":
    main()
