"""The imu_bridge node over a real pseudo-terminal: what it publishes, its counts under bad bytes, a lost port."""

import math
import pathlib
import struct

import numpy as np
import pytest
from calib_interfaces.msg import RawFrame
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import Imu, Temperature

from imu_bridge.decoder import encode_frame
from autocal_core.layout import load_layout
from imu_bridge.testing import PseudoTerminal
from imu_bridge_listener import Listener, Writer, values_of
from rostest_support import ROOT, wait_for

SCC4 = load_layout(ROOT / "src/autocal_core/layouts/scc4.yaml")
G, RAD = 9.80665, math.pi / 180


TOPICS = {"/imu/imu1/data_raw": Imu, "/imu/imu3/data_raw": Imu, "/imu/raw_frame": RawFrame,
          "/imu/temperature/acc1": Temperature, "/imu/temperature/gyro3": Temperature, "/diagnostics": DiagnosticArray}


@pytest.fixture
def pty(tmp_path):
    terminal = PseudoTerminal(tmp_path / "imu")
    yield terminal
    terminal.close()


@pytest.fixture
def listen(ros_context):
    made = []

    def make(topics):
        listener = Listener(ros_context, topics)
        made.append(listener)
        return listener

    yield make
    for listener in made:
        listener.close()


def start_bridge(node_processes, pty, *params):
    """The bridge with its installed defaults file, on the test's pty, with quick diagnostics and back-off."""
    from ament_index_python.packages import get_package_share_directory

    defaults = pathlib.Path(get_package_share_directory("imu_bridge"), "config", "imu_bridge.yaml")
    # A deep history: a test listener stalled by a loaded machine still gets every message (reliable).
    args = ["--ros-args", "--params-file", str(defaults), "-p", f"port:={pty.path}", "-p", "diagnostics_period_s:=0.2",
            "-p", "queue_depth:=5000", "-p", "reconnect_min_s:=0.05", "-p", "reconnect_max_s:=0.4"]
    for p in params:
        args += ["-p", p]
    return node_processes("imu_bridge", args)


def test_publishes_each_imu_in_si_units_with_rep145_semantics(node_processes, pty, listen):
    bridge = start_bridge(node_processes, pty)
    listener = listen(TOPICS)
    writer = Writer(pty, SCC4)
    try:
        wait_for(lambda: len(listener.get("/imu/raw_frame")) >= 50 and len(listener.get("/imu/imu3/data_raw")) >= 50
                 and len(listener.get("/imu/temperature/gyro3")) >= 50, 30, message="50 frames published")
    finally:
        writer.stop()
    assert bridge.alive()
    raws = listener.get("/imu/raw_frame")
    for msg in raws:
        expected = values_of(SCC4, msg.sample_counter)
        logged = [f for f in SCC4.fields if f.log]
        assert list(msg.field_names) == [f.name for f in logged]
        assert list(msg.values) == [expected[f.index] for f in logged]
        assert msg.header.frame_id == "SCC4" and msg.lost_frames == 0
    counters = [m.sample_counter for m in raws]
    assert counters == list(range(counters[0], counters[0] + len(counters)))
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in raws]
    received = [m.receive_stamp.sec + m.receive_stamp.nanosec * 1e-9 for m in raws]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert all(s <= r + 1e-3 for s, r in zip(stamps, received))

    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m.sample_counter for m in raws}
    imu3 = [m for m in listener.get("/imu/imu3/data_raw") if (m.header.stamp.sec, m.header.stamp.nanosec) in by_stamp]
    assert len(imu3) >= 40
    for msg in imu3:
        v = values_of(SCC4, by_stamp[(msg.header.stamp.sec, msg.header.stamp.nanosec)])
        acc, gyro = SCC4.triads["acc3"].indices, SCC4.triads["gyro_hi"].indices
        a = msg.linear_acceleration
        assert (a.x, a.y, a.z) == pytest.approx([v[i] * G for i in acc], rel=1e-12)
        w = msg.angular_velocity
        assert (w.x, w.y, w.z) == pytest.approx([v[i] * RAD for i in gyro], rel=1e-12)
        assert msg.header.frame_id == "imu3_link"
        assert msg.orientation_covariance[0] == -1.0
        # D04 module: acc3 0.005 g, gyro3 (y of gyro_hi) 0.14 deg/s; x and z are D02 gyros (0.06)
        assert np.diag(np.reshape(msg.linear_acceleration_covariance, (3, 3))) == pytest.approx([(0.005 * G) ** 2] * 3)
        assert np.diag(np.reshape(msg.angular_velocity_covariance, (3, 3))) == pytest.approx(
            [(0.06 * RAD) ** 2, (0.14 * RAD) ** 2, (0.06 * RAD) ** 2])
    temps = listener.get("/imu/temperature/gyro3")
    assert all(t.temperature == values_of(SCC4, by_stamp[(t.header.stamp.sec, t.header.stamp.nanosec)])[6]
               for t in temps if (t.header.stamp.sec, t.header.stamp.nanosec) in by_stamp)
    assert temps[0].header.frame_id == "imu3_link"
    assert listener.get("/imu/temperature/acc1")[0].header.frame_id == "imu1_link"
    def caught_up():
        diag = listener.diagnostics()
        return diag if diag and int(diag[0]["frames"]) >= len(raws) else None
    values, level, _ = wait_for(caught_up, 10, message="diagnostics counting the frames")
    assert values["port_state"] == "open" and values["lost_frames"] == "0" and values["resyncs"] == "0"
    assert level == DiagnosticStatus.OK or values["frame_rate_hz"] == "0.00"


