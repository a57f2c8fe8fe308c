"""The ESP301 emulator, driven over its pseudo-terminal with pyserial as a real client would."""

import math
import os
import re
import time

import numpy as np
import pytest
import serial
from hypothesis import given, settings, strategies as st

from rostest_support import wait_for
from rig_sim.esp301 import AxisConfig, Controller, Esp301Config, error_text
from rig_sim.esp301_server import Esp301Emulator
from rig_sim.motion import AxisMotion, plan_move, plan_velocity


@pytest.fixture
def rig(tmp_path):
    """An emulator behind a stable link and a pyserial port on it; both closed even on failure."""
    emulators, ports = [], []

    def make(config=None):
        emu = Esp301Emulator(config, link_path=tmp_path / "esp301")
        emulators.append(emu)
        path = emu.start()
        port = serial.Serial(path, 19200, rtscts=True, timeout=0.4)
        ports.append(port)
        return emu, port

    yield make
    for port in ports:
        port.close()
    for emu in emulators:
        emu.stop()


def ask(port, line):
    """Sends one line; returns the reply without CR LF, or None on a read time-out."""
    port.reset_input_buffer()
    port.write(line.encode() + b"\r")
    reply = port.read_until(b"\r\n")
    return reply[:-2].decode() if reply.endswith(b"\r\n") else None


def send(port, line):
    port.write(line.encode() + b"\r")


def pop_error(port):
    code, _, text = ask(port, "TB?").split(", ", 2)
    return int(code), text


def trapezoid(distance, vmax, accel, decel):
    """Independent closed form of a rest-to-rest trapezoidal move: position(t) for t >= 0."""
    sign, length = math.copysign(1.0, distance), abs(distance)
    peak = min(vmax, math.sqrt(2 * length * accel * decel / (accel + decel)))
    t1, t3 = peak / accel, peak / decel
    t2 = (length - peak ** 2 / (2 * accel) - peak ** 2 / (2 * decel)) / peak

    def position(t):
        if t <= 0:
            return 0.0
        if t < t1:
            s = 0.5 * accel * t * t
        elif t < t1 + t2:
            s = 0.5 * accel * t1 * t1 + peak * (t - t1)
        elif t < t1 + t2 + t3:
            r = t1 + t2 + t3 - t
            s = length - 0.5 * decel * r * r
        else:
            s = length
        return sign * s
    return position, t1 + t2 + t3


def test_identity_and_empty_error_queue(rig):
    emu, port = rig()
    assert ask(port, "VE?") == "ESP301 Version 1.1.1 16/01/14"
    assert re.fullmatch(r"URS150BPP, SN\w+", ask(port, "1ID?"))
    assert re.fullmatch(r"URS150BPP, SN\w+", ask(port, " 02id? "))
    assert re.fullmatch(r"0, -?\d+, NO ERROR DETECTED", ask(port, "TB?"))
    assert ask(port, "TE?") == "0"
    assert ask(port, "0TP") == "0.0000, 0.0000, 0.000"
    assert ask(port, "1sn?") == "7"
    assert ask(port, "1MO?") == "0"
    assert ask(port, "TS") == "@"  # nothing moving, no motor on
    assert emu.commands[-1][1] == "TS"


@pytest.mark.parametrize("line, code, text", [
    ("1XX", 6, "COMMAND DOES NOT EXIST"),
    ("1XY?", 6, "COMMAND DOES NOT EXIST"),
    ("5TP", 9, "AXIS NUMBER OUT OF RANGE"),
    ("PA10", 37, "AXIS NUMBER MISSING"),
    ("1PA", 38, "COMMAND PARAMETER MISSING"),
    ("1PAabc", 7, "PARAMETER OUT OF RANGE"),
    ("1PA10", 113, "AXIS-1 MOTOR NOT ENABLED"),
    ("2MV+", 213, "AXIS-2 MOTOR NOT ENABLED"),
    ("1VA50", 110, "AXIS-1 MAXIMUM VELOCITY EXCEEDED"),
    ("2AC200", 211, "AXIS-2 MAXIMUM ACCELERATION EXCEEDED"),
    ("3PA1", 300, "AXIS-3 MOTOR TYPE NOT DEFINED"),
])
def test_bad_input_is_silent_and_queues_its_error(rig, line, code, text):
    _, port = rig()
    assert ask(port, line) is None  # silence: a read time-out
    assert pop_error(port) == (code, text)
    assert pop_error(port) == (0, "NO ERROR DETECTED")


