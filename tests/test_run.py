"""End-to-end runs in the grid flight model: finds at the right time, the bound, determinism."""

import json
import math

import numpy as np
import pytest

from cosim import drift, loop
from cosim.geo import CellGrid, LocalFrame
from conftest import TAKEOFF, make_scenario

CALM = {"current": "constant", "wind": "constant"}


def _target_north(north_m: float, east_m: float = 0.0):
    frame = LocalFrame(TAKEOFF["lat_deg"], TAKEOFF["lon_deg"])
    lat, lon = frame.to_latlon(east_m, north_m)
    return {"lat_deg": float(lat), "lon_deg": float(lon)}


@pytest.mark.parametrize("planner", ["spiral", "boustrophedon", "bnb15"])
def test_target_on_the_path_is_found_when_the_uav_gets_there(planner):
    # Still water, no wind, no spread: target and particles stay in one cell 5.3 km north-east, so the
    # planner flies straight there and the find happens on arrival: 8-connected, diagonal moves first.
    pos = _target_north(4_250.0, 1_050.0)
    sc = make_scenario(targets={"distance_m": None, "positions": [pos], "spread_m": 0.0, "particles": 50},
                       forcing=CALM, search={"planner": planner})
    res = loop.run(sc)
    grid = CellGrid(sc.search.cell_m, sc.search.grid_size_m / 2)
    frame = LocalFrame(TAKEOFF["lat_deg"], TAKEOFF["lon_deg"])
    ti, tj = grid.index(*frame.to_local(pos["lat_deg"], pos["lon_deg"]))
    si, sj = grid.index(0.0, 0.0)
    di, dj = abs(int(ti - si)), abs(int(tj - sj))
    expected_s = (min(di, dj) * math.sqrt(2) + abs(di - dj)) * sc.search.cell_m / sc.uav.airspeed_mps
    assert res.metrics.found == [True]
    assert res.finds[0].t_s == pytest.approx(expected_s, abs=1e-6)
    assert res.end_reason == "all targets found"


@pytest.mark.parametrize("planner", ["spiral", "boustrophedon", "bnb15"])
def test_no_run_beats_the_search_theory_bound(planner):
    sc = make_scenario(targets={"count": [1, 2], "distance_m": 3000, "spread_m": 400, "particles": 1500},
                       search={"planner": planner})
    for seed in range(3):
        res = loop.run(sc, seed=seed)
        m = res.metrics
        # The belief's probability of success can never beat the cookie-cutter bound (small allowance
        # for the finite particle sample and for searching along with the drift).
        assert m.belief_pos <= m.search_bound + 0.03, (seed, m.belief_pos, m.search_bound)
        # POS over time never decreases and stays in [0, 1]
        pos = np.array([p for _, p in m.pos_curve])
        assert np.all(np.diff(pos) >= -1e-12) and pos[0] >= 0 and pos[-1] <= 1


def test_same_seed_same_summary():
    sc = make_scenario(targets={"count": 2, "distance_m": 3000, "particles": 500},
                       search={"planner": "bnb15", "detection": {"miss_probability": 0.3}})
    a = loop.run(sc, seed=11).summary()
    inst = drift.make_instance(sc, 11)
    b = loop.run(sc, seed=11, drift_result=drift.run_leeway(inst)).summary()  # drift recomputed, not cached
    for s in (a, b):
        for key in ("wall_time_s", "planner_wall_s", "drift_wall_s"):
            s.pop(key)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)



def test_run_stops_at_endurance_and_reports_time_on_scene():
    sc = make_scenario(targets={"distance_m": 3000, "spread_m": 2000, "particles": 800},
                       uav={"endurance_s": 900.0}, search={"planner": "spiral"})
    inst = drift.make_instance(sc)
    cloud = drift.run_leeway(inst).blind()  # never found
    res = loop.run(sc, instance=inst, drift_result=cloud)
    assert res.metrics.found == [False]
    assert res.end_reason == "endurance"
    assert 900.0 - 100 / 18 * math.sqrt(2) - 1e-6 < res.sim_time_s <= 900.0
    # on scene: only the frames that saw particles, so less than the flight (the transit sees none)
    assert 0 < res.metrics.time_on_scene_s[0] < res.sim_time_s


