"""Metrics and the search-theory bound."""

import collections
import math

import pytest

from cosim.metrics import RunMetrics, gaussian_seed_bound, paper_table


def test_bound_closed_form():
    # reference-search.md: W = 100 m, V = 18 m/s -> Z = 6.48 km^2 per hour; sigma 2 km -> 0.23, 600 m -> 0.94
    assert gaussian_seed_bound(100, 18, 3600, 2000) == pytest.approx(1 - math.exp(-6.48e6 / (2 * math.pi * 4e6)))
    assert gaussian_seed_bound(100, 18, 3600, 2000) == pytest.approx(0.227, abs=0.002)
    assert gaussian_seed_bound(100, 18, 3600, 600) == pytest.approx(0.943, abs=0.002)
    assert gaussian_seed_bound(100, 18, 0, 600) == 0.0


def test_run_metrics():
    m = RunMetrics(2, [False, True], [None, 600.0], [100.0, 200.0], [0.2, 0.4])
    assert m.success_rate == 0.5
    assert m.time_to_first_find_s == 600.0
    assert m.first_target_found is False
    assert m.search_bound == pytest.approx(0.3)


def test_paper_table():
    rows = [
        {"planner": "a", "status": "ok", "targets": 2, "found": 1, "time_to_first_find_s": 600.0,
         "first_target_found": True, "search_bound": 0.5},
        {"planner": "a", "status": "ok", "targets": 1, "found": 0, "time_to_first_find_s": None,
         "first_target_found": False, "search_bound": 0.7},
        {"planner": "a", "status": "failed"},
    ]
    (r,) = paper_table(rows)
    assert r.runs == 2
    assert r.success_rate == pytest.approx(1 / 3)
    assert r.mean_time_to_first_find_min == pytest.approx(10.0)
    assert r.first_target_success_rate == 0.5
    assert r.mean_bound == pytest.approx(0.6)


# --- The cloud bound ----------------------------------------------------------------------------------

import numpy as np  # noqa: E402

from cosim.metrics import EffortLedger, area_shares, cloud_bound  # noqa: E402


def test_area_shares_are_cell_area_over_cell_count():
    e = np.array([1.0, 2.0, 3.0, 150.0, -20.0, np.nan])
    n = np.array([1.0, 5.0, 99.0, 10.0, 10.0, 0.0])
    np.testing.assert_allclose(area_shares(e, n, 100.0), [1e4 / 3, 1e4 / 3, 1e4 / 3, 1e4, 1e4, 1e4])


def test_area_shares_count_cells_alike_near_and_beyond_the_packed_key_range():
    # neighbouring cells that a wrong packing of (i, j) into one integer would merge or split: the same
    # column (i) with north indices -1 / 0, the same row across i -1 / 0, and cells at +-(2^30 - 1); then
    # the same pattern 2 x 10^11 m out, past the packed key, where the column pairs are counted instead
    rng = np.random.default_rng(5)
    e = np.r_[rng.normal(0.0, 150.0, 4000), -50.0, 50.0, 99.9, -1.0]
    n = np.r_[rng.normal(0.0, 150.0, 4000), -1.0, 1.0, -0.5, 0.5]
    # pairs of cells (2k, 2^29) and (2k + 1, 2^29 - m): one key for both if (i, j) were packed as i * m + j, for
    # every power of two and of ten m up to 2^30
    for k, m in enumerate(sorted({2 ** p for p in range(31)} | {10 ** p for p in range(10)})):
        e = np.r_[e, 2 * k * 100.0 + 50.0, (2 * k + 1) * 100.0 + 50.0]
        n = np.r_[n, 2.0 ** 29 * 100.0 + 50.0, (2.0 ** 29 - m) * 100.0 + 50.0]
    lim = 2.0 ** 30 - 1
    for off_e, off_n in ((0.0, 0.0), (lim * 100.0, -lim * 100.0), (2e11, -2e11)):
        ee, nn = e + off_e, n + off_n
        i, j = np.floor(ee / 100.0), np.floor(nn / 100.0)
        cells = list(zip(i.tolist(), j.tolist()))
        count = collections.Counter(cells)
        expected = [1e4 / count[c] for c in cells]
        np.testing.assert_allclose(area_shares(ee, nn, 100.0), expected)


def test_cloud_bound_is_the_optimum_of_its_linear_program():
    # max sum w x, sum a x <= Z, 0 <= x <= 1: the greedy is scipy's LP optimum on random instances
    from scipy.optimize import linprog

    rng = np.random.default_rng(3)
    for _ in range(30):
        m = int(rng.integers(1, 40))
        w = rng.dirichlet(np.ones(m))
        a = rng.uniform(1.0, 100.0, m)
        z = float(rng.uniform(0.0, 1.2 * a.sum()))
        lp = linprog(-w, A_ub=a[None, :], b_ub=[z], bounds=[(0.0, 1.0)] * m, method="highs")
        assert cloud_bound(w, a, z) == pytest.approx(min(1.0, -lp.fun), abs=1e-9)


def test_cloud_bound_closed_forms():
    # a uniform cloud of area A: effort Z covers Z / A of it; a cloud half in a tenth of the area: the
    # dense half costs A / 20
    e, n = np.meshgrid(np.arange(50) * 20.0 + 10.0, np.arange(50) * 20.0 + 10.0)  # 4 per 100 m cell, 1 km^2
    w = np.full(e.size, 1.0 / e.size)
    shares = area_shares(e.ravel(), n.ravel(), 100.0)
    assert cloud_bound(w, shares, 0.25e6) == pytest.approx(0.25)
    assert cloud_bound(w, shares, 2e6) == 1.0 and cloud_bound(w, shares, 0.0) == 0.0
    # one particle per 100 m cell over 1 km^2, and nine more in each cell of a 100 m x 1 km strip
    ce, cn = (a.ravel() for a in np.meshgrid(np.arange(10) * 100.0 + 50.0, np.arange(10) * 100.0 + 50.0))
    strip_e = np.repeat(np.full(10, 50.0), 9) + np.tile(np.arange(9) - 4.0, 10)
    strip_n = np.repeat(np.arange(10) * 100.0 + 50.0, 9)
    e, n = np.concatenate([ce, strip_e]), np.concatenate([cn, strip_n])
    w = np.full(e.size, 1.0 / e.size)
    shares = area_shares(e, n, 100.0)
    assert cloud_bound(w, shares, 1e5) == pytest.approx(100 / 190)  # the strip: 100 of 190 in 0.1 km^2
    assert cloud_bound(w, shares, 5e4) == pytest.approx(50 / 190)
    assert cloud_bound(w, shares, 1e5 + 45e4) == pytest.approx(145 / 190)


def test_the_ledger_charges_credits_at_the_densest_moment():
    # two outputs: spread (share 1e4 each) then all in one cell (share 1e4 / 4); effort 5e3 m^2 buys half
    spread = (np.array([50.0, 150.0, 250.0, 350.0]), np.zeros(4) + 50.0)
    piled = (np.array([10.0, 20.0, 30.0, 40.0]), np.zeros(4) + 50.0)
    led = EffortLedger(np.full(4, 0.25), lambda o: (spread, piled)[o], 100.0)
    led.add(0, np.array([0]), 0.5)  # half a detection of a particle whose share is 1e4: 5e3 m^2
    assert led.effort_m2 == pytest.approx(5e3)
    led.add(1, np.array([True, False, False, False]), 0.0)
    assert led.bound() == pytest.approx(0.5)  # in the piled moment 5e3 m^2 covers two of the four
    assert led.bound(floor_m2=1e4) == 1.0
