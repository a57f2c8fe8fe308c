"""The ESP301 interpreter alone: lines in, replies out, on a hand-driven clock (no pty, no thread, no sleep)."""

import subprocess
import sys

import pytest

from rig_sim import esp301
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


# Every command the interpreter implements, and one it does not.
MNEMONICS = sorted(esp301._AXIS_COMMANDS | esp301._NO_AXIS | {"XX"})


def _command_lines():
    from hypothesis import strategies as st

    number = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.floats(min_value=-1e-6, max_value=1e-6).map(lambda v: f"{v:.3e}"),
        st.sampled_from(["1e-300", "-1e-300", "1e300", "1e308", "+", "-", "0", "2", "", "?", "1.5.2", "x"]))
    command = st.tuples(st.sampled_from(["", "0", "1", "2", "3", "9"]), st.sampled_from(MNEMONICS), number)
    # Settings (tiny, huge) followed by a motion is where arithmetic breaks: drawn often, not left to chance.
    setting = st.tuples(st.sampled_from(["1", "2"]), st.sampled_from(["VA", "AC", "AG", "JK", "TJ"]), number)
    motion = st.tuples(st.sampled_from(["1", "2"]), st.sampled_from(["MV", "PA", "PR", "OR"]), number)
    command = st.one_of(command, setting, motion)
    return st.lists(st.lists(command.map("".join), min_size=1, max_size=6).map(";".join), min_size=1, max_size=8)


def gaps_between_lines():
    """The seconds between the lines of an example (the controller's clock runs between them)."""
    from hypothesis import strategies as st
    return st.lists(st.floats(min_value=0.0, max_value=100.0), min_size=8, max_size=8)


def interpret(lines, gaps):
    """The property's body: every line is answered or refused, positions stay finite, the controller answers."""
    import math
    esp, clock = controller()
    esp.handle("MO")   # the motors on: the moves are run, not refused
    for line, gap in zip(lines, gaps):
        clock.t += gap
        replies = esp.handle(line)
        assert all(isinstance(r, str) for r in replies)
        for axis in (1, 2):
            position, velocity, _ = esp.axis_state(axis)
            assert math.isfinite(position) and math.isfinite(velocity), (line, position, velocity)
    assert esp.handle("VE?") == [esp.config.version]
    assert all(isinstance(code, int) for code, _ in esp.errors())


def test_no_line_of_commands_makes_the_interpreter_raise():
    """Property: any line a host may send (any command, axis and value: huge, tiny, NaN, garbage) is answered
    or refused with an error code; the controller never raises, its positions stay finite, and it still
    answers afterwards. (AC1e-300 then MV once ended in an OverflowError inside the motion planner.)
    More examples than the suite's 300: tools/fuzz_esp301.py."""
    from hypothesis import example, given, settings

    @settings(max_examples=300, deadline=None)
    @example(["1AC1e-300;1MV+"], [0.0] * 8).via("seen once: an OverflowError in the velocity ramp")
    @example(["2JK1e-300;2TJ2;2PA10"], [1.0] * 8).via("an S-curve window of 1e302 s")
    @example(["AB0.0", "WS1e308;1OR7.0"], [0.0] * 8).via("seen in a soak: a wait of 1e308 ms, then an error's "
                                                         "timestamp at an infinite clock")
    @example(["AB0.0", "0DH1.3407807929942597e+155", "1PA0.0"], [0.0] * 8).via("a move of 1e155 deg")
    @given(_command_lines(), gaps_between_lines())
    def check(lines, gaps):
        interpret(lines, gaps)

    check()
