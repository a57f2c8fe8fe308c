"""The one reader of a run's recording (rosbag2 directory with an MCAP file): streaming, and salvaging a damaged file.

Records are read in file order, each within its stated length. A record that does not parse, a chunk
whose CRC (of its uncompressed data) or decompression fails, an unknown opcode or a torn end is damage:
the reader scans forward for the next record that proves itself (a chunk with a sane length, content that
parses and a matching CRC, or a metadata record that parses exactly and is followed by a record header),
and goes on from there. Every message of an intact chunk is kept; `Salvage` says what was lost.
See docs/contracts.md, "Run recording".
"""

from __future__ import annotations

import dataclasses
import io
import pathlib
import re
import struct
import zlib
from typing import Iterator, Optional

import numpy as np

from autocal_core.yamlfile import InputError, parse_yaml

BAG_FILE = "bag_0.mcap"
RAW_FRAME_TOPIC = "/imu/raw_frame"
STEP_EVENTS_TOPIC = "/calibration/step_events"
START, END, ABORT = 0, 1, 2              # calib_interfaces/StepEvent.event
MAGIC = b"\x89MCAP0\r\n"
CHUNK, METADATA, FOOTER = 0x06, 0x0C, 0x02
MAX_RECORD = 512 * 1024 * 1024           # a longer record is a corrupt length, not data
MAX_METADATA = 64 * 1024 * 1024          # metadata holds texts (procedure, layout, parameters)
SCAN_BLOCK = 1 << 20
_OPENERS = re.compile(b"[\x06\x0c]")    # the opcodes a resynchronisation may land on: chunk, metadata


class RecordingError(ValueError):
    """A recording that cannot be read: one line naming the file and the reason."""


def find_bag(path) -> pathlib.Path:
    """The .mcap of a run directory, of its bag/ directory, or the file itself."""
    path = pathlib.Path(path)
    for candidate in (path / "bag" / BAG_FILE, path / BAG_FILE, path):
        if candidate.is_file():
            return candidate
    if path.is_dir():
        found = sorted(path.glob("*.mcap")) or sorted(path.glob("bag/*.mcap"))
        if found:
            return found[0]
        raise RecordingError(f"{path}: no recording (expected bag/{BAG_FILE}, {BAG_FILE} or an .mcap file)")
    raise RecordingError(f"{path}: no recording: no such run directory or bag")


# --- the damage report -------------------------------------------------------------------------

@dataclasses.dataclass
class Salvage:
    """What reading a recording kept and lost; all zero and empty for an intact file."""

    bag: pathlib.Path
    messages_kept: int = 0
    messages_lost: int = 0
    chunks_lost: int = 0
    exact: bool = True                   # False: the losses are estimated from the damaged bytes
    damaged_bytes: list = dataclasses.field(default_factory=list)   # [start, end) byte ranges skipped
    lost_spans: list = dataclasses.field(default_factory=list)      # (first, last) log times (ns), None: unknown
    orphaned: int = 0                    # intact messages whose channel definition was in the damage
    truncated: bool = False              # no footer: the file ends early
    indexed: bool = False                # the summary (index, statistics) was intact and used
    start_ns: Optional[int] = None       # first log time of the recording, for the report

    @property
    def damaged(self) -> bool:
        return bool(self.damaged_bytes) or self.orphaned > 0

    def describe(self) -> str:
        """One line for the user: intact, or what was kept and what was lost where."""
        if not self.damaged:
            return f"{self.bag}: intact, {self.messages_kept} messages"
        approx = "" if self.exact else "~"
        chunks = "" if self.indexed else "~"
        skipped = sum(b - a for a, b in self.damaged_bytes)
        spans = ", ".join(self._span(a, b) for a, b in self.lost_spans) or "none"
        what = "truncated" if self.truncated else "damaged"
        orphans = f" ({self.orphaned} of them on channels whose definition was lost)" if self.orphaned else ""
        return (f"{self.bag}: {what}: kept {self.messages_kept} messages, lost {approx}{self.messages_lost}"
                f"{orphans} in {chunks}{self.chunks_lost} chunks (skipped {skipped} bytes in {len(self.damaged_bytes)} "
                f"ranges); lost log time {spans}")

    def _span(self, first, last):
        def at(t):
            if t is None:
                return "?"
            return f"{(t - self.start_ns) / 1e9:.2f} s" if self.start_ns is not None else f"{t} ns"
        return f"{at(first)} .. {at(last)}"


