"""numba's njit with its on-disk cache where there is somewhere to write it.

numba caches compiled kernels beside the source (`__pycache__`) or, when that is read-only, in the user's
cache folder; with neither writable (a read-only install run by a user without a home, say) `cache=True`
refuses at decoration time ("no locator available"). `jit` then compiles the kernel without caching, so
the program runs, only paying the compile (some 15 s for all kernels) in every process.
"""

from __future__ import annotations

import numba


def jit(**options):
    """`numba.njit(cache=True, **options)`, or without the cache when no cache location is writable."""

    def decorate(func):
        try:
            return numba.njit(cache=True, **options)(func)
        except RuntimeError as exc:
            if "cannot cache" not in str(exc):
                raise
            return numba.njit(cache=False, **options)(func)

    return decorate


__all__ = ["jit"]
