"""Offline recalibration from a recorded run: the sequencer's recorder, its window specs, the same numbers."""

import dataclasses
import pathlib

import numpy as np
import pytest
import yaml

from calib_sequencer import replay
from autocal_core import calibration
from calib_sequencer import synthetic_run
from calib_solver import observations, outputs, recalibrate
from calib_solver.recalibrate import RecalibrationError

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "src" / "autocal_core" / "layouts" / "scc4.yaml"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A recorded run and its online solve, as the sequencer leaves them in the run directory."""
    run_dir = tmp_path_factory.mktemp("runs") / "20261214T050000Z-SN7"
    plan = synthetic_run.six_position_plan(static_s=4.0, rotate_s=36.0, gap_s=1.0)
    sensors, specs = synthetic_run.write_run(run_dir, LAYOUT, plan, seed=3, serializer="rclpy")
    online_obs = replay.observations_from_bag(run_dir)      # the sequencer's own averaging
    observations.write(run_dir / "observations.csv", online_obs)
    online = outputs.solve_file(run_dir / "observations.csv", unit="SN7", run=run_dir.name)
    return run_dir, sensors, online_obs, online


def _fields(obs):
    return {f.name: getattr(obs, f.name) for f in dataclasses.fields(obs)}


def test_recalibration_with_the_runs_options_reproduces_the_online_result_exactly(run, tmp_path):
    run_dir, sensors, online_obs, online = run
    result = recalibrate.recalibrate(run_dir, tmp_path / "recal")
    assert list(result.calibration.triads) == list(online.calibration.triads)
    for name, triad in online.calibration.triads.items():
        again = result.calibration.triads[name]
        assert np.array_equal(again.matrix, triad.matrix), name
        assert np.array_equal(again.fit["bias_sigma"], triad.fit["bias_sigma"]), name
        assert again.flags == triad.flags
    # The observations themselves are bit-identical to the sequencer's online ones.
    assert len(result.observations) == len(online_obs)
    for mine, theirs in zip(result.observations, online_obs):
        for key, value in _fields(theirs).items():
            other = _fields(mine)[key]
            assert (value is None and other is None) or np.array_equal(np.asarray(value), np.asarray(other)), key
    # The new calibration names the bag it came from and the calibration it re-derives.
    written = calibration.load(result.calibration_file)
    assert written.source["bag"].endswith("bag/bag_0.mcap") and len(written.source["bag_sha256"]) == 64
    assert written.source["recalibrated_from"].endswith("calibration.yaml")
    assert written.unit == "SN7" and written.procedure["name"] == "synthetic"
    assert result.constants_header.is_file() and result.report_file.is_file()
    assert observations.read(result.observation_file)[0].samples == online_obs[0].samples


def test_the_calibration_recovers_the_simulated_sensor(run):
    run_dir, sensors, _, online = run
    for name, triad in online.calibration.triads.items():
        truth = sensors[name].correction()
        sigma = np.array(triad.fit["matrix_sigma"])
        assert np.all(np.abs(triad.matrix - truth) < 5 * sigma + 1e-12), name


def test_trimmed_windows_average_fewer_frames_and_change_the_result(run, tmp_path):
    run_dir, _, online_obs, online = run
    result = recalibrate.recalibrate(run_dir, tmp_path / "trim", {"trim": 0.5})
    assert [o.samples for o in result.observations] == [o.samples - 50 for o in online_obs]
    assert not np.array_equal(result.calibration.triads["acc1"].matrix, online.calibration.triads["acc1"].matrix)
    assert calibration.load(result.calibration_file).source["trim_start_s"] == 0.5


def test_model_options_override_the_runs_own(run, tmp_path):
    run_dir, _, _, online = run
    result = recalibrate.recalibrate(run_dir, tmp_path / "corr", {"method": "correction"})
    assert result.calibration.options["method"] == "correction"
    a, b = result.calibration.triads["acc1"].matrix, online.calibration.triads["acc1"].matrix
    sigma = np.array(online.calibration.triads["acc1"].fit["matrix_sigma"])
    assert not np.array_equal(a, b) and np.all(np.abs(a - b) < sigma)   # the same within the noise


def test_bad_requests_are_refused_with_the_file_named(run, tmp_path):
    run_dir, _, _, _ = run
    with pytest.raises(RecalibrationError, match="no recording"):
        recalibrate.recalibrate(tmp_path / "empty", tmp_path / "o")
    with pytest.raises(RecalibrationError, match="leaves no frame of the window"):
        recalibrate.recalibrate(run_dir, tmp_path / "o", {"trim": 100.0})
    with pytest.raises(RecalibrationError, match="options.trim: -1"):
        recalibrate.recalibrate(run_dir, tmp_path / "o", {"trim": -1})
    with pytest.raises(RecalibrationError, match="options.method: 'magic'"):
        recalibrate.recalibrate(run_dir, tmp_path / "o", {"method": "magic"})
    broken = tmp_path / "broken.mcap"
    broken.write_bytes((run_dir / "bag" / "bag_0.mcap").read_bytes()[:100])
    with pytest.raises(RecalibrationError, match="broken.mcap"):
        recalibrate.recalibrate(broken, tmp_path / "o")


def test_a_bag_without_windows_is_refused(tmp_path):
    run_dir = tmp_path / "run"
    synthetic_run.write_run(run_dir, LAYOUT, [], seed=1)
    with pytest.raises(RecalibrationError, match="no .*raw_frame messages|no END step event"):
        recalibrate.recalibrate(run_dir, tmp_path / "o")


def test_fast_frame_reading_equals_the_mcap_ros2_decoder_on_every_frame(run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    run_dir = run[0]
    recording = recalibrate.read_recording(run_dir)
    with open(run_dir / "bag" / "bag_0.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = [(m.sample_counter, list(m.values), list(m.field_names)) for _, _, _, m in
                   reader.iter_decoded_messages(topics=["/imu/raw_frame"], log_time_order=False)]
    assert len(decoded) == len(recording.counters) > 20000
    assert recording.counters.tolist() == [c for c, _, _ in decoded]
    assert np.array_equal(recording.values, np.array([v for _, v, _ in decoded]))
    assert recording.field_names == decoded[0][2]


# --- damaged recordings ---------------------------------------------------------------------------

def _damaged_copy(run_dir, tmp_path, damage):
    """A copy of the run directory whose bag went through damage(bytes, summary) -> bytes."""
    from mcap.reader import make_reader
    copy = tmp_path / run_dir.name
    import shutil
    shutil.copytree(run_dir, copy)
    bag = copy / "bag" / "bag_0.mcap"
    data = bag.read_bytes()
    with open(bag, "rb") as stream:
        summary = make_reader(stream).get_summary()
    bag.write_bytes(damage(bytearray(data), summary))
    return copy


def test_a_damaged_recording_that_still_covers_the_procedure_recalibrates_exactly(run, tmp_path):
    run_dir, _, _, online = run

    def break_a_message_index(data, summary):
        chunk = summary.chunk_indexes[len(summary.chunk_indexes) // 2]
        at = min(chunk.message_index_offsets.values())
        data[at] ^= 0xFF            # its opcode: the reader must skip it and find the next chunk
        return bytes(data)
    damaged = _damaged_copy(run_dir, tmp_path, break_a_message_index)
    result = recalibrate.recalibrate(damaged, tmp_path / "recal")
    assert result.salvage.damaged and result.salvage.messages_lost == 0
    for name, triad in online.calibration.triads.items():
        assert np.array_equal(result.calibration.triads[name].matrix, triad.matrix), name


def test_a_recording_cut_mid_procedure_is_refused_naming_what_is_lost(run, tmp_path):
    run_dir = run[0]
    damaged = _damaged_copy(run_dir, tmp_path, lambda data, summary: bytes(data[:len(data) // 2]))
    with pytest.raises(RecalibrationError) as error:
        recalibrate.recalibrate(damaged, tmp_path / "o")
    message = str(error.value)
    assert "what remains does not cover the procedure: lost the windows of steps" in message
    assert "ROTATE" in message and "truncated: kept" in message and "\n" not in message


def test_a_lost_chunk_inside_a_window_is_refused_naming_the_step(run, tmp_path):
    run_dir = run[0]
    specs = recalibrate.read_recording(run_dir).windows
    frame_times = recalibrate.read_recording(run_dir).frame_times
    counters = recalibrate.read_recording(run_dir).counters
    spec = max(specs, key=lambda s: s["frames"])
    inside = frame_times[(counters >= spec["first_counter"]) & (counters <= spec["last_counter"])]

    def break_a_window_chunk(data, summary):
        chunk = next(c for c in summary.chunk_indexes
                     if inside.min() < c.message_start_time and c.message_end_time < inside.max())
        at = chunk.chunk_start_offset + chunk.chunk_length // 2
        data[at] ^= 0x01
        return bytes(data)
    damaged = _damaged_copy(run_dir, tmp_path, break_a_window_chunk)
    with pytest.raises(RecalibrationError, match=rf"lost frames of the windows of steps {spec['step']} \(\d+ of "
                                                 rf"{spec['frames']} frames\)"):
        recalibrate.recalibrate(damaged, tmp_path / "o")


def test_a_static_window_of_a_gyro_at_rest_run_gives_the_same_observations_offline_as_online():
    """A STATIC spec that lists the gyro triads too (gyro_at_rest): recalibrate and the sequencer's window.evaluate
    give each triad its own kind and the same numbers (the run's online observations)."""
    from autocal_core import recording as recording_file
    from autocal_core.layout import load_layout
    from calib_sequencer import window as window_module

    layout = load_layout(LAYOUT)
    rng = np.random.default_rng(5)
    counters = np.arange(100, 160)
    values = rng.normal(size=(counters.size, len(layout.fields)))
    triads = {t.name: {"fields": list(t.fields), "reference": [0.0, 0.0, 1.0] if t.kind == "accel" else
                       [0.0028, 0.0, 0.0032]} for t in layout.triads.values()}
    triads["gyro_lo"]["offset_removed"] = [0.1, -0.2, 0.3]
    spec = {"step": 2, "kind": "accel", "first_counter": 105, "last_counter": 154, "frames": 50, "rate_hz": 50.0,
            "triads": triads, "pose": [0.0, 0.0], "speed": [0.0, 0.0], "force": [0.0, 0.0, 1.0]}
    event = recording_file.StepEvent(0, recording_file.END, 2, 3, "STATIC", "ok", spec)
    rec = recording_file.RunRecording(pathlib.Path("mem.mcap"), {}, {}, layout, {}, counters, values,
                                      [f.name for f in layout.fields], counters * 20_000_000, [event],
                                      recording_file.Salvage(pathlib.Path("mem.mcap")))
    offline = recalibrate.window_observations(rec)
    online = window_module.evaluate(spec, list(zip(counters.tolist(), values)), layout)
    assert [(o.triad, o.kind) for o in offline] == [(o.triad, o.kind) for o in online]
    assert {o.kind for o in offline if o.triad.startswith("gyro")} == {"gyro"}
    assert {o.kind for o in offline if o.triad.startswith("acc")} == {"accel"}
    for a, b in zip(offline, online):
        np.testing.assert_array_equal(a.raw, b.raw)
        np.testing.assert_array_equal(a.sem, b.sem)
        assert (a.force is None) == (b.force is None) == (a.kind == "accel")
