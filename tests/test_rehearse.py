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
from cosim.rehearse import great_circle_m, rehearse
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
    # the folder is a run's: its summary (with the rehearsal's section), report.html, map, KML, exports
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sim_time_s"] == pytest.approx(short["duration_s"], abs=0.01) and summary["planner"] == "rehearsal"
    assert summary["belief_pos"] == pytest.approx(short["probability_of_finding"], abs=1e-6)
    assert summary["rehearsal"]["plan"] == "short.plan" and summary["rehearsal"]["items_reached"] == 4
    for name in ("track.csv", "track.geojson", "footprints.geojson", "flown.plan", "mission.plan",
                 "flight.tlog", "map.png", "report.html", "run.kml", "probability.nc"):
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


# --- plans from anywhere, in QGroundControl's own format (written by hand, tests/data/plans/) -----------------
import subprocess
import sys
from pathlib import Path

import numpy as np

from cosim.autopilot.navigator import LAND_FLARE_ALT_M, LOITER_ALT_TOL_M, WP_RADIUS_M

PLANS = Path(__file__).parent / "data" / "plans"
ANYWHERE = {  # plan: (home AMSL m, ends with a landing)
    "qgc/mendoza_relative_null_alt.plan": (750.0, True),
    "qgc/brasilia_amsl_jump.plan": (1100.0, True),
    "qgc/colorado_terrain_frames.plan": (1525.0, True),
    "qgc/utah_fw_landing_pattern.plan": (1400.0, True),
    "wpl/canberra_mission_planner.waypoints": (584.09, True),
    "wpl/cuenca_mavproxy.txt": (2550.0, False),
}


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """Each plan rehearsed once (demo aircraft, no scenario targets: every plan is far from every scenario)."""
    out = {}
    for name in ANYWHERE:
        d = tmp_path_factory.mktemp(Path(name).stem)
        rep = rehearse(PLANS / name, None, d, map_png=False)
        out[name] = (rep, list(csv.DictReader(open(d / "track.csv"))), d)
    return out


@pytest.mark.parametrize("name", list(ANYWHERE))
def test_a_plan_from_anywhere_flies_every_item_and_lands_within_the_acceptance_radius(flown, name):
    rep, rows, _ = flown[name]
    home_amsl, lands = ANYWHERE[name]
    assert rep["status"] == "ok" and rep["failure"] is None, rep["end_reason"]
    assert rep["position_items_not_reached"] == []
    assert rep["frame"]["centred_on"] == "plan home" and rep["home_local_m"] == [0.0, 0.0]
    assert rep["home"]["alt_amsl_m"] == pytest.approx(home_amsl)
    assert rep["targets"] == 0 and rep["probability_of_finding"] is None
    assert rep["wind"]["speed_mps"] == 0.0 and rep["wind"]["source"].startswith("calm air")
    # heights above home stay positive: AMSL altitudes were flown against home's AMSL altitude
    alts = np.array([float(r["alt_m"]) for r in rows])
    assert alts.min() > 0.0 and alts.max() < 205.0  # TECS holds the highest item's 200 m within a few metres
    amsl = np.array([float(r["alt_amsl_m"]) for r in rows])
    assert np.allclose(amsl - alts, home_amsl, atol=0.01)
    if lands:
        ld = rep["landing"]
        assert rep["end_reason"] == "landed" and ld["landed"]
        assert ld["distance_m"] <= ld["acceptance_radius_m"] == WP_RADIUS_M
        assert ld["height_m"] <= LAND_FLARE_ALT_M + 2.0
    else:
        assert rep["end_reason"] == "mission RTL: returned home"
        end = rows[-1]
        assert math.hypot(float(end["east_m"]), float(end["north_m"])) < 150.0


RUN_TRACK_COLUMNS = ["t_s", "utc", "lat_deg", "lon_deg", "alt_m", "alt_amsl_m", "east_m", "north_m", "roll_deg",
                     "pitch_deg", "yaw_deg", "airspeed_mps", "groundspeed_mps", "energy_left_wh", "mode"]


