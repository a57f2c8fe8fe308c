"""autocal.client.RigClient.close: a DDS teardown that never ends does not keep the command from exiting."""

import threading
import time

from autocal.client import RigClient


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


def test_close_of_a_healthy_client_says_it_finished():
    client = RigClient(name="autocal_close_test_ok")
    assert client.close() is True
    assert not client.context.ok()
