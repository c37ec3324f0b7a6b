"""The flying models (JSBSim 6-DOF and point-mass) through the autopilot, against closed forms."""

from __future__ import annotations

import math
from datetime import datetime, timedelta, timezone

import numpy as np
import pytest

from cosim.flight import aircraft as ac
from cosim.flight.jsbsim import JSBSimFlight, square_footprint
from cosim.flight.pointmass import PointMassFlight
from cosim.forcing import ConstantVector, ForcingSource, log_wind_factor
from cosim.geo import LocalFrame
from planners.base import Waypoint

FRAME = LocalFrame(53.72, 7.19)
T0 = datetime(2024, 6, 1, 12, tzinfo=timezone.utc)
V = 18.0
H = 100.0


def wind_at_100m(east_mps: float, north_mps: float) -> ForcingSource:
    """A constant wind whose value at 100 m (after the log law) is (east, north)."""
    k = float(log_wind_factor(H))
    return ForcingSource(ConstantVector(0.0, 0.0), ConstantVector(east_mps / k, north_mps / k))


def fly(model, seconds: float) -> list:
    frames = []
    for _ in range(int(seconds * 2)):
        f = model.step()
        if f is None:
            break
        frames.append(f)
    return frames


def jsb(**kw):
    args = dict(frame=FRAME, start_time=T0, forcing=None, airspeed_mps=V, altitude_m=H, endurance_s=7200.0,
                footprint_fn=square_footprint(100.0), rng=np.random.default_rng(7))
    args.update(kw)
    return JSBSimFlight(**args)


def circle_radius(e, n) -> float:
    a = np.c_[2 * e, 2 * n, np.ones_like(e)]
    c = np.linalg.lstsq(a, e ** 2 + n ** 2, rcond=None)[0]
    return float(math.sqrt(c[2] + c[0] ** 2 + c[1] ** 2))


def test_coordinated_turn_at_30_deg_has_the_closed_form_radius():
    m = jsb()
    m.set_waypoints([Waypoint(0.0, 50_000.0)])
    m.roll_override_rad = math.radians(30.0)
    frames = fly(m, 80.0)[40:]  # after 20 s of roll-in and settling: ~2 turns
    e = np.array([f.east_m for f in frames])
    n = np.array([f.north_m for f in frames])
    vg = np.mean([f.groundspeed_mps for f in frames])
    bank = np.mean([f.roll_rad for f in frames])
    assert bank == pytest.approx(math.radians(30.0), abs=math.radians(0.5))
    r_closed = vg ** 2 / (ac.G0 * math.tan(math.radians(30.0)))
    assert circle_radius(e, n) == pytest.approx(r_closed, rel=0.05)
    assert max(abs(f.alt_m - H) for f in frames) < 5.0


def test_straight_leg_in_10_mps_crosswind_with_light_turbulence_holds_track_and_height():
    m = jsb(forcing=wind_at_100m(10.0, 0.0), turbulence="light")  # wind towards east, track north
    m.set_waypoints([Waypoint(0.0, 4000.0)])
    frames = [f for f in fly(m, 200.0) if f.t_s > 20.0]  # after capture
    assert len(frames) > 300
    xtrack = np.array([f.east_m for f in frames])
    assert math.sqrt(np.mean(xtrack ** 2)) < 10.0
    assert max(abs(f.alt_m - H) for f in frames) <= 5.0
    # ground speed along the track from the wind triangle
    vg = np.mean([f.groundspeed_mps for f in frames])
    assert vg == pytest.approx(math.sqrt(V ** 2 - 10.0 ** 2), abs=1.0)


def test_strong_crosswind_12_mps_is_held():
    m = jsb(forcing=wind_at_100m(-12.0, 0.0))
    m.set_waypoints([Waypoint(0.0, 3000.0)])
    frames = [f for f in fly(m, 150.0) if f.t_s > 20.0]
    assert max(abs(f.east_m) for f in frames) < 10.0