# --- records -------------------------------------------------------------------------------------

_MODULES = None


def _records_module():
    global _MODULES
    if _MODULES is None:
        from mcap import records
        from mcap.data_stream import ReadDataStream
        _MODULES = records, ReadDataStream
    return _MODULES


_READERS = None


def _readers():
    """opcode -> parser of a record body (the mcap package's record classes)."""
    global _READERS
    if _READERS is None:
        r, _ = _records_module()
        _READERS = {0x01: r.Header.read, 0x02: r.Footer.read, 0x03: r.Schema.read, 0x04: r.Channel.read,
                    0x05: None, 0x06: r.Chunk.read, 0x07: r.MessageIndex.read, 0x08: r.ChunkIndex.read,
                    0x09: r.Attachment.read, 0x0A: r.AttachmentIndex.read, 0x0B: r.Statistics.read,
                    0x0C: r.Metadata.read, 0x0D: r.MetadataIndex.read, 0x0E: r.SummaryOffset.read,
                    0x0F: r.DataEnd.read}
    return _READERS


def _parse(opcode, body):
    """The record of an opcode parsed from exactly its body, or None when it does not fit."""
    records, ReadDataStream = _records_module()
    readers = _readers()
    if opcode == 0x05:   # the bulk of a file: parsed here, without a stream object per field
        if len(body) < 22:
            return None
        channel_id, sequence, log_time, publish_time = struct.unpack_from("<HIQQ", body)
        return records.Message(channel_id=channel_id, log_time=log_time, data=body[22:],
                               publish_time=publish_time, sequence=sequence)
    if opcode == 0x07:   # a message index: only its shape matters to the reader
        if len(body) < 6:
            return None
        channel_id, size = struct.unpack_from("<HI", body)
        return records.MessageIndex(channel_id=channel_id, records=[]) if size == len(body) - 6 and size % 16 == 0 \
            else None
    if opcode not in readers:
        return None
    stream = ReadDataStream(io.BytesIO(body))
    try:
        record = readers[opcode](stream)
    except Exception:  # noqa: BLE001 - any failure to parse is damage: EOF, struct, UTF-8, ...
        return None
    return record if stream.count == len(body) else None


def _decompress(chunk):
    if chunk.compression == "":
        return chunk.data if chunk.uncompressed_size == len(chunk.data) else None
    try:
        if chunk.compression == "zstd":
            import zstandard
            return zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        if chunk.compression == "lz4":
            import lz4.frame
            return lz4.frame.decompress(chunk.data)
    except Exception:  # noqa: BLE001 - a corrupt stream (or the codec missing) loses this chunk only
        return None
    return None


@dataclasses.dataclass
class MessageBatch:
    """The messages of one intact chunk holding only messages of one length (`Reader.records(batches=True)`):
    arrays instead of a Python object per message, for hours of fixed-size samples."""

    channel_ids: np.ndarray      # uint16 per message
    log_times: np.ndarray        # int64 ns per message
    data: np.ndarray             # (messages, length) uint8: each message's payload (its CDR)

    def select(self, mask):
        return MessageBatch(self.channel_ids[mask], self.log_times[mask], self.data[mask])


def _uniform_messages(data):
    """The MessageBatch of a chunk's records when they are all messages of one length, else None."""
    if len(data) < 9 + 22 or data[0] != 0x05:
        return None
    length = struct.unpack_from("<Q", data, 1)[0]
    size = 9 + length
    if length < 22 or len(data) % size:
        return None
    rows = np.frombuffer(data, np.uint8).reshape(-1, size)
    if not (rows[:, 0] == 0x05).all() or not (rows[:, 1:9].copy().view("<u8")[:, 0] == length).all():
        return None
    # Message body: channel_id u16, sequence u32, log_time u64, publish_time u64, data.
    return MessageBatch(rows[:, 9:11].copy().view("<u2")[:, 0], rows[:, 15:23].copy().view("<u8")[:, 0].astype(np.int64),
                        rows[:, 31:])


