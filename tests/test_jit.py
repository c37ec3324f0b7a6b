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


def test_a_kernel_is_recompiled_when_a_module_it_depends_on_changes(tmp_path):
    """numba keys its cache on the kernel's own file: `depends` makes a change of a callee's module reach it
    (without it the second process below would print 11.0, the old constant inlined in the cached code)."""
    import os
    import subprocess
    import sys

    callee = "from cosim.jit import jit\nK = {}\n\n\n@jit()\ndef f():\n    return K\n"
    (tmp_path / "callee_mod.py").write_text(callee.format(1.0))
    (tmp_path / "caller_mod.py").write_text('import callee_mod\nfrom cosim.jit import jit\n\n\n'
                                            '@jit(depends=("callee_mod",))\ndef g():\n    return callee_mod.f() + 10.0\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")]))}
    run = [sys.executable, "-c", "import caller_mod; print(caller_mod.g())"]
    assert subprocess.run(run, env=env, capture_output=True, text=True, check=True).stdout.strip() == "11.0"
    (tmp_path / "callee_mod.py").write_text(callee.format(2.0))
    assert subprocess.run(run, env=env, capture_output=True, text=True, check=True).stdout.strip() == "12.0"
