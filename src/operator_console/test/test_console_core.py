"""The console's ROS-free core: the state model, the manual goals' limit checks, access and control, runs on disk."""

import math
import os
import types

import pytest
from rotary_table.limits import Limits

from operator_console import access, manual, runs
from operator_console.manual import ApiError
from operator_console.state import ConsoleState, SampleBuffer


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_the_sample_buffer_thins_a_thousand_frames_to_at_most_ten_keeping_the_newest():
    buffer = SampleBuffer(["a.x", "a.y"], max_points=10)
    for i in range(1000):
        buffer.append(i / 1000, [i, math.nan])
    out = buffer.drain()
    assert 1 <= len(out["t"]) <= 10 and out["t"][-1] == 0.999 and out["a.x"][-1] == 999
    assert out["a.y"] == [None] * len(out["t"])     # JSON has no NaN
    assert buffer.drain() == {"t": [], "a.x": [], "a.y": []}


def test_the_state_maps_frame_fields_by_name_counts_the_rate_and_takes_homed_from_the_table_node():
    clock = Clock()
    state = ConsoleState(["acc1.x"], ["acc1.temp"], clock=clock)
    for i in range(50):
        clock.t += 0.02
        state.on_frame(["counter", "acc1.temp", "acc1.x"], [i, 25.0, 0.5], 3)
    snap = state.snapshot()
    assert snap["link"]["frames"] == 50 and snap["link"]["lost_frames"] == 3
    assert snap["link"]["frame_rate_hz"] == 50.0
    samples = state.drain_samples()
    assert samples["acc1.x"][-1] == 0.5 and samples["acc1.temp"][-1] == 25.0
    state.on_diagnostics([("rotary_table: ESP301 table", 0, "connected", {"homed": "True", "cable_wrap": "300"})])
    state.on_table(types.SimpleNamespace(connected=True, inner_position=1.0, outer_position=-100.0,
                                         inner_velocity=0.0, outer_velocity=float("nan"), inner_moving=False,
                                         outer_moving=True, motors_on=True, outer_wrap=-100.0, active_goal="move_to",
                                         last_error_code=0, last_error_text=""))
    table = state.snapshot()["table"]
    assert table["homed"] is True and table["moving"] is True and table["outer"]["rate"] is None
    assert table["wrap_left"] == 200.0
    assert state.snapshot()["diagnostics"][0]["node"] == "rotary_table"


def test_a_state_taken_a_moment_ago_rates_its_frames_over_the_time_it_watched():
    # The console switched to a rig 0.3 s ago: 15 frames at 50 Hz are 50 Hz, not 15 in "the last second".
    clock = Clock()
    state = ConsoleState(["acc1.x"], [], clock=clock)
    for i in range(5):
        clock.t += 0.02
        state.on_frame(["acc1.x"], [0.5], 0)
    assert state.snapshot()["link"]["frame_rate_hz"] == 0.0        # 0.08 s in: not measured yet
    for i in range(10):
        clock.t += 0.02
        state.on_frame(["acc1.x"], [0.5], 0)
    assert state.snapshot()["link"]["frame_rate_hz"] == pytest.approx(50.0, rel=1e-6)
    for i in range(100):
        clock.t += 0.02
        state.on_frame(["acc1.x"], [0.5], 0)
    assert state.snapshot()["link"]["frame_rate_hz"] in (50.0, 51.0)   # a whole second watched: the count
    clock.t += 2.0
    assert state.snapshot()["link"]["frame_rate_hz"] == 0.0        # and silence is 0


@pytest.mark.parametrize("body, limit", [({"ia": 181, "oa": 0}, "inner_min/inner_max"),
                                         ({"ia": 0, "oa": -181}, "outer_min/outer_max"),
                                         ({"ia": 0, "oa": 0, "speed": 41}, "max_speed"),
                                         ({"ia": 0, "oa": 0, "speed": 0.01}, "min_speed")])
def test_a_move_outside_the_limits_is_refused_naming_the_limit(body, limit):
    with pytest.raises(ApiError) as refused:
        manual.check_move(body, Limits())
    assert refused.value.status == 422 and refused.value.body()["limit"] == limit
    assert limit in refused.value.detail


def test_a_move_inside_the_limits_passes_and_speed_defaults_to_the_travel_speed():
    assert manual.check_move({"ia": 10, "oa": -20}, Limits()) == (10.0, -20.0, 0.0)


def test_a_rotation_is_checked_from_the_current_cable_wrap():
    assert manual.check_rotate({"rate_ia": 20, "time": 5}, Limits(), 300.0) == (20.0, 0.0, 5.0)
    with pytest.raises(ApiError) as refused:
        manual.check_rotate({"rate_oa": 20, "time": 5}, Limits(), 300.0)
    assert refused.value.body()["limit"] == "cable_wrap"
    with pytest.raises(ApiError) as unknown:
        manual.check_rotate({"rate_oa": 20, "time": 5}, Limits(), None)
    assert unknown.value.status == 503


