"""Flight outcomes that cannot lie: the battery, the return home, the end of every flight, mode ownership.

Real JSBSim (and the point-mass model on the same tick), checked against the track and closed forms."""

from __future__ import annotations

import math
import re
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

from cosim import drift, loop
from cosim.autopilot import commander as cmd
from cosim.autopilot.navigator import LOITER_RADIUS_M
from cosim.flight import aircraft as ac
from cosim.flight import energy
from cosim.flight.flying import power_curve
from cosim.flight.jsbsim import JSBSimFlight, square_footprint
from cosim.flight.pointmass import PointMassFlight
from cosim.forcing import ConstantVector, ForcingSource, log_wind_factor
from cosim.geo import LocalFrame
from conftest import make_scenario
from planners.base import Waypoint

FRAME = LocalFrame(53.72, 7.19)
T0 = datetime(2024, 6, 1, 12, tzinfo=timezone.utc)
ROOT = Path(__file__).resolve().parent.parent
HOME_ACCEPT_M = LOITER_RADIUS_M + cmd.HOME_ACCEPT_MARGIN_M


def wind_at_100m(east_mps: float, north_mps: float) -> ForcingSource:
    k = float(log_wind_factor(100.0))
    return ForcingSource(ConstantVector(0.0, 0.0), ConstantVector(east_mps / k, north_mps / k))


def model(cls=JSBSimFlight, **kw):
    args = dict(frame=FRAME, start_time=T0, forcing=None, airspeed_mps=18.0, altitude_m=100.0, endurance_s=3600.0,
                footprint_fn=square_footprint(100.0), rng=np.random.default_rng(3))
    args.update(kw)
    return cls(**args)


def fly_to_end(m, max_frames=20_000):
    frames = [m.frame()]
    for _ in range(max_frames):
        f = m.step()
        if f is None:
            if m.exhausted:
                break
            continue  # mission complete: the model loiters on
        frames.append(f)
    return frames



# --- the battery -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [PointMassFlight, JSBSimFlight])
def test_an_empty_battery_stops_the_motor_and_the_flight_ends_ditched_with_exactly_zero(cls):
    m = model(cls)
    assert m.autopilot.params.set("COM_LOW_BAT_ACT", 0.0) is None  # fly until empty, as a GCS may set
    m.set_waypoints([Waypoint(0.0, 30_000.0)])
    fly_to_end(m, 100)
    m.energy_left_wh = 1.0  # 1 Wh left: about 12 s at cruise power
    frames = fly_to_end(m)
    assert m.exhausted and m.failure is not None
    assert m.failure.startswith("battery exhausted: ditched")
    assert m.energy_left_wh == 0.0
    assert all(f.energy_left_wh >= 0.0 for f in frames)
    # the ditching position is where the flight ended, and the end reason names its distance from home
    e, n = m.ditch_position
    km = float(re.search(r"ditched ([0-9.]+) km", m.failure).group(1))
    assert km == pytest.approx(math.hypot(e, n) / 1000.0, abs=0.051)
    # motor off, the aircraft glides: from 100 m at the trimmed L/D (about 10) it comes down 0.5-2 km further on
    t_empty = next(f.t_s for f in frames if f.energy_left_wh == 0.0)
    at_empty = next(f for f in frames if f.t_s >= t_empty)
    glide_m = math.hypot(e - at_empty.east_m, n - at_empty.north_m)
    ld = ac.trim_cruise(ac.new_fdm(), 18.0, 100.0, m.battery)["lift_drag"]
    assert 0.5 * ld * 100.0 < glide_m < 2.0 * ld * 100.0
    assert frames[-1].alt_m < 10.0


