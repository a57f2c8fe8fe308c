"""FrameReader: imu/raw_frame bytes unpacked in place give what rclpy's deserialisation gives, also for odd messages."""

import math

from calib_interfaces.msg import RawFrame
from rclpy.serialization import serialize_message

from operator_console.frames import FrameReader


def _frame(counter, values, names=None, frame_id="SCC4", lost=0):
    msg = RawFrame(sample_counter=counter, field_names=names or [f"f{i}.x" for i in range(len(values))],
                   values=values, lost_frames=lost)
    msg.header.frame_id = frame_id
    return serialize_message(msg)


def test_frames_of_one_shape_are_read_at_a_fixed_offset_and_agree_with_the_message():
    reader = FrameReader()
    assert reader.read(_frame(1, [1.0, 2.0, 3.0], lost=2)) == (["f0.x", "f1.x", "f2.x"], (1.0, 2.0, 3.0), 1, 2)
    assert reader._values is not None
    names, values, counter, lost = reader.read(_frame(2 ** 40, [-1.5, math.nan, 1e300], lost=7))
    assert counter == 2 ** 40 and lost == 7 and values[0] == -1.5 and math.isnan(values[1]) and values[2] == 1e300


def test_a_frame_of_another_shape_is_read_in_full_again():
    reader = FrameReader()
    reader.read(_frame(1, [1.0, 2.0]))
    for frame_id in ("S", "SCC4_LONGER_ID"):
        assert reader.read(_frame(5, [4.0, 5.0, 6.0], names=["a.x", "a.y", "a.z"], frame_id=frame_id)) == (
            ["a.x", "a.y", "a.z"], (4.0, 5.0, 6.0), 5, 0)
        assert reader.read(_frame(6, [7.0, 8.0, 9.0], names=["a.x", "a.y", "a.z"], frame_id=frame_id))[1:3] == (
            (7.0, 8.0, 9.0), 6)