def test_a_rehearsal_writes_a_runs_track_whose_lat_lon_pass_over_the_plans_positions(flown):
    from cosim import planfile
    from cosim.mission import POSITION_COMMANDS

    for name in ("qgc/mendoza_relative_null_alt.plan", "wpl/canberra_mission_planner.waypoints"):
        rep, rows, d = flown[name]
        with open(d / "track.csv") as fh:
            assert next(csv.reader(fh)) == RUN_TRACK_COLUMNS  # the run's writer (cosim.report.write_track_csv)
        lat = np.array([float(r["lat_deg"]) for r in rows])
        lon = np.array([float(r["lon_deg"]) for r in rows])
        pd = planfile.load(PLANS / name)
        targets = [(it.x / 1e7, it.y / 1e7) for it in pd.items if it.command in POSITION_COMMANDS and (it.x or it.y)]
        assert len(targets) >= 3
        for la, lo in targets:  # the aircraft came within the acceptance radius (loiters: their radius) of each
            d_m = [great_circle_m(la, lo, a, o) for a, o in zip(lat[::2], lon[::2])]
            assert min(d_m) < WP_RADIUS_M + 110.0, (name, la, lo, min(d_m))
        # the track starts over the plan's home, in the file's coordinates
        home = pd.home
        assert great_circle_m(home[0], home[1], lat[0], lon[0]) < 5.0


def test_a_rehearsals_report_html_names_the_plan_and_what_it_flew(flown):
    import re

    rep, _, d = flown["qgc/utah_fw_landing_pattern.plan"]
    html = (d / "report.html").read_text()
    title = re.search(r"<title>(.*?)</title>", html).group(1)
    assert title.startswith("Rehearsal of utah_fw_landing_pattern.plan")
    assert 'id="m-plan">utah_fw_landing_pattern.plan<' in html
    assert re.search(r'id="m-wind">calm air \(the plan is \d+ km from', html)
    assert f'id="m-items_reached">{rep["items_reached"]}<' in html
    assert "Rehearsal ok: flown to the end" in html and "landed" in html
    summary = json.loads((d / "summary.json").read_text())
    assert summary["rehearsal"]["landing"]["landed"] and summary["status"] == "ok"


def test_a_target_less_rehearsals_map_names_what_it_draws_and_where_the_flight_ended(flown, tmp_path):
    from cosim.report.maps import plot_run

    rep, _, _ = flown["qgc/utah_fw_landing_pattern.plan"]
    labels = plot_run(rep["run"], tmp_path / "map.png")
    assert (tmp_path / "map.png").stat().st_size > 10_000
    assert not any(t.startswith(("datum", "hidden truth", "target ")) for t in labels), labels  # nothing drifted
    ends = [t for t in labels if t.startswith("end ")]
    assert len(ends) == 1 and ends[0].endswith(": landed"), labels  # the flight's end, marked and named
    assert "camera footprints" in labels and any(t.startswith("UAV track") for t in labels)


def _swept_turns(rows, centre, radius_m, since_s=0.0, until_s=math.inf):
    """Signed turns the aircraft swept around `centre` while on its circle (+ clockwise, bearing from north)."""
    b = [math.atan2(float(r["east_m"]) - centre[0], float(r["north_m"]) - centre[1]) for r in rows
         if since_s <= float(r["t_s"]) <= until_s
         and abs(math.hypot(float(r["east_m"]) - centre[0], float(r["north_m"]) - centre[1]) - radius_m)
         < 0.3 * radius_m]
    d = np.diff(np.unwrap(b))
    return float(np.sum(d[np.abs(d) < 1.0])) / (2 * math.pi)


