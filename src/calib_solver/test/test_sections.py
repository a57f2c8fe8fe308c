"""Observations from labelled static poses and hand turns (the Ferraris kind of session)."""

import numpy as np
import pytest

from calib_solver import synthetic
from autocal_core import kinematics
from calib_solver.estimator import SolveOptions, solve
from calib_solver.observations import ObservationError
from calib_solver.sections import observations_from_sections

POSES = {"x_p": (90, 90), "x_a": (-90, 90), "y_p": (0, 90), "y_a": (0, -90), "z_p": (0, 0), "z_a": (0, 180)}


def _session(accel, gyro, sense=-1.0, rate_hz=100.0):
    static = {k: (np.tile(accel.read(kinematics.specific_force(*p)), (200, 1)),
                  np.tile(gyro.read(np.zeros(3), force=kinematics.specific_force(*p)), (200, 1)))
              for k, p in POSES.items()}
    turns = {}
    for k, name in enumerate(("x_rot", "y_rot", "z_rot")):
        rate = np.zeros(3)
        rate[k] = sense * 60.0                     # 6 s at 60 deg/s: one turn
        up = np.eye(3)[k]
        turns[name] = (np.tile(accel.read(up), (600, 1)), np.tile(gyro.read(rate, force=up), (600, 1)))
    return static, turns, rate_hz


@pytest.mark.parametrize("sense", [1.0, -1.0])
def test_noise_free_session_recovers_both_triads_and_reads_each_sense(sense):
    rng = np.random.default_rng(1)
    accel = synthetic.Sensor.random(rng, gain=2048.0, bias=30.0)
    gyro = synthetic.Sensor.random(rng, gain=16.4, bias=5.0, g_sensitivity=0.5)
    obs = observations_from_sections(*_session(accel, gyro, sense))
    angles = [o for o in obs if o.kind == "gyro_angle"]
    assert [o.reference.tolist() for o in angles] == (sense * 360.0 * np.eye(3)).tolist()
    cal = solve(obs, SolveOptions(g_sensitivity=True))
    assert np.abs(cal.triads["acc"].matrix - accel.correction()).max() < 1e-9
    assert np.abs(cal.triads["gyro"].matrix - gyro.correction()).max() < 1e-9


def test_a_section_without_a_dominant_axis_is_refused():
    rng = np.random.default_rng(2)
    accel, gyro = synthetic.Sensor.random(rng), synthetic.Sensor.random(rng)
    static, turns, rate = _session(accel, gyro)
    static["x_p"] = (np.tile([0.6, 0.6, 0.5], (10, 1)), static["x_p"][1])
    with pytest.raises(ObservationError, match=r"static section x_p: no dominant axis"):
        observations_from_sections(static, turns, rate)