STILL = {"forcing": {"current": "constant", "wind": "constant"},
         "targets": {"distance_m": None, "positions": [{"lat_deg": 53.84, "lon_deg": 7.20}], "spread_m": 500.0,
                     "particles": 3000},
         "uav": {"endurance_s": 2400.0}}


def test_bound_is_tight_for_a_good_planner_on_a_still_target():
    # A still Gaussian target is the bound's own case: a good planner gets close, nothing gets past.
    sc = make_scenario(**STILL, search={"planner": "bnb50"})
    inst = drift.make_instance(sc)
    cloud = drift.run_leeway(inst).blind()  # never found
    m = loop.run(sc, instance=inst, drift_result=cloud).metrics
    assert m.belief_pos <= m.search_bound + 0.02
    assert m.belief_pos >= 0.5 * m.search_bound


def test_a_sensor_that_clears_too_much_breaks_the_bound(monkeypatch):
    # Negative control: a belief update that clears three cells' width around the footprint must be
    # caught by the bound check above, so that check can fail.
    from cosim.belief import Belief

    sc = make_scenario(**STILL, search={"planner": "bnb50"})
    inst = drift.make_instance(sc)
    cloud = drift.run_leeway(inst).blind()  # never found
    real = Belief.observe

    def greedy(self, k, inside, pod):
        e, n = cloud.positions(k, 0.0)  # the target is still: positions do not change
        if inside.any():
            e0, e1, n0, n1 = e[inside].min(), e[inside].max(), n[inside].min(), n[inside].max()
            inside = (e > e0 - 100) & (e < e1 + 100) & (n > n0 - 100) & (n < n1 + 100)
        return real(self, k, inside, pod)

    monkeypatch.setattr(Belief, "observe", greedy)
    m = loop.run(sc, instance=inst, drift_result=cloud).metrics
    assert m.belief_pos > m.search_bound + 0.02


def test_the_long_lived_objects_are_spared_from_the_collector_and_the_flights_stay_collectable(monkeypatch):
    """Before its first flight the process collects and then freezes what is alive (gc.freeze: a full
    collection walked 200,000-400,000 objects); each flight's own objects, a model and its plant pointing at
    each other among them, are collected as before, even while a later flight runs, and the frozen set does
    not grow from run to run. A caller who froze objects first keeps exactly that."""
    import gc
    import weakref

    gc.unfreeze()  # this test process may have flown already: start as a fresh one
    monkeypatch.setattr(loop, "_gc_spared", False)
    sc = make_scenario(uav={"endurance_s": 300.0}, search={"flight": "pointmass"})
    models = []
    loop.run(sc, seed=2, mavlink=False, watch=lambda frame, model: models or models.append(weakref.ref(model)))
    frozen = gc.get_freeze_count()
    assert frozen > 10_000 and models
    dead_during_next = []

    def next_flight(frame, model):
        if not dead_during_next:
            gc.collect()
            dead_during_next.append(models[0]() is None)
    loop.run(sc, seed=3, mavlink=False, watch=next_flight)
    assert dead_during_next == [True]  # the first flight's model was freed while the second flew
    assert gc.get_freeze_count() <= frozen  # nothing more frozen: frozen objects only ever leave

    gc.unfreeze()
    monkeypatch.setattr(loop, "_gc_spared", False)
    gc.freeze()  # the caller's own choice
    try:
        mine = gc.get_freeze_count()
        loop.run(sc, seed=2, mavlink=False)
        assert 0 < gc.get_freeze_count() <= mine  # not unfrozen, nothing of ours added
    finally:
        gc.unfreeze()
