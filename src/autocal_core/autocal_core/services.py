"""Service calls whose answers may be lost, and the probe that tells an action server has matched its client.

Fast DDS drops a service answer that a server sends before it has matched the client's response reader
("failed to send response"): a node started a moment before the call, or one on a loaded machine, loses the
first answers. A request is therefore sent again until one of them is answered. The same holds for an action
server and its goal's answer; a server that has answered a service client made after the action client has
matched the action client too (a participant's discovery data arrive in order), so the probe, a cancel of a
goal the server never had (it refuses it), asked until answered, tells a goal sent now will be heard.
"""

import itertools
import threading
import time
import uuid

from action_msgs.srv import CancelGoal

CALL_ATTEMPTS_S = (0.2, 0.4, 0.8)   # s before a request is sent again; then every last one of them


def call(client, request, timeout, closing=lambda: False, attempts=CALL_ATTEMPTS_S):
    """A service call from a thread beside the node's executor; None when the service is absent or silent (or
    the node closes).

    Asked again after each of `attempts` s, then every last one of them: the first answer to any of the
    requests is taken (a slow one is as good as the next); the requests left unanswered are forgotten.
    """
    deadline = time.monotonic() + timeout
    if not client.wait_for_service(timeout_sec=timeout):
        return None
    done = threading.Event()
    futures = []
    try:
        for attempt in itertools.chain(attempts, itertools.repeat(attempts[-1])):
            future = client.call_async(request)
            future.add_done_callback(lambda _: done.set())
            futures.append(future)
            if wait_event(done, max(0.0, min(attempt, deadline - time.monotonic())), closing):
                return next(f for f in futures if f.done()).result()
            if closing() or time.monotonic() >= deadline:
                return None
    finally:
        for future in futures:
            if not future.done():
                client.remove_pending_request(future)


def wait_event(event, timeout, closing=lambda: False):
    """Waits for an event, giving up early when the node shuts down (its threads must end)."""
    deadline = time.monotonic() + timeout
    while not event.wait(0.1):
        if closing() or time.monotonic() > deadline:
            return False
    return True


def probe_client(node, action_name, **kwargs):
    """The probe of an action (its cancel service); made after the action's client (see the module)."""
    return node.create_client(CancelGoal, f"{action_name}/_action/cancel_goal", **kwargs)


def served(probe, timeout, closing=lambda: False, attempts=CALL_ATTEMPTS_S):
    """True once the probe's action server has answered it within timeout s: it has matched the action's
    client, and a goal sent now is heard and answered."""
    request = CancelGoal.Request()
    request.goal_info.goal_id.uuid = list(uuid.uuid4().bytes)
    return call(probe, request, timeout, closing, attempts) is not None
