"""autocal_core.executors.ThreadedExecutor: three topics at 20 Hz (a table client's state, joints and
diagnostics) into one node, every message taken without spinning.

rclpy 7.1's own MultiThreadedExecutor spins there on a quiet machine (`python bench/executor_spin.py`: 98.7 %
of a core, up to 7735 futures kept), but not always: beside a busy core it once took 2 % (the queue it
resubmits from was empty when its turn came), so it is no control a test can count on."""

import threading
import time

from rostest_support import wait_for

TOPICS, RATE_HZ, SPAN_S = 3, 20.0, 2.0


def _subscribed_at_20_hz(ros_context, make_executor):
    """(messages received, messages sent, process CPU share, longest list of futures the executor kept)."""
    from rclpy.node import Node
    from std_msgs.msg import String

    sender = Node("executor_probe_sender", context=ros_context)
    receiver = Node("executor_probe_receiver", context=ros_context)
    publishers = [sender.create_publisher(String, f"executor_probe_{i}", 50) for i in range(TOPICS)]
    received = []
    for i in range(TOPICS):
        receiver.create_subscription(String, f"executor_probe_{i}", received.append, 50)
    executor = make_executor(num_threads=4, context=ros_context)
    executor.add_node(receiver)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    sent, longest = 0, 0
    try:
        wait_for(lambda: all(p.get_subscription_count() for p in publishers), 10, message="subscriptions matched")
        cpu, start = time.process_time(), time.monotonic()
        next_send = start
        while time.monotonic() - start < SPAN_S:
            for publisher in publishers:
                publisher.publish(String(data="state"))
                sent += 1
            longest = max(longest, len(executor._futures))
            next_send += 1.0 / RATE_HZ
            wait_for(lambda: time.monotonic() >= next_send, 1.0, interval=0.002, message="the next send")
        cpu_share = (time.process_time() - cpu) / (time.monotonic() - start)
        try:
            wait_for(lambda: len(received) >= sent, 3.0, message="every message")
        except TimeoutError:
            pass  # the control: rclpy's executor loses most of them; the count is the finding
    finally:
        executor.shutdown(timeout_sec=5.0)
        thread.join(5.0)
        receiver.destroy_node()
        sender.destroy_node()
    return len(received), sent, cpu_share, longest


def test_every_message_is_taken_without_spinning(ros_context):
    from autocal_core.executors import ThreadedExecutor

    received, sent, cpu_share, longest = _subscribed_at_20_hz(ros_context, ThreadedExecutor)
    assert received == sent and cpu_share < 0.5 and longest <= 8, (received, sent, cpu_share, longest)