def test_a_run_that_empties_its_battery_says_failed_with_energy_that_adds_up(monkeypatch):
    real_init = PointMassFlight.__init__

    def no_failsafe(self, *a, **kw):
        real_init(self, *a, **kw)
        self.autopilot.params.set("COM_LOW_BAT_ACT", 0.0)
        self.energy_left_wh = 5.0

    monkeypatch.setattr(PointMassFlight, "__init__", no_failsafe)
    sc = make_scenario(targets={"distance_m": 2500, "spread_m": 300, "particles": 300},
                       uav={"endurance_s": 3600.0}, search={"planner": "spiral", "flight": "pointmass"})
    inst = drift.make_instance(sc, 0)
    cloud = drift.run_leeway(inst).blind()  # never found
    res = loop.run(sc, instance=inst, drift_result=cloud)
    s = res.summary()
    assert s["status"] == "failed" and s["failure"].startswith("battery exhausted: ditched")
    assert s["energy_left_wh"] == 0.0
    assert s["energy_used_wh"] + s["energy_left_wh"] == pytest.approx(s["energy_capacity_wh"], abs=1e-9)
    lat, lon = s["ditched_latlon"]
    e, n = inst.frame.to_local(lat, lon)
    assert math.hypot(e - res.track["east_m"][-1], n - res.track["north_m"][-1]) < 1.0


# --- the return home -------------------------------------------------------------------------------------


def test_return_plan_closed_forms_and_the_best_range_speed_rises_with_the_headwind():
    curve = power_curve(100.0, 1)
    assert curve.v_min_mps == 13.0 and curve.v_max_mps >= 19.0
    # calm: the best return is the floor (cruise): P/V rises with V above 13 m/s on this airframe
    calm = energy.plan_return(0, 9000, 0, 0, 0, 0, curve, 18.0)
    assert calm.airspeed_mps == 18.0 and calm.groundspeed_mps == pytest.approx(18.0)
    assert calm.energy_wh == pytest.approx(curve.power_at(18.0) * 9000 / 18.0 / 3600.0)
    speeds = []
    for head in (0.0, 5.0, 10.0, 14.0):
        r = energy.plan_return(0, 9000, 0, 0, 0, head, curve, 18.0)  # home is south, wind towards north
        assert r.headwind_mps == pytest.approx(head)
        # the chosen speed is the cheapest of every speed the curve offers (brute force)
        brute = min(curve.power_at(v) * 9000 / (v - head) / 3600.0 for v in np.arange(18.0, curve.v_max_mps + 0.01, 0.5)
                    if v - head >= energy.MIN_PROGRESS_MPS)
        assert r.energy_wh == pytest.approx(brute)
        speeds.append(r.airspeed_mps)
    assert speeds == sorted(speeds) and speeds[-1] > speeds[0]
    # a headwind the aircraft cannot beat by MIN_PROGRESS_MPS: no return
    r = energy.plan_return(0, 9000, 0, 0, 0, curve.v_max_mps - 1.0, curve, 18.0)
    assert not r.reachable and math.isinf(r.energy_wh)
    # a turbulence speed margin takes ground speed off, never adds it
    r1 = energy.plan_return(0, 9000, 0, 0, 0, 10.0, curve, 18.0, speed_margin_mps=2.0)
    assert r1.energy_wh > energy.plan_return(0, 9000, 0, 0, 0, 10.0, curve, 18.0).energy_wh
    # climbing back to the RTL altitude costs m g dh / eta
    r2 = energy.plan_return(0, 9000, 0, 0, 0, 0, curve, 18.0, alt_m=50.0, rtl_alt_m=100.0)
    assert r2.energy_wh - calm.energy_wh == pytest.approx(curve.mass_kg * 9.80665 * 50 / energy.THRUST_TO_BATTERY / 3600)


def test_windy_turbulent_energy_rtl_returns_within_the_acceptance_radius_with_energy_left():
    """The issue's case: 1 h battery, 12 m/s and moderate turbulence, a target never found."""
    sc = make_scenario(targets={"distance_m": 2500, "spread_m": 300, "particles": 300},
                       uav={"endurance_s": 3600.0},
                       forcing={"wind": "constant", "turbulence": "moderate",
                                "constant": {"wind_speed_mps": 12.0, "wind_from_deg": 180.0}},
                       search={"planner": "spiral", "flight": "jsbsim"})
    inst = drift.make_instance(sc, 1)
    cloud = drift.run_leeway(inst).blind()  # never found
    res = loop.run(sc, instance=inst, drift_result=cloud)
    s = res.summary()
    assert s["energy_used_wh"] + s["energy_left_wh"] == pytest.approx(s["energy_capacity_wh"], abs=1e-9)
    assert min(res.track["energy_left_wh"]) >= 0.0
    if "returned home" in s["end_reason"]:
        assert s["status"] == "ok"
        assert math.hypot(res.track["east_m"][-1], res.track["north_m"][-1]) <= HOME_ACCEPT_M
        assert s["energy_left_wh"] > 0.0
    else:  # the only other honest end here: the commander saw it could not get back
        assert s["status"] == "failed" and "cannot return home" in s["end_reason"]
    assert res.sim_time_s < 3 * 3600.0