@pytest.mark.parametrize("body", [[], {"ia": "1", "oa": 0}, {"ia": True, "oa": 0}, {"ia": float("inf"), "oa": 0},
                                  {"oa": 0}, {"ia": 0, "oa": 0, "extra": 1}])
def test_a_malformed_move_is_a_400_naming_the_field(body):
    with pytest.raises(ApiError) as bad:
        manual.check_move(body, Limits())
    assert bad.value.status == 400 and bad.value.error == "bad_request"


def test_limits_unknown_refuse_every_manual_goal():
    with pytest.raises(ApiError) as refused:
        manual.check_move({"ia": 0, "oa": 0}, None)
    assert refused.value.status == 503


def test_loopback_token_and_origin_rules(tmp_path):
    assert access.is_loopback("127.0.0.1") and access.is_loopback("::1") and access.is_loopback("localhost")
    assert not access.is_loopback("0.0.0.0") and not access.is_loopback("192.0.2.1")
    token = access.make_token(tmp_path / "sub" / "token")
    assert oct(os.stat(tmp_path / "sub" / "token").st_mode & 0o777) == "0o600"
    assert access.read_token(tmp_path / "sub" / "token") == token
    assert access.token_ok(token, f"Bearer {token}", None) and access.token_ok(token, None, token)
    assert not access.token_ok(token, "Bearer nope", None) and not access.token_ok(token, None, None)
    assert access.token_ok(None, None, None)
    assert access.origin_ok(None, "127.0.0.1:8080") and access.origin_ok("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert not access.origin_ok("http://evil.invalid", "127.0.0.1:8080")


def test_one_client_holds_control_until_it_releases_it_or_its_page_is_gone():
    clock = Clock()
    control = access.Control(grace_s=5.0, clock=clock)
    control.opened("a")
    assert control.acquire("a") and control.acquire("a")
    assert not control.acquire("b")
    control.release("b")                      # not the holder: nothing changes
    assert control.current() == "a"
    control.closed("a")
    clock.t += 4.0
    assert not control.acquire("b")
    clock.t += 2.0
    assert control.acquire("b") and control.current() == "b"
    control.release("b")
    assert control.current() is None


def _run_dir(root, name, *files):
    path = root / name
    path.mkdir(parents=True)
    (path / "procedure.yaml").write_text("name: short\nsteps: []\n")
    for f in files:
        (path / f).write_text("x")
    return path


def test_history_lists_run_directories_newest_first_with_status_and_report(tmp_path):
    _run_dir(tmp_path, "20261216T100000Z-sim", "observations.csv", "calibration.yaml", "report.html")
    _run_dir(tmp_path, "20261216T110000Z-sim", "observations.csv")
    current = _run_dir(tmp_path, "20261216T120000Z-sim")
    (tmp_path / "not-a-run").mkdir()
    listed = runs.history(tmp_path, current)
    assert [(r["name"], r["status"]) for r in listed] == [
        ("20261216T120000Z-sim", "running"), ("20261216T110000Z-sim", "failed"), ("20261216T100000Z-sim", "succeeded")]
    assert listed[2]["report"] == "/runs/20261216T100000Z-sim/report.html" and listed[1]["report"] is None
    assert listed[0]["procedure"] == "short"


def test_procedures_are_the_shipped_ones_and_files_under_the_output_root_outside_run_directories(tmp_path):
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    (shipped / "short.yaml").write_text("name: short\n")
    root = tmp_path / "runs"
    _run_dir(root, "20261216T100000Z-sim")
    (root / "mine").mkdir()
    (root / "mine" / "quick.yaml").write_text("name: quick\n")
    ids = [p["id"] for p in runs.procedures(root, shipped)]
    assert ids == ["shipped/short.yaml", "root/mine/quick.yaml"]
    assert runs.resolve("root/mine/quick.yaml", root, shipped) == root / "mine" / "quick.yaml"
    with pytest.raises(ApiError) as missing:
        runs.resolve("root/../../etc/passwd", root, shipped)
    assert missing.value.status == 404


def test_a_run_file_outside_a_run_directory_is_not_served(tmp_path):
    _run_dir(tmp_path, "20261216T100000Z-sim", "report.html")
    assert runs.run_file(tmp_path, "20261216T100000Z-sim", "report.html").name == "report.html"
    for name, filename in (("..", "passwd"), ("20261216T100000Z-sim", "../x"), ("20261216T100000Z-sim", "nope")):
        with pytest.raises(ApiError):
            runs.run_file(tmp_path, name, filename)
