"""The recording reader salvages a damaged MCAP: truncated or bit-flipped anywhere, it keeps exactly the messages
of the chunks the damage did not touch and says what was lost; files that hold no recording get one line."""

import collections
import io
import pathlib
import shutil
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

from autocal_core import recording
from autocal_core.recording import Reader, RecordingError

ROOT = pathlib.Path(__file__).resolve().parents[3]
RUN = ROOT / "bags" / "sim_short_run"
TIME_FIELDS = (9, 25)        # a chunk's message_start/end_time: outside its CRC, and not needed to read it


class Truth:
    """The intact recording's chunks (byte ranges, messages, channel definitions) from its own index."""

    def __init__(self, data):
        self.data = data
        self.size = len(data)
        reader = make_reader(io.BytesIO(data))
        summary = reader.get_summary()
        self.summary_start = struct.unpack_from("<Q", data, self.size - 8 - 20)[0]   # the footer's first field
        self.total = summary.statistics.message_count
        self.chunks = []     # (start, end, [message keys], {channel ids defined inside})
        for index in summary.chunk_indexes:
            start, end = index.chunk_start_offset, index.chunk_start_offset + index.chunk_length
            body = data[start + 9:end]
            chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
            inner = breakup_chunk(chunk, validate_crc=True)
            keys = [_key(m) for m in inner if isinstance(m, Message)]
            defined = {r.id for r in inner if type(r).__name__ == "Channel"}
            self.chunks.append((start, end, keys, defined, [m.log_time for m in inner if isinstance(m, Message)]))
        self.all = collections.Counter(k for c in self.chunks for k in c[2])
        assert sum(self.all.values()) == self.total

    def expected(self, ranges):
        """Messages of untouched chunks whose channel is still defined somewhere untouched; lost log times."""
        def touched(start, end):
            parts = [(start, start + TIME_FIELDS[0]), (start + TIME_FIELDS[1], end)]
            return any(a < d1 and d0 < b for a, b in parts for d0, d1 in ranges)
        intact = [c for c in self.chunks if not touched(c[0], c[1])]
        summary_ok = not any(d0 < self.size and self.summary_start < d1 for d0, d1 in ranges)
        defined = set().union(*(c[3] for c in intact))
        known = (lambda ch: True) if summary_ok else (lambda ch: ch in defined)
        kept = collections.Counter(k for c in intact for k in c[2] if known(k[0]))
        lost_times = [t for c in self.chunks if touched(c[0], c[1]) for t in c[4]]
        return kept, lost_times, len(self.chunks) - len(intact), summary_ok


def _key(message):
    return (message.channel_id, message.sequence, message.log_time, message.publish_time, bytes(message.data))


@pytest.fixture(scope="module")
def truth():
    return Truth((RUN / "bag" / "bag_0.mcap").read_bytes())


def salvage(tmp_path, name, data, metadata=True):
    bag = tmp_path / name
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(data)
    if metadata:
        shutil.copy(RUN / "bag" / "metadata.yaml", bag)
    reader = Reader(bag)
    kept = collections.Counter(_key(r) for r in reader.records() if isinstance(r, Message))
    return kept, reader.salvage, reader


def check(truth, kept, report, ranges):
    expected, lost_times, chunks_lost, summary_ok = truth.expected(ranges)
    assert kept == expected
    assert report.messages_kept == sum(expected.values())
    # metadata.yaml (and the intact summary, when there is one) give the total: the loss is exact.
    assert report.exact and report.messages_lost == truth.total - sum(expected.values())
    if summary_ok:
        assert report.indexed and report.chunks_lost == chunks_lost
        lost = set(lost_times)
        for first, last in report.lost_spans:   # spans are tight: they start and end at lost messages
            assert first in lost and last in lost
    for t in lost_times:
        assert any((a is None or a <= t) and (b is None or t <= b) for a, b in report.lost_spans), t
    if lost_times:
        assert report.damaged and report.describe().count("\n") == 0


def test_an_intact_recording_reads_whole(truth, tmp_path):
    kept, report, reader = salvage(tmp_path, "intact", truth.data)
    assert kept == truth.all and not report.damaged and report.messages_lost == 0
    assert set(reader.metadata) == {"procedure", "parameters", "layout", "plan"}
    assert "intact" in report.describe()


@pytest.mark.parametrize("fraction", np.linspace(0.0, 1.0, 30, endpoint=False)[1:].tolist() + [0.999])
def test_a_truncated_recording_keeps_every_chunk_before_the_cut(truth, tmp_path, fraction):
    cut = max(9, int(truth.size * fraction))
    kept, report, _ = salvage(tmp_path, "cut", truth.data[:cut])
    check(truth, kept, report, [(cut, truth.size)])
    assert report.truncated


def test_a_cut_inside_the_header_still_names_an_mcap_file_with_nothing_left(truth, tmp_path):
    kept, report, _ = salvage(tmp_path, "cut", truth.data[:40])
    assert not kept and report.truncated and report.messages_lost == truth.total


def flipped(data, at, n, seed):
    rng = np.random.default_rng(seed)
    out = bytearray(data)
    noise = rng.integers(1, 256, size=min(n, len(data) - at), dtype=np.uint8)   # every byte changes
    out[at:at + len(noise)] = (np.frombuffer(bytes(out[at:at + len(noise)]), np.uint8) ^ noise).tobytes()
    return bytes(out), (at, at + len(noise))


