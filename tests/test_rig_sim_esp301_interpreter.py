"""The ESP301 interpreter alone: lines in, replies out, on a hand-driven clock (no pty, no thread, no sleep)."""

import subprocess
import sys

import pytest

from rig_sim.esp301 import AxisConfig, Controller, Esp301Config

START = 100.0


class ManualClock:
    """Time that moves only when the test (or a WT/WS wait) moves it."""

    def __init__(self, t):
        self.t = t

    def __call__(self):
        return self.t

    def wait(self, until):
        self.t = max(self.t, until)


def controller(**axis1):
    clock = ManualClock(START)
    config = Esp301Config(axes=[AxisConfig(**axis1), AxisConfig(), AxisConfig(configured=False)])
    return Controller(config, clock=clock, wait=clock.wait), clock


def test_a_move_reads_back_along_its_trapezoid():
    esp, clock = controller()  # VA 10, AC = AG 100: 0.1 s ramps, 0.9 s at 10 deg/s for 10 deg
    assert esp.handle("VE?") == [esp.config.version]
    assert esp.handle("1MO;1pa 10;1MD?") == ["0"]
    clock.t = START + 0.55
    assert esp.handle("1TP;1TV;1MD?") == ["5.0000", "10.0000", "0"]
    clock.t = START + 2.0
    assert esp.handle("1TP;1TV;1MD?") == ["10.0000", "0.0000", "1"]
    assert esp.axis_state(1) == (10.0, 0.0, False)


def test_a_refused_command_answers_nothing_and_queues_its_code_with_the_servo_tick():
    esp, clock = controller(right_limit=2.0)
    clock.t = START + 0.5  # 1250 servo ticks of 400 us after power-up
    assert esp.handle("2PA5") == []  # motor off
    assert esp.handle("1MO;1PA5;1XX") == []  # beyond SR; no such command
    assert esp.errors() == [(213, "AXIS-2 MOTOR NOT ENABLED"), (106, "AXIS-1 POSITIVE SOFTWARE LIMIT DETECTED"),
                            (6, "COMMAND DOES NOT EXIST")]
    ticks = esp.config.tick_origin + 1250
    assert esp.handle("TB?;TE?") == [f"213, {ticks}, AXIS-2 MOTOR NOT ENABLED", "106"]
    assert esp.handle("TE?;TE?") == ["6", "0"]
    assert esp.axis_state(1) == (0.0, 0.0, False)


def test_a_wait_delays_the_rest_of_its_line_on_the_injected_clock():
    esp, clock = controller()
    assert esp.handle("1MO;1PA10;WT550;1TP;2WS;2TP") == ["5.0000", "0.0000"]
    assert clock.t == pytest.approx(START + 0.55)
    assert [command for _, command in esp.commands[-4:]] == ["WT550", "1TP", "2WS", "2TP"]
    assert [t - START for t, _ in esp.commands[-4:]] == pytest.approx([0.0, 0.55, 0.55, 0.55])
    assert esp.handle("1WS;1TP") == ["10.0000"]  # WS: until the move ends, 1.1 s after it began
    assert clock.t == pytest.approx(START + 1.1)


def test_the_interpreter_imports_no_pty_server():
    code = "import sys, rig_sim.esp301; print(sorted(m for m in sys.modules if m.startswith('rig_sim')))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert loaded.strip() == "['rig_sim', 'rig_sim.esp301', 'rig_sim.motion']"
