"""imu_bridge against the simulated rig: calibrated output equals the ground truth; link faults are counted,
never published, and every frame that reached the bridge intact comes out exactly."""

import copy
import math
import pathlib
import time

import numpy as np
import pytest
import serial
import yaml
from calib_interfaces.msg import RawFrame
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu, Temperature

from autocal_core import kinematics
from autocal_core.layout import load_layout
from rig_sim.error_model import build_error_model
from rig_sim.rig import RigOptions, SimulatedRig
from rig_sim.sensor_unit import LinkFaults, SensorUnit, SensorUnitEmulator, StaticTable, frame_events
from imu_bridge_listener import Listener
from rostest_support import ROOT, wait_for

G, RAD = 9.80665, math.pi / 180
SCC4 = load_layout(ROOT / "src/autocal_core/layouts/scc4.yaml")
MODEL = ROOT / "src/rig_sim/config/error_model_scc4.yaml"


def quiet_model(tmp_path):
    """The shipped error model without bias instability (drift that a short average cannot remove)."""
    data = yaml.safe_load(MODEL.read_text())
    for sensor in data["sensors"].values():
        sensor.pop("bias_instability", None)
    path = tmp_path / "error_model.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, data


@pytest.fixture
def listen(ros_context):
    made = []

    def make(topics):
        made.append(Listener(ros_context, topics, name="imu_bridge_rig_test"))
        return made[-1]

    yield make
    for listener in made:
        listener.close()


def bridge_args(port, *params):
    from ament_index_python.packages import get_package_share_directory

    defaults = pathlib.Path(get_package_share_directory("imu_bridge"), "config", "imu_bridge.yaml")
    # A deep history: a test listener stalled by a loaded machine still gets every message (reliable).
    args = ["--ros-args", "--params-file", str(defaults), "-p", f"port:={port}", "-p", "diagnostics_period_s:=0.2",
            "-p", "queue_depth:=5000", "-p", "reconnect_min_s:=0.05", "-p", "reconnect_max_s:=0.2"]
    for p in params:
        args += ["-p", p]
    return args


def ask(port, line):
    port.write(line.encode() + b"\r")
    return port.read_until(b"\r\n").decode().strip()


def stamp_key(msg):
    return msg.header.stamp.sec, msg.header.stamp.nanosec


def means_per_imu(listener, counters, stream="data"):
    """Mean (accel in g, gyro in deg/s) per IMU of imu/<imu>/<stream> over the frames with these counters."""
    by_stamp = {stamp_key(m): m.sample_counter for m in listener.get("/imu/raw_frame")}
    out = {}
    for imu in SCC4.imus:
        msgs = [m for m in listener.get(f"/imu/{imu}/{stream}") if by_stamp.get(stamp_key(m)) in counters]
        a = np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in msgs]) / G
        w = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in msgs]) / RAD
        out[imu] = (a.mean(axis=0), w.mean(axis=0), len(msgs))
    return out


def frames_between(listener, sim, start, stop):
    """Counters of the raw frames received whose internal samples all lie in [start, stop] (rig clock)."""
    unit = sim.unit
    span = (unit.decimation - 1) / unit.rate_hz
    return {m.sample_counter for m in listener.get("/imu/raw_frame")
            if unit.frame_time(m.sample_counter) - span >= start and unit.frame_time(m.sample_counter) <= stop}