@pytest.mark.parametrize("n", [1, 200])
@pytest.mark.parametrize("fraction", np.linspace(0.0, 1.0, 30, endpoint=False).tolist() + [0.9999])
def test_flipped_bytes_lose_only_the_chunks_they_touch(truth, tmp_path, fraction, n):
    at = min(truth.size - 1, int(truth.size * fraction))
    data, hit = flipped(truth.data, at, n, seed=at)
    kept, report, _ = salvage(tmp_path, "flip", data)
    check(truth, kept, report, [hit])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(at=st.integers(min_value=0), n=st.sampled_from([1, 7, 200]), seed=st.integers(0, 2**16))
def test_flips_anywhere_property(truth, tmp_path_factory, at, n, seed):
    at %= truth.size
    data, hit = flipped(truth.data, at, n, seed)
    kept, report, _ = salvage(tmp_path_factory.mktemp("p"), "flip", data)
    check(truth, kept, report, [hit])


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(first=st.integers(min_value=0), second=st.integers(min_value=0), cut=st.booleans())
def test_two_damages_and_a_cut_property(truth, tmp_path_factory, first, second, cut):
    a, b = sorted((first % truth.size, second % truth.size))
    data, hit1 = flipped(truth.data, a, 200, a)
    data, hit2 = flipped(data, b, 1, b)
    ranges = [hit1, hit2]
    if cut:
        end = (a + b) // 2 + 1000
        data = data[:end]
        ranges.append((end, truth.size))
    try:
        kept, report, _ = salvage(tmp_path_factory.mktemp("p"), "two", data)
    except RecordingError as error:
        # Without its magic and without an intact chunk a file cannot be told from a foreign one.
        assert a < 8 and not truth.expected(ranges)[0] and "not an MCAP file" in str(error)
        return
    check(truth, kept, report, ranges)


def test_without_metadata_yaml_a_cut_is_estimated(truth, tmp_path):
    cut = truth.size // 3
    kept, report, _ = salvage(tmp_path, "cut", truth.data[:cut], metadata=False)
    expected, lost_times, _, _ = truth.expected([(cut, truth.size)])
    assert kept == expected and not report.exact and report.messages_lost > 0
    assert "~" in report.describe() and report.lost_spans[0][1] is None


@pytest.mark.parametrize("content, reason", [
    (b"", "empty file (0 bytes)"),
    (b"hello, not a bag\n" * 100, "not an MCAP file"),
    (bytes(np.random.default_rng(5).integers(0, 256, 200_000, dtype=np.uint8)), "not an MCAP file"),
    (recording.MAGIC, ""),
])
def test_files_that_hold_no_recording_get_one_line(tmp_path, content, reason):
    path = tmp_path / "bag_0.mcap"
    path.write_bytes(content)
    reader = Reader(path)
    if not reason:     # the magic alone: an MCAP file with nothing in it
        assert list(reader.records()) == [] and reader.salvage.messages_kept == 0
        return
    with pytest.raises(RecordingError) as error:
        list(reader.records())
    assert str(error.value).startswith(str(path)) and reason in str(error.value)
    assert "\n" not in str(error.value)


def test_a_directory_without_a_bag_is_named(tmp_path):
    with pytest.raises(RecordingError, match="no recording"):
        recording.find_bag(tmp_path)
    with pytest.raises(RecordingError, match="no recording"):
        recording.find_bag(tmp_path / "nowhere")


def test_read_run_parses_the_recorded_layout_procedure_and_events():
    run = recording.read_run(RUN)
    assert run.layout is not None and run.layout.field_names[:1] == tuple(run.field_names[:1])
    assert run.procedure["name"] and len(run.windows) == len([e for e in run.events if e.observation])
    assert len(run.counters) == len(run.values) == len(run.frame_times) > 1000
    commands = recording.procedure_steps(run)
    assert {e.command for e in run.events} <= set(commands)


def test_open_recording_streams_decoded_messages_of_a_topic(truth, tmp_path):
    data, _ = flipped(truth.data, truth.size // 2, 200, seed=1)
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(data)
    rec = recording.open_recording(bag)
    states = list(rec.messages(topics=["/table/state"]))
    assert states and hasattr(states[-1], "inner_velocity")
    expected = truth.expected([(truth.size // 2, truth.size // 2 + 200)])[0]
    assert rec.message_count == sum(expected.values()) and rec.salvage.damaged


@pytest.mark.parametrize("indexed", [True, False])
@pytest.mark.parametrize("at", [0, 3, 12, 20])
def test_damage_before_the_metadata_records_resynchronises_on_them(truth, tmp_path, at, indexed):
    data, hit = flipped(truth.data, at, 4, seed=at)    # the magic or the header record
    if not indexed:
        data = data[:truth.summary_start + 10]         # no summary: only the scan finds the metadata
    kept, report, reader = salvage(tmp_path, "head", data)
    assert set(reader.metadata) == {"procedure", "parameters", "layout", "plan"}
    assert kept == truth.all and report.damaged and report.messages_lost == 0
    assert reader.metadata["layout"]["text"].startswith(recording.read_run(RUN).layout_text[:20])
