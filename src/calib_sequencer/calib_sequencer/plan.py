"""The simulated plan of a whole run: motion profiles, cable wrap, references and time, checked before anything moves."""

import dataclasses

import numpy as np
from autocal_core import kinematics
from rotary_table import profile
from rotary_table.limits import WrapTracker

from calib_sequencer.procedure import Issue, ProcedureError


@dataclasses.dataclass(frozen=True)
class Timing:
    """The sequencer's own waits: part of the physical minimum, configured, never idle time."""

    settle_time: float = 0.5         # s at rest after a move before a STATIC/REMOVE_OFFSET window
    rate_settle_time: float = 0.3    # s after the table reports a steady rate before a ROTATE window
    stop_latency: float = 1.0        # s a rotation is held past its window before the table stops itself
    home_search_time: float = 0.3    # s the controller's home search spends at home after driving there
    table_rotate_slack: float = 0.5  # s rotary_table adds to a rotation's hold in its own wrap check (3 polls + 0.2)


@dataclasses.dataclass(frozen=True)
class PlannedStep:
    """One step as the plan sees it: when it runs, how long, where the table is, what it observes."""

    step: object                     # procedure.Step
    start: float                     # s since the run started
    duration: float
    motion: float                    # s of motion profiles (moves, ramps, stops)
    latency: float                   # s a rotation may be held past its window (cable wrap only, not time)
    settle: float                    # s of settling (at rest, or to a steady rate)
    window: float                    # s of averaging (or of waiting, for WAIT)
    pose_before: tuple               # (inner, outer) deg
    pose_after: tuple
    window_pose: tuple | None        # (inner, outer) when the averaging window starts
    outer_peak: float                # largest |outer angle| (cable wrap) reached during the step
    kind: str | None                 # accel (STATIC), gyro (ROTATE), or None
    reference: np.ndarray | None     # 3 values in g or deg/s, sensor frame
    automatic_reference: bool
    gyro_reference: np.ndarray | None = None   # STATIC with gyro_at_rest: what the gyros read at rest (deg/s)


@dataclasses.dataclass(frozen=True)
class Plan:
    """The run as planned; `issues` lists every limit the run would break (empty: it may run)."""

    procedure: object
    steps: tuple
    total_time: float
    max_wrap: float
    issues: tuple

    @property
    def physical_minimum(self):
        """Seconds of averaging, waits, settling and motion profiles at the limits: no latency, no idle time."""
        return sum(p.duration for p in self.steps)

    def remaining_after(self, index):
        """Planned seconds left once step `index` (1-based) is done."""
        return sum(p.duration for p in self.steps[index:])


def static_reference(pos_ia, pos_oa, mount=None):
    """What an ideal accelerometer reads at rest in a pose (g, sensor axes)."""
    return kinematics.specific_force(pos_ia, pos_oa, mount)


def rotation_reference(pos_ia, pos_oa, speed_ia, speed_oa, duration, latitude=None, heading=0.0, mount=None,
                       samples=201):
    """The mean over an averaging window of what an ideal gyro reads while the axes turn (deg/s).

    Without Earth rate the reading is constant for one turning axis; with it, or with both axes turning, it
    changes with the angles, so the window's mean is the honest reference.
    """
    t = np.linspace(0.0, duration, samples) if duration > 0 else np.zeros(1)
    rates = kinematics.angular_rates(pos_ia + speed_ia * t, pos_oa + speed_oa * t, speed_ia, speed_oa, mount,
                                     latitude, heading if heading is not None else 0.0)
    return np.mean(rates, axis=0)


def mean_specific_force(pos_ia, pos_oa, speed_ia, speed_oa, duration, mount=None, samples=201):
    """The mean over a window of the specific force (g, sensor axes) while the axes turn (g-sensitivity input)."""
    t = np.linspace(0.0, duration, samples) if duration > 0 else np.zeros(1)
    return np.mean(kinematics.specific_forces(pos_ia + speed_ia * t, pos_oa + speed_oa * t, mount), axis=0)


