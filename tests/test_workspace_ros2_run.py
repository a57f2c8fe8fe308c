"""Every node executable runs exactly as `ros2 run PKG EXE --ros-args --params-file F` would, and the file's parameters take effect."""

import pytest
import yaml
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import parameter_value_to_python

from rostest_support import ROOT, call_until_answered, executable, wait_for

# package -> the parameters the test's file sets (values unlike the defaults), for a node named after it.
PARAMETERS = {
    "imu_bridge": lambda tmp: {"port": str(tmp / "no-such-imu-port"), "baud": 921600},
    "rotary_table": lambda tmp: {"port": str(tmp / "no-such-table-port"), "poll_period_s": 0.25},
    "calib_sequencer": lambda tmp: {"output_root": str(tmp / "runs")},
    "calib_solver": lambda tmp: {"outlier_sigma": 7.5},
    "rig_sim": lambda tmp: {"table_link": str(tmp / "table"), "imu_link": str(tmp / "imu"), "seed": 4242},
}


@pytest.fixture
def probe(spinning_node):
    return spinning_node


@pytest.mark.parametrize("package", sorted(PARAMETERS))
def test_executable_takes_its_parameter_file(package, tmp_path, node_processes, probe):
    path = executable(package)
    assert path.parent.name == package and path.parent.parent.name == "lib"
    values = PARAMETERS[package](tmp_path)
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump({package: {"ros__parameters": values}}))
    proc = node_processes(package, ["--ros-args", "--params-file", params_file])

    client = probe.create_client(GetParameters, f"/{package}/get_parameters")
    wait_for(lambda: client.service_is_ready(), 60, message=f"/{package}/get_parameters", processes=[proc])
    response = call_until_answered(client, GetParameters.Request(names=list(values)), 30, processes=[proc])
    got = dict(zip(values, (parameter_value_to_python(v) for v in response.values)))
    assert got == values, proc.output()[-2000:]
    assert proc.alive(), proc.output()[-2000:]


def flatten(mapping, prefix=""):
    """ROS 2 parameter names of a nested ros__parameters mapping (`table.max_speed`)."""
    flat = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


@pytest.mark.parametrize("package", sorted(PARAMETERS))
def test_rig_file_sets_only_parameters_the_node_declares(package, tmp_path, node_processes, probe):
    """Every entry of the rig's one parameter file is a declared parameter of its node and takes effect."""
    rig_file = ROOT / "src" / "autocal" / "config" / "rig.yaml"
    section = flatten(yaml.safe_load(rig_file.read_text())[package]["ros__parameters"])
    # Serial ports and links of this machine replace the rig's (nothing is plugged in here).
    overrides = PARAMETERS[package](tmp_path)
    args = ["--ros-args", "--params-file", rig_file]
    for name in ("port", "table_link", "imu_link", "output_root"):
        if name in overrides:
            args += ["-p", f"{name}:={overrides[name]}"]
            section[name] = overrides[name]
    proc = node_processes(package, args)
    client = probe.create_client(GetParameters, f"/{package}/get_parameters")
    wait_for(lambda: client.service_is_ready(), 60, message=f"/{package}/get_parameters", processes=[proc])
    response = call_until_answered(client, GetParameters.Request(names=list(section)), 30, processes=[proc])
    got = {name: parameter_value_to_python(v) for name, v in zip(section, response.values)}
    undeclared = sorted(name for name, value in got.items() if value is None)
    assert not undeclared, f"{rig_file}: {package}: not parameters of the node: {undeclared}"
    assert got == section


# package -> (old name, new name, a value unlike the default): renamed to the unit-suffix convention.
RENAMED = {
    "imu_bridge": ("accel_noise", "accel_noise_g", 0.011),
    "calib_solver": ("latitude", "latitude_deg", 12.5),
    "calib_sequencer": ("settle_time", "settle_time_s", 0.7),
    "rotary_table": ("poll_period", "poll_period_s", 0.25),
}


@pytest.mark.parametrize("package", sorted(RENAMED))
def test_an_old_parameter_name_is_read_for_one_release_with_a_warning(package, tmp_path, node_processes, probe):
    old, new, value = RENAMED[package]
    values = {**PARAMETERS[package](tmp_path), old: value}
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump({package: {"ros__parameters": values}}))
    proc = node_processes(package, ["--ros-args", "--params-file", params_file])
    client = probe.create_client(GetParameters, f"/{package}/get_parameters")
    wait_for(lambda: client.service_is_ready(), 60, message=f"/{package}/get_parameters", processes=[proc])
    response = call_until_answered(client, GetParameters.Request(names=[new]), 30, processes=[proc])
    assert parameter_value_to_python(response.values[0]) == value
    wait_for(lambda: f"parameter {old} is renamed {new}" in proc.output(), 10, message="the warning",
             processes=[proc])
