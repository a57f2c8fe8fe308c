"""Offline recalibration: re-extract a recorded run's observations from its raw frames and solve again.

Reads the rosbag2/MCAP recording of the sequencer (docs/contracts.md "Run recording") through
`autocal_core.recording` (no ROS; a damaged file is salvaged): the raw frames (/imu/raw_frame)
and the END step events whose `observation_yaml` names each window by sample counter. The frames
of a window are averaged with `calib_solver.observations`, as online, so with the run's own
windows and options the result is the online one, bit for bit. Other windows (trimmed) and model
options are options. A damaged recording is recalibrated when what remains covers the procedure.
"""

from __future__ import annotations

import dataclasses
import hashlib
import pathlib
from typing import Optional

import numpy as np

from autocal_core import calibration as calibration_file
from autocal_core import recording as recording_file
from autocal_core.recording import RunRecording as Recording, Salvage
from . import observations as obsmod
from .estimator import SolveError, SolveOptions, solve
from .outputs import REPORT_NAME, write_outputs

# Options of the recalibration itself; every other key is a solver option.
WINDOW_OPTIONS = ("trim", "trim_start", "trim_end")
WINDOW_COMMANDS = ("STATIC", "ROTATE")     # the steps whose windows the solver needs


class RecalibrationError(ValueError):
    """A recording that cannot be recalibrated; the message names the file and what is wrong."""


@dataclasses.dataclass
class RecalibrationResult:
    calibration: calibration_file.Calibration
    calibration_file: pathlib.Path
    observation_file: pathlib.Path
    constants_header: pathlib.Path
    constants_source: pathlib.Path
    report_file: pathlib.Path
    observations: list
    salvage: Salvage


def find_bag(path) -> pathlib.Path:
    """The .mcap of a run directory, its bag/ directory, or the file itself."""
    try:
        return recording_file.find_bag(path)
    except recording_file.RecordingError as exc:
        raise RecalibrationError(str(exc)) from None


def read_recording(path) -> Recording:
    """Reads the raw frames and window specs of a recording (streaming, salvaging a damaged file)."""
    try:
        recording = recording_file.read_run(path)
    except recording_file.RecordingError as exc:
        raise RecalibrationError(str(exc)) from None
    bag = recording.bag
    if not len(recording.counters):
        raise RecalibrationError(f"{bag}: no {recording_file.RAW_FRAME_TOPIC} messages"
                                 + _lost(recording.salvage))
    if not recording.windows:
        raise RecalibrationError(f"{bag}: no END step event with an observation window on "
                                 f"{recording_file.STEP_EVENTS_TOPIC}" + _lost(recording.salvage))
    if recording.salvage.damaged or "salvage" in recording.metadata:   # damaged, or recovered from damage
        check_coverage(recording)
    return recording


def _lost(salvage):
    return f" ({salvage.describe()})" if salvage.damaged else ""


def check_coverage(recording: Recording):
    """Raises RecalibrationError naming what a damaged recording lost that the procedure needs.

    Needed: the window of every STATIC and ROTATE step of the recorded procedure (up to the ABORT, when
    the run was aborted), each with all the frames its END event counted.
    """
    bag, salvage = recording.bag, recording.salvage
    commands = recording_file.procedure_steps(recording)
    if not commands:   # the procedure record itself was lost: the step events still name the steps
        count = max((e.count for e in recording.events), default=0)
        commands = [""] * count
        for e in recording.events:
            if 1 <= e.index <= count:
                commands[e.index - 1] = e.command
    abort = min((e.index for e in recording.events if e.event == recording_file.ABORT), default=None)
    last = len(commands) if abort is None else abort - 1
    have = {int(w.get("step", -1)) for w in recording.windows}
    missing = [f"{k} ({c or 'no event left'})" for k, c in enumerate(commands[:last], 1)
               if (c in WINDOW_COMMANDS or not c) and k not in have]
    order = np.sort(recording.counters)
    short = []
    for spec in recording.windows:
        try:
            first, last_counter, frames = int(spec["first_counter"]), int(spec["last_counter"]), int(spec["frames"])
        except (KeyError, TypeError, ValueError):
            continue
        found = int(np.searchsorted(order, last_counter, "right") - np.searchsorted(order, first, "left"))
        if found < frames:
            short.append(f"{spec.get('step')} ({frames - found} of {frames} frames)")
    if missing or short:
        parts = ([f"the windows of steps {', '.join(missing)}"] if missing else []) + \
                ([f"frames of the windows of steps {', '.join(short)}"] if short else [])
        damage = salvage.describe() if salvage.damaged else \
            f"recovered from {recording.metadata['salvage'].get('description', '?')}"
        raise RecalibrationError(f"{bag}: what remains does not cover the procedure: lost "
                                 f"{' and '.join(parts)}; {damage}")


def _temperature_indices(layout, triad_fields):
    """Fields of kind temp of the sensors a triad is made of (the triad's temperature is their mean,
    as the sequencer computes it online)."""
    by_name = {f.name: f for f in layout.fields}
    sensors = {by_name[name].sensor for name in triad_fields if name in by_name}
    return [f.index for f in layout.fields if f.kind == "temp" and f.sensor in sensors]


