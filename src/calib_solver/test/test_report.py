"""The HTML report and the residual table: every triad, its parameters and its plots, self-contained."""

import numpy as np
import pytest

from autocal_core import calibration as calmod
from calib_solver import report, synthetic
from calib_solver.estimator import SolveOptions, solve


def test_reports_show_every_triad_its_parameters_and_plots():
    rng = np.random.default_rng(5)
    gyro = synthetic.Sensor.random(rng, g_sensitivity=0.01)
    obs = synthetic.accel_observations(synthetic.Sensor.random(rng), rng, 2e-4) + synthetic.gyro_observations(
        gyro, rng, 3e-3, static_poses=synthetic.SIX_POSES, first_step=7)
    cal = solve(obs, SolveOptions(g_sensitivity=True), unit="SN9")
    table = report.residual_table(cal).splitlines()
    assert table[0].split() == ["sensor", "x", "y", "z", "unit"]
    assert table[1].split()[0] == "acc1" and table[1].split()[-1] == "g"
    assert table[2].split()[0] == "gyro_lo" and table[2].split()[-1] == "deg/s"
    assert float(table[1].split()[1]) == pytest.approx(cal.triads["acc1"].fit["max_abs_residual"][0], rel=1e-3)
    page = report.html_report(calmod.loads(calmod.dumps(cal)))   # from the file, as a reader would
    assert page.count("data:image/png;base64,") == 2 and "g-sensitivity of x" in page and "SN9" in page
    assert "<script" not in page and "src='http" not in page and "href=" not in page   # self-contained
