"""imu/raw_frame read from its CDR bytes: the values and the loss count unpacked in place, no message object per frame.

At 1,000 frames/s, building a Python RawFrame (its header, twenty field names, the values) per
frame costs most of the console's CPU. A layout fixes the message's shape: the frame ID and the
field names never change, so the message has one length and the values sit at one offset, just
before the trailing lost_frames (a uint64; the float64 array before it ends 8-aligned, so there is no
padding between them). The first message is deserialised in full to find and check the offsets; a
message whose length or fixed bytes (frame ID, field names, value count) differ is taken apart the
slow way again.
"""

import struct

from calib_interfaces.msg import RawFrame
from rclpy.serialization import deserialize_message

_U64 = struct.Struct("<Q")


class FrameReader:
    """Bytes of an imu/raw_frame -> (field names, values, sample_counter, lost_frames)."""

    def __init__(self):
        self._length = None
        self._names = None
        self._values = None        # struct of the values, None when the fast path failed its check
        self._offset = 0
        self._counter = 0          # offset of sample_counter: after the header, whose frame_id is fixed too

    def _learn(self, data):
        msg = deserialize_message(data, RawFrame)
        names, values = list(msg.field_names), tuple(msg.values)
        count = len(values)
        offset = len(data) - 8 - 8 * count
        unpack = struct.Struct(f"<{count}d")
        # Compared as bytes: a NaN value is equal to itself there.
        # 4 bytes encapsulation, stamp (8), frame_id (length, text, NUL), then 8-aligned from the encapsulation.
        counter = 4 + -(-(8 + 4 + len(msg.header.frame_id.encode()) + 1) // 8) * 8
        fits = (offset >= 0 and bytes(data[offset:offset + 8 * count]) == unpack.pack(*values)
                and _U64.unpack_from(data, len(data) - 8)[0] == msg.lost_frames
                and _U64.unpack_from(data, counter)[0] == msg.sample_counter)
        self._length, self._names, self._counter = len(data), names, counter
        self._fixed = (bytes(data[12:counter]), bytes(data[counter + 16:offset]))  # past the two stamps
        self._values, self._offset = (unpack if fits else None), offset
        return names, values, msg.sample_counter, msg.lost_frames

    def read(self, data):
        if len(data) != self._length or self._values is None or self._fixed != (
                data[12:self._counter], data[self._counter + 16:self._offset]):
            return self._learn(data)
        return (self._names, self._values.unpack_from(data, self._offset), _U64.unpack_from(data, self._counter)[0],
                _U64.unpack_from(data, len(data) - 8)[0])
