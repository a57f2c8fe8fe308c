"""The emulators' shared life cycle (rig_sim.pty_link.PtyEmulator) on a real pseudo-terminal with pyserial."""

import os
import select

import pytest
import serial

from rostest_support import wait_for
from rig_sim.pty_link import PtyEmulator


class Echo(PtyEmulator):
    """Sends back every byte it reads, upper-cased."""

    thread_name = "echo-emulator"

    def _serve(self):
        while self._running.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if ready:
                os.write(self._master, os.read(self._master, 256).upper())


class Failing(PtyEmulator):
    thread_name = "failing-emulator"

    def _serve(self):
        raise RuntimeError("serve failed")


def test_the_port_is_served_behind_its_link_inside_the_context_and_gone_after(tmp_path):
    link = tmp_path / "port"
    with Echo(link) as emu:
        assert emu.path == str(link) and emu.serving
        with serial.Serial(emu.path, 19200, timeout=2.0) as port:
            port.write(b"ping\r")
            assert port.read_until(b"\r") == b"PING\r"
        assert emu.start() == str(link)  # a second start keeps the running port
    assert not emu.serving
    assert not os.path.lexists(link)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_an_error_that_ends_the_serving_thread_is_kept_and_stop_still_removes_the_port(tmp_path):
    link = tmp_path / "port"
    emu = Failing(link)
    try:
        emu.start()
        wait_for(lambda: not emu.serving, 5.0, message="the failing serving thread to end")
        assert isinstance(emu.error, RuntimeError) and str(emu.error) == "serve failed"
        assert os.path.islink(link)  # the port stays until stop(): a client sees silence
    finally:
        emu.stop()
    assert not os.path.lexists(link)
