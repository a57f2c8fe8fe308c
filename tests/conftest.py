"""Test-wide fixtures: every ROS participant of a test run stays on loopback in the run's own domain."""

import faulthandler
import gc
import importlib.util
import os
import pathlib
import sys

import pytest

from autocal_core import dds
from rostest_support import NodeProcess, ros_environment, stop_spinning

# In-process rclpy (test nodes) must see the same profile as the node processes.
if not os.environ.get("ROS_DOMAIN_ID"):
    raise RuntimeError("run the tests through ./run_tests: it gives the run a ROS_DOMAIN_ID of its own")
_ros = ros_environment()
for _name in [k for k in os.environ if k.startswith("ROS_") and k not in _ros]:
    del os.environ[_name]
os.environ.update({k: v for k, v in _ros.items() if k.startswith(("RMW_", "FASTRTPS_", "FASTDDS_", "ROS_"))})
# ... with the lease of a node that serves (autocal_core.dds): the test process talks to every node of every
# test, and each of them checks its liveliness once a lease; it is never killed under a goal it sent.
_serving = str(dds.serving_profile(os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"]))
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = _serving

# The store's throwaway PostgreSQL cluster (pg_cluster, pg_url), one implementation: its package's fixtures.
_spec = importlib.util.spec_from_file_location(
    "autocal_store_test_fixtures",
    pathlib.Path(__file__).resolve().parents[1] / "src" / "autocal_store" / "test" / "conftest.py")
_store_fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_store_fixtures)
pg_cluster, pg_url = _store_fixtures.pg_cluster, _store_fixtures.pg_url


# A test still running after HANG_S s ends the run with every thread's stack, even when it hangs holding the GIL
# (pytest-timeout's thread then never runs: seen in a soak, a garbage collection inside the Fast DDS deadlock).
# faulthandler's watchdog is a C thread: it needs no GIL to print the stacks and exit. (Reading running threads'
# frames without the GIL can crash, tests/stall_watch.py: here only when the run is ending anyway.)
HANG_S = float(os.environ.get("AUTOCAL_TEST_HANG_S", "900"))   # the variable: tests/test_hang_watchdog.py


def _stderr_fd(config):
    """The run's own stderr: while a test runs, pytest's capture points fd 2 at a file that an exit loses."""
    capture = getattr(config.pluginmanager.getplugin("capturemanager"), "_global_capturing", None)
    saved = getattr(getattr(capture, "err", None), "targetfd_save", None)
    return saved if isinstance(saved, int) else sys.__stderr__.fileno()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    faulthandler.dump_traceback_later(HANG_S, exit=True, file=_stderr_fd(item.config))
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


@pytest.fixture
def ros_context():
    """A private rclpy context for the test's own nodes, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    yield context
    # What the test left (action clients, nodes in reference cycles) is collected now, while the context is
    # valid, not by a garbage collection in a later test; then the context's DDS participant is deleted. A
    # participant left alive checks the liveliness of every later test's nodes, one side of the Fast DDS
    # deadlock (autocal_core/dds.py), and a collection of its objects then hung in it (soaks, 2026-12-24).
    gc.collect()
    rclpy.try_shutdown(context=context)
    context.destroy()


@pytest.fixture
def node_processes(tmp_path):
    """Starts node processes for a test and ends every one of them, even when the test fails."""
    started = []

    def start(package, args=(), name=None, env=None, command=None):
        proc = NodeProcess(package, args, name=name, env=env, log_dir=tmp_path,
                           command=command)
        started.append(proc)
        return proc

    yield start
    for proc in reversed(started):
        proc.close()


@pytest.fixture
def spinning_node(ros_context):
    """A test node spun in a background thread (for clients that wait on futures)."""
    import threading

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    node = Node("test_client", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    stop_spinning(executor, thread)
    node.destroy_node()
