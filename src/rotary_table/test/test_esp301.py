"""The ESP301 driver against the rig_sim emulator on a real pseudo-terminal: protocol, errors, faults."""

import threading
import time

import pytest
from rig_sim.esp301 import AxisConfig, Esp301Config
from rig_sim.esp301_server import Esp301Emulator

from rotary_table.esp301 import (
    AxisSettings, ControllerError, Esp301, GarbledReplyError, NoReplyError, PortError)
from rostest_support import wait_for

SETTINGS = AxisSettings(max_speed=40, max_accel=160, speed=30, accel=100, decel=100, jerk=1000)


@pytest.fixture
def emulator(tmp_path):
    emu = Esp301Emulator(link_path=tmp_path / "esp301")
    emu.start()
    yield emu
    emu.stop()


@pytest.fixture
def driver(emulator):
    d = Esp301(emulator.path, 19200, timeout=0.3)
    yield d
    d.close()


def _texts(emulator, since=0):
    return [text for _, text in emulator.commands[since:]]


def test_start_up_sequence_on_the_wire(emulator, driver):
    identity = driver.start_up({1: SETTINGS, 2: SETTINGS})
    assert identity.version.startswith("ESP301")
    assert identity.stages[1].startswith("URS150BPP")
    sent = _texts(emulator)
    assert sent[:3] == ["VE?", "1ID?", "2ID?"]
    # Old errors drained until the FIFO says 0, then degrees, limits, profile, motor on per axis.
    for axis in (1, 2):
        order = [sent.index(f"{axis}{c}") for c in ("SN7", "VU40", "AU160", "TJ1", "VA30", "AC100", "AG100",
                                                   "JK1000", "MO")]
        assert order == sorted(order)
    assert emulator.axis_state(1)[2] is False
    assert driver.motor_is_on(1) and driver.motor_is_on(2)


def test_every_setter_is_followed_by_an_error_drain(emulator, driver):
    driver.start_up({1: SETTINGS})
    driver.move_absolute(1, 5)
    driver.set_speed(1, 10)
    sent = _texts(emulator)
    for i, text in enumerate(sent):
        if text[1:3] in ("PA", "VA", "SN", "MO", "TJ") or text[1:3] in ("AU", "AG", "JK"):
            # Setters on one line arrive one after another; the drain follows the last of them.
            j = i
            while sent[j + 1][1:3] in ("VU", "AU", "AC", "AG", "JK", "VA", "SR"):
                j += 1
            assert sent[j + 1] == "TB?", (text, sent[i:j + 3])


def test_controller_errors_are_typed_with_code_and_text(emulator, driver):
    # Motors are off at the emulator's power-up: motion raises the axis' "motor not enabled".
    with pytest.raises(ControllerError) as info:
        driver.move_absolute(2, 10)
    assert info.value.code == 213 and info.value.axis == 2
    assert info.value.text == "AXIS-2 MOTOR NOT ENABLED"
    driver.motor_on(2)
    with pytest.raises(ControllerError) as info:
        driver.set_speed(2, 41)  # above VU = 40
    assert info.value.code == 210 and "MAXIMUM VELOCITY EXCEEDED" in info.value.text
    # A bad query gets no reply; the FIFO tells why.
    with pytest.raises(ControllerError) as info:
        driver.query("1XX?")
    assert info.value.code == 6 and info.value.text == "COMMAND DOES NOT EXIST"
    assert driver.errors() == []
    assert driver.position(2) == 0.0


def test_garbled_replies_raise_and_the_link_resynchronises(emulator, driver):
    driver.start_up({1: SETTINGS})
    driver.move_absolute(1, 3)
    wait_for(lambda: driver.motion_done(1), 5, message="move done")
    emulator.set_fault("garbled")
    with pytest.raises(GarbledReplyError):
        driver.position(1)
    emulator.set_fault(None)
    # Every later reply pairs with its own query again.
    assert driver.position(1) == pytest.approx(3.0, abs=1e-3)
    assert driver.query("2ID?").startswith("URS150BPP")
    assert driver.motion_done(1) is True


def test_no_reply_raises_within_the_time_out_and_recovers(emulator, driver):
    emulator.set_fault("no_reply")
    start = time.monotonic()
    with pytest.raises(NoReplyError) as info:
        driver.position(1)
    # The query's time-out plus the TB? asking why, each 0.3 s.
    assert time.monotonic() - start < 1.5
    assert info.value.code == -1
    emulator.set_fault(None)
    assert driver.position(1) == 0.0
    assert driver.query("VE?").startswith("ESP301")


