"""The procedure validator: every error class, all errors at once, and properties over generated procedures."""

import pathlib

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from calib_sequencer import plan as plan_module
from rotary_table.limits import Limits

from calib_sequencer.procedure import ProcedureError, from_mapping, load, parse, table_limits

PROCEDURES = pathlib.Path(__file__).resolve().parents[1] / "procedures"
LIMITS = Limits()


def issues_of(data, limits=LIMITS):
    with pytest.raises(ProcedureError) as caught:
        from_mapping(data, source="test.yaml", limits=limits)
    return caught.value.issues


def one_step(**step):
    return {"name": "t", "time_limit": 100, "steps": [step]}


# --- every error class ------------------------------------------------------------------------------

@pytest.mark.parametrize("step, field, value", [
    ({"command": "SPIN"}, "command", "SPIN"),
    ({"pos_ia": 0}, "command", None),
    ({"command": "MOVE", "pos_ia": 0}, "pos_oa", None),
    ({"command": "MOVE", "pos_ia": 0, "pos_oa": 0, "speed": 3}, "speed", 3),
    ({"command": "MOVE", "pos_ia": 181, "pos_oa": 0}, "pos_ia", 181.0),
    ({"command": "MOVE", "pos_ia": 0, "pos_oa": -180.5}, "pos_oa", -180.5),
    ({"command": "MOVE", "pos_ia": "ten", "pos_oa": 0}, "pos_ia", "ten"),
    ({"command": "MOVE", "pos_ia": True, "pos_oa": 0}, "pos_ia", True),
    ({"command": "MOVE", "pos_ia": float("nan"), "pos_oa": 0}, "pos_ia", None),
    ({"command": "WAIT", "time": 0}, "time", 0.0),
    ({"command": "WAIT", "time": -1}, "time", -1.0),
    ({"command": "REMOVE_OFFSET"}, "time", None),
    ({"command": "STATIC", "pos_ia": 0, "pos_oa": 0, "time": 1, "reference": [0, 1]}, "reference", [0, 1]),
    ({"command": "ROTATE", "speed_ia": 41, "time": 1}, "speed_ia", 41.0),
    ({"command": "ROTATE", "speed_oa": -0.05, "time": 1}, "speed_oa", -0.05),
    ({"command": "ROTATE", "time": 1}, "speed_ia", 0),
    ({"command": "ROTATE", "speed_ia": 10, "time": 1, "pos_ia": 0}, "pos_oa", None),
    ({"command": "HOME", "note": 5}, "note", 5),
    ({"command": "HOME", "time": 5}, "time", 5),
])
def test_each_step_error_names_step_field_value_and_limit(step, field, value):
    issues = issues_of({"name": "t", "time_limit": 100, "steps": [{"command": "HOME"}, step]})
    assert len(issues) == 1, issues
    issue = issues[0]
    assert (issue.step, issue.field) == (2, field)
    if value is None:
        assert issue.value is None or issue.value != issue.value or field == "command"
    else:
        assert issue.value == value
    assert issue.limit
    text = str(issue)
    assert text.startswith("step 2: ") and field in text and "limit" in text


@pytest.mark.parametrize("data, field", [
    ({"time_limit": 10, "steps": [{"command": "HOME"}]}, "name"),
    ({"name": "t", "steps": [{"command": "HOME"}]}, "time_limit"),
    ({"name": "t", "time_limit": 0, "steps": [{"command": "HOME"}]}, "time_limit"),
    ({"name": "t", "time_limit": 10, "steps": []}, "steps"),
    ({"name": "t", "time_limit": 10}, "steps"),
    ({"name": "t", "time_limit": 10, "latitude": 91, "steps": [{"command": "HOME"}]}, "latitude"),
    ({"name": "t", "time_limit": 10, "heading": 10, "steps": [{"command": "HOME"}]}, "heading"),
    ({"name": "t", "time_limit": 10, "speed": 3, "steps": [{"command": "HOME"}]}, "speed"),
    ({"name": "t", "time_limit": 10, "gyro_at_rest": "yes", "latitude": 49, "steps": [{"command": "HOME"}]},
     "gyro_at_rest"),
    ({"name": "t", "time_limit": 10, "gyro_at_rest": True, "steps": [{"command": "HOME"}]}, "gyro_at_rest"),
])
def test_each_procedure_level_error(data, field):
    issues = issues_of(data)
    assert [(i.step, i.field) for i in issues] == [(None, field)]
    assert str(issues[0]).startswith("procedure: ")


