"""The operator_console node's rig switch on real rclpy: a rig shown again shows its own state at once.

The console runs as its process; this test's node plays two rigs' tables (the root namespace's and
/rig_b's table/state and /diagnostics) and publishes only when it says so, so nothing of a rig reaches the
console after that rig's last publish here.
"""

import pathlib
import time

from ament_index_python.packages import get_package_share_directory

from rostest_support import wait_for
from test_operator_console_browser import request as console_request

LAYOUT = pathlib.Path(get_package_share_directory("autocal_core"), "layouts", "scc4.yaml")
CLIENT = {"X-Console-Client": "rig-switch-test"}


def request(url, method="GET", body=None):
    return console_request(url, method, body, CLIENT)


class FakeTable:
    """A rig's table as the console hears it: its table/state and rotary_table's /diagnostics, on demand."""

    def __init__(self, node, namespace, position, homed):
        from calib_interfaces.msg import TableState
        from diagnostic_msgs.msg import DiagnosticArray
        prefix = namespace.rstrip("/")
        self.state = node.create_publisher(TableState, f"{prefix}/table/state", 10)
        self.diagnostics = node.create_publisher(DiagnosticArray, f"{prefix}/diagnostics", 10)
        self.position, self.homed = position, homed

    def publish(self):
        from calib_interfaces.msg import TableState
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        self.state.publish(TableState(connected=True, inner_position=self.position, outer_position=self.position))
        status = DiagnosticStatus(name="rotary_table: ESP301 table", message="connected",
                                  values=[KeyValue(key="homed", value=str(self.homed))])
        self.diagnostics.publish(DiagnosticArray(status=[status]))


def shows(url, rig, position, homed):
    status, state = request(url + "api/state")
    table = state["table"] if status == 200 else None
    return (state["rig"]["name"] == rig and table is not None and table["inner"]["position"] == position
            and table["homed"] is homed)


def published_until(table, condition, timeout):
    """Publishes the table's state every 0.2 s until the console shows it (its readers match when they match)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"the console never showed what was published in {timeout} s"
        table.publish()
        try:
            wait_for(condition, 0.2, interval=0.05)
        except TimeoutError:
            pass


def test_a_rig_shown_again_shows_its_table_at_once_without_a_new_publish(ros_context, node_processes, tmp_path):
    from rclpy.node import Node

    url_file = tmp_path / "console-url"
    console = node_processes("operator_console", ["--ros-args", "-p", "http_port:=0", "-p",
                                                  f"output_root:={tmp_path / 'runs'}", "-p", f"layout_file:={LAYOUT}",
                                                  "-p", f"url_file:={url_file}"])
    node = Node("fake_tables", context=ros_context)
    try:
        root = FakeTable(node, "/", 1.5, True)
        rig_b = FakeTable(node, "/rig_b", -2.5, False)
        wait_for(url_file.exists, 30, message="the console's URL", processes=[console])
        url = url_file.read_text().split()[0]

        published_until(root, lambda: shows(url, "", 1.5, True), 60)
        wait_for(lambda: {r["name"] for r in request(url + "api/rigs")[1]["rigs"]} == {"", "rig_b"}, 30,
                 message="both rigs listed", processes=[console])
        assert request(url + "api/rigs/shown", "POST", {"rig": "rig_b"})[0] == 200
        published_until(rig_b, lambda: shows(url, "rig_b", -2.5, False), 60)

        # The root's table publishes nothing more: what the console shows of it is what it kept.
        assert request(url + "api/rigs/shown", "POST", {"rig": ""})[0] == 200
        status, state = request(url + "api/state")
        assert status == 200 and state["rig"]["name"] == ""
        assert state["table"] is not None, "the root rig shown again, but nothing of its table (it waits for a publish)"
        assert state["table"]["inner"]["position"] == 1.5 and state["table"]["homed"] is True
        assert console.alive()
    finally:
        node.destroy_node()