ACCEL_ONLY_LAYOUT = """\
frame_id: T2
rate_hz: 50
fields:
  - {sensor: acc, axis: x, kind: accel, unit: g}
  - {sensor: acc, axis: y, kind: accel, unit: g}
  - {sensor: acc, axis: z, kind: accel, unit: g}
  - {sensor: glo, axis: x, kind: gyro, unit: deg/s}
  - {sensor: glo, axis: y, kind: gyro, unit: deg/s}
  - {sensor: glo, axis: z, kind: gyro, unit: deg/s}
  - {sensor: ghi, axis: y, kind: gyro, unit: deg/s}
  - {sensor: acc, axis: temp, kind: temp, unit: degC}
  - {sensor: spare, axis: s1, kind: other, unit: "1", log: false}
triads:
  acc: {kind: accel, x: acc.x, y: acc.y, z: acc.z}
  lo: {kind: gyro, x: glo.x, y: glo.y, z: glo.z}
  hi: {kind: gyro, x: glo.x, y: ghi.y, z: glo.z}
imus:
  body: {accel: acc, gyro: lo, frame_id: body_link}
  tilt: {accel: acc, frame_id: tilt_link}
"""

CALIBRATION = """\
format: autocal-calibration/1
unit: test
triads:
  acc: {kind: accel, units: g, rms_residual: [0.001, 0.002, 0.003],
        matrix: [[1.01, 0.002, -0.001, 0.01], [0.0, 0.99, 0.003, -0.02], [0.001, 0.0, 1.0, 0.005]]}
  lo: {kind: gyro, units: deg/s, matrix: [[1.0, 0, 0, 0.5], [0, 1.02, 0, -0.25], [0, 0, 0.98, 0.1]]}
  hi: {kind: gyro, units: deg/s, matrix: [[1.0, 0, 0, 0.0], [0, 0.5, 0, 1.0], [0, 0, 1.0, 0.0]]}
"""


