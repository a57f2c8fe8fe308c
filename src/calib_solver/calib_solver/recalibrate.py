"""Offline recalibration: re-extract a recorded run's observations from its raw frames and solve again.

Reads the rosbag2/MCAP recording of the sequencer (docs/contracts.md "Run recording") with the
mcap readers (no ROS): the raw frames (/imu/raw_frame) and the END step events whose
`observation_yaml` names each window by sample counter. The frames of a window are averaged
with `calib_solver.observations`, as online, so with the run's own windows and options the
result is the online one, bit for bit. Other windows (trimmed) and model options are options.
"""

from __future__ import annotations

import dataclasses
import hashlib
import pathlib
import struct
from typing import Optional

import numpy as np
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from autocal_core import calibration as calibration_file
from . import observations as obsmod
from .estimator import SolveError, SolveOptions, solve
from .outputs import REPORT_NAME, write_outputs

RAW_FRAME_TOPIC = "/imu/raw_frame"
STEP_EVENTS_TOPIC = "/calibration/step_events"
BAG_FILE = "bag_0.mcap"
STEP_END = 1
# Options of the recalibration itself; every other key is a solver option.
WINDOW_OPTIONS = ("trim", "trim_start", "trim_end")


class RecalibrationError(ValueError):
    """A recording that cannot be recalibrated; the message names the file and what is wrong."""


@dataclasses.dataclass
class Recording:
    """What a run's bag holds for recalibration."""

    bag_file: pathlib.Path
    counters: np.ndarray        # sample counter of every raw frame, in bag order
    values: np.ndarray          # frames x fields, the layout's units
    field_names: list
    windows: list               # window specs of the END events, in step order
    metadata: dict              # MCAP metadata records: name -> {key: value}


@dataclasses.dataclass
class RecalibrationResult:
    calibration: calibration_file.Calibration
    calibration_file: pathlib.Path
    observation_file: pathlib.Path
    constants_header: pathlib.Path
    constants_source: pathlib.Path
    report_file: pathlib.Path
    observations: list


def find_bag(path) -> pathlib.Path:
    """The .mcap of a run directory, its bag/ directory, or the file itself."""
    path = pathlib.Path(path)
    for candidate in (path / "bag" / BAG_FILE, path / BAG_FILE, path):
        if candidate.is_file():
            return candidate
    if path.is_dir():
        found = sorted(path.glob("*.mcap")) or sorted(path.glob("bag/*.mcap"))
        if found:
            return found[0]
    raise RecalibrationError(f"{path}: no recording (expected bag/{BAG_FILE}, {BAG_FILE} or an .mcap file)")