def test_null_altitude_loiter_turns_flies_qgc_altitude_counter_clockwise_then_loiter_to_altitude(flown):
    # the case: LOITER_TURNS with params[6] null and Altitude 120 (relative) was read as 0 m AMSL and
    # dived into the "sea"; it is the 120 m QGC's Altitude field says, 2 turns at radius 100 m, negative =
    # counter-clockwise. Before it, NAV_LOITER_TO_ALT (radius +90 m: clockwise) circles after the takeoff
    # (80 m) until 200 m above home.
    rep, rows, _ = flown["qgc/mendoza_relative_null_alt.plan"]
    assert rep["warnings"] == []  # Altitude held what the user meant: nothing was guessed
    loiter = (1500.0, 0.0)  # the item's position, 1.5 km east of home
    on = [r for r in rows if abs(math.hypot(float(r["east_m"]) - loiter[0], float(r["north_m"]) - loiter[1])
                                 - 100.0) < 20.0]
    assert len(on) > 60
    assert np.median([float(r["alt_m"]) for r in on]) == pytest.approx(120.0, abs=6.0)
    turns = _swept_turns(rows, loiter, 100.0)
    assert -2.6 < turns <= -2.0  # two turns, counter-clockwise (plus the arc of joining the circle)
    to_alt = (0.0, 700.0)
    t_leg = [float(r["t_s"]) for r in rows if float(r["north_m"]) > 1000.0][0]  # on the leg to item 2
    assert _swept_turns(rows, to_alt, 90.0, until_s=t_leg) > 0.3  # it circled, clockwise, while climbing
    at_exit = [r for r in rows if float(r["t_s"]) < t_leg and
               abs(math.hypot(float(r["east_m"]) - to_alt[0], float(r["north_m"]) - to_alt[1]) - 90.0) < 20.0][-1]
    assert abs(float(at_exit["alt_m"]) - 200.0) <= LOITER_ALT_TOL_M + 2.0  # left the circle at its altitude


def test_amsl_plan_flies_against_home_amsl_holds_a_null_altitude_and_repeats_its_jump(flown):
    rep, rows, _ = flown["qgc/brasilia_amsl_jump.plan"]
    # item 1: 1200 m AMSL over a home at 1100 m: 100 m above home
    first_leg = [float(r["alt_m"]) for r in rows if 500.0 < float(r["north_m"]) < 780.0
                 and abs(float(r["east_m"])) < 30.0]
    assert np.median(first_leg) == pytest.approx(100.0, abs=5.0)
    assert any("item 2" in w and "null" in w and "100 m above home" in w for w in rep["warnings"])
    # DO_JUMP to item 1, once: items 1-3 twice, then 5, 6 and the landing
    assert rep["items_reached"] == 9
    v = [float(r["airspeed_mps"]) for r in rows if float(r["t_s"]) > 120.0 and r["mode"] == "AUTO"]
    assert np.median(v) == pytest.approx(20.0, abs=1.0)  # DO_CHANGE_SPEED 20 m/s


def test_terrain_modes_fly_as_height_above_home_with_a_warning(flown):
    rep, rows, _ = flown["qgc/colorado_terrain_frames.plan"]
    assert any("terrain frame flown as height above home" in w for w in rep["warnings"])
    assert any("item 4" in w and "60 m above home" in w for w in rep["warnings"])
    # item 1: calculated above terrain, QGC's AMSL 1620 m over home at 1525 m: 95 m above home
    leg = [float(r["alt_m"]) for r in rows if 1100.0 < float(r["north_m"]) < 1380.0 and abs(float(r["east_m"])) < 30]
    assert np.median(leg) == pytest.approx(95.0, abs=5.0)
    # item 2: terrain frame 100 m: flown 100 m above home on the leg east
    leg2 = [float(r["alt_m"]) for r in rows if 600.0 < float(r["east_m"]) < 1300.0
            and abs(float(r["north_m"]) - 1400.0) < 30]
    assert np.median(leg2) == pytest.approx(100.0, abs=5.0)


def test_a_far_plan_in_a_command_line_wind_drifts_downwind(tmp_path):
    rep = rehearse(PLANS / "wpl/cuenca_mavproxy.txt", None, tmp_path, wind=(8.0, 270.0), map_png=False)
    assert rep["wind"] == {"source": "command line", "speed_mps": 8.0, "from_deg": 270.0, "turbulence": "off"}
    rows = list(csv.DictReader(open(tmp_path / "track.csv")))
    # the wind triangle: ground velocity - wind is the air velocity, whose length is the airspeed; the ground
    # velocity alone is not. The wind given is the 10 m wind (towards the east), at the aircraft's height
    # scaled by the forcing's log law.
    from cosim.forcing import log_wind_factor

    t = np.array([float(r["t_s"]) for r in rows])
    e = np.array([float(r["east_m"]) for r in rows])
    n = np.array([float(r["north_m"]) for r in rows])
    v = np.array([float(r["airspeed_mps"]) for r in rows])
    ve, vn = np.diff(e) / np.diff(t), np.diff(n) / np.diff(t)
    h = np.array([float(r["alt_m"]) for r in rows])
    air = np.hypot(ve - 8.0 * log_wind_factor(0.5 * (h[1:] + h[:-1])), vn)
    ground = np.hypot(ve, vn)
    vm = 0.5 * (v[1:] + v[:-1])
    assert np.median(np.abs(air - vm)) < 0.5
    assert np.median(np.abs(ground - vm)) > 3.0


