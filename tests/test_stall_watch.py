"""The suite's stall watch (tests/stall_watch.py, loaded by pytest.ini) sees the test process stop running,
and where it was."""

import re
import time

import pytest

import stall_watch
from rostest_support import wait_for


def _hold_the_gil(seconds):
    """Regular-expression backtracking: one C call that keeps the GIL until it is done (its time doubles with
    each character); calls grow until one has lasted `seconds`."""
    size = 18
    while True:
        start = time.monotonic()
        re.match(r"(a*)*b", "a" * size)
        if time.monotonic() - start >= seconds:
            return
        size += 1


@pytest.mark.stalls("holds the GIL to be seen doing it")
def test_a_call_that_holds_the_gil_is_a_stall_with_its_stack(request):
    watch = stall_watch.watch()   # the session's
    assert watch is not None, "pytest.ini loads the stall_watch plugin"
    before = len(watch.stalls)
    _hold_the_gil(1.5 * watch.limit_s)
    wait_for(lambda: len(watch.stalls) > before, 5, message="a stall recorded")
    late, test, _, stacks, expected = watch.stalls[-1]
    assert late >= watch.limit_s and test == request.node.nodeid and expected
    # The stacks just after the stall: the main thread is on in this test (waiting for the record).
    assert "test_a_call_that_holds_the_gil_is_a_stall_with_its_stack" in stacks and "MainThread" in stacks
    assert any("on purpose" in line and request.node.nodeid in line for line in watch.summary())
