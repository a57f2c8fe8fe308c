"""Layout files that are not layouts (bytes, text, truncated or mutated files): a LayoutError line, nothing else."""

import pathlib

import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from autocal_core.layout import Layout, LayoutError, load_layout, parse_layout
from input_mutations import assert_one_line, garbage_bytes, mutated_yaml, random_text

LAYOUTS = pathlib.Path(__file__).resolve().parents[1] / "layouts"
SIX_DOF = yaml.safe_load((LAYOUTS / "six_dof.yaml").read_text())
FIXTURE = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _parse(text):
    try:
        return parse_layout(text, "bad.yaml")
    except LayoutError as err:
        assert_one_line(err, "bad.yaml")
        return err


@FIXTURE
@given(data=garbage_bytes())
def test_any_bytes_give_a_layout_or_a_layout_error(data, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_bytes(data)
    try:
        assert isinstance(load_layout(path), Layout)
    except LayoutError as err:
        assert_one_line(err, path)


@settings(max_examples=300, deadline=None)
@given(text=random_text())
def test_any_text_gives_a_layout_or_a_layout_error(text):
    _parse(text)


@settings(max_examples=400, deadline=None)
@given(text=mutated_yaml(SIX_DOF))
def test_a_mutated_layout_is_valid_or_refused_in_one_line(text):
    result = _parse(text)
    if isinstance(result, Layout):
        assert result.rate_hz > 0 and result.fields


@pytest.mark.parametrize("content, reason", [
    (b"\x89PNG\r\n\x1a\n\x00\x00", "binary data (a NUL byte at offset 8)"),
    (b"frame_id: \xe9\n", "not UTF-8 text (byte 0xe9 at offset 10)"),
    (b"frame_id: AB\nrate_hz: [1,\n", "not valid YAML (line 3"),
])
def test_unreadable_files_are_named_with_the_reason(content, reason, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert err.value.entry == "(file)" and reason in err.value.reason, str(err.value)


def test_a_directory_is_not_a_layout(tmp_path):
    with pytest.raises(LayoutError, match="is a directory"):
        load_layout(tmp_path)


@pytest.mark.parametrize("value, reason", [
    ("1.0e+400", "inf must be a finite number"),
    ("1e400", "'1e400' must be a finite number"),  # YAML 1.1: a float needs a dot, so this is a string
    ("9" * 400, "must be a finite number"),
    (".nan", "nan must be a finite number"),
    ("'50'", "'50' must be a finite number"),
    ("[50]", "[50] must be a finite number"),
])
def test_rate_must_be_a_finite_number(value, reason):
    text = (LAYOUTS / "six_dof.yaml").read_text().replace("rate_hz: 50", f"rate_hz: {value}")
    assert text != (LAYOUTS / "six_dof.yaml").read_text()
    with pytest.raises(LayoutError) as err:
        parse_layout(text, "l.yaml")
    assert err.value.entry == "rate_hz" and reason in err.value.reason, str(err.value)


def test_a_list_where_a_name_is_expected_is_refused_by_entry():
    data = yaml.safe_load((LAYOUTS / "six_dof.yaml").read_text())
    data["triads"]["acc"]["y"] = ["acc.y"]
    with pytest.raises(LayoutError) as err:
        parse_layout(yaml.safe_dump(data), "l.yaml")
    assert err.value.entry == "triads.acc.y" and "is not a field" in err.value.reason
    data = yaml.safe_load((LAYOUTS / "six_dof.yaml").read_text())
    data["imus"]["imu"]["gyro"] = {"a": 1}
    with pytest.raises(LayoutError) as err:
        parse_layout(yaml.safe_dump(data), "l.yaml")
    assert err.value.entry == "imus.imu.gyro" and "is not a triad" in err.value.reason


def test_a_key_with_a_line_break_stays_on_one_line():
    data = yaml.safe_load((LAYOUTS / "six_dof.yaml").read_text())
    data["triads"]["a\nb"] = data["triads"].pop("acc")
    with pytest.raises(LayoutError) as err:
        parse_layout(yaml.safe_dump(data), "l.yaml")
    assert "\n" not in str(err.value) and "a\\nb" in str(err.value)