def earth_rate_at_rest(pos_ia, pos_oa, latitude, heading=0.0, mount=None):
    """What an ideal gyro reads at rest (deg/s): the Earth rate, or zero without a latitude."""
    if latitude is None:
        return np.zeros(3)
    return kinematics.angular_rate(pos_ia, pos_oa, 0.0, 0.0, mount, latitude, heading)


def _fold(inner):
    """The inner angle as the table redefines it before a motion when it lies beyond +/-180 deg."""
    return inner - 360.0 * np.ceil((inner - 180.0) / 360.0) if abs(inner) > 180.0 else inner


def _move_time(limits, start, end, speed=None):
    """Seconds both axes need to reach a pose together (they move at once, each at its own profile)."""
    speed = speed or limits.travel_speed
    jerk = limits.jerk_or_none
    times = [profile.move(b - a, speed, limits.accel, limits.decel, jerk).duration
             for a, b in zip(start, end)]
    return max(times)


def make_plan(procedure, limits, timing=Timing(), start_pose=(0.0, 0.0), mount=None, start_wrap=None):
    """Simulates the whole run step by step; every limit it would break becomes an Issue.

    limits: rotary_table.limits.Limits; start_wrap: the table's outer wrap at start_pose (default: the
    outer angle, homed at 0). The cable wrap is checked as rotary_table checks each goal the run sends.
    """
    issues = []
    jerk = limits.jerk_or_none
    pose = tuple(float(v) for v in start_pose)
    wrap = WrapTracker(limits.cable_wrap)
    wrap.set_home(pose[1] - (pose[1] if start_wrap is None else float(start_wrap)))
    wrap.update(pose[1])
    at_rest_since_settle = False       # true once the table has settled and not moved since
    t = 0.0
    planned = []
    max_wrap = abs(wrap.wrap)
    for step in procedure.steps:
        before = pose
        motion = settle = window = latency = 0.0
        window_pose = None
        peak = abs(wrap.wrap)
        kind = reference = gyro_reference = None
        automatic = False
        target = None
        if step.command == "HOME":
            target = (0.0, 0.0)
        elif step.command in ("MOVE", "STATIC"):
            target = (step.pos_ia, step.pos_oa)
        elif step.command == "ROTATE" and step.pos_ia is not None:
            target = (step.pos_ia, step.pos_oa)
        if step.command in ("HOME", "MOVE", "STATIC", "ROTATE"):
            # The table folds the endless inner axis into (-180, 180] before it moves it (the short way).
            pose = (_fold(pose[0]), pose[1])
        if step.command == "HOME":
            motion = timing.home_search_time
            at_rest_since_settle = False      # the home search moves the axes, however little
            if abs(pose[1]) > 1.0:
                # The outer axis unwinds its cable first, then both axes search home together.
                motion += _move_time(limits, pose, (pose[0], 0.0))
                pose = (pose[0], 0.0)
            wrap.set_home(0.0)
        if target is not None and target != pose:
            motion += _move_time(limits, pose, target)
            pose = target
            peak = max(peak, abs(wrap.update(pose[1])))
            at_rest_since_settle = False

        if step.command in ("STATIC", "REMOVE_OFFSET"):
            if not at_rest_since_settle:
                settle = timing.settle_time
                at_rest_since_settle = True
            window = step.time
            window_pose = pose
        elif step.command == "WAIT":
            window = step.time
            at_rest_since_settle = True
        elif step.command == "ROTATE":
            rates = (step.speed_ia, step.speed_oa)
            ramp_up = max(profile.ramp_time(0.0, r, limits.accel, jerk) for r in rates)
            settle = ramp_up + timing.rate_settle_time
            window = step.time
            # Where each axis is when the window opens, and how far it has gone when it has stopped again.
            held = timing.rate_settle_time + step.time + timing.stop_latency   # the rotate goal's duration
            window_pose = tuple(p + profile.ramp_distance(0.0, r, limits.accel, jerk)
                                + r * timing.rate_settle_time for p, r in zip(pose, rates))
            travel = [limits.rotation_travel(r, held + timing.table_rotate_slack) if r else 0.0 for r in rates]
            stop = max(profile.stopping_time(r, limits.decel, jerk) for r in rates)
            motion += stop
            latency = timing.stop_latency
            end = (pose[0] + travel[0], pose[1] + travel[1])
            try:
                limits.check_rotate(step.speed_ia, step.speed_oa, held, wrap.wrap, timing.table_rotate_slack)
            except ValueError as error:   # the goal rotary_table would refuse
                if getattr(error, "limit", None) == "cable_wrap":
                    field = "speed_oa" if step.speed_oa else "pos_oa"
                    issues.append(Issue(step.index, field, step.speed_oa if step.speed_oa else step.pos_oa,
                                        f"|outer travel from home| <= {limits.cable_wrap:g} deg (cable)",
                                        f"the outer axis would reach {wrap.wrap + travel[1]:.1f} deg from home "
                                        f"with this rotation's ramps and stopping overshoot "
                                        f"({travel[1]:+.1f} deg from {wrap.wrap:.1f})"))
            peak = max(peak, abs(wrap.update(end[1])))
            pose = end
            at_rest_since_settle = False

        if step.command == "STATIC":
            kind = "accel"
            automatic = step.reference is None
            reference = (static_reference(*window_pose, mount) if automatic else np.array(step.reference))
            if getattr(procedure, "gyro_at_rest", False):
                gyro_reference = earth_rate_at_rest(*window_pose, procedure.latitude, procedure.heading, mount)
        elif step.command == "ROTATE":
            kind = "gyro"
            automatic = step.reference is None
            reference = (rotation_reference(*window_pose, step.speed_ia, step.speed_oa, step.time,
                                            procedure.latitude, procedure.heading, mount)
                         if automatic else np.array(step.reference))
        duration = motion + settle + window
        max_wrap = max(max_wrap, peak)
        planned.append(PlannedStep(step, t, duration, motion, latency, settle, window, before, pose, window_pose, peak,
                                   kind, reference, automatic, gyro_reference))
        t += duration

    if t > procedure.time_limit:
        issues.append(Issue(None, "time_limit", procedure.time_limit, f"planned run time {t:.1f} s",
                            f"the run is planned to take {t:.1f} s, longer than its time limit"))
    issues.extend(_determination_issues(planned))
    return Plan(procedure, tuple(planned), t, max_wrap, tuple(issues))


