"""recorder.recover over the salvage reader: a damaged bag's every intact message into a clean, indexed bag."""

import collections
import shutil

import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Message

from autocal_core.recording import Reader
from calib_sequencer.recorder import BAG_FILE, RecorderError, recover
from rostest_support import ROOT

BAG = ROOT / "bags" / "sim_short_run" / "bag"


def _damaged(tmp_path, damage):
    bag = tmp_path / "bag"
    shutil.copytree(BAG, bag)
    data = bytearray((bag / BAG_FILE).read_bytes())
    (bag / BAG_FILE).write_bytes(damage(data))
    return bag


def _keys(messages):
    return collections.Counter((m.log_time, m.sequence, bytes(m.data)) for m in messages)


def _burst(data):
    for k in range(len(data) // 3, len(data) // 3 + 200):
        data[k] ^= 0x5A
    return bytes(data)


@pytest.mark.parametrize("damage", [_burst, lambda data: bytes(data[:len(data) * 2 // 3])], ids=["burst", "cut"])
def test_recover_into_a_new_directory_keeps_exactly_the_salvaged_messages(tmp_path, damage):
    bag = _damaged(tmp_path, damage)
    before = (bag / BAG_FILE).read_bytes()
    reader = Reader(bag)
    salvaged = _keys(r for r in reader.records() if isinstance(r, Message))
    count, salvage = recover(bag, tmp_path / "bag_recovered", with_salvage=True)
    assert count == sum(salvaged.values()) == salvage.messages_kept and salvage.damaged
    assert (bag / BAG_FILE).read_bytes() == before                      # the damaged bag is left alone
    with open(tmp_path / "bag_recovered" / BAG_FILE, "rb") as stream:
        recovered = make_reader(stream, validate_crcs=True)
        summary = recovered.get_summary()
        assert summary.statistics.message_count == count and summary.chunk_indexes
        assert _keys(m for _, _, m in recovered.iter_messages(log_time_order=False)) == salvaged
        metadata = {m.name: m.metadata for m in recovered.iter_metadata()}
    assert {"procedure", "layout", "parameters", "plan", "salvage"} <= set(metadata)
    assert metadata["salvage"]["messages_lost"] == str(salvage.messages_lost)
    info = yaml.safe_load((tmp_path / "bag_recovered" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == count
    per_topic = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert per_topic["/imu/raw_frame"] == sum(1 for r in Reader(tmp_path / "bag_recovered").records()
                                              if isinstance(r, Message) and r.channel_id == _raw_channel(summary))


def _raw_channel(summary):
    return next(c.id for c in summary.channels.values() if c.topic == "/imu/raw_frame")


def test_recover_in_place_keeps_the_damaged_file_beside(tmp_path):
    bag = _damaged(tmp_path, _burst)
    count = recover(bag)
    assert (bag / (BAG_FILE + ".damaged")).is_file()
    assert not Reader(bag).salvage.damaged and count > 17000
    reader = Reader(bag)
    assert sum(1 for r in reader.records() if isinstance(r, Message)) == count and not reader.salvage.damaged


def test_recover_refuses_an_empty_bag_in_one_line(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / BAG_FILE).write_bytes(b"")
    with pytest.raises(RecorderError, match=r"empty file \(0 bytes\)"):
        recover(bag, tmp_path / "out")
    assert not (tmp_path / "out").exists()