def test_a_far_plan_flies_the_turbulence_set_on_the_command_line(tmp_path, capsys):
    # --set forcing.turbulence is the flight's turbulence as --turbulence is, wherever the plan is (a plan
    # far from the scenario otherwise flies in calm air, the scenario's own weather staying at its place)
    from cosim import cli

    out = tmp_path / "o"
    assert cli.main(["rehearse", str(PLANS / "wpl/cuenca_mavproxy.txt"), "--scenario", "paper-10km",
                     "--set", "forcing.turbulence=moderate", "--no-targets", "--out", str(out)]) == 0
    assert "turbulence moderate" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rehearsal"]["wind"]["turbulence"] == "moderate"


def test_do_jump_forever_loops_until_the_energy_reserve_sends_it_home(tmp_path):
    lat0, lon0 = -20.5, -44.0  # Minas Gerais, 900 m AMSL
    dn = 800.0 / 111132.0
    items = [
        {"AMSLAltAboveTerrain": None, "Altitude": 100, "AltitudeMode": 1, "autoContinue": True, "command": 16,
         "doJumpId": 1, "frame": 3, "params": [0, 0, 0, None, lat0 + 7 * dn, lon0, 100], "type": "SimpleItem"},
        {"AMSLAltAboveTerrain": None, "Altitude": 100, "AltitudeMode": 1, "autoContinue": True, "command": 16,
         "doJumpId": 2, "frame": 3, "params": [0, 0, 0, None, lat0 + 5 * dn, lon0, 100], "type": "SimpleItem"},
        {"autoContinue": True, "command": 177, "doJumpId": 3, "frame": 2, "params": [1, -1, 0, 0, 0, 0, 0],
         "type": "SimpleItem"},
        {"autoContinue": True, "command": 20, "doJumpId": 4, "frame": 2, "params": [0, 0, 0, 0, 0, 0, 0],
         "type": "SimpleItem"},
    ]
    doc = {"fileType": "Plan", "geoFence": {"circles": [], "polygons": [], "version": 2},
           "groundStation": "QGroundControl", "version": 1, "rallyPoints": {"points": [], "version": 2},
           "mission": {"cruiseSpeed": 18, "firmwareType": 3, "hoverSpeed": 5, "items": items, "vehicleType": 1,
                       "plannedHomePosition": [lat0, lon0, 900], "version": 2}}
    p = tmp_path / "forever.plan"
    p.write_text(json.dumps(doc))
    sc = make_scenario(uav={"endurance_s": 900.0})
    rep = rehearse(p, sc, None, map_png=False)
    assert rep["status"] == "ok" and rep["end_reason"] == "energy reserve: returned home"
    assert rep["items_reached"] > 20  # it kept looping (1.6 km per loop, 4-5.6 km north of home) to the reserve
    assert 0.0 < rep["reserve_margin"] < 0.5


def test_a_rehearsal_that_flies_into_the_ground_exits_1(tmp_path, capsys):
    from cosim import cli

    d = json.loads((PLANS / "qgc/brasilia_amsl_jump.plan").read_text())
    it = d["mission"]["items"][1]
    it["Altitude"] = it["params"][6] = 1050  # AMSL, 50 m below home (1100 m): into the ground
    p = tmp_path / "low.plan"
    p.write_text(json.dumps(d))
    rc = cli.main(["rehearse", str(p), "--out", str(tmp_path / "out")])
    text = capsys.readouterr().out
    assert rc == 1 and "FAILED" in text and "sea impact" in text
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "failed"


