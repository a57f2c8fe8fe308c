"""Property: whatever sequence of goals, pre-emptions, cancels and stops arrives, no command the emulator
receives exceeds a limit and the outer axis never leaves its cable wrap."""

import re
import threading

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from test_rotary_table_node import CANCELED, SUCCEEDED, ABORTED, emulator, table  # noqa: F401 (fixtures)

MAX_SPEED, ACCEL, DECEL, JERK = 40.0, 100.0, 100.0, 1000.0
INNER = (-180.0, 180.0)
CABLE_WRAP = 360.0

rate = st.one_of(st.just(0.0), st.floats(10.0, 40.0), st.floats(-40.0, -10.0), st.floats(-45.0, 45.0))
angle = st.floats(-200.0, 200.0)
dwell = st.floats(0.05, 1.5)
goal = st.one_of(
    st.tuples(st.just("rotate"), st.fixed_dictionaries({
        "inner_rate": rate, "outer_rate": rate,
        "duration": st.one_of(st.just(0.0), st.floats(0.1, 12.0))}), dwell),
    # Winding the cable: long outer rotations, mostly one way, so sequences reach the end of the wrap.
    st.tuples(st.just("rotate"), st.fixed_dictionaries({
        "inner_rate": st.sampled_from([0.0, 20.0]), "outer_rate": st.sampled_from([40.0, 40.0, 30.0, -40.0]),
        "duration": st.one_of(st.just(0.0), st.floats(3.0, 9.0))}), st.floats(1.5, 5.0)),
    st.tuples(st.just("rotate"), st.fixed_dictionaries({
        "inner_rate": st.sampled_from([0.0, 20.0]), "outer_rate": st.sampled_from([40.0, 40.0, 30.0, -40.0]),
        "duration": st.one_of(st.just(0.0), st.floats(3.0, 9.0))}), st.floats(1.5, 5.0)),
    st.tuples(st.just("move_to"), st.fixed_dictionaries({
        "inner_angle": angle, "outer_angle": angle,
        "speed": st.one_of(st.just(0.0), st.floats(1.0, 45.0))}), dwell),
    st.tuples(st.sampled_from(["home", "stop", "cancel"]), st.just({}), dwell),
)

_COMMAND = re.compile(r"^(\d*)([A-Z]{2})(.*)$")


def violations(commands):
    """Every received command that exceeds a configured limit."""
    bad = []
    for _, text in commands:
        match = _COMMAND.match(text)
        if not match:
            continue
        axis, mnemonic, rest = match.groups()
        try:
            value = float(rest) if rest and rest not in ("?", "+", "-") else None
        except ValueError:
            bad.append(text)
            continue
        if mnemonic == "VA" and not 0 < value <= MAX_SPEED:
            bad.append(text)
        elif mnemonic in ("AC", "AU") and not 0 < value <= max(ACCEL, DECEL) or mnemonic == "AC" and value > ACCEL:
            bad.append(text)
        elif mnemonic == "AG" and not 0 < value <= DECEL:
            bad.append(text)
        elif mnemonic == "JK" and not 0 < value <= JERK:
            bad.append(text)
        elif mnemonic in ("VU",) and value > MAX_SPEED:
            bad.append(text)
        elif mnemonic == "PA" and axis == "1" and not INNER[0] <= value <= INNER[1]:
            bad.append(text)
        elif mnemonic == "PA" and axis == "2" and not abs(value) <= CABLE_WRAP:
            bad.append(text)
        elif mnemonic in ("PR",) or (mnemonic == "MV" and axis == "2") or (mnemonic == "DH" and axis == "2"):
            # The outer axis never turns open-ended and its reading is never redefined.
            bad.append(text)
        elif mnemonic == "SR" and axis == "2" and value > CABLE_WRAP or mnemonic == "SL" and axis == "2" \
                and value < -CABLE_WRAP:
            bad.append(text)
    return bad


@settings(max_examples=4, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                HealthCheck.too_slow])
@given(st.lists(goal, min_size=6, max_size=10))
def test_no_goal_sequence_exceeds_a_limit_or_the_cable_wrap(table, sequence):  # noqa: F811
    client, emu, proc = table
    handles = []
    current = None
    pause = threading.Event()
    for kind, fields, seconds in sequence:
        if kind == "stop":
            client.stop()
        elif kind == "cancel":
            if current is not None:
                client.cancel(current)
        else:
            current = client.send(kind, **fields)
            handles.append((kind, fields, current))
        # The time until the next goal arrives: the stimulus, not a synchronisation.
        pause.wait(seconds)
    # Every goal still running is cancelled, not only the last one sent: when that one was refused, an earlier
    # slow move (1 deg/s over 200 deg) runs on for minutes (seen in the suite's soak: a move_to at 2 deg/s after
    # a rotation refused at the end of the wrap, its result not in within 40 s).
    for _, _, handle in handles:
        if not handle.result_future.done():
            client.cancel(handle)
    for kind, fields, handle in handles:
        status, result = client.result(handle, timeout=40.0)
        assert status in (SUCCEEDED, CANCELED, ABORTED), (kind, fields, status)
    low, high = emu.axis_extremes(2)
    assert -CABLE_WRAP <= low and high <= CABLE_WRAP, (low, high, sequence)
    assert violations(emu.commands) == []
    assert proc.alive()


def test_the_checker_sees_violations():
    # The property above is only as good as its checker: it must flag each kind of excess.
    assert violations([(0, "1VA40.5"), (0, "2AC101"), (0, "1AG150"), (0, "2JK2000"), (0, "1PA180.5"),
                       (0, "2PA-360.5"), (0, "2MV+"), (0, "2DH0"), (0, "1PR5")]) == [
        "1VA40.5", "2AC101", "1AG150", "2JK2000", "1PA180.5", "2PA-360.5", "2MV+", "2DH0", "1PR5"]
    assert violations([(0, "1VA40"), (0, "2PA-359.999"), (0, "1MV-"), (0, "1DH-60"), (0, "TB?"),
                       (0, "2SR360"), (0, "1TP")]) == []
