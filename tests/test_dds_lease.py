"""The two discovery leases (autocal_core.dds): serving nodes announce 5 s, everyone else the profile's 0.7 s.

The serving copy of a profile differs from it in the lease alone, so it stays on loopback (the test process
itself runs with it: tests/test_workspace_dds_loopback.py checks its sockets); Fast DDS applies it: a killed
serving participant stays in the graph for about its lease, a killed goal sender leaves within 1 s.
"""

import os
import signal
import sys
import time
import xml.etree.ElementTree as ElementTree

import pytest
from rclpy.node import Node

from autocal.lab_profile import profile_xml
from autocal_core import dds
from rostest_support import DDS_PROFILE, ROOT, ros_environment, wait_for

ECHO_NODE = ROOT / "tests" / "support" / "echo_node.py"
NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def _lease(root, what):
    element = root.find(f".//{NS}discovery_config/{NS}{what}")
    return (int(element.find(f"{NS}sec").text) * 10**9 + int(element.find(f"{NS}nanosec").text)) / 1e9


def _without_lease(root):
    for discovery in root.iter(f"{NS}discovery_config"):
        for what in ("leaseDuration", "leaseAnnouncement"):
            discovery.remove(discovery.find(f"{NS}{what}"))
    return ElementTree.canonicalize(ElementTree.tostring(root), strip_text=True)


@pytest.mark.parametrize("source", ["shipped", "lab"])
def test_the_serving_copy_differs_from_its_profile_in_the_lease_alone(source, tmp_path):
    if source == "shipped":
        profile = DDS_PROFILE
    else:
        profile = tmp_path / "lab.xml"
        profile.write_text(profile_xml("10.9.0.1", ["10.9.0.2"]))
    original = ElementTree.parse(profile).getroot()
    serving = ElementTree.parse(dds.serving_profile(profile)).getroot()
    assert (_lease(original, "leaseDuration"), _lease(original, "leaseAnnouncement")) == (0.7, 0.15)
    assert (_lease(serving, "leaseDuration"), _lease(serving, "leaseAnnouncement")) == (5.0, 0.5)
    assert _without_lease(serving) == _without_lease(original)


def test_only_serving_nodes_get_the_serving_profile():
    env = {"FASTRTPS_DEFAULT_PROFILES_FILE": str(DDS_PROFILE), "FASTDDS_DEFAULT_PROFILES_FILE": str(DDS_PROFILE)}
    for package in ("calib_sequencer", "operator_console", "autocal", "table_goal_sender"):
        assert dds.environment_for(package, env) == env
    served = dds.environment_for("rotary_table", env)
    assert served["FASTRTPS_DEFAULT_PROFILES_FILE"] == served["FASTDDS_DEFAULT_PROFILES_FILE"] \
        == str(dds.serving_profile(DDS_PROFILE)) != str(DDS_PROFILE)
    assert dds.environment_for("rotary_table", {"PATH": "/bin"}) == {"PATH": "/bin"}  # Fast DDS's own 20 s


def test_a_profile_without_a_participant_is_refused_by_name(tmp_path):
    bad = tmp_path / "transports-only.xml"
    bad.write_text('<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"/>')
    with pytest.raises(dds.ProfileError, match=f"{bad}: no <participant> profile"):
        dds.serving_profile(bad)
    broken = tmp_path / "broken.xml"
    broken.write_text("<profiles>")
    with pytest.raises(dds.ProfileError, match=f"{broken}: cannot read the Fast DDS profile"):
        dds.serving_profile(broken)


def test_a_killed_serving_node_leaves_the_graph_after_its_lease_a_killed_sender_within_1_s(node_processes,
                                                                                          ros_context):
    serving_env = dds.environment_for("rotary_table", ros_environment())
    serving = node_processes("echo", name="serving_echo", env=serving_env,
                             command=[sys.executable, str(ECHO_NODE), "--ros-args", "-r", "__node:=serving_echo"])
    sender = node_processes("echo", name="sender_echo",
                            command=[sys.executable, str(ECHO_NODE), "--ros-args", "-r", "__node:=sender_echo"])
    probe = Node("lease_probe", context=ros_context)
    try:
        names = lambda: set(probe.get_node_names())  # noqa: E731
        wait_for(lambda: {"serving_echo", "sender_echo"} <= names(), 60, message="both echo nodes in the graph",
                 processes=[serving, sender])
        killed = time.monotonic()
        os.kill(serving.pid, signal.SIGKILL)
        os.kill(sender.pid, signal.SIGKILL)
        wait_for(lambda: "sender_echo" not in names(), 10, interval=0.02, message="the killed sender to leave")
        sender_left = time.monotonic() - killed
        wait_for(lambda: "serving_echo" not in names(), 20, interval=0.02, message="the killed serving node to leave")
        serving_left = time.monotonic() - killed
        print(f"killed sender left after {sender_left:.2f} s, killed serving node after {serving_left:.2f} s")
        assert sender_left < 1.0
        assert 4.0 < serving_left < 8.0
    finally:
        probe.destroy_node()
