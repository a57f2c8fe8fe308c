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

from rostest_support import call_until_answered, wait_for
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
        executor.shutdown()
        node.destroy_node()
        spinner.join(5)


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
