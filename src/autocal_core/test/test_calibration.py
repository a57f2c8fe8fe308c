"""The calibration value object and its YAML file contract."""

import numpy as np
import pytest
import yaml
from hypothesis import given, settings, strategies as st

from autocal_core import calibration as calmod
from autocal_core.calibration import Calibration, CalibrationError, TriadCalibration


def _calibration():
    rng = np.random.default_rng(2)
    m = np.hstack([np.eye(3) + 1e-3 * rng.normal(size=(3, 3)), 1e-2 * rng.normal(size=(3, 1))])
    g = TriadCalibration("gyro", m * 2, g_sensitivity=1e-3 * rng.normal(size=(3, 3)),
                         temperature={"reference": 25.0, "coefficient": [1e-3, -2e-3, 5e-4]},
                         fit={"bias": [0.1, 0.2, 0.3], "flags": ["outlier:step 7"]})
    return Calibration({"acc1": TriadCalibration("accel", m), "gyro_lo": g}, unit="SN42",
                       run="r1", procedure={"name": "six", "sha256": "ab" * 32},
                       source={"observations": "obs.csv"}, options={"method": "sensor_model"})


def test_round_trip_is_exact_and_versioned(tmp_path):
    cal = _calibration()
    path = cal.save(tmp_path / "calibration.yaml")
    data = yaml.safe_load(path.read_text())
    assert data["format"] == "autocal-calibration/1"
    assert data["triads"]["acc1"]["units"] == "g" and data["triads"]["gyro_lo"]["units"] == "deg/s"
    back = calmod.load(path)
    assert (back.unit, back.run, back.created, back.procedure) == (cal.unit, cal.run, cal.created, cal.procedure)
    for name in cal.triads:
        assert np.array_equal(back.triads[name].matrix, cal.triads[name].matrix)
    assert np.array_equal(back.triads["gyro_lo"].g_sensitivity, cal.triads["gyro_lo"].g_sensitivity)
    assert back.triads["gyro_lo"].temperature == cal.triads["gyro_lo"].temperature
    assert back.triads["gyro_lo"].flags == ["outlier:step 7"]


def test_apply_is_matrix_times_raw_and_one_with_optional_terms():
    cal = _calibration()
    raw = np.array([[0.1, -0.2, 0.98], [1.0, 0.0, 0.0]])
    m = cal.triads["acc1"].matrix
    assert np.allclose(cal.apply("acc1", raw), (m @ np.c_[raw, np.ones(2)].T).T)
    assert np.allclose(cal.apply("acc1", raw[0]), m @ np.r_[raw[0], 1])
    g = cal.triads["gyro_lo"]
    f, t = np.array([0, 0, 1.0]), 30.0
    expected = g.matrix @ np.r_[raw[0], 1] + g.g_sensitivity @ f + 5.0 * np.array(g.temperature["coefficient"])
    assert np.allclose(cal.apply("gyro_lo", raw[0], temperature=t, force=f), expected)
    with pytest.raises(CalibrationError, match="triad 'acc9': not in the calibration"):
        cal.apply("acc9", raw)


def test_identity_changes_nothing():
    cal = Calibration.identity({"acc1": "accel", "gyro": "gyro"})
    raw = np.array([0.3, -0.1, 0.9])
    assert np.array_equal(cal.apply("acc1", raw), raw) and cal.triads["gyro"].units == "deg/s"


def test_minimal_hand_written_file_reads():
    text = "format: autocal-calibration/1\ntriads:\n  a: {kind: accel, matrix: [[1,0,0,0],[0,1,0,0],[0,0,1,0.5]]}\n"
    cal = calmod.loads(text, "m.yaml")
    assert cal.apply("a", [0, 0, 0])[2] == 0.5


BASE = {"format": "autocal-calibration/1",
        "triads": {"a": {"kind": "accel", "units": "g", "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]}}}


def _broken(**changes):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    for key, value in changes.items():
        if key == "format":
            data["format"] = value
        else:
            data["triads"]["a"][key] = value
    return yaml.safe_dump(data)


@pytest.mark.parametrize("text, message", [
    (_broken(format="autocal-calibration/2"), "format 'autocal-calibration/2': this reader reads 'autocal-calibration/1'"),
    (_broken(kind="magnetometer"), "triads.a.kind: 'magnetometer' (allowed: accel, gyro)"),
    (_broken(units="m/s^2"), "triads.a.units: 'm/s^2' (a accel triad is in g)"),
    (_broken(matrix=[[1, 0, 0], [0, 1, 0], [0, 0, 1]]), "triads.a.matrix: shape (3, 3), expected 3 rows of 4"),
    (_broken(matrix=[[1, 0, 0, ".nan"], [0, 1, 0, 0], [0, 0, 1, 0]]), "triads.a.matrix: not a 3 x 4 matrix"),
    (_broken(matrix=[[1, 0, 0, float("nan")], [0, 1, 0, 0], [0, 0, 1, 0]]), "triads.a.matrix: holds a non-finite"),
    (_broken(g_sensitivity=[[1, 2]]), "triads.a.g_sensitivity: shape (1, 2)"),
    ("format: autocal-calibration/1\ntriads: {}\n", "triads: expected a non-empty mapping"),
    ("- 1\n", "expected a mapping at the top"),
    ("a: [\n", "not valid YAML (line 2"),
])
def test_broken_files_are_refused_naming_file_and_entry(text, message):
    with pytest.raises(CalibrationError) as err:
        calmod.loads(text, "cal.yaml")
    assert str(err.value).startswith("cal.yaml: ") and message in str(err.value)


def test_missing_matrix_is_named():
    data = yaml.safe_load(yaml.safe_dump(BASE))
    del data["triads"]["a"]["matrix"]
    with pytest.raises(CalibrationError, match=r"triads\.a\.matrix: missing"):
        calmod.loads(yaml.safe_dump(data), "c.yaml")


finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(st.dictionaries(st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True),
                       st.tuples(st.sampled_from(["accel", "gyro"]), st.lists(finite, min_size=12, max_size=12)),
                       min_size=1, max_size=4))
def test_any_matrices_round_trip_bit_exactly(triads):
    cal = Calibration({n: TriadCalibration(k, np.array(m).reshape(3, 4)) for n, (k, m) in triads.items()})
    back = calmod.loads(calmod.dumps(cal))
    assert list(back.triads) == list(cal.triads)
    assert all(np.array_equal(back.triads[n].matrix, cal.triads[n].matrix) for n in cal.triads)
