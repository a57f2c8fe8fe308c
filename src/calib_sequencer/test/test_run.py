"""The runner without ROS: every step kind, aborts, cancel, late frames and counter restarts, on a fake table and stream.

The fakes implement calib_sequencer.run's own interfaces (Table, TableGoal, Report) and feed it frames and table
states as the node does; they run in real time (short windows), on threads of their own.
"""

import dataclasses
import pathlib
import threading
import time

import numpy as np
import pytest
import yaml
from autocal_core.layout import load_layout
from rotary_table.limits import Limits

from calib_sequencer import plan as plan_module
from calib_sequencer import replay
from calib_sequencer import run as run_module
from calib_sequencer import window as window_module
from calib_sequencer.procedure import from_mapping

LAYOUT = load_layout(pathlib.Path(__file__).resolve().parents[2] / "autocal_core" / "layouts" / "scc4.yaml")
TIMING = plan_module.Timing(settle_time=0.05, rate_settle_time=0.05, stop_latency=0.3, home_search_time=0.05)
SETTINGS = run_module.Settings(rate_settle_time=0.05, stop_latency=0.3, stream_timeout=0.3, command_margin=3.0,
                               server_timeout=2.0)
MOTION_S = 0.1       # every fake move and home takes this long
RAMP_S = 0.05        # a fake rotation reaches its rate after this long


def wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.005)


# --- the fakes ------------------------------------------------------------------------------------------

class FakeGoal:
    """A table goal the fake table moves along: accepted, (steady,) ended with a GoalResult."""

    def __init__(self, table, kind, args):
        self.table, self.kind, self.args = table, kind, args
        self._accepted = None
        self._steady = False
        self._result = None
        self.cancel_requested = False
        self.sent = time.monotonic()
        self.steady_since = None
        self.steady_wall_ns = None
        self.started = None             # when the table took it and began to move
        self.stops = None               # the stop count it carries (None: not checked)

    def accepted(self):
        return self._accepted

    def steady(self):
        return self._steady

    def result(self):
        return self._result

    def cancel(self):
        self.cancel_requested = True


