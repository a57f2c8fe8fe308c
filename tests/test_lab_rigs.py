"""Two simulated rigs calibrating at once in one ROS domain (--rig): neither sees the other's data, both land in one store."""

import numpy as np
import yaml
from mcap.reader import make_reader

from autocal_core import calibration as calibration_file
from autocal_core.recording import RAW_FRAME_TOPIC, read_run
from rostest_support import ROOT, Command, run_directory

SHORT = ROOT / "src" / "calib_sequencer" / "procedures" / "short.yaml"


def _z_scores(run):
    calibration = calibration_file.load(run / "calibration.yaml")
    truth = yaml.safe_load((run / "sim_truth.yaml").read_text())["triads"]
    return np.concatenate([((np.asarray(t.matrix) - np.asarray(truth[name]["matrix"]))
                            / np.asarray(t.fit["matrix_sigma"])).ravel() for name, t in calibration.triads.items()])


def test_two_rigs_in_one_domain_calibrate_at_once_without_crosstalk(tmp_path, pg_url):
    # Both in this test's ROS domain (rostest_support's environment), each under its own namespace,
    # both writing to one PostgreSQL store (a fresh database: both commands create its tables at once).
    rigs = {name: Command("calibrate", "--sim", "--rig", name, "--procedure", SHORT, "--seed", seed,
                          "--out", tmp_path / name, "--unit", f"unit_{name}", "--store", pg_url, cwd=tmp_path)
            for name, seed in (("rig_a", 3), ("rig_b", 4))}
    try:
        codes = {name: cmd.wait(900) for name, cmd in rigs.items()}
    finally:
        for cmd in rigs.values():
            cmd.kill()
    for name, cmd in rigs.items():
        assert codes[name] == 0, cmd.text

    for name, cmd in rigs.items():
        run = run_directory(cmd.text)
        assert run.parent == tmp_path / name
        with open(run / "bag" / "bag_0.mcap", "rb") as stream:
            summary = make_reader(stream).get_summary()
        topics = {channel.topic for channel in summary.channels.values()}
        # Every stream of the rig, and nothing of the other one.
        assert f"/{name}{RAW_FRAME_TOPIC}" in topics and f"/{name}/table/state" in topics, topics
        assert all(topic.startswith(f"/{name}/") for topic in topics), topics
        # One sensor unit's counter, rising: the other rig's unit counts on its own, started at another
        # time, so its frames among these would step the counter back.
        counters = np.asarray(read_run(run).counters, dtype=np.int64)
        assert counters.size > 1000 and np.all(np.diff(counters) > 0), np.unique(np.diff(counters))
        # The run's parameters are its own rig's nodes only.
        with open(run / "bag" / "bag_0.mcap", "rb") as stream:
            metadata = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
        assert metadata["parameters"] and all(node.startswith(f"/{name}/") for node in metadata["parameters"])
        assert f"/{name}/rotary_table" in metadata["parameters"]
        # Its calibration is that of its own simulated unit (its seed): the truth rule of the suite.
        z = _z_scores(run)
        assert z.size == 72 and np.sum(np.abs(z) > 3) <= 2 and np.all(np.abs(z) <= 4.5), np.round(z, 2)

    # One store, both calibrations, each under its unit with its rig's name and its own run.
    from autocal_store.store import Store
    with Store(pg_url) as store:
        assert sorted(name for name, _, _ in store.units()) == ["unit_rig_a", "unit_rig_b"]
        for name, cmd in rigs.items():
            records = store.records(f"unit_{name}")
            assert len(records) == 1, records
            assert records[0].rig.startswith(f"{name}: simulated rig"), records[0].rig
            assert records[0].run == run_directory(cmd.text).name


def test_the_console_of_a_rig_lives_in_its_namespace(ros_context, tmp_path):
    from rclpy.node import Node

    from rostest_support import wait_for
    console = Command("console", "--attach", "--rig", "rig_c", "--http-port", 0, "--out", tmp_path / "runs",
                      cwd=tmp_path)
    probe = Node("rig_probe", context=ros_context)
    try:
        wait_for(lambda: "operator console at" in console.text, 120, message="the console's URL",
                 interval=0.1)
        wait_for(lambda: ("operator_console", "/rig_c") in probe.get_node_names_and_namespaces(), 60,
                 message="the console node in /rig_c")
        # It reads and commands that rig only: /rig_c/table/state, /rig_c/imu/raw_frame, /rig_c/table/stop.
        topics = wait_for(lambda: {t for t, _ in probe.get_subscriber_names_and_types_by_node(
            "operator_console", "/rig_c")} >= {"/rig_c/table/state", "/rig_c/imu/raw_frame", "/rig_c/diagnostics"}
            and probe.get_subscriber_names_and_types_by_node("operator_console", "/rig_c"), 60,
            message="the console's subscriptions")
        assert not any(t in ("/table/state", "/imu/raw_frame") for t, _ in topics), topics
        clients = {s for s, _ in probe.get_client_names_and_types_by_node("operator_console", "/rig_c")}
        assert "/rig_c/table/stop" in clients, clients
    finally:
        probe.destroy_node()
        console.kill()
