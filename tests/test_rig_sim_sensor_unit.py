"""The simulated sensor unit: physics against autocal_core.kinematics, the error model and its exact corrections, the firmware chain, and the stream over its pty."""

import binascii
import copy
import pathlib
import struct
import threading
import time

import numpy as np
import pytest
import serial
import yaml
from hypothesis import given, settings, strategies as st
from scipy import signal
from scipy.signal import butter

from autocal_core import kinematics
from autocal_core.layout import load_layout
from rostest_support import wait_for
from rig_sim.error_model import ErrorModelError, build_error_model, load_error_model
from rig_sim import iir
from rig_sim.firmware import FirmwareChain, butterworth2
from rig_sim.physics import TablePhysics
from rig_sim.rig import RigOptions, SimulatedRig
from rig_sim.sensor_unit import LinkFaults, SensorUnit, SensorUnitEmulator, StaticTable, frame_events

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAYOUTS = ROOT / "src" / "autocal_core" / "layouts"
MODELS = ROOT / "src" / "rig_sim" / "config"
SYNC = b"\xff" * 8


def model_data(name="scc4"):
    return yaml.safe_load((MODELS / f"error_model_{name}.yaml").read_text())


def quiet(data):
    """The error model without the parts that averaging cannot remove in a short test: drift."""
    data = copy.deepcopy(data)
    for sensor in data["sensors"].values():
        sensor.pop("bias_instability", None)
    return data


def parse_frames(stream, layout):
    """Every complete frame in a byte stream: {counter: values}; a simple decoder independent of imu_bridge."""
    header = SYNC + layout.frame_id
    body = 4 + 4 * len(layout.fields)
    frames, pos = {}, stream.find(header)
    while pos >= 0:
        nxt = stream.find(header, pos + 1)
        start = pos + len(header)
        # Whole when the next frame starts no earlier than this one ends (a frame cut to less
        # than its header leaves a few bytes before the next one).
        if (nxt < 0 and len(stream) - start >= body) or nxt - start >= body:
            values = struct.unpack(f"<{body // 4}f", stream[start:start + body])
            frames[int(values[0])] = np.array(values[1:])
        pos = nxt
    return frames


class Reader:
    """Reads a serial port in a thread (so the pty never fills up) until closed."""

    def __init__(self, path, timeout=0.05):
        self.port = serial.Serial(str(path), 921600, timeout=timeout)
        self.data = bytearray()
        self._run = True
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        while self._run:
            try:
                chunk = self.port.read(65536)
            except (serial.SerialException, OSError, TypeError):
                return
            self.data += chunk

    def close(self):
        self._run = False
        self._thread.join(2)
        self.port.close()
        return bytes(self.data)


# -- physics --------------------------------------------------------------------------------------
angles = st.floats(-400, 400)
rates = st.floats(-50, 50)


@settings(max_examples=100, deadline=None)
@given(angles, angles, rates, rates, st.floats(-90, 90), st.floats(-180, 180), st.sampled_from([0, 1, 2]))
def test_vectorised_physics_equals_autocal_core_kinematics(ia, oa, w_ia, w_oa, lat, heading, mount_case):
    mount = [np.eye(3), kinematics.rot_z(90), kinematics.rot_x(180) @ kinematics.rot_z(-90)][mount_case]
    physics = TablePhysics(lat, heading, mount)
    one = np.array([1.0])
    force, rate, _, _ = physics.inputs(ia * one, oa * one, w_ia * one, w_oa * one, 0 * one, 0 * one)
    np.testing.assert_allclose(force[0], kinematics.specific_force(ia, oa, mount), atol=1e-12)
    np.testing.assert_allclose(rate[0], kinematics.angular_rate(ia, oa, w_ia, w_oa, mount, lat, heading),
                               atol=1e-10)