def test_an_impossible_headwind_ends_at_once_with_its_reason():
    m = model(PointMassFlight, forcing=wind_at_100m(0.0, -25.0), start="takeoff")  # 25 m/s towards south
    m.set_waypoints([Waypoint(0.0, -5000.0)])  # downwind: home is soon out of reach
    frames = fly_to_end(m)
    assert m.exhausted and "cannot return home" in m.end_reason
    assert frames[-1].t_s < 600.0  # bounded simulated time, not a flight that drifts on
    assert m.energy_left_wh > 0.5 * m.battery.energy_wh


def test_every_flight_ends_a_loiter_forever_hits_the_time_limit():
    m = model(PointMassFlight, endurance_s=3600.0, max_flight_s=300.0)
    m.autopilot.params.set("COM_LOW_BAT_ACT", 0.0)
    m.set_waypoints([])  # circle where it is
    frames = fly_to_end(m)
    assert m.exhausted and m.failure.startswith("time limit")
    assert 300.0 <= frames[-1].t_s <= 301.0


def test_returned_home_only_within_the_acceptance_radius():
    c = cmd.Commander()
    ret = energy.ReturnPlan(1.0, 18.0, 18.0, 500.0, 0.0)
    assert c.request(cmd.RTL, "energy")
    c.failsafes(10.0, 0.0, 1600.0, (0.0, 0.0), None, 300.0, ret, 72.0, 0.15, HOME_ACCEPT_M)
    assert not c.ended  # RTL and a loiter centre are not enough: 1.6 km out is not home
    c.failsafes(11.0, 0.0, HOME_ACCEPT_M - 1.0, (0.0, 0.0), None, 300.0, ret, 72.0, 0.15, HOME_ACCEPT_M)
    assert c.end_reason == "energy reserve: returned home" and c.failure is None


# --- mode ownership ---------------------------------------------------------------------------------------


def test_only_the_commander_writes_the_mode():
    c = cmd.Commander()
    with pytest.raises(AttributeError):
        c.mode = cmd.RTL  # no setter: a mode is requested, never written
    # nothing in the package assigns a commander's mode or its private field outside commander.py
    for path in (ROOT / "cosim").rglob("*.py"):
        if path.name == "commander.py":
            continue
        text = path.read_text()
        assert not re.search(r"commander\.(_mode|mode)\s*=(?!=)", text), path
        assert "order_rtl" not in text, path


def test_failsafe_rtl_owns_the_aircraft_and_every_request_is_recorded_with_its_source():
    c = cmd.Commander()
    assert c.request(cmd.RTL, "energy")
    assert not c.request(cmd.AUTO, "mission") and not c.request(cmd.AUTO, "gcs")
    assert c.mode == cmd.RTL and c.rtl_reason == "energy reserve"
    assert [(r.source, r.accepted) for r in c.requests] == [("energy", True), ("mission", False), ("gcs", False)]
    assert "energy reserve failsafe owns the aircraft" in c.requests[-1].reason
    g = cmd.Commander()
    assert g.request(cmd.RTL, "gcs") and not g.request(cmd.AUTO, "mission") and g.request(cmd.AUTO, "gcs")
    with pytest.raises(ValueError, match="allowed"):
        g.request(cmd.RTL, "stranger")


def test_energy_rtl_passes_through_the_commander():
    m = model(PointMassFlight)
    m.set_waypoints([Waypoint(0.0, 8000.0)])
    fly_to_end(m, 200)
    m.energy_left_wh = m.battery.reserve_wh + 5.0
    m.step()
    assert m.mode == cmd.RTL
    assert [(r.mode, r.source, r.accepted) for r in m.autopilot.commander.requests if r.mode == cmd.RTL] == \
        [(cmd.RTL, "energy", True)]