def test_calibrated_output_equals_the_simulators_ground_truth(node_processes, listen, tmp_path):
    """With the truth file's corrections as calibration, imu/<imu>/data reads the true specific force and rate
    of the table's pose and rotation (docs/contracts.md: true = M [raw; 1])."""
    model_file, _ = quiet_model(tmp_path)
    sim = SimulatedRig(RigOptions(table_link=tmp_path / "table", imu_link=tmp_path / "imu",
                                  truth_file=tmp_path / "truth.yaml", error_model_file=model_file, seed=5))
    sim.start()
    try:
        truth = yaml.safe_load((tmp_path / "truth.yaml").read_text())
        calibration = {"format": "autocal-calibration/1", "unit": "simulated", "run": "truth",
                       "triads": {name: {"kind": t["kind"], "units": t["units"], "matrix": t["matrix"]}
                                  for name, t in truth["triads"].items()}}
        (tmp_path / "calibration.yaml").write_text(yaml.safe_dump(calibration, sort_keys=False))
        bridge = node_processes("imu_bridge", bridge_args(sim.imu_path,
                                                          f"calibration_file:={tmp_path / 'calibration.yaml'}"))
        topics = {f"/imu/{imu}/data": Imu for imu in SCC4.imus}
        topics.update({f"/imu/{imu}/data_raw": Imu for imu in SCC4.imus})
        topics["/imu/raw_frame"] = RawFrame
        listener = listen(topics)
        wait_for(lambda: listener.get("/imu/imu4/data"), 30, message="calibrated data")
        with serial.Serial(sim.table_path, 19200, rtscts=True, timeout=1.0) as table:
            # A static pose where gravity has all three components in the unit's axes.
            table.write(b"0MO;1VA40;2VA40;1AC160;2AC160;1AG160;2AG160;1PA30;2PA50\r")
            wait_for(lambda: ask(table, "1MD?") == "1" and ask(table, "2MD?") == "1", 15, message="pose reached")
            standing = time.monotonic()
            wait_for(lambda: len(frames_between(listener, sim, standing + 0.5, standing + 3.5)) >= 140, 30,
                     message="3 s of frames at the pose")
            static = frames_between(listener, sim, standing + 0.5, standing + 3.5)
            # Then a constant rotation of the inner axis at 36 deg/s.
            table.write(b"1VA36;1AC100;1AG100;1MV+\r")
            wait_for(lambda: ask(table, "1TV") == "36.0000", 10, message="constant rate")
            steady = time.monotonic()
            try:
                wait_for(lambda: len(frames_between(listener, sim, steady + 0.5, steady + 4.5)) >= 190, 30,
                         message="4 s of frames at the rate")
            finally:
                table.write(b"1ST\r")
            rotating = frames_between(listener, sim, steady + 0.5, steady + 4.5)
        assert bridge.alive()
    finally:
        sim.stop()

    force = kinematics.specific_force(30, 50)
    earth = kinematics.angular_rate(30, 50, 0, 0, latitude_deg=49.2, heading_deg=0.0)
    for imu, (accel, gyro, count) in means_per_imu(listener, static).items():
        assert count >= 140
        assert accel == pytest.approx(force, abs=0.002), imu
        assert gyro == pytest.approx(earth, abs=0.03), imu
    # The check means something: uncalibrated, the modules (turned on their bracket, with biases) read far off.
    raw_errors = [np.abs(accel - force).max() for accel, _, _ in means_per_imu(listener, static, "data_raw").values()]
    assert max(raw_errors) > 0.1

    times = np.linspace(steady + 0.5, steady + 4.5, 2001)
    angle = sim.table.axis_state(1, times)[0]
    rate = np.mean([kinematics.angular_rate(a, 50, 36.0, 0.0, latitude_deg=49.2) for a in angle], axis=0)
    for imu, (_, gyro, count) in means_per_imu(listener, rotating).items():
        assert count >= 190
        assert gyro == pytest.approx(rate, abs=0.05), imu


