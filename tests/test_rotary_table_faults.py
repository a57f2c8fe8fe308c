"""Controller errors and every emulator fault mode: goals end within their time-out, the table stops, the node stays up."""

import time

import pytest

from rostest_support import wait_for
from test_rotary_table_node import ABORTED, SUCCEEDED, TableClient, assert_served_throughout, standing, start_table

NO_REPLY, GARBLED, PORT_LOST = -1, -2, -3
WARN, ERROR = b"\x01", b"\x02"  # DiagnosticStatus levels as rclpy gives them


def _start(ros_context, node_processes, emulator):
    proc = start_table(node_processes, emulator)
    client = TableClient(ros_context)
    client.wait_ready()
    status, result = client.run("home")
    assert status == SUCCEEDED, result.message
    return client, proc


def _rotating(client, **rates):
    handle = client.send("rotate", duration=0.0, **rates)
    wait_for(lambda: any(f.steady for f in client.feedback_of(handle)), 10, message="steady rates")
    return handle


def _recovers(client, emulator, proc):
    """The node is still up, reconnects, and runs goals again."""
    assert proc.alive()
    wait_for(lambda: client.states and client.states[-1].connected, 15, message="reconnected")
    status, result = client.run("move_to", inner_angle=10.0, outer_angle=-10.0)
    assert status == SUCCEEDED, result.message
    assert emulator.axis_state(1)[0] == pytest.approx(10.0, abs=1e-3)


@pytest.fixture
def emulator_factory(tmp_path):
    from rig_sim.esp301_server import Esp301Emulator

    made = []

    def make(config=None):
        emu = Esp301Emulator(config, link_path=tmp_path / f"esp301-{len(made)}")
        made.append(emu)
        emu.start()
        return emu

    yield make
    for emu in made:
        emu.stop()
    for emu in made:
        assert_served_throughout(emu)


@pytest.mark.parametrize("mode, codes", [("no_reply", {NO_REPLY}), ("garbled", {GARBLED, NO_REPLY}),
                                         ("vanish", {PORT_LOST})])
def test_link_fault_during_rotation(ros_context, node_processes, emulator_factory, mode, codes):
    emulator = emulator_factory()
    client, proc = _start(ros_context, node_processes, emulator)
    try:
        handle = _rotating(client, inner_rate=20.0, outer_rate=10.0)
        t_fault = time.monotonic()
        emulator.set_fault(mode)
        # Read time-out 1 s: the goal ends within a few of them.
        status, result = client.result(handle, timeout=10.0)
        assert time.monotonic() - t_fault < 6.0
        assert status == ABORTED and result.error_code in codes, (result.error_code, result.message)
        assert not client.states[-1].connected or mode == "garbled"
        if mode != "vanish":
            # The controller still executes what it hears: the node's AB stopped it.
            wait_for(lambda: standing(emulator), 5, message="table stopped")
            assert "AB" in [c for t, c in emulator.commands if t >= t_fault]
        # A goal while the link is down ends at once instead of hanging.
        status, result = client.run("move_to", inner_angle=0.0, outer_angle=0.0, timeout=15.0)
        assert status == ABORTED
        emulator.restore()
        # On reconnecting the node first stops whatever the table was doing (after a vanish the
        # table kept turning; the connection sequence starts with AB).
        wait_for(lambda: client.states[-1].connected, 15, message="reconnected")
        wait_for(lambda: standing(emulator), 5, message="table stopped")
        _recovers(client, emulator, proc)
    finally:
        client.close()
        proc.close()


def test_stall_after_a_limit(ros_context, node_processes, emulator_factory):
    from rig_sim.esp301 import AxisConfig, Esp301Config

    # A software limit on the inner axis (the node leaves the inner axis' SL/SR alone) to run into.
    config = Esp301Config(axes=[AxisConfig(right_limit=60.0), AxisConfig(), AxisConfig(configured=False)],
                          stall_after_limit_s=3.0)
    emulator = emulator_factory(config)
    client, proc = _start(ros_context, node_processes, emulator)
    try:
        emulator.set_fault("stall_after_limit")
        t0 = time.monotonic()
        handle = client.send("rotate", inner_rate=30.0, outer_rate=0.0, duration=10.0)
        status, result = client.result(handle, timeout=15.0)
        assert status == ABORTED and result.error_code in (NO_REPLY, 106), result.message
        assert time.monotonic() - t0 < 8.0
        assert standing(emulator)
        assert emulator.axis_state(1)[0] == pytest.approx(60.0, abs=1e-3)
        # After the stall the node reconnects; the limit error shows in state and diagnostics.
        wait_for(lambda: client.states[-1].connected, 15, message="reconnected")
        state = wait_for(lambda: client.states[-1] if client.states[-1].last_error_code == 106 else None, 5,
                         message="limit error in the table state")
        assert state.last_error_text == "AXIS-1 POSITIVE SOFTWARE LIMIT DETECTED"
        diag = wait_for(lambda: [d for d in client.diagnostics if d.status[0].level == WARN
                                 and "106" in d.status[0].message], 5, message="limit error in diagnostics")
        assert diag
        emulator.restore()
        status, result = client.run("move_to", inner_angle=0.0, outer_angle=0.0)
        assert status == SUCCEEDED, result.message
    finally:
        client.close()
        proc.close()


