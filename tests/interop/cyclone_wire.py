"""What the Cyclone DDS peers share: ROS 2's QoS and service conventions as rmw_cyclonedds_cpp
puts them on the wire, and the one-JSON-line output.

Import it only after the script's network guard (lo_only.enter, or xhost_peer.py's own) has
set CYCLONEDDS_URI: the first participant reads it.
"""
import json
import math
import os
import sys
import time
import uuid
import gc

from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

ANY = SampleState.NotRead | ViewState.Any | InstanceState.Any


def ros_qos(transient_local=False, depth=10, user_data=b""):
    """What rmw_cyclonedds_cpp makes of a reliable ROS QoS profile (XCDR1 pinned)."""
    pol = [Policy.Reliability.Reliable(duration(milliseconds=100)),
           Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
           Policy.History.KeepLast(depth),
           Policy.DataRepresentation(use_cdrv0_representation=True)]
    if transient_local:
        pol.append(Policy.DurabilityService(cleanup_delay=0, history=Policy.History.KeepLast(depth),
                                            max_samples=-1, max_instances=-1,
                                            max_samples_per_instance=-1))
    if user_data:
        pol.append(Policy.Userdata(user_data))
    return Qos(*pol)


def participant():
    return DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID") or 0))


def close(dp):
    """Delete the participant and (in Cyclone) everything in it now, not at garbage collection."""
    dp.__del__()
    gc.collect()


def waitset(dp, reader):
    cond = ReadCondition(reader, ANY)
    ws = WaitSet(dp)
    ws.attach(cond)
    return ws, cond


def emit(obj, code=0):
    print(json.dumps(obj), flush=True)
    sys.exit(code)


def percentile(xs, p):
    """Nearest-rank percentile of xs (None when empty)."""
    if not xs:
        return None
    s = sorted(xs)
    return s[max(0, math.ceil(p / 100 * len(s)) - 1)]


def user_data(entity_qos):
    """rmw-style USER_DATA 'k=v;...' of a discovered endpoint, as a dict."""
    try:
        raw = entity_qos[Policy.Userdata].data.decode(errors="replace")
    except Exception:  # noqa: BLE001  no USER_DATA
        return {}
    return dict(kv.split("=", 1) for kv in raw.split(";") if "=" in kv)


def service_ready(rq_writer, rr_reader):
    """rmw_cyclonedds' rule: a matched request reader and reply writer; if the service
    endpoints carry serviceid=, they must carry the same one."""
    subs = [rq_writer.get_matched_subscription_data(h) for h in rq_writer.get_matched_subscriptions()]
    pubs = [rr_reader.get_matched_publication_data(h) for h in rr_reader.get_matched_publications()]
    subs, pubs = [d for d in subs if d], [d for d in pubs if d]
    if not subs or not pubs:
        return False
    ids = {user_data(d.qos).get("serviceid") for d in subs}
    return any(user_data(d.qos).get("serviceid") in ids for d in pubs)


class ServiceClient:
    """A client of the node's service `name` with rmw_cyclonedds' endpoints (request and reply
    types Req, Resp). `cyclone`: the rmw_cyclonedds framing (a {client_guid, seq} header,
    replies filtered on it); else the Enhanced one (no header: as the only client, any reply on
    the reply topic answers the one outstanding request)."""

    def __init__(self, dp, node, name, Req, Resp, cyclone):
        self.name, self.cyclone = name, cyclone
        self.Req, self.Resp = Req, Resp
        ud = f"clientid=py.{uuid.uuid4().hex[:16]}.{os.getpid()};".encode()
        self.rq = DataWriter(dp, Topic(dp, f"rq{node}/{name}Request", Req), qos=ros_qos(user_data=ud))
        self.rr = DataReader(dp, Topic(dp, f"rr{node}/{name}Reply", Resp), qos=ros_qos(user_data=ud))
        self.guid = self.rq.instance_handle & (2 ** 64 - 1)  # what rmw_cyclonedds puts in the header
        self.ws, self.cond = waitset(dp, self.rr)
        self.seq = 0
        self.sent = 0
        self.resends = 0

    def ready(self):
        return service_ready(self.rq, self.rr)

    def matched(self):
        """(request writer matched a reader, reply reader matched a writer): matched status."""
        return (self.rq.get_publication_matched_status().current_count > 0,
                self.rr.get_subscription_matched_status().current_count > 0)

    def call(self, timeout, retry=None, **fields):
        """(reply or None, seconds from the first send to the reply). With `retry`, the request
        is resent after that many seconds of silence (counted in .resends); an earlier attempt's
        reply counts."""
        self.rr.take(N=64, condition=self.cond)  # no stale reply answers this call
        seqs, t_sent = set(), -1e9
        t_first = time.monotonic()
        t_end = t_first + timeout
        while True:
            now = time.monotonic()
            if now >= t_end:
                return None, None
            if not seqs or (retry is not None and now - t_sent >= retry):
                self.seq += 1
                head = dict(client_guid=self.guid, seq=self.seq) if self.cyclone else {}
                self.rq.write(self.Req(**head, **fields))
                self.resends += bool(seqs)
                seqs.add(self.seq)
                self.sent += 1
                t_sent = now
            self.ws.wait(duration(milliseconds=min(50, max(1, int((t_end - now) * 1e3)))))
            for s in self.rr.take(N=16, condition=self.cond):
                if not isinstance(s, self.Resp):
                    continue
                # rmw filters replies on the header; with no header we are the only client
                if not self.cyclone or (s.client_guid == self.guid and s.seq in seqs):
                    return s, time.monotonic() - t_first


def missing_steps(stamps, period_ns):
    """Steps of period_ns missing between the first and the last of the header stamps."""
    steps = sorted({round(s / period_ns) for s in stamps})
    return steps[-1] - steps[0] + 1 - len(steps) if steps else 0


def tick(seconds, period, gap_over=2.0):
    """No DDS: a plain loop at `period` with tokio's MissedTickBehavior::Skip rule (a tick whose
    deadline has passed is dropped). Run next to the nodes, it shows what this host's scheduling
    allows at all, which tells a slow node from a stalling machine. Returns {"rate_hz",
    "stalls_over_20ms" (ticks over 20 ms late), "gaps": [[wall_time, gap_ms], ...] (intervals
    between two ticks longer than gap_over periods; wall_time: time.time() at the tick before)}."""
    t0, k, ticks, stalls, gaps = time.monotonic(), 0, 0, 0, []
    last, last_wall = t0, time.time()
    while True:
        k += 1
        time.sleep(max(0.0, t0 + k * period - time.monotonic()))
        now = time.monotonic()
        if now - t0 > seconds:
            break
        ticks += 1
        late = now - (t0 + k * period)
        stalls += late > 0.02
        if now - last > gap_over * period:
            gaps.append([round(last_wall, 4), round((now - last) * 1e3, 2)])
        last, last_wall = now, time.time()
        if late >= period:
            k = int((now - t0) / period)  # skip to the next tick still ahead
    return {"rate_hz": round(ticks / seconds, 2), "stalls_over_20ms": stalls, "gaps": gaps}