def test_angular_acceleration_is_the_derivative_of_the_rate():
    physics = TablePhysics(None)
    t = np.linspace(0, 2, 20001)
    ia, w_ia, a_ia = 10 * t ** 2, 20 * t, 20 + 0 * t
    oa, w_oa, a_oa = 30 * np.sin(t), 30 * np.cos(t), -30 * np.sin(t)
    _, rate, accel, _ = physics.inputs(ia, oa, w_ia, w_oa, a_ia, a_oa)
    np.testing.assert_allclose(accel[1:-1], np.gradient(rate, t, axis=0)[1:-1], atol=1e-3)


def test_lever_arm_gives_the_centripetal_acceleration():
    w = np.array([[0.0, 0.0, 90.0]])  # 90 deg/s about z, 0.1 m along x: w^2 r towards the axis
    extra = TablePhysics.lever_arm_force(w, np.zeros((1, 3)), [0.1, 0.0, 0.0])
    np.testing.assert_allclose(extra[0], [-(np.pi / 2) ** 2 * 0.1 / 9.80665, 0, 0], rtol=1e-12)


# -- firmware chain -----------------------------------------------------------------------------
def test_butterworth_of_the_spec_equals_scipy_and_the_chain_averages():
    b, a = butterworth2(5.0, 500.0)
    b_ref, a_ref = butter(2, 5.0 / 250.0)
    np.testing.assert_allclose(b, b_ref, rtol=1e-12)
    np.testing.assert_allclose(a, a_ref, rtol=1e-12)
    chain = FirmwareChain(5.0, 500.0, 10)
    constant = np.full((100, 2), [1.5, -2.0])
    np.testing.assert_allclose(chain.process(constant), np.full((10, 2), [1.5, -2.0]), rtol=1e-12)
    chain = FirmwareChain(200.0, 500.0, 10)
    ramp = chain.process(np.arange(40.0)[:, None])
    assert ramp.shape == (4, 1) and np.all(np.diff(ramp[:, 0]) > 9)


@pytest.mark.parametrize("b, a", [butterworth2(5.0, 500.0), ([1.0], [1.0, -0.93]), ([0.2, 0.3], [1.0, -0.5, 0.06])])
def test_the_simulators_filter_is_scipys_in_short_and_long_blocks(b, a):
    # The stream filters one frame's samples at a time by its own loop, a long block goes to scipy: in any
    # cut, the output and the state carried on are scipy's over the whole signal.
    rng = np.random.default_rng(3)
    x = rng.standard_normal((2000, 3))
    zi = signal.lfilter_zi(b, a)[:, None] * x[0][None, :]
    np.testing.assert_allclose(iir.lfilter_zi(b, a), signal.lfilter_zi(b, a), rtol=1e-12, atol=1e-15)
    whole, _ = signal.lfilter(b, a, x, axis=0, zi=zi)
    pieces, state = [], zi
    for first, last in ((0, 10), (10, 11), (11, 11 + iir.SHORT), (11 + iir.SHORT, 1500), (1500, 2000)):
        y, state = iir.lfilter(b, a, x[first:last], zi=state)
        pieces.append(y)
    np.testing.assert_allclose(np.vstack(pieces), whole, rtol=1e-10, atol=1e-12)