def test_yaml_syntax_and_non_mapping_documents_are_errors():
    with pytest.raises(ProcedureError, match="yaml"):
        parse("name: [unclosed", source="bad.yaml")
    with pytest.raises(ProcedureError, match="document"):
        parse("- just\n- a list\n", source="bad.yaml")
    with pytest.raises(ProcedureError, match="missing.yaml"):
        load("/nonexistent/missing.yaml")


def test_all_errors_are_reported_at_once_in_step_order():
    data = {"name": "t", "time_limit": -5, "steps": [
        {"command": "MOVE", "pos_ia": 500, "pos_oa": 0},
        {"command": "HOME"},
        {"command": "ROTATE", "speed_ia": 99, "speed_oa": 0.01, "time": 0},
        {"command": "JUMP"},
    ]}
    issues = issues_of(data)
    found = [(i.step, i.field) for i in issues]
    assert found == [(None, "time_limit"), (1, "pos_ia"), (3, "speed_ia"), (3, "speed_oa"), (3, "time"),
                     (4, "command")]
    message = str(ProcedureError("test.yaml", issues))
    assert message.startswith("test.yaml: 6 error(s)")


def test_limits_come_from_the_table_configuration():
    slow = Limits(max_speed=10.0)
    assert issues_of(one_step(command="ROTATE", speed_ia=12, time=1), slow)[0].limit.endswith("10 deg/s in magnitude")
    from_mapping(one_step(command="ROTATE", speed_ia=12, time=1), limits=LIMITS)


# --- plan-level errors: cable wrap, time limit, undetermined calibration ---------------------------

def test_an_outer_rotation_that_would_wind_the_cable_past_its_limit_is_rejected():
    data = {"name": "t", "time_limit": 1000, "steps": [
        {"command": "HOME"},
        {"command": "ROTATE", "pos_ia": 0, "pos_oa": 170, "speed_oa": 20, "time": 9},
    ]}
    procedure = from_mapping(data)
    plan = plan_module.make_plan(procedure, LIMITS)
    wrap = [i for i in plan.issues if i.field == "speed_oa"]
    assert len(wrap) == 1 and wrap[0].step == 2 and "360" in wrap[0].limit
    # The same rotation 5 s shorter stays inside: 170 + 20 * (0.2 + 4 + 0.3) + ramps < 360.
    data["steps"][1]["time"] = 4
    assert not [i for i in plan_module.make_plan(from_mapping(data), LIMITS).issues if i.field == "speed_oa"]


def test_the_stopping_overshoot_alone_can_break_the_cable_limit():
    # Hold distance ends just inside the limit; the deceleration ramp (40^2 / 200 deg) pushes it over.
    limits = Limits(outer_min=-360.0, outer_max=360.0)
    data = {"name": "t", "time_limit": 1000, "steps": [
        {"command": "ROTATE", "pos_ia": 0, "pos_oa": 300, "speed_oa": 40, "time": 0.9}]}
    plan = plan_module.make_plan(from_mapping(data, limits=limits), limits, plan_module.Timing(stop_latency=0.3))
    end = plan.steps[0].pose_after[1]
    hold_only = 300 + 40 * (0.2 + 0.9 + 0.3)
    assert hold_only < 360 < end
    assert [i.field for i in plan.issues if i.step == 1] == ["speed_oa"]


def test_a_run_planned_longer_than_its_time_limit_is_rejected():
    procedure = from_mapping({"name": "t", "time_limit": 9, "steps": [
        {"command": "WAIT", "time": 5}, {"command": "WAIT", "time": 5}]})
    with pytest.raises(ProcedureError) as caught:
        plan_module.validate(procedure, LIMITS)
    (issue,) = caught.value.issues
    assert issue.field == "time_limit" and issue.value == 9 and "10.0 s" in issue.limit


