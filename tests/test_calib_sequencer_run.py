"""Whole procedures on the simulated rig through the real nodes and real pseudo-terminals (calib_sequencer's Done-when)."""

import csv
import pathlib
import signal
import time

import numpy as np
import pytest
import yaml
from action_msgs.msg import GoalStatus
from ament_index_python.packages import get_package_share_directory

from autocal.client import RigClient
from rostest_support import wait_for
from test_calib_sequencer_support import RunClient

PROCEDURES = pathlib.Path(get_package_share_directory("calib_sequencer"), "procedures")
LAYOUT = pathlib.Path(get_package_share_directory("autocal_core"), "layouts", "scc4.yaml")
# The simulator's Earth: the short procedure names it, so its automatic references are exact.


class Rig:
    """The simulated rig in this process (its emulators on real ptys) and the four nodes as processes."""

    def __init__(self, tmp_path, node_processes, seed=11, sequencer_args=(), **options):
        from rig_sim.rig import RigOptions, SimulatedRig

        self.tmp = tmp_path
        self.runs = tmp_path / "runs"
        self.sim = SimulatedRig(RigOptions(table_link=tmp_path / "table", imu_link=tmp_path / "imu",
                                           truth_file=tmp_path / "truth.yaml", seed=seed, **options))
        self.sim.start()
        self.processes = []
        try:
            start = node_processes
            self.processes.append(start("imu_bridge", ["--ros-args", "-p", f"port:={tmp_path / 'imu'}",
                                                       "-p", f"layout_file:={LAYOUT}"]))
            self.processes.append(start("rotary_table", ["--ros-args", "-p", f"port:={tmp_path / 'table'}"]))
            self.processes.append(start("calib_solver"))
            self.sequencer = start("calib_sequencer", ["--ros-args", "-p", f"output_root:={self.runs}",
                                                       "-p", f"layout_file:={LAYOUT}", *sequencer_args])
            self.processes.append(self.sequencer)
        except BaseException:
            self.close()
            raise

    def close(self):
        for process in reversed(self.processes):
            process.close()
        self.sim.stop()

    def table_moving(self):
        """The emulator's own view: is any axis moving (no ROS in between)?"""
        return any(bool(self.sim.table.axis_state(axis)[2]) for axis in (1, 2))


@pytest.fixture
def rig_factory(tmp_path, node_processes, ros_context):
    made = []

    def make(**kwargs):
        rig = Rig(tmp_path, node_processes, **kwargs)
        made.append(rig)
        rig.client = RunClient(ros_context)
        made.append(rig.client)
        rig.client.wait_for_server(60)
        wait_for(lambda: rig.client.frames > 10 and rig.client.table_states
                 and rig.client.table_states[-1].connected, 60, message="sensor frames and a connected table")
        return rig

    yield make
    for thing in reversed(made):
        thing.close()


