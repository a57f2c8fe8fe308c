"""imu_bridge inside a robot's graph: a namespace and remaps, frame ids, its QoS, a calibration taken live.

A consumer checks what a state estimator (robot_localization, REP-145) needs of sensor_msgs/Imu: SI units,
orientation covariance -1, one stamp per sample from the sample clock, rising, and no frame lost or
published twice when a new calibration is taken while the stream runs.
"""

import math

import numpy as np
import pytest
import yaml
from calib_interfaces.msg import RawFrame
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from autocal_core.layout import load_layout
from imu_bridge.testing import PseudoTerminal
from imu_bridge_listener import Listener, Writer
from rostest_support import ROOT, call_until_answered, wait_for

SCC4 = load_layout(ROOT / "src/autocal_core/layouts/scc4.yaml")
G, RAD = 9.80665, math.pi / 180
ROBOT = ["-r", "__ns:=/robot", "-r", "imu/imu1/data:=/imu/data"]


def calibration_text(bias):
    """A calibration of every triad of the SCC4 layout: scale 1.01, the given bias (frame units)."""
    triads = {name: {"kind": t.kind, "units": "g" if t.kind == "accel" else "deg/s",
                     "matrix": [[1.01 if r == c else 0.0 for c in range(3)] + [bias] for r in range(3)]}
              for name, t in SCC4.triads.items()}
    return yaml.safe_dump({"format": "autocal-calibration/1", "unit": "robot", "triads": triads})


@pytest.fixture
def pty(tmp_path):
    terminal = PseudoTerminal(tmp_path / "imu")
    yield terminal
    terminal.close()


def start_bridge(node_processes, pty, *args):
    from ament_index_python.packages import get_package_share_directory
    defaults = f"{get_package_share_directory('imu_bridge')}/config/imu_bridge.yaml"
    return node_processes("imu_bridge", ["--ros-args", "--params-file", defaults, "-p", f"port:={pty.path}",
                                         "-p", "queue_depth:=5000", *args])


def _call(node, client, request, timeout=30.0):
    """A call of a client just made: asked again until answered (both services here do the same when asked twice)."""
    assert client.wait_for_service(timeout_sec=timeout), client.srv_name
    return call_until_answered(client, request, timeout)


def _set_calibration(node, path):
    client = node.create_client(SetParameters, "/robot/imu_bridge/set_parameters")
    value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(path))
    return _call(node, client, SetParameters.Request(parameters=[Parameter(name="calibration_file", value=value)])) \
        .results[0]