def test_controller_errors_abort_with_code_and_text(ros_context, node_processes, emulator_factory):
    from rig_sim.esp301 import AxisConfig, Esp301Config

    config = Esp301Config(axes=[AxisConfig(right_limit=40.0), AxisConfig(), AxisConfig(configured=False)])
    emulator = emulator_factory(config)
    client, proc = _start(ros_context, node_processes, emulator)
    try:
        # A limit hit while rotating: the controller's own code and text end the goal.
        status, result = client.run("rotate", inner_rate=20.0, outer_rate=5.0, duration=10.0, timeout=15.0)
        assert status == ABORTED and result.error_code == 106, result.message
        assert "AXIS-1 POSITIVE SOFTWARE LIMIT DETECTED" in result.message
        wait_for(lambda: standing(emulator), 5, message="table stopped")
        # Motor power going off under a goal (here: MF injected into the controller directly).
        status, result = client.run("move_to", inner_angle=0.0, outer_angle=0.0)
        assert status == SUCCEEDED, result.message
        handle = _rotating(client, inner_rate=0.0, outer_rate=-10.0)
        emulator.controller.execute("2MF", lambda text: None)
        status, result = client.result(handle, timeout=10.0)
        assert status == ABORTED and result.error_code == 213 and "MOTOR NOT ENABLED" in result.message
        assert standing(emulator)
        diag = wait_for(lambda: [d for d in client.diagnostics if "213" in d.status[0].message], 5,
                        message="diagnostics show the error")
        assert diag[-1].status[0].level == WARN
        # A goal powers the motors again and succeeds; the node never went down.
        status, result = client.run("move_to", inner_angle=5.0, outer_angle=5.0)
        assert status == SUCCEEDED, result.message
        assert proc.alive()
    finally:
        client.close()
        proc.close()


def test_port_missing_at_start_then_appearing(ros_context, node_processes, emulator_factory):
    emulator = emulator_factory()
    emulator.set_fault("vanish")
    proc = start_table(node_processes, emulator)
    client = TableClient(ros_context)
    try:
        wait_for(lambda: client.states and not client.states[-1].connected, 20, message="state while not connected")
        diag = wait_for(lambda: client.diagnostics and client.diagnostics[-1], 10, message="diagnostics")
        assert diag.status[0].level == ERROR and "not connected" in diag.status[0].message
        response = client.stop()
        assert not response.success and "not connected" in response.message
        emulator.restore()
        client.wait_ready()
        assert client.run("home")[0] == SUCCEEDED
        assert proc.alive()
    finally:
        client.close()
        proc.close()


def test_diagnostics_keep_coming_when_a_poll_takes_longer_than_its_period(ros_context, node_processes,
                                                                          emulator_factory):
    from rig_sim.esp301 import Esp301Config

    # 10 ms a reply: a poll (9 queries) takes about 0.1 s, twice its 0.05 s period, so the poll timer is due
    # whenever it ends. The diagnostics (every 0.2 s here) must not wait behind it.
    emulator = emulator_factory(Esp301Config(reply_latency_s=0.01))
    proc = start_table(node_processes, emulator, "diagnostics_period_s:=0.2")
    client = TableClient(ros_context)
    try:
        wait_for(lambda: client.states and client.states[-1].connected and client.diagnostics, 30,
                 message="the table connected, its diagnostics in", processes=[proc])
        before, t0 = len(client.diagnostics), time.monotonic()
        wait_for(lambda: time.monotonic() - t0 >= 3.0 and len(client.diagnostics) - before >= 10, 10,
                 message="ten diagnostics in 3 s (15 due)", processes=[proc])
    finally:
        client.close()
