"""Limits: validation at the boundary, goal checks naming the limit, the cable-wrap arithmetic."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rotary_table.limits import Limits, LimitsConfigError, OutOfLimitsError, WrapTracker
from rotary_table.profile import rotation

LIMITS = Limits()


def test_defaults_are_system_md_section_3():
    assert (LIMITS.max_speed, LIMITS.travel_speed, LIMITS.accel, LIMITS.decel, LIMITS.jerk) == (40, 30, 100, 100, 1000)
    assert (LIMITS.inner_min, LIMITS.inner_max, LIMITS.outer_min, LIMITS.outer_max) == (-180, 180, -180, 180)
    assert LIMITS.cable_wrap == 360 and LIMITS.jerk_or_none is None
    assert Limits.from_mapping({"trajectory": "s_curve"}).jerk_or_none == 1000


@pytest.mark.parametrize("values, words", [
    ({"max_speed": 41.0}, ["src.yaml", "max_speed", "[0.1, 40.0]"]),
    ({"accel": 0.0}, ["accel", "[0.1, 160.0]"]),
    ({"decel": 161}, ["decel"]),
    ({"inner_min": -361}, ["inner_min", "[-360.0, 360.0]"]),
    ({"cable_wrap": 400}, ["cable_wrap"]),
    ({"max_speed": True}, ["max_speed"]),
    ({"travel_speed": 35, "max_speed": 30}, ["travel_speed", "exceeds max_speed"]),
    ({"inner_min": 10, "inner_max": 0}, ["inner_min", "below"]),
    ({"outer_max": 300, "cable_wrap": 200}, ["outer_max", "cable wrap"]),
    ({"trajectory": "bang_bang"}, ["trajectory", "s_curve"]),
    ({"spede": 3}, ["unknown entry 'spede'", "max_speed"]),
])
def test_bad_limits_name_source_entry_and_allowed(values, words):
    with pytest.raises(LimitsConfigError) as info:
        Limits.from_mapping(values, source="src.yaml")
    for word in words:
        assert word in str(info.value)


def test_move_checks():
    assert LIMITS.check_move(10, -20, 0) == 30.0  # 0: the travel speed
    assert LIMITS.check_move(180, -180, 40) == 40.0
    for args, limit in [((180.01, 0, 0), "inner_min/inner_max"), ((0, -181, 0), "outer_min/outer_max"),
                        ((0, 0, 40.1), "max_speed"), ((0, 0, -5), "min_speed"), ((0, 0, 0.01), "min_speed"),
                        ((math.inf, 0, 0), "inner_min/inner_max"), ((0, math.nan, 0), "outer_min/outer_max"),
                        ((0, 0, math.nan), "max_speed")]:
        with pytest.raises(OutOfLimitsError) as info:
            LIMITS.check_move(*args)
        assert info.value.limit == limit and str(info.value).startswith("rejected: ")


def test_rotate_checks():
    LIMITS.check_rotate(-40, 40, 5.0, 0.0, slack=0.5)
    LIMITS.check_rotate(40, 0, 1e6, 359.0, slack=0.5)  # the inner axis turns without end
    for args, limit in [((41, 0, 1, 0), "max_speed"), ((0, -40.5, 1, 0), "max_speed"),
                        ((0.01, 0, 1, 0), "min_speed"), ((0, 0, 1, 0), "min_speed"),
                        ((10, 0, -1, 0), "duration"), ((10, 0, math.inf, 0), "duration"),
                        ((0, 10, 40, 0), "cable_wrap"), ((0, -10, 1, -355), "cable_wrap"),
                        ((0, 40, 0, 355), "cable_wrap")]:
        with pytest.raises(OutOfLimitsError) as info:
            LIMITS.check_rotate(*args, slack=0.5)
        assert info.value.limit == limit, info.value


def test_until_cancelled_needs_room_for_its_ramps_only():
    # 40 deg/s: 8 deg up, 8 deg down.
    LIMITS.check_rotate(0, 40, 0.0, 343.9, slack=0.5)
    with pytest.raises(OutOfLimitsError, match="cable wrap"):
        LIMITS.check_rotate(0, 40, 0.0, 344.1, slack=0.5)


@settings(max_examples=300, deadline=None)
@given(st.floats(-360, 360), st.floats(-40, 40).filter(lambda r: abs(r) >= 0.1), st.floats(0.01, 60),
       st.floats(0, 1), st.sampled_from(["trapezoidal", "s_curve"]))
def test_an_accepted_rotation_stays_inside_the_wrap(wrap, rate, duration, slack, trajectory):
    limits = Limits.from_mapping({"trajectory": trajectory})
    try:
        limits.check_rotate(0.0, rate, duration, wrap, slack)
    except OutOfLimitsError:
        return
    path = rotation(rate, duration + slack, limits.accel, limits.decel, limits.jerk_or_none)
    for i in range(201):
        assert abs(wrap + path.position(path.duration * i / 200)) <= limits.cable_wrap + 1e-9


def test_wrap_tracker_counts_from_home():
    tracker = WrapTracker(360)
    assert tracker.update(100.0) == 100.0
    tracker.update(-50.0)
    assert (tracker.low, tracker.high, tracker.exceeded) == (-50.0, 100.0, False)
    tracker.set_home(0.0)
    assert tracker.homed and tracker.wrap == 0.0 and tracker.high == 0.0
    tracker.update(361.0)
    assert tracker.exceeded
    assert tracker.position_of(-359.0) == -359.0
