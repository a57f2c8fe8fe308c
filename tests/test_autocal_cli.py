"""The autocal command line: offline subcommands and its errors (one or two lines, never a traceback)."""

import subprocess

import numpy as np
import yaml

from autocal_core import calibration as calibration_file
from calib_solver import observations, synthetic
from rostest_support import ROOT, executable, processes_mentioning, ros_environment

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


def test_calibrate_sim_with_a_refused_procedure_leaves_no_node_and_no_scratch(tmp_path):
    # The simulated rig starts while the procedure is checked (autocal.commands._early_rig): a procedure refused
    # then ends it again, with its scratch, before the command exits.
    procedure = yaml.safe_load((PROCEDURES / "short.yaml").read_text())
    procedure["steps"][3]["speed_ia"] = 500
    path = tmp_path / "too_fast.yaml"
    path.write_text(yaml.safe_dump(procedure, sort_keys=False))
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    env = ros_environment()
    env["TMPDIR"] = str(scratch)
    done = subprocess.run([str(executable("autocal")), "calibrate", "--sim", "--procedure", str(path), "--out",
                           str(tmp_path / "runs")], env=env, capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)
    assert_clean_error(done, "invalid procedure", str(path), "500")
    assert processes_mentioning(str(scratch)) == [], "a node of the refused run outlived the command"
    assert not [d.name for d in scratch.iterdir() if d.name.startswith("autocal-") and "-dds-" not in d.name]
    assert not (tmp_path / "runs").exists()


def test_validate_uses_the_table_limits_of_the_rig_file(tmp_path):
    rig = yaml.safe_load((ROOT / "src" / "autocal" / "config" / "rig.yaml").read_text())
    rig["rotary_table"]["ros__parameters"].update(max_speed_deg_s=8.0, travel_speed_deg_s=8.0)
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


# --- recordings: recover, and the one-line reasons --------------------------------------------------

def _sim_run_copy(tmp_path, cut=None):
    import shutil
    run = tmp_path / "run"
    shutil.copytree(ROOT / "bags" / "sim_short_run", run)
    if cut is not None:
        bag = run / "bag" / "bag_0.mcap"
        data = bag.read_bytes()
        bag.write_bytes(data[:int(len(data) * cut)])
    return run


def test_recover_writes_a_clean_indexed_bag_beside_a_truncated_one(tmp_path):
    from mcap.reader import make_reader
    run = _sim_run_copy(tmp_path, cut=0.4)
    done = autocal("recover", run)
    assert done.returncode == 0, done.stderr
    assert "truncated: kept" in done.stdout and "recovered:" in done.stdout
    recovered = run / "bag_recovered"
    with open(recovered / "bag_0.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics.message_count > 1000   # indexed again
    info = yaml.safe_load((recovered / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == summary.statistics.message_count
    assert f"recovered: {info['message_count']} messages" in done.stdout
    # Exactly the messages the salvage keeps, and the damaged bag left as it was.
    from autocal_core.recording import Reader
    from mcap.records import Message
    damaged = Reader(run / "bag")
    salvaged = sorted((m.log_time, m.sequence, bytes(m.data)) for m in damaged.records() if isinstance(m, Message))
    with open(recovered / "bag_0.mcap", "rb") as stream:
        written = sorted((m.log_time, m.sequence, bytes(m.data)) for _, _, m in make_reader(stream).iter_messages())
    assert written == salvaged
    assert (run / "bag" / "bag_0.mcap").stat().st_size == int((ROOT / "bags" / "sim_short_run" / "bag" /
                                                                "bag_0.mcap").stat().st_size * 0.4)
    # Recalibrating the recovered bag still knows what its source lost.
    again = autocal("recalibrate", recovered, "--out", tmp_path / "o")
    assert_clean_error(again, "what remains does not cover the procedure", "recovered from", "truncated: kept")


def test_recalibrate_of_a_truncated_run_names_what_is_missing(tmp_path):
    run = _sim_run_copy(tmp_path, cut=0.5)
    done = autocal("recalibrate", run, "--out", tmp_path / "o")
    assert_clean_error(done, "what remains does not cover the procedure", "truncated: kept")
    assert len(done.stderr.strip().splitlines()) == 1


def test_recalibrate_goes_on_when_the_damage_spares_the_windows(tmp_path):
    from mcap.reader import make_reader
    run = _sim_run_copy(tmp_path)
    bag = run / "bag" / "bag_0.mcap"
    data = bytearray(bag.read_bytes())
    with open(bag, "rb") as stream:
        summary = make_reader(stream).get_summary()
    at = min(summary.chunk_indexes[-2].message_index_offsets.values())
    data[at] ^= 0xFF
    bag.write_bytes(bytes(data))
    done = autocal("recalibrate", run, "--out", tmp_path / "o")
    assert done.returncode == 0, done.stderr
    assert "damaged: kept" in done.stderr and "covers the procedure" in done.stderr
    assert (tmp_path / "o" / "calibration.yaml").is_file()


def test_files_without_a_recording_get_one_line_and_exit_2(tmp_path):
    empty = tmp_path / "empty" / "bag"
    empty.mkdir(parents=True)
    (empty / "bag_0.mcap").write_bytes(b"")
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n" * 50)
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(np.random.default_rng(1).integers(0, 256, 100_000, dtype=np.uint8).tobytes())
    nothing = tmp_path / "nothing"
    nothing.mkdir()
    for command in ("recover", "recalibrate"):
        for path, reason in ((empty.parent, "empty file (0 bytes)"), (text, "not an MCAP file"),
                             (garbage, "not an MCAP file"), (nothing, "no recording")):
            done = autocal(command, path)
            assert_clean_error(done, str(path.name), reason)
            assert len(done.stderr.strip().splitlines()) == 1, (command, done.stderr)
