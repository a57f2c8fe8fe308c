"""Shared by the imu_bridge tests: a node that keeps every message of the bridge's topics, a frame writer."""

import threading
import time

import numpy as np

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from imu_bridge.decoder import encode_frame

from rostest_support import stop_spinning


class Listener:
    """A test node subscribed to the bridge's topics; spins in a thread; keeps every message."""

    def __init__(self, context, topics, name="imu_bridge_test_listener"):
        self.node = rclpy.create_node(name, context=context)
        self.messages = {topic: [] for topic in topics}
        self._lock = threading.Lock()
        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, kind in topics.items():
            self.node.create_subscription(kind, topic, lambda msg, t=topic: self._keep(t, msg), qos)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _keep(self, topic, msg):
        with self._lock:
            self.messages[topic].append(msg)

    def get(self, topic):
        with self._lock:
            return list(self.messages[topic])

    def link_statuses(self, topic="/diagnostics"):
        """Every diagnostics status of the bridge's sensor link received on topic, oldest first."""
        return [status for array in self.get(topic) for status in array.status
                if status.name == "imu_bridge: sensor link"]

    def link_values(self, topic="/diagnostics"):
        """The values (dict) of every link status received on topic, oldest first."""
        return [{kv.key: kv.value for kv in status.values} for status in self.link_statuses(topic)]

    def diagnostics(self, topic="/diagnostics"):
        """The bridge's latest diagnostics values (dict) and level, or None."""
        statuses = self.link_statuses(topic)
        if not statuses:
            return None
        status = statuses[-1]
        return {kv.key: kv.value for kv in status.values}, status.level, status.message

    def close(self):
        # The spin thread leaves the executor before the node and the context go (the context is destroyed
        # after the test: a thread still spinning then raised InvalidHandle from context.ok()).
        stop_spinning(self.executor, self.thread)
        self.node.destroy_node()

    def diagnostic_values(self):
        """The values (dict) of the bridge's latest link diagnostics, or None."""
        latest = self.diagnostics()
        return latest[0] if latest else None


def values_of(layout, counter):
    """The field values the test unit sends in frame `counter` (exact float32)."""
    n = len(layout.fields)
    return np.float32(np.arange(n) * 0.25 + 0.5 + (counter % 97) * 0.01).tolist()


class Writer:
    """Sends consecutive frames into the pty from a thread until stopped; counter carries on afterwards.

    steady: frame n is due at start + n periods, as from a unit's crystal; a writer thread delayed by a
    loaded machine sends the frames it owes at once (as a serial buffer would deliver them).
    """

    def __init__(self, pty, layout, rate_hz=200.0, counter=0, steady=False):
        self.pty, self.layout, self.period = pty, layout, 1.0 / rate_hz
        self.counter = counter
        self.steady = steady
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        start, first = time.monotonic(), self.counter
        while True:
            wait = self.period
            if self.steady:
                wait = max(0.0, start + (self.counter - first + 1) * self.period - time.monotonic())
            if self._stop.wait(wait):
                return
            try:
                self.pty.write(encode_frame(self.layout, self.counter, values_of(self.layout, self.counter)))
            except OSError:
                pass  # unplugged: the unit counts on, the frame is lost
            self.counter += 1

    def stop(self):
        self._stop.set()
        self.thread.join(5)
        return self.counter