def _chunk_content(chunk, batches=False):
    """The schemas, channels and messages of a chunk, or None when its data is damaged.

    batches: a chunk of messages of one length comes back as one MessageBatch."""
    data = _decompress(chunk)
    if data is None or len(data) != chunk.uncompressed_size:
        return None
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        return None
    if batches:
        batch = _uniform_messages(data)
        if batch is not None:
            return [batch]
    out, pos, view = [], 0, memoryview(data)
    while pos < len(data):
        if pos + 9 > len(data):
            return None
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode not in (0x03, 0x04, 0x05) or pos + 9 + length > len(data):
            return None
        record = _parse(opcode, bytes(view[pos + 9:pos + 9 + length]))
        if record is None:
            return None
        out.append(record)
        pos += 9 + length
    return out


class _File:
    """Positioned reads of the bag file."""

    def __init__(self, stream, size):
        self.stream = stream
        self.size = size

    def read(self, pos, n):
        self.stream.seek(pos)
        return self.stream.read(n)

    def record_at(self, pos):
        """(opcode, record, end) of the record at pos, or None when there is none that parses."""
        header = self.read(pos, 9)
        if len(header) < 9:
            return None
        opcode, length = struct.unpack("<BQ", header)
        if opcode not in _readers() or length > MAX_RECORD or pos + 9 + length > self.size:
            return None
        record = _parse(opcode, self.read(pos + 9, length))
        return None if record is None else (opcode, record, pos + 9 + length)

    def plausible_header(self, pos):
        header = self.read(pos, 9)
        if len(header) < 9:
            return pos == self.size
        opcode, length = struct.unpack("<BQ", header)
        return opcode in _readers() and pos + 9 + length <= self.size


def _candidate(buf, i, pos, size):
    """Cheap checks on the bytes at buf[i] (file offset pos) before a full parse."""
    if i + 9 > len(buf):
        return True              # at the end of the block: let the full parse decide
    opcode, length = struct.unpack_from("<BQ", buf, i)
    if pos + 9 + length > size:
        return False
    if opcode == CHUNK:
        if length < 40 or i + 9 + 40 > len(buf):
            return length >= 40
        compression = struct.unpack_from("<I", buf, i + 9 + 28)[0]
        if compression > 8 or i + 9 + 40 + compression > len(buf):
            return compression <= 8
        data_length = struct.unpack_from("<Q", buf, i + 9 + 32 + compression)[0]
        return data_length == length - 40 - compression
    # A metadata record: name (length-prefixed), then its map's byte length, which must fill the record.
    if length < 8 or length > MAX_METADATA or i + 13 > len(buf):
        return 8 <= length <= MAX_METADATA
    name = struct.unpack_from("<I", buf, i + 9)[0]
    if name > 1024 or name + 8 > length:
        return False
    if i + 13 + name + 4 > len(buf):
        return True
    return struct.unpack_from("<I", buf, i + 13 + name)[0] == length - 8 - name


# --- the reader ----------------------------------------------------------------------------------

