"""The cloud bound holds in every run: seeded instances, every planner and detection model, and clouds
stranded on a coast, where the Gaussian-seed figure of the earlier versions is beaten."""

import numpy as np
import pytest

from cosim import drift, loop
from conftest import make_scenario

PLANNERS = ("spiral", "boustrophedon", "bnb15")
MODELS = ("cookie-cutter", "inverse-cube", "camera")


def _runs(sc, seed=None):
    """Every planner and detection model over one drifted instance of sc (grid flight model)."""
    inst = drift.make_instance(sc, seed)
    cloud = drift.run_leeway(inst)
    for planner in PLANNERS:
        for model in MODELS:
            s = sc.with_overrides(search={"planner": planner, "detection": {"model": model}})
            res = loop.run(s, instance=drift.make_instance(s, seed), drift_result=cloud)
            yield planner, model, res


def _check(res):
    m = res.metrics
    pos_k = [max(0.0, 1.0 - float(w.sum())) for w in res.weights]
    for k, (p, b) in enumerate(zip(pos_k, m.bound_per_target)):
        assert p <= b + 1e-9, (k, p, b)
    assert m.belief_pos <= m.search_bound + 1e-9
    # the whole-search bound holds the run's belief POS too: its search was one way to spend that time
    assert m.belief_pos <= m.whole_search_bound + 1e-9
    return m


@pytest.mark.parametrize("seed", [0, 1])
def test_no_run_exceeds_the_cloud_bound_on_seeded_instances(seed):
    sc = make_scenario(targets={"count": [1, 2], "distance_m": 3000, "spread_m": 400, "particles": 800,
                                "object_type": 1}, uav={"endurance_s": 1800.0})
    for planner, model, res in _runs(sc, seed):
        m = _check(res)
        assert m.effective_sweep_width_m > 0.0 and m.search_bound > 0.0, (planner, model)


def test_no_run_exceeds_the_cloud_bound_on_a_stranded_cloud():
    # Just north of Norderney with a 0.6 m/s southward current: within the hour most of the cloud lies on
    # the island's beach (OpenDrift strands it), far denser than the seed's Gaussian.
    sc = make_scenario(targets={"distance_m": None, "positions": [{"lat_deg": 53.735, "lon_deg": 7.15}],
                                "spread_m": 1000, "particles": 2000},
                       forcing={"current": "constant", "wind": "constant", "constant": {"current_north_mps": -0.6}},
                       uav={"endurance_s": 3000.0})
    beaten = []
    for planner, model, res in _runs(sc):
        e, n = res.drift.east_m[0], res.drift.north_m[0]
        assert np.mean(np.hypot(e[-1] - e[-2], n[-1] - n[-2]) < 1e-3) > 0.4  # the case at hand: stranded
        m = _check(res)
        if m.belief_pos > m.gaussian_seed_bound:
            beaten.append((planner, model, m.belief_pos, m.gaussian_seed_bound))
    assert beaten  # the old figure is not a bound here, the new one is


def test_the_whole_search_bound_counts_the_flights_whole_search_time_after_a_find():
    """A run that finds early: its own bound stops at the find; the whole-search bound is the cloud bound of
    all the time from its first look to its end plus the endurance left (grid: endurance - t_end), each
    particle at its densest moment over the outputs of that time; a run that searches to its end without a
    find has a whole-search bound of its time from first look to end."""
    from cosim.metrics import area_shares, cloud_bound

    sc = make_scenario(targets={"count": 1, "distance_m": 1500, "spread_m": 800, "particles": 600,
                                "object_type": 1}, uav={"endurance_s": 1500.0}, search={"planner": "spiral"})
    res = loop.run(sc, seed=1)
    m = res.metrics
    assert res.finds, "the case at hand: an early find"
    left = sc.uav.endurance_s - res.sim_time_s
    assert left > 600.0
    prior = np.full(sc.targets.particles, 1.0 / sc.targets.particles)
    d = res.drift
    rate = m.effective_sweep_width_m * sc.uav.airspeed_mps

    def bound(t0_s, t1_s):
        outputs = range(d.bracket(t0_s)[0], d.bracket(t1_s)[0] + 1)
        densest = np.minimum.reduce([area_shares(d.east_m[0][o], d.north_m[0][o], res.footprint_m)
                                     for o in outputs])
        return cloud_bound(prior, densest, rate * (t1_s - t0_s))

    # the first look began at a frame's time, at least the on-scene time before the find
    t_first = m.find_times_s[0] - m.time_on_scene_s[0]
    times = [float(t) for t in res.track["t_s"] if t <= t_first + 1e-6]
    candidates = [bound(t, res.sim_time_s + left) for t in times]
    assert min(abs(c - m.whole_search_bound) for c in candidates) < 1e-9
    assert m.search_bound < m.whole_search_bound < 1.0  # not saturated: the time counted matters
    assert m.whole_search_bound > bound(t_first, res.sim_time_s) + 1e-3  # the endurance left is counted
    # searched to its end (the truth out of reach): the same time from the first look, nothing left to add
    r2 = loop.run(sc, instance=res.instance, drift_result=res.drift.blind())
    m2 = r2.metrics
    assert not r2.finds and sc.uav.endurance_s - r2.sim_time_s < 10.0
    assert m2.whole_search_bound >= m2.search_bound - 1e-9


def test_the_whole_search_bound_of_two_targets_lets_the_time_go_to_either():
    """Two targets of which a run searched only one: its own bound is half (the unvisited target's is 0),
    the whole-search bound gives the time to the targets as the best split would (here above one half)."""
    sc = make_scenario(targets={"count": 2, "distance_m": 1500, "spread_m": 300, "particles": 400},
                       uav={"endurance_s": 900.0}, search={"planner": "spiral"})
    inst = drift.make_instance(sc, 2)
    res = loop.run(sc, instance=inst, drift_result=drift.drift(inst).blind())
    m = res.metrics
    assert m.targets == 2 and not res.finds
    assert min(m.bound_per_target) == 0.0 < max(m.bound_per_target) < 1.0, m.bound_per_target  # one searched
    assert m.whole_search_bound >= m.search_bound - 1e-9
    assert m.whole_search_bound > m.search_bound + 0.01  # time spent on the one could have gone to the other
    assert m.belief_pos <= m.whole_search_bound + 1e-9
