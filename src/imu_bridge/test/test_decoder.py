"""The frame decoder: exact frames out of any stream, split anywhere; honest counts; never an exception."""

import math
import pathlib
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from autocal_core.crc import crc16, frame_crc_ok
from autocal_core.layout import SYNC, load_layout, parse_layout
from imu_bridge.decoder import FrameDecoder, encode_frame, encode_frames

LAYOUTS = pathlib.Path(__file__).resolve().parents[2] / "autocal_core" / "layouts"
SCC4 = load_layout(LAYOUTS / "scc4.yaml")
SIX = load_layout(LAYOUTS / "six_dof.yaml")
# An odd-length ID: fields are not 4-byte aligned in the buffer.
ODD = parse_layout("""
frame_id: XYZ
rate_hz: 100
fields:
  - {sensor: a, axis: x, kind: accel, unit: g}
  - {sensor: a, axis: y, kind: accel, unit: g}
  - {sensor: a, axis: z, kind: accel, unit: g}
triads: {acc: {kind: accel, x: a.x, y: a.y, z: a.z}}
imus: {i: {accel: acc, frame_id: i_link}}
""")
SCC4_CRC = load_layout(LAYOUTS / "scc4_crc.yaml")
# A checksum behind an odd-length ID: the covered bytes and the slot are not 4-byte aligned.
ODD_CRC = parse_layout("""
frame_id: XYC
rate_hz: 100
fields:
  - {sensor: a, axis: x, kind: accel, unit: g}
  - {sensor: a, axis: y, kind: accel, unit: g}
  - {sensor: a, axis: z, kind: accel, unit: g}
  - {sensor: frame, axis: crc, kind: crc}
triads: {acc: {kind: accel, x: a.x, y: a.y, z: a.z}}
imus: {i: {accel: acc, frame_id: i_link}}
""")
CRC_LAYOUTS = [SCC4_CRC, ODD_CRC]
LAYOUT_CHOICE = st.sampled_from([SCC4, SIX, ODD, *CRC_LAYOUTS])

# Sensor values: any float32 below 2^127 in magnitude (larger ones are refused as the mark of a cut frame).
VALUE = st.floats(min_value=-2.0 ** 126, max_value=2.0 ** 126, width=32, allow_nan=False)


def f32(values):
    return tuple(float(np.float32(v)) for v in values)


def decode_all(layout, chunks, confirm_length=True):
    """Feeds the reads in order, then the line falls silent and the stream ends."""
    decoder = FrameDecoder(layout, confirm_length=confirm_length)
    frames = []
    for t, chunk in enumerate(chunks):
        frames += decoder.feed(chunk, float(t))
    frames += decoder.idle()
    frames += decoder.flush()
    return decoder, frames


def split(data, cuts):
    points = sorted({c % (len(data) + 1) for c in cuts})
    edges = [0, *points, len(data)]
    return [data[a:b] for a, b in zip(edges, edges[1:])]


def test_encode_frame_is_the_wire_format():
    values = [float(i) / 4 for i in range(26)]
    frame = encode_frame(SCC4, 7, values)
    assert len(frame) == SCC4.frame_length == 120
    assert frame[:8] == b"\xff" * 8 and frame[8:12] == b"SCC4"
    assert struct.unpack("<f", frame[12:16]) == (7.0,)
    assert struct.unpack_from("<26f", frame, 16) == tuple(values)
    assert encode_frames(SCC4, [7], [values]) == frame
    with pytest.raises(ValueError):
        encode_frame(SCC4, 7, values[:-1])


