"""
Little-endian CDR primitives: the encapsulation, a writer, readers of fixed parts.

The fast paths (the planner's serialized plans, the sensing readers) write
and read the CDR bytes of messages directly, as rmw_fastrtps puts them on
the wire; offsets are absolute in the data, the payload starting after the
4-byte encapsulation.
"""

import struct
from typing import Tuple

from zmp_lqr_ros.nodes.stamps_and_quaternions import NS_PER_S

ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR little endian, as rmw_fastrtps writes


class CdrWriter:
    """Minimal little-endian CDR writer for the non-repeated message parts."""

    def __init__(self):
        self.buf = bytearray()

    def align(self, n: int) -> None:
        pad = (-len(self.buf)) % n
        if pad:
            self.buf += b'\x00' * pad

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf += struct.pack('<I', v)

    def i32(self, v: int) -> None:
        self.align(4)
        self.buf += struct.pack('<i', v)

    def string(self, s: str) -> None:
        data = s.encode('utf-8') + b'\x00'
        self.u32(len(data))
        self.buf += data

    def header(self, stamp_ns: int, frame_id: str) -> None:
        sec, nsec = divmod(int(stamp_ns), NS_PER_S)
        self.i32(sec)
        self.u32(nsec)
        self.string(frame_id)


def cdr_string(data: bytes, pos: int) -> Tuple[str, int]:
    """Read a CDR string at absolute offset pos (4-aligned in the payload): (text, end)."""
    pos += (-(pos - 4)) % 4
    (length,) = struct.unpack_from('<I', data, pos)
    end = pos + 4 + length
    if length < 1 or end > len(data):
        raise ValueError('string of %d bytes at %d' % (length, pos))
    return data[pos + 4:end - 1].decode('utf-8'), end


def cdr_doubles(data: bytes, pos: int, count: int) -> Tuple[float, ...]:
    """Read count doubles from absolute offset pos, 8-aligned in the payload."""
    return struct.unpack_from('<%dd' % count, data, pos + (-(pos - 4)) % 8)


def cdr_header(data: bytes) -> Tuple[int, str, int]:
    """Return (stamp ns, frame_id, offset after it) of a message starting with a Header."""
    sec, nsec = struct.unpack_from('<iI', data, 4)
    frame_id, end = cdr_string(data, 12)
    return sec * NS_PER_S + nsec, frame_id, end
