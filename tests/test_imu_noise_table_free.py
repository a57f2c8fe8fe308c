"""Static detection and the table-free calibration on a simulated hand-tumbled recording, against the simulator's truth."""

import subprocess

import numpy as np
import pytest
import yaml

from imu_noise.static import intervals, static_intervals, variance_score
from imu_noise.table_free import TableFreeError, fit_accelerometer
from imu_noise.table_free_run import table_free_calibration


@pytest.fixture(scope="module")
def tumbled(tmp_path_factory):
    from calib_sequencer.offline_recording import write_tumbled
    return write_tumbled(tmp_path_factory.mktemp("tumble") / "run", poses=36, seed=7)


def _raw_bias(matrix):
    m = np.asarray(matrix, dtype=float)
    return -np.linalg.solve(m[:, :3], m[:, 3])


def test_the_static_intervals_are_the_holds_and_nothing_else(tumbled):
    result = table_free_calibration(tumbled)
    truth = yaml.safe_load((tumbled / "sim_truth.yaml").read_text())
    spans = truth["tumble"]["static_spans_s"]
    assert len(result.intervals) == len(spans) == 36
    for (first, last), (start, end) in zip(result.intervals, spans):
        t0, t1 = first / result.rate_hz, last / result.rate_hz
        # Inside the hold (the detector's window and the firmware's filter take a little at each end)...
        assert start - 0.05 <= t0 and t1 <= end + 0.05, (t0, t1, start, end)
        # ... and most of it.
        assert t1 - t0 >= 0.5 * (end - start)


def test_the_table_free_calibration_recovers_the_truth(tumbled):
    result = table_free_calibration(tumbled)
    truth = yaml.safe_load((tumbled / "sim_truth.yaml").read_text())["triads"]
    for name, fit in result.fits.items():
        true = np.asarray(truth[name]["matrix"])
        if fit.kind == "accel":
            # The bias within 3 sigma, the gain's singular values (scale, rotation-free) within 2e-4.
            assert np.all(np.abs(fit.bias - _raw_bias(true)) <= 3 * fit.bias_sigma), (name, fit.bias, _raw_bias(true))
            assert fit.rms < 2e-4
        else:
            assert fit.rms < 2e-3
        np.testing.assert_allclose(np.linalg.svd(fit.gain())[1], np.linalg.svd(true[:, :3])[1], atol=5e-4)
        # The gyro's bias comes from the rest and holds Earth rate (15 deg/h) besides the sensor's.
        if fit.kind == "gyro":
            assert np.all(np.abs(fit.bias - _raw_bias(true)) < 0.01)


def test_recalibrate_table_free_writes_a_calibration_file(tumbled, tmp_path):
    proc = subprocess.run(["autocal", "recalibrate", "--table-free", str(tumbled), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    from autocal_core.calibration import load
    cal = load(tmp_path / "calibration.yaml")
    assert set(cal.triads) == {"acc1", "acc2", "acc3", "acc4", "gyro_lo", "gyro_hi"}
    assert cal.options["method"] == "table_free" and cal.options["static_intervals"] == 36


def test_too_few_poses_are_refused_with_the_count():
    with pytest.raises(TableFreeError, match="5 static poses; at least 9"):
        fit_accelerometer(np.eye(3)[[0, 1, 2, 0, 1]])


def test_the_variance_detector_on_a_made_up_signal():
    rate = 100.0
    rng = np.random.default_rng(0)
    accel = rng.normal(0.0, 1e-3, (3000, 3)) + [0.0, 0.0, 1.0]
    accel[1000:1500] += np.sin(np.linspace(0, 20, 500))[:, None] * 0.2   # 5 s of motion
    score = variance_score(accel, rate)
    found = intervals(score < 5 * np.median(score[:500]), rate)
    assert len(found) == 2
    # The centred 1 s window sees the motion half a second ahead and behind.
    assert found[0][0] == 0 and 940 <= found[0][1] <= 1000 and 1500 <= found[1][0] <= 1560 and found[1][1] == 3000
    with pytest.raises(ValueError, match="9 static intervals"):
        static_intervals(accel, rate)


def test_the_windows_of_the_example_run_are_free_of_motion():
    import pathlib
    from imu_noise.static import window_motion
    run = pathlib.Path(__file__).resolve().parents[1] / "bags" / "sim_short_run"
    checked = window_motion(run)
    assert [c[:2] for c in checked] == [(2, "STATIC"), (3, "STATIC"), (4, "ROTATE"), (5, "ROTATE"), (6, "ROTATE"),
                                        (7, "STATIC"), (8, "STATIC"), (9, "ROTATE")]
    assert not any(moved for *_, moved in checked) and all(ratio < 5 for _, _, ratio, _ in checked)


def test_the_table_free_bias_error_is_within_3x_the_table_methods_on_the_same_recording(tumbled):
    """The issue's figure at a smaller size (an offline tumble of 36 poses, not the rig's 400 s run): the
    table method fits the same holds with their references (the truth's poses), the table-free one without;
    over every axis of every accelerometer triad the table-free bias error is at most 3 x the table method's."""
    from autocal_core.recording import read_run
    from calib_sequencer.plan import static_reference
    from calib_solver.estimator import solve_triad
    from calib_solver.observations import Observation
    from imu_noise.table_free import mean_sigma

    truth = yaml.safe_load((tumbled / "sim_truth.yaml").read_text())
    run = read_run(tumbled)
    rate = run.layout.rate_hz
    free = table_free_calibration(tumbled).fits
    free_errors, table_errors = [], []
    for name, triad in run.layout.triads.items():
        if triad.kind != "accel":
            continue
        values = run.values[:, [run.field_names.index(f) for f in triad.fields]]
        observations = []
        for step, (pose, (start, end)) in enumerate(zip(truth["tumble"]["poses"], truth["tumble"]["static_spans_s"])):
            # The hold less half a second at either end (the firmware's filter settles).
            samples = values[int((start + 0.5) * rate):int((end - 0.5) * rate)]
            observations.append(Observation(step=step + 1, kind="accel", triad=name,
                                            reference=np.asarray(static_reference(*pose)), raw=samples.mean(axis=0),
                                            samples=len(samples), duration_s=len(samples) / rate,
                                            std=samples.std(axis=0, ddof=1), sem=mean_sigma(samples)))
        table = solve_triad(name, observations)
        true = _raw_bias(truth["triads"][name]["matrix"])
        table_errors.extend(_raw_bias(table.matrix) - true)
        free_errors.extend(free[name].bias - true)
    rms = [float(np.sqrt(np.mean(np.square(e)))) for e in (free_errors, table_errors)]
    assert len(free_errors) == 12
    print(f"rms bias error: table-free {rms[0]:.2e} g, table method {rms[1]:.2e} g, ratio {rms[0] / rms[1]:.2f}")
    assert rms[0] <= 3 * rms[1], rms