def test_endurance_at_cruise_matches_the_battery_prediction():
    """Loiter a wide circle over home (bank ~5 deg, near-cruise power) until the energy failsafe."""
    b = ac.battery_for_endurance(3600.0)
    m = jsb(endurance_s=3600.0, loiter_radius_m=400.0)
    m.set_waypoints([Waypoint(0.0, 0.0, loiter_s=1e9)])
    t_rtl = None
    while True:
        f = m.step()
        if f is None:
            break
        if t_rtl is None and f.mode == "RTL":
            t_rtl = f.t_s
    assert m.exhausted and m.failure is None
    assert m.end_reason == "energy reserve: returned home"
    t_rtl = m.t_s if t_rtl is None else t_rtl  # already over home: RTL and arrival in the same tick
    print(f"time to reserve {t_rtl:.0f} s, predicted {b.endurance_h * 3600:.0f} s")
    assert t_rtl == pytest.approx(b.endurance_h * 3600.0, rel=0.10)
    # what the pack gives at the power actually drawn: the failsafe fires at reserve + margin x E_home
    assert m.energy_left_wh >= b.reserve_wh


def test_battery_limited_search_returns_home_with_the_reserve():
    b = ac.battery_for_endurance(3600.0)
    m = jsb(endurance_s=3600.0)
    m.energy_left_wh = b.reserve_wh + 45.0  # most of the pack already spent: ~9 min of flying left
    legs = [Waypoint(e, n) for e, n in ((0, 3000), (300, 3000), (300, 6000), (600, 6000), (600, 9000))]
    m.set_waypoints(legs)
    frames = fly(m, 3600.0)
    assert m.exhausted and m.failure is None
    assert m.end_reason == "energy reserve: returned home"
    assert any(f.mode == "RTL" for f in frames)
    last = frames[-1]
    assert math.hypot(last.east_m, last.north_m) < 2 * 80.0  # circling home
    assert m.energy_left_wh >= b.reserve_wh
    assert m.step() is None  # stays ended
    m.set_waypoints(legs)  # RTL ignores new missions
    assert m.step() is None


def test_leaving_the_area_triggers_rtl():
    m = jsb(area_half_size_m=500.0)
    m.set_waypoints([Waypoint(0.0, 3000.0)])
    frames = fly(m, 120.0)
    assert any(f.mode == "RTL" for f in frames)
    assert max(f.north_m for f in frames) < 800.0


def test_forced_dive_into_the_sea_ends_with_failure_not_exception():
    m = jsb()
    m.set_waypoints([Waypoint(0.0, 5000.0)])
    fly(m, 2.0)
    ac.put(m.fdm, "ap/enabled", 0.0)  # hand the surfaces back and push
    ac.put(m.fdm, ac.ELEVATOR_CMD, 0.3)
    frames = fly(m, 60.0)
    assert m.failure == "sea impact"
    assert m.exhausted and m.step() is None
    assert frames and frames[-1].alt_m < 30.0


def test_mission_complete_returns_none_once_then_loiters():
    m = jsb()
    m.set_waypoints([Waypoint(0.0, 400.0)])
    frames = fly(m, 60.0)
    assert sum(f.reached for f in frames) == 1
    assert m.step() is not None  # no new waypoints: circles the last one
    more = fly(m, 60.0)
    assert len(more) == 120 and all(f.mode == "LOITER" for f in more)
    assert max(math.hypot(f.east_m, f.north_m - 400.0) for f in more[40:]) < 80.0 * 1.3