class FakeTable:
    """Two axes that move and turn in real time, publishing their state like rotary_table (50 Hz)."""

    def __init__(self, runner):
        self.runner = runner
        self.goals = []
        self.stops = 0
        self.reject = set()             # goal kinds refused
        self.fail = {}                  # goal kind -> error code its result ends with
        self.error = (0, "")            # the controller's last error, as the state shows it
        self.missing_action = None
        self.pose = [0.0, 0.0]
        self.rates = [0.0, 0.0]
        self.moving = False
        self.motion_ended = 0           # sample-clock ns when the last motion (move, home, stop) ended
        self.steady_report_delay = 0.0  # s from steady to its report (the graph's latency under load)
        self.cancel_answer = None       # (status, error code, message) a rotation's cancel ends with
        self.connected = True           # the controller's link, as the state shows it
        self.stops_shown = None         # the stop_count its state shows, when it lags (None: the true one)
        self._lock = threading.Lock()
        self._running = True
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def close(self):
        self._running = False
        self._thread.join(2.0)

    # Table ------------------------------------------------------------------------------------------
    def missing(self, timeout):
        return self.missing_action

    def _send(self, kind, *args, stops=None):
        goal = FakeGoal(self, kind, args)
        goal.stops = stops
        with self._lock:
            self.goals.append(goal)
        return goal

    def home(self, stops=None):
        return self._send("home", stops=stops)

    def move_to(self, inner, outer, stops=None):
        return self._send("move_to", inner, outer, stops=stops)

    def rotate(self, inner_rate, outer_rate, duration, stops=None):
        return self._send("rotate", inner_rate, outer_rate, duration, stops=stops)

    def stop(self, timeout):
        self.stops += 1
        with self._lock:
            self.rates = [0.0, 0.0]
            self.moving = False
        return "AB sent"

    # the simulation -----------------------------------------------------------------------------------
    def _end(self, goal, status, success=True, code=0, message=""):
        goal._result = run_module.GoalResult(status, success, code, message)
        self.rates = [0.0, 0.0]
        self.moving = False
        self.motion_ended = time.time_ns()

    def _step(self, goal, now):
        age = now - goal.sent
        if goal._accepted is None:
            if age < 0.01:
                return
            goal._accepted = goal.kind not in self.reject
            if not goal._accepted:
                goal._result = run_module.GoalResult(run_module.ABORTED, False, 0, "rejected")
                return
            if goal.stops is not None and goal.stops != self.stops:
                # As rotary_table: a table/stop since the sender's run began ends the goal before it moves.
                goal._result = run_module.GoalResult(run_module.ABORTED, False, -12, "stopped by table/stop (AB)")
                return
            goal.started = now
        if goal.kind in self.fail and now - goal.started > MOTION_S / 2:
            self._end(goal, run_module.ABORTED, False, self.fail[goal.kind], "controller error")
            return
        if goal.kind in ("home", "move_to"):
            self.moving = True
            if goal.cancel_requested:
                self._end(goal, run_module.CANCELED, False, 0, "canceled")
            elif now - goal.started >= MOTION_S:
                self.pose = [0.0, 0.0] if goal.kind == "home" else list(goal.args)
                self._end(goal, run_module.SUCCEEDED)
            return
        inner_rate, outer_rate, duration = goal.args
        self.moving = True
        if goal.cancel_requested:
            status, code, message = self.cancel_answer or (run_module.CANCELED, 0, "canceled")
            self._end(goal, status, False, code, message)
        elif now - goal.started >= RAMP_S:
            self.rates = [inner_rate, outer_rate]
            if goal.steady_since is None:
                goal.steady_since = now
                goal.steady_wall_ns = time.time_ns()
            if not goal._steady and now - goal.steady_since >= self.steady_report_delay:
                goal._steady = True
            if now - goal.steady_since >= duration:
                self._end(goal, run_module.SUCCEEDED)

    def _loop(self):
        last = time.monotonic()
        next_state = 0.0
        while self._running:
            now = time.monotonic()
            with self._lock:
                for axis in (0, 1):
                    self.pose[axis] += self.rates[axis] * (now - last)
                for goal in self.goals:
                    if goal._result is None:
                        self._step(goal, now)
                state = run_module.TableState(
                    time.time_ns(), self.connected, self.pose[0], self.pose[1], self.rates[0], self.rates[1],
                    self.moving, self.moving, self.error[0], self.error[1], self.pose[1],
                    self.stops if self.stops_shown is None else self.stops_shown)
            last = now
            if now >= next_state:
                self.runner.on_table_state(state)
                next_state = now + 0.02
            self.runner.notify()
            time.sleep(0.002)


class FakeFrames:
    """The sensor unit's stream: a frame every 1/rate s stamped with its sample time, delivered after `latency`."""

    def __init__(self, runner, rate_hz=LAYOUT.rate_hz, latency=0.0, seed=3):
        self.runner = runner
        self.period = 1.0 / rate_hz
        self.latency = latency
        self.counter = 0
        self.paused = False
        self.sent = []                  # (counter, values, stamp) in delivery order: what a bag would hold
        self._rng = np.random.default_rng(seed)
        self._restart = False
        self._running = True
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def restart_counter(self):
        self._restart = True

    def close(self):
        self._running = False
        self._thread.join(2.0)

    def _loop(self):
        pending = []
        next_sample = time.time_ns()
        while self._running:
            now = time.time_ns()
            while next_sample <= now:
                if self._restart:
                    self.counter, self._restart = 0, False
                values = 0.01 * self._rng.normal(size=len(LAYOUT.fields)) + 1.0
                if not self.paused:
                    pending.append((self.counter, values, next_sample))
                self.counter += 1
                next_sample += int(self.period * 1e9)
            while pending and pending[0][2] + self.latency * 1e9 <= now:
                frame = pending.pop(0)
                self.sent.append(frame)
                self.runner.on_frame(*frame)
            time.sleep(0.002)


