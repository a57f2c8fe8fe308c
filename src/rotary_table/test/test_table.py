"""The table core without ROS, against the ESP301 emulator on a real pseudo-terminal: goals, stops, faults, races."""

import logging
import threading
import time
from types import SimpleNamespace

import pytest

from rotary_table import table as table_module
from rotary_table.limits import Limits, LimitsConfigError
from rotary_table.senders import Senders
from rotary_table.table import Table, TableConfig
from rostest_support import wait_for

POLL = 0.05
MOTION = ("PA", "PR", "MV", "OR", "MO", "DH")


def moving(commands, names=MOTION):
    """The commands (one each, as the emulator logs them) that set motion up or start it; queries (1MO?) only
    read, and a poll already under way when the table closes may still send them."""
    return [c for c in commands if c[1:3] in names and not c.endswith("?")]


class FakeLink:
    """The goal's sender as the core sees it (our own GoalLink protocol): a cancel flag and a feedback log."""

    def __init__(self):
        self.cancelled = False
        self.log = []

    def cancel_requested(self):
        return self.cancelled

    def feedback(self, status, steady):
        self.log.append((dict(status), steady))


class Goal:
    """A goal running in its own thread, as an action server runs it."""

    def __init__(self, table, kind, **fields):
        self.link = FakeLink()
        self.run = table.accept(kind, SimpleNamespace(**fields), self.link)
        self.outcome = None
        self.thread = threading.Thread(target=self._execute, args=(table,), daemon=True)
        self.thread.start()

    def _execute(self, table):
        self.outcome = table.execute(self.run)

    def result(self, timeout=30.0):
        self.thread.join(timeout)
        assert not self.thread.is_alive(), "the goal did not end"
        return self.outcome

    def steady(self, timeout=10.0):
        wait_for(lambda: any(s for _, s in self.link.log), timeout, message="steady rates")


@pytest.fixture
def emulator(tmp_path):
    from rig_sim.esp301_server import Esp301Emulator

    emu = Esp301Emulator(link_path=tmp_path / "esp301")
    emu.start()
    yield emu
    emu.stop()


def make_table(emulator, **overrides):
    values = dict(limits=Limits(), port=str(emulator.path), baud=19200, poll_period=POLL, read_timeout=1.0,
                  reconnect_period=0.3)
    values.update(overrides)
    return Table(TableConfig(**values), logging.getLogger("test_table"))


class Poller:
    """What the node's timer does: table.poll() every poll period, in a thread of its own."""

    def __init__(self, table, period=POLL):
        self.table = table
        self.period = period
        self.running = True
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self):
        while self.running:
            self.table.poll()
            time.sleep(self.period)

    def stop(self):
        self.running = False
        self.thread.join(5)


@pytest.fixture
def rig(emulator):
    """(table, emulator): connected and homed."""
    table = make_table(emulator)
    poller = Poller(table)
    try:
        wait_for(lambda: table.snapshot().connected, 10, message="connected")
        outcome = Goal(table, "home").result()
        assert outcome.state == "succeeded", outcome.message
        yield table, emulator
    finally:
        table.close()
        poller.stop()


def sent(emulator, since):
    return [c for t, c in emulator.commands if t >= since]


def standing(emulator):
    return not emulator.axis_state(1)[2] and not emulator.axis_state(2)[2]


def test_config_is_checked():
    with pytest.raises(LimitsConfigError, match="baud = 38400; allowed: \\[19200, 921600\\]"):
        TableConfig(limits=Limits(), baud=38400)
    with pytest.raises(LimitsConfigError, match="inner_axis and outer_axis are both 2"):
        TableConfig(limits=Limits(), inner_axis=2, outer_axis=2)


def test_move_to_and_rotate(rig):
    table, emu = rig
    t0 = time.monotonic()
    outcome = Goal(table, "move_to", inner_angle=90.0, outer_angle=-45.5, speed=20.0).result()
    assert outcome.state == "succeeded" and outcome.code == 0, outcome.message
    assert outcome.inner_position == pytest.approx(90.0, abs=0.01)
    assert emu.axis_state(2)[0] == pytest.approx(-45.5, abs=1e-3)
    # Both axes start on one line.
    assert "1PA90" in sent(emu, t0) and "2PA-45.5" in sent(emu, t0)
    goal = Goal(table, "rotate", inner_rate=10.0, outer_rate=-5.0, duration=0.5)
    outcome = goal.result()
    assert outcome.state == "succeeded", outcome.message
    steady = [st for st, s in goal.link.log if s]
    assert steady and all(st[1].velocity == pytest.approx(10.0, abs=0.1) for st in steady)
    assert standing(emu)