def test_decodes_back_to_back_frames_exactly_with_receive_time():
    rng = np.random.default_rng(3)
    values = rng.normal(scale=100, size=(50, 26)).astype(np.float32)
    data = encode_frames(SCC4, np.arange(10, 60), values)
    decoder = FrameDecoder(SCC4)
    frames = decoder.feed(data[:1000], 1.5) + decoder.feed(data[1000:], 2.5)
    # the last frame's length is proven only by what follows it: here, silence
    assert decoder.awaiting_confirmation and [f.counter for f in frames] == list(range(10, 59))
    frames += decoder.idle()
    assert not decoder.awaiting_confirmation and decoder.idle() == []
    assert [f.counter for f in frames] == list(range(10, 60))
    assert all(f.values == tuple(v.tolist()) for f, v in zip(frames, values))
    assert frames[0].receive_time == 1.5 and frames[-1].receive_time == 2.5
    # frame 8 (bytes 960..1079) was completed by the second read
    assert frames[7].receive_time == 1.5 and frames[8].receive_time == 2.5
    assert decoder.stats.frames == 50 and decoder.stats.lost_frames == 0
    assert decoder.stats.resyncs == 0 and decoder.stats.skipped_bytes == 0


def test_byte_by_byte_and_startup_mid_frame():
    data = b"".join(encode_frame(SIX, c, [c] * 8) for c in range(5))
    decoder, frames = decode_all(SIX, [data[i:i + 1] for i in range(30, len(data))])
    assert [f.counter for f in frames] == [1, 2, 3, 4]
    # joining the stream mid-frame is no resync, but the bytes are skipped
    assert decoder.stats.resyncs == 0 and decoder.stats.skipped_bytes == 48 - 30


def test_counts_lost_frames_from_counter_gaps():
    data = b"".join(encode_frame(SIX, c, [0.5] * 8) for c in [0, 1, 2, 6, 7, 8, 20, 21])
    decoder, frames = decode_all(SIX, [data])
    assert [f.counter for f in frames] == [0, 1, 2, 6, 7, 8, 20, 21]
    assert decoder.stats.lost_frames == 3 + 11 and decoder.stats.counter_resets == 0


def test_a_frame_after_a_gap_is_held_until_the_next_confirms_it():
    decoder = FrameDecoder(SIX)

    def send(counter):  # one frame, then silence
        return decoder.feed(encode_frame(SIX, counter, [0] * 8)) + decoder.idle()

    assert len(send(0) + send(1)) == 2
    assert send(5) == []
    assert [f.counter for f in send(6)] == [5, 6]
    assert decoder.stats.lost_frames == 3
    assert send(9) == []
    assert [f.counter for f in decoder.flush()] == [9]
    assert decoder.flush() == [] and decoder.stats.lost_frames == 5


def test_a_damaged_counter_is_rejected_not_counted_as_a_huge_gap():
    counters = [10, 11, 4107, 13, 14]  # 12 with a flipped exponent bit
    data = b"".join(encode_frame(SIX, c, [1.0] * 8) for c in counters)
    decoder, frames = decode_all(SIX, [data])
    assert [f.counter for f in frames] == [10, 11, 13, 14]
    assert decoder.stats.lost_frames == 1 and decoder.stats.rejected_frames == 1


def test_a_counter_that_starts_again_is_a_reset_not_a_loss():
    data = b"".join(encode_frame(SIX, c, [1.0] * 8) for c in [500, 501, 0, 1, 2])
    decoder, frames = decode_all(SIX, [data])
    assert [f.counter for f in frames] == [500, 501, 0, 1, 2]
    assert decoder.stats.counter_resets == 1 and decoder.stats.lost_frames == 0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 2.0 ** 127, -3e38])
def test_rejects_non_finite_values(bad):
    values = [1.0] * 8
    values[3] = bad
    data = encode_frame(SIX, 0, [1.0] * 8) + encode_frame(SIX, 1, values) + encode_frame(SIX, 2, [2.0] * 8)
    decoder, frames = decode_all(SIX, [data])
    assert [f.counter for f in frames] == [0, 2]
    assert decoder.stats.rejected_frames == 1 and decoder.stats.lost_frames == 1
    assert decoder.stats.resyncs == 0


