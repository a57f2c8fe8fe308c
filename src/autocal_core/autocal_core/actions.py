"""An rclpy ActionClient whose requests cannot lose their answers to another thread.

rclpy's ActionClient (Jazzy, rclpy 7.1) sends a goal, cancel or result request and only then files the
request's future; an answer that the executor takes in between, on another thread, finds no future and
is dropped ("Ignoring unexpected goal response"): the goal then never counts as accepted. That happens
whenever a goal is sent from a thread other than a single-threaded executor's own (a run's thread, a
command line's main thread, a multi-threaded executor). Here a request is sent and filed under one lock,
and the answers are handled under it too, so an answer always finds its future.
"""

import threading

from rclpy.action import ActionClient


class SafeActionClient(ActionClient):
    """ActionClient with its requests and their answers serialised (see the module's docstring)."""

    def __init__(self, *args, **kwargs):
        # Re-entrant: an answer's done callback may send the next request (get_result_async) at once.
        self._filing = threading.RLock()
        super().__init__(*args, **kwargs)

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        with self._filing:
            return super().send_goal_async(goal, feedback_callback=feedback_callback, goal_uuid=goal_uuid)

    def _cancel_goal_async(self, goal_handle):
        with self._filing:
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        with self._filing:
            return super()._get_result_async(goal_handle)

    async def execute(self, taken_data):
        feedback = taken_data.pop("feedback", None)
        answers = {k: v for k, v in taken_data.items()}
        if answers:
            with self._filing:
                # No await in the answers' part of ActionClient.execute: the lock is held without a yield.
                await super().execute(answers)
        if feedback is not None:
            await super().execute({"feedback": feedback})
