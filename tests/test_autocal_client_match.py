"""`autocal table state` waits for a state from a table/state publisher it sees for longer than for none.

Seen in the suite's soak (one core busy): the table node took a command's goal 6 s after the command started
and reached none of its readers within the command's 5 s (no answer, feedback or status), as though it knew
the command's writers and not yet its readers. A command whose server or publisher is in the graph now waits
for it up to autocal.client.MATCH_TIMEOUT_S; one that sees none still says so within 5 s
(tests/test_autocal_manual.py). Here a publisher that is there sends its first state 7 s after the command
subscribed.
"""

import subprocess
import time

from calib_interfaces.msg import TableState
from rclpy.node import Node

from autocal.client import MATCH_TIMEOUT_S
from rostest_support import Spinning, executable, ros_environment, wait_for

FIRST_STATE_AFTER_S = 7.0


def test_table_state_waits_for_the_first_state_of_a_publisher_it_sees(ros_context):
    assert MATCH_TIMEOUT_S > FIRST_STATE_AFTER_S + 5.0
    node = Node("late_table_state", context=ros_context)
    publisher = node.create_publisher(TableState, "table/state", 10)
    state = TableState(connected=True, inner_position=12.5, outer_position=-3.25)
    timers = []

    def publish():
        publisher.publish(state)

    def first():
        timers[0].cancel()
        publish()
        timers.append(node.create_timer(0.1, publish))
    command = subprocess.Popen([str(executable("autocal")), "table", "state"], env=ros_environment(),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        with Spinning(ros_context, node):
            wait_for(lambda: publisher.get_subscription_count() > 0 or command.poll() is not None, 30,
                     message="the command's table/state subscription")
            subscribed = time.monotonic()
            # The stimulus, not a synchronisation: the first state goes out FIRST_STATE_AFTER_S later, then at 10 Hz.
            timers.append(node.create_timer(FIRST_STATE_AFTER_S, first))
            out, err = command.communicate(timeout=60)
            waited = time.monotonic() - subscribed
    finally:
        if command.poll() is None:
            command.kill()
            command.wait(10)
        node.destroy_node()
    assert command.returncode == 0, err
    assert "inner   12.5000 deg" in out and "outer   -3.2500 deg" in out, out
    assert waited >= FIRST_STATE_AFTER_S
