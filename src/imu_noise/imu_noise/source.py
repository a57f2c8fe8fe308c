"""Sample blocks of a recording's IMU axes, streamed through autocal_core.recording (salvage included), for noise and static analysis.

Two kinds of stream: an autocal run's raw frames (/imu/raw_frame: every accel and gyro field of the
recorded layout's triads, converted from g and deg/s to SI), and any sensor_msgs/Imu topic (a robot's bag,
or an autocal run's imu/<imu>/data, calibrated): six axes, SI as recorded. Messages are decoded in batches
with numpy (one message per batch checked against mcap_ros2), so hours of 200 Hz data stream at a few
microseconds a message and memory stays at one batch.
"""

from __future__ import annotations

import dataclasses
import struct

import numpy as np

from autocal_core.recording import RAW_FRAME_TOPIC, RawFrameReader, Reader, RecordingError

G = 9.80665                              # m/s^2 per g
DEG = np.pi / 180.0
IMU_TYPE = "sensor_msgs/msg/Imu"
RAW_FRAME_TYPE_NAMES = ("calib_interfaces/msg/RawFrame",)
BATCH = 20_000
IMU_AXES = ("linear_acceleration.x", "linear_acceleration.y", "linear_acceleration.z",
            "angular_velocity.x", "angular_velocity.y", "angular_velocity.z")


@dataclasses.dataclass
class Stream:
    """One topic's axes: names, kinds (accel/gyro) and the groups (triads) they report in."""

    topic: str
    kind: str                    # raw_frame or imu
    axes: list                   # channel names (field names, or topic's message fields)
    kinds: list                  # accel or gyro per axis
    groups: dict                 # triad (or accel / gyro of an Imu topic) -> {x: axis, y: ..., z: ...}
    imus: dict = None            # IMU name -> (accel group, gyro group or None, its topic), for the Kalibr files
    columns: list = None         # raw frames: index of each axis in the frame's field_names
    frame_id: str = ""
    counter_last: int = None
    messages: int = 0
    first_ns: int = None
    last_ns: int = None
    lost_frames: int = 0         # raw frames: sample-counter gaps

    @property
    def rate_hz(self):
        if self.messages < 2 or self.last_ns == self.first_ns:
            return None
        # The sample rate: frames lost on the link (counter gaps) were sampled too.
        return (self.messages - 1 + self.lost_frames) / ((self.last_ns - self.first_ns) * 1e-9)


