"""SerialLink's reading thread: a refused real-time priority leaves it reading at normal priority, saying why."""

import threading

from imu_bridge.serial_link import SerialLink
from imu_bridge.testing import PseudoTerminal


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