def test_same_seed_same_track_bit_identical():
    runs = []
    for _ in range(2):
        m = jsb(forcing=wind_at_100m(6.0, -3.0), turbulence="moderate", rng=np.random.default_rng(42))
        m.set_waypoints([Waypoint(500.0, 1500.0), Waypoint(-500.0, 2000.0)])
        runs.append(fly(m, 90.0))
    assert len(runs[0]) == len(runs[1]) > 100
    assert runs[0] == runs[1]
    m = jsb(forcing=wind_at_100m(6.0, -3.0), turbulence="moderate", rng=np.random.default_rng(43))
    m.set_waypoints([Waypoint(500.0, 1500.0), Waypoint(-500.0, 2000.0)])
    assert fly(m, 90.0) != runs[0]  # the seed matters


def test_pointmass_and_jsbsim_agree_on_a_long_straight_leg():
    wind = wind_at_100m(5.0, 3.0)
    wps = [Waypoint(0.0, 6000.0)]
    out = []
    for cls in (JSBSimFlight, PointMassFlight):
        m = cls(FRAME, T0, wind, V, H, 7200.0, square_footprint(100.0), np.random.default_rng(1))
        m.set_waypoints(wps)
        out.append(fly(m, 300.0))
    j, p = out
    n = min(len(j), len(p))
    d_along = abs(j[n - 1].north_m - p[n - 1].north_m)
    dist_km = j[n - 1].north_m / 1000.0
    assert dist_km > 4.0
    assert d_along / dist_km < 3.0  # metres per kilometre
    assert max(abs(a.east_m - b.east_m) for a, b in zip(j[40:n], p[40:n])) < 3.0


def test_pointmass_turns_and_runs_out_of_energy():
    m = PointMassFlight(FRAME, T0, None, V, H, 3600.0, square_footprint(100.0), np.random.default_rng(1))
    m.set_waypoints([Waypoint(0.0, 50_000.0)])
    m.roll_override_rad = math.radians(30.0)
    frames = fly(m, 80.0)[40:]
    r = circle_radius(np.array([f.east_m for f in frames]), np.array([f.north_m for f in frames]))
    assert r == pytest.approx(V ** 2 / (ac.G0 * math.tan(math.radians(30.0))), rel=0.01)
    m.roll_override_rad = None
    b = m.battery
    m.energy_left_wh = b.reserve_wh + 20.0
    fly(m, 3600.0)
    assert m.end_reason == "energy reserve: returned home" and m.energy_left_wh >= b.reserve_wh


def test_bad_arguments_name_the_allowed_values():
    with pytest.raises(ValueError, match="allowed: off, light, moderate, severe"):
        jsb(turbulence="strong")
    with pytest.raises(ValueError, match="must divide"):
        jsb(guidance_hz=50)
    with pytest.raises(ValueError, match="allowed: air"):
        jsb(start="runway")


def test_flies_on_the_kalman_estimate_and_turbulence_levels_differ():
    def leg(**kw):
        m = jsb(forcing=wind_at_100m(10.0, 0.0), **kw)
        m.set_waypoints([Waypoint(0.0, 3000.0)])
        fr = [f for f in fly(m, 150.0) if f.t_s > 20.0]
        return (math.sqrt(np.mean([f.east_m ** 2 for f in fr])),
                math.sqrt(np.mean([(f.alt_m - H) ** 2 for f in fr])))

    xt, _ = leg(turbulence="light", estimator="kalman")
    assert xt < 10.0
    _, h_light = leg(turbulence="light")
    _, h_severe = leg(turbulence="severe")
    assert h_severe > 1.5 * h_light


def jagged_cell_path(n_cells: int = 16, cell_m: float = 100.0) -> list[Waypoint]:
    """A branch-and-bound-like cell path: 100 m steps north, east, north, west, ... (90 deg turns every leg,
    and every second pair a reversal of the east-west direction)."""
    wps, e, n, east = [], 0.0, 300.0, 1.0
    for k in range(n_cells):
        if k % 2 == 0:
            n += cell_m
        else:
            e += east * cell_m
            east = -east if k % 4 == 3 else east
        wps.append(Waypoint(e, n))
    return wps