def test_calibrated_stream_missing_gyro_and_range_switch(node_processes, pty, listen, tmp_path):
    layout_path, calibration_path = tmp_path / "t2.yaml", tmp_path / "calibration.yaml"
    layout_path.write_text(ACCEL_ONLY_LAYOUT)
    calibration_path.write_text(CALIBRATION)
    layout = load_layout(layout_path)
    start_bridge(node_processes, pty, f"layout_file:={layout_path}", f"calibration_file:={calibration_path}",
                 "range_switch_low:=lo", "range_switch_high:=hi", "range_switch_threshold:=90.0",
                 "range_switch_hysteresis:=10.0", "sensor_noise:=['']")
    topics = {"/imu/body/data_raw": Imu, "/imu/body/data": Imu, "/imu/tilt/data_raw": Imu, "/imu/tilt/data": Imu,
              "/imu/raw_frame": RawFrame}
    listener = listen(topics)
    m_acc = np.array([[1.01, 0.002, -0.001, 0.01], [0.0, 0.99, 0.003, -0.02], [0.001, 0.0, 1.0, 0.005]])
    m_lo = np.array([[1.0, 0, 0, 0.5], [0, 1.02, 0, -0.25], [0, 0, 0.98, 0.1]])
    m_hi = np.array([[1.0, 0, 0, 0.0], [0, 0.5, 0, 1.0], [0, 0, 1.0, 0.0]])

    # The sweep starts only once frames reach the test: the switch state is known (low) from then on,
    # whatever the bridge saw before (it may open the port after the first frames were written).
    sweep_start = None

    def frame_values(counter):
        # glo.y sweeps through the switch thresholds: 0, 95 (switch), 85 (stays high), 70 (back low)
        phase = 0 if sweep_start is None or counter < sweep_start else (counter - sweep_start) // 25 % 4
        glo_y = [0.0, 95.0, 85.0, 70.0][phase]
        return np.float32([0.1, -0.2, 0.98, 1.5, glo_y, -2.0, 2 * glo_y + 1.0, 24.5, 7.0]).tolist()

    counter = 0

    def send(n):
        nonlocal counter
        for _ in range(n):
            pty.write(encode_frame(layout, counter, frame_values(counter)))
            counter += 1

    def reaching_the_test():
        send(1)
        return listener.get("/imu/raw_frame") and listener.get("/imu/tilt/data")
    wait_for(reaching_the_test, 60, interval=0.02, message="frames published")
    sweep_start = counter

    def sent_enough():
        send(5)
        swept = [m for m in listener.get("/imu/raw_frame") if m.sample_counter >= sweep_start]
        return len(swept) >= 110 and len(listener.get("/imu/tilt/data")) >= 110
    wait_for(sent_enough, 60, interval=0.02, message="110 frames of the sweep published")
    raw_by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m.sample_counter
                    for m in listener.get("/imu/raw_frame")}
    counters = sorted(raw_by_stamp.values())
    raw = listener.get("/imu/raw_frame")[-1]
    assert "spare.s1" not in raw.field_names and len(raw.values) == 8  # log: false is not recorded
    assert list(raw.values) == frame_values(raw.sample_counter)[:8]
    # which counters ran on the high range: switching on at >= 90, off below 80
    high, on = {}, False
    for c in range(counters[-1] + 1):
        y = abs(frame_values(c)[4])
        on = y >= 90.0 or (on and y >= 80.0)
        high[c] = on
    assert any(high[c] for c in counters) and not all(high[c] for c in counters)
    checked = 0
    for msg in listener.get("/imu/body/data"):
        c = raw_by_stamp.get((msg.header.stamp.sec, msg.header.stamp.nanosec))
        if c is None:
            continue
        v = np.array(frame_values(c) + [1.0])
        a = m_acc @ np.r_[v[0:3], 1.0]
        g = m_lo @ np.r_[v[3:6], 1.0]
        if high[c]:
            g[1] = (m_hi @ np.r_[v[3], v[6], v[5], 1.0])[1]
        assert (msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z) == \
            pytest.approx(a * G, rel=1e-9)
        assert (msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z) == \
            pytest.approx(g * RAD, rel=1e-9)
        # covariance: the configured noise plus the calibration's residual, per axis
        cov = np.diag(np.reshape(msg.linear_acceleration_covariance, (3, 3)))
        assert cov == pytest.approx((0.003 ** 2 + np.array([0.001, 0.002, 0.003]) ** 2) * G ** 2)
        checked += 1
    assert checked >= 100
    raw_body = [m for m in listener.get("/imu/body/data_raw")
                if raw_by_stamp.get((m.header.stamp.sec, m.header.stamp.nanosec)) is not None]
    switched = [m for m in raw_body if high[raw_by_stamp[(m.header.stamp.sec, m.header.stamp.nanosec)]]]
    assert switched and all(m.angular_velocity.y == pytest.approx((2 * 95.0 + 1) * RAD)
                            or m.angular_velocity.y == pytest.approx((2 * 85.0 + 1) * RAD) for m in switched)
    for msg in listener.get("/imu/tilt/data") + listener.get("/imu/tilt/data_raw"):
        assert msg.angular_velocity_covariance[0] == -1.0 and msg.header.frame_id == "tilt_link"
        assert (msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z) == (0.0, 0.0, 0.0)