def test_error_fifo_holds_ten_and_te_pops_them(rig):
    _, port = rig()
    send(port, ";".join(["1XX"] * 5 + ["5TP"] * 7))
    assert ask(port, "TE?") == "6"
    codes = [int(ask(port, "TE?")) for _ in range(10)]
    assert codes == [6] * 4 + [9] * 5 + [0]


def test_tb_timestamps_are_servo_ticks_that_wrap_negative(rig):
    _, port = rig(Esp301Config(tick_origin=2 ** 31 - 100))  # 100 ticks = 40 ms before the wrap
    t0 = time.monotonic()
    send(port, "1XX")
    wait_for(lambda: time.monotonic() - t0 > 0.1, 2)
    send(port, "1XX")
    (_, first, _), (_, second, _) = ask(port, "TB?").split(", "), ask(port, "TB?").split(", ")
    assert int(first) > 0 and int(second) < 0


def test_move_follows_the_trapezoidal_profile(rig):
    emu, port = rig()
    send(port, "1MO;1VA20;1AC80;1AG40")
    assert ask(port, "1AG?") == "40.0000"
    send(port, "1PA30")
    wait_for(lambda: emu.commands[-1][1] == "1PA30", 2)
    start = emu.commands[-1][0]
    profile, duration = trapezoid(30.0, 20.0, 80.0, 40.0)
    assert duration == pytest.approx(0.25 + 1.5 - 0.375 + 0.5)
    samples = 0
    while time.monotonic() < start + duration + 0.3:
        before = time.monotonic()
        position = float(ask(port, "1TP"))
        after = time.monotonic()
        # The reply shows the position at some instant between sending and receiving it.
        assert profile(before - start) - 1e-3 <= position <= profile(after - start) + 1e-3
        samples += 1
    assert samples > 3
    assert ask(port, "1MD?") == "1" and ask(port, "1TP") == "30.0000" and ask(port, "1TV") == "0.0000"
    # The library view agrees with the profile to rounding.
    times = start + np.linspace(0, duration, 200)
    positions = emu.axis_state(1, times)[0]
    assert np.max(np.abs(positions - [profile(t - start) for t in times])) < 1e-9


def test_md_reads_zero_while_moving_and_retarget_goes_to_the_new_target(rig):
    emu, port = rig()
    send(port, "0MO;1VA40;1AC160;1AG160")
    send(port, "1PA100")
    assert ask(port, "1MD?") == "0"
    assert ord(ask(port, "TS")) & 0x11 == 0x11
    wait_for(lambda: float(ask(port, "1TP")) > 20, 5)
    send(port, "1PA-10")
    wait_for(lambda: ask(port, "1MD?") == "1", 10)
    assert ask(port, "1TP") == "-10.0000"
    low, high = emu.axis_extremes(1)
    assert low == pytest.approx(-10.0) and 20 < high < 100


def test_mv_reaches_va_and_st_decelerates_to_rest(rig):
    emu, port = rig()
    send(port, "2MO;2VA10;2AC100;2AG50")
    send(port, "2MV-")
    wait_for(lambda: ask(port, "2TV") == "-10.0000", 3)
    assert ask(port, "2MD?") == "0"
    send(port, "2ST")
    wait_for(lambda: emu.commands[-1][1] == "2ST", 2)
    t_stop = emu.commands[-1][0]
    position_at_stop = emu.axis_state(2, t_stop)[0]
    wait_for(lambda: ask(port, "2MD?") == "1", 3)
    # ST stops with AG: the ramp from 10 deg/s at 50 deg/s^2 covers 1 deg in 0.2 s.
    assert float(ask(port, "2TP")) == pytest.approx(position_at_stop - 1.0, abs=1e-3)


