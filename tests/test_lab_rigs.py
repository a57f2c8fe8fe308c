"""Two simulated rigs at once in one ROS domain (--rig): neither sees the other's data, both land in one store,
one console lists both and shows each."""

import json
import re
import urllib.error
import urllib.request

import numpy as np
import yaml
from mcap.reader import make_reader

from autocal_core import calibration as calibration_file
from autocal_core.recording import RAW_FRAME_TOPIC, read_run
from rostest_support import ROOT, Command, run_directory

SHORT = ROOT / "src" / "calib_sequencer" / "procedures" / "short.yaml"


def _z_scores(run):
    """error / sigma of the correction matrix's elements, each physical estimate once: the rows of gyro_hi's x
    and z axes (gyro_lo's channels, calib_solver.report.shared_axes) are left out, 64 of the 72 elements."""
    from autocal_core.layout import load_layout
    from calib_solver.report import shared_axes
    calibration = calibration_file.load(run / "calibration.yaml")
    data = yaml.safe_load((run / "sim_truth.yaml").read_text())
    truth, shared = data["triads"], shared_axes(load_layout(data["layout"]))
    return np.concatenate([((np.asarray(t.matrix) - np.asarray(truth[name]["matrix"]))
                            / np.asarray(t.fit["matrix_sigma"]))[[i for i in range(3) if (name, i) not in shared]]
                           .ravel() for name, t in calibration.triads.items()])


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
        assert z.size == 64 and np.sum(np.abs(z) > 3) <= 2 and np.all(np.abs(z) <= 4.5), np.round(z, 2)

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


def _api(url, method="GET", body=None):
    """(status, JSON answer) of one call of the console's API, as one script client."""
    data = None if body is None else json.dumps(body).encode()
    headers = {"X-Console-Client": "lab-test", **({"Content-Type": "application/json"} if body is not None else {})}
    try:
        with urllib.request.urlopen(urllib.request.Request(url, data=data, method=method, headers=headers),
                                    timeout=10) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def test_the_console_lists_the_rigs_it_sees_and_shows_each_without_crosstalk(tmp_path):
    from rostest_support import wait_for
    rigs = {name: Command("up", "--sim", "--rig", name, cwd=tmp_path) for name in ("rig_a", "rig_b")}
    console = Command("console", "--attach", "--rig", "rig_a", "--http-port", 0, "--out", tmp_path / "runs",
                      cwd=tmp_path)
    try:
        url = wait_for(lambda: re.search(r"operator console at (http://\S+/)", console.text), 120,
                       message="the console's URL", interval=0.1).group(1)

        def listed():
            status, answer = _api(url + "api/rigs")
            return status == 200 and {r["name"]: r["nodes"] for r in answer["rigs"] if r["seen"]} == {
                "rig_a": ["imu_bridge", "rotary_table"], "rig_b": ["imu_bridge", "rotary_table"]} and answer
        answer = wait_for(listed, 120, message="both rigs listed", interval=0.2)
        assert answer["shown"] == "rig_a"     # at first, its own namespace's

        def state(rig, ready=lambda s: True):
            status, s = _api(url + "api/state")
            return (status == 200 and s["rig"] == {"name": rig, "namespace": f"/{rig}"} and s["table"]
                    and s["link"]["frames"] > 20 and s["limits"] and ready(s) and s)

        # rig_a: homed, then turning; rig_b stays where it started (not homed, at rest).
        wait_for(lambda: state("rig_a"), 60, message="rig_a's state")
        assert _api(url + "api/table/home", "POST", {"rig": "rig_a"})[0] == 200
        wait_for(lambda: state("rig_a", lambda s: s["table"]["homed"] and not s["table"]["moving"]), 60,
                 message="rig_a homed")
        status, answer = _api(url + "api/table/rotate", "POST", {"rate_ia": 10, "rate_oa": 0, "time": 0, "rig": "rig_a"})
        assert status == 200 and answer["rig"] == "rig_a", answer
        wait_for(lambda: state("rig_a", lambda s: s["table"]["inner"]["moving"]), 30, message="rig_a turning")

        status, answer = _api(url + "api/rigs/shown", "POST", {"rig": "rig_b"})
        assert status == 200 and answer["shown"] == "rig_b", answer
        # rig_b's own state: standing, not homed, its frames only (one unit's rate, as its bridge counts it).
        b = wait_for(lambda: state("rig_b", lambda s: s["link"]["frame_rate_hz"] > 0 and s["table"]["homed"] is not None
                                   and "frame_rate_hz" in s["link"]["bridge"]), 60, message="rig_b's state")
        assert not b["table"]["moving"] and b["table"]["homed"] is False and b["table"]["inner"]["position"] == 0, b
        bridge_rate = float(b["link"]["bridge"]["frame_rate_hz"])
        assert abs(b["link"]["frame_rate_hz"] - bridge_rate) <= 0.3 * bridge_rate, b["link"]
        # A page's action for the rig it showed is refused once the console shows another one.
        status, answer = _api(url + "api/table/rotate", "POST", {"rate_ia": 5, "rate_oa": 0, "time": 0, "rig": "rig_a"})
        assert (status, answer["error"]) == (409, "rig_changed"), answer
        assert _api(url + "api/stop", "POST", {"rig": "rig_x"})[1]["error"] == "no_rig"
        # STOP addresses the rig shown, and says which: rig_a turns on.
        status, answer = _api(url + "api/stop", "POST", {})
        assert status == 200 and answer["success"] and answer["rig"] == "rig_b", answer

        assert _api(url + "api/rigs/shown", "POST", {"rig": "rig_a"})[0] == 200
        a = wait_for(lambda: state("rig_a", lambda s: s["table"]["homed"] is not None), 60, message="rig_a again")
        assert a["table"]["inner"]["moving"] and abs(a["table"]["inner"]["rate"] - 10) < 0.5, a["table"]
        status, answer = _api(url + "api/stop", "POST", {"rig": "rig_a"})
        assert status == 200 and answer["rig"] == "rig_a", answer
        wait_for(lambda: state("rig_a", lambda s: not s["table"]["moving"]), 30, message="rig_a stopped")
    finally:
        for cmd in (console, *rigs.values()):
            cmd.interrupt()