def test_bad_wind_argument_is_one_line_exit_2(tmp_path, capsys):
    from cosim import cli

    rc = cli.main(["rehearse", str(PLANS / "wpl/cuenca_mavproxy.txt"), "--wind", "8", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("cosim: error: <scenario>: --wind:") or "--wind" in err
    assert len(err.splitlines()) == 1 and not (tmp_path / "o").exists()


def test_a_plan_without_targets_never_loads_opendrift(tmp_path):
    code = ("import sys, time; from cosim.rehearse import rehearse; t = time.perf_counter(); "
            f"r = rehearse({str(PLANS / 'qgc/colorado_terrain_frames.plan')!r}, None, None, map_png=False); "
            "print('opendrift' in sys.modules, r['status'], round(r['duration_s']), round(time.perf_counter() - t, 1))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                         env={**__import__("os").environ, "PYTHONPATH": str(Path(__file__).parent.parent)})
    loaded, status, duration_s, wall_s = out.stdout.split()
    assert loaded == "False" and status == "ok" and int(duration_s) > 400
    print(f"rehearsal of a {int(duration_s) / 60:.1f} min plan without targets: {wall_s} s wall")


def test_export_import_rehearse_round_trips_give_the_same_flight(drifted, tmp_path):
    # a rehearsal's mission.plan and mission.waypoints, rehearsed again, fly the same items: the same
    # probability of finding, the same duration
    sc, inst, dr = drifted
    e, n = dr.positions(0, 300.0)
    ce, cn = float(e.mean()), float(n.mean())
    plan = _plan(tmp_path / "p.plan", inst, (ce, cn - 1000.0), _lawnmower(ce, cn, 2), rtl=True)
    first = rehearse(plan, sc, tmp_path / "first", instance=inst, drift_result=dr, map_png=False)
    again = [rehearse(tmp_path / "first" / name, sc, None, instance=inst, drift_result=dr, map_png=False)
             for name in ("mission.plan", "mission.waypoints")]
    assert first["probability_of_finding"] > 0.05
    for rep in again:
        assert rep["probability_of_finding"] == pytest.approx(first["probability_of_finding"], abs=1e-6)
        assert rep["duration_s"] == pytest.approx(first["duration_s"], abs=0.5)
        assert rep["end_reason"] == first["end_reason"]


def test_cosim_plan_writes_the_whole_search_and_rehearsing_it_finds_what_it_promised(tmp_path, capsys):
    # `cosim plan` flies the search open loop (no finds) and writes it as one mission: takeoff, every leg,
    # RTL; rehearsing mission.plan and mission.waypoints with the same scenario and seed gives the planned
    # probability of success within a few points
    from cosim import cli
    from cosim.rehearse import plan_mission

    sc = make_scenario(uav={"endurance_s": 1800.0})
    rep = plan_mission(sc, tmp_path / "D", planner="spiral", map_png=False)
    assert rep["status"] == "ok" and rep["end_reason"] == "energy reserve: returned home"
    plan = json.loads((tmp_path / "D" / "mission.plan").read_text())["mission"]["items"]
    commands = [it["command"] for it in plan]
    assert commands[0] == 22 and commands[-1] == 20 and commands.count(16) == rep["search_legs"] > 10
    curve = list(csv.DictReader(open(tmp_path / "D" / "pos_curve.csv")))
    p = [float(r["probability_of_success"]) for r in curve]
    assert p == sorted(p) and p[-1] == pytest.approx(rep["planned_probability_of_success"], abs=1e-6)
    # the planned belief over time for GIS: unsearched it sums to 1; after search its final sum is 1 - POS
    import xarray as xr

    with xr.open_dataset(tmp_path / "D" / "probability.nc") as ds:
        unsearched = ds["probability_unsearched"].sum(dim=("lat", "lon"))
        assert np.allclose(unsearched.values, 1.0, atol=1e-6)
        left = float(ds["probability_total"].isel(time=-1).sum())
        assert left == pytest.approx(1.0 - rep["planned_probability_of_success"], abs=0.02)
    from cosim import scenario as _scenario

    planned = _scenario.load(str(tmp_path / "D" / "scenario.toml"))  # what was planned, read back
    assert planned.model_dump() == sc.model_dump()
    for name in ("mission.plan", "mission.waypoints"):
        flown = rehearse(tmp_path / "D" / name, planned, None, map_png=False)
        assert flown["status"] == "ok" and flown["end_reason"].endswith("returned home")
        # the leg the planned search was on when the reserve sent it home is cut short the same way here
        last = len(plan) - 2 + (1 if name.endswith(".waypoints") else 0)  # WPL numbers items from 1 (0: home)
        assert flown["position_items_not_reached"] in ([], [last])
        assert flown["probability_of_finding"] == pytest.approx(rep["planned_probability_of_success"], abs=0.03)