class FakeReport:
    def __init__(self):
        self.events = []                # (kind, index, message, observation)
        self.feedback_seen = []
        self.warnings = []

    def event(self, kind, index, message, observation_yaml=""):
        self.events.append((kind, index, message, yaml.safe_load(observation_yaml) if observation_yaml else None))

    def feedback(self, progress):
        self.feedback_seen.append(progress)

    def warning(self, text):
        self.warnings.append(text)


@dataclasses.dataclass
class Rig:
    runner: run_module.Runner
    table: FakeTable
    frames: FakeFrames
    report: FakeReport


@pytest.fixture
def rig_factory():
    made = []

    def make(**frame_options):
        report = FakeReport()
        runner = run_module.Runner(None, report, LAYOUT)
        table = FakeTable(runner)
        runner.table = table
        frames = FakeFrames(runner, **frame_options)
        made.extend([table, frames])
        wait_for(lambda: runner.last_frame_time is not None, 5, "the first frame")
        return Rig(runner, table, frames, report)

    yield make
    for thing in made:
        thing.close()


def procedure(*steps, time_limit=60, settings=SETTINGS):
    proc = from_mapping({"name": "t", "time_limit": time_limit, "steps": list(steps)})
    return run_module.Run(proc, plan_module.make_plan(proc, Limits(), TIMING), settings)


class Execution:
    """runner.execute(run) on a thread of its own, as the node's action callback runs it."""

    def __init__(self, rig, run):
        self.run, self.error = run, None
        rig.runner.begin(run)
        self.thread = threading.Thread(target=self._go, args=(rig.runner,), daemon=True)
        self.thread.start()

    def _go(self, runner):
        try:
            runner.execute(self.run)
        except Exception as error:  # noqa: BLE001 - the test looks at it
            self.error = error

    def join(self, timeout=30):
        self.thread.join(timeout)
        assert not self.thread.is_alive(), "the run did not end"
        return self.error


def ends(report):
    return {index: observation for kind, index, _, observation in report.events if kind == run_module.END}


# --- every step kind ------------------------------------------------------------------------------------

def test_every_step_kind_runs_in_order_and_averages_the_frames_its_window_holds(rig_factory):
    rig = rig_factory()
    run = procedure({"command": "HOME"}, {"command": "MOVE", "pos_ia": 90, "pos_oa": 0},
                    {"command": "REMOVE_OFFSET", "time": 0.2}, {"command": "WAIT", "time": 0.3},
                    {"command": "STATIC", "pos_ia": 0, "pos_oa": 90, "time": 0.6},
                    {"command": "ROTATE", "speed_ia": 10, "time": 0.2})
    started = time.monotonic()
    assert Execution(rig, run).join() is None
    assert time.monotonic() - started > 0.3 + 3 * MOTION_S
    assert [(k, i) for k, i, _, _ in rig.report.events] == [(k, i) for i in range(1, 7)
                                                            for k in (run_module.START, run_module.END)]
    assert [(g.kind, g.args) for g in rig.table.goals] == [
        ("home", ()), ("move_to", (90.0, 0.0)), ("move_to", (0.0, 90.0)),
        ("rotate", (10.0, 0.0, SETTINGS.rate_settle_time + 0.2 + SETTINGS.stop_latency))]
    # The rotation was canceled as soon as its window was complete, well before its duration ran out.
    assert rig.table.goals[-1].result().status == run_module.CANCELED
    observed = ends(rig.report)
    assert [observed[i] is None for i in (1, 2, 4)] == [True] * 3
    offset, static, rotate = observed[3], observed[5], observed[6]
    assert (offset["kind"], static["kind"], rotate["kind"]) == ("offset", "accel", "gyro")
    for spec, frames in ((offset, 10), (static, 30), (rotate, 10)):                       # 50 Hz
        assert spec["frames"] == spec["last_counter"] - spec["first_counter"] + 1 == frames
        assert "counter_epoch" not in spec
    assert static["pose"] == [0.0, 90.0] and rotate["speed"] == [10.0, 0.0]
    assert rotate["triads"]["gyro_lo"]["offset_removed"] == offset["offsets"]["gyro_lo"]
    assert sorted(o.triad for o in run.observations) == sorted(["acc1", "acc2", "acc3", "acc4", "gyro_lo", "gyro_hi"])
    # The observations are what the recorded stream re-averages to (the replay's path).
    sent = [(c, v) for c, v, _ in rig.frames.sent]
    again = [o for spec in (static, rotate) for o in window_module.evaluate(spec, sent, LAYOUT)]
    assert np.allclose([o.raw for o in again], [o.raw for o in run.observations])
    # Live averages went out as feedback while the windows filled.
    assert any(p.state == "averaging" and p.live_names for p in rig.report.feedback_seen)


