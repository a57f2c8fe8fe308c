"""How a node ends: its spin until a stop, then its ROS teardown (executors, nodes, context) bounded in time.

Fast DDS 2.14 can deadlock in a participant whose peers leave (eProsima/Fast-DDS issue 6502, open: its
receive thread removes a leaving peer's writer under the discovery mutex and waits for the event thread,
which waits for that mutex in a liveliness check); destroying a publisher or shutting the context down then
waits for ever. Seen once in the autocal command at a run's end. A node calls this last, after what it owns
(the bag, the table, the port) is closed: when the teardown does not end in time, the process leaves
without it (os._exit), saying so on stderr.
"""

import os
import sys
import threading

TIMEOUT_S = 5.0


def bounded(teardown, name, timeout=TIMEOUT_S):
    """Runs teardown() in a thread; its exception is raised here; past `timeout` s the process exits (code 0)."""
    done = threading.Event()
    failure = []

    def run():
        try:
            teardown()
        except BaseException as error:  # noqa: BLE001 - handed to the caller's thread
            failure.append(error)
        finally:
            done.set()
    threading.Thread(target=run, name="ros-teardown", daemon=True).start()
    if not done.wait(timeout):
        print(f"{name}: the ROS teardown did not end within {timeout:g} s; exiting without it", file=sys.stderr,
              flush=True)
        sys.stdout.flush()
        os._exit(0)
    if failure:
        raise failure[0]


def spin(run):
    """run() (an executor's spin) until a stop: Ctrl-C, SIGTERM, or the context shut down under it by a signal
    between two of the executor's waits (an RCLError then, not ExternalShutdownException). A real failure raises."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    try:
        run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise


def finish(name, nodes=(), executors=(), executor_timeout=2.0, timeout=TIMEOUT_S):
    """The node's ROS teardown through bounded(): executors shut down, nodes destroyed (an error reported, not
    raised: at exit, after the context is gone), the default context shut down."""
    import rclpy

    def run():
        for executor in executors:
            executor.shutdown(timeout_sec=executor_timeout)
        for node in nodes:
            try:
                node.destroy_node()
            except Exception as error:  # noqa: BLE001 - reported, the process ends anyway
                print(f"{name}: while destroying a node: {error!r}", file=sys.stderr)
        rclpy.try_shutdown()
    bounded(run, name, timeout)


def leave(code=0):
    """The process ends here without Python's own teardown (the modules' finalisation: 0.5 to 3 s with numpy,
    scipy and matplotlib loaded, on the exit path of every run), stdout and stderr flushed first. A node calls
    it after finish(), on its normal way out only (a failure's exception still ends it the usual way)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, ValueError):
            pass
    os._exit(code)
