"""The two-axis table without ROS: the ESP301 link and its polling, and home, move_to and rotate runs with every check."""

from __future__ import annotations

import math
import os
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Protocol

from rotary_table import profile
from rotary_table.esp301 import BAUD_RATES, AxisSettings, ControllerError, Esp301, Esp301Error
from rotary_table.limits import Limits, LimitsConfigError, OutOfLimitsError, WrapTracker

__all__ = ["Table", "TableConfig", "GoalLink", "Run", "Outcome", "Snapshot", "KINDS"]

KINDS = ("home", "move_to", "rotate")

# error_code of a result when the controller did not give one (controller codes are >= 0,
# the driver's link codes are -1 no reply, -2 garbled reply, -3 port lost).
REJECTED = -10
PREEMPTED = -11
STOPPED = -12
TIMED_OUT = -13
NOT_CONNECTED = -14
NOT_HOMED = -15
CABLE_WRAP = -16
NOT_REACHED = -17
SHUTDOWN = -18
INTERNAL = -19
CLIENT_GONE = -20

# How far from home the outer axis' backstop target stays inside the wrap (deg).
WRAP_MARGIN = 0.001
# s after the motion profile's end that a goal polls itself: the line's way to the controller (a poll that comes
# too early is followed by others every FOLLOW_POLL_S, below).
EXPECT_MARGIN = 0.003
# s between a home search's polls from the goal itself: how long the search takes, the table cannot know, and
# the timer's polls (poll_period) would see its end up to a period late, at the start and the end of a run.
HOME_POLL_S = 0.02
# A poll at the profile's end that finds the motion not over yet (the line reached the controller late, a real
# stage settling in position) is followed by the goal's own polls every FOLLOW_POLL_S for FOLLOW_S, not by the
# timer's next one up to a period later.
FOLLOW_POLL_S = 0.01
FOLLOW_S = 0.5


@dataclass(frozen=True)
class TableConfig:
    """How the table is wired and run (the node's parameters): port, axes, limits, periods, tolerances."""

    limits: Limits
    port: str = "/dev/ttyACM0"
    baud: int = 921600
    inner_axis: int = 1
    outer_axis: int = 2
    poll_period: float = 0.1
    read_timeout: float = 0.5
    reconnect_period: float = 1.0
    home_mode: int = 1
    home_timeout: float = 60.0
    timeout_margin: float = 2.0
    steady_tolerance: float = 0.1
    position_tolerance: float = 0.01
    require_home: bool = True

    def __post_init__(self):
        if self.baud not in BAUD_RATES:
            raise LimitsConfigError(f"baud = {self.baud}; allowed: {list(BAUD_RATES)}")
        if self.inner_axis == self.outer_axis:
            raise LimitsConfigError(f"inner_axis and outer_axis are both {self.inner_axis}; they must differ")


class GoalLink(Protocol):
    """What a run needs from whoever sent its goal (the node's action handle, a test's fake)."""

    def cancel_requested(self) -> bool: ...

    def feedback(self, status: dict, steady: bool) -> None: ...


@dataclass(frozen=True)
class Outcome:
    """How a goal ended: state "succeeded", "aborted" or "canceled", a code, a message, where the axes were."""

    state: str
    code: int
    message: str
    inner_position: float | None = None
    outer_position: float | None = None


@dataclass(frozen=True)
class Snapshot:
    """The table as the last poll saw it, for state and diagnostics."""

    connected: bool
    status: dict | None
    wrap: float
    wrap_low: float
    wrap_high: float
    active_goal: str
    last_error: tuple
    homed: bool
    identity: object
    connections: int
    transactions: int
    stops: int = 0               # table/stop calls so far


class GoalEnd(Exception):
    """Ends a goal: state is "succeeded", "aborted" or "canceled"."""

    def __init__(self, state, code, message):
        super().__init__(message)
        self.state, self.code, self.message = state, code, message


class Run:
    """A goal from acceptance to its end."""

    def __init__(self, kind, goal, link, rejection, stop_seq):
        self.kind = kind
        self.goal = goal
        self.link = link
        self.rejection = rejection
        self.preempted = threading.Event()
        self.stop_seq = stop_seq
        self.fault_seq = None
        self.generation = None   # the connection the goal runs on; it ends when that connection is lost
        self.driver = None
        self.steady = False
        self.powered_at = None
        self.orphaned = None     # why its sender is gone, once it is


