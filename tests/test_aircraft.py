"""The JSBSim model sar_uav against closed forms and published bounds of its class (aircraft/README.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.flight import aircraft as ac

FT = ac.FT
KG_M3_PER_SLUG_FT3 = 515.378818


@pytest.fixture(scope="module")
def cruise():
    fdm = ac.new_fdm()
    return fdm, ac.trim_cruise(fdm, 18.0, 100.0, ac.BATTERIES[2])


def test_loads_and_refuses_unknown_properties(tmp_path):
    fdm = ac.new_fdm()
    assert ac.get(fdm, ac.WEIGHT_LBS) > 0
    with pytest.raises(ac.AircraftError, match="ic/h-sl-meters"):
        ac.put(fdm, "ic/h-sl-meters", 100.0)  # JSBSim would create it and ignore it
    with pytest.raises(ac.AircraftError, match="does not exist"):
        ac.get(fdm, "aero/alpha-degs")
    with pytest.raises(ac.AircraftError, match="could not load"):
        ac.new_fdm(root=tmp_path)


def test_trim_at_cruise(cruise):
    _, trim = cruise
    assert 1.0 <= trim["alpha_deg"] <= 7.0
    assert 0.2 <= trim["throttle"] <= 0.9
    assert abs(trim["mass_kg"] - (ac.EMPTY_MASS_KG + ac.BATTERIES[2].mass_kg)) < 1e-6
    # level flight: thrust balances drag, so L/D = W/T
    weight_n = trim["mass_kg"] * ac.G0
    assert trim["lift_drag"] == pytest.approx(weight_n / trim["thrust_n"], rel=0.02)
    # propeller efficiency T V / P_shaft of a small UAV propeller: 0.6..0.85
    assert 0.6 <= trim["thrust_n"] * 18.0 / trim["shaft_power_w"] <= 0.85
    assert trim["electrical_power_w"] == pytest.approx(
        trim["shaft_power_w"] / ac.DRIVE_EFFICIENCY + ac.AVIONICS_W, rel=1e-3)


def test_lift_drag_near_cruise(cruise):
    assert 9.0 <= cruise[1]["lift_drag"] <= 13.0


def test_turn_radius_at_30_deg_bank():
    fdm = ac.new_fdm()
    ac.trim_cruise(fdm, 18.0, 100.0, ac.BATTERIES[2], bank_deg=30.0)
    # fly a third of a circle, fit a circle to the track (WGS84 radii of curvature at the equator)
    lat, lon = [], []
    for i in range(120 * 20):
        fdm.run()
        if i % 12 == 0:
            lat.append(ac.get(fdm, "position/lat-geod-rad"))
            lon.append(ac.get(fdm, "position/long-gc-rad"))
    north = (np.array(lat) - lat[0]) * 6335439.0
    east = (np.array(lon) - lon[0]) * 6378137.0
    a = np.c_[2 * east, 2 * north, np.ones_like(east)]
    ce, cn, c = np.linalg.lstsq(a, east**2 + north**2, rcond=None)[0]
    radius = math.sqrt(c + ce**2 + cn**2)
    expected = 18.0**2 / (ac.G0 * math.tan(math.radians(30.0)))  # 57.2 m
    assert radius == pytest.approx(expected, rel=0.05)
    assert abs(ac.get(fdm, "attitude/phi-deg") - 30.0) < 2.0
    assert abs(ac.get(fdm, "position/h-sl-ft") * FT - 100.0) < 2.0


def _cl_cd(fdm, alpha_deg):
    ac.put(fdm, "ic/alpha-deg", alpha_deg)
    fdm.run_ic()
    qs = ac.get(fdm, "aero/qbar-psf") * ac.get(fdm, "metrics/Sw-sqft")
    return ac.get(fdm, ac.LIFT_LBS) / qs, ac.get(fdm, ac.DRAG_LBS) / qs


def test_stall_speed_from_cl_max():
    fdm = ac.new_fdm()
    ac.put(fdm, ac.BATTERY_WEIGHT_LBS, ac.BATTERIES[2].mass_kg * ac.LB_PER_KG)
    ac.put(fdm, ac.IC_ALT_FT, 100.0 / FT)
    ac.put(fdm, ac.IC_VT_FPS, 18.0 / FT)
    alphas = np.arange(0.0, 20.01, 0.5)
    cl = np.array([_cl_cd(fdm, a)[0] for a in alphas])
    cl_max, alpha_max = cl.max(), alphas[cl.argmax()]
    assert 13.0 <= alpha_max <= 15.0
    assert cl[alphas == 17.0][0] < cl_max - 0.15  # lift falls past the stall
    rho = ac.get(fdm, "atmosphere/rho-slugs_ft3") * KG_M3_PER_SLUG_FT3
    weight_n = ac.get(fdm, ac.WEIGHT_LBS) * ac.N_PER_LBF
    v_stall = math.sqrt(2 * weight_n / (rho * ac.WING_AREA_M2 * cl_max))
    assert 10.0 <= v_stall <= 14.0
    # trim holds down to just above it and no lower
    ac.trim_cruise(ac.new_fdm(), v_stall + 0.3, 100.0, ac.BATTERIES[2])
    with pytest.raises(ac.AircraftError, match="trim failed"):
        ac.trim_cruise(ac.new_fdm(), v_stall - 0.5, 100.0, ac.BATTERIES[2])


def test_glide_sink_rate_matches_lift_drag():
    fdm = ac.new_fdm()
    trim = ac.trim_cruise(fdm, 18.0, 400.0, ac.BATTERIES[2])
    ac.put(fdm, ac.THROTTLE_CMD, 0.0)  # elevator held at its trim: the glide keeps the cruise alpha
    t, h, v = [], [], []
    for i in range(120 * 150):
        fdm.run()
        if i % 120 == 0:
            t.append(ac.get(fdm, "simulation/sim-time-sec"))
            h.append(ac.get(fdm, "position/h-sl-ft") * FT)
            v.append(ac.get(fdm, ac.VT_FPS) * FT)
    assert ac.get(fdm, ac.THRUST_LBS) == 0.0
    k = len(t) - 60  # the last minute, after the phugoid has settled
    sink = (h[k] - h[-1]) / (t[-1] - t[k])
    airspeed = float(np.mean(v[k:]))
    assert sink == pytest.approx(airspeed / trim["lift_drag"], rel=0.25)


@pytest.mark.parametrize("hours", [1, 2, 5])
def test_battery_variant_endurance(hours):
    battery = ac.BATTERIES[hours]
    trim = ac.trim_cruise(ac.new_fdm(), 18.0, 100.0, battery)
    endurance_h = battery.endurance_s(trim["electrical_power_w"]) / 3600.0
    assert endurance_h == pytest.approx(hours, rel=0.10)
    assert battery.energy_wh < battery.capacity_wh
    assert battery.capacity_wh == pytest.approx(battery.mass_kg * battery.specific_energy_wh_kg)
    assert 150.0 <= battery.specific_energy_wh_kg <= 400.0  # published pack-level range, Li-ion to Si-anode
    assert 5.0 <= trim["mass_kg"] <= 15.0


def test_battery_masses_grow_with_endurance():
    masses = [ac.EMPTY_MASS_KG + ac.BATTERIES[h].mass_kg for h in (1, 2, 5)]
    assert masses == sorted(masses)
    assert 9.0 <= masses[1] <= 11.0  # the 2 h variant is the paper's 10 kg class


def test_battery_for_endurance_picks_nearest_not_shorter():
    assert ac.battery_for_endurance(1800) is ac.BATTERIES[1]
    assert ac.battery_for_endurance(3600) is ac.BATTERIES[1]
    assert ac.battery_for_endurance(3601) is ac.BATTERIES[2]
    assert ac.battery_for_endurance(5 * 3600) is ac.BATTERIES[5]
    with pytest.raises(ValueError, match=r"1 h \(3600 s\), 2 h \(7200 s\), 5 h \(18000 s\)"):
        ac.battery_for_endurance(5 * 3600 + 1)
    with pytest.raises(ValueError, match="positive"):
        ac.battery_for_endurance(0)


def test_forced_dive_hits_the_sea():
    fdm = ac.new_fdm()
    ac.trim_cruise(fdm, 18.0, 100.0, ac.BATTERIES[2])
    assert not ac.touching_sea(fdm)
    ac.put(fdm, ac.ELEVATOR_CMD, 0.3)
    ac.put(fdm, ac.THROTTLE_CMD, 1.0)
    for _ in range(120 * 30):
        fdm.run()
        if ac.touching_sea(fdm):
            break
    assert ac.touching_sea(fdm)
    wet = [ac.get(fdm, p) > 0.5 for p in ac.CONTACT_WOW]
    assert any(wet) or ac.get(fdm, ac.H_AGL_FT) <= 0.0
    assert ac.get(fdm, "simulation/sim-time-sec") < 30.0