@pytest.mark.parametrize("wind", [(0.0, 0.0), (8.0, 0.0)])
def test_jagged_cell_path_keeps_the_bank_limit_and_passes_every_waypoint(wind):
    bank_max = 40.0
    wps = jagged_cell_path()
    m = jsb(forcing=wind_at_100m(*wind), turbulence="light", bank_max_deg=bank_max, estimator="kalman")
    m.set_waypoints(wps)
    frames = fly(m, 300.0)
    assert m.waypoints_left == 0 and sum(f.reached for f in frames) == len(wps)
    roll_max = max(abs(math.degrees(f.roll_rad)) for f in frames)
    print(f"wind {wind}: max |roll| {roll_max:.1f} deg (limit {bank_max:g})")
    assert roll_max <= bank_max + 3.0
    # every waypoint is passed near, not skipped: within the 90 deg acceptance radius min(90 m, L1 ~ 64 m)
    e = np.array([f.east_m for f in frames])
    n = np.array([f.north_m for f in frames])
    miss = [float(np.min(np.hypot(e - w.east_m, n - w.north_m))) for w in wps]
    assert max(miss) < 70.0
    assert max(abs(f.alt_m - H) for f in frames) < 8.0


def test_kalman_estimate_against_truth_on_a_straight_flight():
    """2 min straight in wind and light turbulence on the IMU + GPS + baro filter."""
    m = jsb(forcing=wind_at_100m(6.0, -4.0), turbulence="light", estimator="kalman")
    m.set_waypoints([Waypoint(0.0, 5000.0)])
    err, xt = [], []
    for _ in range(240):
        f = m.step()
        assert f is not None
        est, true = m.estimate, m._state
        if f.t_s > 5.0:  # the filter has converged from its first fix
            err.append((est.east_m - true.east_m, est.north_m - true.north_m, est.alt_m - true.alt_m))
        if f.t_s > 20.0:
            xt.append(f.east_m)
    e = np.array(err)
    rms_h = math.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))
    rms_v = math.sqrt(np.mean(e[:, 2] ** 2))
    xt_rms = math.sqrt(np.mean(np.square(xt)))
    print(f"kalman: horizontal position error RMS {rms_h:.2f} m, height {rms_v:.2f} m, cross-track {xt_rms:.2f} m")
    assert rms_h < 3.0 and rms_v < 2.0
    assert xt_rms < 10.0 and max(abs(v) for v in xt) < 10.0


def test_truth_estimator_passes_the_state_through_exactly():
    m = jsb(estimator="truth")
    m.compiled_tick = False  # the Python estimator object's pass-through (the compiled tick's: below)
    m.set_waypoints([Waypoint(300.0, 2000.0)])
    pairs = []
    inner = m.estimator.update

    def spy(true, imu):
        out = inner(true, imu)
        pairs.append((true, out))
        return out

    m.estimator.update = spy
    fly(m, 10.0)
    assert len(pairs) == 10 * m.guidance_hz and all(out is true for true, out in pairs)
    assert m.estimate == pairs[-1][0]
    c = jsb(estimator="truth")
    c.set_waypoints([Waypoint(300.0, 2000.0)])
    fly(c, 10.0)
    assert c.steady_ticks > 0 and c.estimate == pairs[-1][0]  # the compiled tick flew on the same true state