def test_bad_bytes_are_counted_and_never_published(node_processes, pty, listen):
    start_bridge(node_processes, pty)
    listener = listen({"/imu/raw_frame": RawFrame, "/diagnostics": DiagnosticArray})
    writer = Writer(pty, SCC4)
    try:
        wait_for(lambda: listener.get("/imu/raw_frame"), 30, message="first frame")
    finally:
        first = writer.stop()
    # The counters before the faults: a diagnostics message published after the writer's last frame
    # was decoded (an earlier one would leave frames of the writer inside the difference below).

    def settled():
        # Two diagnostics in a row with the same frame count, the writer's last frame published: the count
        # has every frame of the writer. (frames >= frames received here was not enough: frames the bridge
        # published before this listener matched count there, not here, so a message from before the writer's
        # last frames could pass; the difference below then never matched: seen once in 4 suite runs.)
        raws = listener.get("/imu/raw_frame")
        links = listener.link_values()
        return listener.diagnostics() if (raws and raws[-1].sample_counter == first - 1 and len(links) >= 2
                                          and links[-1]["frames"] == links[-2]["frames"]) else None

    before = wait_for(settled, 15, message="diagnostics counting every frame of the writer")[0]
    # Faults between intact frames, each kind five times, counters carry on through all of them.
    intact, stream, counter = [], [], first
    plan = ["truncated", "nan", "garbage", "bad_id", "dropped", "ff_run"] * 5 + ["intact"] * 5

    def frame(c):
        return encode_frame(SCC4, c, values_of(SCC4, c))

    for i, fault in enumerate(plan):
        for _ in range(2):  # two intact frames between faults keep each fault on its own
            stream.append(frame(counter))
            intact.append(counter)
            counter += 1
        if fault == "truncated":
            stream.append(frame(counter)[:70 + i])
            counter += 1
        elif fault == "nan":
            stream.append(frame(counter)[:40] + struct.pack("<f", math.nan) + frame(counter)[44:])
            counter += 1
        elif fault == "garbage":
            # The frame before it might be cut short and padded by these bytes: it is refused too.
            intact.pop()
            stream.append(b"\x00\x13garbage\xfe")
        elif fault == "bad_id":
            stream.append(frame(counter).replace(b"SCC4", b"SCD4"))
            counter += 1
        elif fault == "dropped":
            counter += 1
        elif fault == "ff_run":
            stream.append(b"\xff" * 19)
    data = b"".join(stream)
    for i in range(0, len(data), 333):  # reads that split frames anywhere
        pty.write(data[i:i + 333])
    last = intact[-1]
    wait_for(lambda: any(m.sample_counter == last for m in listener.get("/imu/raw_frame")), 20, message="last frame")
    published = [m.sample_counter for m in listener.get("/imu/raw_frame") if m.sample_counter >= first]
    assert published == intact
    for m in listener.get("/imu/raw_frame"):
        assert list(m.values) == [values_of(SCC4, m.sample_counter)[f.index] for f in SCC4.fields if f.log]

    def final():
        diag = listener.diagnostics()
        return diag if diag and int(diag[0]["frames"]) - int(before["frames"]) == len(intact) else None

    try:
        after = wait_for(final, 10, message="diagnostics after the faults")[0]
    except TimeoutError:
        # Seen once (1 of 4 whole-suite runs): say what the counters were, for the defect's hunt.
        diag = listener.diagnostics()
        counts = {k: int(diag[0][k]) - int(before[k]) for k in ("frames", "lost_frames", "rejected_frames", "resyncs",
                                                                 "counter_resets")} if diag else None
        pytest.fail(f"the bridge's counts after the faults (deltas) {counts}, {len(intact)} intact frames published")
    delta = {k: int(after[k]) - int(before[k]) for k in ("lost_frames", "rejected_frames", "resyncs")}
    # lost: truncated + nan + bad_id + dropped + the frames before garbage; rejected: truncated + nan +
    # the frames before garbage; resyncs: garbage + bad_id + ff_run
    assert delta == {"lost_frames": 25, "rejected_frames": 15, "resyncs": 15}
    assert listener.get("/imu/raw_frame")[-1].lost_frames == int(after["lost_frames"])