def test_a_gyro_at_rest_static_window_observes_the_gyros_too_against_the_earth_rate(rig_factory):
    rig = rig_factory()
    proc = from_mapping({"name": "t", "time_limit": 60, "latitude": 49.2, "gyro_at_rest": True, "steps": [
        {"command": "REMOVE_OFFSET", "time": 0.2}, {"command": "STATIC", "pos_ia": 0, "pos_oa": 90, "time": 0.4}]})
    run = run_module.Run(proc, plan_module.make_plan(proc, Limits(), TIMING), SETTINGS)
    assert Execution(rig, run).join() is None
    offset, static = ends(rig.report)[1], ends(rig.report)[2]
    earth = plan_module.earth_rate_at_rest(0.0, 90.0, 49.2, 0.0)
    assert static["kind"] == "accel" and static["force"] == pytest.approx(plan_module.static_reference(0.0, 90.0))
    assert static["triads"]["gyro_lo"]["reference"] == pytest.approx(earth)
    assert static["triads"]["gyro_lo"]["offset_removed"] == offset["offsets"]["gyro_lo"]
    kinds = {o.triad: o.kind for o in run.observations}
    assert kinds == {"acc1": "accel", "acc2": "accel", "acc3": "accel", "acc4": "accel",
                     "gyro_lo": "gyro", "gyro_hi": "gyro"}
    # The same frames re-averaged offline (the replay's path) give the same observations.
    sent = [(c, v) for c, v, _ in rig.frames.sent]
    again = window_module.evaluate(static, sent, LAYOUT)
    assert [(o.triad, o.kind) for o in again] == [(o.triad, o.kind) for o in run.observations]
    assert np.allclose([o.raw for o in again], [o.raw for o in run.observations])


def test_a_static_window_opens_only_after_the_move_and_its_settling_whenever_late_frames_come_in(rig_factory):
    rig = rig_factory(latency=0.25)            # every frame arrives 0.25 s after it was sampled
    run = procedure({"command": "STATIC", "pos_ia": 0, "pos_oa": 90, "time": 0.2})
    assert Execution(rig, run).join() is None
    spec = ends(rig.report)[1]
    stamps = {c: s for c, _, s in rig.frames.sent}
    first = stamps[spec["first_counter"]]
    # Frames sampled during the move arrived after it ended: still not in the window.
    assert first >= rig.table.motion_ended + TIMING.settle_time * 1e9 - 5e6
    assert spec["frames"] == 10


# --- rotations whose frames come late or slow -----------------------------------------------------------

def test_a_rotation_that_ends_before_late_frames_come_in_is_kept_when_they_were_measured_at_the_rate(rig_factory):
    # The table holds the rate only 0.05 s past the window; the frames come 0.25 s late.
    settings = dataclasses.replace(SETTINGS, stop_latency=0.05)
    rig = rig_factory(latency=0.25)
    run = procedure({"command": "ROTATE", "speed_oa": 10, "time": 0.2}, settings=settings)
    assert Execution(rig, run).join() is None
    assert rig.table.goals[-1].result().status == run_module.SUCCEEDED      # it ended on its own
    assert ends(rig.report)[1]["frames"] == 10


