"""The run of a procedure, step by step, against a table and a frame stream behind small interfaces (no ROS)."""

import bisect
import collections
import dataclasses
import threading
import time
from typing import Protocol

import numpy as np

from calib_sequencer import plan as plan_module
from calib_sequencer import window as window_module

# Step events, numbered as calib_interfaces/StepEvent numbers them.
START, END, ABORT = 0, 1, 2
# Goal states, numbered as action_msgs/GoalStatus numbers them (they appear in abort reasons).
SUCCEEDED, CANCELED, ABORTED = 4, 5, 6
# A window at rest broken by a counter restart is taken again at most this often before the step aborts.
MAX_RETAKES = 3
# rotary_table's result codes (docs/contracts.md) of a goal that somebody else ended: an operator's
# table/stop (-12), a pre-empting goal (-11), the table node shutting down (-18). After one of them the run
# ends: it must not go on to move a table that was stopped on purpose.
STOPPED_BY_OTHERS = (-11, -12, -18)
STOP_CONFIRM_S = 5.0         # an abort with the controller's link down waits this long to see the axes stand
RECENT_FRAMES_S = 5.0        # frames kept for a window that opens in the past (see Runner.recent_frames)
TABLE_COMMANDS = ("HOME", "MOVE", "STATIC", "ROTATE")


class Abort(Exception):
    """Ends a run early; the reason goes into the result, the ABORT step event and the log."""

    def __init__(self, reason, canceled=False):
        super().__init__(reason)
        self.canceled = canceled


@dataclasses.dataclass(frozen=True)
class TableState:
    """What the runner reads of the table's state (calib_interfaces/TableState without its header)."""

    stamp_ns: int
    connected: bool = True
    inner_position: float = 0.0
    outer_position: float = 0.0
    inner_velocity: float = 0.0
    outer_velocity: float = 0.0
    inner_moving: bool = False
    outer_moving: bool = False
    last_error_code: int = 0
    last_error_text: str = ""
    outer_wrap: float = 0.0          # deg of outer travel from home, every turn counted
    stop_count: int = 0              # table/stop calls the table node has had

    @property
    def standing(self):
        return self.connected and not (self.inner_moving or self.outer_moving)


@dataclasses.dataclass(frozen=True)
class GoalResult:
    """How a table goal ended: its goal status (SUCCEEDED, CANCELED, ABORTED...) and the table's result."""

    status: int
    success: bool
    error_code: int = 0
    message: str = ""


class TableGoal(Protocol):
    """One goal sent to the table; the table calls the runner's notify() whenever any of this changes."""

    def accepted(self) -> bool | None:
        """None until the table answered, then whether it took the goal."""

    def steady(self) -> bool:
        """A rotation: true once the table reported both rates steady."""

    def result(self) -> GoalResult | None:
        """None while the goal runs."""

    def cancel(self) -> None:
        """Asks the table to end the goal (a rotation: ST with the configured deceleration)."""


class Table(Protocol):
    """The rotary table as the runner commands it (the node implements it with the table/* actions)."""

    def missing(self, timeout: float) -> str | None:
        """The name of the first table action not available within timeout s; None when all are."""

    # stops: the table's stop_count the run began with; the table refuses the goal when it has had a table/stop
    # since (this run's view of its state may lag behind a STOP between two goals). None: not checked.

    def home(self, stops: int | None = None) -> TableGoal: ...

    def move_to(self, inner: float, outer: float, stops: int | None = None) -> TableGoal: ...

    def rotate(self, inner_rate: float, outer_rate: float, duration: float, stops: int | None = None) -> TableGoal: ...

    def stop(self, timeout: float) -> str | None:
        """Stops every axis at once (AB); the table's answer, None when it did not answer."""


@dataclasses.dataclass
class Progress:
    """The run's feedback: step, time elapsed and to go, what the step does, the live average of its window."""

    step_index: int
    step_count: int
    command: str
    elapsed: float
    remaining: float
    state: str
    live_names: list = dataclasses.field(default_factory=list)
    live_average: list = dataclasses.field(default_factory=list)


class Report(Protocol):
    """Where the runner's step events, feedback and warnings go (the node: topic, action feedback, log)."""

    def event(self, kind: int, index: int, message: str, observation_yaml: str = "") -> None: ...

    def feedback(self, progress: Progress) -> None: ...

    def warning(self, text: str) -> None: ...


