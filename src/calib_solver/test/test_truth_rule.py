"""The truth rule's count: each physical estimate once (two triads that read one channel on one axis)."""

import pathlib

import numpy as np
import yaml

from autocal_core.layout import load_layout
from calib_solver import report, synthetic
from calib_solver.estimator import SolveOptions, solve

SCC4 = pathlib.Path(__file__).resolve().parents[2] / "autocal_core" / "layouts" / "scc4.yaml"


def test_the_axes_that_read_an_earlier_triads_channel_are_shared(tmp_path):
    # scc4: gyro_lo (gyro1, gyro2, gyro4) and gyro_hi (gyro1, gyro3, gyro4) share x and z.
    assert report.shared_axes(load_layout(SCC4)) == {("gyro_hi", 0), ("gyro_hi", 2)}
    # One channel on different axes is not one estimate: only the axis that reads it as the same axis is.
    data = yaml.safe_load(SCC4.read_text())
    data["triads"]["gyro_hi"] = {"kind": "gyro", "x": "gyro3.rate", "y": "gyro1.rate", "z": "gyro4.rate"}
    other = tmp_path / "layout.yaml"
    other.write_text(yaml.safe_dump(data, sort_keys=False))
    assert report.shared_axes(load_layout(other)) == {("gyro_hi", 2)}


def test_truth_z_leaves_the_shared_axes_out_and_counts_a_missing_sigma_as_infinite():
    rng = np.random.default_rng(3)
    sensor = synthetic.Sensor.random(rng, scale_error=0.01, misalignment=0.004)
    triad = solve(synthetic.accel_observations(sensor, rng, sigma=1e-5, triad="acc1"), SolveOptions()).triads["acc1"]

    class _Calibration:
        triads = {"acc1": triad}
    truth = {"acc1": {"matrix": triad.matrix.tolist()}}
    assert report.truth_z(_Calibration, truth) == [0.0] * 12                  # 3 bias, 3 scale, 6 misalignment
    assert len(report.truth_z(_Calibration, truth, {("acc1", 1)})) == 8         # the y axis: bias, scale, yx, yz
    triad.fit["bias_sigma"] = [0.0, 0.0, 0.0]
    assert report.truth_z(_Calibration, truth)[:3] == [np.inf] * 3
