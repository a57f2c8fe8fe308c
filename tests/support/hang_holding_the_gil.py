"""Run by tests/test_hang_watchdog.py in a pytest of its own: a test that hangs in C holding the GIL."""

import ctypes


def test_hangs_in_c_holding_the_gil():
    # PyDLL keeps the GIL across the call (CDLL would release it): no Python thread runs for 120 s.
    ctypes.PyDLL(None).sleep(120)