@pytest.mark.parametrize("cls", [JSBSimFlight, PointMassFlight])
def test_takeoff_climbs_to_search_altitude_without_touching_the_sea(cls):
    from cosim.autopilot.guidance import TecsParams
    from cosim.flight.jsbsim import LAUNCH_HEIGHT_M

    m = cls(FRAME, T0, wind_at_100m(5.0, 2.0), V, H, 7200.0, square_footprint(100.0), np.random.default_rng(5),
            start="takeoff", home=(200.0, -100.0), start_heading_deg=10.0)
    m.set_waypoints([Waypoint(200.0, 3000.0)])
    f0 = m.frame()
    assert f0.mode == "TAKEOFF" and f0.alt_m == pytest.approx(LAUNCH_HEIGHT_M, abs=0.2)
    assert (f0.east_m, f0.north_m) == pytest.approx((200.0, -100.0), abs=0.5)
    frames = fly(m, 120.0)
    assert m.failure is None and len(frames) == 240
    climb = [f for f in frames if f.mode == "TAKEOFF"]
    assert climb and all(f.mode != "TAKEOFF" for f in frames[len(climb):])
    t_climb = climb[-1].t_s
    expect = (H - LAUNCH_HEIGHT_M) / TecsParams().climb_max_mps
    print(f"{cls.name}: takeoff to {H:g} m in {t_climb:.1f} s (climb-limit time {expect:.1f} s)")
    assert 0.8 * (H - 5.0 - LAUNCH_HEIGHT_M) / TecsParams().climb_max_mps < t_climb < expect + 15.0
    assert min(f.alt_m for f in frames) > 0.8 * LAUNCH_HEIGHT_M
    assert frames[len(climb)].mode == "AUTO" and abs(frames[-1].alt_m - H) < 5.0
    # the climb at full throttle costs more than cruising for as long
    used = f0.energy_left_wh - climb[-1].energy_left_wh
    assert used > 1.5 * m.cruise_power_w * (climb[-1].t_s - f0.t_s) / 3600.0


def test_altitude_step_of_30_m_is_flown_smoothly_within_the_climb_limit():
    m = jsb()
    m.set_waypoints([Waypoint(0.0, 600.0), Waypoint(0.0, 5000.0, alt_m=H + 30.0)])
    frames = fly(m, 90.0)
    assert m.autopilot.alt_shaper.solves == 1
    h = np.array([f.alt_m for f in frames])
    rate = np.diff(h) * 2.0
    assert rate.max() < m.autopilot.tecs_params.climb_max_mps + 0.3
    assert abs(h[-1] - (H + 30.0)) < 2.0 and h.max() < H + 32.0


def test_new_tecs_parameters_reach_the_compiled_step_and_the_altitude_shaper():
    from dataclasses import replace

    m = jsb()
    slow = replace(m.autopilot.tecs_params, climb_max_mps=1.0)
    m.autopilot.tecs_params = slow  # after construction: must not leave the old climb limit behind
    m.set_waypoints([Waypoint(0.0, 600.0), Waypoint(0.0, 5000.0, alt_m=H + 30.0)])
    frames = fly(m, 60.0)
    rate = np.diff([f.alt_m for f in frames]) * 2.0
    assert rate.max() < slow.climb_max_mps + 0.3  # the default limit (2.5 m/s) would climb at about 2 m/s
    assert rate.max() > 0.5 * slow.climb_max_mps


@pytest.mark.parametrize("wind10_mps, from_deg, turbulence, seed", [
    (11.0, 180.0, "severe", 44), (13.7, 135.0, "light", 83), (14.0, 270.0, "moderate", 7)])
def test_a_launch_faces_into_the_wind_and_climbs_out_in_a_strong_wind(wind10_mps, from_deg, turbulence, seed):
    """A catapult launch faces into the wind, whichever way it blows, and climbs out without touching the
    sea. The first two are soak cases (benchmarks/soak_outcomes.py, runs 44 and 83) whose launch, fixed
    facing north, stalled into the sea in the climb-out downwind within a minute."""
    from cosim.flight.flying import LAUNCH_AIRSPEED_MPS

    rad = math.radians(from_deg)
    wind = ForcingSource(ConstantVector(0.0, 0.0), ConstantVector(-wind10_mps * math.sin(rad),
                                                                   -wind10_mps * math.cos(rad)))
    m = JSBSimFlight(FRAME, T0, wind, V, H, 3600.0, square_footprint(100.0), np.random.default_rng([seed, 1]),
                     start="takeoff", turbulence=turbulence)
    assert abs(math.remainder(m.start_heading_deg - from_deg, 360.0)) < 0.5
    assert abs(math.remainder(math.degrees(m.frame().heading_rad) - from_deg, 360.0)) < 3.0
    # released at the launch airspeed through the air (the first track row said the ground speed, 5 m/s)
    assert m.frame().airspeed_mps == pytest.approx(LAUNCH_AIRSPEED_MPS, abs=0.05)
    m.set_waypoints([Waypoint(0.0, 10000.0)])
    frames = fly(m, 60.0)
    assert m.failure is None and len(frames) == 120
    assert frames[-1].alt_m > H - 15.0


