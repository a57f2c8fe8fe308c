"""The operator_console node reads the table node's limits even when the answer to its first question is lost.

Fast DDS drops an answer to a client the server has not matched yet, and the console asks as soon as it sees
the service; a dropped answer never completes, and the console waited for it for ever (its page then never
showed the table's limits). Here the table's get_parameters service never answers the first question (its
callback holds it until the test ends) and answers the next ones with no value set (the limits' defaults).
"""

import pathlib
import threading

from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import GetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from rostest_support import Spinning, wait_for
from test_operator_console_browser import request

LAYOUT = pathlib.Path(get_package_share_directory("autocal_core"), "layouts", "scc4.yaml")


class _SilentFirst:
    """/rotary_table/get_parameters that keeps its first question unanswered."""

    def __init__(self, context):
        self.node = Node("rotary_table", context=context, start_parameter_services=False)
        self.release = threading.Event()
        self.questions = self.answered = 0
        self.lock = threading.Lock()
        self.service = self.node.create_service(GetParameters, "/rotary_table/get_parameters", self._answer,
                                                callback_group=ReentrantCallbackGroup())
        self.spinning = Spinning(context, self.node, threads=3)

    def _answer(self, request, response):
        with self.lock:
            self.questions += 1
            first = self.questions == 1
        if first:
            self.release.wait(120)
        response.values = [ParameterValue() for _ in request.names]    # not set: the limits' defaults
        with self.lock:
            self.answered += 1
        return response

    def close(self):
        # The held question answered before the service goes (its answer finds no question: ignored).
        self.release.set()
        wait_for(lambda: self.answered >= self.questions, 10, message="the held question answered")
        self.spinning.close()
        self.node.destroy_service(self.service)
        self.node.destroy_node()


def test_the_table_limits_are_asked_again_when_the_first_answer_never_comes(ros_context, node_processes, tmp_path):
    url_file = tmp_path / "console-url"
    table = _SilentFirst(ros_context)
    try:
        console = node_processes("operator_console", ["--ros-args", "-p", "http_port:=0", "-p",
                                                      f"output_root:={tmp_path / 'runs'}", "-p",
                                                      f"layout_file:={LAYOUT}", "-p", f"url_file:={url_file}"])
        wait_for(url_file.exists, 30, message="the console's URL", processes=[console])
        url = url_file.read_text().split()[0]
        wait_for(lambda: table.questions >= 1, 30, message="the console's first question", processes=[console])
        wait_for(lambda: request(url + "api/state")[1]["limits"] is not None, 30,
                 message="the table limits on the console after the first answer was lost", processes=[console])
        assert table.questions >= 2
        assert request(url + "api/state")[1]["limits"]["max_speed"] > 0
        assert console.alive()
    finally:
        table.close()
