"""numba's njit with its on-disk cache where there is somewhere to write it.

numba caches compiled kernels beside the source (`__pycache__`) or, when that is read-only, in the user's
cache folder; with neither writable (a read-only install run by a user without a home, say) `cache=True`
refuses at decoration time ("no locator available"). `jit` then compiles the kernel without caching, so
the program runs, only paying the compile (some 15 s for all kernels) in every process.
"""

from __future__ import annotations

import hashlib
import os
import sys

import numba
import numpy as np

# The position arrays' dtypes the compiled kernels take (one specialisation each: the drift's float32 rows and
# float64 ones); any other goes the numpy way.
KERNEL_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def jit(depends: tuple[str, ...] = (), **options):
    """`numba.njit(cache=True, **options)`, or without the cache when no cache location is writable.

    depends: the modules (imported names) whose compiled functions or constants this kernel uses. numba keys
    its on-disk cache on the kernel's own source file only, so a change in one of them would leave the old
    machine code, with the old callee inlined, in the cache: the kernel's cache is flushed whenever their
    sources change (a digest of them is kept beside the cache)."""

    def decorate(func):
        try:
            kernel = numba.njit(cache=True, **options)(func)
        except RuntimeError as exc:
            if "cannot cache" not in str(exc):
                raise
            return numba.njit(cache=False, **options)(func)
        if depends:
            _flush_if_changed(kernel, func, depends)
        return kernel

    return decorate


def _flush_if_changed(kernel, func, depends: tuple[str, ...]) -> None:
    digest = hashlib.sha256()
    for name in depends:
        with open(sys.modules[name].__file__, "rb") as f:
            digest.update(f.read())
    stamp = os.path.join(kernel._cache.cache_path, f"{func.__module__}.{func.__qualname__}.depends")
    try:
        with open(stamp) as f:
            same = f.read() == digest.hexdigest()
    except OSError:
        same = False
    if not same:
        kernel._cache.flush()
        try:
            with open(stamp, "w") as f:
                f.write(digest.hexdigest())
        except OSError:
            pass  # an unwritable cache folder: numba then recompiles as it must


__all__ = ["KERNEL_DTYPES", "jit"]