def _stamp(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_remapped_bridge_takes_a_new_calibration_live_without_losing_a_frame(node_processes, pty, ros_context,
                                                                              tmp_path):
    first, second, bad = tmp_path / "first.yaml", tmp_path / "second.yaml", tmp_path / "bad.yaml"
    first.write_text(calibration_text(0.5))
    second.write_text(calibration_text(-0.25))
    bad.write_bytes(b"\xff\xfe not a calibration")
    bridge = start_bridge(node_processes, pty, *ROBOT, "-p", f"calibration_file:={first}",
                          "-p", "frame_ids:=['imu1=base_imu']")
    writer = Writer(pty, SCC4, rate_hz=200.0, steady=True)
    topics = {"/imu/data": Imu, "/robot/imu/imu1/data_raw": Imu, "/robot/imu/raw_frame": RawFrame}
    listener = Listener(ros_context, topics, name="robot_estimator")
    try:
        wait_for(lambda: len(listener.get("/imu/data")) > 100, 60, message="calibrated frames on /imu/data",
                 processes=[bridge])
        assert _set_calibration(listener.node, second).successful
        seen = len(listener.get("/imu/data"))
        wait_for(lambda: len(listener.get("/imu/data")) > seen + 100, 60, message="frames after the change")
        # A file that is no calibration is refused by name; the calibration in force stays, the node runs.
        refused = _set_calibration(listener.node, bad)
        assert not refused.successful and str(bad) in refused.reason, refused.reason
        # The service takes the file again (rewritten in place): back to the first calibration's bias.
        second.write_text(calibration_text(0.5))
        answer = _call(listener.node, listener.node.create_client(Trigger, "/robot/imu_bridge/reload_calibration"),
                       Trigger.Request())
        assert answer.success, answer.message
        seen = len(listener.get("/imu/data"))
        wait_for(lambda: len(listener.get("/imu/data")) > seen + 100, 60, message="frames after the reload")
    finally:
        writer.stop()
    assert bridge.alive()

    def last_frame_everywhere():
        # The writer has stopped: the bridge's last frame reached all three streams (counts would not tell: the
        # three subscriptions matched the bridge's publishers at different moments, so their first messages differ).
        lasts = [listener.get(topic) for topic in ("/imu/data", "/robot/imu/imu1/data_raw", "/robot/imu/raw_frame")]
        return all(lasts) and len({_stamp(messages[-1]) for messages in lasts}) == 1
    wait_for(last_frame_everywhere, 30, message="the last frame on every stream")
    listener.close()

    calibrated, raw = listener.get("/imu/data"), listener.get("/robot/imu/imu1/data_raw")
    frames = listener.get("/robot/imu/raw_frame")
    # Every frame once, in order: the unit's counter has no gap and no repeat over the three changes.
    counters = np.array([f.sample_counter for f in frames])
    assert np.all(np.diff(counters) == 1), np.unique(np.diff(counters))
    # One stamp per sample, rising, from the sample clock: never after the frame's receive time (but by
    # microseconds at start-up); their even spacing is proven in src/imu_bridge/test/test_timestamps.py.
    stamps = np.array([_stamp(m) for m in calibrated])
    assert np.all(np.diff(stamps) > 0), np.diff(stamps).min()
    late = max(_stamp(f) - (f.receive_stamp.sec * 1_000_000_000 + f.receive_stamp.nanosec) for f in frames)
    assert late < 100_000, late
    # The calibrated stream has exactly the raw stream's samples from the first one both have (each subscription
    # gets its publisher's messages from its own match on).
    raw_by_stamp = {_stamp(m): m for m in raw}
    both = max(stamps[0], min(raw_by_stamp))
    assert {s for s in stamps if s >= both} == {s for s in raw_by_stamp if s >= both}
    assert len(stamps) == len(set(stamps))
    # REP-145 and SI: orientation unknown (-1), m/s^2 and rad/s, the frame id of the parameter.
    biases = []
    for msg in (m for m in calibrated if _stamp(m) >= both):
        assert msg.orientation_covariance[0] == -1.0 and msg.header.frame_id == "base_imu"
        source = raw_by_stamp[_stamp(msg)]
        a_raw = np.array([source.linear_acceleration.x, source.linear_acceleration.y, source.linear_acceleration.z]) / G
        a_cal = np.array([msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z]) / G
        bias = a_cal - 1.01 * a_raw
        assert np.allclose(bias, bias[0], atol=1e-9)
        biases.append(round(float(bias[0]), 9))
        w_raw = np.array([source.angular_velocity.x, source.angular_velocity.y, source.angular_velocity.z]) / RAD
        w_cal = np.array([msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z]) / RAD
        assert np.allclose(w_cal - 1.01 * w_raw, bias[0], atol=1e-9)
    # Each calibration took over between two frames, in the order given: first, second, first again.
    changes = [b for i, b in enumerate(biases) if i == 0 or b != biases[i - 1]]
    assert changes == [0.5, -0.25, 0.5], changes


def test_sensor_data_qos_and_bad_settings(node_processes, pty, ros_context):
    bridge = start_bridge(node_processes, pty, *ROBOT, "-p", "qos:=sensor_data")
    listener = Listener(ros_context, {}, name="qos_probe")
    try:
        infos = wait_for(lambda: listener.node.get_publishers_info_by_topic("/robot/imu/imu1/data_raw"), 60,
                         message="the bridge's publisher", processes=[bridge])
        assert all(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
    finally:
        listener.close()
    for setting, said in (("qos:=fast", "qos 'fast': allowed reliable, sensor_data"),
                          ("frame_ids:=['imu9=x']", "frame_ids entry 'imu9=x': allowed 'imu=frame_id' with imu one of")):
        refused = start_bridge(node_processes, pty, "-p", setting)
        wait_for(lambda: not refused.alive(), 60, message=f"the bridge to refuse {setting}")
        assert refused.process.returncode == 2 and said in refused.output(), refused.output()


def _scheduling(pid):
    """(policy, rt_priority) of each thread of a process, from /proc (policy 1: SCHED_FIFO)."""
    import pathlib
    out = {}
    for task in pathlib.Path(f"/proc/{pid}/task").iterdir():
        fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        out[int(task.name)] = (int(fields[38]), int(fields[37]))   # stat fields 41 and 40
    return out


def _can_use_sched_fifo():
    """Whether this machine lets this user run a thread under SCHED_FIFO (CAP_SYS_NICE or an rtprio limit):
    asked of a thread of this process that ends right after."""
    import os
    import threading
    allowed = []

    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
            allowed.append(True)
        except OSError:
            allowed.append(False)
    thread = threading.Thread(target=probe)
    thread.start()
    thread.join()
    return allowed[0]


def test_reader_priority_puts_the_reading_thread_alone_under_sched_fifo(node_processes, pty, ros_context):
    # Where the machine refuses SCHED_FIFO to this user, the bridge must say so and read at normal priority.
    allowed = _can_use_sched_fifo()
    bridge = start_bridge(node_processes, pty, *ROBOT, "-p", "reader_priority:=20")
    listener = Listener(ros_context, {"/robot/diagnostics": DiagnosticArray}, name="priority_probe")
    try:
        said = wait_for(lambda: [v["reader_scheduling"] for v in listener.link_values("/robot/diagnostics")], 60,
                        message="the bridge's diagnostics", processes=[bridge])[-1]
    finally:
        listener.close()
    threads = _scheduling(bridge.pid)
    assert threads[bridge.pid] == (0, 0), threads                                  # the node's own: normal
    fifo = sorted(v for v in threads.values() if v[0] == 1)
    if allowed:
        assert said == "SCHED_FIFO 20"
        assert fifo == [(1, 20)], threads                                          # one thread: the reader
    else:
        assert said.startswith("normal (SCHED_FIFO 20 refused: "), said
        assert fifo == [], threads