class Reader:
    """Streams the intact records of one bag; after `records()` is exhausted, `salvage` says what was lost."""

    def __init__(self, path):
        self.bag = find_bag(path)
        self.salvage = Salvage(self.bag)
        self.schemas = {}            # id -> Schema
        self.channels = {}           # id -> Channel
        self.metadata = {}           # name -> {key: value}
        self._summary = None         # (statistics, chunk indexes, metadata indexes) from an intact summary

    # The file as a whole --------------------------------------------------------------------------
    def _open(self):
        try:
            size = self.bag.stat().st_size
            stream = open(self.bag, "rb")
        except OSError as exc:
            raise RecordingError(f"{self.bag}: cannot read the recording: {exc.strerror or exc}") from None
        if size == 0:
            stream.close()
            raise RecordingError(f"{self.bag}: empty file (0 bytes), not an MCAP recording")
        return _File(stream, size)

    def _read_summary(self, f):
        """Schemas, channels, statistics and the indexes of the summary section, when it is intact."""
        if f.size < 8 + 29 + 8 or f.read(f.size - 8, 8) != MAGIC:
            return None
        footer_at = f.size - 8 - 29
        found = f.record_at(footer_at)
        if found is None or found[0] != FOOTER:
            return None
        footer = found[1]
        if not (8 <= footer.summary_start < footer_at):
            return None
        if footer.summary_crc != 0:
            covered = f.read(footer.summary_start, footer_at + 9 + 16 - footer.summary_start)
            if zlib.crc32(covered) != footer.summary_crc:
                return None
        statistics, chunk_indexes, metadata_indexes, schemas, channels = None, [], [], {}, {}
        pos = footer.summary_start
        while pos < footer_at:
            found = f.record_at(pos)
            if found is None:
                return None
            opcode, record, pos = found
            kind = type(record).__name__
            if kind == "Schema":
                schemas[record.id] = record
            elif kind == "Channel":
                channels[record.id] = record
            elif kind == "Statistics":
                statistics = record
            elif kind == "ChunkIndex":
                chunk_indexes.append(record)
            elif kind == "MetadataIndex":
                metadata_indexes.append(record)
        self.schemas.update(schemas)
        self.channels.update(channels)
        return statistics, chunk_indexes, metadata_indexes

    def _resync(self, f, start):
        """Offset of the next record at or after start that proves itself (chunk or metadata), or the file size."""
        pos = start
        while pos < f.size:
            buf = f.read(pos, SCAN_BLOCK + 64)
            limit = min(len(buf), SCAN_BLOCK)
            for hit in _OPENERS.finditer(buf, 0, limit):
                i = hit.start()
                if _candidate(buf, i, pos + i, f.size) and self._proves_itself(f, pos + i):
                    return pos + i
            pos += limit
        return f.size

    def _proves_itself(self, f, pos):
        found = f.record_at(pos)
        if found is None:
            return False
        opcode, record, end = found
        if opcode == CHUNK:
            return _chunk_content(record) is not None
        return opcode == METADATA and f.plausible_header(end)

    # The records ----------------------------------------------------------------------------------
    def records(self, batches=False) -> Iterator:
        """Every intact Schema, Channel, Metadata and Message record (messages only of known channels), in file order.

        batches: an intact chunk of messages of one length comes as one MessageBatch (same salvage)."""
        f = self._open()
        try:
            yield from self._records(f, batches)
        finally:
            f.stream.close()

    def _records(self, f, batches=False):
        s = self.salvage
        self._summary = self._read_summary(f)
        s.indexed = self._summary is not None
        s.truncated = f.size < 8 or f.read(f.size - 8, 8) != MAGIC
        yield from self.schemas.values()
        yield from self.channels.values()
        regions = []                 # [start, end, last log time before, first log time after]
        last_time = None
        kept_bytes = kept_chunks = 0
        pos = 8 if f.read(0, 8) == MAGIC else 0
        if pos == 0:
            first = self._resync(f, 0)
            if first >= f.size:
                raise RecordingError(f"{self.bag}: not an MCAP file (no MCAP magic and no intact chunk in "
                                     f"{f.size} bytes)")
            regions.append([0, first, None, None])
            pos = first
        while pos < f.size:
            found = f.record_at(pos)
            content = None
            if found is not None and found[0] == CHUNK:
                content = _chunk_content(found[1], batches)
            if found is None or (found[0] == CHUNK and content is None):
                resume = self._resync(f, pos + 1)
                if regions and regions[-1][1] == pos and regions[-1][3] is None:
                    regions[-1][1] = resume
                else:
                    regions.append([pos, resume, last_time, None])
                pos = resume
                continue
            opcode, record, end = found
            if opcode == CHUNK:
                times = []
                for inner in content:
                    kind = type(inner).__name__
                    if kind == "MessageBatch":
                        known = np.isin(inner.channel_ids, np.fromiter(self.channels, dtype=np.int64))
                        s.orphaned += int((~known).sum())
                        if known.any():
                            inner = inner if known.all() else inner.select(known)
                            s.messages_kept += len(inner.log_times)
                            times += [int(inner.log_times.min()), int(inner.log_times.max())]
                            yield inner
                    elif kind == "Message":
                        if inner.channel_id in self.channels:
                            s.messages_kept += 1
                            times.append(inner.log_time)
                            yield inner
                        else:
                            s.orphaned += 1
                    else:
                        yield from self._definition(inner)
                if times:
                    kept_bytes += end - pos
                    kept_chunks += 1
                    if regions and regions[-1][3] is None:
                        regions[-1][3] = min(times)
                    last_time = max(times) if last_time is None else max(last_time, max(times))
                    s.start_ns = min(times) if s.start_ns is None else min(s.start_ns, min(times))
            elif opcode == METADATA:
                self.metadata[record.name] = dict(record.metadata)
                yield record
            elif opcode in (0x03, 0x04):
                yield from self._definition(record)
            elif opcode == 0x05:
                if record.channel_id in self.channels:
                    s.messages_kept += 1
                    yield record
                else:
                    s.orphaned += 1
            elif opcode == FOOTER:
                break
            pos = end
        yield from self._indexed_metadata(f, regions)
        self._account(regions, kept_bytes, kept_chunks)

    def _definition(self, record):
        table = self.schemas if type(record).__name__ == "Schema" else self.channels
        if record.id not in table:
            table[record.id] = record
            yield record

    def _indexed_metadata(self, f, regions):
        """Metadata records inside damaged ranges, read at the offsets the intact summary gives."""
        if self._summary is None:
            return
        for index in self._summary[2]:
            if index.name in self.metadata or not any(a <= index.offset < b for a, b, *_ in regions):
                continue
            found = f.record_at(index.offset)
            if found is not None and found[0] == METADATA:
                self.metadata[found[1].name] = dict(found[1].metadata)
                yield found[1]

    def _account(self, regions, kept_bytes, kept_chunks):
        s = self.salvage
        s.damaged_bytes = [(a, b) for a, b, *_ in regions]
        if not regions and not s.orphaned:
            return
        total, end_ns = None, None
        if self._summary is not None and self._summary[0] is not None:
            total = self._summary[0].message_count
            lost = [c for c in self._summary[1] if any(a <= c.chunk_start_offset < b for a, b, *_ in regions)]
            s.chunks_lost = len(lost)
            for a, b, *_ in regions:
                inside = [c for c in lost if a <= c.chunk_start_offset < b]
                if inside:
                    s.lost_spans.append((min(c.message_start_time for c in inside),
                                         max(c.message_end_time for c in inside)))
        else:
            info = bag_metadata(self.bag.parent) or {}
            total = info.get("message_count") or None
            start = (info.get("starting_time") or {}).get("nanoseconds_since_epoch")
            duration = (info.get("duration") or {}).get("nanoseconds")
            if isinstance(start, int) and isinstance(duration, int) and duration > 0:
                end_ns = start + duration
            per_chunk = kept_bytes / kept_chunks if kept_chunks else None
            s.chunks_lost = sum(max(1, round((b - a) / per_chunk)) if per_chunk else 1 for a, b, *_ in regions)
            if isinstance(total, int) and total >= s.messages_kept and kept_chunks:
                s.chunks_lost = max(1, round((total - s.messages_kept) * kept_chunks / s.messages_kept))
            s.lost_spans = [(before, after if after is not None else end_ns) for _, _, before, after in regions]
        if isinstance(total, int) and total >= s.messages_kept:
            s.messages_lost = total - s.messages_kept
            s.exact = True
        else:
            s.exact = False
            per_message = kept_bytes / s.messages_kept if s.messages_kept else None
            damaged = sum(b - a for a, b, *_ in regions)
            s.messages_lost = (round(damaged / per_message) if per_message else 0) + s.orphaned
        if s.messages_lost == s.orphaned and s.exact:
            s.chunks_lost, s.lost_spans = (s.chunks_lost if s.indexed else 0), []


