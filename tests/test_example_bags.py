"""The shipped example recordings (bags/): noise and table-free calibration on bags/sim_tumble against its
truth, and a clear refusal where a recording cannot give a noise figure."""

import subprocess

import numpy as np
import pytest
import scipy.signal
import yaml

from imu_noise.rest import CHUNK, RestTracker
from rostest_support import ROOT

TUMBLE = ROOT / "bags" / "sim_tumble"
SHORT = ROOT / "bags" / "sim_short_run"


def _raw_bias(matrix):
    m = np.asarray(matrix, dtype=float)
    return -np.linalg.solve(m[:, :3], m[:, 3])


def test_autocal_noise_on_the_tumble_example_reads_its_rest(tmp_path):
    proc = subprocess.run(["autocal", "noise", str(TUMBLE), "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "the recording moves: its longest rest" in proc.stdout
    noise = yaml.safe_load((tmp_path / "noise.yaml").read_text())
    truth = yaml.safe_load((TUMBLE / "sim_truth.yaml").read_text())
    stream = noise["streams"]["/imu/raw_frame"]
    start, end = stream["rest_s"]
    # The rest before the first orientation, and nothing of the tumble after it.
    assert start < 5.0 and 100.0 < end <= truth["tumble"]["static_spans_s"][0][1]
    checked = 0
    for axes in stream["groups"].values():
        for e in axes.values():
            true = truth["noise"][e["field"]]["white_noise"]      # deg/s/sqrt(Hz) or g/sqrt(Hz)
            factor = 180 / np.pi if e["kind"] == "gyro" else 1 / 9.80665
            got, sigma = e["white_noise"]["si"]["value"] * factor, e["white_noise"]["si"]["sigma"] * factor
            assert abs(got - true) <= max(3 * sigma, 0.15 * true), (e["field"], got, true, sigma)
            checked += 1
    assert checked == 18


def test_table_free_recalibration_of_the_tumble_example(tmp_path):
    proc = subprocess.run(["autocal", "recalibrate", "--table-free", str(TUMBLE), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "12 static intervals" in proc.stdout
    truth = yaml.safe_load((TUMBLE / "sim_truth.yaml").read_text())["triads"]
    assert (tmp_path / "calibration.yaml").is_file()
    accels = [name for name, t in truth.items() if t["kind"] == "accel"]
    lines = [line for line in proc.stdout.splitlines() if "(accel): bias" in line]
    assert len(lines) == len(accels)
    for line in lines:
        name = line.split()[0]
        numbers = line.split("bias [")[1].split("]")[0].split(",")
        bias = np.array([float(x.split("+/-")[0]) for x in numbers])
        sigma = np.array([float(x.split("+/-")[1]) for x in numbers])
        true = _raw_bias(truth[name]["matrix"])
        # 12 axes of one fixed recording: a fit with honest sigmas has all of them within 3.5 sigma with
        # 99.4 % (this one's largest is 2.9; over 8 seeds of 12 poses the rms z-score was 0.94).
        assert np.all(np.abs(bias - true) <= 3.5 * sigma), (name, bias, true, sigma)


def test_noise_on_the_short_example_says_it_has_no_rest():
    proc = subprocess.run(["autocal", "noise", str(SHORT), "--out", "/nonexistent/never-written"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "sim_short_run" in proc.stderr and "longest rest" in proc.stderr, proc.stderr


def _filtered(n, rng, channels=3):
    """White noise through a 2nd-order low-pass, as the firmware's filter leaves it (correlated samples)."""
    b, a = scipy.signal.butter(2, 0.1)
    return scipy.signal.lfilter(b, a, rng.standard_normal((n, channels)), axis=0)


def test_the_rest_tracker_keeps_a_still_recording_whole_even_correlated():
    rng = np.random.default_rng(1)
    tracker = RestTracker(3)
    data = _filtered(200 * CHUNK, rng) + np.cumsum(rng.standard_normal((200 * CHUNK, 3)) * 1e-3, axis=0)
    for block in np.array_split(data, 37):
        tracker.add(block)
    assert tracker.rest_span() is None


def test_the_rest_tracker_finds_the_longest_rest_around_moves():
    rng = np.random.default_rng(2)
    n = 300 * CHUNK
    data = _filtered(n, rng)
    data[100 * CHUNK + 10:110 * CHUNK] += np.linspace(0, 50, 10 * CHUNK - 10)[:, None]   # a move ...
    data[110 * CHUNK:] += 50.0                                                            # ... to a new pose
    data[250 * CHUNK:251 * CHUNK, 1] += 20 * np.sin(np.linspace(0, 6, CHUNK))             # a knock
    tracker = RestTracker(3)
    for block in np.array_split(data, 11):
        tracker.add(block)
    first, end = tracker.rest_span()
    assert 110 * CHUNK <= first <= 112 * CHUNK and 248 * CHUNK <= end <= 250 * CHUNK


def test_a_recording_that_never_rests_is_refused():
    rng = np.random.default_rng(3)
    tracker = RestTracker(1)
    # A new pose every three chunks: no still run long enough anywhere.
    poses = np.repeat(rng.uniform(-50, 50, 40), 3 * CHUNK)[:, None]
    tracker.add(poses + _filtered(len(poses), rng, 1))
    with pytest.raises(ValueError, match="longest rest"):
        tracker.rest_span()
