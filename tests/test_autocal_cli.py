"""The autocal command line: offline subcommands and its errors (one or two lines, never a traceback)."""

import subprocess

import numpy as np
import yaml

from autocal_core import calibration as calibration_file
from calib_solver import observations, synthetic
from rostest_support import ROOT, executable, ros_environment

PROCEDURES = ROOT / "src" / "calib_sequencer" / "procedures"


def autocal(*args, cwd=None, timeout=120):
    return subprocess.run([str(executable("autocal")), *map(str, args)], env=ros_environment(), cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def assert_clean_error(done, *fragments):
    """Exit code 2, the message on stderr in at most a few lines, no traceback."""
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert "Traceback" not in done.stderr and "Traceback" not in done.stdout
    for fragment in fragments:
        assert fragment in done.stderr, done.stderr


def test_validate_prints_the_planned_duration_of_a_valid_procedure():
    done = autocal("validate", PROCEDURES / "six_position.yaml")
    assert done.returncode == 0, done.stderr
    assert "valid: six_position, 14 steps, planned duration" in done.stdout


def test_validate_reports_every_error_with_step_field_and_limit(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ntime_limit: 100\nsteps:\n"
                   "  - {command: ROTATE, speed_ia: 99, time: 5}\n"
                   "  - {command: MOVE, pos_ia: 500, pos_oa: 0}\n"
                   "  - {command: SPIN}\n")
    done = autocal("validate", bad)
    assert_clean_error(done, str(bad), "step 1: speed_ia = 99.0", "step 2: pos_ia = 500.0", "step 3")
    assert "40" in done.stderr and "180" in done.stderr


def test_validate_of_a_missing_file_and_a_bad_parameter_file(tmp_path):
    assert_clean_error(autocal("validate", tmp_path / "nope.yaml"), "nope.yaml", "no such procedure file")
    params = tmp_path / "rig.yaml"
    params.write_text("imu_bridge:\n  ros__parameters:\n    port: x\nwrong_node:\n  ros__parameters: {}\n")
    assert_clean_error(autocal("validate", PROCEDURES / "short.yaml", "--params", params),
                       str(params), "wrong_node", "allowed")


def test_solve_recovers_a_known_sensor_from_an_observation_file(tmp_path):
    rng = np.random.default_rng(3)
    sensor = synthetic.Sensor.random(rng)
    obs = synthetic.accel_observations(sensor, rng, sigma=1e-5, triad="acc1")
    csv = observations.write(tmp_path / "observations.csv", obs)
    done = autocal("solve", csv, "--out", tmp_path / "out" / "cal.yaml")
    assert done.returncode == 0, done.stderr
    assert "acc1" in done.stdout
    cal = calibration_file.load(tmp_path / "out" / "cal.yaml")
    np.testing.assert_allclose(cal.triads["acc1"].matrix, sensor.correction(), atol=1e-3)
    assert (tmp_path / "out" / "calConsts.h").exists() and (tmp_path / "out" / "calConsts.c").exists()


def test_solve_refuses_an_undeterminable_file_in_one_message(tmp_path):
    rng = np.random.default_rng(4)
    obs = synthetic.accel_observations(synthetic.Sensor.random(rng), rng, poses=((0, 0), (0, 180)))
    csv = observations.write(tmp_path / "observations.csv", obs)
    done = autocal("solve", csv)
    assert_clean_error(done, "acc1")
    assert not (tmp_path / "calibration.yaml").exists()


def test_calibrate_needs_a_rig_and_existing_ports(tmp_path):
    assert_clean_error(autocal("calibrate"), "--sim", "--imu-port")
    assert_clean_error(autocal("calibrate", "--imu-port", tmp_path / "imu", "--table-port", tmp_path / "table"),
                       "no such serial port")


def test_calibrate_refuses_an_invalid_layout_before_starting_anything(tmp_path):
    layout = tmp_path / "layout.yaml"
    layout.write_text(yaml.safe_dump({"frame_id": "X", "rate_hz": 50, "fields": [
        {"sensor": "a", "axis": "x", "kind": "accel", "unit": "g"},
        {"sensor": "a", "axis": "x", "kind": "accel", "unit": "g"}]}))
    done = autocal("calibrate", "--sim", "--layout", layout, "--procedure", PROCEDURES / "short.yaml")
    assert_clean_error(done, "invalid layout", str(layout))


def test_validate_uses_the_table_limits_of_the_rig_file(tmp_path):
    rig = yaml.safe_load((ROOT / "src" / "autocal" / "config" / "rig.yaml").read_text())
    rig["rotary_table"]["ros__parameters"].update(max_speed=8.0, travel_speed=8.0)
    params = tmp_path / "slow_rig.yaml"
    params.write_text(yaml.safe_dump(rig))
    done = autocal("validate", PROCEDURES / "six_position.yaml", "--params", params)
    assert_clean_error(done, "step 3: speed_ia = 10.0", "max speed 8 deg/s")


def test_solve_takes_the_method(tmp_path):
    from calib_solver.estimator import METHODS
    from autocal.cli import METHOD_CHOICES
    assert METHOD_CHOICES == METHODS
    rng = np.random.default_rng(5)
    sensor = synthetic.Sensor.random(rng)
    csv = observations.write(tmp_path / "observations.csv",
                             synthetic.accel_observations(sensor, rng, sigma=1e-5, triad="acc1"))
    for method in METHODS:
        done = autocal("solve", csv, "--method", method, "--out", tmp_path / method / "cal.yaml")
        assert done.returncode == 0, done.stderr
        cal = calibration_file.load(tmp_path / method / "cal.yaml")
        assert cal.options["method"] == method and cal.triads["acc1"].fit["method"] == method
        np.testing.assert_allclose(cal.triads["acc1"].matrix, sensor.correction(), atol=1e-3)
    assert_clean_error(autocal("solve", csv, "--method", "magic"), "magic", "sensor_model")


def test_autocal_is_on_the_path_after_sourcing_env_sh():
    done = subprocess.run(["bash", "-c", f"source {ROOT / 'tools' / 'env.sh'} && command -v autocal && autocal --help"],
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0].endswith("/autocal") and "calibrate" in done.stdout
