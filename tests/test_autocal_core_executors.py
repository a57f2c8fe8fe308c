"""autocal_core.executors.ThreadedExecutor: three topics at 20 Hz (a table client's state, joints and
diagnostics) into one node, every message taken without spinning (bench/executor_spin.py's measurement).

rclpy 7.1's own MultiThreadedExecutor spins there on a quiet machine (`python bench/executor_spin.py`: 98.7 %
of a core, up to 7735 futures kept), but not always: beside a busy core it once took 2 % (the queue it
resubmits from was empty when its turn came), so it is no control a test can count on."""

import importlib.util
import pathlib

# The benchmark's module by its path: bench/ on sys.path would shadow packages by its files' names.
_spec = importlib.util.spec_from_file_location(
    "executor_spin", pathlib.Path(__file__).resolve().parents[1] / "bench" / "executor_spin.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_every_message_is_taken_without_spinning():
    from autocal_core.executors import ThreadedExecutor

    cpu_share, longest, received, sent = bench.measure(ThreadedExecutor, seconds=2.0, rate=20.0)
    assert received == sent and cpu_share < 0.5 and longest <= 8, (received, sent, cpu_share, longest)
