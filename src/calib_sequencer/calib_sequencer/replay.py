"""Reads a recorded run back (ROS-free): its metadata, step events, and the observations re-extracted from raw frames."""

import dataclasses
import pathlib

import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from calib_sequencer import window as window_module
from calib_sequencer.recorder import BAG_FILE

RAW_FRAME_TOPIC = "/imu/raw_frame"
STEP_EVENTS_TOPIC = "/calibration/step_events"
END = 1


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


def _bag_file(path):
    path = pathlib.Path(path)
    if path.is_dir():
        path = path / "bag" / BAG_FILE if (path / "bag").is_dir() else path / BAG_FILE
    return path


def read_run(path):
    """Reads a run directory, its bag/ directory or the .mcap file itself."""
    windows, frames, events, event_times = [], [], [], []
    metadata = {}
    with open(_bag_file(path), "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for record in reader.iter_metadata():
            metadata[record.name] = dict(record.metadata)
        for _, channel, record, message in reader.iter_decoded_messages(topics=[RAW_FRAME_TOPIC, STEP_EVENTS_TOPIC],
                                                                   log_time_order=False):
            if channel.topic == RAW_FRAME_TOPIC:
                frames.append((int(message.sample_counter), list(message.field_names), list(message.values)))
            else:
                events.append((message.event, message.index, message.command, message.message))
                event_times.append(record.log_time)
                if message.event == END and message.observation_yaml:
                    windows.append(yaml.safe_load(message.observation_yaml))
    layout = metadata.get("layout", {})
    return RecordedRun(procedure=metadata.get("procedure", {}), layout_text=layout.get("text", ""),
                       layout_path=layout.get("path", "<bag>"),
                       parameters={k: yaml.safe_load(v) for k, v in metadata.get("parameters", {}).items()},
                       windows=windows, frames=frames, events=events, event_times=event_times)


def observations_from_bag(path, layout=None):
    """The run's observations re-averaged from the recorded raw frames, exactly as the run averaged them."""
    from autocal_core.layout import parse_layout

    run = read_run(path)
    if layout is None:
        layout = parse_layout(run.layout_text, run.layout_path)
    order = window_module.FieldOrder(layout)
    epochs = counter_epochs([(counter, order(names, values)) for counter, names, values in run.frames])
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
