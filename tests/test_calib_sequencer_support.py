"""Support of calib_sequencer's integration tests (no tests here): an action client of the test's own, spun in a thread."""

import threading
import time

import rclpy
from calib_interfaces.action import RunProcedure
from calib_interfaces.msg import RawFrame, TableState
from autocal_core.actions import SafeActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from rostest_support import wait_until_served


class RunClient:
    """Sends run_procedure goals and watches the rig's topics, from a private context (no global rclpy state)."""

    def __init__(self, context, name="calib_sequencer_test_client"):
        self.node = Node(name, context=context)
        self.client = SafeActionClient(self.node, RunProcedure, "calibration/run_procedure")
        self.feedback = []
        self.table_states = []
        self.frames = 0
        self.node.create_subscription(TableState, "table/state", self.table_states.append, 50)
        self.node.create_subscription(RawFrame, "imu/raw_frame", self._frame,
                                      QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self._thread.start()

    def _frame(self, _):
        self.frames += 1

    def _spin(self):
        while self._running and rclpy.ok(context=self.executor.context):
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for_server(self, timeout=30.0):
        """The sequencer's action server seen and matched with this client (its answer to a goal reaches it)."""
        wait_until_served(self.node, self.client, "calibration/run_procedure", timeout)

    def send(self, timeout=30.0, **goal):
        """Sends a goal; returns its handle once accepted (or raises)."""
        future = self.client.send_goal_async(RunProcedure.Goal(**goal),
                                             feedback_callback=lambda m: self.feedback.append(m.feedback))
        handle = wait_future(future, timeout, "the goal to be accepted")
        return handle

    def run(self, timeout, **goal):
        """Sends a goal and waits for its result: (status, result)."""
        handle = self.send(**goal)
        if not handle.accepted:
            raise AssertionError("run_procedure goal rejected")
        response = wait_future(handle.get_result_async(), timeout, "the run's result")
        return response.status, response.result

    def close(self):
        self._running = False
        self._thread.join(5)
        self.executor.shutdown()
        self.node.destroy_node()


def wait_future(future, timeout, what):
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)
    return future.result()

