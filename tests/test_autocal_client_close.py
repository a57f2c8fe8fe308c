"""autocal.client.RigClient.close: a DDS teardown that never ends does not keep the command from exiting."""

import threading
import time

from autocal.client import RigClient
from participant_count import participants as _participants
from rostest_support import wait_for


class _BlockingHook:
    def __init__(self):
        self.release = threading.Event()

    def run(self):
        self.release.wait(60)


def test_close_returns_within_its_time_out_when_the_teardown_blocks():
    # The real case is a Fast DDS deadlock inside the participant's deletion; here the context's own
    # shutdown hook (rclpy's on_shutdown, run inside try_shutdown) blocks until the test ends.
    client = RigClient(name="autocal_close_test")
    hook = _BlockingHook()
    client.context.on_shutdown(hook.run)     # rclpy keeps a weak reference to a bound method: `hook` holds it
    try:
        start = time.monotonic()
        assert client.close(timeout=0) is False        # the teardown starts; the command goes on at once
        assert client.close(timeout=0.5) is False      # waited for, not started again
        assert time.monotonic() - start < 5.0
    finally:
        hook.release.set()
    assert client._closed.wait(10), "the teardown ends once its hook returns"
    assert client.close() is True


def test_close_of_a_healthy_client_says_it_finished_and_deletes_its_participant():
    # Its action clients, left by destroy_node, held the node, the context and the participant alive until a
    # garbage collection (in the suite's soak, one in a later test hung in the Fast DDS deadlock).
    before = _participants()
    client = RigClient(name="autocal_close_test_ok")
    assert _participants() == before + 1
    assert client.close() is True
    wait_for(lambda: _participants() == before, 5, message="the client's DDS participant to be deleted")