@pytest.mark.parametrize("counter", [-1.0, 2.5, math.nan])
def test_rejects_a_counter_that_is_no_sample_number(counter):
    data = encode_frame(SIX, 0, [1.0] * 8) + encode_frame(SIX, counter, [1.0] * 8) + encode_frame(SIX, 2, [1.0] * 8)
    decoder, frames = decode_all(SIX, [data])
    assert [f.counter for f in frames] == [0, 2] and decoder.stats.rejected_frames == 1


@pytest.mark.parametrize("layout", [SCC4, SIX, ODD], ids=lambda l: l.frame_id.decode())
def test_every_truncation_followed_by_a_frame_is_rejected(layout):
    """Cut anywhere after the ID, a frame swallows the next frame's sync and is refused (no checksum needed)."""
    n = len(layout.fields)
    rng = np.random.default_rng(0)
    for keep in range(len(SYNC) + len(layout.frame_id), layout.frame_length):
        values = rng.uniform(-200, 200, size=(3, n)).astype(np.float32)
        frames = [encode_frame(layout, c, v) for c, v in zip([0, 1, 2], values)]
        decoder, out = decode_all(layout, [frames[0] + frames[1][:keep] + frames[2]])
        assert [f.counter for f in out] == [0, 2], keep
        assert decoder.stats.rejected_frames == 1 and decoder.stats.lost_frames == 1


def test_confirms_the_id_after_the_sync_bytes():
    other = encode_frame(SCC4, 3, [1.0] * 26).replace(b"SCC4", b"SCC5")
    data = encode_frame(SCC4, 0, [1.0] * 26) + other + encode_frame(SCC4, 1, [1.0] * 26)
    decoder, frames = decode_all(SCC4, [data])
    assert [f.counter for f in frames] == [0, 1] and decoder.stats.resyncs == 1
    assert decoder.stats.skipped_bytes == 120


@pytest.mark.parametrize("confirm", [False, True])
def test_garbage_and_ff_runs_are_skipped_with_one_resync_each(confirm):
    data = (encode_frame(SIX, 0, [1.0] * 8) + b"\x00garbage" + b"\xff" * 23 + encode_frame(SIX, 1, [1.0] * 8)
            + b"\xff" * 8 + b"IM" + encode_frame(SIX, 2, [1.0] * 8))
    decoder, frames = decode_all(SIX, [data[i:i + 7] for i in range(0, len(data), 7)], confirm_length=confirm)
    assert decoder.stats.resyncs == 2 and decoder.stats.skipped_bytes == 8 + 23 + 10
    if confirm:
        # frame 0 is followed by garbage: it might be a cut frame padded by it, so it is refused;
        # frame 1 is followed by a damaged header, which still marks where frame 1 ends
        assert [f.counter for f in frames] == [1, 2] and decoder.stats.rejected_frames == 1
    else:
        assert [f.counter for f in frames] == [0, 1, 2] and decoder.stats.rejected_frames == 0


def test_a_cut_frame_padded_by_garbage_is_never_handed_out():
    frame = encode_frame(SIX, 1, [1.0] * 8)
    data = encode_frame(SIX, 0, [1.0] * 8) + frame[:30] + b"\x01" * 25 + encode_frame(SIX, 2, [1.0] * 8)
    decoder, frames = decode_all(SIX, [data], confirm_length=True)
    assert [f.counter for f in frames] == [0, 2] and decoder.stats.rejected_frames == 1
    # without the length check the padded frame comes out with the garbage in it
    _, frames = decode_all(SIX, [data], confirm_length=False)
    assert [f.counter for f in frames] == [0, 1, 2] and frames[1].values != (1.0,) * 8