class _RawFrameReader:
    """RawFrame values without building a Python object per frame (an hour is 180,000 frames).

    The first frame of each shape is decoded with mcap_ros2 and located in its CDR bytes; later
    frames of the same shape (same frame_id length and field names) are read at those offsets
    with numpy. Anything else (another shape, big-endian) goes through mcap_ros2 again.
    """

    def __init__(self, decode):
        self.decode = decode
        self.shapes = {}          # frame_id length -> (names bytes, names start, values offset, count)
        self.field_names = None

    @staticmethod
    def _align(offset, n):
        return 4 + ((offset - 4 + n - 1) // n) * n   # CDR aligns relative to the end of the 4-byte header

    def _shape(self, data, fid_len):
        o = self._align(16 + fid_len, 8)            # sample_counter
        names_start = o + 8 + 8                        # after the counter and receive_stamp
        count = struct.unpack_from("<I", data, names_start)[0]
        o = names_start + 4
        for _ in range(count):
            o = self._align(o, 4)
            o += 4 + struct.unpack_from("<I", data, o)[0]
        names_end = self._align(o, 4)
        n_values = struct.unpack_from("<I", data, names_end)[0]
        values_at = self._align(names_end + 4, 8)
        return bytes(data[names_start:names_end + 4]), names_start, values_at, n_values

    def read(self, data):
        """(sample_counter, values as little-endian float64 bytes, field_names) of one RawFrame."""
        # Layout: 4-byte encapsulation (00 01: little-endian CDR), stamp (8), frame_id length at 12.
        if data[:2] == b"\x00\x01" and len(data) >= 16:
            fid_len = struct.unpack_from("<I", data, 12)[0]
            shape = self.shapes.get(fid_len)
            if shape is not None:
                names, start, values_at, n = shape
                if data[start:start + len(names)] == names and len(data) >= values_at + 8 * n:
                    counter = struct.unpack_from("<Q", data, self._align(16 + fid_len, 8))[0]
                    return counter, data[values_at:values_at + 8 * n], self.field_names
        message = self.decode(data)
        counter, values = int(message.sample_counter), np.asarray(message.values, dtype="<f8")
        self.field_names = list(message.field_names)
        if data[:2] == b"\x00\x01":
            fid_len = struct.unpack_from("<I", data, 12)[0]
            try:
                shape = self._shape(data, fid_len)
                located = np.frombuffer(data, "<f8", shape[3], shape[2])
                at = self._align(16 + fid_len, 8)
                if np.array_equal(located, values) and struct.unpack_from("<Q", data, at)[0] == counter:
                    self.shapes[fid_len] = shape
            except struct.error:
                pass
        return counter, values.tobytes(), self.field_names


def read_recording(path) -> Recording:
    """Reads the raw frames and window specs of a recording (streaming; decodes only two topics)."""
    bag = find_bag(path)
    counters, rows, names, windows, metadata = [], [], None, [], {}
    factory = DecoderFactory()
    decoders, frame_readers = {}, {}
    try:
        with open(bag, "rb") as stream:
            reader = make_reader(stream)
            for record in reader.iter_metadata():
                metadata[record.name] = dict(record.metadata)
            for schema, channel, message in reader.iter_messages(
                    topics=[RAW_FRAME_TOPIC, STEP_EVENTS_TOPIC], log_time_order=False):
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                    if decoders[schema.id] is None:
                        raise RecalibrationError(f"{bag}: {channel.topic}: no decoder for "
                                                 f"{channel.message_encoding} / {schema.encoding}")
                if channel.topic == RAW_FRAME_TOPIC:
                    frames = frame_readers.setdefault(schema.id, _RawFrameReader(decoders[schema.id]))
                    counter, values, frame_names = frames.read(message.data)
                    counters.append(counter)
                    rows.append(values)
                    if names is None:
                        names = frame_names
                    continue
                event = decoders[schema.id](message.data)
                if event.event == STEP_END and event.observation_yaml:
                    try:
                        windows.append(yaml.safe_load(event.observation_yaml))
                    except yaml.YAMLError as exc:
                        raise RecalibrationError(f"{bag}: step {event.index}: observation_yaml is not "
                                                 f"YAML: {exc}") from None
    except RecalibrationError:
        raise
    except Exception as exc:   # a torn or foreign file: say which and why
        raise RecalibrationError(f"{bag}: cannot read the recording: {exc}") from None
    if not rows:
        raise RecalibrationError(f"{bag}: no {RAW_FRAME_TOPIC} messages")
    if not windows:
        raise RecalibrationError(f"{bag}: no END step event with an observation window on {STEP_EVENTS_TOPIC}")
    if len({len(r) for r in rows}) != 1:
        raise RecalibrationError(f"{bag}: raw frames of different lengths (the layout changed during the run)")
    values = np.frombuffer(b"".join(rows), "<f8").reshape(len(rows), -1).astype(float)
    return Recording(bag, np.array(counters, dtype=np.int64), values, names or [], windows, metadata)


def _temperature_indices(layout_fields, triad_fields):
    """Fields of kind temp of the sensors a triad is made of (the triad's temperature is their mean,
    as the sequencer computes it online)."""
    sensor_of = {f"{f.get('sensor')}.{f.get('axis')}": f.get("sensor") for f in layout_fields}
    sensors = {sensor_of.get(name) for name in triad_fields}
    return [k for k, f in enumerate(layout_fields) if f.get("kind") == "temp" and f.get("sensor") in sensors]


def _layout_fields(recording):
    text = recording.metadata.get("layout", {}).get("text", "")
    if not text:
        return None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RecalibrationError(f"{recording.bag_file}: metadata layout is not YAML: {exc}") from None
    fields = (data or {}).get("fields")
    return fields if isinstance(fields, list) else None


def window_observations(recording: Recording, trim_start=0.0, trim_end=0.0) -> list:
    """Every accel/gyro window of the recording averaged again, optionally trimmed (s at each end)."""
    order = np.argsort(recording.counters, kind="stable")
    counters, values = recording.counters[order], recording.values[order]
    layout_fields = _layout_fields(recording)
    index = {name: k for k, name in enumerate(recording.field_names)}
    out = []
    for spec in recording.windows:
        kind = spec.get("kind")
        if kind not in ("accel", "gyro", "gyro_angle"):
            continue   # REMOVE_OFFSET windows: their offsets are recorded in later specs
        where = f"{recording.bag_file}: step {spec.get('step')}"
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
            temps = _temperature_indices(layout_fields, entry["fields"]) if layout_fields else []
            temperature = float(data[:, temps].mean()) if temps else None
            out.append(obsmod.observation_from_window(
                spec["step"], kind, name, entry["reference"], samples, rate, temperature=temperature,
                pose=tuple(spec["pose"]) if "pose" in spec else None,
                speed=tuple(spec["speed"]) if "speed" in spec else None,
                force=spec.get("force")))
    if not out:
        raise RecalibrationError(f"{recording.bag_file}: no accel or gyro window to recalibrate")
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
    online, online_path = _run_calibration(recording.bag_file)
    try:
        opts = SolveOptions.parse(options, "options", defaults=online.options if online is not None else None)
    except SolveError as exc:
        raise RecalibrationError(str(exc)) from None
    obs = window_observations(recording, trim_start, trim_end)

    procedure = recording.metadata.get("procedure", {})
    identity = {"unit": online.unit if online else "", "run": online.run if online else "",
                "procedure": {"name": procedure.get("name", online.procedure.get("name", "") if online else ""),
                              "sha256": procedure.get("sha256", online.procedure.get("sha256", "") if online else "")}}
    source = {"bag": str(recording.bag_file.resolve()), "bag_sha256": _sha256(recording.bag_file),
              "recalibrated_from": str(online_path.resolve()) if online_path else None,
              "trim_start_s": trim_start, "trim_end_s": trim_end}
    cal = solve(obs, opts, source=source, **identity)
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    observation_file = obsmod.write(out_dir / "observations.csv", obs)
    written = write_outputs(cal, out_dir / "calibration.yaml")
    return RecalibrationResult(cal, written.calibration_file, observation_file, written.constants_header,
                               written.constants_source, out_dir / REPORT_NAME, obs)
