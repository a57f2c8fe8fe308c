"""The rotary_table node against the ESP301 emulator: every action, cancel, pre-emption, stop, limits, state."""

import math
import pathlib
import signal
import threading
import time
import traceback

import pytest

from rostest_support import wait_for

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / "src" / "rotary_table" / "config" / "rotary_table.yaml"
SUCCEEDED, CANCELED, ABORTED = 4, 5, 6
REJECTED, PREEMPTED, STOPPED, TIMED_OUT, NOT_HOMED, CABLE_WRAP = -10, -11, -12, -13, -15, -16


class TableClient:
    """A test node with the table's action clients, stop client and state subscriptions, spun in a thread."""

    def __init__(self, context):
        from calib_interfaces.action import Home, MoveTo, Rotate
        from calib_interfaces.msg import TableState
        from diagnostic_msgs.msg import DiagnosticArray
        from autocal_core.actions import SafeActionClient
        from autocal_core.executors import ThreadedExecutor
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        self.types = {"home": Home, "move_to": MoveTo, "rotate": Rotate}
        self.node = Node(f"table_client_{id(self)}", context=context)
        self.clients = {kind: SafeActionClient(self.node, t, f"table/{kind}") for kind, t in self.types.items()}
        self.stop_client = self.node.create_client(Trigger, "table/stop")
        self.states, self.joints, self.diagnostics = [], [], []
        self.node.create_subscription(TableState, "table/state", self.states.append, 50)
        self.node.create_subscription(JointState, "joint_states", self.joints.append, 50)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 50)
        self.feedback = {}
        self.executor = ThreadedExecutor(num_threads=4, context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def wait_ready(self, timeout=30.0):
        for client in self.clients.values():
            assert client.wait_for_server(timeout_sec=timeout)
        assert self.stop_client.wait_for_service(timeout_sec=timeout)
        wait_for(lambda: self.states and self.states[-1].connected, timeout, message="table connected")

    def send(self, kind, timeout=10.0, **fields):
        goal = self.types[kind].Goal(**fields)
        log = []
        future = self.clients[kind].send_goal_async(goal, feedback_callback=lambda m: log.append(m.feedback))
        handle = wait_for(lambda: future.done() and future.result(), timeout, message=f"{kind} accepted")
        assert handle.accepted
        self.feedback[bytes(handle.goal_id.uuid)] = log
        handle.result_future = handle.get_result_async()
        return handle

    def result(self, handle, timeout=30.0):
        response = wait_for(lambda: handle.result_future.done() and handle.result_future.result(), timeout,
                            message="goal result")
        return response.status, response.result

    def run(self, kind, timeout=60.0, **fields):
        return self.result(self.send(kind, **fields), timeout)

    def feedback_of(self, handle):
        return self.feedback[bytes(handle.goal_id.uuid)]

    def cancel(self, handle, timeout=10.0):
        future = handle.cancel_goal_async()
        wait_for(future.done, timeout, message="cancel answered")

    def stop(self, timeout=10.0):
        from std_srvs.srv import Trigger

        future = self.stop_client.call_async(Trigger.Request())
        return wait_for(lambda: future.done() and future.result(), timeout, interval=0.001, message="stop answered")

    def close(self):
        # The spin thread must have left the executor before the node goes: destroying a node under a
        # spinning executor can deadlock rclpy.
        self.executor.shutdown(timeout_sec=5.0)
        self.thread.join(10.0)
        if self.thread.is_alive():
            raise RuntimeError("the test client's executor did not stop spinning")
        # destroy_node leaves action clients' endpoints in the graph: they would count as goal senders.
        for client in self.clients.values():
            client.destroy()
        self.node.destroy_node()


def start_table(node_processes, emulator, *params, namespace=None):
    args = ["--ros-args", "--params-file", str(CONFIG), "-p", f"port:={emulator.path}", "-p", "baud:=19200",
            "-p", "poll_period_s:=0.05", "-p", "read_timeout_s:=1.0", "-p", "reconnect_period_s:=0.3"]
    for p in params:
        args += ["-p", p]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    return node_processes("rotary_table", args)


@pytest.fixture
def emulator(tmp_path):
    from rig_sim.esp301_server import Esp301Emulator

    emu = Esp301Emulator(link_path=tmp_path / "esp301")
    emu.start()
    yield emu
    emu.stop()
    assert_served_throughout(emu)


def assert_served_throughout(emulator):
    """The emulator's serving thread never ended on an error (the node would have seen silence)."""
    if emulator.error is not None:
        raise AssertionError("the ESP301 emulator stopped serving: "
                             + "".join(traceback.format_exception(emulator.error)))


@pytest.fixture
def table(ros_context, node_processes, emulator):
    """(client, emulator, node process): the node on the emulator, connected, homed."""
    proc = start_table(node_processes, emulator)
    client = TableClient(ros_context)
    try:
        client.wait_ready()
        status, result = client.run("home")
        assert status == SUCCEEDED, result.message
        yield client, emulator, proc
    finally:
        client.close()
        proc.close()


def standing(emulator, *axes):
    return all(not emulator.axis_state(a)[2] for a in axes or (1, 2))


def sent(emulator, since=0.0):
    return [c for t, c in emulator.commands if t >= since]


def test_home_move_to_and_state(table):
    client, emu, proc = table
    assert emu.axis_state(1)[0] == 0.0 and emu.axis_state(2)[0] == 0.0
    t0 = time.monotonic()
    handle = client.send("move_to", inner_angle=90.0, outer_angle=-45.5, speed=20.0)
    status, result = client.result(handle)
    assert status == SUCCEEDED and result.success, result.message
    assert result.inner_position == pytest.approx(90.0, abs=0.01)
    assert result.outer_position == pytest.approx(-45.5, abs=0.01)
    assert emu.axis_state(1)[0] == pytest.approx(90.0, abs=1e-3)
    commands = sent(emu, t0)
    assert "1VA20" in commands and "2VA20" in commands and "1PA90" in commands and "2PA-45.5" in commands
    # Feedback at the poll rate while moving: a 4.5 s move at 20 deg/s gives dozens of messages.
    fb = client.feedback_of(handle)
    assert len(fb) > 20 and max(abs(f.inner_velocity) for f in fb) == pytest.approx(20.0, abs=0.5)
    # Speed 0 means the travel speed (30 deg/s).
    t1 = time.monotonic()
    status, result = client.run("move_to", inner_angle=0.0, outer_angle=0.0, speed=0.0)
    assert status == SUCCEEDED, result.message
    assert "1VA30" in sent(emu, t1)
    # State and joint states follow the controller; joints in radians.
    state = wait_for(lambda: client.states[-1] if client.states[-1].active_goal == "" else None, 5)
    assert state.connected and state.motors_on and not state.inner_moving and state.active_goal == ""
    client.send("move_to", inner_angle=30.0, outer_angle=10.0)
    wait_for(lambda: client.states[-1].active_goal == "move_to" and client.states[-1].inner_moving, 5)
    joint = wait_for(lambda: client.joints[-1] if client.joints[-1].position[0] > math.radians(29.99) else None,
                     10, message="joint states at the target")
    assert list(joint.name) == ["inner_axis", "outer_axis"]
    assert joint.position[1] == pytest.approx(math.radians(10.0), abs=1e-4)
    diag = wait_for(lambda: client.diagnostics and client.diagnostics[-1], 5)
    values = {kv.key: kv.value for kv in diag.status[0].values}
    assert values["connected"] == "True" and values["homed"] == "True"
    assert values["version"].startswith("ESP301")


def test_rotate_for_a_duration(table):
    client, emu, _ = table
    t0 = time.monotonic()
    handle = client.send("rotate", inner_rate=10.0, outer_rate=-5.0, duration=1.0)
    status, result = client.result(handle)
    assert status == SUCCEEDED, result.message
    fb = client.feedback_of(handle)
    steady = [f for f in fb if f.steady]
    assert steady and all(f.inner_velocity == pytest.approx(10.0, abs=0.1) for f in steady)
    assert all(f.outer_velocity == pytest.approx(-5.0, abs=0.1) for f in steady)
    # Held about a second once steady, then stopped: told by the angle turned at the rate between the first and
    # the last steady poll (a count of polls times their period is not: a loaded machine polls less often;
    # 6 polls in that second were seen once).
    held = (steady[-1].inner_position - steady[0].inner_position) / 10.0
    assert 0.7 <= held <= 2.5, held
    assert standing(emu)
    commands = sent(emu, t0)
    assert "1MV+" in commands and "2PA-359.999" in commands  # the outer axis' backstop at the wrap
    assert commands.index("1ST") > commands.index("1MV+")


def test_rotate_until_cancelled(table):
    client, emu, _ = table
    handle = client.send("rotate", inner_rate=-20.0, outer_rate=0.0, duration=0.0)
    wait_for(lambda: any(f.steady for f in client.feedback_of(handle)), 10, message="steady")
    assert emu.axis_state(1)[1] == pytest.approx(-20.0)
    t_cancel = time.monotonic()
    client.cancel(handle)
    status, result = client.result(handle)
    assert status == CANCELED
    # The goal ended only once the axes stood: the stop was on the wire before, and they stand now.
    assert standing(emu)
    assert "1ST" in sent(emu, t_cancel)
    assert not result.success


def test_preemption_stops_and_aborts_the_old_goal(table):
    client, emu, _ = table
    old = client.send("rotate", inner_rate=15.0, outer_rate=0.0, duration=0.0)
    wait_for(lambda: any(f.steady for f in client.feedback_of(old)), 10, message="steady")
    t_new = time.monotonic()
    new = client.send("move_to", inner_angle=0.0, outer_angle=20.0)
    status, result = client.result(old)
    assert status == ABORTED and result.error_code == PREEMPTED, result.message
    status, result = client.result(new)
    assert status == SUCCEEDED, result.message
    commands = sent(emu, t_new)
    # The old goal's ST came before the new goal's first motion command.
    assert commands.index("1ST") < commands.index("2PA20")
    assert emu.axis_state(2)[0] == pytest.approx(20.0, abs=1e-3)


def test_stop_service_during_motion(table):
    client, emu, _ = table
    handle = client.send("rotate", inner_rate=30.0, outer_rate=20.0, duration=0.0)
    wait_for(lambda: any(f.steady for f in client.feedback_of(handle)), 10, message="steady")
    t_stop = time.monotonic()
    response = client.stop()
    assert response.success, response.message
    # The answer may overtake the emulator's reading of AB off the pty: wait for it on the wire.
    ab = wait_for(lambda: [t for t, c in emu.commands if c == "AB" and t >= t_stop], 5, message="AB on the wire")
    assert ab[0] - t_stop < 0.5
    status, result = client.result(handle)
    assert status == ABORTED and result.error_code == STOPPED
    assert standing(emu)
    # The state counts the stop: a run in progress ends on it (calib_sequencer).
    wait_for(lambda: client.states and client.states[-1].stop_count == 1, 5, message="stop_count 1 in table/state")
    # The table takes goals again after the stop.
    status, result = client.run("move_to", inner_angle=0.0, outer_angle=0.0)
    assert status == SUCCEEDED, result.message


def test_a_goal_that_names_an_older_stop_count_ends_without_moving(table):
    # A run's goals carry the stop count the run began with (calib_sequencer): a STOP between two of them ends
    # the next one before anything reaches the axes, even when the sender has not seen the count change yet.
    client, emu, _ = table
    status, result = client.run("move_to", inner_angle=10.0, outer_angle=0.0)
    assert status == SUCCEEDED, result.message
    before = client.states[-1].stop_count
    assert client.stop().success
    t_goal = time.monotonic()
    status, result = client.run("move_to", inner_angle=0.0, outer_angle=0.0, stop_count=before)
    assert status == ABORTED and result.error_code == STOPPED, result.message
    # Nothing but the poll's queries: no motor on, no motion command.
    commands = [c for c in sent(emu, t_goal) if not c.endswith("?")]
    assert not [c for c in commands if any(m in c for m in ("PA", "PR", "MV", "MO"))], commands
    assert emu.axis_state(1)[0] == pytest.approx(10.0, abs=1e-3)
    # The count the table has now (or -1, the default: not checked) moves it.
    status, result = client.run("move_to", inner_angle=0.0, outer_angle=0.0, stop_count=before + 1)
    assert status == SUCCEEDED, result.message
    status, result = client.run("move_to", inner_angle=5.0, outer_angle=0.0)
    assert status == SUCCEEDED, result.message


@pytest.mark.parametrize("kind, fields, limit", [
    ("move_to", dict(inner_angle=181.0, outer_angle=0.0), "inner_min/inner_max"),
    ("move_to", dict(inner_angle=0.0, outer_angle=-180.5), "outer_min/outer_max"),
    ("move_to", dict(inner_angle=0.0, outer_angle=0.0, speed=40.5), "max_speed"),
    ("move_to", dict(inner_angle=0.0, outer_angle=0.0, speed=0.05), "min_speed"),
    ("move_to", dict(inner_angle=math.nan, outer_angle=0.0), "inner_min/inner_max"),
    ("rotate", dict(inner_rate=41.0, outer_rate=0.0, duration=1.0), "max_speed"),
    ("rotate", dict(inner_rate=0.0, outer_rate=-40.01, duration=1.0), "max_speed"),
    ("rotate", dict(inner_rate=0.05, outer_rate=0.0, duration=1.0), "min_speed"),
    ("rotate", dict(inner_rate=0.0, outer_rate=0.0, duration=1.0), "min_speed"),
    ("rotate", dict(inner_rate=10.0, outer_rate=0.0, duration=-1.0), "duration"),
    ("rotate", dict(inner_rate=0.0, outer_rate=10.0, duration=36.0), "cable_wrap"),
    ("rotate", dict(inner_rate=0.0, outer_rate=-40.0, duration=8.9), "cable_wrap"),
])
def test_limit_rejections_name_the_limit_and_send_nothing(table, kind, fields, limit):
    client, emu, _ = table
    before = len(emu.commands)
    status, result = client.run(kind, **fields)
    assert status == ABORTED and result.error_code == REJECTED
    assert result.message.startswith("rejected:") and f"(limit {limit})" in result.message, result.message
    motion = [c for c in emu.commands[before:] if c[1:3] in ("PA", "PR", "MV", "VA", "OR", "MO", "AC", "AG")]
    assert motion == []


def test_rejected_goal_does_not_disturb_the_running_one(table):
    client, emu, _ = table
    running = client.send("rotate", inner_rate=5.0, outer_rate=0.0, duration=1.5)
    wait_for(lambda: any(f.steady for f in client.feedback_of(running)), 10, message="steady")
    status, result = client.run("move_to", inner_angle=500.0, outer_angle=0.0)
    assert status == ABORTED and result.error_code == REJECTED
    status, result = client.result(running)
    assert status == SUCCEEDED, result.message


def test_outer_rotation_until_cancelled_ends_at_the_wrap(table):
    client, emu, _ = table
    status, result = client.run("move_to", inner_angle=0.0, outer_angle=170.0, speed=40.0)
    assert status == SUCCEEDED
    handle = client.send("rotate", inner_rate=0.0, outer_rate=40.0, duration=0.0)
    status, result = client.result(handle, timeout=30)
    assert status == ABORTED and result.error_code == CABLE_WRAP, result.message
    low, high = emu.axis_extremes(2)
    assert high <= 360.0 and high > 355.0
    assert standing(emu)
    # From the end of the wrap only the way back is open.
    status, result = client.run("rotate", inner_rate=0.0, outer_rate=1.0, duration=0.5)
    assert status == ABORTED and result.error_code == REJECTED and "cable_wrap" in result.message
    status, result = client.run("rotate", inner_rate=0.0, outer_rate=-10.0, duration=0.5)
    assert status == SUCCEEDED, result.message


def test_goals_need_a_home_first(ros_context, node_processes, emulator):
    proc = start_table(node_processes, emulator)
    client = TableClient(ros_context)
    try:
        client.wait_ready()
        status, result = client.run("move_to", inner_angle=1.0, outer_angle=1.0)
        assert status == ABORTED and result.error_code == NOT_HOMED, result.message
        assert not [c for _, c in emulator.commands if c[1:3] == "PA"]
        status, result = client.run("home")
        assert status == SUCCEEDED
        status, result = client.run("move_to", inner_angle=1.0, outer_angle=1.0)
        assert status == SUCCEEDED
    finally:
        client.close()
        proc.close()


def test_home_unwinds_the_inner_axis_the_short_way(table):
    client, emu, _ = table
    handle = client.send("rotate", inner_rate=40.0, outer_rate=0.0, duration=7.0)
    status, result = client.result(handle, timeout=30)
    assert status == SUCCEEDED, result.message
    turned = emu.axis_state(1)[0]
    assert turned > 280.0
    t0 = time.monotonic()
    status, result = client.run("home")
    assert status == SUCCEEDED
    # The inner position was folded into (-180, 180] before the search: no full unwinding.
    folded = turned - 360.0 * math.ceil((turned - 180.0) / 360.0)
    assert f"1DH{folded:.4f}".rstrip("0").rstrip(".") in sent(emu, t0)
    assert time.monotonic() - t0 < 8.0, "\n".join(str(x) for x in [(round(t - t0, 3), c) for t, c in emu.commands if t >= t0 and c[1:] not in ("TP", "TV", "MD?", "MO?") and c != "TB?"])


MOTION = ("PA", "PR", "MV", "OR", "MO")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_shutdown_during_a_goal_sends_ab(ros_context, node_processes, emulator, sig):
    """SIGINT, SIGTERM (also what a parent-death signal delivers): AB on the wire, nothing moves after it."""
    proc = start_table(node_processes, emulator)
    client = TableClient(ros_context)
    try:
        client.wait_ready()
        assert client.run("home")[0] == SUCCEEDED
        handle = client.send("rotate", inner_rate=10.0, outer_rate=-5.0, duration=0.0)
        wait_for(lambda: any(f.steady for f in client.feedback_of(handle)), 10, message="steady")
        t_close = time.monotonic()
        proc.process.send_signal(sig)
        assert proc.process.wait(10) == 0, proc.output()
        wait_for(lambda: "AB" in sent(emulator, t_close), 5, message="AB on the wire")
        after = sent(emulator, t_close)
        last_ab = len(after) - 1 - after[::-1].index("AB")
        assert not [c for c in after[last_ab:] if c[1:3] in MOTION], after
        assert standing(emulator)
    finally:
        client.close()
        proc.close()


def test_shutdown_at_rest_stops_with_st(ros_context, node_processes, emulator):
    proc = start_table(node_processes, emulator)
    client = TableClient(ros_context)
    try:
        client.wait_ready()
        assert client.run("home")[0] == SUCCEEDED
        t_close = time.monotonic()
        proc.process.send_signal(signal.SIGTERM)
        assert proc.process.wait(10) == 0, proc.output()
        after = wait_for(lambda: "2ST" in sent(emulator, t_close) and sent(emulator, t_close), 5,
                         message="ST on the wire")
        assert "1ST" in after and "2ST" in after and "AB" not in after, after
    finally:
        client.close()
        proc.close()


def test_bad_parameters_end_the_node_with_a_clear_message(node_processes, emulator):
    for param, words in (("max_speed_deg_s:=50.0", ["max_speed", "40.0"]),
                         ("travel_speed_deg_s:=35.0", ["travel_speed", "exceeds max_speed"]),
                         ("baud:=38400", ["baud", "19200", "921600"]),
                         ("trajectory:=jerky", ["trajectory", "s_curve"])):
        proc = start_table(node_processes, emulator, param, *(["max_speed_deg_s:=30.0"] if "travel" in param else []))
        assert proc.process.wait(20) == 2
        out = proc.output()
        assert "rotary_table: bad parameters" in out and "Traceback" not in out
        for word in words:
            assert word in out, out


def test_s_curve_trajectory(ros_context, node_processes, emulator):
    proc = start_table(node_processes, emulator, "trajectory:=s_curve", "jerk_deg_s3:=500.0")
    client = TableClient(ros_context)
    try:
        client.wait_ready()
        assert client.run("home")[0] == SUCCEEDED
        commands = sent(emulator)
        assert "1TJ2" in commands and "2TJ2" in commands and "1JK500" in commands
        status, result = client.run("move_to", inner_angle=-30.0, outer_angle=60.0, speed=40.0)
        assert status == SUCCEEDED, result.message
        assert emulator.axis_state(2)[0] == pytest.approx(60.0, abs=1e-3)
        # The wrap backstop holds with the jerk-limited stop too: an outer rotation until cancelled
        # from 60 deg ends at the wrap, not past it.
        status, result = client.run("rotate", inner_rate=0.0, outer_rate=40.0, duration=0.0, timeout=30.0)
        assert status == ABORTED and result.error_code == CABLE_WRAP, result.message
        low, high = emulator.axis_extremes(2)
        assert 355.0 < high <= 360.0
    finally:
        client.close()
        proc.close()
