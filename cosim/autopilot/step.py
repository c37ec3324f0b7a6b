"""The compiled autopilot tick: health, failsafes, estimator, navigator, guidance in one call when only flying happens.

Most guidance ticks of a search change nothing but numbers: the aircraft is healthy, no failsafe is due, the
navigator stays on its leg (or circle), the estimator dead-reckons (and, at the GPS rate, applies a fix with its
converged gain), and L1 + TECS turn the estimate into an attitude setpoint. `steady_tick` does exactly that in
one numba call. It first checks that the tick is such a tick; when it is not (a health sample off nominal, a
failsafe or an end condition to decide, a waypoint reached, a fix the gain has not converged for, a noise
block to refill, the time limit due) it returns STEADY_NO with every state as it was (the navigator's test
needs the tick's estimate, so the estimator's dead reckoning is moved back) and the flight model runs the
tick through the Python objects, which own every decision: the commander its modes
and ends, the navigator its mission, the estimator its filter. The compiled tick decides nothing; it only
recognises the ticks where nothing is to be decided and computes what the Python tick would compute there:

    health     commander.Commander.health_of's nominal sample (finite, dry, above the surface, alpha and
               roll rate within limits, no timer running)
    failsafes  commander.Commander.failsafes with nothing to do: not within the home acceptance radius in
               RTL, home reachable, the energy above the reserve trigger (RTL: above the energy home), inside
               the area. Within NEAR_M metres or NEAR_WH watt-hours of a threshold it defers to the Python
               tick, so a last-bit difference of a distance (numba's hypot against Python's) never moves a
               decision
    navigator  the setpoint `Autopilot.steady_setpoint` took from the navigator holds on the tick's estimate,
               the position Navigator.update decides on: on a leg, its waypoint not reached
               (navigator.leg_reached at the tick's L1 distance, within NEAR_M counting as reached); on an
               RTL track, farther than the loiter radius from home and not past it; on a circle, always
    estimator  estimator._imu_tick, and at a fix estimator._steady_fix with the frozen gain (before the gain
               has converged, K is empty and a fix goes to the Python tick, which runs filterpy)
    guidance   guidance._guide (speed filter, L1, TECS)

The tick's parameters come in one array (S_* indices) that `FlyingModel` fills from the objects once per
sensor frame and again after every Python tick, so a ground station's parameter change, a mode request or a
new mission (all between frames) and every decision of a Python tick reach it. tests/test_flight.py flies
the same seeded flights with the compiled tick and without it and requires the same track, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.autopilot.commander import ALPHA_MAX_RAD, ALPHA_MIN_RAD, ROLL_RATE_MAX_RPS
from cosim.autopilot.estimator import _imu_tick, _steady_fix
from cosim.autopilot.guidance import P_DAMPING, P_PERIOD, _guide
from cosim.autopilot.navigator import GATE_HOME, GATE_LEG, leg_reached, passed_line
from cosim.jit import jit

STEADY_OK, STEADY_NO = 0, 1
NEAR_M = 1e-6  # a distance this close to a threshold goes to the Python tick
NEAR_WH = 1e-9  # likewise an energy

# the steady tick's parameters (one float array; booleans as 0 / 1)
(S_LOITER, S_A_E, S_A_N, S_B_E, S_B_N, S_RADIUS, S_DIRECTION, S_GATE, S_GATE_R, S_HOME_E, S_HOME_N, S_ACCEPT,
 S_RTL, S_RET_WH, S_RET_M, S_REACHABLE, S_ENERGY_FS, S_RESERVE_WH, S_MARGIN, S_AREA, S_KALMAN, S_NEXT_GPS_S,
 S_FIX_DT_S, S_DT_S, S_T_END_S, S_BANK_LIM, S_TURN, S_LEAST_R) = range(28)
# S_GATE_R is Navigator.steady's radius: the waypoint radius (GATE_LEG, with S_TURN and S_LEAST_R for
# leg_reached) or the loiter radius about home (GATE_HOME)
STEADY_SIZE = 28


@jit(depends=("cosim.autopilot.commander", "cosim.autopilot.estimator", "cosim.autopilot.guidance",
              "cosim.autopilot.navigator"))
def steady_tick(sp, g, gp, tecs_p, est_out, z, bias, sig, x, u_prev, u_sum, acc, x_post, K, sig_gps, zi,
                energy_left_wh, timers_running, h_alt, wet, alpha, p_rate, finite, f0, f1, f2, h_ref, hdot_ff,
                v_ref, vdot_ff, t_s, pos_e, pos_n, alt_m, vel_e, vel_n, climb_mps, v_air, roll, pitch, yaw):
    """One guidance tick if it is a steady one (see the module docstring), else STEADY_NO with nothing changed.

    Returns (code, bank, pitch, throttle, home distance m, next noise index, fixed, accel_x); the estimate
    the autopilot flew on is written to est_out (NavState's fields)."""
    no = (STEADY_NO, 0.0, 0.0, 0.0, 0.0, zi, False, 0.0)
    # health
    if (not finite or wet or h_alt <= 0.0 or not (ALPHA_MIN_RAD <= alpha <= ALPHA_MAX_RAD)
            or abs(p_rate) > ROLL_RATE_MAX_RPS or timers_running):
        return no
    if t_s >= sp[S_T_END_S]:  # the time limit is due
        return no
    # failsafes and ends
    home_e, home_n, accept = sp[S_HOME_E], sp[S_HOME_N], sp[S_ACCEPT]
    d = math.hypot(pos_e - home_e, pos_n - home_n)
    rtl = sp[S_RTL] != 0.0
    if rtl and d <= accept + NEAR_M:
        return no
    ret_m = sp[S_RET_M]
    e_home = sp[S_RET_WH] * d / ret_m if ret_m > 1.0 else sp[S_RET_WH]
    reachable = sp[S_REACHABLE] != 0.0
    energy_fs = sp[S_ENERGY_FS] != 0.0
    if energy_fs and d > accept - NEAR_M:
        if not reachable:
            return no
        if rtl and energy_left_wh < e_home + NEAR_WH:
            return no
    if not rtl:
        if (reachable and energy_fs
                and energy_left_wh <= e_home * (1.0 + sp[S_MARGIN]) + sp[S_RESERVE_WH] + NEAR_WH):
            return no
        area = sp[S_AREA]
        if area >= 0.0 and (abs(pos_e - home_e) > area or abs(pos_n - home_n) > area):
            return no
    a_e, a_n, b_e, b_n = sp[S_A_E], sp[S_A_N], sp[S_B_E], sp[S_B_N]
    dt = sp[S_DT_S]
    kalman = sp[S_KALMAN] != 0.0
    fixed = False
    i = zi
    t_fix = 0.0
    if kalman:
        if i + 8 > z.shape[0]:
            return no
        fixed = t_s >= sp[S_NEXT_GPS_S] - 1e-9
        if fixed:
            t_fix = int(acc[1] + 1.0) * dt  # the fix interval in ticks, as GpsImuKalman._fix takes it
            if K.shape[0] == 0 or t_fix != sp[S_FIX_DT_S] or i + 14 > z.shape[0]:
                return no
    # -- the estimate: the state moves (and moves back below if the navigator is not steady on it) ---------
    x0, u_prev0, u_sum0, acc0, x_post0 = x.copy(), u_prev.copy(), u_sum.copy(), acc.copy(), x_post.copy()
    if kalman:
        e, n, h, ve, vn, vh, v_est, r_est, p_est, y_est, accel_x = _imu_tick(
            z, i, roll, pitch, yaw, alt_m, v_air, f0, f1, f2, bias, sig, x, u_prev, u_sum, acc, dt, True)
        i += 8
        if fixed:
            _steady_fix(x_post, x, K, z, i, (pos_e, pos_n, alt_m, vel_e, vel_n, climb_mps), sig_gps, u_sum, acc,
                        t_fix)
            i += 6
            e, n, h, ve, vn, vh = x[0], x[1], x[2], x[3], x[4], x[5]
    else:
        e, n, h, ve, vn, vh, v_est, r_est, p_est, y_est, accel_x = (pos_e, pos_n, alt_m, vel_e, vel_n, climb_mps,
                                                                   v_air, roll, pitch, yaw, f0)
    # the navigator's setpoint holds on this estimate, as Navigator.update sees it: the leg's waypoint not
    # reached at this tick's L1 distance (Autopilot.update's), or on an RTL track home not reached
    gate = sp[S_GATE]
    held = True
    if gate == GATE_LEG:
        l1_m = gp[P_DAMPING] * gp[P_PERIOD] * max(math.hypot(ve, vn), 1.0) / math.pi
        held = not leg_reached(a_e, a_n, b_e, b_n, e, n, l1_m, sp[S_GATE_R], sp[S_TURN], sp[S_LEAST_R], NEAR_M)
    elif gate == GATE_HOME:
        held = (math.hypot(e - home_e, n - home_n) >= sp[S_GATE_R] + NEAR_M
                and not passed_line(a_e, a_n, home_e, home_n, e, n))
    if not held:
        x[:] = x0  # the estimator as it was: the Python tick runs it again
        u_prev[:] = u_prev0
        u_sum[:] = u_sum0
        acc[:] = acc0
        x_post[:] = x_post0
        return no
    # -- a steady tick ----------------------------------------------------------------------------------------
    est_out[0], est_out[1], est_out[2], est_out[3], est_out[4], est_out[5] = t_s, e, n, h, ve, vn
    est_out[6], est_out[7], est_out[8], est_out[9], est_out[10] = vh, v_est, r_est, p_est, y_est
    bank, pitch_sp, thr = _guide(g, gp, tecs_p, sp[S_LOITER] != 0.0, a_e, a_n, b_e, b_n, sp[S_RADIUS],
                                 sp[S_DIRECTION], h_ref, hdot_ff, v_ref, vdot_ff, sp[S_BANK_LIM], -1.0, dt, accel_x,
                                 True, t_s, e, n, h, ve, vn, vh, v_est, r_est, p_est, y_est)
    return STEADY_OK, bank, pitch_sp, thr, d, i, fixed, accel_x


def new_params() -> np.ndarray:
    return np.zeros(STEADY_SIZE)


__all__ = ["STEADY_NO", "STEADY_OK", "new_params", "steady_tick"]
