"""The rigs a console finds in a graph, how a request names one, and what the API lists."""

import pytest

from operator_console import rigs


def test_a_rig_is_a_namespace_with_a_rig_node_or_a_published_rig_topic():
    nodes = [("rotary_table", "/rig_a"), ("imu_bridge", "/rig_a"), ("calib_solver", "/rig_a"),
             ("imu_bridge", "/robot"), ("operator_console", "/rig_c"), ("rotary_table", "/"),
             ("calib_sequencer", "/rig_d")]
    found = rigs.discover(nodes, ["/rig_b/imu/raw_frame", "/table/state", "/rig_b/table/state_extra",
                                  "/lab/bench/table/state"])
    assert found == {"/rig_a": ["imu_bridge", "rotary_table"], "/robot": ["imu_bridge"], "/": ["rotary_table"],
                     "/rig_b": [], "/lab/bench": []}


def test_only_rig_topics_are_asked_for_publishers():
    assert rigs.rig_topic_candidates(["/rig_a/table/state", "/rig_a/diagnostics", "/imu/raw_frame",
                                      "/rig_a/table/stop"]) == ["/rig_a/table/state", "/imu/raw_frame"]


def test_names_and_namespaces():
    assert rigs.name_of("/rig_a") == "rig_a" and rigs.name_of("/") == ""
    assert rigs.namespace_of("rig_a") == "/rig_a" and rigs.namespace_of("") == "/"
    assert rigs.topic("/rig_a", "table/stop") == "/rig_a/table/stop" and rigs.topic("/", "table/stop") == "/table/stop"


def test_the_listing_has_every_rig_found_and_the_shown_one_even_unseen():
    listing = rigs.listing({"/rig_b": ["rotary_table"]}, "/rig_c")
    assert listing == [{"name": "rig_b", "namespace": "/rig_b", "nodes": ["rotary_table"], "seen": True,
                        "shown": False},
                       {"name": "rig_c", "namespace": "/rig_c", "nodes": [], "seen": False, "shown": True}]


def test_a_request_names_a_rig_found_or_the_shown_one():
    found = {"/rig_a": ["rotary_table"], "/rig_b": []}
    assert rigs.resolve(None, found, "/rig_a") == "/rig_a"
    assert rigs.resolve("rig_b", found, "/rig_a") == "/rig_b"
    assert rigs.resolve("", {}, "/") == "/"
    with pytest.raises(ValueError, match=r"rig 'rig_x': no such rig in the graph \(rigs: '', 'rig_a', 'rig_b'\)"):
        rigs.resolve("rig_x", found, "/")
    with pytest.raises(ValueError, match="not a rig's name"):
        rigs.resolve(3, found, "/")