def short_procedure(**changes):
    text = (PROCEDURES / "short.yaml").read_text()
    for old, new in changes.items():
        text = text.replace(old, new)
    return text


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_short_procedure_end_to_end_matches_ground_truth_and_replays_offline_from_a_bag_both_readers_read(
        rig_factory):
    from autocal_core import calibration as calibration_module
    from calib_solver import observations as obs_module
    from calib_solver.recalibrate import recalibrate

    from calib_sequencer import replay

    rig = rig_factory()
    status, result = rig.client.run(240, procedure_yaml=short_procedure(), unit_name="sim1")
    assert status == GoalStatus.STATUS_SUCCEEDED, result.message
    run = pathlib.Path(result.run_directory)
    for name in ("bag/metadata.yaml", "bag/bag_0.mcap", "observations.csv", "calibration.yaml", "calConsts.c",
                 "calConsts.h", "procedure.yaml"):
        assert (run / name).is_file(), name
    assert result.calibration_file == str(run / "calibration.yaml")
    assert {r.triad for r in result.residuals} == {"gyro_lo", "gyro_hi", "acc1", "acc2", "acc3", "acc4"}

    # Feedback for every step, with a live average while averaging.
    steps_seen = {f.step_index for f in rig.client.feedback}
    assert steps_seen == set(range(1, 10)) and all(f.step_count == 9 for f in rig.client.feedback)
    averaging = [f for f in rig.client.feedback if f.state == "averaging" and f.command == "STATIC"]
    assert averaging and "acc1.z" in averaging[-1].live_names
    assert all(f.remaining >= 0 for f in rig.client.feedback)

    # The calibration agrees with the simulator's truth within 3 sigma of its own uncertainties: of the 64
    # independent matrix elements (6 triads x 12, less the rows of gyro_hi's x and z axes, which read gyro_lo's
    # channels and nearly copy its rows) 0.2 lie beyond 3 sigma by chance, so at most 2 may, none beyond 4.5
    # sigma, and the spread of error/sigma must be that of honest sigmas (neither far too small nor too big).
    from autocal_core.layout import load_layout
    from calib_solver.report import shared_axes
    calibration = calibration_module.load(run / "calibration.yaml")
    truth = yaml.safe_load((rig.tmp / "truth.yaml").read_text())["triads"]
    shared = shared_axes(load_layout(LAYOUT))
    z = np.concatenate([((np.asarray(t.matrix) - np.asarray(truth[name]["matrix"]))
                         / np.asarray(t.fit["matrix_sigma"]))[[i for i in range(3) if (name, i) not in shared]]
                        .ravel() for name, t in calibration.triads.items()])
    assert z.size == 64
    assert np.sum(np.abs(z) > 3) <= 2 and np.all(np.abs(z) <= 4.5), np.round(z, 2)
    assert 0.2 < np.mean(z ** 2) < 2.0, np.mean(z ** 2)

    # Offline: the bag gives back the very observations of the run, and the same calibration.
    online = obs_module.read(run / "observations.csv")
    offline = replay.observations_from_bag(run)
    assert [(o.step, o.triad) for o in offline] == [(o.step, o.triad) for o in online]
    for a, b in zip(offline, online):
        np.testing.assert_array_equal(a.raw, b.raw)
        np.testing.assert_array_equal(a.reference, b.reference)
        np.testing.assert_array_equal(a.sem, b.sem)
    again = recalibrate(run, run / "recalibrated")
    for name, triad in calibration.triads.items():
        np.testing.assert_allclose(again.calibration.triads[name].matrix, triad.matrix, rtol=0, atol=1e-12)
    check_bag_with_both_readers(run / "bag", short_procedure())


def test_a_sensor_counter_restart_mid_window_is_reported_and_the_window_taken_again(rig_factory):
    from calib_solver import observations as obs_module
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from calib_sequencer import replay

    rig = rig_factory()
    handle = rig.client.send(procedure_yaml=short_procedure(**{"time: 1, note: \"+z up\"": "time: 3, note: \"+z up\""}),
                             unit_name="sim10")
    wait_for(lambda: any(f.step_index == 3 and f.state == "averaging" for f in rig.client.feedback), 120,
             message="step 3 averaging")
    rig.sim.unit.restart_counter()                  # the unit's firmware counts from 0 again
    from test_calib_sequencer_support import wait_future

    response = wait_future(handle.get_result_async(), 120, "the result")
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.message
    run = pathlib.Path(response.result.run_directory)
    recorded = replay.read_run(run)
    spec = next(w for w in recorded.windows if w["step"] == 3)
    assert spec["counter_epoch"] == 1 and spec["last_counter"] - spec["first_counter"] == 149 and spec["first_counter"] < 150
    # The replay finds the retaken window among repeated counters and gives back the run's observations.
    online = obs_module.read(run / "observations.csv")
    offline = replay.observations_from_bag(run)
    assert [(o.step, o.triad) for o in offline] == [(o.step, o.triad) for o in online]
    for a, b in zip(offline, online):
        np.testing.assert_array_equal(a.raw, b.raw)
    # The sequencer's diagnostics (recorded with the run) report the restart.
    with open(run / "bag" / "bag_0.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        reported = [{v.key: v.value for v in s.values} for _, _, _, m in reader.iter_decoded_messages(
            topics=["/diagnostics"]) for s in m.status if s.name == "calib_sequencer: run"]
    assert any(values.get("counter_restarts") == "1" for values in reported)