def test_rejected_goal_sends_nothing(rig):
    table, emu = rig
    before = len(emu.commands)
    outcome = Goal(table, "rotate", inner_rate=0.0, outer_rate=10.0, duration=36.0).result()
    assert outcome.state == "aborted" and outcome.code == table_module.REJECTED
    assert "(limit cable_wrap)" in outcome.message
    assert not moving([c for _, c in emu.commands[before:]], MOTION + ("VA",))


def test_cancel_preemption_and_stop(rig):
    table, emu = rig
    goal = Goal(table, "rotate", inner_rate=-20.0, outer_rate=0.0, duration=0.0)
    goal.steady()
    goal.link.cancelled = True
    table.wake()
    outcome = goal.result()
    assert outcome.state == "canceled" and standing(emu)

    old = Goal(table, "rotate", inner_rate=15.0, outer_rate=0.0, duration=0.0)
    old.steady()
    new = Goal(table, "move_to", inner_angle=0.0, outer_angle=20.0, speed=0.0)
    assert old.result().code == table_module.PREEMPTED
    assert new.result().state == "succeeded"

    goal = Goal(table, "rotate", inner_rate=30.0, outer_rate=20.0, duration=0.0)
    goal.steady()
    t_stop = time.monotonic()
    assert table.stop() == (True, "AB sent: every axis stopped, every goal aborted")
    outcome = goal.result()
    assert outcome.code == table_module.STOPPED
    wait_for(lambda: "AB" in sent(emu, t_stop), 5, message="AB on the wire")
    assert standing(emu)


def test_a_stop_while_a_goal_is_about_to_move_keeps_the_motion_unsent(rig):
    # A goal that passed its checks and was about to start its motion when table/stop wrote AB (seen in the
    # suite's soak: "1PA0 2PA0" after the console's STOP): the motion command must leave before the AB or not
    # at all. Here the controller answers slowly, so the goal is waiting for the reply to its speed profile's
    # error check, the last thing before its PA, when the stop comes.
    table, emu = rig
    emu.config.reply_latency_s = 0.4      # every query, the poller's too: the goal gets there slowly
    try:
        t0 = time.monotonic()
        goal = Goal(table, "move_to", inner_angle=30.0, outer_angle=-30.0, speed=0.0)
        wait_for(lambda: any(c.startswith("2VA") for c in sent(emu, t0)), 90, message="the goal's speed profile",
                 interval=0.005)
        t_stop = time.monotonic()
        assert table.stop()[0]
        outcome = goal.result()
    finally:
        emu.config.reply_latency_s = 0.0
    assert outcome.code == table_module.STOPPED, outcome.message
    after = sent(emu, t_stop)
    assert "AB" in after and not [c for c in after if c[1:3] in ("PA", "PR", "MV", "OR")], after
    assert standing(emu)


def test_orphaned_goal_ends_with_ab(rig):
    table, emu = rig
    goal = Goal(table, "rotate", inner_rate=10.0, outer_rate=-5.0, duration=0.0)
    goal.steady()
    t0 = time.monotonic()
    table.orphan(goal.run, "the goal's client /x left the ROS graph")
    outcome = goal.result()
    assert outcome.state == "aborted" and outcome.code == table_module.CLIENT_GONE
    assert outcome.message.startswith("the goal's client /x left the ROS graph")
    # The poller's status read in flight at the orphaning (1MD? 1TP 1TV 1MO?, one query at a time) may finish
    # before the goal's thread wakes (seen in CI: "1MO?" first); what counts is the AB and no motion after it.
    after = wait_for(lambda: "AB" in sent(emu, t0) and sent(emu, t0), 5, message="AB on the wire")
    assert not [c for c in after if c[1:3] in ("PA", "PR", "MV", "OR")], after
    assert all(c.endswith("?") or c[1:] in ("TP", "TV") for c in after[:after.index("AB")]), after
    assert standing(emu)


def test_status_reads_done_before_position(rig):
    table, emu = rig
    t0 = time.monotonic()
    table._driver.status(1)
    assert [c for c in sent(emu, t0) if c.startswith("1")][:4] == ["1MD?", "1TP", "1TV", "1MO?"]


