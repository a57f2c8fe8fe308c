"""A STOP pressed on the console is answered though the table's answer to its first request is lost.

Fast DDS drops an answer to a client the server has not matched yet: a rig discovered a moment before, the
table stopped (AB sent), and the page said "table/stop did not answer within 5 s". The console now asks again
each second until an answer comes (a second AB is harmless). Here the table's table/stop service keeps its
first request unanswered (its callback holds it until the test ends) and answers the next ones.
"""

import pathlib
import threading

from ament_index_python.packages import get_package_share_directory
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from rostest_support import Spinning, wait_for
from test_operator_console_browser import request

LAYOUT = pathlib.Path(get_package_share_directory("autocal_core"), "layouts", "scc4.yaml")


class _SilentFirst:
    """/table/stop that keeps its first request unanswered."""

    def __init__(self, context):
        self.node = Node("rotary_table", context=context)
        self.release = threading.Event()
        self.requests = self.answered = 0
        self.lock = threading.Lock()
        self.service = self.node.create_service(Trigger, "/table/stop", self._answer,
                                                callback_group=ReentrantCallbackGroup())
        self.spinning = Spinning(context, self.node, threads=4)

    def _answer(self, _request, response):
        with self.lock:
            self.requests += 1
            first = self.requests == 1
        if first:
            self.release.wait(120)
        response.success, response.message = True, "AB sent"
        with self.lock:
            self.answered += 1
        return response

    def close(self):
        self.release.set()
        wait_for(lambda: self.answered >= self.requests, 10, message="the held request answered")
        self.spinning.close()
        self.node.destroy_service(self.service)
        self.node.destroy_node()


def test_a_stop_whose_first_answer_is_lost_is_asked_again_and_answered(ros_context, node_processes, tmp_path):
    url_file = tmp_path / "console-url"
    table = _SilentFirst(ros_context)
    try:
        console = node_processes("operator_console", ["--ros-args", "-p", "http_port:=0", "-p",
                                                      f"output_root:={tmp_path / 'runs'}", "-p",
                                                      f"layout_file:={LAYOUT}", "-p", f"url_file:={url_file}"])
        wait_for(url_file.exists, 30, message="the console's URL", processes=[console])
        url = url_file.read_text().split()[0]
        # Until the console's stop client sees the service the page gets 503 no_table at once; this first STOP
        # is held too (the service's first request), the counts start again after it.
        wait_for(lambda: request(url + "api/stop", "POST", {})[0] != 503, 30,
                 message="the console seeing table/stop", processes=[console], interval=0.2)
        with table.lock:
            table.requests = table.answered = 0         # the probe's requests above do not count
        status, answer = request(url + "api/stop", "POST", {})
        assert status == 200, answer
        assert answer["success"] and answer["message"] == "AB sent"
        assert table.requests >= 2
        assert console.alive()
    finally:
        table.close()
