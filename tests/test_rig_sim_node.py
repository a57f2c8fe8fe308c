"""The rig_sim executable and the SimulatedRig library: links appear, both ports work, faults change live, and everything is removed at the end."""

import signal
import subprocess
import threading
import time

import numpy as np

import pytest
import serial
import yaml
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from rostest_support import call_until_answered, stop_spinning, wait_for
from rig_sim.rig import RigOptions, SimulatedRig


def ask(port, line):
    port.reset_input_buffer()
    port.write(line.encode() + b"\r")
    reply = port.read_until(b"\r\n")
    return reply[:-2].decode() if reply.endswith(b"\r\n") else None


def start_node(node_processes, tmp_path, **parameters):
    values = {"table_link": str(tmp_path / "table"), "imu_link": str(tmp_path / "imu"),
              "truth_file": str(tmp_path / "truth.yaml"), "seed": 7, **parameters}
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"rig_sim": {"ros__parameters": values}}))
    return node_processes("rig_sim", ["--ros-args", "--params-file", params])


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_node_serves_both_ports_and_removes_its_links_when_stopped(node_processes, tmp_path, stop_signal):
    proc = start_node(node_processes, tmp_path)
    table, imu = tmp_path / "table", tmp_path / "imu"
    wait_for(lambda: (table.exists() and imu.exists()) or not proc.alive(), 60, message="links")
    assert proc.alive(), proc.output()
    with serial.Serial(str(table), 19200, rtscts=True, timeout=0.5) as port:
        assert ask(port, "VE?") == "ESP301 Version 1.1.1 16/01/14"
    with serial.Serial(str(imu), 921600, timeout=0.5) as port:
        data = port.read(3 * 120)
    assert data.count(b"\xff" * 8 + b"SCC4") >= 2
    truth = yaml.safe_load((tmp_path / "truth.yaml").read_text())
    assert truth["seed"] == 7 and set(truth["triads"]) == {"gyro_lo", "gyro_hi", "acc1", "acc2", "acc3", "acc4"}
    proc.process.send_signal(stop_signal)
    try:
        code = proc.process.wait(30)
    except subprocess.TimeoutExpired:
        proc.process.send_signal(signal.SIGUSR1)  # the node dumps its threads' stacks
        wait_for(lambda: "Thread" in proc.output(), 10, message="stack dump")
        pytest.fail(f"rig_sim still running 30 s after {stop_signal!r}:\n{proc.output()[-6000:]}")
    assert code == 0, proc.output()
    assert not table.exists() and not imu.exists() and not table.is_symlink() and not imu.is_symlink()
    final = yaml.safe_load((tmp_path / "truth.yaml").read_text())
    assert final["frames_generated"] > truth["frames_generated"]


def test_bad_error_model_is_reported_and_the_node_keeps_running(node_processes, tmp_path):
    proc = start_node(node_processes, tmp_path, error_model_file=str(tmp_path / "missing.yaml"))
    wait_for(lambda: "simulated rig not started" in proc.output() or not proc.alive(), 60, message="error log")
    assert "missing.yaml" in proc.output() and "cannot read" in proc.output()
    assert proc.alive() and not (tmp_path / "table").exists()


def test_table_fault_changes_while_running(node_processes, tmp_path, ros_context):
    proc = start_node(node_processes, tmp_path)
    table = tmp_path / "table"
    wait_for(lambda: table.exists() or not proc.alive(), 60, message="table link")
    node = Node("rig_sim_fault_probe", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        client = node.create_client(SetParameters, "/rig_sim/set_parameters")
        wait_for(client.service_is_ready, 60, message="/rig_sim/set_parameters")

        def set_fault(mode):
            # Setting one value twice is setting it once: asked again until answered (a client just made).
            value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=mode)
            request = SetParameters.Request(parameters=[Parameter(name="table_fault", value=value)])
            return call_until_answered(client, request, 30).results[0]

        with serial.Serial(str(table), 19200, rtscts=True, timeout=0.5) as port:
            assert set_fault("no_reply").successful
            assert ask(port, "VE?") is None
            refused = set_fault("melt")
            assert not refused.successful and "allowed" in refused.reason
            assert set_fault("").successful
            assert ask(port, "VE?") == "ESP301 Version 1.1.1 16/01/14"
    finally:
        stop_spinning(executor, spinner)
        node.destroy_node()


