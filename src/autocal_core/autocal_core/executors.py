"""A multi-threaded executor that does not spin hot while a callback waits for a free thread.

rclpy 7.1's MultiThreadedExecutor (Jazzy's) hands each ready callback to its thread pool as a Task
and, on its next turn, yields every task that is neither done nor executing first, without waiting on
anything. A task still in the pool's queue is such a task: it is submitted again, appended to the
executor's list of futures again, and the turn ends at once; the spin thread loops like that, the list
and its per-turn copy growing, until a worker starts the task, and the workers need the GIL the loop
holds. Seen from the outside the process stops running for a second and more: a test's table client
doing it kept the emulator (a thread of the same process) from answering, and the table node called
the controller silent (CI, a quiet machine: "controller link lost: NO REPLY WITHIN 1 S" in ten tests).

ThreadedExecutor submits a task once; when rclpy yields a task that is still queued, the spin thread
waits for a worker to start it (it would have nothing else to hand out: the pool is busy) instead of
submitting it again.
"""

import threading

from rclpy.executors import (ConditionReachedException, ExternalShutdownException, MultiThreadedExecutor,
                             ShutdownException, TimeoutException)

QUEUED_WAIT_S = 0.05   # how long the spin thread waits, a turn, for a queued task to start


class ThreadedExecutor(MultiThreadedExecutor):
    """rclpy's MultiThreadedExecutor (same arguments), each ready task submitted to the pool once."""

    def __init__(self, num_threads=None, *, context=None):
        super().__init__(num_threads, context=context)
        self._queued = {}   # task -> Event set when a worker starts it; gone when the worker is done
        self._queued_lock = threading.Lock()

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False):
        try:
            task, _, _ = self.wait_for_ready_callbacks(timeout_sec, None, wait_condition)
        except (ExternalShutdownException, ShutdownException, TimeoutException, ConditionReachedException):
            return
        with self._queued_lock:
            started = self._queued.get(task)
            if started is None:
                started = self._queued[task] = threading.Event()
                submit = True
            else:
                submit = False
        if not submit:
            started.wait(QUEUED_WAIT_S)
            return
        self._executor.submit(self._run, task, started)
        if task not in self._futures:
            self._futures.append(task)
        for future in [f for f in self._futures if f.done()]:
            self._futures.remove(future)
            future.result()  # raises what the callback raised, as rclpy's executor does

    def _run(self, task, started):
        started.set()
        try:
            task()
        finally:
            # A coroutine that awaits something stays pending: rclpy yields it again, and it is submitted anew.
            with self._queued_lock:
                self._queued.pop(task, None)
