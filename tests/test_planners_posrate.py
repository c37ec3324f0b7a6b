"""pos-rate: the lattice branch and bound against exhaustive enumeration, flyable output, target switching.

Random mass grids and clouds come from seeded numpy Generators.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import planners
from cosim.geo import CellGrid
from planners.base import Limits, TargetView, VehicleState, View
from planners.iamsar import turn_violations
from planners.posrate import CAMERA_SAMPLE_CELLS, LATTICE_FRACTIONS, lattice_search, path_rate

GRID = CellGrid(100.0, 125_000.0)
R_BANK = 18.0 ** 2 / (9.80665 * math.tan(math.radians(30.0)))


def _exhaustive(mass, origin, start, deltas, step, grid_mode, horizon, drift, t_rep):
    best = -1.0
    for seq in itertools.product(range(len(deltas)), repeat=horizon):
        best = max(best, path_rate(mass, origin, 100.0, start, deltas, seq, step, 18.0, grid_mode, drift, t_rep))
    return best


@pytest.mark.parametrize("grid_mode", [True, False])
def test_lattice_search_finds_the_exhaustive_optimum(grid_mode):
    rng = np.random.default_rng(5 if grid_mode else 6)
    deltas = LATTICE_FRACTIONS * (0.5 * math.pi if grid_mode else 1.0)
    pruned = 0
    for trial in range(12):
        # Dense small grids and sparse larger ones (where the reach bound has room to cut).
        size, density = (9, 0.6) if trial % 2 else (15, 0.15)
        mass = rng.random((size, size)) ** 4 * (rng.random((size, size)) < density)
        origin = (-50.0 * size, -50.0 * size)
        start = (float(rng.uniform(-60, 60)), float(rng.uniform(-60, 60)), float(rng.uniform(0, 2 * math.pi)))
        if grid_mode:
            start = (50.0, 50.0, round(start[2] / (math.pi / 4)) * math.pi / 4)
        drift = (float(rng.normal(0, 0.5)), float(rng.normal(0, 0.5)))
        horizon = 4
        choices, rate, expansions, capped = lattice_search(mass, origin, 100.0, start, deltas, 100.0, 18.0,
                                                           grid_mode, horizon, 10**7, drift, 11.0)
        assert not capped
        assert path_rate(mass, origin, 100.0, start, deltas, choices, 100.0, 18.0, grid_mode, drift, 11.0) == \
            pytest.approx(rate, abs=1e-12)
        assert rate == pytest.approx(_exhaustive(mass, origin, start, deltas, 100.0, grid_mode, horizon, drift, 11.0),
                                     abs=1e-12), f"trial {trial}"
        pruned += expansions < sum(5 ** d for d in range(horizon))
    assert pruned >= 4  # the bound cuts on some instances


CAMERA = (100.0, math.atan(0.5), 18.0)  # strapdown, 100 m up, a 100 m footprint level (half field 26.6 deg)


def test_a_camera_step_sees_its_banked_footprint_outside_the_turn():
    from planners.posrate import step_samples

    # Straight: the mid and end points, as without a camera.
    assert np.array_equal(step_samples(0.0, 100.0, 100.0, CAMERA), step_samples(0.0, 100.0, 100.0))
    assert np.allclose(step_samples(0.0, 100.0, 100.0), [(0.0, 50.0, 0.5), (0.0, 100.0, 1.0)])
    for delta in (0.3, 0.9, 1.5):
        r = 100.0 / delta
        bank = math.atan(18.0**2 / (9.80665 * r))
        lo, hi = 100.0 * math.tan(bank - math.atan(0.5)), 100.0 * math.tan(bank + math.atan(0.5))
        right = step_samples(delta, 100.0, 100.0, CAMERA)
        # A right turn's centre is r to the east of the start (heading north); the banked camera looks out
        # of the turn, so every sample lies between r + lo and r + hi from the centre, the far bin's centre
        # (hi - its half width) included.
        dist = np.hypot(right[:, 0] - r, right[:, 1])
        n_lat = math.ceil((hi - lo) / 100.0)
        width = (hi - lo) / n_lat
        assert dist.min() == pytest.approx(r + lo + 0.5 * width, abs=1e-9)
        assert dist.max() == pytest.approx(r + hi - 0.5 * width, abs=1e-9)
        assert len(right) == n_lat * len(set(right[:, 2]))
        # along the outermost bin's circle, consecutive samples at most CAMERA_SAMPLE_CELLS apart, the last at
        # the end of the step
        outer = right[np.isclose(dist, dist.max())]
        gaps = np.hypot(*np.diff(np.vstack([[r - (r + hi - 0.5 * width), 0.0], outer[:, :2]]), axis=0).T)
        assert gaps.max() <= CAMERA_SAMPLE_CELLS * 100.0 + 1e-9
        assert outer[-1, 2] == 1.0
        # the left turn is the mirror image
        left = step_samples(-delta, 100.0, 100.0, CAMERA)
        assert np.allclose(left[:, 0], -right[:, 0]) and np.allclose(left[:, 1:], right[:, 1:])


def test_camera_lattice_search_finds_the_exhaustive_optimum():
    rng = np.random.default_rng(8)
    deltas = LATTICE_FRACTIONS * 1.5
    for trial in range(8):
        size, density = (9, 0.6) if trial % 2 else (15, 0.15)
        mass = rng.random((size, size)) ** 4 * (rng.random((size, size)) < density)
        origin = (-50.0 * size, -50.0 * size)
        start = (float(rng.uniform(-60, 60)), float(rng.uniform(-60, 60)), float(rng.uniform(0, 2 * math.pi)))
        drift = (float(rng.normal(0, 0.5)), float(rng.normal(0, 0.5)))
        choices, rate, _, capped = lattice_search(mass, origin, 100.0, start, deltas, 100.0, 18.0, False, 4, 10**7,
                                                  drift, 11.0, CAMERA)
        assert not capped
        assert path_rate(mass, origin, 100.0, start, deltas, choices, 100.0, 18.0, False, drift, 11.0, CAMERA) == \
            pytest.approx(rate, abs=1e-12)
        best = max(path_rate(mass, origin, 100.0, start, deltas, seq, 100.0, 18.0, False, drift, 11.0, CAMERA)
                   for seq in itertools.product(range(5), repeat=4))
        assert rate == pytest.approx(best, abs=1e-12), f"trial {trial}"


def test_a_tiny_node_budget_returns_the_greedy_path_and_says_so():
    rng = np.random.default_rng(7)
    mass = rng.random((15, 15))
    deltas = LATTICE_FRACTIONS
    choices, rate, expansions, capped = lattice_search(mass, (-750.0, -750.0), 100.0, (0.0, 0.0, 0.0), deltas, 100.0,
                                                       18.0, False, 6, 3)
    assert capped and expansions == 3 and len(choices) == 6
    full = lattice_search(mass, (-750.0, -750.0), 100.0, (0.0, 0.0, 0.0), deltas, 100.0, 18.0, False, 6, 10**7)
    assert full[1] >= rate > 0.0


def cloud(target_id, centre, sigma, seed, drift=(0.0, 0.0), n=5000, weight=1.0) -> TargetView:
    rng = np.random.default_rng(seed)
    e0 = centre[0] + rng.normal(0, sigma, n)
    n0 = centre[1] + rng.normal(0, sigma, n)
    return TargetView(target_id, np.full(n, weight / n), lambda t: (e0 + drift[0] * t, n0 + drift[1] * t))


def searched_core(tv: TargetView, radius_m: float) -> TargetView:
    """The cloud with its probability within radius_m of its centre searched away (weights 0 there)."""
    e, n = tv.positions(0.0)
    w = np.where(np.hypot(e - e.mean(), n - n.mean()) < radius_m, 0.0, np.asarray(tv.weights))
    return TargetView(tv.target_id, w, tv.positions)


def view(targets, uav=(0.0, 0.0), heading=0.0, turn_radius=R_BANK, t_s=0.0, time_left_s=7200.0) -> View:
    lim = Limits(airspeed_mps=18.0, altitude_m=100.0, footprint_m=100.0, turn_radius_m=turn_radius, grid=GRID,
                 connectivity=8, pod=1.0)
    return View(t_s, VehicleState(uav[0], uav[1], 100.0, heading, 18.0, 18.0, time_left_s), (0.0, 0.0), lim,
                tuple(targets))


def test_flying_plans_are_flyable_at_the_bank_limit():
    target = cloud(0, (300.0, 400.0), 300.0, seed=1)
    planner = planners.make("pos-rate")
    heading = 2.0
    plan = planner.plan(view([target], heading=heading))
    assert plan.label.startswith("local target 0")
    pts = np.array([(0.0, 0.0)] + [(w.east_m, w.north_m) for w in plan.waypoints])
    # The first leg starts on the aircraft's heading: prepend a point behind it to check the first turn too.
    behind = -200.0 * np.array([math.sin(heading), math.cos(heading)])
    assert turn_violations(np.vstack([behind, pts]), R_BANK) == []
    assert len(plan.waypoints) == 2 * planner.options.flying_horizon_steps
    assert plan.replan_after_s == pytest.approx(planner.options.flying_execute_steps * 100.0 / 18.0, rel=1e-3)


def test_grid_plans_move_to_neighbouring_cells_without_reversing():
    target = cloud(0, (300.0, 400.0), 300.0, seed=2)
    planner = planners.make("pos-rate")
    plan = planner.plan(view([target], uav=GRID.snap(0.0, 0.0), heading=0.0, turn_radius=0.0))
    cells = [GRID.index(0.0, 0.0)] + [GRID.index(w.east_m, w.north_m) for w in plan.waypoints]
    steps = [(int(b[0] - a[0]), int(b[1] - a[1])) for a, b in zip(cells[:-1], cells[1:])]
    assert all(max(abs(di), abs(dj)) == 1 for di, dj in steps)
    for (a, b), (c, d) in zip(steps[:-1], steps[1:]):
        assert a * c + b * d >= 0  # at most 90 deg per step: never straight back


def test_transit_aims_where_the_cloud_will_be_and_switches_to_the_better_target():
    drift = (0.5, 0.0)
    uav = (-6000.0, 0.0)
    aims = []
    for d in (drift, (0.0, 0.0)):
        far = cloud(0, (0.0, 9000.0), 300.0, seed=3, drift=d)
        plan = planners.make("pos-rate").plan(view([far], uav=uav, turn_radius=0.0))
        assert plan.label == "transit to target 0"
        aims.append(plan.waypoints[0])
    t_arrive = math.hypot(aims[0].east_m - uav[0], aims[0].north_m - uav[1]) / 18.0  # about 10 min
    # The aim (the nearest point of the eta-square at arrival) moved with the cloud, to within a cell.
    assert aims[0].east_m - aims[1].east_m == pytest.approx(drift[0] * t_arrive, abs=100.0)
    assert aims[0].east_m - aims[1].east_m > 200.0
    # Valued by absolute probability, a heavy far cloud beats a light one of the same spread half as far...
    light_near = cloud(1, (0.0, 4000.0), 300.0, seed=4, weight=0.2)
    heavy_far = cloud(2, (0.0, -8000.0), 300.0, seed=5, weight=1.0)
    planner = planners.make("pos-rate", {"conditional": False})
    assert planner.plan(view([light_near, heavy_far], turn_radius=0.0)).label == "transit to target 2"
    # ... but given that neither target is found yet, the light one (80 % searched out without a find) is
    # as sure to be in its cloud as the heavy one: the same cloud half as far wins.
    planner = planners.make("pos-rate")
    assert planner.plan(view([light_near, heavy_far], turn_radius=0.0)).label == "transit to target 1"
    # Hysteresis: once working on a target, a slightly better one does not pull the aircraft away.
    a = cloud(3, (0.0, 300.0), 300.0, seed=6, weight=1.0)
    b = cloud(4, (0.0, -300.0), 300.0, seed=7, weight=1.1)
    planner = planners.make("pos-rate", {"switch_margin": 0.05})
    planner._target = 3
    assert planner.plan(view([a, b], turn_radius=0.0)).label.startswith("local target 3")


@pytest.mark.parametrize("grid_mode", [True, False])
def test_reach_bounds_are_sums_of_box_maxima(grid_mode):
    # The compiled dilation against scipy's maximum filter: B[r] = samples per step * sum over q <= r of the
    # maximum over the square of half-width w_q (zero outside the window).
    from scipy.ndimage import maximum_filter

    from planners.posrate import reach_bounds

    rng = np.random.default_rng(11)
    mass = rng.random((13, 17)) ** 3
    step, drift = (100.0, (0.4, -0.3)) if grid_mode else (150.0, (0.4, -0.3))
    got = reach_bounds(mass, 100.0, step, 18.0, grid_mode, 5, drift)
    spp = 1 if grid_mode else 2
    moved = math.hypot(*drift) * step / 18.0
    want = np.zeros(mass.size)
    for q in range(1, 6):
        half = (q if grid_mode else math.ceil(q * step / 100.0)) + math.ceil(q * moved / 100.0) + 1
        want = want + maximum_filter(mass, size=2 * half + 1, mode="constant", cval=0.0).ravel()
        assert np.array_equal(got[q], spp * want)
    assert not got[0].any()


def test_frontier_weighting_counts_depleted_neighbours_and_not_the_window_border():
    from planners.posrate import frontier_weighted

    mass = np.full((5, 5), 1.0)
    mass[2, 1] = 0.0  # a searched cell beside (2, 2)
    mass[1, 1] = 0.2  # below a quarter of (2, 2)'s mass: depleted for it
    got = frontier_weighted(mass, 2.0)
    assert got[2, 2] == pytest.approx(1.0 * (1.0 + 2.0 * 2 / 8))
    # A corner cell of the window: its outside neighbours are its own edge values, not depleted.
    assert got[4, 4] == pytest.approx(1.0)
    assert got[0, 0] == pytest.approx(1.0 * (1.0 + 2.0 * 1 / 8))  # only (1, 1) is low next to it
    assert got[2, 1] == 0.0  # a searched cell stays worthless
    assert np.array_equal(frontier_weighted(mass, 0.0), mass)


def test_allocation_leaves_a_searched_out_target_for_a_full_one_and_stays_on_a_fresh_one():
    # The aircraft has searched the core of a wide cloud (sigma 1.5 km) out to one sigma, with no find; a
    # compact full cloud (sigma 300 m) waits 3 km away; 20 minutes are left. Given no find, target 0 is
    # somewhere in a ring of some 60 km2, whose cells hold a tenth of what the compact cloud's core cells
    # hold: the aircraft goes.
    spent = searched_core(cloud(0, (0.0, 0.0), 1500.0, seed=8), 1500.0)
    full = cloud(1, (0.0, 3000.0), 300.0, seed=9, weight=1.0)
    planner = planners.make("pos-rate")
    planner._target = 0
    assert planner.plan(view([spent, full], turn_radius=0.0, time_left_s=1200.0)).label == "transit to target 1"
    assert planner.stats["switches"] == 1
    # The same two clouds both full: going back and forth buys nothing, the aircraft keeps its target.
    fresh = cloud(0, (0.0, 0.0), 300.0, seed=8, weight=1.0)
    planner = planners.make("pos-rate")
    planner._target = 0
    assert planner.plan(view([fresh, full], turn_radius=0.0, time_left_s=1200.0)).label.startswith("local target 0")
    assert planner.stats["switches"] == 0


def test_the_target_choice_is_made_again_retarget_s_after_the_decision_however_often_it_plans():
    # Local plans come every few seconds. The choice must still be re-made retarget_s after it was
    # decided. Counting from the last plan instead kept the first choice for the whole search.
    fresh = cloud(0, (0.0, 0.0), 300.0, seed=8, weight=1.0)
    spent = searched_core(cloud(0, (0.0, 0.0), 1500.0, seed=8), 1500.0)  # as in the test above
    full = cloud(1, (0.0, 3000.0), 300.0, seed=9, weight=1.0)
    planner = planners.make("pos-rate", {"retarget_s": 60.0})
    left = 1200.0
    labels = [planner.plan(view([fresh, full], turn_radius=0.0, t_s=0.0, time_left_s=left)).label]
    for t in (15.0, 30.0, 45.0):  # within retarget_s of the decision: not re-decided, even on a spent cloud
        labels.append(planner.plan(view([spent, full], turn_radius=0.0, t_s=t, time_left_s=left - t)).label)
    labels.append(planner.plan(view([spent, full], turn_radius=0.0, t_s=61.0, time_left_s=left - 61.0)).label)
    assert labels[0].startswith("local target 0")
    assert all(lab.endswith("target 0") or lab.startswith("local target 0") for lab in labels[1:4]), labels
    assert labels[4] == "transit to target 1"
    assert planner.stats["switches"] == 1


def test_a_target_is_left_when_its_schedule_says_leave_now_though_the_other_is_no_better_first():
    # Two clouds 6 km apart (5.6 min), 15 min left, the aircraft on target 0, of which only a thin outer ring
    # is left (40 % of its probability over 2 km2): a cell there holds 0.002, half what the fresh cloud's
    # last cells in reach hold, so the best schedule leaves at once. Going to 1 first is worth no more than
    # staying on 0 first (that schedule can leave at once too), so only the leave-now rule makes the switch.
    # Values in absolute probability, one schedule per split (the rule is the same for the other models).
    opts = {"conditional": False, "adaptive": False}
    rng = np.random.default_rng(12)
    n = 5000
    r = 900.0 + 300.0 * rng.random(n)
    a = rng.uniform(0.0, 2.0 * math.pi, n)
    e0, n0 = r * np.sin(a), r * np.cos(a)
    ring = TargetView(0, np.full(n, 0.4 / n), lambda t: (e0, n0))
    full = cloud(1, (0.0, 6000.0), 300.0, seed=13, weight=1.0)
    v = view([ring, full], turn_radius=0.0, time_left_s=900.0)
    planner = planners.make("pos-rate", opts)
    planner._target = 0
    scored = {k: planner._transit(v, tv) for k, tv in ((0, ring), (1, full))}
    values, leave_for = planner._allocation(v, {0: ring, 1: full}, scored, 100.0 / 18.0)
    assert leave_for[0] == 1 and leave_for[1] is None
    assert values[1] <= values[0] + planner.options.switch_margin  # the old rule alone would stay
    assert planner.plan(v).label == "transit to target 1"


@pytest.mark.parametrize("seed", [21, 22, 23])
def test_adaptive_schedules_are_worth_at_least_the_plain_split_and_values_are_probabilities(seed):
    # A find at the first target only gives the second more time, and the second's capacity never falls
    # with time: the adaptive value is >= the plain one. Conditional values are sums of two probabilities
    # (plus the small early-finding weight on each), whatever the clouds' remaining weights.
    from planners.posrate import EARLY_WEIGHT

    rng = np.random.default_rng(seed)
    clouds = [cloud(k, tuple(rng.uniform(-6000.0, 6000.0, 2)), float(rng.uniform(200.0, 900.0)), seed=seed + k,
                    weight=float(rng.uniform(0.1, 1.0))) for k in range(2)]
    v = view(clouds, turn_radius=0.0, time_left_s=float(rng.uniform(900.0, 5000.0)))
    got = {}
    for adaptive in (False, True):
        planner = planners.make("pos-rate", {"adaptive": adaptive})
        alive = {tv.target_id: tv for tv in clouds}
        scored = {k: planner._transit(v, tv) for k, tv in alive.items()}
        got[adaptive] = planner._allocation(v, alive, scored, 100.0 / 18.0)[0]
    for k in got[True]:
        assert got[True][k] >= got[False][k] - 1e-12
        assert 0.0 <= got[True][k] <= 2.0 * (1.0 + EARLY_WEIGHT) + 1e-9


def test_leg_times_in_wind_are_the_closed_forms():
    from planners.posrate import leg_time_s

    assert leg_time_s(3000.0, 4000.0, 18.0) == pytest.approx(5000.0 / 18.0)
    assert leg_time_s(0.0, 1000.0, 18.0, (0.0, 5.0)) == pytest.approx(1000.0 / 23.0)  # tailwind
    assert leg_time_s(0.0, 1000.0, 18.0, (0.0, -5.0)) == pytest.approx(1000.0 / 13.0)  # headwind
    assert leg_time_s(1000.0, 0.0, 18.0, (0.0, 5.0)) == pytest.approx(1000.0 / math.sqrt(18.0**2 - 25.0))  # cross
    assert leg_time_s(0.0, 1000.0, 18.0, (0.0, -20.0)) == pytest.approx(1000.0 / 1.8)  # no headway: a tenth
    # any direction: the air vector (ground velocity less the wind) has the airspeed
    rng = np.random.default_rng(12)
    for _ in range(20):
        de, dn = rng.normal(0, 1000, 2)
        w = tuple(rng.normal(0, 5, 2))
        t = leg_time_s(de, dn, 18.0, w)
        assert math.hypot(de / t - w[0], dn / t - w[1]) == pytest.approx(18.0, rel=1e-9)


def test_the_wind_is_recovered_from_straight_legs_and_turns_are_skipped():
    from planners.posrate import WindEstimate

    wind = (4.0, -2.5)
    est = WindEstimate()
    x = y = t = 0.0
    rng = np.random.default_rng(13)
    for leg in range(6):
        h = float(rng.uniform(0, 2 * math.pi))
        for _ in range(4):  # a plan every 17 s on one heading: each pair after the first is a sample
            est.update(t, x, y, h, 18.0)
            x += 17.0 * (18.0 * math.sin(h) + wind[0])
            y += 17.0 * (18.0 * math.cos(h) + wind[1])
            t += 17.0
        assert est.wind_mps == pytest.approx(wind, abs=1e-9)
    samples = est.samples
    est.update(t, x + 500.0, y, 1.0, 18.0)  # a turn since the last plan: not a sample
    est.update(t + 17.0, x + 900.0, y, 2.0, 18.0)
    assert est.samples == samples and est.wind_mps == pytest.approx(wind, abs=1e-9)


def test_transit_is_timed_at_the_groundspeed_of_the_estimated_wind():
    far = cloud(0, (0.0, 9000.0), 300.0, seed=3)
    times = []
    for wind in ((0.0, 0.0), (0.0, 6.0), (0.0, -6.0)):
        planner = planners.make("pos-rate")
        planner.wind.wind_mps = wind
        v = view([far], uav=(0.0, 0.0))
        transit_s, aim, _ = planner._transit(v, far)
        assert transit_s == pytest.approx(math.hypot(*aim) / (18.0 + wind[1]), rel=1e-9)
        times.append(transit_s)
    assert times[1] < times[0] < times[2]
    # the grid model has no wind: its legs are at airspeed whatever the estimate says
    planner = planners.make("pos-rate")
    planner.wind.wind_mps = (0.0, 6.0)
    transit_s, aim, _ = planner._transit(view([far], turn_radius=0.0), far)
    assert transit_s == pytest.approx(math.hypot(*aim) / 18.0, rel=1e-9)


@pytest.mark.parametrize("seed", [21, 22, 23, 24])
def test_flying_plans_with_the_camera_sweep_are_flyable_at_the_bank_limit(seed):
    rng = np.random.default_rng(seed)
    target = cloud(0, tuple(rng.uniform(-400, 400, 2)), float(rng.uniform(150, 500)), seed=seed)
    heading = float(rng.uniform(0, 2 * math.pi))
    plan = planners.make("pos-rate").plan(view([target], heading=heading))
    assert plan.label.startswith("local target 0")
    pts = np.array([(0.0, 0.0)] + [(w.east_m, w.north_m) for w in plan.waypoints])
    behind = -200.0 * np.array([math.sin(heading), math.cos(heading)])
    assert turn_violations(np.vstack([behind, pts]), R_BANK) == []


def test_frontier_weighted_pads_as_numpy_edge_mode():
    # the hand-made edge padding against np.pad(mode="edge") on random windows, 1 x 1 to 9 x 7
    from planners.posrate import frontier_weighted

    rng = np.random.default_rng(31)
    for shape in [(1, 1), (1, 5), (4, 1), (9, 7), (3, 3)]:
        mass = rng.random(shape) * (rng.random(shape) < 0.6)
        padded = np.pad(mass, 1, mode="edge")
        low = np.zeros(shape)
        for dj in (-1, 0, 1):
            for di in (-1, 0, 1):
                if di or dj:
                    low += padded[1 + dj:1 + dj + shape[0], 1 + di:1 + di + shape[1]] < 0.25 * mass
        assert np.array_equal(frontier_weighted(mass, 2.0), mass * (1.0 + 2.0 * low / 8.0))