@dataclasses.dataclass(frozen=True)
class Settings:
    """The sequencer's parameters a run uses (s, and deg/s for the rate tolerance)."""

    rate_settle_time: float = 0.3
    stop_latency: float = 1.0
    stream_timeout: float = 1.0
    command_margin: float = 20.0
    server_timeout: float = 10.0
    rate_tolerance: float = 0.1      # rotary_table's steady tolerance


class Run:
    """The state of the run in progress: its procedure, plan, window and what it has observed."""

    def __init__(self, procedure, plan, settings=Settings(), canceled=lambda: False):
        self.procedure = procedure
        self.plan = plan
        self.settings = settings
        self.canceled = canceled      # the client asked to cancel
        self.started = time.monotonic()
        self.window = None
        self.observations = []
        self.offsets = {}            # gyro triad -> bias removed from later gyro windows
        self.table_goal = None       # the table goal in progress (to cancel on abort)
        self.step_index = 0
        self.step_started = self.started
        self.initial_error = 0
        self.initial_stops = None    # the table's stop_count as the run began
        self.last_counter = None     # of the run's previous frame
        self.counter_restarts = 0    # the sensor counter started again during the run
        self.rejected_frames = 0     # damaged frames left out of the averages (summed over triads)
        self.window_restarted = False
        # Called once the run's last observation is in (the node sends the solve then, the table may still move).
        self.observed = None

    def elapsed(self):
        return time.monotonic() - self.started


