"""The runner's table (calib_sequencer.run.Table) on rotary_table's actions table/home, move_to, rotate and table/stop."""

import threading

from calib_interfaces.action import Home, MoveTo, Rotate
from std_srvs.srv import Trigger

from autocal_core import services
from autocal_core.actions import SafeActionClient

from calib_sequencer.run import GoalResult


class _Goal:
    """One table goal as the runner sees it, fed by the action client's future callbacks."""

    def __init__(self, notify):
        self._notify = notify
        self._lock = threading.Lock()
        self._handle = None
        self._accepted = None
        self._result = None
        self._steady = False
        self._cancel_asked = False

    def attach(self, future):
        """The future of send_goal_async."""
        future.add_done_callback(self._on_goal_response)

    def _on_goal_response(self, future):
        handle = future.result()
        with self._lock:
            self._handle = handle
            self._accepted = bool(handle.accepted)
            cancel = self._cancel_asked
        if handle.accepted:
            handle.get_result_async().add_done_callback(self._on_result)
            if cancel:
                handle.cancel_goal_async()
        self._notify()

    def _on_result(self, future):
        response = future.result()
        result = response.result
        self._result = GoalResult(status=response.status, success=bool(result.success),
                                  error_code=result.error_code, message=result.message)
        self._notify()

    def on_feedback(self, message):
        if getattr(message.feedback, "steady", False):
            self._steady = True
            self._notify()

    def accepted(self):
        return self._accepted

    def steady(self):
        return self._steady

    def result(self):
        return self._result

    def cancel(self):
        with self._lock:
            self._cancel_asked = True
            handle = self._handle
        if handle is not None and handle.accepted and self._result is None:
            handle.cancel_goal_async().add_done_callback(lambda _: self._notify())


ACTIONS = ("table/home", "table/move_to", "table/rotate")


class TableClient:
    """Sends the runner's table goals through the node's action clients; notify wakes the waiting run."""

    def __init__(self, node, callback_group, notify, closing=lambda: False):
        # Goals go from the run's thread while the executor's threads take the answers: SafeActionClient.
        self.node = node
        self.notify = notify
        self.closing = closing
        self.home_client = SafeActionClient(node, Home, "table/home", callback_group=callback_group)
        self.move_client = SafeActionClient(node, MoveTo, "table/move_to", callback_group=callback_group)
        self.rotate_client = SafeActionClient(node, Rotate, "table/rotate", callback_group=callback_group)
        self.stop_client = node.create_client(Trigger, "table/stop", callback_group=callback_group)
        # Made after the action clients (see missing): each asks its server to cancel a goal it never had.
        self.probes = [services.probe_client(node, name, callback_group=callback_group) for name in ACTIONS]

    def missing(self, timeout):
        """The first table action not served within timeout s (None when all are): discovered, and matched.

        wait_for_server sees the server from this side only. A server that has not yet matched this node's
        readers sends its answer into the void: the goal runs on the table, the run never hears it was
        accepted and aborts (possible for the first HOME right after the graph starts on a loaded machine).
        A server that has answered the probe has matched the action client too (autocal_core.services).
        """
        clients = (self.home_client, self.move_client, self.rotate_client)
        for client, probe, name in zip(clients, self.probes, ACTIONS):
            if not client.wait_for_server(timeout_sec=timeout):
                return name
            if not services.served(probe, timeout, self.closing):
                return name
        return None

    def _send(self, client, goal, stops):
        # The sender's name: the table stops a goal whose sender has left the graph (docs/contracts.md).
        goal.client = self.node.get_fully_qualified_name()
        goal.stop_count = -1 if stops is None else int(stops)
        sent = _Goal(self.notify)
        sent.attach(client.send_goal_async(goal, feedback_callback=sent.on_feedback))
        return sent

    def home(self, stops=None):
        return self._send(self.home_client, Home.Goal(), stops)

    def move_to(self, inner, outer, stops=None):
        return self._send(self.move_client, MoveTo.Goal(inner_angle=float(inner), outer_angle=float(outer)), stops)

    def rotate(self, inner_rate, outer_rate, duration, stops=None):
        return self._send(self.rotate_client, Rotate.Goal(inner_rate=float(inner_rate), outer_rate=float(outer_rate),
                                                          duration=float(duration)), stops)

    def stop(self, timeout):
        response = services.call(self.stop_client, Trigger.Request(), timeout, self.closing)
        return None if response is None else response.message
