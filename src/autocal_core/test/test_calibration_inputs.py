"""Calibration files that are not calibrations (bytes, text, truncated or mutated files): one CalibrationError line."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from autocal_core import calibration as calmod
from autocal_core.calibration import Calibration, CalibrationError, TriadCalibration
from input_mutations import assert_one_line, garbage_bytes, mutated_yaml, random_text

FIXTURE = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _valid():
    eye = np.hstack([np.eye(3), np.full((3, 1), 0.01)])
    gyro = TriadCalibration("gyro", eye, g_sensitivity=np.eye(3) * 0.1,
                            temperature={"reference": 25.0, "coefficient": [0.1, 0.2, 0.3]},
                            fit={"rms_residual": [1e-4, 2e-4, None], "flags": ["few poses"], "bias": [1, 2, 3]})
    cal = Calibration({"acc": TriadCalibration("accel", eye), "gyr": gyro}, unit="u1", run="r1",
                      procedure={"name": "six", "sha256": "ab"}, options={"earth_rate": "ignore"})
    return cal.to_dict()


VALID = _valid()


def _loads(text):
    try:
        cal = calmod.loads(text, "cal.yaml")
    except CalibrationError as err:
        assert_one_line(err, "cal.yaml")
        return err
    for triad in cal.triads.values():
        assert triad.matrix.shape == (3, 4) and np.all(np.isfinite(triad.matrix))
        triad.apply([1.0, 2.0, 3.0], temperature=20.0, force=[0, 0, 1])
        assert triad.rms_residual is None or len(triad.rms_residual) == 3
        assert all(isinstance(f, str) for f in triad.flags)
    assert isinstance(cal.procedure, dict) and isinstance(cal.options, dict) and isinstance(cal.source, dict)
    return cal


def test_the_valid_file_reads():
    assert isinstance(_loads(calmod.dumps(calmod.loads(calmod.yaml.safe_dump(VALID)))), Calibration)


@FIXTURE
@given(data=garbage_bytes())
def test_any_bytes_give_a_calibration_or_a_calibration_error(data, tmp_path):
    path = tmp_path / "cal.yaml"
    path.write_bytes(data)
    try:
        calmod.load(path)
    except CalibrationError as err:
        assert_one_line(err, path)


@settings(max_examples=300, deadline=None)
@given(text=random_text())
def test_any_text_gives_a_calibration_or_a_calibration_error(text):
    _loads(text)


@settings(max_examples=500, deadline=None)
@given(text=mutated_yaml(VALID))
def test_a_mutated_calibration_is_valid_or_refused_in_one_line(text):
    _loads(text)


@pytest.mark.parametrize("content, message", [
    (b"\x00\x01\x02", "binary data (a NUL byte at offset 0), not a calibration file"),
    (b"format: autocal-calibration/1\nunit: \xff\n", "not UTF-8 text (byte 0xff at offset 36)"),
    (b"format: autocal-calibration/1\ntriads:\n  a: {kind: accel, matrix: [[1, 0", "not valid YAML (line "),
])
def test_unreadable_files_are_named_with_the_reason(content, message, tmp_path):
    path = tmp_path / "cal.yaml"
    path.write_bytes(content)
    with pytest.raises(CalibrationError) as err:
        calmod.load(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value), str(err.value)


def _with(triad=None, **top):
    text = "format: autocal-calibration/1\ntriads:\n  a: {kind: accel, matrix: [[1,0,0,0],[0,1,0,0],[0,0,1,0]]"
    text += (", " + triad if triad else "") + "}\n"
    return text + "".join(f"{k}: {v}\n" for k, v in top.items())


@pytest.mark.parametrize("text, message", [
    (_with().replace("[0,0,1,0]", "[0,0,1,1.0e+400]"), "triads.a.matrix: holds a non-finite value (inf in row 2)"),
    (_with().replace("[0,0,1,0]", "[0,0,1,\"0\"]"), "triads.a.matrix: not a 3 x 4 matrix of numbers (row 2 holds '0')"),
    (_with().replace("[0,0,1,0]", "[0,0,1,true]"), "triads.a.matrix: not a 3 x 4 matrix of numbers (row 2 holds True)"),
    (_with().replace("[0,0,1,0]", "[0,0,1," + "9" * 400 + "]"), "triads.a.matrix: holds a non-finite value"),
    # Finite but no correction: applied to a reading it would overflow (inf on the calibrated topics).
    (_with().replace("[0,0,1,0]", "[0,0,1.0e+300,0]"), "triads.a.matrix: 1e+300 in row 2 (allowed: |value| <= 1e+06)"),
    (_with("g_sensitivity: [[0,0,0],[0,-2.0e+7,0],[0,0,0]]"),
     "triads.a.g_sensitivity: -20000000.0 in row 1 (allowed: |value| <= 1e+06)"),
    (_with("temperature: {reference: 1.0e+300, coefficient: [0, 0, 0]}"),
     "triads.a.temperature.reference: 1e+300 (allowed: a finite number, degC, -273.15 to 1000)"),
    (_with("temperature: {reference: [1], coefficient: [0, 0, 0]}"),
     "triads.a.temperature.reference: [1] (allowed: a finite number, degC, -273.15 to 1000)"),
    (_with("temperature: {reference: 20, coefficient: [0, .nan, 0]}"), "triads.a.temperature.coefficient: holds"),
    (_with("rms_residual: abc"), "triads.a.rms_residual: 'abc' (allowed: 3 finite numbers or null)"),
    (_with("flags: 3"), "triads.a.flags: 3 (allowed: a list of strings)"),
    (_with("kind: [accel]").replace("{kind: accel, ", "{"), "triads.a.kind: ['accel'] (allowed: accel, gyro)"),
    (_with(procedure="[a, b]"), "cal.yaml: procedure: expected {name, sha256}, got list"),
    (_with(options="7"), "cal.yaml: options: expected a mapping of solver options, got int"),
    (_with(unit="x\nunit: y"), "not valid YAML (line 5, column 1): duplicate key 'unit'"),
])
def test_wrong_values_are_refused_naming_the_entry(text, message):
    with pytest.raises(CalibrationError) as err:
        calmod.loads(text, "cal.yaml")
    assert str(err.value).startswith("cal.yaml: ") and message in str(err.value), str(err.value)