def _determination_issues(planned):
    """A kind observed at all must be observed at 4 affinely independent references, or M is not determined."""
    issues = []
    for kind, command in (("accel", "STATIC"), ("gyro", "ROTATE")):
        refs = [p.reference for p in planned if p.kind == kind]
        if kind == "gyro" and any(p.gyro_reference is not None for p in planned):
            # gyro_at_rest: the STATIC windows are gyro observations too, of the Earth rate at their poses.
            refs += [p.gyro_reference for p in planned if p.gyro_reference is not None]
            command = "ROTATE and STATIC (gyro_at_rest)"
        if not refs:
            continue
        augmented = np.column_stack([np.array(refs), np.ones(len(refs))])
        rank = np.linalg.matrix_rank(augmented, tol=1e-6 * max(1.0, np.abs(augmented).max()))
        if rank < 4:
            issues.append(Issue(None, "steps", f"{len(refs)} {command} step(s), rank {rank}",
                                f"{command} references spanning 4 affinely independent points",
                                f"the {kind} calibration (3x4 matrix) is not determined by these {command} steps"))
    return issues


def validate(procedure, limits, timing=Timing(), start_pose=(0.0, 0.0), mount=None, start_wrap=None):
    """The plan of a procedure that may run; raises ProcedureError listing every issue otherwise."""
    plan = make_plan(procedure, limits, timing, start_pose, mount, start_wrap)
    if plan.issues:
        raise ProcedureError(procedure.source, plan.issues)
    return plan


def check(procedure_source, limits, timing=Timing(), text=None):
    """Loads (file path or text) and plans a procedure: (plan, issues) with schema and plan issues alike."""
    from calib_sequencer import procedure as procedure_module

    try:
        if text is not None:
            proc = procedure_module.parse(text, source=procedure_source, limits=limits)
        else:
            proc = procedure_module.load(procedure_source, limits)
    except ProcedureError as error:
        return None, error.issues
    plan = make_plan(proc, limits, timing)
    return plan, list(plan.issues)