def test_too_few_independent_poses_to_determine_a_calibration_is_rejected():
    procedure = from_mapping({"name": "t", "time_limit": 100, "steps": [
        {"command": "STATIC", "pos_ia": 0, "pos_oa": 0, "time": 1},
        {"command": "STATIC", "pos_ia": 0, "pos_oa": 180, "time": 1},
        {"command": "STATIC", "pos_ia": 90, "pos_oa": 0, "time": 1},  # z up again: same reference
    ]})
    issues = plan_module.make_plan(procedure, LIMITS).issues
    assert [(i.step, i.field) for i in issues] == [(None, "steps")]
    assert "rank 2" in issues[0].value


def test_gyro_at_rest_makes_the_static_windows_gyro_observations_of_the_earth_rate():
    steps = [{"command": "STATIC", "pos_ia": ia, "pos_oa": oa, "time": 2} for ia, oa in
             ((0, 0), (0, 90), (90, 90), (0, -180))]
    steps += [{"command": "ROTATE", "speed_ia": 20, "time": 1},
              {"command": "ROTATE", "pos_ia": 0, "pos_oa": 0, "speed_oa": 20, "time": 1},
              {"command": "ROTATE", "pos_ia": 90, "pos_oa": 0, "speed_oa": 20, "time": 1}]
    data = {"name": "t", "time_limit": 200, "latitude": 49.2, "steps": steps}
    # Three rotations alone cannot separate the gyro bias from its scale ...
    assert [i.field for i in plan_module.make_plan(from_mapping(data), LIMITS).issues] == ["steps"]
    # ... the windows at rest, against the Earth rate at their poses, can.
    plan = plan_module.validate(from_mapping(data | {"gyro_at_rest": True}), LIMITS)
    at_rest = [p for p in plan.steps if p.gyro_reference is not None]
    assert len(at_rest) == 4
    for p in at_rest:
        np.testing.assert_allclose(p.gyro_reference, plan_module.earth_rate_at_rest(*p.window_pose, 49.2, 0.0))
        assert 0.004 < np.linalg.norm(p.gyro_reference) < 0.0042      # 15.04 deg/h
    from calib_sequencer import design
    windows = design.windows(plan)
    assert [w.step for w in windows["gyro"]] == [1, 2, 3, 4, 5, 6, 7]
    assert all(w.speed == (0.0, 0.0) for w in windows["gyro"] if w.step <= 4)


# --- the shipped procedures ---------------------------------------------------------------------------

def shipped(name):
    procedure = load(PROCEDURES / f"{name}.yaml", LIMITS)
    return procedure, plan_module.validate(procedure, LIMITS)


def test_six_position_has_plus_and_minus_one_g_and_ten_deg_s_about_every_axis():
    procedure, plan = shipped("six_position")
    statics = [p.reference for p in plan.steps if p.kind == "accel"]
    rotations = [p.reference for p in plan.steps if p.kind == "gyro"]
    assert all(p.step.time == 5 for p in plan.steps if p.kind)
    expected = sorted(tuple(s * e) for s in (1, -1) for e in np.eye(3))
    assert sorted(tuple(np.round(r, 9) + 0.0) for r in statics) == expected
    # Within the Earth rate (the procedure names the rig's latitude): 15 deg/h < 0.005 deg/s.
    assert sorted(tuple(np.round(r / 10, 3) + 0.0) for r in rotations) == expected
    earth = max(np.abs(r - 10 * np.round(r / 10)).max() for r in rotations)
    assert (0.001 < earth < 0.005) == (procedure.latitude is not None)
    assert plan.total_time < procedure.time_limit


def test_multi_rate_turns_every_axis_at_five_rates_both_ways():
    _, plan = shipped("multi_rate")
    rotations = {tuple(np.round(p.reference, 2) + 0.0) for p in plan.steps if p.kind == "gyro"}
    for rate in (5, 10, 15, 20, 40):
        for axis in np.eye(3):
            assert tuple(rate * axis) in rotations and tuple(-rate * axis) in rotations
    assert plan.max_wrap <= LIMITS.cable_wrap