def test_link_faults_are_counted_and_never_published(node_processes, listen, tmp_path):
    """Flipped bytes, drops, truncation, garbage, 0xFF runs and a reconnect: the bridge keeps publishing; every
    frame it publishes is one the unit sent, exact unless a byte of it was flipped; every frame that arrived
    clean comes out; the lost count is exactly the frames that did not come out."""
    _, data = quiet_model(tmp_path)
    data = copy.deepcopy(data)
    data["firmware"].update(internal_rate_hz=500, decimation=2, filter_cutoff_hz=50)  # 250 frames/s
    model = build_error_model(data, SCC4, seed=4)
    faults = LinkFaults(flipped_bytes=0.02, dropped_frames=0.02, truncated_frames=0.02, garbage_inserts=0.02,
                        ff_runs=0.02)
    unit = SensorUnit(SCC4, model, StaticTable(10, 20), seed=4)
    emulator = SensorUnitEmulator(unit, link_path=tmp_path / "imu", faults=faults, truth_file=tmp_path / "truth.yaml",
                                  seed=9)
    # The listener is matched before the unit streams, so that it sees every frame the bridge publishes
    # (the bridge waits for its port meanwhile, retrying).
    listener = listen({"/imu/raw_frame": RawFrame, "/diagnostics": DiagnosticArray})
    bridge = node_processes("imu_bridge", bridge_args(tmp_path / "imu", "rate_hz:=250.0"))
    wait_for(lambda: listener.node.count_publishers("/imu/raw_frame") and listener.diagnostic_values(), 30,
             message="the bridge's publishers matched")
    emulator.start()
    try:
        wait_for(lambda: listener.get("/imu/raw_frame"), 30, message="first frames")
        # (before the bridge opened the port nobody read the pty: those frames overflowed it)
        overflowed = emulator.fault_counts()["overflowed_frames"]
        start = unit.next_counter
        wait_for(lambda: unit.next_counter > start + 1000, 30, message="1000 frames with faults")
        emulator.reconnect(0.4)
        reconnect_at = unit.next_counter
        wait_for(lambda: unit.next_counter > reconnect_at + 1000, 30, message="1000 more frames after the reconnect")
        seen = len(listener.get("/imu/raw_frame"))
        wait_for(lambda: len(listener.get("/imu/raw_frame")) > seen + 50, 10, message="frames after the reconnect")
    finally:
        emulator.stop()
    last_sent = unit.next_counter - 1
    truth = yaml.safe_load((tmp_path / "truth.yaml").read_text())
    assert truth["faults"]["reconnects"] == 1
    assert truth["faults"]["overflowed_frames"] == overflowed, "the bridge kept up: the pty never filled"
    assert bridge.alive()

    # The twin: the same unit, seed and chunking make the same frames, before any fault.
    twin_unit = SensorUnit(SCC4, model, StaticTable(10, 20), seed=4)
    twin = []
    while len(twin) <= last_sent:
        counters, values = twin_unit.frames(emulator.frames_per_chunk)
        twin += [tuple(float(v) for v in row) for row in values]
    events = {}
    for counter, kind in frame_events(truth["fault_log"]):
        events.setdefault(counter, set()).add(kind)
    assert len(truth["fault_log"]) < 1000  # the whole log is there
    counts = {k: truth["faults"][k] for k in ("flipped_bytes", "dropped_frames", "truncated_frames",
                                              "garbage_inserts", "ff_runs")}
    assert min(counts.values()) >= 10, counts

    def caught_up():
        # every frame the bridge counts as published has arrived here (diagnostics come after the frames)
        diag = listener.diagnostic_values()
        return diag if diag and int(diag["frames"]) == len(listener.get("/imu/raw_frame")) else None
    wait_for(lambda: listener.diagnostic_values(), 10, message="diagnostics")
    diag = wait_for(caught_up, 15, message="every published frame received")
    published = [m.sample_counter for m in listener.get("/imu/raw_frame")]
    assert published == sorted(set(published)), "each frame once, in order"
    first, last = published[0], published[-1]
    # The port was away from the reconnect until the bridge had reopened it (after its back-off).
    back = min(c for c in published if c > reconnect_at)
    closed = (reconnect_at - 5, back)
    assert back - reconnect_at < truth["faults"]["frames_lost_while_closed"] + 250, "reopened within 1 s"
    for msg in listener.get("/imu/raw_frame"):
        c = msg.sample_counter
        kinds = events.get(c, set())
        assert not kinds & {"dropped_frames", "truncated_frames"}, (c, kinds)
        values = list(msg.values)
        assert all(math.isfinite(v) for v in values)
        differing = sum(a != b for a, b in zip(values, twin[c]))
        assert differing == 0 or ("flipped_bytes" in kinds and differing == 1), (c, kinds, differing)

    def clean(c):
        """Sent intact and followed by what proves its length: no fault on it, none but a flip or 0xFF run next."""
        after = events.get(c + 1, set()) - {"flipped_bytes", "ff_runs"}
        return not events.get(c, set()) - {"garbage_inserts", "ff_runs"} and not after
    expected = {c for c in range(first, last + 1) if clean(c) and not closed[0] <= c <= closed[1]}
    missing = expected - set(published)
    assert not missing, sorted(missing)[:20]

    lost = int(diag["lost_frames"])
    assert lost == (last - first + 1) - len(published)
    assert listener.get("/imu/raw_frame")[-1].lost_frames == lost
    # Against the simulator's counts: at least every frame it dropped, cut or did not send while closed,
    # and beyond those only frames hit by its other faults (a flip, or garbage right after a frame).
    in_range = {c: k for c, k in events.items() if first <= c <= last}
    removed = sum(1 for k in in_range.values() if k & {"dropped_frames", "truncated_frames", "late_frames"})
    collateral = sum(1 for k in in_range.values() if k & {"flipped_bytes", "garbage_inserts", "truncated_frames"})
    assert removed + truth["faults"]["frames_lost_while_closed"] <= lost
    assert lost <= removed + truth["faults"]["frames_lost_while_closed"] + collateral + (closed[1] - closed[0])
    assert int(diag["reconnects"]) == 1 and int(diag["rejected_frames"]) > 0 and int(diag["resyncs"]) > 0