def test_short_moves_are_never_read_done_off_target(tmp_path):
    """Slow replies and back-to-back polls (a node whose polls outlast the poll period) widen two races:
    a poll that began after the wait's start but read the axes before the PA, and a poll that read TP
    before the move's end and MD? after it. Either reads a move done off target."""
    from rig_sim.esp301 import Esp301Config
    from rig_sim.esp301_server import Esp301Emulator

    with Esp301Emulator(Esp301Config(reply_latency_s=0.04), link_path=tmp_path / "slow") as emu:
        table = make_table(emu)
        poller = Poller(table, period=0.0)
        try:
            wait_for(lambda: table.snapshot().connected, 10, message="connected")
            assert Goal(table, "home").result().state == "succeeded"
            for i in range(14):
                angle = 1.0 + 0.5 * (i % 2)
                outcome = Goal(table, "move_to", inner_angle=angle, outer_angle=-angle, speed=40.0).result()
                assert outcome.state == "succeeded", outcome.message
        finally:
            table.close()
            poller.stop()


@pytest.mark.parametrize("mode, code", [("no_reply", -1), ("garbled", -2), ("vanish", -3)])
def test_link_loss_ends_the_goal_with_its_cause(rig, mode, code):
    table, emu = rig
    goal = Goal(table, "rotate", inner_rate=20.0, outer_rate=10.0, duration=0.0)
    goal.steady()
    emu.set_fault(mode)
    outcome = goal.result(timeout=10.0)
    # The first thread to see the loss gives its cause; the other thread's echo of it (a port closed
    # under it: -3, no reply to a garbled exchange: -1) does not overwrite it.
    assert outcome.state == "aborted" and outcome.code in {code, -1 if mode == "garbled" else code}, outcome.message
    emu.restore()
    wait_for(lambda: table.snapshot().connected, 15, message="reconnected")
    assert Goal(table, "move_to", inner_angle=0.0, outer_angle=0.0, speed=0.0).result().state == "succeeded"


def test_a_goal_after_a_reconnect_is_planned_from_the_new_connection(rig):
    """After a vanish the table kept turning until the reconnect's AB: a goal at once after the reconnect
    must not plan from the last poll of the lost connection (a move timed for 40 deg, not 260)."""
    table, emu = rig
    goal = Goal(table, "rotate", inner_rate=40.0, outer_rate=0.0, duration=0.0)
    goal.steady()
    emu.set_fault("vanish")
    assert goal.result(timeout=10.0).code == -3
    stale = table.snapshot().status[1].position
    wait_for(lambda: emu.axis_state(1)[0] > stale + 220.0, 15, message="the table turning on without the node")
    emu.restore()
    wait_for(lambda: table.snapshot().connected, 15, message="reconnected")
    outcome = Goal(table, "move_to", inner_angle=10.0, outer_angle=0.0, speed=40.0).result()
    assert outcome.state == "succeeded", outcome.message
    assert emu.axis_state(1)[0] == pytest.approx(10.0, abs=1e-3)


def test_close_during_a_goal_sends_ab_and_nothing_after(emulator):
    table = make_table(emulator)
    poller = Poller(table)
    try:
        wait_for(lambda: table.snapshot().connected, 10, message="connected")
        assert Goal(table, "home").result().state == "succeeded"
        goal = Goal(table, "rotate", inner_rate=10.0, outer_rate=5.0, duration=0.0)
        goal.steady()
        t0 = time.monotonic()
        table.close()
        assert goal.result().code == table_module.SHUTDOWN
        # The port is closed: what was written is on its way to the emulator.
        wait_for(lambda: "AB" in sent(emulator, t0), 5, message="AB on the wire")
        after = sent(emulator, t0)
        assert after and after[0] == "AB" and not moving(after), after
        assert standing(emulator)
    finally:
        poller.stop()
        table.close()


def test_close_at_rest_sends_st(emulator):
    table = make_table(emulator)
    poller = Poller(table)
    try:
        wait_for(lambda: table.snapshot().connected, 10, message="connected")
        poller.stop()
        t0 = time.monotonic()
        table.close()
        assert wait_for(lambda: "2ST" in sent(emulator, t0) and sent(emulator, t0), 5, message="ST on the wire") \
            == ["1ST", "2ST"]
    finally:
        poller.stop()


