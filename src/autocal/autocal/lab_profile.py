"""The lab's Fast DDS profile: unicast discovery over a peer list on one named interface, no multicast.

The loopback profile (config/fastdds_localhost.xml) keeps a rig on one machine. In a lab the rig's nodes
and the operator's commands run on different machines: every participant binds one interface (its IPv4
address, read from the interface's name when the profile is written), announces itself to the listed
peers by unicast, and never joins a multicast group. Discovery timing (lease, announcements) is the
loopback profile's: a client that vanishes still leaves the graph within 0.7 s, so the table stops an
unattended goal within 1 s across machines too. Chosen for every node by AUTOCAL_DDS_PROFILE (docs/lab.md).
"""

import fcntl
import ipaddress
import socket
import struct

_SIOCGIFADDR = 0x8915  # Linux ioctl: an interface's IPv4 address


class LabProfileError(ValueError):
    """An interface or peer the profile cannot use; the message names it."""


def interface_address(name):
    """The IPv4 address of the network interface called `name` (as `ip addr` lists it)."""
    if not name or len(name.encode()) > 15 or "/" in name:
        raise LabProfileError(f"--interface {name!r}: not an interface name (at most 15 characters, as `ip link` "
                              f"lists them)")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            answer = fcntl.ioctl(sock.fileno(), _SIOCGIFADDR, struct.pack("256s", name.encode()))
        except OSError as exc:
            raise LabProfileError(f"--interface {name}: no IPv4 address on it ({exc.strerror}); "
                                  f"`ip -4 addr` lists the interfaces that have one") from None
    return socket.inet_ntoa(answer[20:24])


def _ipv4(text, what):
    try:
        return str(ipaddress.IPv4Address(text))
    except ValueError:
        raise LabProfileError(f"{what} {text!r}: not an IPv4 address (a.b.c.d)") from None


def _locator(address, indent):
    pad = " " * indent
    return (f"{pad}<locator>\n{pad}  <udpv4>\n{pad}    <address>{address}</address>\n"
            f"{pad}  </udpv4>\n{pad}</locator>\n")


def profile_xml(address, peers=()):
    """The profile's XML for a participant bound to `address` that discovers the `peers` (IPv4 addresses)."""
    address = _ipv4(address, "interface address")
    peers = [_ipv4(p, "--peer") for p in peers]
    # Its own address too: the participants of one machine find each other through the interface as well.
    initial = "".join(_locator(a, 10) for a in dict.fromkeys([address, *peers]))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- autocal lab profile (autocal lab-profile): every socket on {address}, unicast discovery of the
     listed peers, no multicast, no shared memory (traffic between machines takes the network). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>autocal_udp_lab</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>{address}</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="autocal_lab" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>autocal_udp_lab</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
{_locator(address, 10)}        </metatrafficUnicastLocatorList>
        <initialPeersList>
{initial}        </initialPeersList>
        <discovery_config>
          <initialAnnouncements>
            <count>20</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseDuration><sec>0</sec><nanosec>700000000</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>150000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
      <participantID>-1</participantID>
    </rtps>
  </participant>
</profiles>
"""
