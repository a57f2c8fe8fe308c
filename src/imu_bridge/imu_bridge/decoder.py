"""Streaming decoder (and encoder) of the sensor unit's frames: bytes in, frames with counter and values out."""

import binascii
import struct
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from autocal_core.crc import INIT as CRC_INIT
from autocal_core.crc import crc16, seal_rows, slot_bytes
from autocal_core.layout import SYNC

# Values at or beyond 2^127 are refused like non-finite ones: a frame cut short by the next frame's
# sync bytes always ends in such a value (its last float's top byte is 0xFF), so the check catches
# truncation even when the rest of the frame is plausible.
VALUE_LIMIT = np.float32(2.0 ** 127)
# A float32 counts integers exactly only up to 2^24; beyond it the unit's counter stops growing.
COUNTER_EXACT = 2 ** 24
# Candidate frames validated per numpy batch: bounds the work wasted when a batch holds a rejection.
BATCH = 2048
# A frame is followed by a header with at most this many bytes wrong, or it may have been cut short.
DAMAGED_HEADER = 2
# Up to this many candidates are decoded with struct rather than numpy.
SMALL = 4


class Frame(NamedTuple):
    """A decoded frame: its sample counter, its field values (layout order, layout units), when it arrived."""

    counter: int
    values: tuple
    receive_time: "float | None"


@dataclass(frozen=True)
class DecoderStats:
    """Counts since the decoder was made (they survive reset())."""

    frames: int = 0  # frames decoded and handed out
    lost_frames: int = 0  # frames missing from the counter sequence (never arrived, or arrived damaged)
    resyncs: int = 0  # times bytes had to be skipped to find a frame start again (after the first frame)
    rejected_frames: int = 0  # sync + ID found, but non-finite, counter no sample number, length unproven or CRC wrong
    crc_failures: int = 0  # of rejected_frames: a layout with a crc field, and the frame's CRC did not match
    skipped_bytes: int = 0  # bytes that belonged to no frame
    counter_resets: int = 0  # the counter started again from a lower value (the unit restarted)


def encode_frame(layout, counter, values):
    """One frame on the wire: 8 x 0xFF, the layout's ID, float32 LE counter, then float32 LE values.

    With a crc field its value is ignored: the encoder writes the CRC of the frame into its slot.
    """
    values = tuple(values)
    if len(values) != len(layout.fields):
        raise ValueError(f"layout {layout.path} has {len(layout.fields)} fields, got {len(values)} values")
    frame = SYNC + layout.frame_id + struct.pack(f"<{1 + len(values)}f", counter, *values)
    if layout.crc_span is None:
        return frame
    start, end = layout.crc_span
    return frame[:end] + slot_bytes(crc16(frame[start:end]))


def encode_frames(layout, counters, values):
    """Many frames at once (numpy): counters (n,), values (n, fields) -> the bytes of n frames back to back."""
    counters = np.asarray(counters, dtype="<f4").reshape(-1, 1)
    values = np.asarray(values, dtype="<f4")
    if values.ndim != 2 or values.shape != (len(counters), len(layout.fields)):
        raise ValueError(f"values must be ({len(counters)}, {len(layout.fields)}), got {values.shape}")
    head = np.frombuffer(SYNC + layout.frame_id, dtype=np.uint8)
    rows = np.empty((len(counters), layout.frame_length), dtype=np.uint8)
    rows[:, :len(head)] = head
    rows[:, len(head):] = np.hstack([counters, values]).view(np.uint8)
    if layout.crc_span is not None:
        seal_rows(layout, rows)
    return rows.tobytes()