def test_goal_while_not_connected_ends_at_once(emulator):
    emulator.set_fault("vanish")
    table = make_table(emulator)
    poller = Poller(table)
    try:
        t0 = time.monotonic()
        outcome = Goal(table, "home").result(timeout=10.0)
        assert outcome.code == table_module.NOT_CONNECTED and time.monotonic() - t0 < 3.0
        assert table.stop()[0] is False
    finally:
        poller.stop()
        table.close()


def test_senders_are_gone_only_after_being_seen():
    named = Senders("/seq", set())
    assert not named.gone({"/other"}, set())          # not discovered yet
    assert not named.gone({"/seq"}, set())
    assert named.gone({"/other"}, set())
    assert "/seq left the ROS graph" in str(named)
    by_feedback = Senders("", {b"a", b"b"})
    assert not by_feedback.gone(set(), {b"a", b"c"})
    assert not by_feedback.gone(set(), {b"b"})
    assert by_feedback.gone(set(), {b"c"})
    late = Senders("", set())
    assert not late.gone(set(), set()) and not late.gone(set(), {b"x"})
    assert late.gone(set(), set())


def test_a_goal_polls_itself_when_its_motion_should_end(emulator):
    """With the timer's polls 5 s apart, a move, a rotation's ramp and the stop after a cancel are each seen
    within a fraction of a second of their motion profile's end: the goal polls once at that moment itself
    (waiting for the timer would add up to a period to every step of a procedure)."""
    table = make_table(emulator, poll_period=5.0, require_home=False)
    poller = Poller(table, period=5.0)
    try:
        wait_for(lambda: table.snapshot().status is not None, 15, message="a first status")
        limits = table.limits
        # Right after a timer poll: the next one is 5 s away.
        seq = table._status_seq
        wait_for(lambda: table._status_seq != seq, 10, message="a timer poll")
        start = time.monotonic()
        outcome = Goal(table, "move_to", inner_angle=30.0, outer_angle=0.0, speed=30.0).result()
        took = time.monotonic() - start
        planned = table._move_duration(30.0, 30.0)
        assert outcome.state == "succeeded", outcome.message
        assert took < planned + 0.5, f"the move took {took:.2f} s for a {planned:.2f} s profile"

        start = time.monotonic()
        goal = Goal(table, "rotate", inner_rate=10.0, outer_rate=0.0, duration=0.0)
        ramp = table_module.profile.ramp_time(0.0, 10.0, limits.accel, limits.jerk_or_none)
        goal.steady(timeout=ramp + 0.5)
        steady_after = time.monotonic() - start
        cancelled = time.monotonic()
        goal.link.cancelled = True
        table.wake()
        outcome = goal.result(timeout=10)
        stopped_after = time.monotonic() - cancelled
        stopping = table_module.profile.stopping_time(10.0, limits.decel, limits.jerk_or_none)
        assert outcome.state == "canceled", outcome.message
        assert standing(emulator)
        assert stopped_after < stopping + 0.5, f"the stop was seen {stopped_after:.2f} s after the cancel"
        print(f"move {took:.3f} s (profile {planned:.3f}); steady {steady_after:.3f} s (ramp {ramp:.3f}); "
              f"standing {stopped_after:.3f} s after the cancel (profile {stopping:.3f})")
    finally:
        table.close()
        poller.stop()


def test_a_controller_port_that_appears_later_connects_at_the_next_poll(tmp_path):
    """A port missing at start (a simulator still starting, an adapter not plugged in yet) is tried at every
    poll, not after the reconnect period (5 s here) meant for a controller that exists and does not answer."""
    from rig_sim.esp301_server import Esp301Emulator

    path = tmp_path / "esp301"
    table = Table(TableConfig(limits=Limits(), port=str(path), baud=19200, poll_period=POLL, read_timeout=1.0,
                              reconnect_period=5.0), logging.getLogger("test_table"))
    poller = Poller(table)
    emu = Esp301Emulator(link_path=path)
    try:
        wait_for(lambda: table.snapshot().last_error[0] != 0, 5, message="a failed first connection")
        assert not table.snapshot().connected
        emu.start()
        appeared = time.monotonic()
        wait_for(lambda: table.snapshot().connected, 2.0, message="a connection within 2 s of the port appearing")
        print(f"connected {time.monotonic() - appeared:.3f} s after the port appeared")
    finally:
        table.close()
        poller.stop()
        emu.stop()