def test_the_six_dof_layout_needs_no_code(node_processes, listen, tmp_path):
    """The source's reduced unit (6-DOF + two temperatures, 48-byte frames) from its layout file alone."""
    layout_file = ROOT / "src/autocal_core/layouts/six_dof.yaml"
    layout = load_layout(layout_file)
    sim = SimulatedRig(RigOptions(imu_link=tmp_path / "imu", layout_file=layout_file, seed=2))
    sim.start()
    try:
        node_processes("imu_bridge", bridge_args(sim.imu_path, f"layout_file:={layout_file}"))
        topics = {"/imu/imu/data_raw": Imu, "/imu/raw_frame": RawFrame, "/diagnostics": DiagnosticArray,
                  "/imu/temperature/acc": Temperature, "/imu/temperature/gyro": Temperature}
        listener = listen(topics)
        wait_for(lambda: len(listener.get("/imu/imu/data_raw")) >= 100 and listener.get("/imu/temperature/gyro")
                 and listener.diagnostic_values(), 30, message="100 IMU messages, temperatures, diagnostics")
    finally:
        sim.stop()
    raw = listener.get("/imu/raw_frame")[-1]
    assert list(raw.field_names) == list(layout.field_names) and raw.header.frame_id == "IMU6"
    msgs = listener.get("/imu/imu/data_raw")
    assert all(m.header.frame_id == "imu_link" for m in msgs)
    accel = np.mean([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in msgs], axis=0)
    gyro = np.mean([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in msgs], axis=0)
    assert np.linalg.norm(accel) == pytest.approx(G, rel=0.05)  # at rest, raw: gravity within the unit's errors
    assert np.linalg.norm(gyro) < 2.0 * RAD
    # Lost only what the simulator made too late to send (its process not scheduled for 0.2 s: late_frames).
    assert int(listener.diagnostic_values()["lost_frames"]) <= sim.sensor.fault_counts()["late_frames"]
    temperature = listener.get("/imu/temperature/acc")[-1]
    assert 0.0 < temperature.temperature < 60.0 and temperature.header.frame_id == "imu_link"