def test_a_lost_port_is_reopened_and_reported(node_processes, pty, listen):
    bridge = start_bridge(node_processes, pty)
    listener = listen({"/imu/raw_frame": RawFrame, "/diagnostics": DiagnosticArray})
    writer = Writer(pty, SCC4)
    try:
        wait_for(lambda: listener.get("/imu/raw_frame"), 30, message="frames before the unplug")
        pty.unplug()

        def reported_lost():
            diag = listener.diagnostics()
            return diag and diag[0]["port_state"] == "lost" and diag[1] == DiagnosticStatus.ERROR
        wait_for(reported_lost, 10, message="diagnostics reporting the port lost")
        pty.replug()
        seen = len(listener.get("/imu/raw_frame"))
        wait_for(lambda: len(listener.get("/imu/raw_frame")) > seen + 20, 20, message="frames after the replug")

        def reported_back():
            diag = listener.diagnostics()
            return diag and diag[0]["port_state"] == "open" and int(diag[0]["reconnects"]) == 1
        wait_for(reported_back, 10, message="diagnostics reporting the port reopened")
    finally:
        writer.stop()
    assert bridge.alive()
    counters = [m.sample_counter for m in listener.get("/imu/raw_frame")]
    assert counters == sorted(counters)
    # frames sent while unplugged are gone; they are counted as lost
    lost = listener.get("/imu/raw_frame")[-1].lost_frames
    assert lost > 0 and lost == counters[-1] - counters[0] + 1 - len(counters)
    assert "failed" in bridge.output() or "cannot open" in bridge.output()


def test_an_invalid_layout_is_refused_at_start_up(node_processes, pty, tmp_path):
    bad = tmp_path / "bad_layout.yaml"
    bad.write_text((ROOT / "src/autocal_core/layouts/scc4.yaml").read_text().replace(
        "acc4: {kind: accel, x: acc4.x", "acc4: {kind: accel, x: acc9.x"))
    bridge = start_bridge(node_processes, pty, f"layout_file:={bad}")
    wait_for(lambda: not bridge.alive(), 20, message="the node to refuse the layout")
    assert bridge.process.returncode == 2
    out = bridge.output()
    assert str(bad) in out and "triads.acc4.x" in out and "'acc9.x' is not a field" in out


