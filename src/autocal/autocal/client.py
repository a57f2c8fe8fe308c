"""A small rclpy client of the rig's graph: the table's and the sequencer's actions, state, frames."""

import os
import sys
import threading
import time

import rclpy
from action_msgs.msg import GoalStatusArray
from rclpy.action.client import ClientGoalHandle
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_srvs.srv import Trigger

from autocal_core import services
from autocal_core.actions import SafeActionClient
from calib_interfaces import action
from calib_interfaces.msg import RawFrame, TableState


# How long a goal's answer may lag behind its first feedback before the answer counts as lost, s.
GOAL_ANSWER_GRACE_S = 3.0
# How long the client's node and DDS participant may take to end, s (close()).
CLOSE_TIMEOUT_S = 5.0
# A stop without an answer is asked again after this long (a second AB is harmless; a lost answer is not).
STOP_ASK_AGAIN_S = 1.0
# How long a server or publisher already seen in the graph may take to match this client's endpoints, s: it is
# there, so waiting longer is not waiting on nothing. Seen in the suite's soak (one core busy): the table node
# took the goal of `autocal table rotate` 6 s after the command started and never reached its readers within
# its 5 s (no answer, feedback or status: the server knew the command's writers, not yet its readers).
MATCH_TIMEOUT_S = 20.0


class ClientError(RuntimeError):
    """The graph did not answer as expected; the message says what and where."""