def test_the_crc_layout_publishes_no_frame_with_a_flipped_byte(node_processes, listen, tmp_path):
    """scc4_crc with flipped bytes (5 % of frames): the bridge publishes exactly the frames that arrived
    unflipped, each equal to the simulator's frame, and none hit by a flip, though a flip inside a
    finite value leaves a plausible frame; it counts the CRC failures in its diagnostics."""
    layout_file = ROOT / "src/autocal_core/layouts/scc4_crc.yaml"
    layout = load_layout(layout_file)
    data = yaml.safe_load((ROOT / "src/rig_sim/config/error_model_scc4.yaml").read_text())
    for sensor in data["sensors"].values():
        sensor.pop("bias_instability", None)
    data["firmware"].update(internal_rate_hz=500, decimation=2, filter_cutoff_hz=50)  # 250 frames/s
    model = build_error_model(data, layout, seed=4)
    unit = SensorUnit(layout, model, StaticTable(10, 20), seed=4)
    emulator = SensorUnitEmulator(unit, link_path=tmp_path / "imu", faults=LinkFaults(flipped_bytes=0.05),
                                  truth_file=tmp_path / "truth.yaml", seed=9)
    listener = listen({"/imu/raw_frame": RawFrame, "/diagnostics": DiagnosticArray})
    bridge = node_processes("imu_bridge", bridge_args(tmp_path / "imu", "rate_hz:=250.0",
                                                      f"layout_file:={layout_file}"))
    wait_for(lambda: listener.node.count_publishers("/imu/raw_frame") and listener.diagnostic_values(), 30,
             message="the bridge's publishers matched")
    emulator.start()
    try:
        wait_for(lambda: listener.get("/imu/raw_frame"), 30, message="first frames")
        overflowed = emulator.fault_counts()["overflowed_frames"]
        start = unit.next_counter
        wait_for(lambda: unit.next_counter > start + 1500, 30, message="1500 frames with flipped bytes")
    finally:
        emulator.stop()
    truth = yaml.safe_load((tmp_path / "truth.yaml").read_text())
    assert truth["faults"]["overflowed_frames"] == overflowed, "the bridge kept up: the pty never filled"
    assert bridge.alive()
    flipped = {e["counter"] for e in truth["fault_log"] if e["kind"] == "flipped_bytes"}
    assert len(truth["fault_log"]) < 1000 and len(flipped) == truth["faults"]["flipped_bytes"] >= 40

    def caught_up():
        diag = listener.diagnostic_values()
        return diag if diag and int(diag["frames"]) == len(listener.get("/imu/raw_frame")) else None
    diag = wait_for(caught_up, 15, message="every published frame received")
    msgs = listener.get("/imu/raw_frame")
    published = [m.sample_counter for m in msgs]
    first, last = published[0], published[-1]
    # Exactly the frames that arrived unflipped, each once, in order.
    late = {c for c, kind in frame_events(truth["fault_log"]) if kind == "late_frames"}   # made, not sent
    assert published == [c for c in range(first, last + 1) if c not in flipped | late]
    # Each one is the simulator's frame (the twin: same unit, seed and chunking), CRC included.
    twin_unit = SensorUnit(layout, model, StaticTable(10, 20), seed=4)
    twin = []
    while len(twin) <= last:
        twin += twin_unit.encode(*twin_unit.frames(emulator.frames_per_chunk))
    assert list(msgs[0].field_names) == list(layout.field_names)
    for msg in msgs:
        want = np.frombuffer(twin[msg.sample_counter][16:], dtype="<f4").astype(float)
        np.testing.assert_array_equal(np.array(msg.values), want)
    hit = len([c for c in flipped if first < c < last])
    assert int(diag["lost_frames"]) == hit + len([c for c in late if first < c < last]) == (last - first + 1) - len(published)
    # A flip in the sync or ID (12 of 124 bytes) hides the frame instead; every other one fails its CRC.
    failures = int(diag["crc_failures"])
    assert 0.7 * hit <= failures <= len(flipped) and int(diag["rejected_frames"]) >= failures
    assert diag["checksum"] == "CRC-16/CCITT-FALSE"
