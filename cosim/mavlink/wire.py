"""MAVLink 2 frames for the telemetry streams, packed straight from pymavlink's message definitions.

pymavlink packs a message by building a message object, a header object and a CRC object per frame (some
8 us a frame); the streams send thousands of frames per simulated hour, most of them only into the `.tlog`.
`StreamPacker.pack(cls, *args)` takes the arguments in the order of the message class's constructor
(`cls.fieldnames`, extension fields optional and zero when left out) and writes the same bytes as
`cls(*args).pack(mav)` from the class's own wire order, struct, CRC extra and message id: nothing about a
message is restated here. The frame counts in the link's sequence (`mav.seq`), which it advances, as
`MAVLink.send` does; `pack_as(seq, cls, *args)` packs with a sequence number taken earlier and leaves the
counter alone (the `.tlog`'s streams, packed when the recorder writes them out: `cosim.mavlink.tlog`).
"""

from __future__ import annotations

import hashlib
import operator
import struct

from pymavlink.dialects.v20 import common as M

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
STX_V2 = 0xFD


_MCRF4XX = M.mcrf4xx  # pymavlink's fastcrc binding, None when fastcrc is not installed


def _crc16(buf: bytes) -> int:
    """CRC-16/MCRF4XX of `buf`, as pymavlink computes it."""
    return _MCRF4XX(buf, 0xFFFF) if _MCRF4XX is not None else M.x25crc(buf).crc


class _Plan:
    """Where each wire-order value comes from in the constructor's arguments."""

    __slots__ = ("crc_extra", "getter", "msg_id", "n_args", "slots", "unpacker")

    def __init__(self, cls):
        index = {name: i for i, name in enumerate(cls.fieldnames)}
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # in wire order
        self.slots = tuple((index[name], lengths[name]) for name in cls.ordered_fieldnames)
        self.n_args = len(cls.fieldnames)
        # no arrays: all the arguments in wire order at C speed
        self.getter = None if any(cls.array_lengths) else operator.itemgetter(*(i for i, _ in self.slots))
        self.unpacker = cls.unpacker
        self.crc_extra = bytes([cls.crc_extra])
        self.msg_id = cls.id


class StreamPacker:
    """Packs frames of a pymavlink `MAVLink` object's system, component and sequence (unsigned)."""

    def __init__(self, mav: M.MAVLink):
        self.mav = mav
        self._plans: dict[type, _Plan] = {}

    def pack(self, cls, *args) -> bytes:
        mav = self.mav
        frame = self.pack_as(mav.seq, cls, *args)
        mav.seq = (mav.seq + 1) % 256
        return frame

    def pack_as(self, seq: int, cls, *args) -> bytes:
        plan = self._plans.get(cls)
        if plan is None:
            plan = self._plans[cls] = _Plan(cls)
        if len(args) > plan.n_args:
            raise TypeError(f"{cls.__name__} takes {plan.n_args} fields, got {len(args)}")
        n = len(args)
        if plan.getter is not None and n == plan.n_args:
            values = plan.getter(args)
        else:
            values = []
            for i, length in plan.slots:
                if length:
                    values.extend(args[i] if i < n else (0,) * length)
                else:
                    values.append(args[i] if i < n else 0)
        payload = plan.unpacker.pack(*values).rstrip(b"\x00") or b"\x00"  # MAVLink 2 trims trailing zeros
        mav = self.mav
        mid = plan.msg_id
        head = _HEADER.pack(STX_V2, len(payload), 0, 0, seq, mav.srcSystem, mav.srcComponent, mid & 0xFFFF,
                            mid >> 16)
        body = head[1:] + payload
        return head[:1] + body + _CRC.pack(_crc16(body + plan.crc_extra))


def max_frame_bytes(cls) -> int:
    """The longest unsigned frame of message class `cls`: header, the untrimmed payload, CRC."""
    return 12 + cls.unpacker.size


def with_seq(frame: bytes, seq: int, signing_key: bytes | None = None) -> bytes:
    """The MAVLink 2 `frame` renumbered to sequence `seq`: the seq byte, the CRC over it, and on a signed frame
    the signature (same link id and timestamp, re-signed with `signing_key`, as pymavlink signs). A link
    counts its own frames (ArduPilot counts per channel), so a ground station on one link computes its
    packet loss from that link's frames only. Frames that are not MAVLink 2, or already numbered `seq`, are
    returned as they are."""
    if len(frame) < 12 or frame[0] != STX_V2 or frame[4] == seq:
        return frame
    n = frame[1]
    end = 10 + n
    msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
    cls = M.mavlink_map.get(msg_id)
    if cls is None:
        return frame
    body = bytearray(frame[1:end])
    body[3] = seq
    out = bytearray(frame[:1]) + body + _CRC.pack(_crc16(bytes(body) + bytes([cls.crc_extra])))
    if frame[2] & M.MAVLINK_IFLAG_SIGNED:
        if signing_key is None or len(frame) < end + 2 + 13:
            return frame
        link_ts = frame[end + 2:end + 2 + 7]
        sig = hashlib.sha256(bytes(signing_key) + bytes(out) + link_ts).digest()[:6]
        out += link_ts + sig
    return bytes(out)


__all__ = ["StreamPacker", "max_frame_bytes", "with_seq"]
