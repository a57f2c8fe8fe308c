"""SerialLink's reading thread: a refused real-time priority leaves it reading at normal priority, saying why;
a port that appears after the link started is opened as it appears."""

import threading
import time

from imu_bridge.serial_link import SerialLink
from imu_bridge.testing import PseudoTerminal
from rostest_support import wait_for


def test_a_refused_priority_reads_at_normal_priority_and_says_why(tmp_path):
    got = threading.Event()
    warnings = []
    with PseudoTerminal(tmp_path / "imu") as pty:
        # 100 is outside SCHED_FIFO's 1-99: the kernel refuses it (EINVAL) whoever asks.
        link = SerialLink(str(tmp_path / "imu"), 921600, lambda data, now: got.set(), priority=100,
                          log=lambda level, text: warnings.append((level, text))).start()
        try:
            for _ in range(200):                 # until the link has the port open and reads (10 s at most)
                pty.write(b"x" * 10)
                if got.wait(0.05):
                    break
            assert got.is_set(), "nothing read"
        finally:
            link.stop()
    assert link.scheduling.startswith("normal (SCHED_FIFO 100 refused: "), link.scheduling
    assert [level for level, text in warnings if "SCHED_FIFO" in text] == ["warn"], warnings


def test_a_port_that_appears_later_is_opened_at_once_not_after_a_back_off(tmp_path):
    """A port missing at start (a simulator still starting, a unit not plugged in yet) opens as it appears:
    with a 5 s back-off the link would otherwise wait seconds after it came."""
    got = threading.Event()
    path = tmp_path / "imu"
    link = SerialLink(str(path), 921600, lambda data, now: got.set(), min_backoff_s=5.0, max_backoff_s=5.0).start()
    try:
        wait_for(lambda: link.state == "lost", 5, message="the link to find no port")
        assert "cannot open" in link.last_error, link.last_error
        with PseudoTerminal(path) as pty:
            appeared = time.monotonic()
            wait_for(lambda: link.state == "open", 2.0, message="the port opened within 2 s of appearing")
            opened = time.monotonic() - appeared
            for _ in range(100):
                pty.write(b"x")
                if got.wait(0.05):
                    break
            assert got.is_set(), "nothing read"
        print(f"opened {opened:.3f} s after the port appeared")
    finally:
        link.stop()
