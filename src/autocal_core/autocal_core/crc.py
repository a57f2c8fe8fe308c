"""The frame checksum: CRC-16/CCITT-FALSE over a frame's covered bytes, written into and checked in its slot."""

import binascii
import struct

import numpy as np

# CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR;
# check value ("123456789") 0x29B1. binascii.crc_hqx is exactly this shift register, in C.
POLY = 0x1021
INIT = 0xFFFF
CHECK = 0x29B1
_F32 = struct.Struct("<f")


def crc16(data, crc=INIT):
    """CRC-16/CCITT-FALSE of bytes (any buffer); pass a previous result as crc to continue it."""
    return binascii.crc_hqx(data, crc)


def slot_bytes(crc):
    """The 4 bytes of the crc slot: the CRC as an exact integer-valued float32, little-endian."""
    return _F32.pack(float(crc))


def frame_crc(layout, frame):
    """The CRC a frame of the layout must carry (over layout.crc_span of its bytes)."""
    start, end = layout.crc_span
    return binascii.crc_hqx(memoryview(frame)[start:end], INIT)


def frame_crc_ok(layout, frame):
    """Whether a whole frame's crc slot holds the CRC of its covered bytes (bit-exact: -0.0 is not 0)."""
    start, end = layout.crc_span
    view = memoryview(frame)
    return view[end:end + 4] == _F32.pack(float(binascii.crc_hqx(view[start:end], INIT)))


def seal_rows(layout, rows):
    """Writes the CRC of each frame into its slot: rows is a (frames, frame_length) uint8 array, changed in place."""
    start, end = layout.crc_span
    crcs = [binascii.crc_hqx(row[start:end], INIT) for row in rows]
    rows[:, end:end + 4] = np.asarray(crcs, dtype="<f4").reshape(-1, 1).view(np.uint8)