class Recording:
    """A bag opened for streaming its decoded messages (any topic); each pass goes through the salvage."""

    def __init__(self, path):
        self.bag = find_bag(path)
        self.salvage = None          # the Salvage of the last complete pass

    def messages(self, topics=None):
        """The decoded messages (mcap_ros2 objects) of the topics (all when None), in file order."""
        from mcap_ros2.decoder import DecoderFactory

        reader = Reader(self.bag)
        factory, decoders = DecoderFactory(), {}
        for record in reader.records():
            if type(record).__name__ != "Message":
                continue
            channel = reader.channels[record.channel_id]
            if topics is not None and channel.topic not in topics:
                continue
            if channel.schema_id not in decoders:
                schema = reader.schemas.get(channel.schema_id)
                decoders[channel.schema_id] = (factory.decoder_for(channel.message_encoding, schema)
                                               if schema is not None else None)
            decoder = decoders[channel.schema_id]
            if decoder is None:
                raise RecordingError(f"{self.bag}: {channel.topic}: no decoder for {channel.message_encoding}")
            yield decoder(record.data)
        self.salvage = reader.salvage

    @property
    def message_count(self):
        """Messages kept by the last complete pass (one pass is made if there was none)."""
        if self.salvage is None:
            for _ in self.messages(topics=()):
                pass
        return self.salvage.messages_kept