def test_bad_calibration_and_settings_are_reported_and_raw_data_flows(node_processes, pty, listen, tmp_path):
    calibration = tmp_path / "calibration.yaml"
    calibration.write_text(CALIBRATION)  # triads lo/hi/acc: not the scc4 layout's
    bridge = start_bridge(node_processes, pty, f"calibration_file:={calibration}", "range_switch_low:=gyro_x",
                          "sensor_noise:=['gyro9=0.1', 'acc1:0.2']")
    listener = listen({"/imu/imu1/data_raw": Imu, "/diagnostics": DiagnosticArray})
    writer = Writer(pty, SCC4)
    try:
        wait_for(lambda: len(listener.get("/imu/imu1/data_raw")) > 10, 30, message="raw data")

        def refused():
            diag = listener.diagnostics()
            return diag and diag[0]["calibration"].startswith("refused") and "triads.acc" in diag[0]["calibration"]
        wait_for(refused, 10, message="diagnostics naming the refused calibration")
    finally:
        writer.stop()
    assert bridge.alive()
    out = bridge.output()
    assert "calibration refused" in out and "triads.acc: not a triad of layout" in out
    assert "range_switch_*: range switch: 'gyro_x' is not a triad" in out
    assert "sensor_noise: 'acc1:0.2' is not 'sensor=rms'" in out and "'gyro9' is not a sensor of the layout" in out
    assert not listener.node.get_publishers_info_by_topic("/imu/imu1/data")


def test_sigterm_ends_the_node_cleanly(node_processes, pty, listen):
    import signal

    bridge = start_bridge(node_processes, pty)
    listener = listen({"/imu/raw_frame": RawFrame})
    writer = Writer(pty, SCC4)
    try:
        wait_for(lambda: listener.get("/imu/raw_frame"), 30, message="frames")
        bridge.process.send_signal(signal.SIGTERM)
        wait_for(lambda: not bridge.alive(), 10, message="the node to end on SIGTERM")
    finally:
        writer.stop()
    assert bridge.process.returncode == 0, bridge.output()[-3000:]
    assert "Traceback" not in bridge.output()


@pytest.mark.parametrize("param, words", [
    ("baud:=5", ["baud", "Min: 1200"]),
    ("reconnect_max_s:=-1.0", ["reconnect_max_s", "out of range"]),
    ("baud:=fast", ["baud"]),
])
def test_a_parameter_out_of_range_is_refused_at_start_up(node_processes, pty, param, words):
    bridge = start_bridge(node_processes, pty, param)
    wait_for(lambda: not bridge.alive(), 20, message="the node to refuse the parameter")
    out = bridge.output()
    assert bridge.process.returncode == 2 and "parameter refused" in out and "Traceback" not in out
    assert all(w in out for w in words), out


def test_calibration_from_the_store_by_unit(node_processes, pty, listen, tmp_path):
    """calibration_unit + store instead of calibration_file: the unit's calibration in force is applied."""
    from autocal_store import runs
    from autocal_store.store import Store
    layout_path, run = tmp_path / "t2.yaml", tmp_path / "20260101T000000Z-test"
    layout_path.write_text(ACCEL_ONLY_LAYOUT)
    run.mkdir()
    (run / "calibration.yaml").write_text(CALIBRATION + "created: '2026-01-01T00:00:00+00:00'\nrun: r1\n")
    store_path = tmp_path / "lab.sqlite"
    with Store(store_path) as store:
        runs.import_run(store, run)
    layout = load_layout(layout_path)
    start_bridge(node_processes, pty, f"layout_file:={layout_path}", "calibration_unit:=test",
                 f"store:={store_path}", "sensor_noise:=['']")
    listener = listen({"/imu/body/data": Imu})
    values = np.float32([0.1, -0.2, 0.98, 1.5, 3.0, -2.0, 7.0, 24.5, 7.0]).tolist()
    counter = 0

    def published():
        nonlocal counter
        pty.write(encode_frame(layout, counter, values))
        counter += 1
        return listener.get("/imu/body/data")
    wait_for(published, 60, interval=0.02, message="calibrated data from the stored calibration")
    msg = listener.get("/imu/body/data")[-1]
    m_acc = np.array([[1.01, 0.002, -0.001, 0.01], [0.0, 0.99, 0.003, -0.02], [0.001, 0.0, 1.0, 0.005]])
    a = m_acc @ np.r_[np.array(values[0:3]), 1.0]
    assert (msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z) == \
        pytest.approx(a * G, rel=1e-9)
