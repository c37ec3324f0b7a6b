"""Belief: the negative-information update and the eta-square."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cosim.belief import Belief, centroid, eta_square, mass_in_square, probability_grid


@given(st.integers(0, 2**32 - 1), st.floats(0.0, 1.0), st.integers(1, 6))
@settings(max_examples=80, deadline=None)
def test_weights_never_increase_on_a_miss(seed, pod, frames):
    rng = np.random.default_rng(seed)
    b = Belief([500])
    e, n = rng.normal(0, 300, 500), rng.normal(0, 300, 500)
    total = b.mass(0)
    for _ in range(frames):
        before = b.weights[0].copy()
        cx, cy = rng.uniform(-400, 400, 2)
        inside = (np.abs(e - cx) < 50) & (np.abs(n - cy) < 50)
        removed = b.observe(0, inside, pod)
        after = b.weights[0]
        assert np.all(after <= before + 1e-15)
        assert np.allclose(after[~inside], before[~inside])
        assert np.allclose(after[inside], before[inside] * (1 - pod))
        assert removed == pytest.approx(before[inside].sum() * pod)
        assert b.mass(0) == pytest.approx(total - removed)
        total = b.mass(0)


def test_pod_one_frame_empties_the_cell():
    rng = np.random.default_rng(1)
    e, n = rng.uniform(-150, 150, 2000), rng.uniform(-150, 150, 2000)
    b = Belief([2000])
    cell = (e >= 0) & (e < 100) & (n >= 0) & (n < 100)
    assert cell.sum() > 50
    b.observe(0, cell, 1.0)
    assert b.weights[0][cell].sum() == 0.0
    grid = probability_grid(e, n, b.weights[0], -200, -200, 100, 4, 4)
    assert grid[2, 2] == 0.0  # the searched cell
    assert grid[1, 1] > 0.0
    assert grid.sum() == pytest.approx(b.mass(0))


def test_retired_target_takes_no_update():
    b = Belief([10, 10])
    b.retire(1)
    assert b.active() == [0]
    assert b.observe(1, np.ones(10, bool), 1.0) == 0.0


@given(st.integers(0, 2**32 - 1), st.floats(0.05, 1.0), st.booleans())
@settings(max_examples=60, deadline=None)
def test_eta_square_holds_eta_and_is_smallest(seed, eta, weighted):
    rng = np.random.default_rng(seed)
    e = rng.normal(300, 500, 3000)
    n = rng.normal(-200, 250, 3000)
    w = rng.uniform(0, 1, 3000) if weighted else np.full(3000, 1 / 3000)
    ce, cn, h = eta_square(e, n, w, eta)
    assert (ce, cn) == pytest.approx(centroid(e, n, w))
    total = w.sum()
    assert mass_in_square(e, n, w, ce, cn, h) >= eta * total * (1 - 1e-9)
    # a square a hair smaller around the same centre holds less than eta
    assert mass_in_square(e, n, w, ce, cn, h * (1 - 1e-9) - 1e-9) < eta * total


def test_centroid_is_weighted():
    e = np.array([0.0, 10.0])
    n = np.array([0.0, 0.0])
    assert centroid(e, n, np.array([1.0, 3.0])) == (7.5, 0.0)


def _numpy_probability_grid(east_m, north_m, weights, e0_m, n0_m, cell_m, nx, ny):
    """The numpy formulation the compiled probability_grid replaced."""
    with np.errstate(invalid="ignore"):
        i = np.floor((east_m - e0_m) / cell_m).astype(np.int64)
        j = np.floor((north_m - n0_m) / cell_m).astype(np.int64)
    ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    grid = np.zeros(ny * nx)
    np.add.at(grid, j[ok] * nx + i[ok], weights[ok])
    return grid.reshape(ny, nx)


def test_probability_grid_is_the_numpy_sum_bit_for_bit():
    # random clouds, windows partly off the cloud, float32 and float64 positions, NaN and infinite strays
    from cosim.belief import probability_grid

    rng = np.random.default_rng(21)
    for trial in range(120):
        size = int(rng.integers(1, 20_000))
        e = rng.normal(rng.uniform(-3000, 3000), rng.uniform(1, 2000), size)
        n = rng.normal(0.0, rng.uniform(1, 2000), size)
        e[rng.integers(0, size, 2)] = np.nan
        n[rng.integers(0, size, 1)] = np.inf
        if trial % 2:
            e, n = e.astype(np.float32), n.astype(np.float32)
        w = rng.random(size) / size
        args = (float(rng.uniform(-4000, 0)), float(rng.uniform(-4000, 0)), float(rng.choice([25.0, 37.5, 100.0])),
                int(rng.integers(1, 120)), int(rng.integers(1, 120)))
        got = probability_grid(e, n, w, *args)
        assert got.shape == (args[4], args[3])
        assert np.array_equal(got, _numpy_probability_grid(e, n, w, *args))
    assert probability_grid(np.array([50.0]), np.array([150.0]), np.array([0.3]), 0.0, 0.0, 100.0, 2, 2)[1, 0] == 0.3