def open_recording(path) -> Recording:
    """The recording of a run directory, bag directory or .mcap file, for streaming its messages."""
    return Recording(path)


def bag_metadata(bag_dir) -> Optional[dict]:
    """The rosbag2_bagfile_information of bag_dir/metadata.yaml, or None when there is none that parses."""
    path = pathlib.Path(bag_dir) / "metadata.yaml"
    if not path.is_file():
        return None
    try:
        from autocal_core.yamlfile import read_text
        data = parse_yaml(read_text(path, "rosbag2 metadata file"), path)
    except InputError:
        return None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    return info if isinstance(info, dict) else None


# --- raw frames without a Python object per frame ------------------------------------------------

class RawFrameReader:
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
            except (struct.error, ValueError):
                pass
        return counter, values.tobytes(), self.field_names


# --- a run, as the offline tools need it ---------------------------------------------------------

@dataclasses.dataclass
class StepEvent:
    """One recorded calib_interfaces/StepEvent."""

    log_time: int
    event: int                   # START, END or ABORT
    index: int                   # 1-based step number
    count: int                   # the procedure's step count
    command: str
    message: str
    observation: Optional[dict]  # END of STATIC/ROTATE/REMOVE_OFFSET: the window spec


@dataclasses.dataclass
class RunRecording:
    """What a run's bag holds: metadata (procedure, layout, parameters), raw frames, step events, and the salvage."""

    bag: pathlib.Path
    metadata: dict               # MCAP metadata records: name -> {key: value}
    procedure: dict              # the `procedure` record (name, sha256, text, source)
    layout: object               # autocal_core.layout.Layout of the recorded layout text, or None
    parameters: dict             # node -> its parameters (parsed YAML)
    counters: np.ndarray         # sample counter of every raw frame, in bag order
    values: np.ndarray           # frames x fields, the frames' own field order, the layout's units
    field_names: list
    frame_times: np.ndarray      # log time (ns) of every raw frame
    events: list                 # StepEvent, in bag order
    salvage: Salvage

    @property
    def windows(self):
        """The window specs of the END events, in bag order."""
        return [e.observation for e in self.events if e.event == END and e.observation]

    @property
    def layout_text(self):
        return self.metadata.get("layout", {}).get("text", "")

    @property
    def layout_path(self):
        return self.metadata.get("layout", {}).get("path", "<bag>")


def rig_topic(topic):
    """A recorded topic's name in the rig's own terms: /<rig>/imu/raw_frame (a run with --rig) is /imu/raw_frame."""
    for name in (RAW_FRAME_TOPIC, STEP_EVENTS_TOPIC):
        if topic.endswith(name):
            return name
    return topic


