"""The firmware's host port writing into a real pseudo-terminal, read back by imu_bridge's decoder and node."""

import os
import pathlib
import signal
import subprocess
import time
import tty

import pytest
import serial

from rostest_support import wait_for

ROOT = pathlib.Path(__file__).resolve().parents[1]
FW_HOST = ROOT / "firmware" / "build" / "host" / "fw_host"
LAYOUTS = ROOT / "src" / "autocal_core" / "layouts"


class HostPort:
    """fw_host running in real time on the simulated bus, its frames written into a pty master."""

    def __init__(self, tmp_path, *args):
        self.master, slave = os.openpty()
        tty.setraw(slave)  # raw before the first byte: no CR/LF translation, no echo
        self.slave_path = os.ttyname(slave)
        # The reader opens the slave by path (as a real serial device); ours only keeps it alive.
        self._slave = slave
        self.log_path = tmp_path / "fw_host.log"
        self._log = open(self.log_path, "wb")
        self.process = subprocess.Popen([str(FW_HOST), "--realtime", "--commands", "--output", "-", *map(str, args)],
                                        stdin=subprocess.PIPE, stdout=self.master, stderr=self._log,
                                        start_new_session=True)

    def command(self, line):
        self.process.stdin.write(line.encode() + b"\n")
        self.process.stdin.flush()

    def log(self):
        self._log.flush()
        return self.log_path.read_text()

    def close(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
        self.process.stdin.close()
        self._log.close()
        for fd in (self.master, self._slave):
            os.close(fd)
        return self.process.returncode


@pytest.fixture
def host_port(tmp_path):
    started = []

    def start(*args):
        port = HostPort(tmp_path, *args)
        started.append(port)
        return port

    yield start
    for port in started:
        port.close()


def read_frames(port_path, layout, count, timeout):
    """Frames decoded from the pty slave, opened with pyserial like the bridge opens the UART."""
    from imu_bridge.decoder import FrameDecoder

    decoder = FrameDecoder(layout)
    frames = []
    with serial.Serial(port_path, 115200, timeout=0.1) as ser:
        def enough():
            frames.extend(decoder.feed(ser.read(4096)))
            return len(frames) >= count
        wait_for(enough, timeout, message=f"{count} frames on {port_path}")
        first_time = time.monotonic()
    return frames, decoder.stats, first_time


def test_real_time_frames_through_a_pty_decode_with_the_bridge_decoder(host_port):
    from autocal_core.layout import load_layout

    layout = load_layout(LAYOUTS / "scc4.yaml")
    port = host_port("--layout", "scc4", "--sim-rate", "7.5")
    start = time.monotonic()
    frames, stats, _ = read_frames(port.slave_path, layout, 60, timeout=30)
    elapsed = time.monotonic() - start
    assert stats.rejected_frames == 0 and stats.lost_frames == 0
    counters = [f.counter for f in frames]
    assert counters == list(range(counters[0], counters[0] + len(counters)))
    # Paced by the 500 Hz tick: 60 frames cannot arrive in much less than 1.2 s.
    assert elapsed > 1.0
    v = dict(zip(layout.field_names, frames[-1].values))
    for g in ("gyro1.rate", "gyro2.rate", "gyro3.rate", "gyro4.rate"):
        assert v[g] == pytest.approx(7.5, abs=1e-5)
    assert v["acc1.z"] == pytest.approx(1.0, abs=1e-5) and v["acc3.x"] == pytest.approx(0.0, abs=1e-5)
    assert v["reserved.r1"] == 0.0
    # Run-time tuning over stdin while frames keep flowing.
    port.command("cutoff 2")
    port.command("cutoff 300")
    wait_for(lambda: "cutoff 300: refused" in port.log(), 10, message="fw_host's answer")
    assert "cutoff 2: ok" in port.log()


def test_a_failed_module_shows_in_the_status_field_not_as_lost_frames(host_port):
    from autocal_core.layout import load_layout

    layout = load_layout(LAYOUTS / "scc4.yaml")
    port = host_port("--layout", "scc4", "--sim-rate", "3", "--sim-fail", "1")
    frames, stats, _ = read_frames(port.slave_path, layout, 10, timeout=30)
    assert stats.rejected_frames == 0 and stats.lost_frames == 0
    v = dict(zip(layout.field_names, frames[-1].values))
    assert v["reserved.r1"] == float(1 << 4)  # module 2 (index 1): gyro fault
    assert v["gyro2.rate"] == 0.0 and v["gyro1.rate"] == pytest.approx(3.0, abs=1e-5)
    assert "start-up failed for modules (bit mask) 0x2" in port.log()


def test_the_imu_bridge_node_publishes_the_firmware_frames(host_port, node_processes, ros_context, tmp_path):
    """Recorded samples replayed in real time through the firmware (compensated after the 5 Hz
    filter, with the vectors' calibration) into the real imu_bridge node: its raw frames and Imu
    messages carry the reference pipeline's values, frame by frame (matched by sample counter)."""
    import sys

    import numpy as np
    import rclpy
    from calib_interfaces.msg import RawFrame
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    from autocal_core.calibration import load
    from autocal_core.layout import load_layout

    sys.path.insert(0, str(ROOT / "firmware" / "tools"))
    import reference

    vectors = ROOT / "firmware" / "test" / "vectors"
    layout = load_layout(LAYOUTS / "scc4.yaml")
    lines = (vectors / "pipeline_scc4_samples.csv").read_text().splitlines()
    # The recording twice: our subscriptions may match the node's publishers a few frames late.
    replay = tmp_path / "samples.csv"
    replay.write_text("\n".join([lines[0], *lines[1:], *lines[1:]]) + "\n")
    samples = np.array([line.split(",") for line in 2 * lines[1:]], dtype=np.float32)
    cal = reference.as_float32_matrices(load(vectors / "pipeline_scc4_calibration.yaml"))
    want = reference.pipeline(samples, layout, cal, "after", 5.0).astype(np.float64)

    master, slave = os.openpty()
    tty.setraw(slave)
    slave_path = os.ttyname(slave)
    node = None
    try:
        bridge = node_processes("imu_bridge", ["--ros-args", "-p", f"port:={slave_path}",
                                               "-p", f"layout_file:={LAYOUTS / 'scc4.yaml'}"])
        node = rclpy.create_node("firmware_bridge_test", context=ros_context)
        qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        raw, imu = [], []
        node.create_subscription(RawFrame, "/imu/raw_frame", raw.append, qos)
        node.create_subscription(Imu, "/imu/imu1/data_raw", imu.append, qos)
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(node)

        def spin_until(predicate):
            executor.spin_once(timeout_sec=0.05)
            return predicate()

        wait_for(lambda: spin_until(lambda: node.count_publishers("/imu/raw_frame") >= 1
                                    and node.count_publishers("/imu/imu1/data_raw") >= 1),
                 60, message="the imu_bridge node's publishers", processes=[bridge])
        firmware = subprocess.Popen(
            [str(ROOT / "firmware" / "build" / "host" / "fw_host_vectors"), "--realtime", "--layout", "scc4",
             "--input", str(replay), "--comp", "after", "--cutoff", "5", "--output", "-"],
            stdout=master, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            # Most of the replay: enough frames, and the last ones are certainly not held back.
            def enough():
                return len(raw) >= len(want) // 2 and len(imu) >= len(want) // 2 and \
                    raw[-1].sample_counter >= len(want) - 10
            try:
                wait_for(lambda: spin_until(enough), 60, message="the replay's frames from the node",
                         processes=[bridge])
            except TimeoutError as exc:
                raise AssertionError(f"{exc}: {len(raw)} raw frames, {len(imu)} Imu; firmware: "
                                     f"{firmware.poll()}; node:\n{bridge.output()[-3000:]}") from None
            assert firmware.wait(30) == 0
        finally:
            if firmware.poll() is None:
                firmware.kill()
                firmware.wait(5)
    finally:
        if node is not None:
            node.destroy_node()
        os.close(master)
        os.close(slave)

    counters = [m.sample_counter for m in raw]
    assert counters == list(range(counters[0], counters[0] + len(counters)))  # none lost on the way
    assert raw[-1].lost_frames == 0
    index = {name: i for i, name in enumerate(layout.field_names)}
    by_stamp = {}
    for msg in raw:
        row = want[msg.sample_counter]
        np.testing.assert_array_equal(np.array(msg.values), row[[index[n] for n in msg.field_names]])  # exact
        by_stamp[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = row
    g, rad = 9.80665, np.pi / 180.0
    x, y, z = (index[f] for f in layout.triads["gyro_lo"].fields)
    ax, ay, az = (index[f] for f in layout.triads["acc1"].fields)
    matched = 0
    for msg in imu:
        row = by_stamp.get((msg.header.stamp.sec, msg.header.stamp.nanosec))
        if row is None:
            continue  # its raw frame came before our subscription matched
        matched += 1
        w, a = msg.angular_velocity, msg.linear_acceleration
        np.testing.assert_allclose([w.x, w.y, w.z], row[[x, y, z]] * rad, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose([a.x, a.y, a.z], row[[ax, ay, az]] * g, rtol=1e-12, atol=1e-12)
    assert matched >= len(want) // 2
