"""A test that hangs in C while holding the GIL ends the run with every thread's stack (tests/conftest.py).

pytest-timeout's thread never runs then (seen in a soak: a garbage collection blocked inside the Fast DDS
deadlock held the GIL, and the round hung for ever). faulthandler's C watchdog needs no GIL.
"""

import os
import subprocess
import sys
import time

from rostest_support import ROOT


def test_a_hang_holding_the_gil_ends_the_run_with_the_stacks():
    env = dict(os.environ, AUTOCAL_TEST_HANG_S="3")
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "pytest", "-q",
                           str(ROOT / "tests" / "support" / "hang_holding_the_gil.py")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=100)
    took = time.monotonic() - started
    assert done.returncode != 0
    assert "Timeout (0:00:03)!" in done.stderr, done.stderr[-2000:]
    assert "hang_holding_the_gil.py" in done.stderr and "test_hangs_in_c_holding_the_gil" in done.stderr
    assert took < 60, f"the run took {took:.1f} s"
