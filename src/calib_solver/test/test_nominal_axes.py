"""Misalignment against each module's nominal mounting: a module turned by 90 deg shows its few mrad."""

import numpy as np
import pytest

from autocal_core import calibration as calmod
from autocal_core.kinematics import rot_z
from calib_solver import report, synthetic
from calib_solver.estimator import SolveOptions, nominal_axes, sensor_parameters, solve


def _turned_sensor(rng, mounting):
    """A synthetic accelerometer whose raw axes are those of a module with the given mounting."""
    sensor = synthetic.Sensor.random(rng, scale_error=0.01, misalignment=0.004)
    small = sensor.s.copy()
    sensor.s = small @ mounting.T
    return sensor, small


@pytest.mark.parametrize("mounting", [
    np.round(rot_z(90.0)),
    np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float),
    np.array([[-1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float),   # mirrored (a swapped wire)
], ids=["z90", "cyclic", "mirror_x"])
def test_a_turned_module_reports_its_nominal_axes_and_small_misalignment(mounting):
    rng = np.random.default_rng(11)
    sensor, small = _turned_sensor(rng, mounting)
    obs = synthetic.accel_observations(sensor, rng, sigma=1e-6, triad="acc1")
    triad = solve(obs, SolveOptions()).triads["acc1"]
    np.testing.assert_array_equal(triad.fit["nominal_axes"], mounting.T.astype(int))
    mis = np.asarray(triad.fit["misalignment"])
    assert np.abs(mis).max() < 0.02, mis    # a few mrad, never ~1571 mrad
    # ... and exactly the misalignment of the module in its own axes.
    _, _, own, _ = sensor_parameters(np.column_stack([np.linalg.inv(small), np.zeros(3)]))
    np.testing.assert_allclose(mis, own, atol=1e-4)


def test_the_report_names_the_nominal_mounting_once_per_triad():
    rng = np.random.default_rng(12)
    sensor, _ = _turned_sensor(rng, np.round(rot_z(90.0)))
    cal = solve(synthetic.accel_observations(sensor, rng, sigma=1e-6, triad="acc1"), SolveOptions())
    page = report.html_report(calmod.loads(calmod.dumps(cal)))
    assert page.count("nominal mounting") == 1
    assert "raw x = +y, raw y = -x, raw z = +z" in page


def test_truth_errors_compare_in_the_fits_nominal_frame():
    rng = np.random.default_rng(13)
    sensor, _ = _turned_sensor(rng, np.round(rot_z(-90.0)))
    triad = solve(synthetic.accel_observations(sensor, rng, sigma=1e-6, triad="acc1"), SolveOptions()).triads["acc1"]
    errors = report.truth_errors(triad, sensor.correction())
    assert max(abs(e["error"]) * e["scale"] for e in errors if "misalignment" in e["parameter"]) < 0.01


def test_nominal_axes_of_an_aligned_triad_are_the_identity():
    np.testing.assert_array_equal(nominal_axes(np.eye(3) + 0.01), np.eye(3, dtype=int))


def test_options_print_as_a_table():
    rng = np.random.default_rng(14)
    cal = solve(synthetic.accel_observations(synthetic.Sensor.random(rng), rng, 1e-5), SolveOptions())
    page = report.html_report(cal)
    assert "{'method'" not in page and "<th style='text-align:left'>method</th>" in page