class FrameDecoder:
    """Finds frames in any byte stream, split anywhere; never raises on any input.

    A frame starts at 8 x 0xFF followed by the layout's ID. A candidate is rejected when any of its
    values is non-finite (or >= 2^127) or its counter is not a non-negative integer, or, when the
    layout has a crc field, its CRC does not match (counted in crc_failures too). With
    confirm_length (the default) a frame is handed out only once its length is proven: the next sync
    follows it directly or after 0xFF bytes only, or the line fell silent right after it (idle()); a
    frame followed by other bytes may have been cut short and padded by them, and is rejected.
    Lost frames are counted from counter gaps. A frame whose counter does not follow the last one is
    held until the next frame tells a real gap (or a restart of the unit's counter) from a damaged counter.
    """

    def __init__(self, layout, confirm_length=True):
        self.layout = layout
        self.confirm_length = confirm_length
        self._pattern = SYNC + layout.frame_id
        self._length = layout.frame_length
        self._value_offset = layout.header_length - 4  # the counter is the first float
        self._floats = len(layout.fields) + 1
        self._byte_offsets = np.arange(4 * self._floats) + self._value_offset
        self._struct = struct.Struct(f"<{self._floats}f")
        self._crc_span = layout.crc_span  # None: no checksum to check
        self._buffer = b""
        self._last = None  # counter of the last frame handed out
        self._pending = None  # a frame held because its counter did not follow _last
        self._grace_end = 0  # bytes before this buffer position belong to a rejected candidate
        self._discarding = False  # bytes were skipped since the last candidate
        self._locked = False  # a first candidate was found (skipping before it is no resync)
        self._waiting = False  # a complete frame starts the buffer, waiting for what follows it
        self._waiting_time = None  # when its last byte came
        self._batch = BATCH
        self._n = dict(frames=0, lost_frames=0, resyncs=0, rejected_frames=0, crc_failures=0, skipped_bytes=0,
                       counter_resets=0)

    @property
    def stats(self):
        return DecoderStats(**self._n)

    @property
    def lost_frames(self):
        """stats.lost_frames, cheaply (read per frame by the node)."""
        return self._n["lost_frames"]

    @property
    def awaiting_confirmation(self):
        """A complete frame waits for the next bytes (or for silence, idle()) to prove its length."""
        return self._waiting

    def reset(self):
        """A new stream (the port was reopened): drops partial bytes; counters and counts carry on."""
        self._n["skipped_bytes"] += len(self._buffer)
        self._buffer = b""
        self._grace_end = 0
        self._discarding = False
        self._locked = False
        self._waiting = False

    def flush(self):
        """End of stream (or a long silence): hands out a held frame as the start of a new sequence."""
        out = []
        if self._pending is not None:
            frame, self._pending = self._pending, None
            self._start_sequence(frame, out)
        return out

    def feed(self, data, receive_time=None):
        """Decodes the bytes of one read; returns the frames completed by them, in order."""
        return self._guarded(bytes(data), receive_time, False)

    def idle(self):
        """The line is silent after the bytes fed so far: a complete frame at their end had nothing appended."""
        if not self._waiting:
            return []
        return self._guarded(b"", self._waiting_time, True)

    def _guarded(self, data, receive_time, at_idle):
        try:
            return self._feed(data, receive_time, at_idle)
        except Exception:  # noqa: BLE001 - the contract is "never raises": drop the state, keep going
            self._buffer = b""
            self._grace_end = 0
            self._waiting = False
            return []

    def _feed(self, data, receive_time, at_idle):
        buf = self._buffer + data if self._buffer else data
        # A frame that waited for confirmation arrived with an earlier read.
        first_time = self._waiting_time if self._waiting else receive_time
        self._waiting = False
        out = []
        pos = 0
        n = self._n
        while True:
            saved = (n["resyncs"], n["skipped_bytes"], n["rejected_frames"], self._discarding, self._locked,
                     self._grace_end, self._waiting)
            starts, next_pos, complete = self._scan(buf, pos, self._batch, at_idle)
            if starts:
                counters, rows, consecutive, bad, crc_bad = self._check(buf, starts)
                times = [receive_time] * len(counters)
                if starts[0] == 0 and times:
                    times[0] = first_time
                if bad is not None:
                    # Replay the scan up to the bad candidate so that counts ignore what lay beyond it.
                    (n["resyncs"], n["skipped_bytes"], n["rejected_frames"], self._discarding, self._locked,
                     self._grace_end, self._waiting) = saved
                    self._scan(buf, pos, bad + 1, at_idle)
                    if bad:
                        self._sequence(counters, rows, consecutive, times, out)
                    # Not a frame after all: look for the next start from the byte after its sync.
                    n["rejected_frames"] += 1
                    n["crc_failures"] += crc_bad
                    pos = starts[bad] + 1
                    self._grace_end = starts[bad] + self._length
                    self._waiting = False
                    self._batch = 16
                    continue
                self._sequence(counters, rows, consecutive, times, out)
                self._batch = min(BATCH, 2 * self._batch)
            pos = next_pos
            if complete:
                break
        self._buffer = buf[pos:]
        self._grace_end = max(0, self._grace_end - pos)
        if self._waiting:
            # Still the same frame as before (at the buffer's start), or one completed by this read.
            self._waiting_time = first_time if pos == 0 else receive_time
        return out

    def _scan(self, buf, pos, limit, at_idle):
        """Up to limit candidate starts from pos; returns them, where to go on, and whether the buffer is used up."""
        pattern, length, find = self._pattern, self._length, buf.find
        end = len(buf)
        starts = []
        while len(starts) < limit:
            s = find(pattern, pos)
            if s < 0:
                # Keep what could be the beginning of a sync; the rest belongs to no frame.
                keep = max(pos, end - len(pattern) + 1)
                self._skip(pos, keep)
                return starts, keep, True
            if s > pos:
                self._skip(pos, s)
            if self._discarding:
                if self._locked:
                    self._n["resyncs"] += 1
                self._discarding = False
            self._locked = True
            after = s + length
            if after > end:
                return starts, s, True
            if self.confirm_length:
                proven = self._proven(buf, after, at_idle)
                if proven is None:
                    self._waiting = True
                    return starts, s, True
                if not proven:
                    self._n["rejected_frames"] += 1
                    self._grace_end = after
                    pos = s + 1
                    continue
            starts.append(s)
            pos = after
        return starts, pos, False

    def _proven(self, buf, after, at_idle):
        """Is the frame ending at `after` of the right length: True, False, or None (not known yet)?

        Proven when the next frame's header starts right there (up to DAMAGED_HEADER bytes wrong:
        a damaged next header still marks the boundary), or when only 0xFF bytes come before the
        next sync (a cut frame padded by 0xFF would have failed the value check).
        """
        pattern = self._pattern
        if buf.startswith(pattern, after):
            return True
        if after == len(buf):
            return True if at_idle else None  # nothing after it yet (the usual end of a read)
        head = buf[after:after + len(pattern)]
        wrong = sum(1 for x, y in zip(head, pattern) if x != y)
        if wrong <= DAMAGED_HEADER:
            if len(head) == len(pattern):
                return True
            if not at_idle:
                return None  # the rest of the header may yet come
            if wrong == 0:
                return True  # silence after the beginning of a header: the next frame was cut
        following = buf.find(pattern, after)
        if following > after:
            return buf.count(b"\xff", after, following) == following - after
        # No sync yet: only 0xFF, or 0xFF then the beginning of a sync and ID, may still become one.
        tail = buf[after:]
        rest = tail.lstrip(b"\xff")
        if not rest or (len(tail) - len(rest) >= len(SYNC) and self.layout.frame_id.startswith(rest)):
            return True if at_idle else None
        return False

    def _skip(self, start, stop):
        start = max(start, self._grace_end)
        if stop > start:
            self._n["skipped_bytes"] += stop - start
            self._discarding = True

    def _check(self, buf, starts):
        """Decodes candidates: (counters, value rows, consecutive?, index of the first non-frame or None,
        whether that one failed its CRC)."""
        count = len(starts)
        crc_span = self._crc_span
        if count <= SMALL:
            # A read of a few frames (the live case): struct is cheaper than setting up numpy.
            unpack, offset, length = self._struct.unpack_from, self._value_offset, self._length
            counters, rows = [], []
            view = memoryview(buf) if crc_span else None
            for i, s in enumerate(starts):
                if crc_span and view[s + crc_span[1]:s + length] != slot_bytes(
                        binascii.crc_hqx(view[s + crc_span[0]:s + crc_span[1]], CRC_INIT)):
                    return counters, rows, False, i, True
                # The top byte of every float (LE): a value is non-finite or >= 2^127 exactly when its
                # exponent is 254 or 255, that is when the top byte's low seven bits are all ones.
                tops = buf[s + offset + 3:s + length:4]
                floats = unpack(buf, s + offset)
                c = floats[0]
                if b"\x7f" in tops or b"\xff" in tops or c < 0 or c != int(c):
                    return counters, rows, False, i, False
                counters.append(int(c))
                rows.append(floats[1:])
            return counters, rows, counters == list(range(counters[0], counters[0] + count)), None, False
        if starts[-1] - starts[0] == (count - 1) * self._length:
            # Back-to-back frames (the normal case): a strided view, no copy.
            block = np.ndarray((count, self._floats), dtype="<f4", buffer=buf,
                               offset=starts[0] + self._value_offset, strides=(self._length, 4))
        else:
            raw = np.frombuffer(buf, dtype=np.uint8)
            block = raw[np.add.outer(np.asarray(starts), self._byte_offsets)].view("<f4")
        column = block[:, 0]
        with np.errstate(all="ignore"):  # NaN and inf are expected input here, not a numerical accident
            ok = (np.abs(block) < VALUE_LIMIT).all(axis=1) & (column >= 0) & (column == np.floor(column))
        crc_ok = self._crc_matches(buf, starts, block) if crc_span else None
        if crc_ok is not None:
            ok &= crc_ok
        bad = None if ok.all() else int(np.argmin(ok))
        crc_bad = bad is not None and crc_ok is not None and not crc_ok[bad]
        if bad is not None:
            block, column = block[:bad], column[:bad]
        consecutive = bool((np.diff(column) == 1).all())
        rows = list(map(tuple, block[:, 1:].tolist()))
        return column.astype(np.int64).tolist(), rows, consecutive, bad, crc_bad

    def _crc_matches(self, buf, starts, block):
        """Per candidate: does its crc slot (the block's last column) hold the CRC of its covered bytes, bit for bit?"""
        view, (a, b) = memoryview(buf), self._crc_span
        crcs = np.array([binascii.crc_hqx(view[s + a:s + b], CRC_INIT) for s in starts], dtype="<f4")
        return block[:, -1].view("<u4") == crcs.view("<u4")

    def _sequence(self, counters, rows, consecutive, times, out):
        """Hands out frames in counter order, counting gaps, holding a frame whose counter jumped."""
        if consecutive and self._pending is None and self._last is not None and counters[0] == self._last + 1:
            out.extend(map(Frame, counters, rows, times))
            self._last = counters[-1]
            self._n["frames"] += len(counters)
            return
        for counter, row, t in zip(counters, rows, times):
            self._next(Frame(counter, row, t), out)

    def _next(self, frame, out):
        c, last, pending = frame.counter, self._last, self._pending
        if pending is None:
            if last is None or c == last + 1 or (c == last and c >= COUNTER_EXACT):
                self._emit(frame, out)
            else:
                self._pending = frame
            return
        if c == pending.counter + 1:
            # The held frame starts a new sequence (frames were lost, or the unit restarted).
            self._pending = None
            self._start_sequence(pending, out)
            self._emit(frame, out)
        elif c == last + 1:
            # The held frame's counter was damaged: it was not a sample of this sequence.
            self._pending = None
            self._n["rejected_frames"] += 1
            self._emit(frame, out)
        else:
            self._pending = None
            if last < pending.counter < c:
                self._start_sequence(pending, out)
            else:
                self._n["rejected_frames"] += 1
            self._next(frame, out)

    def _start_sequence(self, frame, out):
        if frame.counter > self._last:
            self._n["lost_frames"] += frame.counter - self._last - 1
        else:
            self._n["counter_resets"] += 1
        self._emit(frame, out)

    def _emit(self, frame, out):
        out.append(frame)
        self._last = frame.counter
        self._n["frames"] += 1
