"""`.tlog` telemetry logs: every MAVLink frame both ways, each behind an 8-byte big-endian stamp.

Stamps are microseconds since the Unix epoch of a past date plus the simulated time (QGroundControl
byte-swaps stamps later than now, and simulated time, not wall time, is what a replay should show). The
low two bits carry the direction (0 received by the vehicle, 1 sent by it); stamps strictly increase, so
frames exchanged while simulated time stands still (a mission transfer) keep their order 4 us apart.

The recorder streams: frames gather in a small memory buffer that goes to an unnamed temporary file when
full, so hours of telemetry (or a flood of frames from a stranger) never pile up in memory.

Frames that only the tlog takes (the vehicle's telemetry streams when no live link is connected) can be
recorded before they are packed (`record_later`): their stamps and sequence numbers are taken at once, their
bytes are made when the buffer goes to the file or is read, a few thousand in one go. The file is the same
byte for byte (below the cap: there, frames recorded for later count at their longest until packed, so a
few more are dropped); a flight no one writes a tlog for (a campaign's) packs them once per buffer, warm,
instead of one frame at a time between physics steps. Until packed, such a frame takes several times its
bytes of memory (about 7 x: the buffer of 256 kB holds up to some 1.8 MB).
"""

from __future__ import annotations

import struct
import tempfile
import threading
from collections.abc import Callable, Sequence
from datetime import datetime, timezone
from pathlib import Path

FALLBACK_EPOCH = datetime(2001, 1, 1, tzinfo=timezone.utc)
TO_VEHICLE, FROM_VEHICLE = 0, 1


def past_epoch_s(start_time: datetime | None) -> float:
    """The scenario's start if it lies in the past (and after 1990), else a fixed past date."""
    now = datetime.now(timezone.utc)
    if start_time is not None:
        st = start_time if start_time.tzinfo else start_time.replace(tzinfo=timezone.utc)
        if datetime(1990, 1, 1, tzinfo=timezone.utc) < st < now:
            return st.timestamp()
    return FALLBACK_EPOCH.timestamp()


# Frames are kept in memory only up to this many bytes, then appended to an unnamed temporary file (gone
# when the recorder is, even after a kill): a flood of frames costs disk, not memory.
BUFFER_BYTES = 256 * 1024
# And the file stops growing here (the count of frames left out is kept in `dropped`).
MAX_BYTES = 2 << 30
_STAMP = struct.Struct(">Q")


class _Later:
    """Frames stamped now, packed when the buffer goes out: `make()` returns them in order."""

    __slots__ = ("make", "reserved", "stamps")

    def __init__(self, stamps: list[int], make: Callable[[], list[bytes]], reserved: int):
        self.stamps, self.make, self.reserved = stamps, make, reserved


class TlogRecorder:
    """Records frames as a `.tlog` stream: a bounded memory buffer in front of a temporary file."""

    def __init__(self, epoch_s: float, buffer_bytes: int = BUFFER_BYTES, max_bytes: int = MAX_BYTES):
        self.epoch_us = int(round(epoch_s * 1e6))
        self.t_s = 0.0  # the simulated time now; the mission layer keeps it current
        self._last = 0
        self._buffer: list[bytes] = []
        self._buffered = 0
        self._file = None
        self._bytes = 0
        self._count = 0
        self.dropped = 0
        self.pack_error: str | None = None  # the last record_later whose frames could not be made
        self.buffer_bytes, self.max_bytes = buffer_bytes, max_bytes
        self._lock = threading.Lock()

    def record(self, direction: int, frame: bytes) -> None:
        with self._lock:
            rec_len = 8 + len(frame)
            if self._room(rec_len, 1):
                self._add(_STAMP.pack(self._stamp(direction)) + frame, rec_len, 1)

    def record_later(self, direction: int, max_frame_bytes: Sequence[int], make: Callable[[], list[bytes]]) -> None:
        """Record len(max_frame_bytes) frames stamped now (as `record` would stamp them one after the other)
        whose bytes `make()` returns when the buffer goes out, each at most its `max_frame_bytes` long. Until
        then they count at their longest against the buffer and the cap, so neither is ever exceeded."""
        with self._lock:
            n = len(max_frame_bytes)
            reserved = 8 * n + sum(max_frame_bytes)
            if self._room(reserved, n):
                self._add(_Later([self._stamp(direction) for _ in range(n)], make, reserved), reserved, n)

    def _room(self, nbytes: int, frames: int) -> bool:
        """Whether `nbytes` more fit under the cap; if not, the frames are counted as dropped."""
        if self._bytes + nbytes > self.max_bytes:
            self.dropped += frames
            return False
        return True

    def _stamp(self, direction: int) -> int:
        """The next frame's stamp: simulated time, strictly after the last stamp, the direction in bits 0-1."""
        us = (self.epoch_us + int(self.t_s * 1e6)) & ~3
        self._last = us = max(us, (self._last & ~3) + 4) | (direction & 3)
        return us

    def _add(self, entry, nbytes: int, frames: int) -> None:
        self._buffer.append(entry)
        self._buffered += nbytes
        self._bytes += nbytes
        self._count += frames
        if self._buffered >= self.buffer_bytes:
            self._flush()

    def _pack_later(self) -> None:
        """Make the bytes of the buffer's frames recorded for later, in place. A record whose frames cannot be
        made (or do not match what was reserved) is left out and counted in `dropped`, its error kept in
        `pack_error`: packing may happen on any thread that records, and must not stop it or the next ones."""
        for i, rec in enumerate(self._buffer):
            if isinstance(rec, _Later):
                try:
                    frames = rec.make()
                    if len(frames) != len(rec.stamps):
                        raise ValueError(f"{len(rec.stamps)} frames stamped, {len(frames)} made")
                    out = b"".join(_STAMP.pack(us) + frame for us, frame in zip(rec.stamps, frames))
                    if len(out) > rec.reserved:
                        raise ValueError(f"frames of {len(out)} bytes, at most {rec.reserved} reserved")
                except Exception as exc:  # noqa: BLE001 - see the docstring
                    self.pack_error = f"record_later: {exc!r}"
                    self.dropped += len(rec.stamps)
                    self._count -= len(rec.stamps)
                    out = b""
                self._buffered += len(out) - rec.reserved
                self._bytes += len(out) - rec.reserved
                self._buffer[i] = out

    def _flush(self) -> None:
        if not self._buffer:
            return
        self._pack_later()
        if self._file is None:
            self._file = tempfile.TemporaryFile(prefix="cosim-tlog-")
        self._file.seek(0, 2)
        self._file.write(b"".join(self._buffer))
        self._buffer.clear()
        self._buffered = 0

    @property
    def buffered_bytes(self) -> int:
        """The bytes the buffer holds now, frames recorded for later at their longest (at most `buffer_bytes`
        plus one record)."""
        return self._buffered

    def __len__(self) -> int:
        return self._count

    def _chunks(self):
        self._pack_later()
        if self._file is not None:
            self._file.flush()
            self._file.seek(0)
            while chunk := self._file.read(1 << 20):
                yield chunk
        yield b"".join(self._buffer)

    def data(self) -> bytes:
        with self._lock:
            return b"".join(self._chunks())

    def write(self, path: Path) -> Path:
        with self._lock, open(path, "wb") as out:
            for chunk in self._chunks():
                out.write(chunk)
        return Path(path)

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None
            self._buffer.clear()