def test_abort_stops_every_axis_at_once(rig):
    emu, port = rig()
    send(port, "0MO;1MV+;2MV-")
    wait_for(lambda: emu.axis_state(2)[1] < -5, 3)
    send(port, "AB")
    wait_for(lambda: emu.commands[-1][1] == "AB", 2)
    t_abort = emu.commands[-1][0]
    assert ask(port, "TS") == "P"  # motors on, nothing moving
    for axis in (1, 2):
        assert emu.axis_state(axis)[0] == pytest.approx(emu.axis_state(axis, t_abort)[0], abs=1e-9)
        assert emu.axis_state(axis)[1] == 0.0


def test_software_limits_refuse_targets_and_stop_moves(rig):
    emu, port = rig()
    send(port, "1MO;1SL-20;1SR15;1VA40;1AC160;1AG160")
    assert ask(port, "1SR?") == "15.0000"
    assert ask(port, "1PA16") is None
    assert pop_error(port) == (106, "AXIS-1 POSITIVE SOFTWARE LIMIT DETECTED")
    assert ask(port, "1PR-21") is None
    assert pop_error(port) == (107, "AXIS-1 NEGATIVE SOFTWARE LIMIT DETECTED")
    send(port, "1MV+")
    wait_for(lambda: ask(port, "1MD?") == "1", 3)
    assert ask(port, "1TP") == "15.0000"
    assert pop_error(port)[0] == 106
    assert emu.axis_extremes(1)[1] == pytest.approx(15.0)


def test_ws_blocks_the_rest_of_the_line_until_the_axis_stands(rig):
    emu, port = rig()
    send(port, "1MO;1VA20;1AC100;1AG100")
    assert ask(port, "1MO?") == "1"
    port.timeout = 3.0
    sent = time.monotonic()
    reply = ask(port, "1PA10;1WS100;1TP")
    elapsed = time.monotonic() - sent
    assert reply == "10.0000"
    assert elapsed >= 0.7 + 0.1  # 0.7 s of motion, then 100 ms
    sent = time.monotonic()
    assert ask(port, "WT300;1MD?") == "1"
    assert time.monotonic() - sent >= 0.3


def test_home_and_define_home(rig):
    _, port = rig()
    send(port, "1MO;1DH25")
    assert ask(port, "1TP") == "25.0000"
    send(port, "1OR1")
    assert ask(port, "1MD?") == "0"
    assert ask(port, "1PA3") is None
    assert pop_error(port) == (130, "AXIS-1 COMMAND NOT ALLOWED DURING HOMING")
    wait_for(lambda: ask(port, "1MD?") == "1", 6)
    assert ask(port, "1TP") == "0.0000"


def test_home_goes_to_the_nearest_switch_of_a_turning_stage(rig):
    emu, port = rig()
    send(port, "2MO;2VA40;2AC160;2AG160;2PA300")
    wait_for(lambda: ask(port, "2MD?") == "1", 12)
    send(port, "2OR1")
    wait_for(lambda: ask(port, "2MD?") == "1", 6)
    assert ask(port, "2TP") == "0.0000"
    # 60 degrees on to the switch at one turn, not 300 back: the cable stays wound by a turn.
    assert emu.axis_motion(2, physical=True)[0] == pytest.approx(360.0)
    assert emu.axis_extremes(2) == pytest.approx((0.0, 360.0))


def test_motor_off_stops_and_refuses_motion(rig):
    emu, port = rig()
    send(port, "1MO;1MV+")
    wait_for(lambda: emu.axis_state(1)[1] > 1, 2)
    send(port, "1MF")
    assert ask(port, "1MO?") == "0" and ask(port, "1MD?") == "1"
    assert ask(port, "1PR5") is None
    assert pop_error(port) == (113, "AXIS-1 MOTOR NOT ENABLED")