class RigClient:
    """Spins its own node in a background thread; every call waits with a time-out."""

    def __init__(self, name=None, namespace="/"):
        # A name of this process's own: the table watches a goal's sender by name, and a command that has just
        # ended may stay in the graph until its participant's lease runs out (0.7 s); the next command of the
        # same name would then be taken for it leaving (AB in the middle of its move).
        name = name or f"autocal_cli_{os.getpid()}"
        self._closed = None
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        # No parameter services: nothing of this client belongs in the run's recorded parameters.
        # In the rig's namespace (--rig): its relative names (table/stop, imu/raw_frame...) are that rig's.
        self.node = Node(name, namespace=namespace, context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self.actions = {
            "home": SafeActionClient(self.node, action.Home, "table/home"),
            "move_to": SafeActionClient(self.node, action.MoveTo, "table/move_to"),
            "rotate": SafeActionClient(self.node, action.Rotate, "table/rotate"),
            "run_procedure": SafeActionClient(self.node, action.RunProcedure, "calibration/run_procedure"),
        }
        # Each action's goal statuses (transient local: the latest array reaches a late reader too): a goal whose
        # answer was lost is still seen there once the server took it (send_goal).
        self._statuses = {}
        status_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for key, client in self.actions.items():
            self.node.create_subscription(GoalStatusArray, f"{client._action_name}/_action/status",
                                          lambda msg, key=key: self._on_status(key, msg), status_qos)
        # Made after the action clients: a goal goes once its server has answered one of these (wait_for_server).
        self._probes = {key: services.probe_client(self.node, client._action_name)
                        for key, client in self.actions.items()}
        self.stop_client = self.node.create_client(Trigger, "table/stop")
        self.table_state = None
        self._frame = None
        self.frames = 0
        self.node.create_subscription(TableState, "table/state", self._on_state, 10)
        # Kept serialised: a calibration counts the frames only, 50 a second for the whole run, and deserialising
        # each (its arrays) was most of the command's CPU; `frame` deserialises the latest when asked.
        self.node.create_subscription(RawFrame, "imu/raw_frame", self._on_frame, 50, raw=True)

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # the context was shut down under the executor
            pass

    def _on_status(self, key, msg):
        self._statuses[key] = {bytes(s.goal_info.goal_id.uuid): s.status for s in msg.status_list}

    def goal_status(self, name, goal_id):
        """The goal's latest status on its action's status topic; None while the server shows no such goal."""
        return self._statuses.get(name, {}).get(bytes(goal_id.uuid))

    def _on_state(self, msg):
        self.table_state = msg

    def _on_frame(self, data):
        self._frame = data
        self.frames += 1

    @property
    def frame(self):
        """The latest raw frame (calib_interfaces/RawFrame); None before the first."""
        data = self._frame
        return None if data is None else deserialize_message(data, RawFrame)

    @staticmethod
    def wait(predicate, timeout, what, alive=lambda: None, interval=0.05):
        """Waits for predicate; `alive()` may raise to end the wait early (a node died)."""
        deadline = time.monotonic() + timeout
        while True:
            alive()
            value = predicate()
            if value:
                return value
            if time.monotonic() > deadline:
                raise ClientError(f"{what} (waited {timeout:g} s)")
            time.sleep(interval)

    def wait_for_server(self, name, timeout, alive=lambda: None):
        """The action's client once its server is seen and has matched this client.

        Seeing the server's endpoints is not enough: a server that has not yet matched this process's
        endpoints never gets a goal sent now (a volatile request to a reader not yet matched is not delivered)
        or sends its answer into the void (seen in the suite's soak: `autocal table move`, "the goal was not
        answered", no feedback, no status). A server that has answered the probe has matched the action client
        too (autocal_core.services); the probe is asked again until answered or until timeout.
        """
        client = self.actions[name]
        self.wait(client.server_is_ready, timeout, f"no action server {client._action_name}", alive, interval=0.01)
        # The server is there: its answer is waited for MATCH_TIMEOUT_S at least. Unanswered even then (seen
        # in the soak, the sequencer's "failed to send response" to every probe): the goal goes all the same,
        # as before the probe, and send_goal's fallbacks (feedback, the status topic) follow it.
        services.served(self._probes[name], max(timeout, MATCH_TIMEOUT_S))
        return client

    def send_goal(self, name, goal, feedback=None, timeout=10.0, alive=lambda: None):
        client = self.wait_for_server(name, timeout, alive)
        if hasattr(goal, "client") and not goal.client:
            # A table goal names its sender: the table stops the goal should this process die.
            goal.client = self.node.get_fully_qualified_name()
        goal_id = client._generate_random_uuid()
        running = threading.Event()

        def on_feedback(message):
            running.set()
            if feedback:
                feedback(message.feedback)
        future = client.send_goal_async(goal, feedback_callback=on_feedback, goal_uuid=goal_id)

        def taken():
            return running.is_set() or self.goal_status(name, goal_id) is not None
        self.wait(lambda: future.done() or taken(), timeout, f"{name}: the goal was not answered", alive,
                  interval=0.01)
        if not future.done():
            # The goal runs (its feedback or status comes) but no answer yet: give the answer a moment.
            deadline = time.monotonic() + GOAL_ANSWER_GRACE_S
            while not future.done() and time.monotonic() < deadline:
                alive()
                time.sleep(0.05)
        if not future.done():
            # The server took the goal (its feedback, or its status on the action's status topic, says so) but
            # its answer never came: seen with two rigs in one domain, 1 run in 4 (tests/test_lab_rigs.py), and
            # for a home goal that ended before its first feedback reached a command just started (the suite's
            # soak). Fast DDS dropped the service response, sent before the server had matched this client's
            # response reader. The goal is accepted: its result is asked for by its id.
            response = client._action_type.Impl.SendGoalService.Response(accepted=True)
            return ClientGoalHandle(client, goal_id, response)
        handle = future.result()
        if not handle.accepted:
            raise ClientError(f"{name}: the goal was rejected")
        return handle

    def result(self, handle, timeout, alive=lambda: None):
        future = handle.get_result_async()
        self.wait(future.done, timeout, "no result", alive, interval=0.1)
        return future.result().result

    def stop_table(self, timeout=3.0):
        """The big red button: table/stop (AB on the wire). Returns the service's answer or None.

        Asked again every STOP_ASK_AGAIN_S s until an answer comes (autocal_core.services.call): Fast DDS
        drops a service response sent before the server has matched this client's response reader, and a
        command just started asks at once (seen in the suite's soak: the table stopped, its answer never
        came). Every ask is an AB.
        """
        return services.call(self.stop_client, Trigger.Request(), timeout, attempts=(STOP_ASK_AGAIN_S,))

    def close(self, timeout=CLOSE_TIMEOUT_S):
        """Ends the node and its DDS participant; True when that finished within `timeout` s (0: starts it and
        returns; a later close() waits for it).

        The teardown runs in a thread of its own: Fast DDS 2.14 can deadlock inside it (a remote
        participant's endpoints removed by its receive thread while its event thread checks that
        participant's liveliness: eProsima/Fast-DDS issue 6502, open; seen once as a command that never
        exited after a run). A command then goes on and exits without it (os._exit in the entry point).
        """
        if self._closed is not None:
            return self._wait_closed(timeout)
        self._closed = threading.Event()

        def teardown():
            try:
                self.executor.shutdown(timeout_sec=1.0)
                # The action clients first: destroy_node leaves them, and each holds the node, the node the
                # context, the context its DDS participant, alive until a garbage collection in some later
                # thread (in the test process, a participant left so checked every peer's liveliness and hung
                # a collection in the deadlock above).
                for client in self.actions.values():
                    client.destroy()
                self.node.destroy_node()
                rclpy.try_shutdown(context=self.context)
                self.context.destroy()
                self._thread.join(2.0)
            finally:
                self._closed.set()
        threading.Thread(target=teardown, name="rig-client-close", daemon=True).start()
        return self._wait_closed(timeout)

    def _wait_closed(self, timeout):
        if self._closed.wait(timeout):
            return True
        if timeout > 0:
            print(f"autocal: the ROS client's shutdown did not end within {timeout:g} s; left to the exit",
                  file=sys.stderr)
        return False