def test_short_procedure_determines_every_triad_quickly():
    procedure, plan = shipped("short")
    for kind in ("accel", "gyro"):
        refs = np.array([p.reference for p in plan.steps if p.kind == kind])
        assert len(refs) == 4
        assert np.linalg.matrix_rank(np.column_stack([refs, np.ones(4)])) == 4
    assert plan.total_time < 40 and all(p.window <= 1.0 for p in plan.steps if p.kind)


def test_earth_rate_enters_automatic_references_when_latitude_is_given():
    procedure, plan = shipped("short")       # it gives the latitude: its x and y turns are not paired
    assert procedure.latitude == 49.2
    first_rotation = next(p for p in plan.steps if p.kind == "gyro")  # inner +20 with IA up
    assert first_rotation.reference[2] == pytest.approx(20 + 15.041 / 3600 * np.sin(np.radians(49.2)), abs=1e-9)
    assert plan_module.earth_rate_at_rest(0, 0, 49.2)[2] == pytest.approx(0.003159, abs=1e-5)


# --- properties ---------------------------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
anything = st.one_of(st.none(), st.booleans(), st.text(max_size=4), finite, st.integers(-10**6, 10**6),
                     st.floats(), st.lists(finite, max_size=4))
FIELDS = ("pos_ia", "pos_oa", "speed_ia", "speed_oa", "time", "reference", "note", "speed", "command")


@st.composite
def valid_steps(draw):
    command = draw(st.sampled_from(["HOME", "MOVE", "REMOVE_OFFSET", "WAIT", "STATIC", "ROTATE"]))
    pos = st.floats(-180, 180)
    step = {"command": command}
    if command in ("MOVE", "STATIC"):
        step.update(pos_ia=draw(pos), pos_oa=draw(pos))
    if command in ("REMOVE_OFFSET", "WAIT", "STATIC", "ROTATE"):
        step["time"] = draw(st.floats(0.01, 10))
    if command == "ROTATE":
        rate = st.one_of(st.just(0.0), st.floats(0.1, 40), st.floats(-40, -0.1))
        step["speed_ia"] = draw(rate)
        step["speed_oa"] = draw(rate)
        if step["speed_ia"] == 0 and step["speed_oa"] == 0:
            step["speed_ia"] = 1.0
    return step


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(valid_steps(), min_size=1, max_size=12))
def test_generated_valid_procedures_are_accepted_as_written(steps):
    procedure = from_mapping({"name": "p", "time_limit": 1e6, "steps": steps})
    assert len(procedure.steps) == len(steps)
    for step, raw in zip(procedure.steps, steps):
        assert step.command == raw["command"]
        for key in ("pos_ia", "pos_oa", "speed_ia", "speed_oa", "time"):
            if key in raw:
                assert getattr(step, key) == raw[key]


@settings(max_examples=300, deadline=None)
@given(st.lists(valid_steps(), min_size=1, max_size=8), st.data())
def test_one_bad_value_gives_exactly_one_issue_naming_its_step_and_field(steps, data):
    number = data.draw(st.integers(1, len(steps)))
    step = steps[number - 1]
    candidates = [k for k in ("pos_ia", "pos_oa", "speed_ia", "speed_oa", "time") if k in step]
    if not candidates:
        step = steps[number - 1] = {"command": "WAIT", "time": 1.0}
        candidates = ["time"]
    field = data.draw(st.sampled_from(candidates))
    limit = {"pos_ia": 180, "pos_oa": 180, "speed_ia": 40, "speed_oa": 40, "time": 0}[field]
    if field == "time":
        bad = data.draw(st.one_of(st.floats(max_value=0), st.just("1 s"), st.none()))
    else:
        bad = data.draw(st.one_of(st.floats(min_value=limit, exclude_min=True),
                                  st.floats(max_value=-limit, exclude_max=True), st.text(max_size=3)))
    step[field] = bad
    issues = issues_of({"name": "p", "time_limit": 1e6, "steps": steps})
    assert [(i.step, i.field) for i in issues] == [(number, field)]
    assert issues[0].value is bad or issues[0].value == bad or bad != bad