def read_run(path) -> RunRecording:
    """Reads a recording (run directory, bag/ directory or .mcap), decoding only raw frames and step events."""
    from mcap_ros2.decoder import DecoderFactory

    reader = Reader(path)
    bag = reader.bag
    factory = DecoderFactory()
    decoders, frame_readers = {}, {}
    counters, rows, times, names, events = [], [], [], None, []
    wanted = {}
    for record in reader.records():
        kind = type(record).__name__
        if kind != "Message":
            continue
        topic = wanted.get(record.channel_id)
        if topic is None:
            topic = wanted[record.channel_id] = rig_topic(reader.channels[record.channel_id].topic)
        if topic not in (RAW_FRAME_TOPIC, STEP_EVENTS_TOPIC):
            continue
        channel = reader.channels[record.channel_id]
        decoder = decoders.get(channel.schema_id)
        if decoder is None:
            schema = reader.schemas.get(channel.schema_id)
            decoder = factory.decoder_for(channel.message_encoding, schema) if schema is not None else None
            if decoder is None:
                raise RecordingError(f"{bag}: {topic}: no decoder for {channel.message_encoding} / "
                                     f"{schema.encoding if schema else 'a lost schema'}")
            decoders[channel.schema_id] = decoder
        try:
            if topic == RAW_FRAME_TOPIC:
                frames = frame_readers.setdefault(channel.schema_id, RawFrameReader(decoder))
                counter, values, frame_names = frames.read(record.data)
                counters.append(counter)
                rows.append(values)
                times.append(record.log_time)
                names = names or frame_names
                continue
            event = decoder(record.data)
        except RecordingError:
            raise
        except Exception as exc:  # noqa: BLE001 - CDR that does not decode under an intact CRC: a foreign writer
            raise RecordingError(f"{bag}: {topic}: a message at log time {record.log_time} does not decode "
                                 f"({exc})") from None
        observation = None
        if event.event == END and event.observation_yaml:
            try:
                observation = parse_yaml(event.observation_yaml, f"{bag}: step {event.index}: observation_yaml")
            except InputError as exc:
                raise RecordingError(str(exc)) from None
        events.append(StepEvent(record.log_time, int(event.event), int(event.index), int(event.count),
                                event.command, event.message, observation))
    if len({len(r) for r in rows}) > 1:
        raise RecordingError(f"{bag}: raw frames of different lengths (the layout changed during the run)")
    values = (np.frombuffer(b"".join(rows), "<f8").reshape(len(rows), -1).astype(float) if rows
              else np.zeros((0, 0)))
    metadata = reader.metadata
    return RunRecording(bag, metadata, metadata.get("procedure", {}), _layout(bag, metadata),
                        _parameters(bag, metadata), np.array(counters, dtype=np.int64), values, names or [],
                        np.array(times, dtype=np.int64), events, reader.salvage)


def _layout(bag, metadata):
    from autocal_core.layout import LayoutError, parse_layout
    entry = metadata.get("layout", {})
    if not entry.get("text"):
        return None
    try:
        return parse_layout(entry["text"], f"{bag}: metadata layout ({entry.get('path', '?')})")
    except LayoutError as exc:
        raise RecordingError(str(exc)) from None


def _parameters(bag, metadata):
    out = {}
    for node, text in metadata.get("parameters", {}).items():
        try:
            out[node] = parse_yaml(text, f"{bag}: metadata parameters of {node}")
        except InputError as exc:
            raise RecordingError(str(exc)) from None
    return out


def procedure_steps(run: RunRecording) -> list:
    """The commands of the recorded procedure's steps (index 0 = step 1), [] when its text is not recorded."""
    text = run.procedure.get("text", "")
    if not text:
        return []
    try:
        data = parse_yaml(text, f"{run.bag}: metadata procedure")
    except InputError as exc:
        raise RecordingError(str(exc)) from None
    steps = data.get("steps") if isinstance(data, dict) else None
    return [str(s.get("command", "")) if isinstance(s, dict) else "" for s in steps or []]
