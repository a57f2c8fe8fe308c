"""`autocal calibrate --sim` end to end: the whole graph on the simulated rig, the run directory it leaves."""

import os
import pathlib
import signal

import numpy as np
import pytest
import yaml
from mcap_ros2.reader import read_ros2_messages

from autocal_core import calibration as calibration_file
from rostest_support import (ROOT, Command, processes_mentioning, run_directory,
                             scratch_directory, wait_for)

SHORT = ROOT / "src" / "calib_sequencer" / "procedures" / "short.yaml"
SCC4_TRIADS = {"gyro_lo", "gyro_hi", "acc1", "acc2", "acc3", "acc4"}


@pytest.fixture
def command(tmp_path):
    started = []

    def start(*args, **options):
        started.append(Command(*args, cwd=tmp_path, **options))
        return started[-1]
    yield start
    for cmd in started:
        cmd.kill()


def _every_stream_is_recorded_from_before_the_first_step(bag):
    """Each IMU stream, temperature and raw-frame topic has a message in the bag before step 1 starts: the
    recording covers the whole run, not the run less the time its subscriptions took to match."""
    from mcap.reader import make_reader
    first = {}
    with open(bag, "rb") as stream:
        reader = make_reader(stream)
        for _, channel, message in reader.iter_messages():
            first.setdefault(channel.topic, message.log_time)
    with open(bag, "rb") as stream:
        starts = [m.log_time_ns for m in read_ros2_messages(stream, topics=["/calibration/step_events"])
                  if m.ros_msg.event == 0]
    streams = {t: ns for t, ns in first.items() if t.startswith("/imu/")}
    assert "/imu/raw_frame" in streams and any("/data_raw" in t for t in streams), sorted(first)
    late = {t: (ns - min(starts)) / 1e9 for t, ns in streams.items() if ns > min(starts)}
    assert not late, f"streams first recorded after step 1 began (s later): {late}"


def test_calibrate_sim_short_procedure_leaves_a_complete_run_directory(command, tmp_path):
    cmd = command("calibrate", "--sim", "--procedure", SHORT, "--out", tmp_path / "runs", "--seed", 11)
    assert cmd.wait(600) == 0, cmd.text
    text = cmd.text
    # Progress as plain lines (not a terminal), the residual table and the truth comparison.
    assert "step 1/" in text and "step 9/9" in text, text
    run = run_directory(text)
    assert run.parent == tmp_path / "runs"
    for name in ("observations.csv", "calibration.yaml", "calConsts.h", "calConsts.c", "report.html",
                 "sim_truth.yaml", "bag/metadata.yaml"):
        assert (run / name).is_file(), name
    assert list((run / "bag").glob("*.mcap"))
    _every_stream_is_recorded_from_before_the_first_step(next((run / "bag").glob("*.mcap")))
    cal = calibration_file.load(run / "calibration.yaml")
    assert set(cal.triads) == SCC4_TRIADS
    truth = yaml.safe_load((run / "sim_truth.yaml").read_text())
    for name, triad in cal.triads.items():
        assert name in text
        # Short procedure, 1 s windows: the matrix is close to the truth, not within datasheet precision.
        np.testing.assert_allclose(triad.matrix[:, :3], np.array(truth["triads"][name]["matrix"])[:, :3],
                                   atol=0.02, err_msg=name)
    assert "calibration: " in text
    # The solve's staging directory (the solve starts at the last observation) is gone once the run succeeded.
    assert not (run / ".solve").exists()
    # Predicted beside achieved 1-sigma (docs/planning.md), every parameter of every triad, also in the run directory.
    assert "predicted and achieved 1-sigma:" in text
    rows = [l.split() for l in (run / "prediction.txt").read_text().splitlines()[1:]]
    assert {r[0] for r in rows} == SCC4_TRIADS and len(rows) == 12 * len(SCC4_TRIADS)
    ratios = [float(r[-1]) for r in rows]
    assert 0.5 < float(np.median(ratios)) < 2.0, ratios
    assert processes_mentioning(scratch_directory(text)) == [], "nodes of the graph outlived the command"
    # The scratch directory is gone; the node logs went with the run.
    assert not pathlib.Path(scratch_directory(text)).exists()
    assert (run / "logs" / "imu_bridge.log").is_file()


def test_ctrl_c_stops_the_table_and_keeps_the_recording(command, tmp_path):
    # Started as a script's background job is, with SIGINT ignored: the command still takes it (a soak run
    # from such a job lost both Ctrl-C tests: the run went on to its end).
    cmd = command("calibrate", "--sim", "--procedure", SHORT, "--out", tmp_path / "runs", sigint_ignored=True)
    wait_for(lambda: any(line.startswith("step 4/") for line in cmd.lines), 300,
             message="the run to reach step 4", interval=0.1)
    scratch = scratch_directory(cmd.text)
    os.kill(cmd.process.pid, signal.SIGINT)
    assert cmd.wait(60) == 130, cmd.text
    assert "stopping the table" in cmd.text
    assert processes_mentioning(scratch) == [], "nodes of the graph outlived the command"
    runs = list((tmp_path / "runs").iterdir())
    assert len(runs) == 1, runs
    bag = next((runs[0] / "bag").glob("*.mcap"))
    states = [m.ros_msg for m in read_ros2_messages(str(bag), topics=["/table/state"])]
    events = [m.ros_msg for m in read_ros2_messages(str(bag), topics=["/calibration/step_events"])]
    assert states and events
    # The recording reaches the interruption and the table stood still at its end.
    assert max(e.index for e in events) >= 4
    last = states[-1]
    assert abs(last.inner_velocity) < 1e-3 and abs(last.outer_velocity) < 1e-3, last