def test_the_running_simulator_does_not_import_scipy_signal():
    # Its import (0.6-0.8 s of CPU) would again delay the simulator's ports at every calibration's start.
    import subprocess
    import sys
    code = ("import sys, numpy as np; import rig_sim.node; from rig_sim.firmware import FirmwareChain; "
            "FirmwareChain(5.0, 500.0, 10).process(np.ones((10, 4))); print('scipy.signal' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


# -- error model --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scc4():
    return load_layout(LAYOUTS / "scc4.yaml")


@pytest.mark.parametrize("edit, entry, words", [
    (lambda d: d.update(format="x"), "format", "autocal-error-model/1"),
    (lambda d: d["sensors"]["acc2"].update(mounting=["+y", "+x", "+z"]), "sensors.acc2.mounting", "det must be +1"),
    (lambda d: d["sensors"]["acc2"].update(mounting=["+y", "+q", "+z"]), "sensors.acc2.mounting", "one of"),
    (lambda d: d["sensors"]["acc1"]["channels"].update(x="acc9.x"), "sensors.acc1.channels.x", "not a field"),
    (lambda d: d["sensors"]["acc1"]["channels"].update(x="gyro1.rate"), "sensors.acc1.channels.x", "is gyro"),
    (lambda d: d["sensors"].pop("gyro4"), "sensors", "gyro4.rate of triad gyro_lo"),
    (lambda d: d["sensors"]["gyro1"].update(colour=1), "sensors.gyro1", "unknown key(s) colour"),
    (lambda d: d["sensors"]["gyro1"].update(model="X"), "sensors.gyro1.model", "'X' has no gyro"),
    (lambda d: d["firmware"].update(filter_cutoff_hz=300), "firmware.filter_cutoff_hz", "below half"),
    (lambda d: d["models"]["SCC1300-D02"]["accel"].update(range=-1), "models.SCC1300-D02.accel.range",
     "out of range"),
])
def test_bad_error_models_name_file_entry_and_reason(scc4, edit, entry, words):
    data = model_data()
    edit(data)
    with pytest.raises(ErrorModelError) as info:
        build_error_model(data, scc4, path="model.yaml")
    assert info.value.path == "model.yaml" and info.value.entry == entry
    assert words in str(info.value)


def test_shipped_models_load_for_both_layouts_and_draws_are_seeded():
    for name, model_name in (("scc4", "scc4"), ("six_dof", "six_dof"), ("scc4_crc", "scc4")):
        layout = load_layout(LAYOUTS / f"{name}.yaml")
        one = load_error_model(MODELS / f"error_model_{model_name}.yaml", layout, seed=5)
        two = load_error_model(MODELS / f"error_model_{model_name}.yaml", layout, seed=5)
        other = load_error_model(MODELS / f"error_model_{model_name}.yaml", layout, seed=6)
        for triad in layout.triads:
            np.testing.assert_array_equal(one.correction(triad), two.correction(triad))
            assert not np.allclose(one.correction(triad), other.correction(triad))


def test_correction_inverts_the_linear_model_with_mountings(scc4):
    model = build_error_model(model_data(), scc4, seed=3)
    rng = np.random.default_rng(0)
    for name, triad in scc4.triads.items():
        matrix = model.correction(name)
        for _ in range(5):
            x = rng.normal(size=3)
            raw = [model.expected_raw(i, x) for i in triad.indices]
            np.testing.assert_allclose(matrix @ np.r_[raw, 1.0], x, atol=1e-12)
    # acc2 is turned 90 degrees about z: its raw x follows the unit's y (up to the small errors).
    k = np.array([model.linear_rows(i)[0] for i in scc4.triads["acc2"].indices])
    np.testing.assert_allclose(k, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=0.1)


def test_temperature_drift_changes_bias_and_scale_as_configured(scc4):
    data = quiet(model_data())
    for sensor in data["sensors"].values():
        sensor.update(noise_rms=0.0, bias_tc=0.001, scale_tc=0.0)
    data["temperature"].update(start_c=25.0, drift_c_per_h=3600.0 * 10)  # +10 degC per second
    model = build_error_model(data, scc4, seed=1)
    unit = SensorUnit(scc4, model, StaticTable(0, 0), latitude_deg=None, start_time=0.0)
    samples = unit.samples(np.array([0.0, 1.0]))
    index = scc4.field("acc1.z").index
    assert samples[1, index] - samples[0, index] == pytest.approx(0.01, abs=2 * model.sensors["acc1"].lsb)
    assert samples[1, scc4.field("acc1.temp").index] == pytest.approx(35.0 + 1.5)


def test_saturation_and_quantisation(scc4):
    class Spinning:
        def axis_motion(self, axis, t, physical=True):
            t = np.asarray(t, dtype=float)
            return (150.0 * t, 150.0 + 0 * t, 0 * t) if axis == 1 else (0 * t, 0 * t, 0 * t)

    data = quiet(model_data())
    for sensor in data["sensors"].values():
        sensor.update(noise_rms=0.0, bias=0.0, scale=0.0, misalignment=[[0, 0, 0]] * 3)
    model = build_error_model(data, scc4, seed=1)
    unit = SensorUnit(scc4, model, Spinning(), latitude_deg=None, start_time=0.0)
    samples = unit.samples(np.linspace(0, 0.1, 11))
    assert np.all(samples[:, scc4.field("gyro4.rate").index] == 100.0)   # D02: +/-100 deg/s
    assert np.all(samples[:, scc4.field("gyro1.rate").index] == 0.0)
    d04 = samples[:, scc4.field("acc3.x").index]  # D04 x along unit y ... sees only centripetal force
    counts = d04 * 650
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)