def check_bag_with_both_readers(bag, procedure):
    """The run's bag as mcap (mcap_ros2 decoder) and rosbags (AnyReader, custom types from .msg) read it."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from calib_sequencer.recorder import message_definition

    expected = {"/imu/raw_frame", "/table/state", "/joint_states", "/calibration/step_events", "/diagnostics",
                "/imu/imu1/data_raw"}
    with open(bag / "bag_0.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert expected <= topics, topics
        assert any(t.startswith("/imu/temperature/") for t in topics)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert metadata["procedure"]["text"] == procedure and metadata["procedure"]["name"] == "short"
        assert "frame_id: SCC4" in metadata["layout"]["text"]
        assert any(node.endswith("rotary_table") for node in metadata["parameters"])
        events = [(m.event, m.index) for _, ch, _, m in reader.iter_decoded_messages(
            topics=["/calibration/step_events"])]
        assert events == [(kind, i) for i in range(1, 10) for kind in (0, 1)]
        counters = [m.sample_counter for _, _, _, m in reader.iter_decoded_messages(topics=["/imu/raw_frame"])]
        assert counters == sorted(counters) and len(counters) > 500

    store = get_typestore(Stores.ROS2_JAZZY)
    for name in ("calib_interfaces/msg/RawFrame", "calib_interfaces/msg/StepEvent", "calib_interfaces/msg/TableState"):
        store.register(get_types_from_msg(message_definition(name).split("=" * 80)[0], name))
    with AnyReader([bag], default_typestore=store) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert expected <= set(by_topic)
        states = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                  reader.messages(connections=[by_topic["/table/state"]])]
        assert states and all(s.connected for s in states)
        imu = [reader.deserialize(raw, c.msgtype) for c, _, raw in
               reader.messages(connections=[by_topic["/imu/imu1/data_raw"]])]
        assert len(imu) > 100
        total = sum(1 for _ in reader.messages())
        assert total == reader.message_count


def wait_for_step(client, index, command, timeout):
    wait_for(lambda: any(f.step_index >= index and f.command == command for f in client.feedback), timeout,
             message=f"step {index} ({command})")


def assert_stopped_and_kept(rig, result, reason):
    run = pathlib.Path(result.run_directory)
    assert reason in result.message and str(run) in result.message
    wait_for(lambda: not rig.table_moving(), 10, message="the table to stand still")
    from calib_sequencer import replay

    recorded = replay.read_run(run)
    assert recorded.events[-1][0] == 2 and reason in recorded.events[-1][3]   # ABORT, with the reason
    assert len(recorded.frames) > 50
    return run, recorded


def test_cancel_stops_the_table_and_keeps_the_data(rig_factory):
    rig = rig_factory()
    handle = rig.client.send(procedure_file="six_position", unit_name="sim3")
    wait_for_step(rig.client, 3, "ROTATE", 120)
    wait_for(rig.table_moving, 10, message="the rotation")
    handle.cancel_goal_async()
    from test_calib_sequencer_support import wait_future

    response = wait_future(handle.get_result_async(), 60, "the canceled result")
    assert response.status == GoalStatus.STATUS_CANCELED
    run, recorded = assert_stopped_and_kept(rig, response.result, "canceled")
    rows = read_csv(run / "observations.csv")
    assert {r["step"] for r in rows} == {"2"}            # the STATIC before the rotation, kept
    assert [w["step"] for w in recorded.windows] == [2]


def test_time_limit_stops_the_table_mid_rotation(rig_factory):
    from rig_sim.esp301 import Esp301Config

    from rotary_table.limits import Limits

    from calib_sequencer import plan as plan_module
    from calib_sequencer import procedure as procedure_module

    # The controller's home search takes 5 s where the plan allows 0.3 s: the run overruns its limit,
    # which strikes during the last, long rotation.
    rig = rig_factory(esp301=Esp301Config(home_search_s=5.0))
    steps = ("steps:\n  - {command: HOME}\n"
             "  - {command: ROTATE, speed_ia: -10, time: 1}\n"
             "  - {command: ROTATE, speed_oa: 10, time: 1}\n"
             "  - {command: ROTATE, pos_ia: 90, pos_oa: 0, speed_oa: -10, time: 1}\n"
             "  - {command: ROTATE, speed_ia: 10, time: 12}\n")
    planned = plan_module.validate(procedure_module.parse("name: p\ntime_limit: 1000\n" + steps),
                                   Limits())
    limit = round(planned.total_time + 0.5, 1)
    status, result = rig.client.run(120, procedure_yaml=f"name: overrun\ntime_limit: {limit}\n" + steps,
                                    unit_name="sim4")
    assert status == GoalStatus.STATUS_ABORTED
    assert "aborted at step 5" in result.message, result.message
    assert_stopped_and_kept(rig, result, f"time limit {limit:g} s exceeded")
    assert rig.sequencer.alive()


def test_frames_slower_than_the_layout_says_abort_instead_of_averaging_a_stopping_table(rig_factory):
    # The unit streams at 25 Hz while its layout says 50: a rotation's window would outlast the rotation.
    rig = rig_factory(decimation=20)
    procedure = ("name: slow\ntime_limit: 60\nsteps:\n  - {command: HOME}\n"
                 "  - {command: ROTATE, speed_ia: 10, time: 2}\n  - {command: ROTATE, speed_ia: -10, time: 1}\n"
                 "  - {command: ROTATE, speed_oa: 10, time: 1}\n  - {command: ROTATE, speed_oa: -10, time: 1}\n"
                 "  - {command: ROTATE, pos_ia: 90, pos_oa: 0, speed_oa: -10, time: 1}\n")
    status, result = rig.client.run(120, procedure_yaml=procedure, unit_name="sim8")
    assert status == GoalStatus.STATUS_ABORTED
    assert "aborted at step 2" in result.message
    _, recorded = assert_stopped_and_kept(rig, result, "the table left its rate during the averaging window of step 2")
    assert not recorded.windows                       # nothing averaged from the slowing table


def test_a_table_fault_aborts_the_run_with_the_table_stopped(rig_factory):
    rig = rig_factory()
    handle = rig.client.send(procedure_yaml=short_procedure(), unit_name="sim5")
    wait_for_step(rig.client, 4, "ROTATE", 120)
    wait_for(rig.table_moving, 10, message="the rotation")
    controller = rig.sim.table.controller
    with controller.lock:
        controller.push_error(102)                 # AXIS-1 AMPLIFIER FAULT DETECTED, as the controller reports it
    from test_calib_sequencer_support import wait_future

    response = wait_future(handle.get_result_async(), 60, "the aborted result")
    assert response.status == GoalStatus.STATUS_ABORTED
    assert_stopped_and_kept(rig, response.result, "table error")


def test_a_lost_sensor_stream_aborts_the_run_with_the_table_stopped(rig_factory):
    rig = rig_factory()
    handle = rig.client.send(procedure_yaml=short_procedure(), unit_name="sim7")
    wait_for_step(rig.client, 4, "ROTATE", 120)
    wait_for(rig.table_moving, 10, message="the rotation")
    rig.sim.sensor.reconnect(down_s=5.0)          # the unit's port goes away for 5 s (a pulled cable)
    from test_calib_sequencer_support import wait_future

    response = wait_future(handle.get_result_async(), 60, "the aborted result")
    assert response.status == GoalStatus.STATUS_ABORTED
    run, _ = assert_stopped_and_kept(rig, response.result, "sensor stream lost")
    assert [r["step"] for r in read_csv(run / "observations.csv")].count("3") == 4   # the STATICs kept


def test_a_sequencer_killed_mid_run_leaves_a_recoverable_bag(rig_factory):
    from calib_sequencer import replay
    from calib_sequencer.recorder import recover

    rig = rig_factory()
    rig.client.send(procedure_file="six_position", unit_name="sim6")
    wait_for_step(rig.client, 5, "ROTATE", 120)
    runs = list(rig.runs.iterdir())
    assert len(runs) == 1
    killed_at = time.time_ns()
    rig.sequencer.process.send_signal(signal.SIGKILL)
    rig.sequencer.process.wait(10)
    # The sequencer is gone: stop the table ourselves, as `autocal table stop` does (a client just made).
    stopper = RigClient(name="test_stopper")
    try:
        answer = stopper.stop_table(timeout=10.0)
    finally:
        stopper.close()
    assert answer is not None and answer.success, answer
    bag = runs[0] / "bag"
    count = recover(bag)
    assert count > 100
    recorded = replay.read_run(runs[0])
    from mcap.reader import make_reader

    with open(bag / "bag_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        last = max(m.log_time for _, _, m in reader.iter_messages(topics=["/imu/raw_frame"]))
    assert last >= killed_at - 1_000_000_000, (killed_at - last) / 1e9
    assert [e[1] for e in recorded.events if e[0] == 1][:3] == [1, 2, 3]
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == count


def test_sigterm_mid_run_closes_the_bag_and_the_table_stops_by_itself(rig_factory):
    from mcap.reader import make_reader

    rig = rig_factory()
    rig.client.send(procedure_file="six_position", unit_name="sim9")
    wait_for_step(rig.client, 3, "ROTATE", 120)
    wait_for(rig.table_moving, 10, message="the rotation")
    rig.sequencer.process.send_signal(signal.SIGTERM)
    assert rig.sequencer.process.wait(20) == 0
    # Nobody stops the rotation: the table ends it itself, its duration being the window's plus stop_latency.
    wait_for(lambda: not rig.table_moving(), 15, message="the table to stop by itself")
    (run,) = rig.runs.iterdir()
    with open(run / "bag" / "bag_0.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics.message_count > 100      # indexed: no recovery needed
    info = yaml.safe_load((run / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == summary.statistics.message_count
    assert {r["step"] for r in read_csv(run / "observations.csv")} == {"2"}