def test_calm_air_and_an_air_start_keep_the_default_heading():
    calm = JSBSimFlight(FRAME, T0, wind_at_100m(0.3, 0.2), V, H, 3600.0, square_footprint(100.0),
                        np.random.default_rng(2), start="takeoff")
    air = JSBSimFlight(FRAME, T0, wind_at_100m(0.0, 14.0), V, H, 3600.0, square_footprint(100.0),
                       np.random.default_rng(2))
    assert calm.start_heading_deg == 0.0 and air.start_heading_deg == 0.0


def _eventful_flight(cls, compiled: bool, estimator: str, start: str = "air"):
    """Legs with turns and a pass-through, the end of the mission (LOITER), an energy RTL and the return home,
    in wind and turbulence (from the air, or a catapult launch and climb-out); returns every frame and the
    model."""
    kw = dict(forcing=wind_at_100m(7.0, -4.0), turbulence="moderate" if cls is JSBSimFlight else "off",
              rng=np.random.default_rng(11), estimator=estimator, endurance_s=3600.0, area_half_size_m=20_000.0,
              start=start)
    m = jsb(**kw) if cls is JSBSimFlight else PointMassFlight(FRAME, T0, footprint_fn=square_footprint(100.0),
                                                              airspeed_mps=V, altitude_m=H, **kw)
    m.compiled_tick = compiled
    m.set_waypoints([Waypoint(0.0, 2500.0), Waypoint(0.0, 3000.0), Waypoint(1500.0, 3500.0),
                     Waypoint(1500.0, 1000.0), Waypoint(-800.0, 1200.0)])
    frames = []
    while m.t_s < 1800.0 and not m.exhausted:
        f = m.step()
        if f is not None:
            frames.append(f)
        if m.t_s > 600.0 and m.energy_left_wh > m.battery.reserve_wh + 60.0:
            m.energy_left_wh = m.battery.reserve_wh + 60.0  # the reserve is near: the energy RTL follows
    return frames, m


@pytest.mark.parametrize("cls,estimator,start", [(JSBSimFlight, "kalman", "air"), (JSBSimFlight, "truth", "air"),
                                                 (PointMassFlight, "kalman", "air"),
                                                 (JSBSimFlight, "kalman", "takeoff")])
def test_the_compiled_tick_flies_the_python_ticks_flight_bit_for_bit(cls, estimator, start):
    """The compiled tick (cosim.autopilot.step) decides nothing: with it and without it, the same seeded flight
    through waypoint passes, the mission's end, an energy RTL and home gives the same frames to the last bit,
    and the compiled step flies most of the ticks."""
    python, m_py = _eventful_flight(cls, False, estimator, start)
    compiled, m_c = _eventful_flight(cls, True, estimator, start)
    assert m_py.steady_ticks == 0
    assert m_c.end_reason == m_py.end_reason == "energy reserve: returned home"
    assert {f.mode for f in compiled} >= {"AUTO", "LOITER", "RTL"} | ({"TAKEOFF"} if start == "takeoff" else set())
    assert sum(f.reached for f in compiled) == 5
    assert len(compiled) == len(python) > 1000
    assert compiled == python
    assert m_c.energy_left_wh == m_py.energy_left_wh and m_c.commander.requests == m_py.commander.requests
    assert m_c.steady_ticks > 0.6 * len(compiled) * m_c.ticks_per_frame


