"""autocal.client.RigClient.stop_table: a stop whose answer never reached the client is asked again.

Fast DDS drops a service response sent before the server has matched the client's response reader; a client
made a moment before (`autocal table stop`, a test stopping the table right after a SIGKILL) asks at once, so
the answer to its stop can be lost while the table stopped. Seen in the suite's soak: table/stop called 0.1 s
after the client was made, no answer in 5 s. Here the first answer is lost on purpose: the server holds the
first request until the test has taken it out of the client's pending requests (rclpy then drops its answer).
"""

import threading

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from autocal.client import STOP_ASK_AGAIN_S, RigClient
from rostest_support import Spinning, wait_for


class _Stop:
    """table/stop in the client's namespace; the first call waits for `release`, each counts as one AB."""

    def __init__(self, context, namespace):
        self.node = Node("lost_stop_table", namespace=namespace, context=context)
        self.release = threading.Event()
        self.calls = 0
        self.lock = threading.Lock()
        self.service = self.node.create_service(Trigger, "table/stop", self._stop,
                                                callback_group=ReentrantCallbackGroup())
        self.spinning = Spinning(context, self.node, threads=3)

    def _stop(self, _request, response):
        with self.lock:
            self.calls += 1
            first = self.calls == 1
        if first:
            self.release.wait(30)
        response.success, response.message = True, f"stopped ({self.calls})"
        return response

    def close(self):
        self.release.set()
        self.spinning.close()
        self.node.destroy_service(self.service)
        self.node.destroy_node()


def test_a_stop_whose_answer_was_lost_is_asked_again_and_answered(ros_context):
    client = RigClient(name="autocal_lost_stop_test", namespace="/lost_stop")
    server = _Stop(ros_context, "/lost_stop")
    try:
        outcome = {}
        stopper = threading.Thread(target=lambda: outcome.update(answer=client.stop_table(timeout=10.0)))
        stopper.start()
        wait_for(lambda: client.stop_client._pending_requests, 10, message="the stop sent", interval=0.005)
        with client.stop_client._lock:                 # its answer will find no request: ignored, lost
            client.stop_client._pending_requests.clear()
        server.release.set()
        stopper.join(15)
        assert not stopper.is_alive()
        answer = outcome["answer"]
        assert answer is not None and answer.success, answer
        assert server.calls == 2 and answer.message == "stopped (2)"
    finally:
        server.close()
        client.close()


def test_a_stop_answered_at_once_is_sent_once(ros_context):
    client = RigClient(name="autocal_one_stop_test", namespace="/one_stop")
    server = _Stop(ros_context, "/one_stop")
    server.release.set()
    try:
        # A first stop matches the two both ways (its answer may need a second ask); then a stop is one AB.
        assert client.stop_table(timeout=10.0) is not None
        with server.lock:
            server.calls = 0
        answer = client.stop_table(timeout=10.0)
        assert answer is not None and answer.success
        assert server.calls == 1, f"a stop answered within {STOP_ASK_AGAIN_S} s was asked {server.calls} times"
    finally:
        server.close()
        client.close()
