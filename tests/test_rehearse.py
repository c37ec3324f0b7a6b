"""Rehearsal: a .plan flies with JSBSim through the MAVLink layer in the scenario's frame and reports, with
the probability the plan finds the scenario's target; DO_CHANGE_SPEED changes the airspeed flown; a bad
plan stops with one ScenarioError."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import pytest

from conftest import make_scenario
from cosim import drift as _drift
from cosim.export.plan import write_plan
from cosim.mission import DO_CHANGE_SPEED, FRAME_MISSION, Item, waypoints_to_items
from cosim.rehearse import rehearse
from cosim.scenario import ScenarioError
from planners.base import Waypoint


@pytest.fixture(scope="module")
def drifted():
    sc = make_scenario(uav={"endurance_s": 1800.0})
    inst = _drift.make_instance(sc)
    return sc, inst, _drift.drift(inst)


def _plan(path, inst, home_en, waypoints, rtl=False, speed_at=None):
    fr = inst.frame
    its = waypoints_to_items([Waypoint(e, n) for e, n in waypoints], fr, 100.0, 18.0, rtl=rtl)
    if speed_at is not None:  # a DO_CHANGE_SPEED before waypoint `index` (items: speed, wp0, wp1, ...)
        index, speed = speed_at
        its.insert(1 + index, Item(0, FRAME_MISSION, DO_CHANGE_SPEED, param1=0.0, param2=speed, param3=-1.0))
        its = [replace(it, seq=i, current=1 if i == 0 else 0) for i, it in enumerate(its)]
    lat, lon = fr.to_latlon(*home_en)
    return write_plan(path, its, (float(lat), float(lon), 0.0), 18.0)


def _lawnmower(centre_e, centre_n, legs, length_m=900.0, spacing_m=90.0):
    pts = []
    for k in range(legs):
        e = centre_e + (k - (legs - 1) / 2) * spacing_m
        a, b = centre_n - length_m / 2, centre_n + length_m / 2
        pts += [(e, a), (e, b)] if k % 2 == 0 else [(e, b), (e, a)]
    return pts


def test_rehearse_reports_the_probability_of_finding_that_grows_with_the_search(drifted, tmp_path):
    sc, inst, dr = drifted
    e, n = dr.positions(0, 300.0)
    ce, cn = float(e.mean()), float(n.mean())
    home = (ce, cn - 1000.0)  # start just south of the cloud: the test flies the search, not the transit
    short = rehearse(_plan(tmp_path / "short.plan", inst, home, _lawnmower(ce, cn, 2)), sc, tmp_path / "short",
                     instance=inst, drift_result=dr)
    long = rehearse(_plan(tmp_path / "long.plan", inst, home, _lawnmower(ce, cn, 6)), sc, None,
                    instance=inst, drift_result=dr, map_png=False)
    far = rehearse(_plan(tmp_path / "far.plan", inst, (ce, cn - 6000.0), _lawnmower(ce, cn - 5000.0, 2)), sc,
                   None, instance=inst, drift_result=dr, map_png=False)
    assert 0.0 < short["probability_of_finding"] <= 1.0
    assert long["probability_of_finding"] > short["probability_of_finding"] + 0.05
    assert far["probability_of_finding"] < 0.01
    assert all(0.0 <= p <= 1.0 and math.copysign(1.0, p) > 0 for r in (short, long, far)
               for p in r["probability_of_finding_per_target"])  # never a negative zero
    assert short["probability_of_finding_per_target"][0] == short["probability_of_finding"]
    assert short["items_reached"] == 4 and short["energy_used_wh"] > 0 and short["area_swept_km2"] > 0
    out = tmp_path / "short"
    assert json.loads((out / "summary.json").read_text())["duration_s"] == short["duration_s"]
    for name in ("track.csv", "track.geojson", "footprints.geojson", "flown.plan", "mission.plan",
                 "flight.tlog", "map.png"):
        assert (out / name).exists(), name
    flown = json.loads((out / "flown.plan").read_text())["mission"]["items"]
    assert [it["command"] for it in flown if it["command"] == 16] == [16] * 4
    assert short["mavlink"]["uploads"] == 1


def test_do_change_speed_makes_the_aircraft_fly_faster(drifted, tmp_path):
    _, inst, dr = drifted
    # The truth estimator: at 22 m/s this airframe has under 0.1 throttle above trim, and the Kalman
    # estimate's noise clips it often enough to leave TECS about 1 m/s short (an autopilot tuning matter,
    # not the speed change's); the change itself is what this checks.
    sc = make_scenario(uav={"endurance_s": 1800.0, "estimator": "truth"})
    wps = [(0.0, 400.0), (0.0, 900.0), (0.0, 2400.0), (0.0, 3300.0)]
    plan = _plan(tmp_path / "fast.plan", inst, (0.0, 0.0), wps, speed_at=(2, 22.0))
    rehearse(plan, sc, tmp_path / "fast", instance=inst, drift_result=dr, map_png=False)
    rows = list(csv.DictReader(open(tmp_path / "fast" / "track.csv")))
    north = [float(r["north_m"]) for r in rows]
    v = [float(r["airspeed_mps"]) for r in rows]
    before = [vi for ni, vi in zip(north, v) if 300.0 < ni < 850.0]
    after = [vi for ni, vi in zip(north, v) if 1800.0 < ni < 3200.0]
    assert abs(sum(before) / len(before) - 18.0) < 1.0
    assert abs(sum(after) / len(after) - 22.0) < 1.0


def test_rehearse_rejects_a_bad_plan(tmp_path):
    p = tmp_path / "bad.plan"
    p.write_text("{")
    with pytest.raises(ScenarioError):
        rehearse(p, make_scenario())


def test_rehearsal_tiles_give_what_testing_every_particle_gives(drifted, tmp_path, monkeypatch):
    # rehearsal senses through the run loop's tiled particle test (sensor.BeliefCoverage); with the tiles
    # taken away it tests every interpolated particle: the same probability, to the last digit
    from cosim import sensor

    sc, inst, dr = drifted
    e, n = dr.positions(0, 300.0)
    ce, cn = float(e.mean()), float(n.mean())
    plan = _plan(tmp_path / "p.plan", inst, (ce, cn - 1000.0), _lawnmower(ce, cn, 3))
    tiled = rehearse(plan, sc, None, instance=inst, drift_result=dr, map_png=False)
    monkeypatch.delattr(sensor._ConvexTest, "indices_inside_tiled")
    every = rehearse(plan, sc, None, instance=inst, drift_result=dr, map_png=False)
    assert tiled["probability_of_finding"] > 0.1
    assert tiled["probability_of_finding_per_target"] == every["probability_of_finding_per_target"]
