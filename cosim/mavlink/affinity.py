"""One core for a lockstep transfer: the simulation thread and the mission layer's own threads.

In a lockstep upload the simulation thread sleeps in MAVSDK while MAVSDK's threads and the vehicle thread
pass the mission between them. Left to the scheduler, the simulation thread wakes on the other core (the one
it slept on is busy with the thread that wakes it): it changed core at 60-65 of the 65 transfers of
`benchmarks/bench_cosim.py`'s flight, and the frames after each ran slower in CPU time, not in waiting (the
first 1,230-1,360 us against 610 in the loop without MAVLink) on the 2-core development machine, a virtual
machine. Held on its core for the transfer, with the layer's threads on the same core, it stays there, and
the flight through MAVLink took 5.40-5.59 s (medians of 8 rounds) against 6.21-6.77 s without, faster in
every one of 16 interleaved pairs, the loop without MAVLink 4.23-4.36 s (2026-12-18, 15:04-15:10 UTC).

`SharedCore` does that and nothing more: it knows the threads the layer started (the process's new threads
while the layer was being built: MAVSDK's and the vehicle link's), and for the length of a transfer holds
them and the calling thread on the calling thread's current core. On leaving, each of them gets its own
affinity back, so nothing outside a transfer is restricted (with the layer's threads left on the
simulation thread's core between transfers, it changed core 11-25 times a flight instead of 0-5, and the
flight was no faster). Where the platform cannot do it (not Linux, a single allowed core) it does nothing.
A thread another part of the program starts while the layer is being built would be taken for the layer's:
its affinity too is set for each transfer and given back after. The layer's `close` releases the threads,
so an id the kernel hands out again is never pinned.
"""

from __future__ import annotations

import ctypes
import os
import threading
from contextlib import contextmanager

# On by default; `MavlinkMissionLayer(share_core=False)` or this constant turns it off (benchmarks compare).
SHARE_CORE = True

_TASKS = "/proc/self/task"


def _getcpu_fn():
    try:  # glibc and musl have it; macOS's C library does not, and Windows has no CDLL(None)
        fn = ctypes.CDLL(None).sched_getcpu
    except Exception:  # noqa: BLE001 - without it the layer simply does not share a core
        return None
    fn.restype = ctypes.c_int
    fn.argtypes = []
    return fn


_GETCPU = _getcpu_fn()


def current_cpu() -> int | None:
    """The core the calling thread is on now, or None where the C library cannot say."""
    if _GETCPU is None:
        return None
    cpu = _GETCPU()
    return cpu if cpu >= 0 else None


def supported() -> bool:
    return hasattr(os, "sched_setaffinity") and os.path.isdir(_TASKS) and _GETCPU is not None


def native_thread_ids() -> set[int]:
    """The kernel's ids of this process's threads (Linux)."""
    try:
        return {int(t) for t in os.listdir(_TASKS)}
    except OSError:
        return set()


class SharedCore:
    def __init__(self, enabled: bool | None = None):
        """Build it before the layer starts its threads, and call `adopt_new_threads` once they run."""
        self.enabled = (SHARE_CORE if enabled is None else enabled) and supported()
        self._before = native_thread_ids() if self.enabled else set()
        self.helpers: dict[int, set[int]] = {}  # the layer's threads, each with its own affinity

    def adopt_new_threads(self) -> None:
        """The threads that appeared since construction (MAVSDK's, the vehicle link's) are the layer's."""
        if not self.enabled:
            return
        for tid in native_thread_ids() - self._before - {threading.get_native_id()}:
            try:
                self.helpers[tid] = os.sched_getaffinity(tid)
            except OSError:  # it ended already
                pass

    def release(self) -> None:
        """The layer's threads are ending (its close): a thread id the kernel gives out again later, perhaps
        to another process, must never be pinned."""
        self.helpers.clear()

    @contextmanager
    def transfer(self):
        """Hold the calling (simulation) thread and the layer's threads on the calling thread's core for the
        block; on leaving it the calling thread gets its own affinity back, and each of the layer's threads its
        own."""
        if not self.enabled or not self.helpers:
            yield
            return
        mask = os.sched_getaffinity(0)
        cpu = current_cpu()
        if cpu is None or cpu not in mask or len(mask) < 2:
            yield
            return
        alive = native_thread_ids()
        for tid in [t for t in self.helpers if t not in alive]:
            del self.helpers[tid]  # ended: its id may come back as another thread's
        held = dict(self.helpers)
        try:  # everything that pins is inside: an interrupt between two calls still restores
            for tid in held:
                self._set(tid, {cpu})
            os.sched_setaffinity(0, {cpu})
            yield
        finally:
            try:
                os.sched_setaffinity(0, mask)
            finally:
                for tid, own in held.items():
                    self._set(tid, own)

    def _set(self, tid: int, cpus) -> None:
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError:  # the thread ended
            self.helpers.pop(tid, None)