def test_a_run_aborted_after_its_solve_began_keeps_its_recording_but_no_calibration(command, tmp_path):
    # The solve starts with the last observation; the steps after it (here a long WAIT) may still fail.
    procedure = yaml.safe_load(SHORT.read_text())
    procedure["steps"].append({"command": "WAIT", "time": 120, "note": "after the last observation"})
    procedure["time_limit"] = 300
    path = tmp_path / "short_then_wait.yaml"
    path.write_text(yaml.safe_dump(procedure, sort_keys=False))
    cmd = command("calibrate", "--sim", "--procedure", path, "--out", tmp_path / "runs")
    wait_for(lambda: any("node logs in " in line for line in cmd.lines), 300, message="the first line", interval=0.1)
    solver_log = pathlib.Path(scratch_directory(cmd.text)) / "logs" / "calib_solver.log"
    wait_for(lambda: solver_log.exists() and "solved " in solver_log.read_text(errors="replace"), 300,
             message="the early solve", interval=0.2)
    assert any(line.startswith(f"step {len(procedure['steps'])}/") for line in cmd.lines), cmd.text
    # The command began the certificate on the staged calibration (the run has not succeeded yet).
    run = next((tmp_path / "runs").iterdir())
    wait_for(lambda: (run / ".certificate" / "certificate.pdf").exists(), 60,
             message="the certificate begun during the closing steps", interval=0.1)
    os.kill(cmd.process.pid, signal.SIGINT)
    assert cmd.wait(60) == 130, cmd.text
    assert (run / "observations.csv").is_file() and list((run / "bag").glob("*.mcap"))
    for name in ("calibration.yaml", "calConsts.h", "calConsts.c", "report.html", ".solve",
                 ".certificate", "certificate.html", "certificate.pdf"):
        assert not (run / name).exists(), name


def test_the_certificate_is_printed_during_the_closing_steps_and_kept_when_the_run_succeeds(command, tmp_path):
    # The certificate (Chromium, a second or more) no longer waits for the run's end: it begins on the solve's
    # staged calibration while the steps after the last observation (here a WAIT) run.
    procedure = yaml.safe_load(SHORT.read_text())
    procedure["steps"].append({"command": "WAIT", "time": 20, "note": "after the last observation"})
    path = tmp_path / "short_then_wait.yaml"
    path.write_text(yaml.safe_dump(procedure, sort_keys=False))
    cmd = command("calibrate", "--sim", "--procedure", path, "--out", tmp_path / "runs", "--seed", 5)
    wait_for(lambda: (tmp_path / "runs").is_dir() and any((tmp_path / "runs").iterdir()), 300,
             message="the run directory", interval=0.1)
    run = next((tmp_path / "runs").iterdir())
    wait_for(lambda: (run / ".certificate" / "certificate.pdf").exists() or cmd.process.poll() is not None, 300,
             message="the certificate begun during the closing steps", interval=0.1)
    assert cmd.process.poll() is None and (run / "run.yaml").is_file(), cmd.text
    assert not (run / "certificate.pdf").exists() and not (run / "calibration.yaml").exists()
    assert cmd.wait(300) == 0, cmd.text
    assert f"certificate: {run / 'certificate.pdf'}" in cmd.text, cmd.text
    assert (run / "certificate.pdf").read_bytes().startswith(b"%PDF")
    certificate = (run / "certificate.html").read_text()
    assert "Calibration certificate" in certificate and run.name in certificate
    assert not (run / ".certificate").exists() and not (run / ".solve").exists()
    assert yaml.safe_load((run / "run.yaml").read_text())["unit"] == "sim"


def test_a_wrong_store_ends_the_run_before_its_goal_with_one_line(command, tmp_path):
    # The store opens beside the graph's start (not before it): a wrong --store still ends the command before
    # the table moves, with exit 2, one line naming the store, no run directory and no node left.
    cmd = command("calibrate", "--sim", "--procedure", SHORT, "--out", tmp_path / "runs", "--store", "mysql://db/x")
    assert cmd.wait(120) == 2, cmd.text
    lines = [line for line in cmd.text.splitlines() if line.strip()]
    # The run's first line (the plan, where the node logs go), then the error; stdout and stderr together.
    assert len(lines) == 2 and "store mysql://db/x: unknown kind of URL" in lines[1], cmd.text
    assert "step 1/" not in cmd.text and "Traceback" not in cmd.text
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
    scratch = scratch_directory(cmd.text)
    assert processes_mentioning(scratch) == [], "nodes of the graph outlived the command"
    assert not pathlib.Path(scratch).exists()
