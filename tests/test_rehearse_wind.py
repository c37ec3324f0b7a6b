"""Rehearsal in a scenario's wind files: a plan the files cover flies in their wind (MET Norway's AROME
forecast, a real file nobody here wrote); a plan they do not cover flies in calm air, or in the --wind
given, and the report (summary.json, report.html, the terminal) says which."""

from __future__ import annotations

import csv
import json
import math
import os
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_DATA, make_scenario
from cosim.export.plan import write_plan
from cosim.geo import LocalFrame
from cosim.mission import waypoints_to_items
from cosim.rehearse import rehearse
from planners.base import Waypoint

DATA = next((d for d in (SHARED_DATA / "forcing", Path(os.environ.get("COSIM_SHARED_DATA", "/nonexistent")) / "forcing")
             if d.is_dir()), None)
AROME = "AROME_MetCoOp_00_DEF_20160114_subset.nc"  # wind only, 2016-01-14 00:00 to 02:00 UTC, 60.3-64.1 N
START = datetime(2016, 1, 14, 0, 0, tzinfo=timezone.utc)
COVERED = (61.80, 1.75)  # open sea west of Norway, inside the file, about 5 m/s at 10 m
UNCOVERED = (58.50, 3.50)  # the North Sea south of the file's domain


def _scenario(takeoff):
    if DATA is None:
        pytest.skip("real forcing test data (shared/data/forcing) not found")
    return make_scenario(name="arome", start_time=START, takeoff={"lat_deg": takeoff[0], "lon_deg": takeoff[1]},
                         forcing={"wind": "file", "current": "constant", "files": [str(DATA / AROME)]},
                         uav={"endurance_s": 1800.0, "estimator": "truth"})


def _box_plan(path: Path, centre) -> Path:
    """A 1.2 km box at 100 m around home, then RTL (QGC .plan, home at `centre`)."""
    fr = LocalFrame(*centre)
    wps = [Waypoint(e, n) for e, n in ((0.0, 1200.0), (1200.0, 1200.0), (1200.0, -200.0), (0.0, -200.0))]
    items = waypoints_to_items(wps, fr, 100.0, 18.0, rtl=True)
    return write_plan(path, items, (centre[0], centre[1], 0.0), 18.0)


def _wind_flown(rows):
    """Per frame: ground velocity minus air velocity (airspeed along the heading), east and north, m/s."""
    t = np.array([float(r["t_s"]) for r in rows])
    e = np.array([float(r["east_m"]) for r in rows])
    n = np.array([float(r["north_m"]) for r in rows])
    yaw = np.radians([float(r["yaw_deg"]) for r in rows])
    v = np.array([float(r["airspeed_mps"]) for r in rows])
    ok = np.array([r["mode"] == "AUTO" for r in rows])[1:] & (np.diff(t) > 0)
    ve, vn = np.diff(e) / np.diff(t), np.diff(n) / np.diff(t)
    ym = np.arctan2(np.sin(yaw[1:]) + np.sin(yaw[:-1]), np.cos(yaw[1:]) + np.cos(yaw[:-1]))
    vm = 0.5 * (v[1:] + v[:-1])
    return (ve - vm * np.sin(ym))[ok], (vn - vm * np.cos(ym))[ok], t[1:][ok]


def test_a_plan_the_wind_files_cover_flies_in_their_wind(tmp_path):
    from cosim import forcing

    sc = _scenario(COVERED)
    rep = rehearse(_box_plan(tmp_path / "box.plan", COVERED), sc, tmp_path / "out", targets=False, map_png=False)
    assert rep["status"] == "ok" and rep["end_reason"] == "mission RTL: returned home"
    assert rep["wind"]["source"] == "scenario arome (file wind)" and rep["frame"]["centred_on"] == "scenario takeoff"
    rows = list(csv.DictReader(open(tmp_path / "out" / "track.csv")))
    we, wn, t = _wind_flown(rows)
    # the file's wind over the box at the flight altitude (the forcing's log law), at the middle of the flight
    src = forcing.build(sc)
    t_mid = START + timedelta(seconds=float(np.median(t)))
    lat, lon = (float(r) for r in (np.median([float(r["lat_deg"]) for r in rows]),
                                   np.median([float(r["lon_deg"]) for r in rows])))
    fe, fn = (float(x) for x in src.wind_at_altitude(t_mid, lat, lon, 100.0))
    assert math.hypot(fe, fn) > 3.0  # there is a wind to see
    assert float(np.median(we)) == pytest.approx(fe, abs=1.0)
    assert float(np.median(wn)) == pytest.approx(fn, abs=1.0)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["rehearsal"]["wind"]["source"] == "scenario arome (file wind)"
    html = (tmp_path / "out" / "report.html").read_text()
    assert 'id="m-wind">scenario arome (file wind)' in html


def test_a_plan_outside_the_wind_files_flies_calm_air_or_the_wind_given(tmp_path, capsys):
    from cosim import cli

    sc = _scenario(UNCOVERED)
    plan = _box_plan(tmp_path / "box.plan", UNCOVERED)
    calm = rehearse(plan, sc, tmp_path / "calm", targets=False, map_png=False)
    assert calm["status"] == "ok" and calm["frame"]["centred_on"] == "scenario takeoff"
    assert calm["wind"]["speed_mps"] == 0.0
    assert calm["wind"]["source"].startswith("calm air (the scenario's wind files do not cover the plan")
    we, wn, _ = _wind_flown(list(csv.DictReader(open(tmp_path / "calm" / "track.csv"))))
    assert abs(float(np.median(we))) < 0.5 and abs(float(np.median(wn))) < 0.5  # calm air is calm
    # the same plan and scenario on the command line with --wind: flown in that wind, and the terminal says so
    toml = tmp_path / "arome.toml"
    toml.write_text(f'name = "arome"\nseed = 3\nstart_time = 2016-01-14T00:00:00Z\n'
                    f"[takeoff]\nlat_deg = {UNCOVERED[0]}\nlon_deg = {UNCOVERED[1]}\n"
                    f'[targets]\ndistance_m = 4000\nparticles = 400\n[uav]\nendurance_s = 1800.0\nestimator = "truth"\n'
                    f'[forcing]\nwind = "file"\ncurrent = "constant"\nfiles = ["{DATA / AROME}"]\n')
    # (the scenario's own targets could not drift in it: --no-targets flies the plan alone)
    rc = cli.main(["rehearse", str(plan), "--scenario", str(toml), "--wind", "6@90", "--no-targets",
                   "--out", str(tmp_path / "w")])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "wind flown in: command line, 6.0 m/s from 90 deg" in text and "{" not in text
    rows = list(csv.DictReader(open(tmp_path / "w" / "track.csv")))
    we, wn, _ = _wind_flown(rows)
    from cosim.forcing import log_wind_factor

    assert float(np.median(we)) == pytest.approx(-6.0 * log_wind_factor(100.0), abs=1.0)  # from the east: west
    assert float(np.median(wn)) == pytest.approx(0.0, abs=1.0)
    rep = json.loads((tmp_path / "w" / "summary.json").read_text())["rehearsal"]
    assert rep["wind"]["source"] == "command line"
