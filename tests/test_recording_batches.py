"""Reader.records(batches=True): the same messages as one by one (channel, log time, bytes), and the same salvage of a damaged file."""

import pathlib
import shutil

import numpy as np
import pytest

from autocal_core.recording import Reader

ROOT = pathlib.Path(__file__).resolve().parents[1]
RUN = ROOT / "bags" / "sim_short_run"


def _messages(path, batches):
    reader = Reader(path)
    out, batched = [], 0
    for record in reader.records(batches=batches):
        kind = type(record).__name__
        if kind == "MessageBatch":
            batched += len(record.log_times)
            out += [(int(c), int(t), bytes(d)) for c, t, d in zip(record.channel_ids, record.log_times, record.data)]
        elif kind == "Message":
            out.append((record.channel_id, record.log_time, bytes(record.data)))
    return out, batched, reader.salvage


@pytest.fixture(scope="module")
def uniform_bag(tmp_path_factory):
    """A bag of raw frames only (one length): the simulator's offline recording, 30 s at 200 Hz."""
    from calib_sequencer.offline_recording import write_recording
    return write_recording(tmp_path_factory.mktemp("batches") / "run", 30.0, seed=2)


@pytest.mark.parametrize("which", ["uniform", "example_run"])
def test_batches_hold_the_same_messages(which, uniform_bag):
    bag = uniform_bag if which == "uniform" else RUN
    one, _, s1 = _messages(bag, False)
    many, batched, s2 = _messages(bag, True)
    assert many == one and s1.messages_kept == s2.messages_kept == len(one)
    if which == "uniform":
        assert batched > 0.5 * len(one)     # all but the first chunk (it holds the schema and channel)


def test_a_damaged_chunk_is_lost_the_same_way(uniform_bag, tmp_path):
    bag = tmp_path / "bag_0.mcap"
    shutil.copy(uniform_bag / "bag" / "bag_0.mcap", bag)
    data = bytearray(bag.read_bytes())
    data[len(data) // 2] ^= 0x5A          # inside a chunk: its CRC fails, the chunk is lost
    bag.write_bytes(bytes(data))
    one, _, s1 = _messages(bag, False)
    many, _, s2 = _messages(bag, True)
    assert many == one
    assert s1.damaged and s2.damaged and s1.describe() == s2.describe()
    assert s1.messages_lost == s2.messages_lost > 0