@settings(max_examples=300, deadline=None)
@given(st.one_of(anything, st.dictionaries(st.sampled_from(FIELDS + ("x",)), anything, max_size=6),
                 st.lists(st.dictionaries(st.sampled_from(FIELDS), st.one_of(anything, st.sampled_from(
                     ["HOME", "MOVE", "WAIT", "STATIC", "ROTATE", "REMOVE_OFFSET"])), max_size=6), max_size=5)))
def test_any_document_is_either_a_procedure_or_a_list_of_located_issues(document):
    data = {"name": "p", "time_limit": 100, "steps": document} if not isinstance(document, dict) else document
    try:
        procedure = from_mapping(data)
    except ProcedureError as error:
        assert error.issues
        steps = data.get("steps") if isinstance(data, dict) else None
        for issue in error.issues:
            assert issue.field and issue.limit
            if issue.step is not None:
                assert isinstance(steps, list) and 1 <= issue.step <= len(steps)
                raw = steps[issue.step - 1]
                keys = set(map(str, raw)) if isinstance(raw, dict) else set()
                assert issue.field in set(FIELDS) | {"step"} | keys
    else:
        assert procedure.steps and procedure.time_limit > 0
        yaml.safe_dump(procedure.text)


@settings(max_examples=200, deadline=None)
@given(start=st.floats(-180, 180), rate=st.one_of(st.floats(0.1, 40), st.floats(-40, -0.1)),
       hold=st.floats(0.05, 30))
def test_cable_check_rejects_exactly_the_rotations_that_would_pass_the_limit(start, rate, hold):
    from rotary_table import profile

    timing = plan_module.Timing()
    data = {"name": "p", "time_limit": 1e6, "steps": [
        {"command": "ROTATE", "pos_ia": 0, "pos_oa": start, "speed_oa": rate, "time": hold}]}
    plan = plan_module.make_plan(from_mapping(data), LIMITS, timing)
    travel = profile.rotation(rate, timing.rate_settle_time + hold + timing.stop_latency + timing.table_rotate_slack,
                              LIMITS.accel, LIMITS.decel, LIMITS.jerk_or_none).distance
    end = start + travel
    assert plan.steps[0].pose_after[1] == pytest.approx(end)
    rejected = any(i.field == "speed_oa" for i in plan.issues)
    assert rejected == (abs(end) > LIMITS.cable_wrap)


def test_the_table_nodes_own_limits_win_over_the_sequencers_fallback_and_bad_ones_are_named():
    fallback = {"max_speed": 40.0, "cable_wrap": 360.0, "trajectory": "trapezoidal"}
    limits = table_limits(fallback, {"limits.max_speed": 35.0, "cable_wrap": 300, "steady_tolerance": 0.1,
                                     "accel": True})
    assert (limits.max_speed, limits.cable_wrap, limits.accel) == (35.0, 300.0, Limits().accel)
    assert table_limits(fallback) == Limits()
    with pytest.raises(ValueError, match="max_speed"):
        table_limits({"max_speed": 400.0})


def test_a_rotation_from_a_wound_cable_counts_the_wrap_the_table_reports_not_the_outer_angle():
    # The outer axis reads 10 deg but has already turned 340 deg from home: 20 s at 5 deg/s passes the wrap.
    data = {"name": "t", "time_limit": 1000, "steps": [{"command": "ROTATE", "speed_oa": 5, "time": 20}]}
    procedure = from_mapping(data)

    def cable(plan):
        return [i.field for i in plan.issues if i.field in ("speed_oa", "pos_oa")]

    assert not cable(plan_module.make_plan(procedure, LIMITS, start_pose=(0.0, 10.0)))
    assert cable(plan_module.make_plan(procedure, LIMITS, start_pose=(0.0, 10.0), start_wrap=340.0)) == ["speed_oa"]
    plan = plan_module.make_plan(from_mapping({"name": "t", "time_limit": 1000, "steps": [
        {"command": "HOME"}, {"command": "ROTATE", "speed_oa": 5, "time": 20}]}), LIMITS, start_pose=(0.0, 10.0),
        start_wrap=340.0)
    assert not cable(plan)                      # the home search unwinds the cable first
