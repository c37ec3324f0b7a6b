"""cosim.jit: kernels compile with or without a writable numba cache."""

from __future__ import annotations

import numba
import pytest

from cosim.jit import jit


def _no_source_file():
    # a function from exec has no file, so numba finds no cache location for it: what a read-only
    # install run by a user without a writable home looks like to numba
    ns: dict = {}
    exec("def f(x):\n    return 2.0 * x + 1.0\n", ns)
    return ns["f"]


def test_without_a_cache_location_the_kernel_still_compiles_and_runs():
    with pytest.raises(RuntimeError, match="cannot cache"):
        numba.njit(cache=True)(_no_source_file())
    f = jit()(_no_source_file())
    assert f(2.0) == 5.0 and isinstance(f, numba.core.registry.CPUDispatcher)


def test_with_a_cache_location_the_kernel_is_cached():
    def g(x):
        return x * x

    k = jit()(g)
    assert k(3.0) == 9.0 and k._cache.__class__.__name__ == "FunctionCache"
