"""rclpy's MultiThreadedExecutor against autocal_core.executors.ThreadedExecutor (measure() is also
tests/test_autocal_core_executors.py's): one node taking three topics
at 20 Hz (a table client's state, joints and diagnostics); prints each executor's CPU share, the longest list of
futures it kept, and the messages it took.

    source tools/env.sh && python bench/executor_spin.py [--seconds S] [--rate HZ]
"""

import argparse
import os
import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

from autocal_core.executors import ThreadedExecutor


def measure(executor_class, seconds, rate, topics=3):
    context = Context()
    rclpy.init(context=context)
    try:
        sender = Node("executor_bench_sender", context=context)
        receiver = Node("executor_bench_receiver", context=context)
        publishers = [sender.create_publisher(String, f"executor_bench_{i}", 50) for i in range(topics)]
        received = []
        for i in range(topics):
            receiver.create_subscription(String, f"executor_bench_{i}", received.append, 50)
        executor = executor_class(num_threads=4, context=context)
        executor.add_node(receiver)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        deadline = time.monotonic() + 10
        while not all(p.get_subscription_count() for p in publishers) and time.monotonic() < deadline:
            time.sleep(0.01)
        sent, longest = 0, 0
        cpu, start = time.process_time(), time.monotonic()
        next_send = start
        while time.monotonic() - start < seconds:
            for publisher in publishers:
                publisher.publish(String(data="state"))
                sent += 1
            longest = max(longest, len(executor._futures))
            next_send += 1.0 / rate
            time.sleep(max(0.0, next_send - time.monotonic()))
        share = (time.process_time() - cpu) / (time.monotonic() - start)
        deadline = time.monotonic() + 3
        while len(received) < sent and time.monotonic() < deadline:
            time.sleep(0.01)
        executor.shutdown(timeout_sec=5.0)
        thread.join(5.0)
        return share, longest, len(received), sent
    finally:
        rclpy.try_shutdown(context=context)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--rate", type=float, default=20.0, help="messages per second per topic (default 20)")
    args = parser.parse_args()
    print(f"load average at the start: {os.getloadavg()[0]:.2f}")
    for executor_class in (MultiThreadedExecutor, ThreadedExecutor):
        share, longest, received, sent = measure(executor_class, args.seconds, args.rate)
        print(f"{executor_class.__module__}.{executor_class.__name__}: CPU {100 * share:.1f} % of a core, "
              f"futures kept up to {longest}, {received} of {sent} messages taken")


if __name__ == "__main__":
    main()