class Table:
    """The ESP301 table: goals one at a time, limits checked before anything is sent.

    poll() runs periodically (the node's timer); accept() then execute() run a goal (execute blocks,
    one thread per goal); stop() is the big red button; close() leaves the table standing.
    A goal that knows when its motion ends (the motion profile's own time) polls once at that moment
    itself instead of waiting up to a period for the timer's poll; on_poll (set by the node) then
    publishes what it read, as after every poll.
    """

    def __init__(self, config, log):
        self.config = config
        self.limits = config.limits
        self.log = log
        self.inner, self.outer = config.inner_axis, config.outer_axis
        self.axes = (self.inner, self.outer)
        self.poll_period = config.poll_period
        self.tracker = WrapTracker(self.limits.cable_wrap)

        self._cond = threading.Condition()
        self._driver = None
        self._connected = False
        self._generation = 0        # counts connections; a driver's faults count only while it is current
        self._losses = {}           # generation -> (code, text) that ended it
        self._identity = None
        self._next_connect = 0.0
        self._port_absent = False
        self._reconnects = 0
        self._status = None
        self._status_time = 0.0
        self._status_seq = 0
        self._status_generation = 0
        self._stop_seq = 0
        self._fault_seq = 0
        self._fault = None          # (code, text) of the last fault seen by the poller
        self._last_error = (0, "")
        self._homed = False
        self._live = []
        self._live_lock = threading.Lock()
        self._motion = threading.Lock()
        self._active = None
        self._closing = False
        self._poll_lock = threading.Lock()   # one poll at a time: the timer's, or a goal's early one
        self.on_poll = None                  # called after a goal's early poll (the node publishes the state)

    # ---- connection and polling -------------------------------------------------------------

    @property
    def closing(self):
        return self._closing

    @property
    def awaiting_port(self):
        """Not connected, and the port did not exist at the last attempt (a simulator's pty, a USB adapter to
        be plugged in): a poll connects as soon as it appears."""
        return self._port_absent and not self._connected and not self._closing

    @property
    def ever_connected(self):
        return self._reconnects > 0

    def port_appeared(self):
        """The port awaited (awaiting_port) now exists: a poll connects."""
        return self.awaiting_port and os.path.exists(self.config.port)

    def _axis_settings(self):
        lim = self.limits
        common = dict(max_speed=lim.max_speed, max_accel=max(lim.accel, lim.decel), speed=lim.travel_speed,
                      accel=lim.accel, decel=lim.decel, jerk=lim.jerk, trajectory=lim.trajectory)
        # The controller's own software limits on the outer axis are a backstop behind the wrap check.
        return {self.inner: AxisSettings(**common),
                self.outer: AxisSettings(**common, left_limit=-lim.cable_wrap, right_limit=lim.cable_wrap)}

    def _connect(self):
        c = self.config
        driver = None
        try:
            driver = Esp301(c.port, c.baud, timeout=c.read_timeout)
            # Whatever the table was doing before this connection, it stops first.
            driver.abort()
            identity = driver.start_up(self._axis_settings())
        except Esp301Error as exc:
            if driver is not None:
                driver.close()
            # A port that does not exist (yet) is tried again at the next poll (awaiting_port: the node looks
            # for it more often until its first connection): a controller plugged in, or a simulator's pty
            # created, connects at once; one that exists and fails waits the period.
            self._port_absent = not os.path.exists(c.port)
            self._next_connect = 0.0 if self._port_absent else time.monotonic() + c.reconnect_period
            if self._last_error != (exc.code, exc.text):
                self.log.warning(f"cannot start the controller on {c.port}: {exc}")
            self._last_error = (exc.code, exc.text)
            return False
        with self._cond:
            self._driver, self._identity, self._connected = driver, identity, True
            self._port_absent = False
            # Polls of the lost connection say nothing about this one: goals wait for a poll of their own.
            self._generation += 1
            self._reconnects += 1
            if driver.startup_errors:
                code, _, text = driver.startup_errors[0]
                self._last_error = (code, text)
            self._cond.notify_all()
        self.log.info(f"connected: {identity.version}; stages {identity.stages}")
        for code, _, text in driver.startup_errors:
            self.log.warning(f"controller error from before this connection: {code} {text}")
        return True

    def _lose_link(self, exc, generation):
        """A link fault of one connection: stop the table if it can still hear us, close, reconnect later.

        The poller and a goal may both see the same loss; only the first one counts, and a fault of a
        connection already replaced never touches the new one.
        """
        with self._cond:
            if generation != self._generation or not self._connected:
                return
            driver = self._driver
            self._connected = False
            self._losses[generation] = (exc.code, exc.text)
            self._fault = (exc.code, exc.text)
            self._fault_seq += 1
            self._last_error = (exc.code, exc.text)
            self._next_connect = time.monotonic() + self.config.reconnect_period
            self._cond.notify_all()
        try:
            driver.abort()
        except Esp301Error:
            pass
        driver.close()
        self.log.error(f"controller link lost: {exc}; the table was stopped (AB), reconnecting")

    def poll(self):
        """Connects when due, else reads both axes and the error FIFO once; wakes the goals."""
        with self._poll_lock:
            self._poll()

    def _poll(self):
        if self._closing:
            return
        with self._cond:
            connected, driver, generation = self._connected, self._driver, self._generation
        if not connected:
            if time.monotonic() < self._next_connect or not self._connect():
                return
            # Connected: the axes are read at once (goals and clients wait for a state of this connection).
            with self._cond:
                driver, generation = self._driver, self._generation
        started = time.monotonic()
        try:
            status = {axis: driver.status(axis) for axis in self.axes}
            errors = driver.errors()
        except Esp301Error as exc:
            self._lose_link(exc, generation)
            return
        active = self._active
        if not errors and active is not None and active.powered_at is not None and started > active.powered_at:
            # Motor power lost under a goal (amplifier fault, interlock) is an error of that goal.
            off = [a for a in self.axes if not status[a].motor_on]
            if off:
                errors = [(100 * off[0] + 13, None, f"AXIS-{off[0]} MOTOR NOT ENABLED (motor power went off)")]
        with self._cond:
            if generation != self._generation:
                return
            self._status, self._status_time, self._status_generation = status, started, generation
            self._status_seq += 1
            self.tracker.update(status[self.outer].position)
            if errors:
                code, _, text = errors[0]
                self._fault = (code, text)
                self._fault_seq += 1
                self._last_error = (code, text)
            self._cond.notify_all()
        if errors:
            self.log.error("controller errors: " + "; ".join(f"{c} {t}" for c, _, t in errors))
            if self._active is None and any(not s.done for s in status.values()):
                try:
                    driver.stop(self.axes, check=False)
                except Esp301Error as exc:
                    self._lose_link(exc, generation)

    def snapshot(self):
        with self._cond:
            driver, active = self._driver, self._active
            return Snapshot(
                connected=self._connected, status=self._status, wrap=self.tracker.wrap,
                wrap_low=self.tracker.low, wrap_high=self.tracker.high,
                active_goal=active.kind if active is not None else "", last_error=self._last_error,
                homed=self._homed, identity=self._identity, connections=self._reconnects,
                transactions=driver.transactions if driver else 0, stops=self._stop_seq)

    def wake(self):
        """Lets waiting goals look again (a cancel request arrived)."""
        with self._cond:
            self._cond.notify_all()

    # ---- the big red button -----------------------------------------------------------------

    def stop(self):
        """AB at once, every goal aborted: (sent, message)."""
        driver = self._driver
        sent, message = False, ""
        counted = []

        def count():
            # Under the driver's write lock: a goal's motion command (its guard, _unstopped) leaves before
            # this AB or sees the stop and is not sent at all.
            if not counted:
                self._stop_seq += 1
                counted.append(True)
        try:
            if driver is not None and driver.is_open:
                driver.abort(before=count)
                sent = True
        except Esp301Error as exc:
            message = f"AB not sent: {exc}"
        with self._cond:
            count()
            self._cond.notify_all()
        if sent:
            message = "AB sent: every axis stopped, every goal aborted"
        elif not message:
            message = "AB not sent: the controller is not connected; every goal aborted"
        return sent, message

    # ---- goals ------------------------------------------------------------------------------

    def validate(self, kind, goal):
        """The goal's limits, checked before anything is sent; OutOfLimitsError names the limit."""
        if kind == "move_to":
            self.limits.check_move(goal.inner_angle, goal.outer_angle, goal.speed)
        elif kind == "rotate":
            # A running goal will be stopped first: count its stopping overshoot.
            wrap = self.tracker.wrap
            status = self._status
            if status is not None and self._active is not None:
                wrap += self.limits.stop_travel(status[self.outer].velocity)
            self.limits.check_rotate(goal.inner_rate, goal.outer_rate, goal.duration, wrap, self.rotate_slack())

    def rotate_slack(self):
        # The hold starts at the first poll that sees both rates steady and ends with the ST after it.
        return 3 * self.poll_period + 0.2

    def accept(self, kind, goal, link):
        """A new goal: checked against the limits; a valid one pre-empts every older goal."""
        if kind not in KINDS:
            raise ValueError(f"goal kind {kind!r}; allowed: {list(KINDS)}")
        try:
            self.validate(kind, goal)
            rejection = None
        except OutOfLimitsError as exc:
            rejection = exc
        # A goal that names the stop count its sender's run began with is measured against that: a table/stop
        # since (between two of the run's goals) ends it at its first check, before anything moves.
        expected = getattr(goal, "stop_count", -1)
        run = Run(kind, goal, link, rejection, expected if expected >= 0 else self._stop_seq)
        if rejection is None:
            with self._live_lock:
                for other in self._live:
                    other.preempted.set()
                self._live.append(run)
        self.wake()
        return run

    def orphan(self, run, reason):
        """The sender of run is gone: nobody watches this motion, so it ends with AB."""
        run.orphaned = reason
        self.wake()

    def execute(self, run):
        """Runs an accepted goal to its end (blocks); the axes stand when it returns, unless it succeeded moving."""
        try:
            try:
                if run.rejection is not None:
                    raise GoalEnd("aborted", REJECTED, str(run.rejection))
                self._check(run, stop_axes=False)   # a table/stop since its sender's run began: nothing is sent
                self._acquire_motion(run)
                try:
                    self._active = run
                    end = getattr(self, f"_run_{run.kind}")(run)
                except Esp301Error as exc:
                    end = self._after_driver_error(run, exc)
                except GoalEnd:
                    raise
                except Exception as exc:  # noqa: BLE001 - a defect here must still leave the table standing
                    self.log.error(f"{run.kind} failed inside the table:\n{traceback.format_exc()}")
                    self._halt(run)
                    end = GoalEnd("aborted", INTERNAL, f"internal error of rotary_table: {exc!r}; axes stopped")
                finally:
                    self._active = None
                    self._motion.release()
            except GoalEnd as goal_end:
                end = goal_end
        finally:
            with self._live_lock:
                if run in self._live:
                    self._live.remove(run)
        status = self._status
        inner = status[self.inner].position if status is not None else None
        outer = status[self.outer].position if status is not None else None
        if end.state == "succeeded":
            self.log.info(f"{run.kind} succeeded: {end.message}")
        else:
            self.log.warning(f"{run.kind} {end.state}: {end.message}")
        return Outcome(end.state, end.code, end.message, inner, outer)

    def _acquire_motion(self, run):
        while not self._motion.acquire(timeout=0.02):
            self._check(run, stop_axes=False)

    def _link_lost(self, run):
        """GoalEnd when the connection the goal runs on is gone (even if a new one is up)."""
        if run.generation is not None and (run.generation != self._generation or not self._connected):
            code, text = self._losses.get(run.generation, self._last_error)
            return GoalEnd("aborted", code, f"controller link lost: {text}")
        return None

    def _unstopped(self, run):
        """The guard of a goal's motion commands (Esp301Driver._write): a table/stop since the goal began keeps
        them unsent."""
        def guard():
            if self._stop_seq != run.stop_seq:
                raise GoalEnd("aborted", STOPPED, "stopped by table/stop (AB)")
        return guard

    def _check(self, run, stop_axes=True):
        """Raises GoalEnd when the goal must end: stop service, fault, sender gone, shutdown, cancel, pre-emption."""
        if self._stop_seq != run.stop_seq:
            if stop_axes:
                # AB again: a motion command of this goal may have left just after the service's AB.
                self._abort(run)
                self._wait_standing(run, check=False)
            raise GoalEnd("aborted", STOPPED, "stopped by table/stop (AB)")
        lost = self._link_lost(run)
        if lost is not None:
            raise lost
        if run.fault_seq is not None and self._fault_seq != run.fault_seq:
            code, text = self._fault
            if stop_axes:
                self._halt(run)
            raise GoalEnd("aborted", code, f"controller error {code}: {text}")
        if run.orphaned is not None:
            if stop_axes:
                self._abort(run)
            raise GoalEnd("aborted", CLIENT_GONE, f"{run.orphaned}; axes stopped (AB)")
        if self._closing:
            raise GoalEnd("aborted", SHUTDOWN, "the node is shutting down; axes stopped")
        if run.link.cancel_requested():
            if stop_axes:
                self._stop_axes(run)
            raise GoalEnd("canceled", 0, "canceled; axes stopped")
        if run.preempted.is_set():
            if stop_axes:
                self._stop_axes(run)
            raise GoalEnd("aborted", PREEMPTED, "pre-empted by a new goal; axes stopped")

    def _after_driver_error(self, run, exc):
        lost = self._link_lost(run)
        if lost is not None:
            # The poller saw the loss first: its cause, not this thread's echo of it, ends the goal.
            return lost
        self._last_error = (exc.code, exc.text)
        if isinstance(exc, ControllerError):
            self._halt(run)
        else:
            self._lose_link(exc, run.generation)
        return GoalEnd("aborted", exc.code, f"controller error {exc.code}: {exc.text}")

    def _abort(self, run):
        try:
            run.driver.abort()
        except Esp301Error:
            pass

    def _halt(self, run):
        """Stops the axes after an error: ST and wait, AB if that does not work."""
        if run.driver is None or self._link_lost(run) is not None:
            return
        try:
            run.driver.stop(self.axes, check=False)
            self._wait_standing(run, check=False)
        except (Esp301Error, GoalEnd):
            self._abort(run)

    def _stop_axes(self, run):
        """ST on both axes, then the goal ends only once they stand."""
        run.driver.stop(self.axes, check=False)
        self._wait_standing(run, check=False)
        # What the stop itself raised (an interrupted home search: HOMING ABORTED) belongs to this goal.
        self._drain_stale(run, "after the stop")

    def _drain_stale(self, run, when):
        try:
            errors = run.driver.errors()
        except Esp301Error:
            return
        for code, _, text in errors:
            self.log.warning(f"controller error {when}: {code} {text}")
        if errors:
            self._last_error = (errors[0][0], errors[0][2])

    def _wait_standing(self, run, check=True):
        status = self._status
        fastest = max((abs(s.velocity) for s in status.values()), default=0.0) if status else self.limits.max_speed
        stopping = profile.stopping_time(fastest, self.limits.decel, self.limits.jerk_or_none)
        return self._wait(run, lambda st: all(s.done for s in st.values()), stopping + self.config.timeout_margin,
                          "the axes to stand", check=check, expect=time.monotonic() + stopping + EXPECT_MARGIN)

    def _wait(self, run, until, timeout, what, check=True, since=None, expect=None, every=None):
        """Waits for a poll started after since that satisfies until(status), giving feedback; GoalEnd otherwise.

        since must be taken after the command the wait is about has been sent: a poll started before it
        may read the axes as they were (a move done at its start position). expect: when (monotonic) the
        motion profile says until() holds; the goal polls once then itself (and every FOLLOW_POLL_S for
        FOLLOW_S while until() does not hold), and the timer's polls go on. every: the goal polls itself
        whenever no poll has read the axes for that long (a motion whose end no profile tells).
        """
        since = time.monotonic() if since is None else since
        deadline = time.monotonic() + timeout
        every_until = math.inf
        while True:
            pause = self.poll_period
            if every is not None and time.monotonic() > every_until:
                every = None
            if every is not None:
                due = self._status_time + every - time.monotonic()
                if due <= 0:
                    self._poll_now()
                    due = every
                pause = min(pause, due)
            if expect is not None:
                pause = min(pause, expect - time.monotonic())
                if pause <= 0:
                    if self._status_time < expect:   # no poll has read the axes since the expected moment
                        self._poll_now()
                    expect = None                    # (its status is looked at below, without waiting)
                    if every is None:
                        every, every_until = FOLLOW_POLL_S, time.monotonic() + FOLLOW_S
            with self._cond:
                seq, stop0, fault0 = self._status_seq, self._stop_seq, self._fault_seq
                self._cond.wait_for(lambda: self._status_seq != seq or self._stop_seq != stop0
                                    or self._fault_seq != fault0 or self._closing or run.orphaned is not None
                                    or (check and (run.preempted.is_set() or run.link.cancel_requested())),
                                    timeout=max(pause, 0.0))
                status = self._status
                fresh = self._status_time > since and self._status_generation == run.generation
            if check:
                self._check(run)
            lost = self._link_lost(run)
            if lost is not None:
                raise lost
            if status is not None and fresh:
                run.link.feedback(status, run.steady)
                if until(status):
                    return status
            if time.monotonic() > deadline:
                if check:
                    self._halt(run)
                raise GoalEnd("aborted", TIMED_OUT, f"timed out after {timeout:.1f} s waiting for {what}")

    def _poll_now(self):
        """One poll from the goal's thread (at the moment its motion should end), published as the timer's."""
        self.poll()
        if self.on_poll is not None and not self._closing:   # closing: the node's publishers may be gone
            self.on_poll()

    def _ready(self, run, need_home, profiles=()):
        with self._cond:
            # Just connected: the first poll of this connection is on its way.
            self._cond.wait_for(lambda: not self._connected or self._status_generation == self._generation,
                                timeout=1.0 + 2 * self.poll_period)
            ready = self._connected and self._status_generation == self._generation
            run.generation, run.driver = self._generation, self._driver
        if not ready:
            raise GoalEnd("aborted", NOT_CONNECTED, f"the controller is not connected: {self._last_error[1]}")
        if need_home and self.config.require_home and not self._homed:
            raise GoalEnd("aborted", NOT_HOMED, "the table is not homed: the cable wrap is counted from home, "
                                                "run table/home first")
        self._drain_stale(run, "before the goal")
        # Faults from here on are this goal's.
        run.fault_seq = self._fault_seq
        # A stop (AB) may have cut motor power on a real controller: power on before moving. The goal's motion
        # profiles go on the same line(s), checked by one drain of the error FIFO.
        run.driver.prepare(self.axes, profiles)
        run.powered_at = time.monotonic()
        self._check(run)

    def _unwind_inner(self, run):
        """The inner axis turns without end: fold its position into (-180, 180] so a move goes the short way."""
        inner = self._status[self.inner]
        if inner.done and abs(inner.position) > 180.0:
            folded = inner.position - 360.0 * math.ceil((inner.position - 180.0) / 360.0)
            run.driver.define_position(self.inner, folded)
            self._wait(run, lambda st: abs(st[self.inner].position - folded) < 1.0, 5 * self.poll_period + 1.0,
                       "the inner position to be redefined", since=time.monotonic())

    def _profiles(self, speed):
        """Both axes' motion profiles at speed (driver.prepare)."""
        lim = self.limits
        return [(axis, speed, lim.accel, lim.decel, lim.jerk) for axis in self.axes]

    def _move_duration(self, distance, speed):
        lim = self.limits
        return profile.move(distance, speed, lim.accel, lim.decel, lim.jerk_or_none).duration

    # ---- home -------------------------------------------------------------------------------

    def _run_home(self, run):
        speed = self.limits.travel_speed
        self._ready(run, need_home=False, profiles=self._profiles(speed))
        self._unwind_inner(run)
        margin = self.config.timeout_margin
        outer = self._status[self.outer].position
        if abs(outer) > 1.0:
            # Unwind the cable first so the home search finds the switch of this turn, not the next.
            run.driver.move_absolute(self.outer, 0.0, guard=self._unstopped(run))
            since, duration = time.monotonic(), self._move_duration(outer, speed)
            self._wait(run, lambda st: st[self.outer].done, duration + margin, "the outer axis to unwind",
                       since=since, expect=since + duration + EXPECT_MARGIN)
        run.driver.home(self.axes, self.config.home_mode, guard=self._unstopped(run))
        self._wait(run, lambda st: all(s.done for s in st.values()), self.config.home_timeout,
                   "the home search", since=time.monotonic(), every=HOME_POLL_S)
        with self._cond:
            self.tracker.set_home(0.0)
            self._homed = True
            self._last_error = (0, "")
        return GoalEnd("succeeded", 0, "homed")

    # ---- move_to ----------------------------------------------------------------------------

    def _run_move_to(self, run):
        goal = run.goal
        speed = self.limits.check_move(goal.inner_angle, goal.outer_angle, goal.speed)
        self._ready(run, need_home=True, profiles=self._profiles(speed))
        self._unwind_inner(run)
        status = self._status
        targets = {self.inner: goal.inner_angle, self.outer: goal.outer_angle}
        duration = max(self._move_duration(targets[a] - status[a].position, speed) for a in self.axes)
        run.driver.start_motion(absolute=targets, guard=self._unstopped(run))
        since = time.monotonic()
        tol = self.config.position_tolerance
        status = self._wait(run, lambda st: all(s.done for s in st.values()),
                            duration * 1.2 + self.config.timeout_margin, "the move", since=since,
                            expect=since + duration + EXPECT_MARGIN)
        misses = [f"axis {a} at {status[a].position:.4f} deg, target {targets[a]:.4f} deg"
                  for a in self.axes if abs(status[a].position - targets[a]) > tol]
        if misses:
            raise GoalEnd("aborted", NOT_REACHED, "move ended off target: " + "; ".join(misses))
        return GoalEnd("succeeded", 0, f"at inner {goal.inner_angle:g} deg, outer {goal.outer_angle:g} deg")

    # ---- rotate -----------------------------------------------------------------------------

    def _run_rotate(self, run):
        goal = run.goal
        rates = {self.inner: goal.inner_rate, self.outer: goal.outer_rate}
        lim = self.limits
        self._ready(run, need_home=True, profiles=[(axis, abs(rate), lim.accel, lim.decel, lim.jerk)
                                                   for axis, rate in rates.items() if rate])
        # Checked again from where the outer axis now stands, before anything moves.
        try:
            self.limits.check_rotate(goal.inner_rate, goal.outer_rate, goal.duration, self.tracker.wrap,
                                     self.rotate_slack())
        except OutOfLimitsError as exc:
            raise GoalEnd("aborted", REJECTED, str(exc)) from None
        self._unwind_inner(run)
        absolute, indefinite = {}, {}
        for axis, rate in rates.items():
            if rate == 0:
                continue
            if axis == self.outer:
                # Never MV on the outer axis: a move to the end of the wrap at the rate lets the controller
                # itself stop there, whatever happens to this node or the link.
                absolute[axis] = self.tracker.position_of(math.copysign(lim.cable_wrap - WRAP_MARGIN, rate))
            else:
                indefinite[axis] = rate
        run.driver.start_motion(absolute=absolute, indefinite=indefinite,
                                guard=self._unstopped(run))
        since = time.monotonic()
        ramp = max(profile.ramp_time(0.0, r, lim.accel, lim.jerk_or_none) for r in rates.values())
        tol = self.config.steady_tolerance

        def steady(st):
            return all((abs(st[a].velocity - r) <= tol and not st[a].done) if r else st[a].done
                       for a, r in rates.items())

        status = self._wait(run, lambda st: time.monotonic() - since >= ramp and steady(st),
                            ramp + self.config.timeout_margin + 3 * self.poll_period, "steady rates", since=since,
                            expect=since + ramp + EXPECT_MARGIN)
        run.steady = True
        # Told at once, not with the next poll's feedback: the sequencer opens its window on it.
        run.link.feedback(status, True)
        t_steady = time.monotonic()

        def over(st):
            if not steady(st):
                return True
            return goal.duration > 0 and time.monotonic() - t_steady >= goal.duration

        status = self._wait(run, over, math.inf if goal.duration == 0 else goal.duration + 3 * self.poll_period
                            + self.config.timeout_margin, "the end of the rotation",
                            expect=None if goal.duration == 0 else t_steady + goal.duration + EXPECT_MARGIN)
        run.steady = False
        if not steady(status):
            outer = status[self.outer]
            self._stop_axes(run)
            if rates[self.outer] and abs(self.tracker.wrap) >= lim.cable_wrap - lim.stop_travel(lim.max_speed) - 1:
                raise GoalEnd("aborted", CABLE_WRAP, f"the outer axis reached the end of its cable wrap "
                                                     f"+/-{lim.cable_wrap:g} deg at {outer.position:.3f} deg")
            raise GoalEnd("aborted", NOT_REACHED, "the rates did not hold: " + ", ".join(
                f"axis {a} at {status[a].velocity:.3f} deg/s for {r:g}" for a, r in rates.items()))
        self._stop_axes(run)
        return GoalEnd("succeeded", 0, f"held inner {goal.inner_rate:g}, outer {goal.outer_rate:g} deg/s "
                                       f"for {time.monotonic() - t_steady:.2f} s")

    # ---- shutdown ---------------------------------------------------------------------------

    def close(self):
        """Leaves the table standing and closes the port: AB when a goal is running, else ST.

        Nothing is sent after this returns: a goal's command in flight is followed by a second AB.
        """
        self._closing = True
        self.wake()
        with self._live_lock:
            running = bool(self._live) or self._active is not None
        driver = self._driver
        if driver is not None and driver.is_open:
            driver.shutdown(self.axes, abort=running)
