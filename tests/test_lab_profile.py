"""The lab's DDS profile (autocal lab-profile): one interface, unicast peers, no multicast; clear errors."""

import subprocess
import xml.etree.ElementTree as ET

import pytest

from autocal import lab_profile
from rostest_support import executable, ros_environment

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_the_profile_binds_one_address_and_lists_the_peers():
    root = ET.fromstring(lab_profile.profile_xml("10.1.2.3", ["10.1.2.4", "10.1.2.5", "10.1.2.4"]))
    transport, = root.findall("p:transport_descriptors/p:transport_descriptor", NS)
    assert transport.findtext("p:type", namespaces=NS) == "UDPv4"
    assert [a.text for a in transport.findall("p:interfaceWhiteList/p:address", NS)] == ["10.1.2.3"]
    rtps = root.find("p:participant/p:rtps", NS)
    assert rtps.findtext("p:useBuiltinTransports", namespaces=NS) == "false"
    builtin = rtps.find("p:builtin", NS)
    assert [a.text for a in builtin.findall("p:metatrafficUnicastLocatorList/p:locator/p:udpv4/p:address", NS)] \
        == ["10.1.2.3"]
    # Each peer once, its own address first; no multicast locator anywhere.
    assert [a.text for a in builtin.findall("p:initialPeersList/p:locator/p:udpv4/p:address", NS)] \
        == ["10.1.2.3", "10.1.2.4", "10.1.2.5"]
    assert not root.findall(".//p:metatrafficMulticastLocatorList", NS)
    assert not root.findall(".//p:multicastLocatorList", NS)


def test_an_interface_is_read_by_its_name():
    assert lab_profile.interface_address("lo") == "127.0.0.1"


@pytest.mark.parametrize("name, expected", [("no_such_if0", "no IPv4 address on it"),
                                            ("x" * 16, "not an interface name"), ("", "not an interface name")])
def test_a_bad_interface_is_named(name, expected):
    with pytest.raises(lab_profile.LabProfileError, match=expected):
        lab_profile.interface_address(name)


@pytest.mark.parametrize("peer", ["10.1.2", "host.example", "::1", "10.1.2.300"])
def test_a_bad_peer_is_named(peer):
    with pytest.raises(lab_profile.LabProfileError, match=r"--peer .*not an IPv4 address"):
        lab_profile.profile_xml("10.1.2.3", [peer])


def test_the_command_writes_the_profile_and_refuses_a_bad_interface(tmp_path):
    out = tmp_path / "lab.xml"
    done = subprocess.run([str(executable("autocal")), "lab-profile", "--interface", "lo", "--peer", "127.0.0.1",
                           "--out", str(out)], env=ros_environment(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert f"AUTOCAL_DDS_PROFILE={out}" in done.stdout
    ET.parse(out)
    bad = subprocess.run([str(executable("autocal")), "lab-profile", "--interface", "no_such_if0"],
                         env=ros_environment(), capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert bad.returncode == 2 and "--interface no_such_if0: no IPv4 address" in bad.stderr, bad.stderr
    assert not (tmp_path / "fastdds_lab.xml").exists()