def test_a_late_steady_report_still_gets_a_window_inside_the_tables_hold(rig_factory):
    # The table holds the rate 0.1 s past the window from when it saw the rate steady; its report of that
    # comes 0.25 s later. A window timed from the report would catch the stop; timed from the table's own
    # states it lies inside the hold, its first frames already in when the report comes.
    settings = dataclasses.replace(SETTINGS, stop_latency=0.1)
    rig = rig_factory()
    rig.table.steady_report_delay = 0.25
    run = procedure({"command": "ROTATE", "speed_oa": 10, "time": 0.2}, settings=settings)
    assert Execution(rig, run).join() is None
    spec = ends(rig.report)[1]
    assert spec["frames"] == 10
    goal = rig.table.goals[-1]
    stamps = {c: s for c, _, s in rig.frames.sent}
    first = stamps[spec["first_counter"]]
    # From the table's steady time (its state at 50 Hz: within a state period), not from the report.
    assert goal.steady_wall_ns + settings.rate_settle_time * 1e9 - 5e6 <= first
    assert first <= goal.steady_wall_ns + (settings.rate_settle_time + 0.1) * 1e9


def test_a_rotation_cancel_answered_with_a_plain_abort_goes_on(rig_factory):
    rig = rig_factory()
    rig.table.cancel_answer = (run_module.ABORTED, 0, "aborted; axes stopped")
    run = procedure({"command": "ROTATE", "speed_oa": 10, "time": 0.2}, {"command": "MOVE", "pos_ia": 0, "pos_oa": 0})
    assert Execution(rig, run).join() is None
    assert [g.kind for g in rig.table.goals] == ["rotate", "move_to"]
    assert any("answered the cancel with an abort" in w for w in rig.report.warnings)


def test_a_rotation_stopped_by_somebody_else_ends_the_run_without_moving_again(rig_factory):
    # An operator's STOP (table/stop, code -12) as the sequencer cancels its rotation: the run must not go on
    # to its next move.
    rig = rig_factory()
    rig.table.cancel_answer = (run_module.ABORTED, -12, "stopped by table/stop (AB)")
    run = procedure({"command": "ROTATE", "speed_oa": 10, "time": 0.2}, {"command": "MOVE", "pos_ia": 0, "pos_oa": 0})
    error = Execution(rig, run).join()
    assert isinstance(error, run_module.Abort) and "stopped by table/stop" in str(error)
    assert [g.kind for g in rig.table.goals] == ["rotate"]


def test_a_stop_pressed_while_the_table_stands_ends_the_run_before_its_next_move(rig_factory):
    # STOP (table/stop) during a window at rest ends no goal: the table's stop_count tells the run.
    rig = rig_factory()
    run = procedure({"command": "STATIC", "pos_ia": 10, "pos_oa": 0, "time": 1.0},
                    {"command": "MOVE", "pos_ia": 0, "pos_oa": 0})
    execution = Execution(rig, run)
    wait_for(lambda: run.window is not None and run.window.frames, 10, "the window at rest")
    rig.table.stop(1.0)                       # somebody else's STOP
    error = execution.join()
    assert isinstance(error, run_module.Abort) and "stopped (table/stop)" in str(error)
    assert [g.kind for g in rig.table.goals] == ["move_to"]      # the STATIC's move; never the next


def test_a_stop_the_run_has_not_seen_yet_still_ends_it_before_its_next_move(rig_factory):
    # The STOP lands between two goals and the table's state that counts it has not reached the run yet (a
    # loaded machine): the next goal carries the stop count the run began with, and the table refuses it.
    rig = rig_factory()
    run = procedure({"command": "STATIC", "pos_ia": 10, "pos_oa": 0, "time": 0.5},
                    {"command": "MOVE", "pos_ia": 0, "pos_oa": 0})
    execution = Execution(rig, run)
    wait_for(lambda: run.window is not None and run.window.frames, 10, "the window at rest")
    rig.table.stops_shown = rig.table.stops   # its state goes on showing the count before the STOP
    rig.table.stop(1.0)
    error = execution.join()
    assert isinstance(error, run_module.Abort) and "stopped by table/stop" in str(error), error
    moves = [g for g in rig.table.goals if g.kind == "move_to"]
    assert len(moves) == 2 and [g.stops for g in moves] == [0, 0]
    assert moves[1].started is None and rig.table.pose == [10.0, 0.0]     # the second never moved


