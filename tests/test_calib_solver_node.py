"""The calibration/solve service of the real calib_solver node: files written, residuals returned, bad input refused."""

import threading

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from calib_interfaces.srv import Solve
from calib_solver import observations, synthetic
from autocal_core import calibration
from rostest_support import stop_spinning, wait_for, wait_until_answering


@pytest.fixture
def client(ros_context, node_processes):
    proc = node_processes("calib_solver")
    node = Node("solve_probe", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    cli = node.create_client(Solve, "calibration/solve")
    wait_until_answering(node, cli, "/calib_solver", 60, processes=[proc])

    def call(**fields):
        future = cli.call_async(Solve.Request(**fields))
        return wait_for(future.result, 60, message="solve response", processes=[proc])
    yield call, proc
    stop_spinning(executor, thread)
    node.destroy_node()


def _observation_file(tmp_path):
    rng = np.random.default_rng(12)
    accel, gyro = synthetic.Sensor.random(rng), synthetic.Sensor.random(rng)
    obs = synthetic.accel_observations(accel, rng, 2e-4) + synthetic.gyro_observations(gyro, rng, 3e-3, first_step=7)
    return observations.write(tmp_path / "observations.csv", obs), accel, gyro


def test_solve_writes_calibration_constants_and_report(client, tmp_path):
    call, proc = client
    path, accel, gyro = _observation_file(tmp_path)
    response = call(observation_file=str(path), options_yaml="{earth_rate: pairing}", unit_name="SN3",
                    run_id="run-1", procedure_name="six", procedure_hash="ab" * 32)
    assert response.success, response.message
    cal = calibration.load(response.calibration_file)
    assert response.calibration_file == str(tmp_path / "calibration.yaml")
    assert (cal.unit, cal.run, cal.procedure["name"]) == ("SN3", "run-1", "six")
    assert cal.options["outlier_sigma"] == 5.0          # the node's default parameter
    assert np.abs(cal.triads["acc1"].matrix - accel.correction()).max() < 2e-3
    assert open(response.constants_header).read().startswith("#ifndef CAL_CONSTS_H")
    assert "calConsts.h" in open(response.constants_source).read()
    assert "data:image/png;base64," in open(response.report_file).read()
    summary = {r.triad: r for r in response.residuals}
    assert set(summary) == {"acc1", "gyro_lo"} and summary["gyro_lo"].units == "deg/s"
    assert summary["acc1"].observations == 6
    assert np.allclose(summary["acc1"].max_abs_residual, cal.triads["acc1"].fit["max_abs_residual"])


def test_bad_input_is_refused_and_the_node_keeps_serving(client, tmp_path):
    call, proc = client
    bad = tmp_path / "bad.csv"
    bad.write_text("step,kind,triad,ref_x,ref_y,ref_z,raw_x,raw_y,raw_z,samples,duration_s\n"
                   "1,accel,acc1,0,0,1,0,0,oops,10,1\n")
    response = call(observation_file=str(bad))
    assert not response.success and f"{bad}: line 2, column raw_z" in response.message
    few = tmp_path / "few.csv"
    few.write_text("step,kind,triad,ref_x,ref_y,ref_z,raw_x,raw_y,raw_z,samples,duration_s\n"
                   "1,accel,acc1,0,0,1,0,0,1,10,1\n2,accel,acc1,0,0,-1,0,0,-1,10,1\n")
    response = call(observation_file=str(few))
    assert not response.success and "triad acc1: 2 observation(s)" in response.message
    path, _, _ = _observation_file(tmp_path)
    response = call(observation_file=str(path), options_yaml="{method: magic}")
    assert not response.success and "options_yaml.method: 'magic'" in response.message
    response = call(observation_file=str(path), output_file=str(tmp_path / "out" / "cal.yaml"))
    assert response.success and proc.alive()
    assert calibration.load(tmp_path / "out" / "cal.yaml").triads["acc1"].kind == "accel"


def test_sigterm_ends_the_node_cleanly(client):
    call, proc = client
    proc.process.send_signal(__import__("signal").SIGTERM)
    assert proc.process.wait(40) == 0, proc.output()[-2000:]