def exact_model(scc4, **changes):
    """The scc4 model with noise, drift and quantisation taken out (changes per sensor on top)."""
    data = quiet(model_data())
    for model in data["models"].values():
        for spec in model.values():
            spec.update(noise_rms=0.0, counts_per_unit=1e9)
    for name, sensor in data["sensors"].items():
        sensor.update(changes.get(name, {}))
    return build_error_model(data, scc4, seed=8)


def test_gyro_sensitivity_to_acceleration_adds_g_times_specific_force(scc4):
    g_sens = [[0.1, 0.2, 0.3], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    plain, sensitive = exact_model(scc4), exact_model(scc4, gyro1={"g_sensitivity": g_sens})
    index = scc4.field("gyro1.rate").index
    for pose in ((0, 0), (0, 90), (90, 90)):
        table = StaticTable(*pose)
        a = SensorUnit(scc4, plain, table, start_time=0.0).samples(np.zeros(1))[0, index]
        b = SensorUnit(scc4, sensitive, table, start_time=0.0).samples(np.zeros(1))[0, index]
        assert b - a == pytest.approx(np.dot(g_sens[0], kinematics.specific_force(*pose)), abs=1e-9)
    # Not part of the correction: the truth stays the linear model's.
    np.testing.assert_array_equal(plain.correction("gyro_lo"), sensitive.correction("gyro_lo"))


@pytest.mark.parametrize("drift, check", [
    ({"bias_random_walk": 0.01}, lambda d, t: np.std(np.diff(d[::500], axis=0)) / np.sqrt(1.0)),
    ({"bias_instability": {"sigma": 0.02, "tau_s": 2.0}}, lambda d, t: np.std(d)),
])
def test_bias_drift_has_the_configured_size(scc4, drift, check):
    model = exact_model(scc4, **{name: drift for name in ("acc1", "acc2", "acc3", "acc4")})
    unit = SensorUnit(scc4, model, StaticTable(), latitude_deg=None, start_time=0.0, seed=5)
    times = np.arange(0, 400.0, 1 / 500)
    indices = [scc4.field(f"acc{i}.{a}").index for i in range(1, 5) for a in "xyz"]
    static = np.array([model.expected_raw(i, [0, 0, 1]) for i in indices])
    drift_values = unit.samples(times)[:, indices] - static
    # The drift starts at zero (the truth holds at start), not at its steady spread.
    assert np.mean(np.abs(drift_values[0])) < 0.003
    expected = 0.01 if "bias_random_walk" in drift else 0.02
    assert check(drift_values, times) == pytest.approx(expected, rel=0.15)


# -- the stream over the pty, driven by the emulated table ------------------------------------------
def ask(port, line):
    port.reset_input_buffer()
    port.write(line.encode() + b"\r")
    return port.read_until(b"\r\n").decode().strip()


@pytest.fixture
def rig(tmp_path):
    rigs = []

    def make(**options):
        sim = SimulatedRig(RigOptions(table_link=tmp_path / "table", imu_link=tmp_path / "imu",
                                      truth_file=tmp_path / "truth.yaml", **options))
        rigs.append(sim)
        sim.start()
        return sim

    yield make
    for sim in rigs:
        sim.stop()


def expected_readings(sim, true_inputs):
    """Per field: the configured model applied to the true input, for the fields of every sensor."""
    model = sim.model
    out = {}
    for sensor in model.sensors.values():
        x = true_inputs(sensor)
        for _, index in sensor.channels:
            out[index] = model.expected_raw(index, x)
    return out


def averaged(sim, reader_data, after_time, seconds):
    """Mean of the frames whose samples all lie in [after_time, after_time + seconds]."""
    frames = parse_frames(reader_data, sim.layout)
    unit = sim.unit
    chosen = [values for counter, values in frames.items()
              if unit.frame_time(counter) - (unit.decimation - 1) / unit.rate_hz >= after_time
              and unit.frame_time(counter) <= after_time + seconds]
    return np.mean(chosen, axis=0), len(chosen)


def tolerance(sensor, seconds, rate_hz):
    """6 sigma of a white-noise average over `seconds` of internal samples, plus half an LSB."""
    return 6 * sensor.noise_rms.max() / np.sqrt(seconds * rate_hz) + sensor.lsb / 2


def test_static_pose_readings_equal_the_error_model_applied_to_gravity(rig, tmp_path):
    sim = rig(seed=11)
    with serial.Serial(sim.table_path, 19200, rtscts=True, timeout=1.0) as table:
        table.write(b"0MO;1VA40;2VA40;1AC160;2AC160;1AG160;2AG160;1PA90;2PA90\r")
        wait_for(lambda: ask(table, "1MD?") == "1" and ask(table, "2MD?") == "1", 10, message="pose reached")
        assert ask(table, "0TP") == "90.0000, 90.0000, 0.000"
    standing = time.monotonic()  # MD read 1 on both axes before this instant
    settle = 0.5  # the Butterworth's step response has died out
    reader = Reader(sim.imu_path)
    try:
        wait_for(lambda: sim.unit.frame_time(sim.unit.next_counter) > standing + settle + 4.0, 30,
                 message="4 s of frames at the pose")
        wait_for(lambda: len(parse_frames(bytes(reader.data), sim.layout)) > 150, 10, message="frames read")
    finally:
        data = reader.close()
    mean, count = averaged(sim, data, standing + settle, 3.5)
    assert count >= 150
    force = kinematics.specific_force(90, 90)  # +x up
    rate = kinematics.angular_rate(90, 90, 0, 0, latitude_deg=49.2, heading_deg=0.0)
    expected = expected_readings(sim, lambda s: force if s.kind == "accel" else rate)
    for sensor in sim.model.sensors.values():
        tol = tolerance(sensor, 3.0, sim.unit.rate_hz) + (0.0005 if sensor.kind == "gyro" else 0.00005)
        for _, index in sensor.channels:
            assert mean[index] == pytest.approx(expected[index], abs=tol), sim.layout.fields[index].name
    # The temperatures read the profile plus each module's offset.
    assert mean[sim.layout.field("gyro3.temp").index] == pytest.approx(25.0 + 1.8, abs=1e-4)


def test_constant_rotation_readings_equal_the_error_model_applied_to_the_rate(rig):
    sim = rig(seed=12)
    with serial.Serial(sim.table_path, 19200, rtscts=True, timeout=1.0) as table:
        table.write(b"1MO;1VA36;1AC100;1AG100;1MV+\r")
        wait_for(lambda: ask(table, "1TV") == "36.0000", 5, message="constant rate")
        steady = time.monotonic()
        reader = Reader(sim.imu_path)
        try:
            # 5 s at 36 deg/s: half a turn of the platter.
            wait_for(lambda: sim.unit.frame_time(sim.unit.next_counter) > steady + 0.5 + 5.0, 30,
                     message="5 s of frames at the rate")
            wait_for(lambda: len(parse_frames(bytes(reader.data), sim.layout)) > 200, 10, message="frames read")
        finally:
            data = reader.close()
            table.write(b"1ST\r")
    mean, count = averaged(sim, data, steady + 0.5, 5.0)
    assert count >= 200
    w_rad = np.radians(36.0)
    # Earth rate: its vertical part is constant in sensor axes, its horizontal part turns with the platter.
    times = np.linspace(steady + 0.5, steady + 5.5, 2001)
    angle = sim.table.axis_state(1, times)[0]
    earth = np.mean([kinematics.angular_rate(a, 0, 0, 0, latitude_deg=49.2) for a in angle], axis=0)

    def true(sensor):
        if sensor.kind == "gyro":
            return np.array([0.0, 0.0, 36.0]) + earth
        r = sensor.lever_arm_m
        return np.array([0.0, 0.0, 1.0]) - w_rad ** 2 * np.array([r[0], r[1], 0.0]) / 9.80665

    expected = expected_readings(sim, true)
    for sensor in sim.model.sensors.values():
        tol = tolerance(sensor, 4.0, sim.unit.rate_hz) + (0.0005 if sensor.kind == "gyro" else 0.00005)
        for _, index in sensor.channels:
            assert mean[index] == pytest.approx(expected[index], abs=tol), sim.layout.fields[index].name


def test_truth_file_holds_the_exact_corrections(rig, tmp_path):
    sim = rig(seed=21)
    truth = yaml.safe_load((tmp_path / "truth.yaml").read_text())
    assert truth["format"] == "autocal-rig-truth/1" and truth["seed"] == 21
    for name in sim.layout.triads:
        np.testing.assert_allclose(truth["triads"][name]["matrix"], sim.model.correction(name), atol=1e-11)
        assert truth["triads"][name]["units"] in ("g", "deg/s")
    assert set(truth["faults"]) >= {"flipped_bytes", "dropped_frames", "truncated_frames", "garbage_inserts",
                                    "ff_runs", "reconnects"}
    assert truth["parameters"]["acc2"]["mounting"] == [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]


def test_six_dof_layout_needs_no_code(tmp_path):
    layout = LAYOUTS / "six_dof.yaml"
    sim = SimulatedRig(RigOptions(imu_link=tmp_path / "imu", layout_file=layout, seed=2))
    sim.start()
    try:
        reader = Reader(sim.imu_path)
        try:
            wait_for(lambda: len(parse_frames(bytes(reader.data), sim.layout)) > 20, 10, message="six_dof frames")
        finally:
            data = reader.close()
    finally:
        sim.stop()
    frames = parse_frames(data, sim.layout)
    assert all(len(values) == 8 for values in frames.values())
    mean = np.mean(list(frames.values()), axis=0)
    true = sim.model.correction("acc") @ np.r_[mean[:3], 1.0]
    np.testing.assert_allclose(true, [0, 0, 1], atol=0.003)


def test_scc4_crc_frames_are_the_scc4_frames_with_their_crc():
    """Same sensors and seed: the same counter and field bytes, the ID SC4C and a CRC-16/CCITT-FALSE
    of bytes 12..119 (checked with binascii, independently of autocal_core.crc)."""
    frames = {}
    for name in ("scc4", "scc4_crc"):
        layout = load_layout(LAYOUTS / f"{name}.yaml")
        model = load_error_model(MODELS / "error_model_scc4.yaml", layout, seed=3)   # one model, both layouts
        unit = SensorUnit(layout, model, StaticTable(10, 20), seed=4, start_time=0.0)
        frames[name] = unit.encode(*unit.frames(30))
    for plain, checked in zip(frames["scc4"], frames["scc4_crc"]):
        assert len(plain) == 120 and len(checked) == 124
        assert checked[:12] == SYNC + b"SC4C" and checked[12:120] == plain[12:120]
        assert checked[120:] == struct.pack("<f", float(binascii.crc_hqx(checked[12:120], 0xFFFF)))
    # The simulated rig takes the error model of the same sensors (error_model_scc4.yaml serves SC4C too).
    sim = SimulatedRig(RigOptions(layout_file=LAYOUTS / "scc4_crc.yaml", seed=2))
    assert pathlib.Path(sim.model.path).name == "error_model_scc4.yaml" and sim.layout.crc is not None


# -- link faults --------------------------------------------------------------------------------------
def late_frames(emulator):
    """Counters the emulator made too late to send (its thread not scheduled for MAX_SEND_LAG_S): never sent."""
    return {c for c, kind in frame_events(emulator.fault_log) if kind == "late_frames"}


def faulty_stream(tmp_path, faults, frames_wanted=600):
    """Streams a static unit at 250 frames/s with faults; returns (emulator, bytes read, twin frames)."""
    layout = load_layout(LAYOUTS / "scc4.yaml")
    data = quiet(model_data())
    data["firmware"].update(internal_rate_hz=500, decimation=2, filter_cutoff_hz=50)
    model = build_error_model(data, layout, seed=4)
    unit = SensorUnit(layout, model, StaticTable(10, 20), seed=4)
    emulator = SensorUnitEmulator(unit, link_path=tmp_path / "imu", faults=faults, truth_file=tmp_path / "t.yaml",
                                  seed=9)
    emulator.start()
    try:
        reader = Reader(emulator.path)
        try:
            wait_for(lambda: unit.next_counter > frames_wanted + 100, 30, message="frames streamed")
            # Everything generated so far has been written; let the reader drain it.
            written = emulator.frames_generated
            wait_for(lambda: len(reader.data) > 0.8 * (written - 100) * layout.frame_length, 10,
                     message="stream read")
        finally:
            stream = reader.close()
    finally:
        emulator.stop()
    # The truth file written at stop counts exactly the faults injected, event by event.
    truth = yaml.safe_load((tmp_path / "t.yaml").read_text())
    assert truth["faults"] == emulator.counts and truth["fault_log"] == emulator.fault_log
    assert truth["frames_generated"] == unit.next_counter and truth["frames_sent"] == emulator.frames_sent
    for kind in ("flipped_bytes", "dropped_frames", "truncated_frames", "garbage_inserts", "ff_runs"):
        assert emulator.counts[kind] == sum(e["kind"] == kind for e in emulator.fault_log)
    # Each fault comes at its configured rate per frame (within 5 binomial sigma).
    made = unit.next_counter
    for kind in ("flipped_bytes", "dropped_frames", "truncated_frames", "garbage_inserts", "ff_runs"):
        p = getattr(faults, kind)
        sent = made - emulator.counts["late_frames"]        # made too late (this process not scheduled): not sent
        n = sent if kind == "dropped_frames" else sent - emulator.counts["dropped_frames"]
        assert abs(emulator.counts[kind] - p * n) <= 5 * np.sqrt(n * p * (1 - p)) + 1, kind
    # The twin: the same unit with the same seed and chunking makes the same frames, before any fault.
    twin_unit = SensorUnit(layout, model, StaticTable(10, 20), seed=4)
    twin = []
    while len(twin) < unit.next_counter:
        twin += twin_unit.encode(*twin_unit.frames(emulator.frames_per_chunk))
    return emulator, stream, twin


def align(stream, twin, logged):
    """Index of the first frame seen whole (the port opened mid-stream) and its position in the stream."""
    for k, frame in enumerate(twin):
        if k not in logged:
            pos = stream.find(frame)
            if pos >= 0:
                return k, pos
    raise AssertionError("no intact frame in the stream")


def test_flipped_bytes_change_exactly_one_byte_of_each_logged_frame(tmp_path):
    emulator, stream, twin = faulty_stream(tmp_path, LinkFaults(flipped_bytes=0.05))
    logged = {e["counter"] for e in emulator.fault_log if e["kind"] == "flipped_bytes"}
    late = late_frames(emulator)
    assert emulator.counts["flipped_bytes"] == len(logged) > 5
    k, pos = align(stream, twin, logged | late)
    seen = 0
    while k < len(twin) and pos + len(twin[k]) <= len(stream):
        if k in late:
            k += 1
            continue
        got, want = stream[pos:pos + len(twin[k])], twin[k]
        differing = sum(a != b for a, b in zip(got, want))
        assert differing == (1 if k in logged else 0), k
        seen += k in logged
        pos, k = pos + len(want), k + 1
    assert seen > 5
    truth = yaml.safe_load((tmp_path / "t.yaml").read_text())
    assert truth["faults"]["flipped_bytes"] == emulator.counts["flipped_bytes"]
    assert truth["faults"]["overflowed_frames"] == 0


def test_dropped_and_truncated_frames_are_missing_exactly_where_logged(tmp_path):
    emulator, stream, twin = faulty_stream(tmp_path, LinkFaults(dropped_frames=0.03, truncated_frames=0.03))
    kinds = dict(frame_events(emulator.fault_log))
    assert emulator.counts["dropped_frames"] > 3 and emulator.counts["truncated_frames"] > 3
    k, pos = align(stream, twin, kinds)
    checked = {"dropped_frames": 0, "truncated_frames": 0}
    while k < len(twin) - 1 and pos < len(stream) - 2 * len(twin[k]):
        kind = kinds.get(k)
        if kind in ("dropped_frames", "late_frames"):
            checked[kind] = checked.get(kind, 0) + 1
        elif kind == "truncated_frames":
            # A proper prefix of the frame, then straight on with the next frame sent.
            nxt = next(j for j in range(k + 1, len(twin)) if kinds.get(j) not in ("dropped_frames", "late_frames"))
            end = stream.find(twin[nxt][:24], pos)
            assert 0 < end - pos < len(twin[k]) and twin[k].startswith(stream[pos:end])
            checked[kind] += 1
            pos = end
        else:
            assert stream[pos:pos + len(twin[k])] == twin[k], k
            pos += len(twin[k])
        k += 1
    assert checked["dropped_frames"] > 2 and checked["truncated_frames"] > 2
    parsed = parse_frames(stream, emulator.unit.layout)
    first, last = min(parsed), max(parsed)
    missing = set(range(first, last + 1)) - set(parsed)
    assert missing == {c for c in kinds if first < c < last}


def test_garbage_and_ff_runs_sit_between_intact_frames(tmp_path):
    emulator, stream, twin = faulty_stream(tmp_path, LinkFaults(garbage_inserts=0.03, ff_runs=0.03))
    events = {}
    for counter, kind in frame_events(emulator.fault_log):
        events.setdefault(counter, set()).add(kind)
    assert emulator.counts["garbage_inserts"] > 3 and emulator.counts["ff_runs"] > 3
    late = late_frames(emulator)
    k, pos = align(stream, twin, set(events))
    pos += len(twin[k])
    k += 1
    gaps = 0
    while k < len(twin) and pos + len(twin[k]) <= len(stream):
        if k in late:
            k += 1
            continue
        nxt = stream.find(twin[k], pos)
        assert nxt >= 0, k
        gap = stream[pos:nxt]
        assert bool(gap) == (k in events), k
        if events.get(k) == {"ff_runs"}:
            assert set(gap) == {0xFF} and 1 <= len(gap) <= 24
        gaps += bool(gap)
        pos, k = nxt + len(twin[k]), k + 1
    assert gaps > 5
    assert emulator.frames_sent == emulator.frames_generated - len(late)  # nothing lost, only inserted


def test_reconnect_closes_and_brings_back_the_port(tmp_path):
    layout = load_layout(LAYOUTS / "scc4.yaml")
    model = build_error_model(quiet(model_data()), layout, seed=4)
    unit = SensorUnit(layout, model, StaticTable(), seed=4)
    emulator = SensorUnitEmulator(unit, link_path=tmp_path / "imu", truth_file=tmp_path / "t.yaml", seed=3)
    link = tmp_path / "imu"
    emulator.start()
    try:
        reader = Reader(link)
        wait_for(lambda: len(parse_frames(bytes(reader.data), layout)) > 5, 10, message="frames before")
        emulator.reconnect(0.4)
        wait_for(lambda: not link.exists(), 5, message="port gone")
        before = parse_frames(reader.close(), layout)
        wait_for(lambda: link.exists(), 5, message="port back")
        reader = Reader(link)
        wait_for(lambda: len(parse_frames(bytes(reader.data), layout)) > 5, 10, message="frames after")
        after = parse_frames(reader.close(), layout)
    finally:
        emulator.stop()
    assert emulator.counts["reconnects"] == 1
    lost = emulator.counts["frames_lost_while_closed"]
    assert lost > 0 and min(after) - max(before) - 1 >= lost  # the counter skips what was made meanwhile
    truth = yaml.safe_load((tmp_path / "t.yaml").read_text())
    assert truth["faults"]["reconnects"] == 1 and not link.exists()