def test_an_abort_on_a_lost_controller_link_waits_to_see_the_axes_stand(rig_factory):
    rig = rig_factory()
    run = procedure({"command": "STATIC", "pos_ia": 10, "pos_oa": 0, "time": 2.0})
    execution = Execution(rig, run)
    wait_for(lambda: run.window is not None and run.window.frames, 10, "the window at rest")
    rig.table.connected = False               # the table node lost its link (and sent AB)
    wait_for(lambda: any(w.startswith("table/stop:") for w in rig.report.warnings), 10, "the abort's stop")
    assert execution.thread.is_alive()        # waiting to see the axes stand
    rig.table.connected = True                # ... and reconnected
    error = execution.join()
    assert isinstance(error, run_module.Abort) and "not connected" in str(error)
    assert "the table reconnected: its axes stand" in rig.report.warnings


def test_frames_slower_than_the_layout_says_abort_a_rotation_that_ended_before_its_window(rig_factory):
    settings = dataclasses.replace(SETTINGS, stop_latency=0.05)
    rig = rig_factory(rate_hz=LAYOUT.rate_hz / 2)
    run = procedure({"command": "ROTATE", "speed_oa": 10, "time": 0.4}, settings=settings)
    error = Execution(rig, run).join()
    assert isinstance(error, run_module.Abort) and "left its rate during the averaging window of step 1" in str(error)
    assert rig.report.events[-1][:2] == (run_module.ABORT, 1) and not run.observations


# --- aborts and cancel ----------------------------------------------------------------------------------

def fault_rejected(rig):
    rig.table.reject.add("move_to")


def fault_goal_fails(rig):
    rig.table.fail["move_to"] = 7


def fault_stream_lost(rig):
    rig.frames.paused = True


def fault_controller_error(rig):
    rig.table.error = (102, "AXIS-1 AMPLIFIER FAULT DETECTED")


def fault_action_missing(rig):
    rig.table.missing_action = "table/rotate"


@pytest.mark.parametrize("fault, reason", [
    (fault_rejected, "table error: table/move_to rejected the goal"),
    (fault_goal_fails, "table error: table/move_to ended with status 6, error 7"),
    (fault_stream_lost, "sensor stream lost: no raw frame for more than 0.3 s"),
    (fault_controller_error, "table error 102: AXIS-1 AMPLIFIER FAULT DETECTED"),
    (fault_action_missing, "the table action table/rotate is not available"),
])
def test_each_abort_names_its_reason_stops_the_table_and_keeps_what_was_observed(rig_factory, fault, reason):
    rig = rig_factory()
    run = procedure({"command": "STATIC", "pos_ia": 0, "pos_oa": 0, "time": 0.2},
                    {"command": "STATIC", "pos_ia": 0, "pos_oa": 90, "time": 0.2})
    fault_at_start = fault is fault_action_missing
    if fault_at_start:
        fault(rig)
    execution = Execution(rig, run)
    if not fault_at_start:
        wait_for(lambda: len(ends(rig.report)) == 1, 10, "the first STATIC")
        fault(rig)
    error = execution.join()
    assert isinstance(error, run_module.Abort) and not error.canceled
    assert str(error).startswith(reason), str(error)
    assert rig.report.events[-1] == (run_module.ABORT, run.step_index, str(error), None)
    assert run.step_index == (0 if fault_at_start else 2)          # 0: before the first step
    assert len(run.observations) == (0 if fault_at_start else 4)           # the first STATIC's, kept
    assert rig.runner.run is None and not rig.table.moving


def test_a_time_limit_stops_the_table_mid_rotation(rig_factory):
    rig = rig_factory()
    run = procedure({"command": "ROTATE", "speed_ia": 10, "time": 5}, time_limit=1.0)
    error = Execution(rig, run).join()
    assert isinstance(error, run_module.Abort) and str(error).startswith("time limit 1 s exceeded")
    goal = rig.table.goals[-1]
    assert goal.cancel_requested and goal.result().status == run_module.CANCELED and not rig.table.moving


