"""The loopback-only guard of the Cyclone DDS peers: import it, and call `enter`, before
anything imports cyclonedds.

`enter(script)` refuses to run outside a network namespace that has no interface but lo, and
(unless CYCLONEDDS_URI is set) configures Cyclone DDS for 127.0.0.1 only: unicast discovery,
no multicast. xhost_peer.py has its own guard, for the two test hosts.
"""
import os
import socket
import sys

LOOPBACK_URI = """<CycloneDDS><Domain id="any">
  <General><Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
    <AllowMulticast>false</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
    <Peers><Peer address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"""


def enter(script):
    if sorted(n for _, n in socket.if_nameindex()) != ["lo"]:  # the netns's view, unlike /sys
        sys.exit(f"{script}: refusing to run outside a network namespace with only lo "
                 "(use: unshare -n bash -c 'ip link set lo up; ...')")
    os.environ.setdefault("CYCLONEDDS_URI", LOOPBACK_URI)