def test_library_rig_shares_one_clock_and_cleans_up(tmp_path):
    sim = SimulatedRig(RigOptions(table_link=tmp_path / "t", imu_link=tmp_path / "i", seed=3,
                                  latitude_deg=0.0, heading_deg=90.0))
    table_path, imu_path = sim.start()
    try:
        with serial.Serial(table_path, 19200, rtscts=True, timeout=0.5) as port:
            port.write(b"2MO;2VA30;2AC160;2AG160;2PA-90\r")
            wait_for(lambda: ask(port, "2MD?") == "1", 10, message="outer axis at -90")
        # The physics sees the table's own motion: at (0, -90) the unit's -y points up.
        force = sim.unit.true_inputs(np.array([time.monotonic()]))[0][0]
        assert force == pytest.approx([0.0, -1.0, 0.0], abs=1e-12)
    finally:
        sim.stop()
    assert not (tmp_path / "t").exists() and not (tmp_path / "i").exists()


@pytest.mark.parametrize("options, words", [
    ({"mount": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}, "not a rotation"),
    ({"mount": [1, 0, 0]}, "9 numbers"),
    ({"lever_arm_m": (0.1, 0.2)}, "three numbers"),
    ({"internal_rate_hz": 8.0}, "below half the internal rate"),
])
def test_bad_rig_options_are_refused_with_the_reason(options, words):
    with pytest.raises(ValueError) as info:
        SimulatedRig(RigOptions(**options))
    assert words in str(info.value)


def _frame_counters(data, header=b"\xff" * 8 + b"SCC4"):
    """The counters of the whole frames in data (the float32 LE after each header)."""
    found, at = [], data.find(header)
    while at >= 0 and at + len(header) + 4 <= len(data):
        found.append(int(np.frombuffer(data[at + len(header):at + len(header) + 4], "<f4")[0]))
        at = data.find(header, at + len(header))
    return found


def test_a_simulator_that_was_not_scheduled_sends_no_stale_frames(node_processes, tmp_path):
    # A real unit sends each frame at its time whatever its host does. A simulator process held still for
    # longer than MAX_SEND_LAG_S (here SIGSTOP for 2 s, as a machine at load 18 did for seconds) must not then
    # send the frames it owes: their contents would be seconds old, stamped on arrival. It skips them until it
    # has caught up (late_frames), as a lossy link would.
    from rig_sim.sensor_unit import CAUGHT_UP_S, MAX_SEND_LAG_S
    assert MAX_SEND_LAG_S < 1.5
    proc = start_node(node_processes, tmp_path)
    imu, truth_file = tmp_path / "imu", tmp_path / "truth.yaml"
    wait_for(lambda: imu.exists() and truth_file.exists(), 60, message="the sensor link", processes=[proc])
    rate = yaml.safe_load(truth_file.read_text())["firmware"]["frame_rate_hz"]
    reads, stop = [], threading.Event()

    with serial.Serial(str(imu), 921600, timeout=0.05) as port:
        def read():
            while not stop.is_set():
                data = port.read(4096)
                if data:
                    reads.append((time.monotonic(), data))
        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        try:
            wait_for(lambda: len(_frame_counters(b"".join(d for _, d in reads))) >= 2 * rate, 30,
                     message="2 s of frames", processes=[proc])
            proc.process.send_signal(signal.SIGSTOP)
            try:
                time.sleep(2.0)                            # the stimulus: held still for 2 s (no sync here)
            finally:
                proc.process.send_signal(signal.SIGCONT)
                resumed = time.monotonic()
            after = len(reads)
            wait_for(lambda: len(reads) > after + 5, 10, message="frames after the pause", processes=[proc])
        finally:
            stop.set()
            reader.join(5)
    # Each frame's send time as the reads bound it (a frame arrives after it is sent): the earliest arrival.
    counters, arrivals = [], []
    for arrived, data in reads:
        for counter in _frame_counters(data):
            counters.append(counter)
            arrivals.append(arrived)
    counters, arrivals = np.asarray(counters), np.asarray(arrivals)
    split = int(np.argmax(np.diff(counters))) + 1              # the first frame after the largest gap
    skipped = counters[split] - counters[split - 1] - 1
    assert skipped >= 1.0 * rate, f"frames of the pause sent late: largest counter gap {skipped}"
    offset = np.min(arrivals[:split] - counters[:split] / rate)    # not earlier than the true one
    # The first frame sent after the pause is one of the last CAUGHT_UP_S before the process resumed.
    due_at_resume = (resumed - offset) * rate
    assert counters[split] >= due_at_resume - (CAUGHT_UP_S + 0.05) * rate, (counters[split], due_at_resume)
    wait_for(lambda: yaml.safe_load(truth_file.read_text())["faults"]["late_frames"] >= skipped, 10,
             message="the skipped frames counted in the truth file", processes=[proc])
    assert proc.alive()