def test_reset_drops_a_partial_frame_and_keeps_counting():
    decoder = FrameDecoder(SIX)
    assert [f.counter for f in decoder.feed(encode_frame(SIX, 0, [1.0] * 8)
                                            + encode_frame(SIX, 1, [1.0] * 8)[:30])] == [0]
    decoder.reset()
    frames = decoder.feed(encode_frame(SIX, 4, [1.0] * 8) + encode_frame(SIX, 5, [1.0] * 8)) + decoder.idle()
    assert [f.counter for f in frames] == [4, 5]
    assert decoder.stats.lost_frames == 3 and decoder.stats.skipped_bytes == 30 and decoder.stats.resyncs == 0


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout=LAYOUT_CHOICE, data=st.binary(max_size=3000), cuts=st.lists(st.integers(0, 3000), max_size=40))
def test_any_bytes_any_split_never_raise(layout, data, cuts):
    decoder, frames = decode_all(layout, split(data, cuts))
    for frame in frames:
        assert len(frame.values) == len(layout.fields)
        assert all(math.isfinite(v) for v in frame.values) and frame.counter >= 0
    stats = decoder.stats
    assert stats.frames == len(frames)
    assert min(stats.lost_frames, stats.resyncs, stats.rejected_frames, stats.skipped_bytes) >= 0


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout=LAYOUT_CHOICE, data=st.binary(max_size=400), cuts=st.lists(st.integers(0, 3000), max_size=20))
def test_frames_embedded_in_noise_never_raise(layout, data, cuts):
    """Noise sprinkled with real sync patterns and frames exercises the decoder's every branch."""
    frame = encode_frame(layout, 3, [1.0] * len(layout.fields))
    pieces = [data[i:i + 37] for i in range(0, len(data), 37)]
    stream = b"".join(p + (frame, SYNC + layout.frame_id, frame[:20])[len(p) % 3] for p in pieces)
    decode_all(layout, split(stream, cuts))


# One segment of a stream: what the sender did with frame n of a consecutive sequence.
INTACT = st.tuples(st.just("intact"), st.just(b""))
SEGMENT = st.one_of(
    INTACT, INTACT, INTACT, INTACT, INTACT,
    st.tuples(st.just("dropped"), st.just(b"")),
    st.tuples(st.just("nan"), st.just(b"")),
    st.tuples(st.just("truncated"), st.integers(1, 10 ** 6)),
    st.tuples(st.just("garbage"), st.one_of(
        st.binary(min_size=1, max_size=60),
        st.integers(1, 40).map(lambda n: b"\xff" * n),
        st.binary(max_size=3).map(lambda b: SYNC + b),
    )),
)


def proven_by_what_follows(layout, data, end):
    """The rule of confirm_length: after a frame ending at `end` comes a header (at most 2 bytes
    wrong), 0xFF bytes then a sync, or silence after 0xFF bytes (then maybe the ID's beginning)."""
    pattern = SYNC + layout.frame_id
    head = data[end:end + len(pattern)]
    wrong = sum(1 for x, y in zip(head, pattern) if x != y)
    if len(head) == len(pattern) and wrong <= 2 or len(head) < len(pattern) and wrong == 0:
        return True
    following = data.find(pattern, end)
    if following > end:
        return data[end:following].count(0xFF) == following - end
    tail = data[end:]
    rest = tail.lstrip(b"\xff")
    return following < 0 and (not rest or len(tail) - len(rest) >= 8 and layout.frame_id.startswith(rest))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout=LAYOUT_CHOICE, first=st.integers(0, 10 ** 6), segments=st.lists(SEGMENT, min_size=20, max_size=120),
       values=st.lists(VALUE, min_size=27, max_size=27), cuts=st.lists(st.integers(0, 10 ** 5), max_size=30),
       seed=st.integers(0, 2 ** 32 - 1), confirm=st.booleans())
