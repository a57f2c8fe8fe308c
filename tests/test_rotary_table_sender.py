"""Unattended motion: when the process that sent a running table goal is killed, the table stops within 1 s.

Run as a script, this module is that process: it sends a rotate goal and spins until killed.
"""

import os
import signal
import sys
import time

import pytest

from rostest_support import wait_for
from test_rotary_table_node import emulator, start_table  # noqa: F401 (fixture)

REQUIREMENT = 1.0  # s from the kill to the table stopping


def _sender(named, namespace):
    """The goal's sender: homes the table, then a rotate goal until cancelled, named in client or not."""
    import rclpy
    from calib_interfaces.action import Home, Rotate
    from autocal_core.actions import SafeActionClient
    from rclpy.node import Node

    rclpy.init()
    node = Node("table_goal_sender", namespace=namespace)
    name = node.get_fully_qualified_name() if named else ""

    def run(action_type, goal, what):
        client = SafeActionClient(node, action_type, f"table/{what}")
        if not client.wait_for_server(timeout_sec=30.0):
            raise SystemExit(f"no table/{what} server")
        future = client.send_goal_async(goal)
        rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
        if not (future.done() and future.result().accepted):
            raise SystemExit(f"{what} not accepted")
        return future.result()

    deadline = time.monotonic() + 30.0
    while True:
        # The node may still be connecting to the controller: a home goal then aborts at once.
        result = run(Home, Home.Goal(client=name), "home").get_result_async()
        rclpy.spin_until_future_complete(node, result, timeout_sec=30.0)
        if result.done() and result.result().result.success:
            break
        if time.monotonic() > deadline:
            raise SystemExit(f"home failed: {result.result().result.message if result.done() else 'no result'}")
        time.sleep(0.1)
    run(Rotate, Rotate.Goal(inner_rate=10.0, outer_rate=-5.0, duration=0.0, client=name), "rotate")
    print("rotating", flush=True)
    rclpy.spin(node)


def _ab_after(emu, t0):
    if any(c == "AB" and t >= t0 for t, c in emu.commands):
        return next(t for t, c in emu.commands if c == "AB" and t >= t0)
    return None


@pytest.mark.parametrize("named", [True, False], ids=["client field", "feedback subscribers"])
def test_killed_sender_stops_the_table(node_processes, emulator, tmp_path, named):  # noqa: F811
    # A namespace of the test's own, and no client of the test's own: without a client field every
    # subscriber of the feedback topic counts as a sender, also one another test left behind.
    namespace = f"/sender_test_{os.getpid()}_{int(named)}"
    proc = start_table(node_processes, emulator, namespace=namespace)
    sender = node_processes("rotary_table", name="table_goal_sender",
                            command=[sys.executable, __file__, "named" if named else "unnamed", namespace])
    wait_for(lambda: "rotating" in sender.output(), 60, message="the sender's rotate goal accepted",
             processes=[sender, proc])
    wait_for(lambda: abs(emulator.axis_state(1)[1] - 10.0) < 0.1, 10, message="inner axis at its rate")
    t_kill = time.monotonic()
    sender.process.send_signal(signal.SIGKILL)
    try:
        t_ab = wait_for(lambda: _ab_after(emulator, t_kill), 10, interval=0.005, message="AB after the kill")
    except TimeoutError as exc:
        raise AssertionError(f"{exc}; the node's log:\n{proc.output()[-3000:]}") from None
    print(f"kill -> AB: {t_ab - t_kill:.3f} s ({'client field' if named else 'feedback subscribers'})")
    assert t_ab - t_kill < REQUIREMENT
    assert not emulator.axis_state(1)[2] and not emulator.axis_state(2)[2]
    assert proc.alive()
    assert "left the ROS graph" in proc.output()


if __name__ == "__main__":
    _sender(sys.argv[1] == "named", sys.argv[2])
