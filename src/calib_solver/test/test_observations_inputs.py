"""Observation files that are not observations (bytes, text, truncated or mutated CSV): one ObservationError line."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from calib_solver import observations as obsmod
from calib_solver.observations import Observation, ObservationError
from input_mutations import assert_one_line, garbage_bytes, mutated_csv, random_text

FIXTURE = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

VALID = obsmod.dumps([
    Observation(1, "accel", "acc1", [0, 0, 1], [0.01, -0.02, 1.003], 250, 5.0,
                temperature=23.5, std=[3e-3, 3e-3, 3e-3], sem=[4e-4, 4e-4, 4e-4]),
    Observation(2, "gyro", "gyro_lo", [0, 0, 10], [0.1, 0.2, 10.05], 250, 5.0,
                pose=(0.0, 0.0), speed=(10.0, 0.0), force=[0, 0, 1]),
    Observation(3, "gyro_angle", "gyro_lo", [360, 0, 0], [361.0, 2.0, -1.0], 600, 6.0),
])


def _loads(text):
    try:
        observations = obsmod.loads(text, "obs.csv")
    except ObservationError as err:
        assert_one_line(err, "obs.csv")
        return err
    assert observations
    for o in observations:
        assert o.kind in obsmod.KINDS and o.triad and o.samples > 0 and o.duration_s > 0
        assert np.all(np.isfinite(o.reference)) and np.all(np.isfinite(o.raw))
    return observations


@FIXTURE
@given(data=garbage_bytes())
def test_any_bytes_give_observations_or_an_observation_error(data, tmp_path):
    path = tmp_path / "obs.csv"
    path.write_bytes(data)
    try:
        obsmod.read(path)
    except ObservationError as err:
        assert_one_line(err, path)


@settings(max_examples=300, deadline=None)
@given(text=random_text())
def test_any_text_gives_observations_or_an_observation_error(text):
    _loads(obsmod.REQUIRED_COLUMNS[0] + text)
    _loads(text)


@settings(max_examples=500, deadline=None)
@given(text=mutated_csv(VALID))
def test_a_mutated_file_is_valid_or_refused_in_one_line(text):
    _loads(text)


@pytest.mark.parametrize("content, message", [
    (b"step,kind\x00", "binary data (a NUL byte at offset 9), not an observation file"),
    (b"step,kind,triad\n1,accel,acc\xb51\n", "not UTF-8 text (byte 0xb5 at offset 27), not an observation file"),
])
def test_unreadable_files_are_named_with_the_reason(content, message, tmp_path):
    path = tmp_path / "obs.csv"
    path.write_bytes(content)
    with pytest.raises(ObservationError) as err:
        obsmod.read(path)
    assert str(err.value) == f"{path}: {message}"


def test_a_directory_is_not_an_observation_file(tmp_path):
    with pytest.raises(ObservationError, match="is a directory"):
        obsmod.read(tmp_path)


HEAD = ",".join(obsmod.REQUIRED_COLUMNS)


@pytest.mark.parametrize("text, message", [
    (HEAD + "\n1,accel,acc1,0,0,1,0,0,1e400,10,1\n", "line 2, column raw_z: '1e400' is not finite"),
    (HEAD + "\n1,accel,acc1,0,0,1,0,0,1," + "9" * 5000 + ",1\n", "line 2, column samples: '9999"),
    (HEAD + "\n1,accel,acc1,0,0,1,1e308,0,1,10,1\n", "column raw_x: '1e308' is out of range (allowed: |value| <= 1e+09)"),
    (HEAD + "\n1,accel,a b,0,0,1,0,0,1,10,1\n", "column triad: 'a b' is not a triad name"),
    (HEAD + "\n1,accel,\"acc1\n,0,0,1,0,0,1,10,1\n", "line 3: not CSV: unexpected end of data"),
    (HEAD + "\n1,accel,acc1,0,0,1,0,0,1,10," + "1" * 200000 + "\n", "not CSV: field larger than field limit"),
    (HEAD + ",step\n", "column(s) step given twice"),
    (HEAD.replace("step", "ste\np") + "\n", "missing column(s) step"),
])
def test_bad_values_and_broken_csv_are_refused_in_one_line(text, message):
    with pytest.raises(ObservationError) as err:
        obsmod.loads(text, "obs.csv")
    assert_one_line(err.value, "obs.csv")
    assert message in str(err.value), str(err.value)