def test_every_intact_frame_decoded_once_and_lost_frames_exact(layout, first, segments, values, cuts, seed, confirm):
    """Frames sent intact come out exactly once with exact values; lost = frames missing between them.

    Without confirm_length a frame cut short and followed by other bytes than a sync cannot be seen
    (those streams are left out); with it such a frame is never handed out, at the price of intact
    frames followed by garbage, which cannot be told from it.
    """
    n = len(layout.fields)
    rng = np.random.default_rng(seed)
    pattern = SYNC + layout.frame_id
    stream, sent, counter, after_cut, offset = [], [], first, False, 0
    for kind, arg in segments:
        if kind == "garbage":
            assume(pattern not in arg)
            assume(confirm or not after_cut)
            stream.append(arg)
            offset += len(arg)
            continue
        row = f32(np.roll(values[:n], counter) * rng.uniform(0.5, 1.0))
        frame = encode_frame(layout, counter, row)
        if layout.crc:  # the encoder wrote the CRC in the crc field's place
            row = row[:-1] + struct.unpack("<f", frame[-4:])
        piece = b""
        if kind == "intact":
            piece = frame
        elif kind == "nan":
            piece = frame[:-4] + struct.pack("<f", math.nan)
        elif kind == "truncated":
            piece = frame[:arg % layout.frame_length]
        if kind != "dropped":  # a dropped frame sends nothing: what follows a cut frame is still next
            sent.append((counter, row, offset, kind))
            after_cut = kind == "truncated"
        stream.append(piece)
        offset += len(piece)
        counter += 1
    assume(confirm or not after_cut)
    data = b"".join(stream)
    assume(data.count(pattern) == sum(s.count(pattern) for s in stream))  # no sync formed across pieces
    for c, row, start, kind in sent:
        end = start + layout.frame_length
        if kind == "truncated" and end <= len(data):
            # A cut frame padded by what follows into a plausible frame of the right length, followed
            # by what proves a length, is what it looks like: a whole frame (only a checksum could tell).
            floats = struct.unpack_from(f"<{n + 1}f", data, start + layout.header_length - 4)
            plausible = all(abs(v) < 2.0 ** 127 for v in floats) and floats[0] >= 0 and floats[0] == int(floats[0])
            assume(not (plausible and (not confirm or proven_by_what_follows(layout, data, end))))
    expected = [(c, row) for c, row, start, kind in sent if kind == "intact"
                and (not confirm or proven_by_what_follows(layout, data, start + layout.frame_length))]
    decoder, frames = decode_all(layout, split(data, cuts), confirm_length=confirm)
    assert [(f.counter, f.values) for f in frames] == expected
    expected_lost = expected[-1][0] - expected[0][0] + 1 - len(expected) if expected else 0
    assert decoder.stats.lost_frames == expected_lost
    assert decoder.stats.frames == len(expected)


# --- the frame checksum (layouts with a crc field) ------------------------------------------------

def test_encode_frame_writes_the_crc_of_counter_and_fields_into_the_last_slot():
    values = [float(i) / 4 for i in range(27)]
    frame = encode_frame(SCC4_CRC, 7, values)
    assert len(frame) == SCC4_CRC.frame_length == 124 and frame[8:12] == b"SC4C"
    assert SCC4_CRC.crc_span == (12, 120)
    crc = crc16(frame[12:120])
    assert frame[120:] == struct.pack("<f", float(crc)) and frame_crc_ok(SCC4_CRC, frame)
    assert frame[:120] == encode_frame(SCC4, 7, values[:26])[:8] + b"SC4C" + encode_frame(SCC4, 7, values[:26])[12:]
    assert encode_frames(SCC4_CRC, [7, 8], [values, values]) == frame + encode_frame(SCC4_CRC, 8, values)
    (decoded,) = decode_all(SCC4_CRC, [frame])[1]
    assert decoded.counter == 7 and decoded.values == tuple(values[:26]) + (float(crc),)


def test_a_wrong_crc_is_dropped_and_counted_and_the_stream_goes_on():
    frames = [encode_frame(SCC4_CRC, c, [1.0] * 27) for c in range(4)]
    damaged = bytearray(frames[1])
    damaged[40] ^= 0x01  # gyro3.rate's lowest mantissa bit: still a plausible value
    decoder, out = decode_all(SCC4_CRC, [frames[0] + bytes(damaged) + frames[2] + frames[3]])
    assert [f.counter for f in out] == [0, 2, 3]
    stats = decoder.stats
    assert stats.crc_failures == 1 and stats.rejected_frames == 1 and stats.lost_frames == 1
    # The same flip without a checksum goes through: what the crc field is for.
    plain = [encode_frame(SCC4, c, [1.0] * 26) for c in range(3)]
    hidden = bytearray(plain[1])
    hidden[40] ^= 0x01
    assert len(decode_all(SCC4, [plain[0] + bytes(hidden) + plain[2]])[1]) == 3


