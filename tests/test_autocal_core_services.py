"""autocal_core.services.call: a request whose answer is lost is sent again, the
first answer to any of them is taken (a server not yet matched with a new client drops its answer; seen at a run's
start), and the requests left unanswered are forgotten."""

import threading

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from autocal_core import services
from rostest_support import Spinning


def test_a_lost_answer_is_asked_again_and_the_first_answer_of_any_request_is_taken(ros_context):
    server_node = Node("parameter_call_server", context=ros_context)
    client_node = Node("parameter_call_client", context=ros_context)
    requests = []
    release = threading.Event()
    first_done = threading.Event()

    def answer(request, response):
        requests.append(request)
        n = len(requests)
        if n == 1:
            release.wait(30)        # the first answer is "lost": it comes only after the test
            first_done.set()
        response.success, response.message = True, f"answer {n}"
        return response
    group = ReentrantCallbackGroup()
    server = server_node.create_service(Trigger, "parameter_call_test", answer, callback_group=group)
    client = client_node.create_client(Trigger, "parameter_call_test", callback_group=group)
    spinning = Spinning(ros_context, server_node, client_node)
    try:
        response = services.call(client, Trigger.Request(), 30.0, attempts=(0.05,))
        assert response is not None and response.message == "answer 2"
        assert len(requests) >= 2
        assert not client._pending_requests     # the first request, still unanswered, no longer awaited
        # The default starts short: a lost answer costs a fifth of a second, not the second it used to.
        assert services.CALL_ATTEMPTS_S[0] <= 0.2
    finally:
        release.set()
        first_done.wait(10)     # the late answer is sent before the nodes go
        spinning.close()
        client_node.destroy_client(client)
        server_node.destroy_service(server)
        client_node.destroy_node()
        server_node.destroy_node()