def _lattice_flight(cls, compiled: bool):
    """A planner's lattice mission (bnb's and pos-rate's: 100 m steps turning 0, 45 or 90 deg at random) in
    wind, with the Kalman estimator: many waypoints where the estimate, not the true position, decides the
    acceptance tick."""
    rng = np.random.default_rng(4)
    wps, e, n, heading = [], 0.0, 1500.0, 0.0
    for _ in range(120):
        heading += math.radians(float(rng.choice([-90.0, -45.0, 0.0, 0.0, 45.0, 90.0])))
        e, n = e + 100.0 * math.sin(heading), n + 100.0 * math.cos(heading)
        wps.append(Waypoint(e, n))
    kw = dict(forcing=wind_at_100m(6.0, 3.0), turbulence="light" if cls is JSBSimFlight else "off",
              rng=np.random.default_rng(3), estimator="kalman", endurance_s=3600.0, area_half_size_m=20_000.0)
    m = jsb(**kw) if cls is JSBSimFlight else PointMassFlight(FRAME, T0, footprint_fn=square_footprint(100.0),
                                                              airspeed_mps=V, altitude_m=H, **kw)
    m.compiled_tick = compiled
    m.set_waypoints(wps)
    frames = []
    while m.t_s < 900.0 and not m.exhausted:
        f = m.step()
        if f is None:
            break
        frames.append(f)
    return frames, m


@pytest.mark.parametrize("cls", [JSBSimFlight, PointMassFlight])
def test_the_compiled_tick_accepts_a_lattice_missions_waypoints_on_the_python_ticks_tick(cls):
    """Waypoint acceptance is decided on the estimate (Navigator.update sees the estimator's output): the
    compiled tick must defer exactly the ticks the Python navigator accepts on. (Its first gate tested the
    true position, and over a lattice mission it flew past acceptances the Python tick made.)"""
    python, _ = _lattice_flight(cls, False)
    compiled, m_c = _lattice_flight(cls, True)
    assert sum(f.reached for f in python) > 60
    assert len(compiled) == len(python) and compiled == python
    assert m_c.steady_ticks > 0.8 * len(compiled) * m_c.ticks_per_frame


def test_a_wind_update_is_flown_by_the_compiled_tick():
    """The wind is the world's: updating it every wind_update_s decides nothing, so the compiled tick flies
    those ticks too (it once sent each of them through the Python objects), and the plant gets every new wind,
    with the compiled tick and without it the same flight to the last bit."""
    class TurningWind:  # 5 m/s turning through a full circle in 10 min: every update changes it
        kind = "synthetic"

        def at(self, time, lat_deg, lon_deg):
            a = 2.0 * math.pi * (time - T0).total_seconds() / 600.0
            return np.float64(5.0 * math.sin(a)), np.float64(5.0 * math.cos(a))

    def flight(compiled: bool):
        m = jsb(forcing=ForcingSource(ConstantVector(0.0, 0.0), TurningWind()), estimator="truth")
        m.compiled_tick = compiled
        m.set_waypoints([Waypoint(0.0, 30_000.0)])
        frames = fly(m, 600.0)
        return frames, m

    compiled, m = flight(True)
    python, m_py = flight(False)
    assert compiled == python and len(compiled) == 1200
    updates = int(600.0 / m.wind_update_s)
    ticks = len(compiled) * m.ticks_per_frame
    assert ticks - m.steady_ticks < 10 < updates  # before: at least one Python tick per update
    t_last = m.wind_update_s * math.floor(m.t_s / m.wind_update_s - 1e-9)
    e10, n10 = TurningWind().at(T0 + timedelta(seconds=t_last), 0.0, 0.0)
    k = float(log_wind_factor(m.plant.state().alt_m))
    assert m.plant.wind_en == pytest.approx((e10 * k, n10 * k), abs=0.05)  # the newest wind reached the plant
