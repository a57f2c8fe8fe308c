"""autocal_core.actions.SafeActionClient under a multi-threaded executor: every goal answered, no deadlock.

The race it closes (an answer taken by another executor thread before rclpy files the request's future)
is rare and is not reproduced here: 300 goals with the plain ActionClient passed as well on this machine.
What this proves is that the wrapper's lock, held while answers are handled and re-entered by a done
callback that asks for the result, neither deadlocks nor loses an answer.
"""

import threading

from calib_interfaces.action import Home
from rclpy.action import ActionServer
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from autocal_core.actions import SafeActionClient
from rostest_support import Spinning


def test_every_goal_sent_from_another_thread_is_answered(ros_context):
    server_node = Node("safe_action_server", context=ros_context)
    client_node = Node("safe_action_client", context=ros_context)

    def execute(handle):
        handle.succeed()
        return Home.Result(success=True, message="done")
    group = ReentrantCallbackGroup()
    server = ActionServer(server_node, Home, "safe_action_test/home", execute, callback_group=group)
    client = SafeActionClient(client_node, Home, "safe_action_test/home", callback_group=group)
    spinning = Spinning(ros_context, server_node, client_node)
    try:
        assert client.wait_for_server(timeout_sec=30)
        # One goal after the other, as a run sends them (the server's request queue holds 10), each
        # waited for: a lost answer leaves its goal unaccepted for ever.
        for n in range(300):
            accepted = threading.Event()
            client.send_goal_async(Home.Goal()).add_done_callback(
                lambda future: future.result().accepted and accepted.set())
            assert accepted.wait(10), f"goal {n}: no answer within 10 s"
    finally:
        spinning.close()
        client.destroy()
        server.destroy()
        client_node.destroy_node()
        server_node.destroy_node()