def test_cancel_during_a_rotation_ends_the_run_as_canceled_with_the_table_stopped(rig_factory):
    rig = rig_factory()
    asked = threading.Event()
    run = procedure({"command": "STATIC", "pos_ia": 0, "pos_oa": 0, "time": 0.2},
                    {"command": "ROTATE", "speed_ia": 10, "time": 5})
    run.canceled = asked.is_set
    execution = Execution(rig, run)
    wait_for(lambda: rig.table.goals and rig.table.goals[-1].steady(), 10, "the rotation")
    asked.set()
    error = execution.join()
    assert isinstance(error, run_module.Abort) and error.canceled and "canceled by the client" in str(error)
    assert rig.table.goals[-1].result().status == run_module.CANCELED and not rig.table.moving
    assert [e[0] for e in rig.report.events] == [run_module.START, run_module.END, run_module.START, run_module.ABORT]
    assert {o.step for o in run.observations} == {1}


def test_a_node_shutting_down_ends_the_run_without_waiting_on_the_table(rig_factory):
    rig = rig_factory()
    run = procedure({"command": "WAIT", "time": 30})
    execution = Execution(rig, run)
    wait_for(lambda: rig.report.events, 5, "the WAIT")
    rig.runner.close()
    error = execution.join(5)
    assert isinstance(error, run_module.Abort) and "shutting down" in str(error)
    assert rig.report.events[-1][0] == run_module.START                      # no ABORT event from a dying node


# --- counter restarts -----------------------------------------------------------------------------------

def window_open(rig, frames=3):
    run = rig.runner.run
    return run is not None and run.window is not None and len(run.window.frames) >= frames


def test_a_counter_restart_inside_a_static_window_discards_it_and_takes_it_again(rig_factory):
    rig = rig_factory()
    run = procedure({"command": "STATIC", "pos_ia": 0, "pos_oa": 0, "time": 0.4})
    execution = Execution(rig, run)
    wait_for(lambda: window_open(rig), 10, "the window")
    rig.frames.restart_counter()
    assert execution.join() is None
    spec = ends(rig.report)[1]
    assert spec["counter_epoch"] == 1 and spec["frames"] == 20 and spec["first_counter"] < 20
    assert run.counter_restarts == 1
    assert any("counter restarted" in w for w in rig.report.warnings)
    assert any("taken again" in w for w in rig.report.warnings)
    # Offline, the spec finds the same frames again among the whole stream, the old counters included.
    epochs = replay.counter_epochs([(c, v) for c, v, _ in rig.frames.sent])
    assert len(epochs) == 2
    again = window_module.evaluate(spec, epochs[spec["counter_epoch"]], LAYOUT)
    assert np.allclose([o.raw for o in again], [o.raw for o in run.observations])
    stale = window_module.evaluate(spec, [(c, v) for c, v, _ in rig.frames.sent], LAYOUT)   # both epochs mixed
    assert not np.allclose([o.raw for o in stale], [o.raw for o in run.observations])


def test_a_counter_restart_inside_a_rotation_window_aborts_the_step_with_that_reason(rig_factory):
    rig = rig_factory()
    run = procedure({"command": "ROTATE", "speed_ia": 10, "time": 0.6})
    execution = Execution(rig, run)
    wait_for(lambda: window_open(rig), 10, "the window")
    rig.frames.restart_counter()
    error = execution.join()
    assert isinstance(error, run_module.Abort) and "sensor counter restarted during the averaging window" in str(error)
    assert rig.table.goals[-1].result().status == run_module.CANCELED and not run.observations


def test_a_counter_restart_between_windows_is_reported_and_the_run_goes_on(rig_factory):
    rig = rig_factory()
    run = procedure({"command": "WAIT", "time": 0.3}, {"command": "STATIC", "pos_ia": 0, "pos_oa": 0, "time": 0.2})
    execution = Execution(rig, run)
    wait_for(lambda: rig.report.events and (run.last_counter or 0) > 3, 5, "the WAIT and frames")
    rig.frames.restart_counter()
    assert execution.join() is None
    assert run.counter_restarts == 1 and len(rig.report.warnings) == 1
    spec = ends(rig.report)[2]
    assert spec["counter_epoch"] == 1 and spec["frames"] == 10
