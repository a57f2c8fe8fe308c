"""autocal.client.RigClient.send_goal: a goal the server took whose answer never reached the command.

Fast DDS drops a service response sent before the server has matched the client's response reader; a command
just started sends its goal as soon as it sees the server, so the answer to its goal can be lost. Seen in the
suite's soak: `autocal table home` said "the goal was not answered" while the table had homed (the goal ended
before its first feedback could tell). Here the answer is lost on purpose: the test takes the goal request's
request out of the client before the server answers (rclpy then drops the answer as unexpected), and the
server sends no feedback. The goal's status on the action's status topic still tells the command.
"""

import threading

import pytest

from calib_interfaces.action import Home
from rclpy.action import ActionServer, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from autocal.client import ClientError, RigClient
from rostest_support import Spinning, wait_for


class _Server:
    """table/home in the client's namespace; each goal is held at its acceptance until `release` is set."""

    def __init__(self, context, namespace, accept=True):
        self.node = Node("lost_answer_table", namespace=namespace, context=context)
        self.release = threading.Event()
        self.executed = threading.Event()
        self.accept = accept
        group = ReentrantCallbackGroup()
        self.server = ActionServer(self.node, Home, "table/home", self._execute, goal_callback=self._goal,
                                   callback_group=group)
        self.spinning = Spinning(context, self.node, threads=3)

    def _goal(self, _request):
        self.release.wait(30)
        return GoalResponse.ACCEPT if self.accept else GoalResponse.REJECT

    def _execute(self, handle):
        self.executed.set()
        handle.succeed()
        return Home.Result(success=True, message="homed")

    def close(self):
        self.release.set()
        self.spinning.close()
        self.server.destroy()
        self.node.destroy_node()


def _send_losing_the_answer(client, server, timeout):
    """send_goal in a thread; the goal request's future is taken away before the server answers."""
    action = client.actions["home"]
    outcome = {}

    def send():
        try:
            outcome["handle"] = client.send_goal("home", Home.Goal(), timeout=timeout)
        except ClientError as exc:
            outcome["error"] = exc
    sender = threading.Thread(target=send)
    sender.start()
    wait_for(lambda: action._pending_goal_requests, 10, message="the goal request sent", interval=0.005)
    with action._filing:                           # its answer will find no request: ignored, lost
        action._pending_goal_requests.clear()
        action._goal_sequence_number_to_goal_id.clear()
    server.release.set()
    sender.join(timeout + 10)
    return outcome


def test_a_goal_taken_by_the_server_is_followed_to_its_result_though_its_answer_was_lost(ros_context):
    client = RigClient(name="autocal_lost_answer_test", namespace="/lost_answer")
    server = _Server(ros_context, "/lost_answer")
    try:
        client.wait_for_server("home", 30)
        outcome = _send_losing_the_answer(client, server, timeout=10)
        assert server.executed.is_set()
        assert "error" not in outcome, outcome.get("error")
        result = client.result(outcome["handle"], 10)
        assert result.success and result.message == "homed"
    finally:
        server.close()
        client.close()


def test_a_rejected_goal_whose_answer_was_lost_is_still_not_answered(ros_context):
    # A rejected goal never shows on the status topic: the command says so, it does not wait for a result.
    client = RigClient(name="autocal_lost_answer_test_rejected", namespace="/lost_answer_rejected")
    server = _Server(ros_context, "/lost_answer_rejected", accept=False)
    try:
        client.wait_for_server("home", 30)
        outcome = _send_losing_the_answer(client, server, timeout=3)
        assert "handle" not in outcome and "the goal was not answered" in str(outcome["error"])
        assert not server.executed.is_set()
    finally:
        server.close()
        client.close()


def test_a_goal_goes_only_once_its_server_has_answered_a_probe(ros_context):
    # Before a goal, the command asks the action's cancel service (a goal it never had) from a client made after
    # its action client, until answered: then the server has matched the action client, and neither the goal
    # nor its answer can be lost to a reader not yet matched (seen in the suite's soak: `autocal table move`,
    # no answer, no feedback, no status). The stand-in (table/home as plain endpoints) keeps the first probe
    # unanswered and shows the order in which requests reach it.
    from test_operator_console_goal_probe import _StandIn
    server = _StandIn(ros_context)
    client = RigClient(name="autocal_probe_test")
    try:
        with pytest.raises(ClientError, match="rejected"):
            client.send_goal("home", Home.Goal(), timeout=30)
        with server.lock:
            events = list(server.events)
        assert events[-1] == "goal" and events.count("goal") == 1, events
        assert set(events[:-1]) == {"cancel"} and len(events) >= 3, events
    finally:
        client.close()
        server.close()