def test_s_curve_limits_jerk_and_reaches_the_target(rig):
    emu, port = rig()
    send(port, "1MO;1TJ2;1VA30;1AC100;1AG100;1JK1000")
    assert ask(port, "1TJ?") == "2"
    send(port, "1PA45")
    wait_for(lambda: emu.commands[-1][1] == "1PA45", 2)
    start = emu.commands[-1][0]
    assert ask(port, "1TJ1") is None
    assert pop_error(port) == (132, "AXIS-1 INVALID TRAJECTORY MODE FOR MOVING")
    times = start + np.arange(0.0, 2.5, 0.001)
    pos, vel, acc = emu.axis_motion(1, times)
    jerk = np.diff(acc) / 0.001
    assert np.max(np.abs(vel)) <= 30 + 1e-6 and np.max(np.abs(acc)) <= 100 + 1e-6
    assert np.max(np.abs(jerk)) <= 1000 * 1.001
    assert np.all(np.diff(pos) >= -1e-12) and pos[-1] == pytest.approx(45.0)
    wait_for(lambda: ask(port, "1MD?") == "1", 4)
    assert ask(port, "1TP") == "45.0000"


def test_fault_no_reply_executes_but_stays_silent(rig):
    emu, port = rig()
    emu.set_fault("no_reply")
    assert ask(port, "VE?") is None
    send(port, "1MO")
    wait_for(lambda: emu.commands[-1][1] == "1MO", 2)
    emu.restore()
    assert ask(port, "1MO?") == "1"


def test_fault_garbled_replies_are_still_lines_but_wrong(rig):
    emu, port = rig()
    emu.set_fault("garbled")
    for _ in range(5):
        reply = ask(port, "VE?")
        assert reply is not None and reply != "ESP301 Version 1.1.1 16/01/14"
        assert len(reply) == len("ESP301 Version 1.1.1 16/01/14")
    emu.restore()
    assert ask(port, "VE?") == "ESP301 Version 1.1.1 16/01/14"


def test_fault_stall_after_a_limit_hit(rig):
    emu, port = rig(Esp301Config(stall_after_limit_s=1.5))
    emu.set_fault("stall_after_limit")
    send(port, "1MO;1SR2;1VA40;1AC160;1AG160;1MV+")
    wait_for(lambda: emu.axis_state(1)[0] >= 2.0, 3)
    port.timeout = 5.0
    assert ask(port, "1TP") == "2.0000"
    answered = time.monotonic()
    hit = emu.controller.last_limit_time
    assert hit is not None and answered >= hit + 1.5  # nothing read for 1.5 s after the hit


def test_fault_vanish_removes_the_port_and_restore_brings_it_back(rig):
    emu, port = rig()
    path = emu.path
    emu.set_fault("vanish")
    assert not os.path.exists(path)
    with pytest.raises(serial.SerialException):
        port.write(b"VE?\r")
        port.read(1)
    emu.restore()
    assert os.path.exists(path)
    port.close()
    again = serial.Serial(path, 19200, rtscts=True, timeout=0.4)
    try:
        assert ask(again, "VE?") == "ESP301 Version 1.1.1 16/01/14"
    finally:
        again.close()


def test_a_new_start_brings_a_vanished_port_back(rig):
    emu, port = rig()
    emu.set_fault("vanish")
    assert not os.path.exists(emu.path)
    assert emu.start() == emu.path and os.path.exists(emu.path) and emu.fault is None


def test_narrowed_limits_stop_an_axis_where_it_stands(rig):
    emu, port = rig()
    send(port, "1MO;1VA40;1AC160;1AG160;1PA20")
    wait_for(lambda: ask(port, "1MD?") == "1", 5)
    send(port, "1SR10;1MV+")
    assert ask(port, "1TP") == "20.0000" and ask(port, "1MD?") == "1"
    assert pop_error(port) == (106, "AXIS-1 POSITIVE SOFTWARE LIMIT DETECTED")
    send(port, "1MV-")  # inward is allowed
    wait_for(lambda: float(ask(port, "1TP")) < 19, 3)


def test_reply_latency_and_stalled_replies_are_configurable(rig):
    _, port = rig(Esp301Config(reply_latency_s=0.05, slow_reply_probability=1.0, slow_reply_s=0.2))
    port.timeout = 2.0
    for _ in range(3):
        sent = time.monotonic()
        assert ask(port, "VE?") == "ESP301 Version 1.1.1 16/01/14"
        assert time.monotonic() - sent >= 0.25


