"""`.tlog` telemetry logs: every MAVLink frame both ways, each behind an 8-byte big-endian stamp.

Stamps are microseconds since the Unix epoch of a past date plus the simulated time (QGroundControl
byte-swaps stamps later than now, and simulated time, not wall time, is what a replay should show). The
low two bits carry the direction (0 received by the vehicle, 1 sent by it); stamps strictly increase, so
frames exchanged while simulated time stands still (a mission transfer) keep their order 4 us apart.
"""

from __future__ import annotations

import struct
import threading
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


class TlogRecorder:
    def __init__(self, epoch_s: float):
        self.epoch_us = int(round(epoch_s * 1e6))
        self.t_s = 0.0  # the simulated time now; the mission layer keeps it current
        self._last = 0
        self._records: list[bytes] = []
        self._lock = threading.Lock()

    def record(self, direction: int, frame: bytes) -> None:
        with self._lock:
            us = (self.epoch_us + int(self.t_s * 1e6)) & ~3
            us = max(us, (self._last & ~3) + 4) | (direction & 3)
            self._last = us
            self._records.append(struct.pack(">Q", us) + frame)

    def __len__(self) -> int:
        return len(self._records)

    def data(self) -> bytes:
        with self._lock:
            return b"".join(self._records)

    def write(self, path: Path) -> Path:
        Path(path).write_bytes(self.data())
        return Path(path)