def window_observations(recording: Recording, trim_start=0.0, trim_end=0.0) -> list:
    """Every accel/gyro window of the recording averaged again, optionally trimmed (s at each end)."""
    order = np.argsort(recording.counters, kind="stable")
    counters, values = recording.counters[order], recording.values[order]
    layout = recording.layout
    index = {name: k for k, name in enumerate(recording.field_names)}
    out = []
    for spec in recording.windows:
        kind = spec.get("kind")
        if kind not in ("accel", "gyro", "gyro_angle"):
            continue   # REMOVE_OFFSET windows: their offsets are recorded in later specs
        where = f"{recording.bag}: step {spec.get('step')}"
        try:
            first, last, rate = int(spec["first_counter"]), int(spec["last_counter"]), float(spec["rate_hz"])
        except (KeyError, TypeError, ValueError) as exc:
            raise RecalibrationError(f"{where}: window spec lacks {exc}") from None
        first += int(round(trim_start * rate))
        last -= int(round(trim_end * rate))
        if last < first:
            raise RecalibrationError(f"{where}: trimming {trim_start} + {trim_end} s leaves no frame of the "
                                     f"window {spec['first_counter']}..{spec['last_counter']}")
        lo, hi = np.searchsorted(counters, first, "left"), np.searchsorted(counters, last, "right")
        data = values[lo:hi]
        if data.shape[0] == 0:
            raise RecalibrationError(f"{where}: no raw frame in the window {first}..{last}")
        for name, entry in (spec.get("triads") or {}).items():
            try:
                indices = [index[f] for f in entry["fields"]]
            except KeyError as exc:
                raise RecalibrationError(f"{where}: triad {name}: field {exc} is not in the raw frames") from None
            samples = data[:, indices]
            offset = entry.get("offset_removed")
            if offset is not None:
                samples = samples - np.asarray(offset)
            temps = _temperature_indices(layout, entry["fields"]) if layout is not None else []
            temperature = float(data[:, temps].mean()) if temps else None
            # A STATIC window of a gyro_at_rest procedure holds gyro triads too: each observes as its kind.
            triad_kind = layout.triads[name].kind if layout is not None and name in layout.triads else None
            observed = triad_kind if kind != "gyro_angle" and triad_kind in ("accel", "gyro") else kind
            out.append(obsmod.observation_from_window(
                spec["step"], observed, name, entry["reference"], samples, rate, temperature=temperature,
                pose=tuple(spec["pose"]) if "pose" in spec else None,
                speed=tuple(spec["speed"]) if "speed" in spec else None,
                force=spec.get("force") if obsmod.TRIAD_KIND[observed] == "gyro" else None))
    if not out:
        raise RecalibrationError(f"{recording.bag}: no accel or gyro window to recalibrate")
    return out


def _run_calibration(bag):
    """The online calibration of the run, when its directory holds one."""
    run_dir = bag.parent.parent if bag.parent.name == "bag" else bag.parent
    path = run_dir / "calibration.yaml"
    return (calibration_file.load(path), path) if path.is_file() else (None, None)


def _sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def recalibrate(run_or_bag_path, out_dir, options: Optional[dict] = None) -> RecalibrationResult:
    """Recalibrates a recorded run into out_dir (calibration.yaml, observations.csv, calConsts, report).

    options: `trim` / `trim_start` / `trim_end` (s dropped from each window's ends) and any
    solver option; solver options not given are the run's own (its calibration.yaml), so
    without options the online calibration is reproduced exactly.
    """
    options = dict(options or {})
    bad = [k for k in WINDOW_OPTIONS if k in options and
           (isinstance(options[k], bool) or not isinstance(options[k], (int, float)) or options[k] < 0)]
    if bad:
        raise RecalibrationError(f"options.{bad[0]}: {options[bad[0]]!r} (allowed: a duration >= 0 s)")
    trim = float(options.pop("trim", 0.0))
    trim_start = float(options.pop("trim_start", trim))
    trim_end = float(options.pop("trim_end", trim))

    recording = read_recording(run_or_bag_path)
    online, online_path = _run_calibration(recording.bag)
    try:
        opts = SolveOptions.parse(options, "options", defaults=online.options if online is not None else None)
    except SolveError as exc:
        raise RecalibrationError(str(exc)) from None
    obs = window_observations(recording, trim_start, trim_end)

    procedure = recording.metadata.get("procedure", {})
    identity = {"unit": online.unit if online else "", "run": online.run if online else "",
                "procedure": {"name": procedure.get("name", online.procedure.get("name", "") if online else ""),
                              "sha256": procedure.get("sha256", online.procedure.get("sha256", "") if online else "")}}
    source = {"bag": str(recording.bag.resolve()), "bag_sha256": _sha256(recording.bag),
              "recalibrated_from": str(online_path.resolve()) if online_path else None,
              "trim_start_s": trim_start, "trim_end_s": trim_end}
    cal = solve(obs, opts, source=source, **identity)
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    observation_file = obsmod.write(out_dir / "observations.csv", obs)
    written = write_outputs(cal, out_dir / "calibration.yaml")
    return RecalibrationResult(cal, written.calibration_file, observation_file, written.constants_header,
                               written.constants_source, out_dir / REPORT_NAME, obs, recording.salvage)
