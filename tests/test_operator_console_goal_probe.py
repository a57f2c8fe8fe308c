"""The console sends a goal only once the action's server has answered a probe from a client made after its own.

An action server seen in the graph may not yet have matched the console's readers (a rig just shown, a table
node just restarted, a loaded machine): the goal's answer is then sent into the void, the table moves and the
page says "the goal was not answered". Discovery data arrive in order, so a server that has answered a client
made after the action client has matched the action client too. Here table/home is a stand-in made of plain
services and topics (what an action is on the wire), so the test sees the order in which requests reach it:
the probe (a cancel of a goal the server never had) before the goal, asked again when its first answer is lost
(the stand-in keeps the first cancel request unanswered).
"""

import threading

from action_msgs.msg import GoalStatusArray
from action_msgs.srv import CancelGoal
from calib_interfaces.action import Home
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_action_status_default

from rostest_support import Spinning, wait_for
from test_operator_console_browser import request, start_console

class _StandIn:
    """/table/home as its five endpoints; rejects every goal; `events` in the order requests arrived."""

    def __init__(self, context):
        self.node = Node("home_stand_in", context=context)
        self.events = []
        self.lock = threading.Lock()
        self.release = threading.Event()
        self.held_answered = threading.Event()
        group = ReentrantCallbackGroup()
        base = "/table/home/_action"
        self.endpoints = [
            self.node.create_service(Home.Impl.SendGoalService, f"{base}/send_goal", self._goal, callback_group=group),
            self.node.create_service(CancelGoal, f"{base}/cancel_goal", self._cancel, callback_group=group),
            self.node.create_service(Home.Impl.GetResultService, f"{base}/get_result", self._result,
                                     callback_group=group)]
        self.publishers = [self.node.create_publisher(Home.Impl.FeedbackMessage, f"{base}/feedback", 10),
                           self.node.create_publisher(GoalStatusArray, f"{base}/status",
                                                     qos_profile_action_status_default)]
        self.spinning = Spinning(context, self.node, threads=4)

    def _note(self, what):
        with self.lock:
            self.events.append(what)
            return self.events.count(what)

    def _cancel(self, _request, response):
        held = self._note("cancel") == 1
        if held:
            self.release.wait(60)                      # the first probe's answer never comes
        response.return_code = CancelGoal.Response.ERROR_UNKNOWN_GOAL_ID
        if held:
            self.held_answered.set()
        return response

    def _goal(self, _request, response):
        self._note("goal")
        response.accepted = False
        return response

    def _result(self, _request, response):
        return response

    def close(self):
        self.release.set()
        if "cancel" in self.events:
            wait_for(self.held_answered.is_set, 10, message="the held cancel request answered")
        self.spinning.close()
        for service in self.endpoints:
            self.node.destroy_service(service)
        for publisher in self.publishers:
            self.node.destroy_publisher(publisher)
        self.node.destroy_node()


def test_a_goal_goes_only_after_the_server_answered_a_probe_asked_again_when_lost(ros_context, node_processes,
                                                                                   tmp_path):
    server = _StandIn(ros_context)
    try:
        console, url = start_console(node_processes, tmp_path)
        home = []                                      # 503 no_server (nothing sent) until the console sees it
        wait_for(lambda: home.append(request(url + "api/table/home", "POST", {}, {"X-Console-Client": "t"}))
                 or home[-1][0] != 503, 30, message="the console seeing table/home", processes=[console],
                 interval=0.2)
        status, answer = home[-1]
        assert (status, answer["error"]) == (409, "rejected"), answer
        with server.lock:
            events = list(server.events)
        assert events[-1] == "goal" and events.count("goal") == 1, events
        assert events[:-1] and set(events[:-1]) == {"cancel"} and len(events) >= 3, events
        assert console.alive()
    finally:
        server.close()