def test_a_mission_rtl_item_and_a_ground_station_rtl_pass_through_the_commander():
    from cosim.mavlink.layer import MavlinkMissionLayer
    from pymavlink.dialects.v20 import common as M

    for source in ("rehearsal", "gcs"):
        m = model(PointMassFlight)
        layer = MavlinkMissionLayer(m, FRAME, (0.0, 0.0), area_half_size_m=30_000.0, start_time=T0)
        try:
            layer.set_waypoints([Waypoint(0.0, 6000.0)])
            for _ in range(120):
                layer.step()
            if source == "gcs":  # as a ground station's MAVLink command arrives through the vehicle
                msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0)
                msg._header = M.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
                layer.vehicle._handle(msg, None)
            else:
                layer.request_rtl("rehearsal", "mission RTL")
            layer.step()
        finally:
            layer.close()
        rtl = [r for r in m.autopilot.commander.requests if r.mode == cmd.RTL]
        assert [(r.source, r.accepted) for r in rtl] == [(source, True)]
        assert m.mode == cmd.RTL and layer.vehicle.mode == "RTL"


def test_a_ground_stations_command_ack_says_what_the_commander_decided():
    """A mode command is acknowledged only once the commander has decided: AUTO during an energy RTL (which
    owns the aircraft) is TEMPORARILY_REJECTED, not ACCEPTED; a LOITER before it is ACCEPTED."""
    from cosim.mavlink.layer import MavlinkMissionLayer
    from pymavlink.dialects.v20 import common as M

    m = model(PointMassFlight)
    layer = MavlinkMissionLayer(m, FRAME, (0.0, 0.0), area_half_size_m=30_000.0, start_time=T0)
    parser = M.MAVLink(None)
    acks = []
    send = layer.vehicle.send

    def spy(buf, addr, signed=None):
        acks.extend(x for x in parser.parse_buffer(buf) or []
                    if x.get_type() == "COMMAND_ACK" and x.target_system == 255)  # (not the layer's own GCS)
        send(buf, addr) if signed is None else send(buf, addr, signed=signed)

    layer.vehicle.send = spy

    def command(mode):
        msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                             {"AUTO": 10, "LOITER": 12}[mode], 0, 0, 0, 0, 0)
        msg._header = M.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
        layer.vehicle._handle(msg, None)

    try:
        layer.set_waypoints([Waypoint(0.0, 6000.0)])
        for _ in range(60):
            layer.step()
        command("LOITER")
        assert acks == []  # not before the commander decided (on the loop thread, between frames)
        layer.step()
        assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED] and m.mode == cmd.LOITER
        m.energy_left_wh = m.battery.reserve_wh + 1.0  # the reserve: the energy failsafe's RTL
        layer.step()
        assert m.mode == cmd.RTL
        command("AUTO")
        layer.step()
        assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED]
        assert m.mode == cmd.RTL and layer.vehicle.mode == "RTL"
        assert all(a.target_system == 255 and a.command == M.MAV_CMD_DO_SET_MODE for a in acks)
    finally:
        layer.close()


# --- TECS, determinism ------------------------------------------------------------------------------------


def test_kalman_and_truth_estimators_hold_the_same_speed_and_height():
    out = {}
    for est in ("truth", "kalman"):
        m = model(estimator=est, rng=np.random.default_rng(11))
        m.set_waypoints([Waypoint(0.0, 8000.0)])
        frames = [f for f in fly_to_end(m, 400) if f.t_s > 60.0]
        out[est] = (np.mean([f.airspeed_mps for f in frames]), np.mean([f.alt_m for f in frames]))
    assert out["kalman"][0] == pytest.approx(out["truth"][0], abs=0.1)
    assert out["kalman"][1] == pytest.approx(out["truth"][1], abs=0.3)
    assert out["truth"][0] == pytest.approx(18.0, abs=0.1) and out["truth"][1] == pytest.approx(100.0, abs=0.3)