def test_replies_are_lost_and_garbled_at_their_rates(rig):
    emu, port = rig(Esp301Config(seed=7, lost_reply_probability=0.2, garbled_reply_probability=0.2))
    good = "ESP301 Version 1.1.1 16/01/14"
    port.timeout = 0.1
    replies = [ask(port, "VE?") for _ in range(200)]
    lost, garbled = replies.count(None), sum(r is not None and r != good for r in replies)
    # Binomial(200, 0.2) and Binomial(~160, 0.2): well inside 5 sigma of 40 and 32.
    assert 12 <= lost <= 68 and 8 <= garbled <= 58, (lost, garbled)
    assert lost + garbled < 200 and all(len(r) == len(good) for r in replies if r is not None)


def test_every_code_has_its_text():
    assert error_text(0) == "NO ERROR DETECTED"
    assert error_text(215) == "AXIS-2 MAXIMUM JERK EXCEEDED"
    assert error_text(104) == "AXIS-1 POSITIVE HARDWARE LIMIT DETECTED"


@settings(max_examples=200, deadline=None)
@given(st.lists(st.text(alphabet="0123PATRMVOSDHWXYZ?+-,.;59 ", max_size=20), max_size=8))
def test_any_input_never_breaks_the_interpreter(lines):
    config = Esp301Config(axes=[AxisConfig(), AxisConfig(), AxisConfig(configured=False)])
    controller = Controller(config, wait=lambda t: None)
    replies = []
    for line in lines:
        controller.execute(line, replies.append)
    controller.execute("VE?", replies.append)
    assert replies[-1] == config.version
    assert len(controller.fifo) <= 10


@settings(max_examples=300, deadline=None)
@given(p=st.floats(-500, 500), v=st.floats(-40, 40), target=st.floats(-500, 500),
       vmax=st.floats(0.5, 40), accel=st.floats(1, 160), decel=st.floats(1, 160))
def test_planned_moves_end_at_rest_on_target_within_the_limits(p, v, target, vmax, accel, decel):
    motion = AxisMotion(p)
    pieces = plan_move(0.0, p, v, target, vmax, accel, decel)
    motion.replace_from(0.0, pieces)
    assert pieces[-1].p0 == target and pieces[-1].v0 == 0.0
    for a, b in zip(pieces, pieces[1:]):  # continuous position and velocity
        end = a.end_state()
        assert end[0] == pytest.approx(b.p0, abs=1e-6) and end[1] == pytest.approx(b.v0, abs=1e-6)
    for piece in pieces:
        assert abs(piece.a0) <= max(accel, decel) + 1e-9
        assert abs(piece.v0) <= max(vmax, abs(v)) + 1e-9
    end = max(motion.end_time(), 0.0)
    assert motion.state(end + 1)[0] == target


@given(v=st.floats(-40, 40), v_target=st.floats(-40, 40))
def test_velocity_plans_reach_the_commanded_velocity(v, v_target):
    pieces = plan_velocity(0.0, 0.0, v, v_target, 50.0, 80.0)
    assert pieces[-1].v0 == v_target and pieces[-1].a0 == 0.0
    assert pieces[-1].t0 <= abs(v) / 80.0 + abs(v_target) / 50.0 + 1e-9


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(0.05, 1.5), st.floats(-200, 200), st.booleans()), min_size=1, max_size=4),
       st.floats(0.02, 0.3))
def test_vectorised_s_curve_equals_the_scalar_evaluation(commands, smoothing):
    motion = AxisMotion(0.0)
    motion.smoothing = smoothing
    t = 0.0
    for gap, value, indefinite in commands:
        t += gap
        p, v, _ = motion.base_state(t)
        pieces = (plan_velocity(t, p, v, math.copysign(20.0, value), 100.0, 80.0) if indefinite
                  else plan_move(t, p, v, value, 30.0, 100.0, 80.0))
        motion.replace_from(t, pieces)
    times = np.linspace(-0.5, t + 3.0, 500)
    vectorised = motion.states(times)
    scalar = np.array([motion.state(x) for x in times]).T
    for a, b in zip(vectorised, scalar):
        np.testing.assert_allclose(a, b, atol=1e-9)
