"""Reads a recorded run back (ROS-free) through autocal_core.recording: metadata, step events, and the observations
re-extracted from raw frames."""

import dataclasses

from autocal_core import recording as recording_file
from calib_sequencer import window as window_module

RAW_FRAME_TOPIC = recording_file.RAW_FRAME_TOPIC
STEP_EVENTS_TOPIC = recording_file.STEP_EVENTS_TOPIC
END = recording_file.END


@dataclasses.dataclass
class RecordedRun:
    """What a bag holds about its run: procedure, layout, parameters, the END events' window specs, raw frames."""

    procedure: dict
    layout_text: str
    layout_path: str
    parameters: dict
    windows: list                   # window specs (dicts) of the END events, in step order
    frames: list                    # (sample_counter, field_names, values) of every raw frame, in bag order
    events: list                    # (event, index, command, message) of every step event
    event_times: list               # their log times (ns)
    layout: object = None           # the recorded layout, parsed (autocal_core.layout.Layout), or None
    salvage: object = None          # autocal_core.recording.Salvage: what a damaged bag lost


def read_run(path):
    """Reads a run directory, its bag/ directory or the .mcap file itself (a damaged bag: every intact message)."""
    run = recording_file.read_run(path)
    names = list(run.field_names)
    frames = [(int(c), names, row.tolist()) for c, row in zip(run.counters, run.values)]
    return RecordedRun(procedure=run.procedure, layout_text=run.layout_text, layout_path=run.layout_path,
                       parameters=run.parameters, windows=run.windows, frames=frames,
                       events=[(e.event, e.index, e.command, e.message) for e in run.events],
                       event_times=[e.log_time for e in run.events], layout=run.layout, salvage=run.salvage)


def observations_from_bag(path, layout=None):
    """The run's observations re-averaged from the recorded raw frames, exactly as the run averaged them."""
    run = recording_file.read_run(path)
    if layout is None:
        layout = run.layout
        if layout is None:
            raise recording_file.RecordingError(f"{run.bag}: no layout recorded (metadata record `layout`)")
    order = window_module.FieldOrder(layout)
    names = list(run.field_names)
    epochs = counter_epochs([(int(counter), order(names, values))
                             for counter, values in zip(run.counters, run.values)])
    observations = []
    for spec in run.windows:
        if spec["kind"] in ("accel", "gyro"):
            epoch = spec.get("counter_epoch", 0)
            observations.extend(window_module.evaluate(spec, epochs[epoch] if epoch < len(epochs) else [], layout))
    return observations


def counter_epochs(frames):
    """Frames (counter, ...) split where the sensor counter restarted (did not increase), as the run counted."""
    epochs = [[]]
    last = None
    for frame in frames:
        if last is not None and frame[0] <= last:
            epochs.append([])
        epochs[-1].append(frame)
        last = frame[0]
    return epochs