def test_same_seed_same_track_through_the_mavlink_layer_and_the_direct_path_agrees():
    sc = make_scenario(targets={"distance_m": 2500, "spread_m": 300, "particles": 300},
                       uav={"endurance_s": 3600.0, "estimator": "kalman"},
                       forcing={"turbulence": "light"}, search={"planner": "spiral", "flight": "jsbsim"})
    inst = drift.make_instance(sc, 2)
    cloud = drift.run_leeway(inst).blind()  # never found
    a = loop.run(sc, instance=inst, drift_result=cloud, mavlink=True)
    b = loop.run(sc, instance=inst, drift_result=cloud, mavlink=True)
    for col in ("t_s", "east_m", "north_m", "alt_m", "energy_left_wh"):
        assert np.array_equal(a.track[col], b.track[col]), col
    assert a.summary()["end_reason"] == b.summary()["end_reason"]
    d = loop.run(sc, instance=inst, drift_result=cloud, mavlink=False)
    n = min(len(a.track["t_s"]), len(d.track["t_s"]), 2000)
    # the MAVLink mission carries waypoints as 1e-7 degree integers (1 cm): the tracks agree to a few metres
    gap = np.hypot(a.track["east_m"][:n] - d.track["east_m"][:n], a.track["north_m"][:n] - d.track["north_m"][:n])
    assert gap.max() < 5.0


def test_gliding_down_on_an_empty_battery_never_reports_mission_complete():
    m = model(PointMassFlight)
    m.autopilot.params.set("COM_LOW_BAT_ACT", 0.0)
    m.set_waypoints([Waypoint(0.0, 600.0)])  # the mission ends during the glide
    m.energy_left_wh = 0.3
    nones_while_gliding = 0
    for _ in range(4000):
        f = m.step()
        if f is None:
            if m.exhausted:
                break
            nones_while_gliding += m.gliding
    assert nones_while_gliding == 0
    assert m.failure.startswith("battery exhausted: ditched")


def test_a_ground_stations_loiter_holds_against_a_replan():
    m = model(PointMassFlight)
    m.set_waypoints([Waypoint(0.0, 6000.0)])
    fly_to_end(m, 40)
    assert m.request_mode(cmd.LOITER, "gcs")
    m.set_waypoints([Waypoint(3000.0, 6000.0)])  # the planner's next plan
    assert m.mode == cmd.LOITER
    assert [(r.mode, r.source, r.accepted) for r in m.autopilot.commander.requests[-2:]] == \
        [(cmd.LOITER, "gcs", True), (cmd.AUTO, "mission", False)]
    frames = [m.step() for _ in range(20)]
    assert all(f is not None for f in frames)  # it circles on; no "mission complete" for a refused mission
    assert m.request_mode(cmd.AUTO, "gcs")


@pytest.mark.parametrize("hours", [1, 2, 5])
def test_every_battery_variant_flies_and_plans_its_return(hours):
    curve = power_curve(100.0, hours)
    assert curve.v_min_mps <= 18.0 <= curve.v_max_mps
    m = model(PointMassFlight, endurance_s=hours * 3600.0)
    m.set_waypoints([Waypoint(0.0, 3000.0)])
    fly_to_end(m, 60)
    assert m.return_plan.reachable and m.return_plan.airspeed_mps >= 18.0


@pytest.mark.slow
@pytest.mark.parametrize("k", range(8))
def test_soak_cases_end_honestly(k):
    """Eight of benchmarks/soak_outcomes.py's seeded windy, turbulent runs (the script runs 100)."""
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import soak_outcomes

    res = soak_outcomes.fly(soak_outcomes.case(k), particles=300)
    assert soak_outcomes.check(res) == []


def test_flown_plan_keeps_the_takeoff_when_a_replan_comes_before_the_first_waypoint():
    from cosim.mavlink.layer import MavlinkMissionLayer

    m = model(PointMassFlight, start="takeoff")
    layer = MavlinkMissionLayer(m, FRAME, (0.0, 0.0), area_half_size_m=30_000.0, start_time=T0)
    try:
        layer.set_waypoints([Waypoint(0.0, 4000.0)])
        for _ in range(20):  # 10 s: still climbing out
            layer.step()
        layer.set_waypoints([Waypoint(2000.0, 4000.0)])  # a replan before the first waypoint
        for _ in range(1200):
            if layer.step() is None and m.exhausted:
                break
    finally:
        layer.close()
    flown = layer.log.flown_items()
    assert flown[0].command == 22  # NAV_TAKEOFF, then what the replan flew
    assert any(it.command == 16 for it in flown[1:])
