"""Search planners: geometry of the patterns, optimality of the branch and bound, target order, options.

Views are built by hand around synthetic particle clouds (seeded numpy Generators); a cloud may drift at a
constant velocity so the forecasts (positions at a later time) differ from the present.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import planners
from cosim import belief
from cosim.geo import CellGrid
from planners import PlannerOptionError
from planners.base import Limits, TargetView, VehicleState, View
from planners.bnb import local_path, path_score
from planners.common import intercept, resume_index, target_order

CELL_M = 100.0
GRID = CellGrid(CELL_M, 125_000.0)


def limits(connectivity: int = 8, pod: float = 1.0, footprint_m: float = CELL_M) -> Limits:
    return Limits(airspeed_mps=18.0, altitude_m=100.0, footprint_m=footprint_m, turn_radius_m=0.0,
                  grid=GRID, connectivity=connectivity, pod=pod)


def cloud(target_id: int, centre_m, sigma_m: float, seed: int, n: int = 10_000,
          drift_mps=(0.0, 0.0)) -> TargetView:
    rng = np.random.default_rng(seed)
    e0 = centre_m[0] + rng.normal(0.0, sigma_m, n)
    n0 = centre_m[1] + rng.normal(0.0, sigma_m, n)
    ve, vn = drift_mps
    return TargetView(target_id, np.full(n, 1.0 / n), lambda t: (e0 + ve * t, n0 + vn * t))


def view(targets, uav_m=(0.0, 0.0), t_s: float = 0.0, lim: Limits | None = None,
         time_left_s: float = 7200.0) -> View:
    lim = lim or limits()
    vehicle = VehicleState(uav_m[0], uav_m[1], 100.0, 0.0, lim.airspeed_mps, lim.airspeed_mps, time_left_s)
    return View(t_s, vehicle, (0.0, 0.0), lim, tuple(targets))


def cells(plan) -> list[tuple[int, int]]:
    return [tuple(int(x) for x in GRID.index(w.east_m, w.north_m)) for w in plan.waypoints]


def is_centre(wp) -> bool:
    return GRID.snap(wp.east_m, wp.north_m) == (wp.east_m, wp.north_m)


# --- spiral ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("first_leg, turn", [("north", "right"), ("east", "left"), ("south", "right")])
def test_spiral_legs_grow_1_1_2_2_with_90_degree_turns_from_the_centroid_cell(first_leg, turn):
    target = cloud(0, (1234.0, 5678.0), 300.0, seed=1)
    ce, cn = target.centroid(0.0)
    planner = planners.make("spiral", {"first_leg": first_leg, "turn": turn})
    plan = planner.plan(view([target], uav_m=(ce + 800.0, cn - 300.0)))  # under a minute away
    assert plan.replan_after_s is None  # laid: fixed in the ground frame
    assert all(is_centre(w) for w in plan.waypoints)
    corners = cells(plan)
    assert corners[0] == tuple(int(x) for x in GRID.index(ce, cn))
    steps = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(corners[:-1], corners[1:])]
    assert len(steps) >= 20
    unit = {"north": (0, 1), "east": (1, 0), "south": (0, -1), "west": (-1, 0)}
    for k, (di, dj) in enumerate(steps):
        assert di == 0 or dj == 0, "legs are axis-aligned"
        assert abs(di) + abs(dj) == k // 2 + 1, f"leg {k} is {abs(di) + abs(dj)} cells"
    d = [(int(np.sign(di)), int(np.sign(dj))) for di, dj in steps]
    assert d[0] == unit[first_leg]
    for a, b in zip(d[:-1], d[1:]):
        cross = a[0] * b[1] - a[1] * b[0]  # +1: a left (counter-clockwise) turn of 90 degrees
        assert a[0] * b[0] + a[1] * b[1] == 0
        assert cross == (1 if turn == "left" else -1)


def test_spiral_transit_aims_at_the_forecast_centroid_and_replans():
    target = cloud(0, (0.0, 10_000.0), 600.0, seed=2, drift_mps=(1.0, 0.0))
    planner = planners.make("spiral", {"transit_replan_s": 60.0})
    plan = planner.plan(view([target]))
    assert len(plan.waypoints) == 1 and plan.replan_after_s == 60.0
    wp = plan.waypoints[0]
    t_arrive = math.hypot(wp.east_m, wp.north_m) / 18.0
    ce, cn = target.centroid(t_arrive)
    assert abs(wp.east_m - ce) <= CELL_M and abs(wp.north_m - cn) <= CELL_M
    assert wp.east_m - target.centroid(0.0)[0] > 4 * CELL_M  # led the drift by ~9 minutes at 1 m/s


def test_spiral_resumes_mid_pattern_and_moves_on_after_a_find():
    a = cloud(0, (2000.0, 3000.0), 300.0, seed=3)
    b = cloud(1, (-9000.0, 3000.0), 300.0, seed=4)
    planner = planners.make("spiral")
    ce, cn = a.centroid(0.0)
    first = planner.plan(view([a, b], uav_m=(ce, cn)))
    corners = cells(first)
    # The UAV is halfway along the 6th leg when another target is found: the spiral carries on.
    (i0, j0), (i1, j1) = corners[5], corners[6]
    mid = GRID.centre((i0 + i1) // 2, (j0 + j1) // 2)
    again = planner.plan(view([a], uav_m=(float(mid[0]), float(mid[1])), t_s=300.0))
    assert cells(again)[0] == corners[6] and cells(again) == corners[6:]
    # Target 0 found: the next plan goes for target 1.
    nxt = planner.plan(view([b], uav_m=(float(mid[0]), float(mid[1])), t_s=310.0))
    assert "target 1" in nxt.label
    assert math.dist((nxt.waypoints[0].east_m, nxt.waypoints[0].north_m), b.centroid(310.0)) < 3 * CELL_M


# --- boustrophedon -----------------------------------------------------------------------------------

@pytest.mark.parametrize("lines", ["east-west", "north-south"])
def test_boustrophedon_lines_one_footprint_apart_cover_an_eta_square(lines):
    target = cloud(0, (-4321.0, 2345.0), 500.0, seed=5)
    eta = 0.75
    ce, cn, half_m = target.eta_square(0.0, eta)
    planner = planners.make("boustrophedon", {"eta": eta, "lines": lines})
    plan = planner.plan(view([target], uav_m=(ce - half_m - 300.0, cn - half_m - 300.0)))
    assert plan.replan_after_s is None and "sweep" in plan.label
    assert all(is_centre(w) for w in plan.waypoints)
    wps = [(w.east_m, w.north_m) for w in plan.waypoints]
    assert len(wps) % 2 == 0
    along, across = (0, 1) if lines == "east-west" else (1, 0)
    legs = [(wps[k], wps[k + 1]) for k in range(0, len(wps), 2)]
    for p, q in legs:
        assert p[across] == q[across], "a line is a straight leg"
    offsets = [p[across] for p, _ in legs]
    assert np.allclose(np.abs(np.diff(offsets)), CELL_M), "lines one footprint apart"
    assert len(set(np.sign(np.diff(offsets)))) == 1
    for (p, q), (r, s) in zip(legs[:-1], legs[1:]):
        assert np.sign(q[along] - p[along]) == -np.sign(s[along] - r[along]), "alternating direction"
    lo_along = min(min(p[along], q[along]) for p, q in legs) - CELL_M / 2
    hi_along = max(max(p[along], q[along]) for p, q in legs) + CELL_M / 2
    lo_across, hi_across = min(offsets) - CELL_M / 2, max(offsets) + CELL_M / 2
    centre = (ce, cn)
    # The swept cells cover the square ...
    assert lo_along <= centre[along] - half_m and hi_along >= centre[along] + half_m
    assert lo_across <= centre[across] - half_m and hi_across >= centre[across] + half_m
    # ... by at most a cell each side, and the square really holds eta of the weight.
    assert (hi_along - lo_along) <= 2 * half_m + 2 * CELL_M
    e, n = target.positions(0.0)
    w = target.weights
    assert belief.mass_in_square(e, n, w, ce, cn, half_m) >= eta * w.sum() - 1e-12
    assert belief.mass_in_square(e, n, w, ce, cn, 0.9 * half_m) < eta * w.sum()


def test_boustrophedon_starts_at_the_nearest_corner_and_sweeps_again_when_complete():
    target = cloud(0, (3000.0, -2000.0), 300.0, seed=6)
    ce, cn, half_m = target.eta_square(0.0, 0.75)
    planner = planners.make("boustrophedon")
    uav = (ce + half_m + 200.0, cn + half_m + 200.0)  # north-east of the square
    plan = planner.plan(view([target], uav_m=uav))
    first = plan.waypoints[0]
    assert first.east_m > ce and first.north_m > cn
    last = plan.waypoints[-1]
    again = planner.plan(view([target], uav_m=(last.east_m, last.north_m), t_s=900.0))
    assert planner.sweeps_laid == 2 and "sweep" in again.label


def test_boustrophedon_transit_forecasts_the_square_at_arrival():
    target = cloud(0, (0.0, 15_000.0), 600.0, seed=7, drift_mps=(0.0, -1.0))
    plan = planners.make("boustrophedon").plan(view([target]))
    assert len(plan.waypoints) == 1 and plan.replan_after_s == 90.0
    wp = plan.waypoints[0]
    ce, cn, half_m = target.eta_square(math.hypot(wp.east_m, wp.north_m) / 18.0, 0.75)
    assert abs(wp.north_m - (cn - half_m)) <= CELL_M  # the south edge where it will be, not where it is
    assert abs(abs(wp.east_m - ce) - half_m) <= CELL_M


# --- branch and bound --------------------------------------------------------------------------------

@pytest.mark.parametrize("connectivity", [4, 8])
def test_bnb_path_moves_to_neighbours_and_stays_in_the_window(connectivity):
    target = cloud(0, (5000.0, 7000.0), 600.0, seed=8, drift_mps=(0.3, -0.2))
    planner = planners.make("bnb15")
    ce, cn = target.centroid(0.0)
    plan = planner.plan(view([target], uav_m=(ce + 250.0, cn - 150.0), lim=limits(connectivity)))
    assert plan.label.startswith("local")
    path = [tuple(int(x) for x in GRID.index(ce + 250.0, cn - 150.0))] + cells(plan)
    assert len(path) == planner.options.horizon_cells + 1
    for (i0, j0), (i1, j1) in zip(path[:-1], path[1:]):
        di, dj = abs(i1 - i0), abs(j1 - j0)
        assert (di + dj == 1) if connectivity == 4 else (max(di, dj) == 1)
    wi0, wj0, wi1, wj1 = planner.last_window
    assert all(wi0 <= i <= wi1 and wj0 <= j <= wj1 for i, j in path)
    # The window holds the eta-square (with its margin) at the forecast time it was planned for.
    t_rep = 0.5 * planner.options.horizon_cells * CELL_M / 18.0
    sq_e, sq_n, half_m = target.eta_square(t_rep, 0.75)
    lo = GRID.index(sq_e - half_m, sq_n - half_m)
    hi = GRID.index(sq_e + half_m, sq_n + half_m)
    assert wi0 <= lo[0] and wj0 <= lo[1] and wi1 >= hi[0] and wj1 >= hi[1]
    # Receding horizon: the whole path is flown, the planner asks again after execute_cells moves.
    assert 5.0 * planner.options.execute_cells <= plan.replan_after_s <= 5.6 * 1.5 * planner.options.execute_cells


def _exhaustive_best(mass, start, horizon, connectivity):
    """The oracle: best J over every path of `horizon` moves, by plain recursion."""
    ny, nx = mass.shape
    moves = [(1, 0), (-1, 0), (0, 1), (0, -1)] + ([(1, 1), (1, -1), (-1, 1), (-1, -1)] if connectivity == 8 else [])
    best = -1.0

    def walk(i, j, left, seen, collected):
        nonlocal best
        if left == 0:
            best = max(best, collected)
            return
        for di, dj in moves:
            i2, j2 = i + di, j + dj
            if 0 <= i2 < nx and 0 <= j2 < ny:
                new = (i2, j2) not in seen
                walk(i2, j2, left - 1, seen | {(i2, j2)} if new else seen,
                     collected + (mass[j2, i2] if new else 0.0))

    walk(*start, horizon, {start}, 0.0)
    return best


@pytest.mark.parametrize("connectivity, max_horizon", [(4, 7), (8, 5)])
def test_bnb_equals_exhaustive_search_when_the_cap_is_not_hit(connectivity, max_horizon):
    rng = np.random.default_rng(10 + connectivity)
    for trial in range(40):
        # Thin grids too: corridors are where a careless bound fails (the best path doubles back).
        nx = int(rng.integers(1, 6))
        ny = int(rng.integers(1, 4)) if trial % 2 else int(rng.integers(2, 6))
        if nx * ny < 2:
            nx = 2
        mass = np.round(9.0 * rng.random((ny, nx)) ** 2 * (rng.random((ny, nx)) < 0.7))
        if trial % 3 == 0:
            mass = rng.random((ny, nx)) ** 3  # real-valued, no ties
        horizon = int(rng.integers(2, max_horizon + 1))
        start = (int(rng.integers(nx)), int(rng.integers(ny)))
        lp = local_path(mass, start, horizon, connectivity, node_cap=10**7)
        assert not lp.capped
        assert lp.cells[0] == start and len(lp.cells) == horizon + 1
        assert lp.score == pytest.approx(path_score(mass, lp.cells), abs=1e-12)
        assert lp.score == pytest.approx(_exhaustive_best(mass, start, horizon, connectivity), abs=1e-12), \
            f"trial {trial}: {mass.tolist()} from {start}, {horizon} moves"


def _exhaustive_best_rate(mass, start, horizon):
    """The oracle of the time-true score: best J / T over every 8-connected path, T in straight moves."""
    ny, nx = mass.shape
    moves = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
    best = -1.0

    def walk(i, j, left, seen, collected, t):
        nonlocal best
        if left == 0:
            best = max(best, collected / t)
            return
        for di, dj in moves:
            i2, j2 = i + di, j + dj
            if 0 <= i2 < nx and 0 <= j2 < ny:
                new = (i2, j2) not in seen
                walk(i2, j2, left - 1, seen | {(i2, j2)} if new else seen,
                     collected + (mass[j2, i2] if new else 0.0), t + (math.sqrt(2.0) if di and dj else 1.0))

    walk(*start, horizon, {start}, 0.0, 0.0)
    return best


def test_time_true_bnb_maximises_mass_per_second_exactly():
    rng = np.random.default_rng(21)
    differs = 0
    for trial in range(40):
        nx, ny = int(rng.integers(2, 6)), int(rng.integers(1, 5))
        mass = rng.random((ny, nx)) ** 3 if trial % 2 else np.round(9.0 * rng.random((ny, nx)) ** 2)
        horizon = int(rng.integers(2, 6))
        start = (int(rng.integers(nx)), int(rng.integers(ny)))
        lp = local_path(mass, start, horizon, 8, node_cap=10**7, time_true=True)
        assert not lp.capped and len(lp.cells) == horizon + 1
        best = _exhaustive_best_rate(mass, start, horizon)
        assert lp.rate == pytest.approx(best, abs=1e-12), f"trial {trial}: {mass.tolist()} from {start}"
        per_move = local_path(mass, start, horizon, 8, node_cap=10**7)
        assert per_move.score >= lp.score - 1e-12  # the paper's score maximises J, not J / T
        differs += per_move.rate < lp.rate - 1e-9
    assert differs >= 3  # the two scores really pick different paths


def test_time_true_prefers_two_straight_cells_to_two_heavier_diagonals():
    # From the centre: two diagonals north-east observe 1.3 + 1.3 in 2 sqrt(2) move times, two straight
    # moves west 1 + 1 in 2. Per move the diagonals win (2.6 > 2); per second the straight line does
    # (1.0 > 0.92).
    mass = np.zeros((5, 5))
    mass[3, 3] = mass[4, 4] = 1.3
    mass[2, 1] = mass[2, 0] = 1.0
    start = (2, 2)
    per_move = local_path(mass, start, 2, 8)
    per_second = local_path(mass, start, 2, 8, time_true=True)
    assert per_move.cells == ((2, 2), (3, 3), (4, 4)) and per_move.score == pytest.approx(2.6)
    assert per_second.cells == ((2, 2), (1, 2), (0, 2)) and per_second.rate == pytest.approx(1.0)
    assert per_move.rate == pytest.approx(2.6 / (2 * math.sqrt(2.0)))


@pytest.mark.parametrize("mass, start, horizon, connectivity, best", [
    ([[6.0, 0.0, 1.0, 2.0]], (2, 0), 4, 4, 8.0),  # east for the 2, then back west past the start for the 6
    ([[7.0, 0.0, 6.0], [0.0, 1.0, 0.0], [0.0, 9.0, 0.0]], (1, 0), 3, 4, 13.0),
    ([[5.0, 5.0, 0.0, 3.0]], (1, 0), 5, 8, 8.0),
])
def test_bnb_bound_stays_admissible_when_the_best_path_doubles_back(mass, start, horizon, connectivity, best):
    # A bound that ignored stepping straight back would cut these optimal paths (found by mutation testing).
    mass = np.array(mass)
    assert _exhaustive_best(mass, start, horizon, connectivity) == best
    assert local_path(mass, start, horizon, connectivity).score == pytest.approx(best)


@pytest.mark.parametrize("node_cap", [0, 1, 50])
def test_bnb_with_a_tiny_node_cap_still_returns_a_valid_path(node_cap):
    rng = np.random.default_rng(11)
    mass = rng.random((20, 20))
    lp = local_path(mass, (10, 10), 12, 8, node_cap=node_cap)
    assert lp.capped and lp.expansions <= node_cap
    assert len(lp.cells) == 13 and lp.cells[0] == (10, 10)
    for (i0, j0), (i1, j1) in zip(lp.cells[:-1], lp.cells[1:]):
        assert max(abs(i1 - i0), abs(j1 - j0)) == 1 and 0 <= i1 < 20 and 0 <= j1 < 20
    assert lp.score == pytest.approx(path_score(mass, lp.cells))
    assert lp.score > 0.0
    full = local_path(mass, (10, 10), 12, 8)
    assert full.score >= lp.score


def test_bnb_moves_on_after_its_search_time_and_cycles():
    a = cloud(0, (3000.0, 4000.0), 400.0, seed=12)
    b = cloud(1, (-6000.0, 4000.0), 400.0, seed=13)
    planner = planners.make("bnb", {"search_time_s": 600.0})
    ca = a.centroid(0.0)
    assert planner.plan(view([a, b], uav_m=ca, t_s=0.0)).label.startswith("local target 0")
    assert planner.plan(view([a, b], uav_m=ca, t_s=599.0)).label.startswith("local target 0")
    assert planner.plan(view([a, b], uav_m=ca, t_s=601.0)).label == "transit to target 1"
    cb = b.centroid(0.0)
    assert planner.plan(view([a, b], uav_m=cb, t_s=900.0)).label.startswith("local target 1")
    # After the last target a new cycle starts, ordered from where the UAV is: target 1 again (no transit),
    # then target 0.
    assert planner.plan(view([a, b], uav_m=cb, t_s=1501.0)).label.startswith("local target 1")
    assert planner.plan(view([a, b], uav_m=cb, t_s=2102.0)).label == "transit to target 0"


def test_bnb_recycle_alternate_starts_the_next_cycle_elsewhere():
    a = cloud(0, (3000.0, 4000.0), 400.0, seed=12)
    b = cloud(1, (-6000.0, 4000.0), 400.0, seed=13)
    planner = planners.make("bnb", {"search_time_s": 600.0, "recycle": "alternate"})
    ca, cb = a.centroid(0.0), b.centroid(0.0)
    assert planner.plan(view([a, b], uav_m=ca, t_s=0.0)).label.startswith("local target 0")
    assert planner.plan(view([a, b], uav_m=ca, t_s=601.0)).label == "transit to target 1"
    assert planner.plan(view([a, b], uav_m=cb, t_s=900.0)).label.startswith("local target 1")
    # The new cycle's nearest target is 1, where the UAV is; alternate goes back to 0 instead.
    assert planner.plan(view([a, b], uav_m=cb, t_s=1501.0)).label == "transit to target 0"
    # With one target left there is nothing to alternate with.
    only = planners.make("bnb", {"search_time_s": 600.0, "recycle": "alternate"})
    assert only.plan(view([a], uav_m=ca, t_s=0.0)).label.startswith("local target 0")
    assert only.plan(view([a], uav_m=ca, t_s=601.0)).label.startswith("local target 0")


def test_bnb_is_deterministic_and_repositions_when_searched_out():
    target = cloud(0, (0.0, 5000.0), 600.0, seed=14)
    ce, cn = target.centroid(0.0)
    p1 = planners.make("bnb").plan(view([target], uav_m=(ce, cn)))
    p2 = planners.make("bnb").plan(view([target], uav_m=(ce, cn)))
    assert p1 == p2
    # Nothing left within a horizon of the UAV: it repositions inside the window instead of wandering.
    e, n = target.positions(0.0)
    w = target.weights.copy()
    w[np.maximum(np.abs(e - ce), np.abs(n - cn)) < 1500.0] = 0.0
    emptied = TargetView(0, w, target.positions_at)
    planner = planners.make("bnb")
    plan = planner.plan(view([emptied], uav_m=(ce, cn)))
    assert plan.label.startswith("reposition") and len(plan.waypoints) == 1
    wp = plan.waypoints[0]
    assert math.dist((wp.east_m, wp.north_m), (ce, cn)) > 1400.0


# --- shared: order, intercept, resume, registry ------------------------------------------------------

def test_target_order_picks_the_shorter_permutation():
    points = [(-3000.0, -8000.0), (3000.0, 9000.0), (-6000.0, 3000.0)]
    targets = [cloud(k, p, 50.0, seed=20 + k, n=500) for k, p in enumerate(points)]

    def length(order):
        route = [(0.0, 0.0)] + [points[k] for k in order]
        return sum(math.dist(p, q) for p, q in zip(route[:-1], route[1:]))

    best = min(itertools.permutations(range(3)), key=length)
    assert list(best) == [0, 2, 1]
    assert length((2, 1, 0)) > length(best) + 4000.0  # nearest-first would be far longer
    assert target_order(view(targets)) == [0, 2, 1]
    # Two targets: the nearer one first, whatever the ids.
    two = [cloud(0, (9000.0, 0.0), 50.0, seed=30, n=500), cloud(1, (0.0, 3000.0), 50.0, seed=31, n=500)]
    assert target_order(view(two)) == [1, 0]


def test_target_order_greedy_beyond_six_targets_keeps_every_target_once():
    targets = [cloud(k, (1000.0 * k, 500.0 * (k % 3)), 50.0, seed=40 + k, n=200) for k in range(8)]
    order = target_order(view(targets))
    assert sorted(order) == list(range(8)) and order[0] == 0


def test_intercept_meets_a_drifting_point():
    def point(t):
        return 5000.0 + 2.0 * t, 8000.0

    e, n, t_arrive = intercept(point, 100.0, 0.0, 0.0, 18.0, iterations=8)
    assert math.hypot(e, n) == pytest.approx(18.0 * (t_arrive - 100.0), rel=1e-6)
    assert (e, n) == pytest.approx(point(t_arrive), abs=0.5)


def test_resume_index_on_an_axis_aligned_polyline():
    corners = [(0, 0), (0, 1), (1, 1), (1, -1), (-1, -1)]
    assert resume_index(corners, (0, 0)) == 1
    assert resume_index(corners, (1, 0)) == 3  # inside the third leg
    assert resume_index(corners, (0, -1)) == 4
    assert resume_index(corners, (-1, -1)) == 5  # done
    assert resume_index(corners, (7, 7)) == 0  # not on it yet


def test_bnb_presets_set_the_search_time():
    assert planners.make("bnb15").options.search_time_s == 900.0
    assert planners.make("bnb35").options.search_time_s == 2100.0
    assert planners.make("bnb50").options.search_time_s == 3000.0
    assert planners.make("bnb50", {"node_cap": 10}).options.node_cap == 10


@pytest.mark.parametrize("name", ["spiral", "boustrophedon", "bnb", "bnb35", "sector", "pos-rate"])
def test_unknown_option_names_the_key(name):
    with pytest.raises(PlannerOptionError) as err:
        planners.make(name, {"sweep_widht_m": 100.0})
    assert err.value.key == "sweep_widht_m" and "sweep_widht_m" in str(err.value)


def test_bad_option_values_name_the_key():
    with pytest.raises(PlannerOptionError) as err:
        planners.make("boustrophedon", {"eta": 1.5})
    assert err.value.key == "eta"
    with pytest.raises(PlannerOptionError) as err:
        planners.make("bnb", {"horizon_cells": 4, "execute_cells": 5})
    assert err.value.key == "execute_cells"
    with pytest.raises(PlannerOptionError) as err:
        planners.make("spiral", {"first_leg": "up"})
    assert err.value.key == "first_leg"


ALL = ["spiral", "boustrophedon", "bnb15", "expanding-square", "sector", "parallel-track", "creeping-line",
       "pos-rate"]


@pytest.mark.parametrize("name", ALL)
def test_no_target_left_flies_home(name):
    home = planners.make(name).plan(view([], uav_m=(4000.0, 4000.0)))
    assert len(home.waypoints) == 1 and not home.replan_on_complete
    assert (home.waypoints[0].east_m, home.waypoints[0].north_m) == GRID.snap(0.0, 0.0)


@pytest.mark.parametrize("name", ALL)
def test_a_searched_out_target_still_gets_a_plan(name):
    target = cloud(0, (1000.0, 2000.0), 300.0, seed=50)
    dead = TargetView(0, np.zeros_like(target.weights), target.positions_at)
    for uav in [(0.0, 0.0), (1000.0, 2000.0)]:
        assert planners.make(name).plan(view([dead], uav_m=uav)).waypoints


def test_eta_square_binned_is_the_numpy_histogram_bit_for_bit():
    # the compiled histogram against the bincount / cumsum / searchsorted it replaced, float32 and float64,
    # with NaN strays (the far bin) and all-zero weights (the plain mean and unit weights)
    from cosim import belief
    from planners.bnb import eta_square_binned

    def numpy_version(east_m, north_m, weights, eta, bin_m):
        w = weights if float(weights.sum()) > 0.0 else np.ones_like(weights)
        ce, cn = belief.centroid(east_m, north_m, w)
        d = np.maximum(np.abs(east_m - ce), np.abs(north_m - cn))
        cum = np.cumsum(np.bincount(np.fmin(d / bin_m, 1e6).astype(np.int64), weights=w))
        return ce, cn, (int(np.searchsorted(cum, eta * cum[-1] * (1.0 - 1e-12))) + 1) * bin_m

    rng = np.random.default_rng(22)
    for trial in range(150):
        size = int(rng.integers(1, 20_000))
        e = rng.normal(rng.uniform(-3000, 3000), rng.uniform(1, 2000), size)
        n = rng.normal(0.0, rng.uniform(1, 2000), size)
        if trial % 3 == 0:
            e[rng.integers(0, size, 2)] = np.nan
        if trial % 2:
            e, n = e.astype(np.float32), n.astype(np.float32)
        w = np.zeros(size) if trial % 10 == 0 else rng.random(size) / size
        eta, bin_m = float(rng.uniform(0.5, 0.999)), float(rng.choice([25.0, 100.0]))
        if trial % 3 == 0:  # (a NaN position makes the centroid NaN: every distance then goes to the far bin)
            with np.errstate(invalid="ignore"):
                want = numpy_version(e, n, w, eta, bin_m)
        else:
            want = numpy_version(e, n, w, eta, bin_m)
        got = eta_square_binned(e, n, w, eta, bin_m)
        assert got[2] == want[2] and (got[:2] == want[:2] or np.isnan(want[0]))