class Runner:
    """Runs procedures on a table, averaging windows of the frames it is given; one run at a time.

    The frame stream and the table state come in through on_frame and on_table_state (from any thread);
    everything the table does wakes the waiting run through notify.
    """

    def __init__(self, table, report, layout, clock_ns=time.time_ns):
        self.table = table
        self.report = report
        self.layout = layout
        self.clock_ns = clock_ns     # the clock frames and table states are stamped with (ns)
        self.condition = threading.Condition()
        self.run = None
        self.closing = False
        self.last_frame_time = None
        self.table_state = None
        self.table_history = collections.deque(maxlen=1200)   # (stamp ns, inner, outer velocity), 2 min at 10 Hz
        # The last frames (counter, values, stamp ns): a window that opens at a time already past (a
        # rotation's, anchored at the table's own steady time) takes them from here.
        self.recent_frames = collections.deque(maxlen=max(1, int(RECENT_FRAMES_S * layout.rate_hz)))

    # --- what comes in -------------------------------------------------------------------------------------

    def on_frame(self, counter, values, stamp_ns):
        """A raw frame: its sample counter, its values in layout order, its sample time (ns)."""
        restarted = None
        with self.condition:
            self.last_frame_time = time.monotonic()
            run = self.run
            if run is not None:
                if run.last_counter is not None and counter <= run.last_counter:
                    restarted = (run.last_counter, run.step_index)
                    self._restart_window(run, stamp_ns)
                    self.recent_frames.clear()       # they follow the old counter
                run.last_counter = counter
                self.recent_frames.append((counter, values, stamp_ns))
                window = run.window
                if window is not None:
                    window.add(counter, values, stamp_ns)
                    if window.first_counter is not None and window.epoch is None:
                        window.epoch = run.counter_restarts
            self.condition.notify_all()
        if restarted is not None:
            self.report.warning(f"sensor counter restarted at step {restarted[1]}: frame {counter} after "
                                f"{restarted[0]} (counter restart {run.counter_restarts} of the run)")

    @staticmethod
    def _restart_window(run, stamp_ns):
        """A restart inside an open window: its frames no longer follow one counter, so it starts again here."""
        run.counter_restarts += 1
        window = run.window
        if window is not None and window.first_counter is not None and not window.complete:
            run.window = window_module.Window(window.kind, window.count)
            run.window.arm(stamp_ns)
            run.window_restarted = True

    def on_table_state(self, state):
        with self.condition:
            self.table_state = state
            self.table_history.append((state.stamp_ns, state.inner_velocity, state.outer_velocity))
            self.condition.notify_all()

    def notify(self, *_):
        with self.condition:
            self.condition.notify_all()

    def close(self):
        """The node shuts down: the run in progress ends at its next check."""
        self.closing = True
        self.notify()

    # --- the run -------------------------------------------------------------------------------------------

    def begin(self, run):
        """Makes a run the current one (frames from now on count for it)."""
        state = self.table_state
        run.initial_error = state.last_error_code if state is not None else 0
        run.initial_stops = state.stop_count if state is not None else None
        with self.condition:
            self.run = run

    def execute(self, run):
        """Runs every step of a begun run; raises Abort (or a fault) after stopping the table and telling why."""
        try:
            self._wait_ready(run)
            last = max((i for i, p in enumerate(run.plan.steps) if p.kind is not None), default=None)
            for i, planned in enumerate(run.plan.steps):
                self._run_step(run, planned)
                if i == last and run.observed is not None:
                    run.observed()
        except Exception as error:
            reason = str(error) if isinstance(error, Abort) else repr(error)
            self._end_aborted(run, reason)
            raise
        finally:
            self.end(run)

    def end(self, run):
        with self.condition:
            if self.run is run:
                self.run = None
            run.window = None

    def _end_aborted(self, run, reason):
        """Stops the table and records the ABORT event; a dying node skips what it cannot do."""
        for action in (lambda: self._stop_table(run), lambda: self.report.event(ABORT, run.step_index, reason)):
            if self.closing:
                break
            try:
                action()
            except Exception as error:  # noqa: BLE001 - the data must still be kept
                self.report.warning(f"while aborting: {error!r}")

    # --- waiting, with every abort condition checked ------------------------------------------------------

    def _check(self, run):
        if self.closing:
            raise Abort("the node is shutting down")
        if run.canceled():
            raise Abort("canceled by the client", canceled=True)
        if run.elapsed() > run.procedure.time_limit:
            raise Abort(f"time limit {run.procedure.time_limit:g} s exceeded ({run.elapsed():.1f} s)")
        if not self._stream_alive(run):
            raise Abort(f"sensor stream lost: no raw frame for more than {run.settings.stream_timeout:g} s")
        state = self.table_state
        if state is not None:
            if run.initial_stops is None:
                run.initial_stops = state.stop_count       # the first state seen in this run
            elif state.stop_count != run.initial_stops:
                # An operator's STOP (or any table/stop) while the run stood between goals: the run must
                # not go on to move the table again.
                raise Abort("the table was stopped (table/stop) during the run")
            if not state.connected:
                raise Abort("table error: the controller is not connected")
            if state.last_error_code not in (0, run.initial_error):
                raise Abort(f"table error {state.last_error_code}: {state.last_error_text}")

    def _wait(self, run, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        with self.condition:
            while True:
                value = predicate()
                if value:
                    return value
                self._check(run)
                if time.monotonic() > deadline:
                    raise Abort(f"timed out after {timeout:.1f} s waiting for {what}")
                self.condition.wait(0.05)

    def _wait_ready(self, run):
        timeout = run.settings.server_timeout
        # A procedure of waits and offsets only (a noise record, say) needs no table.
        if any(s.command in TABLE_COMMANDS for s in run.procedure.steps):
            missing = self.table.missing(timeout)
            if missing is not None:
                raise Abort(f"the table action {missing} is not available")
        deadline = time.monotonic() + timeout
        with self.condition:
            while not self._stream_alive(run):
                if self.closing or time.monotonic() > deadline:
                    raise Abort(f"sensor stream lost: no raw frame on imu/raw_frame within {timeout:g} s")
                self.condition.wait(0.05)

    def _stream_alive(self, run):
        last = self.last_frame_time
        return last is not None and time.monotonic() - last <= run.settings.stream_timeout

    # --- steps --------------------------------------------------------------------------------------------

    def _run_step(self, run, planned):
        step = planned.step
        run.step_index = step.index
        run.step_started = time.monotonic()
        self._check(run)
        self.report.event(START, step.index, "")
        self._feedback(run, "starting")
        observation_yaml = ""
        if step.command == "HOME":
            self._table_goal(run, self.table.home(stops=run.initial_stops), planned.duration, "home")
        elif step.command == "MOVE":
            self._move_to(run, step.pos_ia, step.pos_oa, planned)
        elif step.command == "WAIT":
            end = time.monotonic() + step.time
            self._wait(run, lambda: time.monotonic() >= end, step.time + 1.0, "the end of the wait")
        elif step.command in ("STATIC", "REMOVE_OFFSET"):
            if step.command == "STATIC":
                self._move_to(run, step.pos_ia, step.pos_oa, planned)
            observation_yaml = self._average(run, planned, skip_time=planned.settle)
        elif step.command == "ROTATE":
            if step.pos_ia is not None:
                self._move_to(run, step.pos_ia, step.pos_oa, planned)
            observation_yaml = self._rotate_and_average(run, planned)
        self.report.event(END, step.index, "ok", observation_yaml)

    def _move_to(self, run, inner, outer, planned):
        state = self.table_state
        if state is not None and state.standing \
                and abs(state.inner_position - inner) < 1e-3 and abs(state.outer_position - outer) < 1e-3:
            return
        self._table_goal(run, self.table.move_to(float(inner), float(outer), stops=run.initial_stops),
                         planned.duration, "move_to")

    def _table_goal(self, run, goal, planned_duration, name, wait_result=True):
        """Waits for a table goal's acceptance (and result); a failure aborts the run."""
        self._wait(run, lambda: goal.accepted() is not None, run.settings.server_timeout,
                   f"table/{name} to accept the goal")
        if not goal.accepted():
            raise Abort(f"table error: table/{name} rejected the goal")
        run.table_goal = goal
        if not wait_result:
            return goal
        self._wait(run, lambda: goal.result() is not None, planned_duration + run.settings.command_margin,
                   f"table/{name} to finish")
        run.table_goal = None
        self._table_result(goal, name)
        return goal

    @staticmethod
    def _table_result(goal, name):
        result = goal.result()
        if result.status != SUCCEEDED or not result.success:
            raise Abort(f"table error: table/{name} ended with status {result.status}, "
                        f"error {result.error_code}: {result.message}")

    def _triads(self, kind):
        return window_module.triads_of(self.layout, kind)

    def _open_window(self, run, kind, duration, skip_time, since_ns=None):
        """A window that opens skip_time after since_ns (when the condition began to hold; default now) and
        lasts duration, in frames. Frames already in with sample times from then on are taken at once."""
        window = window_module.Window(kind, round(duration * self.layout.rate_hz))
        window.arm((self.clock_ns() if since_ns is None else since_ns) + int(skip_time * 1e9))
        with self.condition:
            for counter, values, stamp in self.recent_frames:
                window.add(counter, values, stamp)
            if window.first_counter is not None and window.epoch is None:
                window.epoch = run.counter_restarts
            run.window = window
            run.window_restarted = False
        return window

    def _steady_since(self, rates, tolerance):
        """The stamp (ns) of the first table state of the latest run of states at both rates, or None when the
        latest state is not at them. The table starts its hold at the first poll it sees steady; its report
        comes later (by as much as the graph's latency), so a window timed from the report could outlast
        the hold."""
        since = None
        for stamp, inner, outer in reversed(self.table_history):
            if abs(inner - rates[0]) > tolerance or abs(outer - rates[1]) > tolerance:
                break
            since = stamp
        return since

    def _collect(self, run, timeout, check_table=None):
        """Waits for the window's last frame, sending the live average as feedback; returns the window.

        A window at rest broken by a counter restart is taken again (the table still stands); a rotation's
        cannot be (the table ends the rotation on its own time), so that step aborts.
        """
        deadline = time.monotonic() + timeout
        next_feedback = 0.0
        retakes = 0
        while True:
            with self.condition:
                window, restarted = run.window, run.window_restarted
                run.window_restarted = False
            if restarted:
                if window.kind == "gyro":
                    raise Abort(f"sensor counter restarted during the averaging window of step {run.step_index}: "
                                f"a rotation's window cannot be taken again")
                retakes += 1
                if retakes > MAX_RETAKES:
                    raise Abort(f"sensor counter restarted {retakes} times during the averaging window of "
                                f"step {run.step_index}")
                self.report.warning(f"step {run.step_index}: the window in progress was discarded (sensor "
                                    f"counter restart) and is taken again")
                deadline = max(deadline, time.monotonic() + window.count / self.layout.rate_hz
                               + run.settings.command_margin)
            if window.complete:
                break
            if check_table is not None:
                check_table()
            now = time.monotonic()
            if now > deadline:
                raise Abort(f"timed out after {timeout:.1f} s waiting for the averaging window")
            if now >= next_feedback:
                self._feedback(run, "averaging" if window.frames else "settling", window)
                next_feedback = now + 0.25
            self._wait(run, lambda: run.window.complete or run.window_restarted or time.monotonic() >= next_feedback,
                       max(0.0, deadline - time.monotonic()) + 0.1, "the averaging window")
        with self.condition:
            run.window = None
        return window

    def _average(self, run, planned, skip_time):
        """A window at rest: STATIC -> accel observations (and gyro ones with gyro_at_rest), REMOVE_OFFSET -> the
        gyro offsets."""
        step = planned.step
        kind = window_module.KIND_OF_COMMAND[step.command]
        self._open_window(run, kind, step.time, skip_time)
        window = self._collect(run, skip_time + step.time + run.settings.command_margin)
        triads = self._triads(kind)
        pose = planned.window_pose
        if kind == "accel":
            references = {t.name: planned.reference for t in triads}
            force = None
            if planned.gyro_reference is not None:
                # gyro_at_rest: the gyros average the same frames against the Earth rate at the pose, their
                # offsets removed as in the rotations; the force (gravity) is the g-sensitivity's input.
                gyros = self._triads("gyro")
                triads = triads + gyros
                references.update({t.name: planned.gyro_reference for t in gyros})
                force = planned.reference
            spec = window_module.window_spec(step.index, kind, window, self.layout.rate_hz, triads,
                                             references=references, offsets=run.offsets, pose=pose,
                                             speed=(0.0, 0.0), force=force)
            spec = self._with_epoch(window, spec)
            run.observations.extend(self._evaluate(run, spec, window))
        else:
            earth = plan_module.earth_rate_at_rest(*pose, run.procedure.latitude, run.procedure.heading)
            spec = window_module.window_spec(step.index, kind, window, self.layout.rate_hz, triads,
                                             references={t.name: earth for t in triads}, pose=pose)
            spec = self._with_epoch(window, spec)
            offsets = self._evaluate(run, spec, window)
            run.offsets.update(offsets)
            spec["offsets"] = {name: [float(v) for v in value] for name, value in offsets.items()}
        return window_module.dump_spec(spec)

    def _evaluate(self, run, spec, window):
        """The window's observations (offsets); damaged frames it left out go into the spec, the log and the count."""
        rejected = {}
        results = window_module.evaluate(spec, window.frames, self.layout, rejected)
        if rejected:
            spec["rejected_frames"] = rejected
            run.rejected_frames += sum(rejected.values())
            self.report.warning(f"step {spec['step']}: damaged frames left out of the averages: "
                                + ", ".join(f"{name} {n}" for name, n in rejected.items()))
        return results

    @staticmethod
    def _with_epoch(window, spec):
        # Counters repeat after a restart: the spec names which run of counters (none: before any restart).
        if window.epoch:
            spec["counter_epoch"] = int(window.epoch)
        return spec

    def _rotate_and_average(self, run, planned):
        step = planned.step
        settings = run.settings
        # The table ends the rotation itself stop_latency after the window should have ended (the plan's
        # allowance, inside the cable-wrap check): a sequencer that dies mid-rotation leaves no table spinning.
        hold = settings.rate_settle_time + step.time + settings.stop_latency
        goal = self._table_goal(run, self.table.rotate(float(step.speed_ia), float(step.speed_oa), hold,
                                                      stops=run.initial_stops),
                                planned.duration, "rotate", wait_result=False)
        ramp = planned.settle - settings.rate_settle_time
        self._wait(run, lambda: goal.steady() or goal.result() is not None, ramp + settings.command_margin,
                   "a steady rate")
        if goal.result() is not None:
            self._table_result(goal, "rotate")
            raise Abort("table error: table/rotate ended before the rate was steady")
        rates = (step.speed_ia, step.speed_oa)
        since = self._steady_since(rates, settings.rate_tolerance)
        self._open_window(run, "gyro", step.time, settings.rate_settle_time,
                          since_ns=None if since is None else min(since, self.clock_ns()))
        state = self.table_state

        def table_failed():
            if goal.result() is not None:
                self._table_result(goal, "rotate")   # raises unless the rotation ended well

        window = self._collect(run, settings.rate_settle_time + step.time + settings.command_margin, table_failed)
        # The rate is no longer needed: stop at once (cancel = ST with the configured deceleration). The
        # window's frames were all received before it, so the stop cannot reach into them.
        goal.cancel()
        # Every frame of the window measured at the rate, by the table's own states around it (waited for:
        # they may come in after the frames): a window that caught the stop would bias the gyro's scale.
        last = window.stamps[-1]
        self._wait(run, lambda: self.table_history and self.table_history[-1][0] >= last, settings.command_margin,
                   "the table's state after the averaging window")
        if not self.rate_held(window.stamps, rates, settings.rate_tolerance):
            raise Abort(f"the table left its rate during the averaging window of step {step.index}: frames of "
                        f"the window were measured after the rotation ended (does the unit stream at "
                        f"{self.layout.rate_hz:g} Hz as its layout says?)")
        pose = planned.window_pose
        if state is not None:
            pose = (state.inner_position + step.speed_ia * settings.rate_settle_time,
                    state.outer_position + step.speed_oa * settings.rate_settle_time)
        if step.reference is None:
            reference = plan_module.rotation_reference(*pose, step.speed_ia, step.speed_oa, step.time,
                                                       run.procedure.latitude, run.procedure.heading)
        else:
            reference = np.array(step.reference)
        force = plan_module.mean_specific_force(*pose, step.speed_ia, step.speed_oa, step.time)
        triads = self._triads("gyro")
        spec = window_module.window_spec(step.index, "gyro", window, self.layout.rate_hz, triads,
                                         references={t.name: reference for t in triads},
                                         offsets=run.offsets, pose=pose, speed=(step.speed_ia, step.speed_oa),
                                         force=force)
        spec = self._with_epoch(window, spec)
        run.observations.extend(self._evaluate(run, spec, window))
        self._wait(run, lambda: goal.result() is not None, settings.command_margin, "the table to stop the rotation")
        run.table_goal = None
        result = goal.result()
        if result.status not in (CANCELED, SUCCEEDED):
            # What the cancel asked for is a standing table; an abort without a controller error (code <= 0)
            # that leaves it standing is that, whatever the table calls it; but not one somebody else caused.
            if result.status != ABORTED or result.error_code > 0 or result.error_code in STOPPED_BY_OTHERS:
                raise Abort(f"table error: table/rotate ended with status {result.status}, "
                            f"error {result.error_code}: {result.message}")
            self._wait(run, self._table_standing, 2.0 + settings.command_margin, "the table to stand")
            self.report.warning(f"table/rotate answered the cancel with an abort ({result.message}); "
                                f"the table stands: the run goes on")
        return window_module.dump_spec(spec)

    def rate_held(self, stamps, rates, tolerance):
        """True when, at every sample time, the table's latest state before it showed the axes at their rates."""
        history = list(self.table_history)
        times = [t for t, _, _ in history]
        for stamp in stamps:
            k = bisect.bisect_right(times, stamp) - 1
            if stamp is None or k < 0:
                return False
            _, inner, outer = history[k]
            if abs(inner - rates[0]) > tolerance or abs(outer - rates[1]) > tolerance:
                return False
        return True

    def _table_standing(self):
        state = self.table_state
        return state is not None and state.standing

    def _stop_table(self, run):
        """Stops the table: cancels the goal in progress (ST, waited for), AB through stop if it still moves."""
        goal = run.table_goal
        run.table_goal = None
        if goal is not None:
            goal.cancel()
            deadline = time.monotonic() + 5.0
            with self.condition:
                while goal.result() is None and not self.closing and time.monotonic() < deadline:
                    self.condition.wait(0.1)
        state = self.table_state
        moving = state is None or not state.standing
        if (goal is not None and goal.result() is None) or moving:
            answer = self.table.stop(2.0)
            if answer is None:
                self.report.warning("table/stop did not answer: cannot confirm the table stopped")
            else:
                self.report.warning(f"table/stop: {answer}")
        state = self.table_state
        if state is not None and not state.connected:
            # The link is down (the table node sent AB as it lost it, and reconnects): wait a little for a
            # state that shows the axes standing, so that the recording ends with it.
            deadline = time.monotonic() + STOP_CONFIRM_S
            with self.condition:
                while not self._table_standing() and not self.closing and time.monotonic() < deadline:
                    self.condition.wait(0.1)
            if self._table_standing():
                self.report.warning("the table reconnected: its axes stand")
            else:
                self.report.warning(f"the controller is not connected: cannot confirm the table stopped "
                                    f"(waited {STOP_CONFIRM_S:g} s)")

    # --- feedback -----------------------------------------------------------------------------------------

    def _feedback(self, run, state, window=None):
        index = run.step_index
        planned = run.plan.steps[index - 1]
        in_step = time.monotonic() - run.step_started
        progress = Progress(step_index=index, step_count=len(run.plan.steps), command=planned.step.command,
                            elapsed=run.elapsed(),
                            remaining=run.plan.remaining_after(index) + max(0.0, planned.duration - in_step),
                            state=state)
        if window is not None:
            mean = window.mean_values()
            if mean is not None:
                for triad in self._triads(window.kind):
                    values = mean[list(triad.indices)] - run.offsets.get(triad.name, 0.0) \
                        if window.kind == "gyro" else mean[list(triad.indices)]
                    progress.live_names.extend(f"{triad.name}.{axis}" for axis in "xyz")
                    progress.live_average.extend(float(v) for v in values)
        self.report.feedback(progress)