def test_negative_zero_in_the_slot_is_no_crc_of_zero():
    """The slot is compared bit for bit: -0.0 == 0.0 as floats, but it is not the encoder's 0."""
    base = encode_frame(ODD_CRC, 0, [0.0] * 4)
    # A frame whose CRC is 0 (one in 65536 counters; found by search, the same every run).
    frame = next(f for f in (encode_frame(ODD_CRC, c, [0.0] * 4) for c in range(1, 1 << 20))
                 if f[-4:] == struct.pack("<f", 0.0))
    flipped = frame[:-1] + bytes([frame[-1] ^ 0x80])
    assert struct.unpack("<f", flipped[-4:])[0] == 0.0
    decoder, out = decode_all(ODD_CRC, [base + flipped])
    assert [f.counter for f in out] == [0] and decoder.stats.crc_failures == 1


def _damage_stream(layout, values, count, victim, position, mask):
    frames = [encode_frame(layout, c, f32(np.roll(values[:len(layout.fields)], c))) for c in range(count)]
    damaged = bytearray(frames[victim])
    damaged[position] ^= mask
    frames[victim] = bytes(damaged)
    return frames


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout=st.sampled_from(CRC_LAYOUTS), values=st.lists(VALUE, min_size=27, max_size=27),
       count=st.integers(2, 12), victim=st.integers(0, 11), where=st.integers(0, 10 ** 6),
       flip=st.one_of(st.integers(0, 7).map(lambda b: 1 << b), st.integers(1, 255)),
       cuts=st.lists(st.integers(0, 10 ** 4), max_size=10), confirm=st.booleans())
def test_any_flipped_bit_or_byte_under_the_crc_is_detected_dropped_and_counted(
        layout, values, count, victim, where, flip, cuts, confirm):
    """One bit (or one byte XORed with any non-zero value) anywhere from the counter to the end of
    the crc slot: that frame is never handed out and counted as a CRC failure; every other frame
    comes out exactly once with exact values."""
    victim %= count
    start, _ = layout.crc_span
    position = start + where % (layout.frame_length - start)
    frames = _damage_stream(layout, values, count, victim, position, flip)
    data = b"".join(frames)
    pattern = SYNC + layout.frame_id
    assume(data.count(pattern) == count)  # the flip formed no extra frame start
    decoder, out = decode_all(layout, split(data, cuts), confirm_length=confirm)
    expected = [c for c in range(count) if c != victim]
    assert [f.counter for f in out] == expected
    for f in out:
        assert encode_frame(layout, f.counter, f.values) == frames[f.counter]
    stats = decoder.stats
    assert stats.crc_failures == 1 and stats.rejected_frames == 1
    assert stats.lost_frames == (1 if 0 < victim < count - 1 else 0)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout=st.sampled_from(CRC_LAYOUTS), values=st.lists(VALUE, min_size=27, max_size=27),
       count=st.integers(1, 12), cuts=st.lists(st.integers(0, 10 ** 4), max_size=10), confirm=st.booleans())
def test_valid_crc_frames_all_pass(layout, values, count, cuts, confirm):
    counters = list(range(100, 100 + count))
    rows = [f32(np.roll(values[:len(layout.fields)], c)) for c in counters]
    data = encode_frames(layout, counters, rows)
    assert data == b"".join(encode_frame(layout, c, r) for c, r in zip(counters, rows))
    decoder, out = decode_all(layout, split(data, cuts), confirm_length=confirm)
    assert [f.counter for f in out] == counters
    assert all(frame_crc_ok(layout, encode_frame(layout, f.counter, f.values)) for f in out)
    assert decoder.stats.crc_failures == 0 and decoder.stats.rejected_frames == 0