def _align(offset, n):
    return 4 + ((offset - 4 + n - 1) // n) * n


class _ImuBatch:
    """sensor_msgs/Imu CDR at fixed offsets: the six axes and the header stamp of equal-length messages."""

    def __init__(self, decode, data):
        fid_len = struct.unpack_from("<I", data, 12)[0]
        start = _align(16 + fid_len, 8)
        self.length = len(data)
        self.gyro_at = start + 8 * (4 + 9)
        self.accel_at = self.gyro_at + 8 * (3 + 9)
        msg = decode(data)
        got = np.frombuffer(data, "<f8", 3, self.accel_at).tolist() + np.frombuffer(data, "<f8", 3, self.gyro_at).tolist()
        want = [msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z,
                msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z]
        self.ok = data[:2] == b"\x00\x01" and got == want and self.accel_at + 24 + 72 == len(data)
        self.frame_id = msg.header.frame_id

    def values(self, rows):
        accel = rows[:, self.accel_at:self.accel_at + 24].copy().view("<f8")
        gyro = rows[:, self.gyro_at:self.gyro_at + 24].copy().view("<f8")
        sec = rows[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
        nsec = rows[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
        return np.hstack([accel, gyro]), sec * 10 ** 9 + nsec


def imu_stream(topic):
    return Stream(topic, "imu", list(IMU_AXES), ["accel"] * 3 + ["gyro"] * 3,
                  {"accel": dict(zip("xyz", IMU_AXES[:3])), "gyro": dict(zip("xyz", IMU_AXES[3:]))},
                  imus={topic.strip("/").replace("/", "_"): ("accel", "gyro", topic)})


def raw_stream(layout):
    """The raw-frame stream of a layout: every field of its accel and gyro triads, in SI."""
    axes, kinds, groups = [], [], {}
    for name, triad in layout.triads.items():
        groups[name] = dict(zip("xyz", triad.fields))
        for field_name in triad.fields:
            if field_name not in axes:
                axes.append(field_name)
                kinds.append(triad.kind)
    imus = {name: (imu.accel, imu.gyro, f"/imu/{name}/data_raw") for name, imu in layout.imus.items()}
    return Stream(RAW_FRAME_TOPIC, "raw_frame", axes, kinds, groups, imus=imus, frame_id=layout.frame_id.decode())


class Blocks:
    """`for stream, samples, stamps_ns in Blocks(path, topics)`: blocks(), with its streams and Reader kept
    as attributes once the loop has ended."""

    def __init__(self, path, topics=None):
        self.path, self.topics = path, topics
        self.streams = self.reader = None

    def __iter__(self):
        self.streams, self.reader = yield from blocks(self.path, self.topics)


def blocks(path, topics=None):
    """Yields (stream, samples (n, axes) SI, stamps_ns) per batch; at the end returns the streams and the Reader.

    topics: the topics to read (default: an autocal run's raw frames when there are any, else every
    sensor_msgs/Imu topic). Raises RecordingError for a bag with none of them.
    """
    from autocal_core.layout import LayoutError, parse_layout
    from mcap_ros2.decoder import DecoderFactory

    reader = Reader(path)
    factory = DecoderFactory()
    streams, pending, counts, decoders, shapes = {}, {}, {}, {}, {}
    wanted = set(topics) if topics else None
    chosen = {}                     # channel id -> topic, or None (skipped)

    def topic_of(channel_id):
        topic = chosen.get(channel_id, False)
        if topic is False:
            topic = chosen[channel_id] = _choose(reader, channel_id, wanted, streams)
        if topic is not None and topic not in streams:
            streams[topic] = _open_stream(reader, topic, parse_layout, LayoutError)
            pending[topic], counts[topic] = [], 0
            channel = reader.channels[channel_id]
            decoders[topic] = factory.decoder_for(channel.message_encoding, reader.schemas[channel.schema_id])
        return topic

    def add(topic, piece, n):
        pending[topic].append(piece)
        counts[topic] += n
        if counts[topic] >= BATCH:
            out = _flush(streams[topic], pending[topic], decoders[topic], shapes)
            pending[topic], counts[topic] = [], 0
            return out
        return None

    for record in reader.records(batches=True):
        kind = type(record).__name__
        if kind == "MessageBatch":
            for channel_id in np.unique(record.channel_ids).tolist():
                topic = topic_of(channel_id)
                if topic is None:
                    continue
                part = record if len(np.unique(record.channel_ids)) == 1 else record.select(record.channel_ids == channel_id)
                out = add(topic, (part.log_times, part.data), len(part.log_times))
                if out is not None:
                    yield out
            continue
        if kind != "Message":
            continue
        topic = topic_of(record.channel_id)
        if topic is None:
            continue
        out = add(topic, (np.array([record.log_time], dtype=np.int64), [record.data]), 1)
        if out is not None:
            yield out
    for topic, pieces in pending.items():
        if pieces:
            yield _flush(streams[topic], pieces, decoders[topic], shapes)
    if not streams:
        what = ", ".join(sorted(wanted)) if wanted else f"{RAW_FRAME_TOPIC} or a sensor_msgs/Imu topic"
        raise RecordingError(f"{reader.bag}: no messages of {what} in the recording")
    return streams, reader


def _rows(pieces):
    """(log times, rows (n, length) uint8) when every message has one length, else (log times, list of bytes)."""
    times = np.concatenate([t for t, _ in pieces])
    lengths = {(p.shape[1] if isinstance(p, np.ndarray) else len(p[0])) for _, p in pieces}
    if len(lengths) == 1 and all(isinstance(p, np.ndarray) or len({len(d) for d in p}) == 1 for _, p in pieces):
        length = lengths.pop()
        rows = [p if isinstance(p, np.ndarray) else np.frombuffer(b"".join(p), np.uint8).reshape(-1, length)
                for _, p in pieces]
        return times, np.vstack(rows) if len(rows) > 1 else rows[0]
    datas = []
    for _, p in pieces:
        datas += [bytes(r) for r in p] if isinstance(p, np.ndarray) else list(p)
    return times, datas


def _choose(reader, channel_id, wanted, streams):
    channel = reader.channels[channel_id]
    schema = reader.schemas.get(channel.schema_id)
    name = schema.name if schema is not None else ""
    topic = channel.topic
    if wanted is not None:
        if topic not in wanted:
            return None
        if name != IMU_TYPE and not (topic == RAW_FRAME_TOPIC and name in RAW_FRAME_TYPE_NAMES):
            raise RecordingError(f"{reader.bag}: --topic {topic}: type {name or '?'} is neither sensor_msgs/Imu "
                                 f"nor autocal's raw frames ({RAW_FRAME_TOPIC})")
        return topic
    has_raw = any(c.topic == RAW_FRAME_TOPIC for c in reader.channels.values())
    if has_raw:
        return topic if topic == RAW_FRAME_TOPIC else None
    return topic if name == IMU_TYPE else None


def _open_stream(reader, topic, parse_layout, LayoutError):
    if topic != RAW_FRAME_TOPIC:
        return imu_stream(topic)
    entry = reader.metadata.get("layout", {})
    if not entry.get("text"):
        raise RecordingError(f"{reader.bag}: {RAW_FRAME_TOPIC} without the layout's metadata record: "
                             f"the fields' triads are unknown (name a sensor_msgs/Imu topic with --topic)")
    try:
        layout = parse_layout(entry["text"], f"{reader.bag}: metadata layout")
    except LayoutError as exc:
        raise RecordingError(str(exc)) from None
    return raw_stream(layout)


def _flush(stream, pieces, decode, shapes):
    times, rows = _rows(pieces)
    if stream.kind == "imu":
        values, stamps = _imu_values(rows, decode, shapes, stream)
    else:
        values = _raw_values(rows, decode, shapes, stream)
        stamps = times
    stream.first_ns = int(stamps[0]) if stream.first_ns is None else stream.first_ns
    stream.last_ns = int(stamps[-1])
    stream.messages += len(values)
    return stream, values, stamps


def _imu_values(rows, decode, shapes, stream):
    first = bytes(rows[0]) if isinstance(rows, np.ndarray) else rows[0]
    key = (stream.topic, len(first))
    batch = shapes.get(key)
    if batch is None:
        batch = shapes[key] = _ImuBatch(decode, first)
        stream.frame_id = batch.frame_id
    if batch.ok and isinstance(rows, np.ndarray) and rows.shape[1] == batch.length:
        return batch.values(rows)
    datas = [bytes(r) for r in rows] if isinstance(rows, np.ndarray) else rows
    out, stamps = [], []
    for data in datas:       # mixed lengths (the frame_id changed) or big-endian CDR: one by one
        m = decode(data)
        out.append([m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z,
                    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z])
        stamps.append(m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec)
    return np.array(out, dtype=float), np.array(stamps, dtype=np.int64)


def _raw_values(rows, decode, shapes, stream):
    frames = shapes.get(stream.topic)
    if frames is None:
        frames = shapes[stream.topic] = RawFrameReader(decode)
        frames.read(bytes(rows[0]) if isinstance(rows, np.ndarray) else rows[0])
        names = frames.field_names
        missing = [a for a in stream.axes if a not in names]
        if missing:
            raise RecordingError(f"{stream.topic}: the raw frames lack the layout's fields {', '.join(missing)}")
        stream.columns = [names.index(a) for a in stream.axes]
    fast = None
    if isinstance(rows, np.ndarray) and len(frames.shapes) == 1:
        names, start, values_at, count = next(iter(frames.shapes.values()))
        if rows.shape[1] >= values_at + 8 * count and \
                (rows[:, start:start + len(names)] == np.frombuffer(names, np.uint8)).all():
            fast = names, start, values_at, count
    if fast is not None:
        _, _, values_at, count = fast
        values = rows[:, values_at:values_at + 8 * count].copy().view("<f8")
        counter_at = _align(16 + int(rows[0, 12:16].copy().view("<u4")[0]), 8)
        counters = rows[:, counter_at:counter_at + 8].copy().view("<u8")[:, 0].astype(np.int64)
    else:
        datas = [bytes(r) for r in rows] if isinstance(rows, np.ndarray) else rows
        got = [frames.read(d) for d in datas]
        counters = np.array([g[0] for g in got], dtype=np.int64)
        values = np.frombuffer(b"".join(g[1] for g in got), "<f8").reshape(len(got), -1)
    previous = np.concatenate([[stream.counter_last if stream.counter_last is not None else counters[0] - 1],
                               counters[:-1]])
    gaps = counters - previous - 1
    stream.lost_frames += int(gaps[gaps > 0].sum())
    stream.counter_last = int(counters[-1])
    out = values[:, stream.columns].astype(float)
    scale = np.array([G if k == "accel" else DEG for k in stream.kinds])
    return out * scale
