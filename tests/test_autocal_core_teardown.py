"""autocal_core.teardown.bounded: a node's ROS teardown that never ends does not keep its process alive."""

import subprocess
import sys
import time

import pytest

from autocal_core import teardown

HANGING = ("import threading; from autocal_core import teardown; print('before', flush=True); "
           "teardown.bounded(threading.Event().wait, 'test_node', timeout=0.5); print('never')")


def test_a_teardown_that_hangs_ends_the_process_after_its_time_out_with_a_reason():
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", HANGING], capture_output=True, text=True, timeout=30)
    assert time.monotonic() - start < 20
    assert done.returncode == 0
    assert done.stdout.split() == ["before"]
    assert "test_node: the ROS teardown did not end within 0.5 s; exiting without it" in done.stderr


def test_a_teardown_that_ends_returns_and_its_error_reaches_the_caller():
    calls = []
    teardown.bounded(lambda: calls.append("done"), "test_node")
    assert calls == ["done"]
    with pytest.raises(RuntimeError, match="context gone"):
        teardown.bounded(lambda: (_ for _ in ()).throw(RuntimeError("context gone")), "test_node")


LEAVING = ("import atexit, sys; from autocal_core import teardown; atexit.register(lambda: print('finalised')); "
           "print('kept', end=''); sys.stderr.write('also kept'); teardown.leave(3)")


def test_leave_ends_the_process_with_its_code_and_its_output_flushed_without_python_teardown():
    # Piped output is block-buffered: only the flush in leave() gets it out before os._exit.
    done = subprocess.run([sys.executable, "-c", LEAVING], capture_output=True, text=True, timeout=30)
    assert done.returncode == 3
    assert done.stdout == "kept" and done.stderr == "also kept"    # no 'finalised': atexit handlers skipped