def test_vanished_port_raises_port_error_and_reopens(emulator, driver):
    assert driver.position(1) == 0.0
    emulator.set_fault("vanish")
    with pytest.raises(PortError):
        driver.position(1)
    assert not driver.is_open
    with pytest.raises(PortError):
        driver.open()
    emulator.restore()
    driver.open()
    assert driver.position(1) == 0.0


def test_stall_after_a_limit_then_answers_again(tmp_path):
    config = Esp301Config(axes=[AxisConfig(right_limit=2.0), AxisConfig(), AxisConfig(configured=False)],
                          stall_after_limit_s=1.0)
    emu = Esp301Emulator(config, link_path=tmp_path / "esp")
    emu.start()
    try:
        d = Esp301(emu.path, 921600, timeout=0.3)
        d.start_up({1: SETTINGS})
        emu.set_fault("stall_after_limit")
        d.move_indefinitely(1, +1)
        wait_for(lambda: emu.axis_state(1)[2] is False, 5, message="axis stopped at the limit")
        with pytest.raises(NoReplyError):
            d.position(1)
        # Once the stall is over the limit error is in the FIFO and the link works again.
        errors = wait_for(lambda: _try(d.errors), 5, message="controller answers again")
        assert errors[0][0] == 106 and errors[0][2] == "AXIS-1 POSITIVE SOFTWARE LIMIT DETECTED"
        assert d.position(1) == pytest.approx(2.0)
        d.close()
    finally:
        emu.stop()


def _try(call):
    try:
        return call() or True
    except (NoReplyError, GarbledReplyError):
        return None


def test_concurrent_threads_each_get_their_own_reply(emulator, driver):
    driver.start_up({1: SETTINGS, 2: SETTINGS})
    driver.move_absolute(2, 7)
    wait_for(lambda: driver.motion_done(2), 5, message="move done")
    failures = []

    def ask(command, check, n=60):
        for _ in range(n):
            reply = driver.query(command)
            if not check(reply):
                failures.append((command, reply))

    threads = [threading.Thread(target=ask, args=("VE?", lambda r: r.startswith("ESP301"))),
               threading.Thread(target=ask, args=("1ID?", lambda r: r.endswith("B145321"))),
               threading.Thread(target=ask, args=("2TP", lambda r: abs(float(r) - 7) < 1e-3))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert failures == []
    assert driver.transactions >= 180


def test_abort_is_written_at_once_even_while_a_query_waits(emulator, driver):
    driver.start_up({1: SETTINGS})
    driver.move_indefinitely(1, +1)
    emulator.set_fault("no_reply")
    blocked = threading.Thread(target=_try, args=(lambda: driver.position(1),))
    blocked.start()
    wait_for(lambda: "1TP" in _texts(emulator), 2, message="the query on the wire")
    start = time.monotonic()
    driver.abort()
    seen = wait_for(lambda: [t for t, c in emulator.commands if c == "AB"], 2, message="AB on the wire")
    assert seen[0] - start < 0.05
    blocked.join(5)
    assert emulator.axis_state(1)[2] is False


def test_bad_settings_rejected_before_opening():
    with pytest.raises(ValueError, match="baud"):
        Esp301("/dev/null", 9600)
    with pytest.raises(PortError, match="cannot open"):
        Esp301("/nonexistent/port", 19200)


@pytest.mark.parametrize("fault", ["lost_reply_probability", "garbled_reply_probability"])
def test_a_reply_lost_or_garbled_once_is_asked_for_again(tmp_path, fault):
    """A bad cable loses or garbles a reply now and then: the query is asked again, and no reading is wrong.

    The emulator's faults are seeded: the same replies are hit on every run (about 3 in 100).
    """
    from rig_sim.esp301 import Esp301Config

    emu = Esp301Emulator(Esp301Config(seed=3, **{fault: 0.03}), link_path=tmp_path / "esp301")
    emu.start()
    d = Esp301(emu.path, 19200, timeout=0.3)
    try:
        d.start_up({1: SETTINGS})
        d.move_absolute(1, 3)
        wait_for(lambda: d.motion_done(1), 5, message="move done")
        readings = [d.position(1) for _ in range(60)]
        assert readings == [pytest.approx(3.0, abs=1e-3)] * 60
        assert d.lost_replies > 0   # replies were hit, and nothing failed
    finally:
        d.close()
        emu.stop()
