"""The autopilot's pure parts against closed forms: L1, loiter, TECS, acceptance, energy, failsafes, filter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.autopilot import NavState, commander as cmd, estimator as est, guidance as gd, navigator as nav
from cosim.flight import aircraft as ac
from cosim.flight import energy
from planners.base import Waypoint

V = 18.0


def test_l1_right_of_track_commands_left_turn():
    # track due north along x = 0; aircraft 20 m east (right), flying north
    c = gd.l1_track(0, 0, 0, 1000, 20.0, 100.0, 0.0, V)
    assert c.crosstrack_m == pytest.approx(20.0)
    assert c.bank_rad < -0.05
    c = gd.l1_track(0, 0, 0, 1000, -20.0, 100.0, 0.0, V)
    assert c.bank_rad > 0.05


def test_l1_on_track_commands_no_bank_also_crabbing_in_crosswind():
    c = gd.l1_track(0, 0, 0, 1000, 0.0, 100.0, 0.0, V)
    assert abs(c.bank_rad) < 1e-9
    # 12 m/s wind from the west: the air points the nose upwind, but the ground velocity is on the track
    vg = math.sqrt(V ** 2 - 12.0 ** 2)
    c = gd.l1_track(0, 0, 0, 1000, 0.0, 100.0, 0.0, vg)
    assert abs(c.bank_rad) < 1e-9


def test_l1_lateral_acceleration_closed_form():
    p = gd.L1Params()
    l1 = p.damping * p.period_s * V / math.pi
    # on the track line, course 10 deg off to the right: eta = -10 deg
    ve, vn = V * math.sin(math.radians(10)), V * math.cos(math.radians(10))
    c = gd.l1_track(0, 0, 0, 1000, 0.0, 100.0, ve, vn, p)
    expect = 4 * p.damping ** 2 * V ** 2 * math.sin(math.radians(-10)) / l1
    assert c.lat_accel_mps2 == pytest.approx(expect, rel=1e-9)
    assert c.bank_rad == pytest.approx(math.atan(expect / gd.G), rel=1e-9)


def test_l1_bank_is_limited():
    p = gd.L1Params(bank_max_rad=math.radians(40))
    c = gd.l1_track(0, 0, 0, 1000, 0.0, 100.0, 0.0, -V, p)  # flying the wrong way
    assert abs(c.bank_rad) == pytest.approx(math.radians(40))


def test_loiter_on_circle_flies_centripetal_acceleration():
    r = 100.0
    # on the circle, north of the centre, flying east = clockwise
    c = gd.l1_loiter(0, 0, r, 1, 0.0, r, V, 0.0)
    assert c.lat_accel_mps2 == pytest.approx(V * V / r, rel=1e-6)
    c = gd.l1_loiter(0, 0, r, -1, 0.0, r, -V, 0.0)
    assert c.lat_accel_mps2 == pytest.approx(-V * V / r, rel=1e-6)
    # far outside, flying away: turns back (towards the centre) hard
    c = gd.l1_loiter(0, 0, r, 1, 0.0, 2000.0, 0.0, V)
    assert abs(c.bank_rad) > math.radians(30)


def test_tecs_throttle_rises_below_the_altitude_setpoint():
    p = gd.TecsParams()
    level, _ = gd.tecs(100.0, V, 100.0, 0.0, V, 0.0, 0.0, 0.05, gd.TecsState(), p)
    low, _ = gd.tecs(100.0, V, 80.0, 0.0, V, 0.0, 0.0, 0.05, gd.TecsState(), p)
    high, _ = gd.tecs(100.0, V, 120.0, 0.0, V, 0.0, 0.0, 0.05, gd.TecsState(), p)
    assert level.throttle == pytest.approx(p.thr_cruise)
    assert low.throttle > level.throttle > high.throttle
    assert low.pitch_rad > level.pitch_rad > high.pitch_rad
    assert low.hdot_sp_mps == pytest.approx(p.climb_max_mps)  # 20 m / 5 s = 4 m/s, clipped to 2.5


def test_tecs_slow_trades_pitch_down_and_adds_throttle():
    p = gd.TecsParams()
    slow, _ = gd.tecs(100.0, V, 100.0, 0.0, V - 3.0, 0.0, 0.0, 0.05, gd.TecsState(), p)
    level, _ = gd.tecs(100.0, V, 100.0, 0.0, V, 0.0, 0.0, 0.05, gd.TecsState(), p)
    assert slow.throttle > level.throttle and slow.pitch_rad < level.pitch_rad


def test_turn_distance_scales_with_turn_angle():
    assert nav.turn_distance_m(90.0, 60.0, math.pi) == 60.0
    assert nav.turn_distance_m(90.0, 200.0, math.pi / 2) == 90.0
    assert nav.turn_distance_m(90.0, 60.0, math.pi / 4) == pytest.approx(30.0)
    assert nav.turn_distance_m(90.0, 60.0, 0.0) == 0.0


def test_navigator_acceptance_radius_line_crossing_and_loiter_at_end():
    n = nav.Navigator(100.0)
    n.set_mission([Waypoint(0, 1000), Waypoint(1000, 1000)], 0.0, 0.0)  # a 90 deg turn at the first
    sp, r = n.update(0.0, 500.0, 0.0, 60.0)
    assert (sp.kind, sp.next_e, sp.next_n, r) == ("track", 0, 1000, 0)
    sp, r = n.update(0.0, 945.0, 1.0, 60.0)  # 55 m short: within min(90, L1 = 60)
    assert r == 1 and (sp.next_e, sp.next_n) == (1000, 1000) and (sp.prev_e, sp.prev_n) == (0, 1000)
    sp, r = n.update(1001.0, 1300.0, 2.0, 60.0)  # far off to the side but past the perpendicular line
    assert r == 1 and n.complete
    assert sp.kind == "loiter" and (sp.next_e, sp.next_n) == (1000, 1000)


def test_navigator_straight_pass_through_needs_to_be_close():
    n = nav.Navigator(100.0)
    n.set_mission([Waypoint(0, 1000), Waypoint(0, 2000)], 0.0, 0.0)
    _, r = n.update(30.0, 960.0, 0.0, 60.0)  # straight on: acceptance shrinks to the 5 m floor
    assert r == 0
    _, r = n.update(30.0, 1000.5, 0.0, 60.0)
    assert r == 1


def test_navigator_rtl_then_loiter_over_home():
    n = nav.Navigator(100.0, 0.0, 0.0, loiter_radius_m=80.0)
    n.set_mission([Waypoint(5000, 5000)], 3000.0, 0.0)
    n.return_to_launch(3000.0, 0.0)
    sp, _ = n.update(3000.0, 0.0, 0.0, 60.0)
    assert sp.kind == "track" and (sp.next_e, sp.next_n) == (0.0, 0.0)
    sp, _ = n.update(50.0, 0.0, 1.0, 60.0)
    assert sp.kind == "loiter" and n.loiter_centre == (0.0, 0.0)


def test_groundspeed_and_energy_home_closed_forms():
    assert energy.groundspeed_along(18.0, 0.0, -6.0, 0.0) == pytest.approx(12.0)  # headwind 6 flying north
    assert energy.groundspeed_along(18.0, 10.0, 0.0, 0.0) == pytest.approx(math.sqrt(18 ** 2 - 10 ** 2))
    assert energy.groundspeed_along(18.0, 20.0, 0.0, 0.0) == 0.0
    # 9 km home (south) into a 6 m/s southerly... wind towards north: groundspeed 12, 750 s at 300 W
    e = energy.energy_to_home_wh(0.0, 9000.0, 0.0, 0.0, 18.0, 0.0, 6.0, 300.0)
    assert e == pytest.approx(300.0 * 750.0 / 3600.0)
    assert math.isinf(energy.energy_to_home_wh(0.0, 9000.0, 0.0, 0.0, 18.0, 0.0, 19.0, 300.0))
    b = ac.BATTERIES[1]
    from cosim.autopilot.commander import reserve_due

    assert reserve_due(b.reserve_wh + 10.0, 10.0 / (1 + energy.RTL_MARGIN), b.reserve_wh, energy.RTL_MARGIN)
    assert not reserve_due(b.reserve_wh + 10.5, 10.0 / (1 + energy.RTL_MARGIN), b.reserve_wh, energy.RTL_MARGIN)
    assert energy.integrate_wh(100.0, 360.0, 10.0) == pytest.approx(99.0)


def test_failure_checks():
    ok = cmd.Health(100.0, False, 0.05, 0.1, True)
    assert cmd.check_failure(ok, cmd.FailureTimers(), 0.05)[0] is None
    assert cmd.check_failure(cmd.Health(100.0, True, 0.05, 0.0, True), cmd.FailureTimers(), 0.05)[0] == "sea impact"
    assert cmd.check_failure(cmd.Health(-0.1, False, 0.05, 0.0, True), cmd.FailureTimers(), 0.05)[0] == "sea impact"
    assert cmd.check_failure(ok.__class__(100.0, False, 0.0, 0.0, False), cmd.FailureTimers(), 0.05)[0] \
        == "non-finite state"
    stalled = cmd.Health(100.0, False, math.radians(25), 0.0, True)
    t = cmd.FailureTimers()
    for _ in range(39):  # 1.95 s: not yet
        reason, t = cmd.check_failure(stalled, t, 0.05)
        assert reason is None
    reason, t = cmd.check_failure(stalled, t, 0.1)  # 2.05 s
    assert reason.startswith("stall/spin")
    assert cmd.outside_area(1001.0, 0.0, 0.0, 0.0, 1000.0) and not cmd.outside_area(999.0, -999.0, 0, 0, 1000.0)


def test_health_of_decides_as_check_failure_does():
    # the flight models' fast path must give the same failures, at the same tick, as the Health sample
    ok = (100.0, False, 0.05, 0.1, True)
    stall = (100.0, False, math.radians(25.0), 0.0, True)
    spin = (100.0, False, 0.05, 4.5, True)
    phases = {  # what happens, then which failure must end it
        "stall/spin: angle of attack beyond limits": [ok] * 20 + [stall] * 30 + [ok] * 5 + [spin] * 5 + [ok] * 5
        + [stall] * 50,
        "stall/spin: roll rate beyond limits": [ok] * 5 + [spin] * 9 + [ok] + [spin] * 20,
        "sea impact": [ok] * 5 + [(100.0, True, 0.05, 0.0, True)],
        "non-finite state": [ok] * 5 + [(math.nan, False, 0.05, 0.0, False)],
    }
    for expected, samples in phases.items():
        fast, slow = cmd.Commander(), cmd.Commander()
        for k, h in enumerate(samples):
            a = fast.health_of(*h, 0.05)
            assert a == slow.health(cmd.Health(*h), 0.05) and fast._timers == slow._timers
            if a is not None:
                break
        assert a == expected and k >= len(samples) - 15  # the short excursions before did not end it


def test_kalman_noise_is_one_unbroken_stream_of_the_generator():
    # the sensor models draw 8 normals a tick and 6 a fix from blocks: together the same numbers, in the
    # same order, as drawing them one call at a time
    f = est.make("kalman", np.random.default_rng(9), 0.1)
    ref = np.random.default_rng(9)
    ref.normal(0.0, 0.05, 3)  # the accelerometer bias, drawn first
    got = []
    for k in range(2000):  # three blocks and more
        n = 6 if k % 3 == 2 else 8
        i = f._take(n)
        got.extend(f._z[i:i + n])
    assert np.array_equal(np.array(got), ref.standard_normal(len(got)))


def test_steady_state_gain_gives_what_the_full_filterpy_recursion_gives():
    def fly(rtol):
        f = est.make("kalman", np.random.default_rng(3), 0.1)
        f.steady_rtol = rtol
        out = []
        for k in range(6000):  # 10 min at 10 Hz, manoeuvring
            t = k * 0.1
            truth = NavState(t, 5.0 * t + 30.0 * math.sin(t / 7.0), 17.0 * t, 100.0 + math.sin(t / 5.0), 5.0,
                             17.0, 0.2 * math.cos(t / 5.0), 18.0, 0.1, 0.05, 0.3)
            out.append(tuple(f.update(truth, (0.3 * math.sin(t), 0.0, -est.G)))[1:7])
        return np.array(out), f

    steady, fs = fly(est.STEADY_RTOL)
    full, ff = fly(0.0)
    assert ff.full_updates == 2999 and fs.full_updates < 1000  # the gain froze within the first 200 s
    assert np.abs(steady - full).max() < 1e-6  # metres and m/s


def test_kalman_estimator_tracks_a_constant_velocity_truth():
    rng = np.random.default_rng(4)
    f = est.make("kalman", rng, 0.05)
    errs = []
    level = est.specific_force_from_accel_enu((0.0, 0.0, 0.0), 0.0, 0.05, 0.3)  # 1 g up, nose 0.05 rad up
    for k in range(600):
        t = k * 0.05
        truth = NavState(t, 5.0 * t, 17.0 * t, 100.0, 5.0, 17.0, 0.0, 18.0, 0.0, 0.05, 0.3)
        s = f.update(truth, level)
        if t > 10:
            errs.append((s.east_m - truth.east_m, s.north_m - truth.north_m, s.alt_m - truth.alt_m))
    e = np.array(errs)
    rms = np.sqrt(np.mean(e ** 2, axis=0))
    assert rms[0] < 1.5 and rms[1] < 1.5 and rms[2] < 0.6  # below the raw GPS sigma (1.5 m, 3 m)
    assert est.make("truth", None, 0.05).update(truth, None) is truth
    with pytest.raises(ValueError, match="available: truth, kalman"):
        est.make("ekf", rng, 0.05)


def test_specific_force_rotation_closed_forms():
    g = est.G
    # level, unaccelerated: the accelerometer reads 1 g up, i.e. -g along body z (down)
    assert est.specific_force_from_accel_enu((0.0, 0.0, 0.0), 0.0, 0.0, 1.0) == pytest.approx((0.0, 0.0, -g))
    # coordinated level turn at 30 deg right bank heading east: the load is along body -z only (n = 1/cos),
    # and the kinematic acceleration is g tan(phi) to the right of the course (south)
    phi = math.radians(30.0)
    a = est.accel_enu_from_specific_force((0.0, 0.0, -g / math.cos(phi)), phi, 0.0, 0.5 * math.pi)
    assert a == pytest.approx((0.0, -g * math.tan(phi), 0.0), abs=1e-9)
    # round trip at an arbitrary attitude
    f = est.specific_force_from_accel_enu((0.3, -1.2, 0.4), 0.4, -0.1, 2.0)
    assert est.accel_enu_from_specific_force(f, 0.4, -0.1, 2.0) == pytest.approx((0.3, -1.2, 0.4), abs=1e-12)


def test_kalman_accelerometer_bias_is_drawn_from_the_generator():
    a = est.make("kalman", np.random.default_rng(1), 0.05).accel_bias_mps2
    b = est.make("kalman", np.random.default_rng(1), 0.05).accel_bias_mps2
    c = est.make("kalman", np.random.default_rng(2), 0.05).accel_bias_mps2
    assert a == b != c and max(map(abs, a)) < 0.25


def test_ruckig_altitude_step_stays_within_the_limits_and_arrives():
    p = gd.TecsParams()
    lim = gd.altitude_limits(p)
    assert lim.rate_max <= p.climb_max_mps and lim.rate_min <= p.sink_max_mps
    sh = gd.SetpointShaper(lim)
    dt = 0.05
    assert sh.update(100.0, 0.0) == (100.0, 0.0, 0.0)
    xs, vs, acs = [], [], []
    for k in range(1, 1200):
        x, v, a = sh.update(130.0, k * dt)
        xs.append(x), vs.append(v), acs.append(a)
    assert sh.solves == 1  # one solve for the step, none while the setpoint holds
    assert max(vs) <= lim.rate_max + 1e-9 and min(vs) >= -1e-9
    assert max(map(abs, acs)) <= lim.acc_max + 1e-9
    jerk = np.diff(acs) / dt
    assert np.max(np.abs(jerk)) <= lim.jerk_max + 1e-6
    assert np.max(np.abs(np.diff(xs) / dt - 0.5 * (np.array(vs[1:]) + vs[:-1]))) < 1e-3  # x' = v
    assert max(vs) == pytest.approx(lim.rate_max)  # a 30 m step reaches the rate limit
    assert xs[-1] == 130.0 and vs[-1] == 0.0
    t_done = next(k for k, x in enumerate(xs) if x == 130.0) * dt
    assert t_done < 30.0 / lim.rate_max + lim.rate_max / lim.acc_max + lim.acc_max / lim.jerk_max + 0.5
    # a descent is limited by the sink rate, and a change mid-way re-plans from the moving state
    x, v, _ = sh.update(110.0, 100.0)
    x1, v1, _ = sh.update(110.0, 101.0)
    assert sh.solves == 2 and -lim.rate_min - 1e-9 <= v1 < 0.0 and x1 < 130.0
    x2, v2, a2 = sh.update(120.0, 102.0)
    assert sh.solves == 3 and abs(a2) <= lim.acc_max + 1e-9


def test_navigator_steady_setpoint_holds_until_leg_reached_says_so():
    """Navigator.steady's promise, which the compiled tick flies on: wherever `leg_reached` (with steady's
    radius, turn and least radius, and the tick's L1 distance) is false, `update` returns that very setpoint
    and reaches nothing; wherever `update` accepts, `leg_reached` is true. Any waypoint radius, turn, L1
    distance, the last waypoint or not, positions all around and past the waypoint."""
    import copy

    from cosim.autopilot.navigator import GATE_LEG, Navigator, leg_reached
    from cosim.autopilot.step import NEAR_M

    rng = np.random.default_rng(8)
    accepted = held = deferred = 0
    for trial in range(300):
        nav = Navigator(100.0, wp_radius_m=float(rng.uniform(3.0, 150.0)))
        wps = [Waypoint(float(rng.uniform(-500, 500)), float(rng.uniform(500, 1500)))
               for _ in range(1 if trial % 4 == 0 else 3)]
        nav.set_mission(wps, 0.0, 0.0)
        sp, gate, radius, turn, least = nav.steady()
        assert gate == GATE_LEG and (sp.next_e, sp.next_n) == (wps[0].east_m, wps[0].north_m)
        for _ in range(20):
            r, b = float(rng.uniform(0.0, 200.0)), float(rng.uniform(0.0, 2 * math.pi))
            e, n = wps[0].east_m + r * math.sin(b), wps[0].north_m + r * math.cos(b)
            l1 = float(rng.uniform(0.5, 200.0))
            probe = copy.deepcopy(nav)
            out, reached = probe.update(e, n, 0.0, l1)
            says = leg_reached(0.0, 0.0, wps[0].east_m, wps[0].north_m, e, n, l1, radius, turn, least, NEAR_M)
            if not says:
                assert reached == 0 and out == sp and probe.index == 0
                held += 1
            elif reached:
                accepted += 1
            else:
                deferred += 1
    # exact, not merely safe: it defers only at the acceptance itself (within NEAR_M of the radius)
    assert accepted > 1000 and held > 1000 and deferred == 0


def test_float32_waypoints_are_accepted_where_leg_reached_says():
    """A mission given in numpy float32 (a planner's array rows): positions micrometres outside the acceptance
    radius, where float32 distance arithmetic in `update` would accept while `leg_reached` (float64) holds."""
    import copy

    from cosim.autopilot.navigator import Navigator, leg_reached
    from cosim.autopilot.step import NEAR_M

    rng = np.random.default_rng(3)
    disagreements = probes = 0
    for _ in range(200):
        wp = Waypoint(np.float32(rng.uniform(-3000, 3000)), np.float32(rng.uniform(500, 3000)))
        nav = Navigator(100.0, wp_radius_m=90.0)
        nav.set_mission([wp], 0.0, 0.0)
        sp, _, radius, turn, least = nav.steady()
        l1 = 200.0  # the last waypoint: accepted within min(90, L1) = 90 m
        for _ in range(50):
            b = float(rng.uniform(0.0, 2 * math.pi))
            r = 90.0 + float(rng.uniform(1e-6, 1e-5))
            e, n = float(wp.east_m) + r * math.sin(b), float(wp.north_m) + r * math.cos(b)
            if leg_reached(0.0, 0.0, sp.next_e, sp.next_n, e, n, l1, radius, turn, least, NEAR_M):
                continue
            probes += 1
            _, reached = copy.deepcopy(nav).update(e, n, 0.0, l1)
            disagreements += reached
    assert probes > 1000 and disagreements == 0
