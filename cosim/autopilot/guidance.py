"""Guidance: lateral path following (L1) and total energy control (TECS), as pure functions.

Geometry is the local frame: x east, y north (metres), bearings clockwise from north, bank positive
right. A positive lateral acceleration turns right.

L1 path following (Park, Deyst & How, "A New Nonlinear Guidance Logic for Trajectory Tracking", AIAA GNC
2004; as in ArduPilot's AP_L1_Control):

    L1 = zeta T Vg / pi                              look-ahead distance
    eta = eta_xtrack + eta_course                    angle from the ground velocity to the L1 point
    eta_xtrack = asin(-xtrack / L1)                  xtrack > 0 right of the track (clipped to +-45 deg)
    eta_course = wrap(track_bearing - course)
    a_lat = 4 zeta^2 Vg^2 sin(eta) / L1              (clipped to +-90 deg for eta)
    bank = atan(a_lat / g)

Working on the ground velocity makes the law wind-aware: a steady crosswind is flown as a crab angle
with no steady cross-track error, as long as the wind is slower than the aircraft. When the aircraft is
behind the leg's start and farther than L1 from it, it first steers at the start point (ArduPilot's
capture logic).

Loiter (circle of radius R about C, clockwise for direction +1): the desired course is the circle's
tangent turned towards the circle by atan((d - R) / (L1 / 2)) (a vector-field law), and

    a_lat = dir Vg^2 / max(d, R/2) [feed-forward]  +  Vg wrap(chi_d - chi) / tau_chi

so far from the circle the aircraft heads for its centre and on it flies the centripetal acceleration.

TECS (Lambregts 1983; ArduPilot AP_TECS): specific total energy E = g h + V^2/2 and balance B = g h - V^2/2.

    hdot_sp = clip((h_sp - h) / tau_h, -sink_max, climb_max),  Vdot_sp = clip((V_sp - V) / tau_v, +-a_max)
    Edot_sp = g hdot_sp + V Vdot_sp,   Edot = g hdot + V Vdot
    throttle = thr_cruise + Edot_sp / Edot_max (thr_max - thr_cruise) + K_thr (Edot_sp - Edot) / Edot_max
               + I_thr + K_roll (1/cos(phi) - 1)          (integrator on the Edot error)
    pitch = theta_trim + (Bdot_sp + K_p (Bdot_sp - Bdot)) / (V g) + I_pitch   (integrator on the Bdot error)

Throttle moves the total energy, pitch trades height against speed. The climb and acceleration demands
take the shaped setpoints' rates as feed-forward (hdot_ff, vdot_ff, below).

Setpoint shaping (ruckig, Berscheid & Kroeger 2021): when the altitude or airspeed setpoint changes, a
time-optimal jerk-limited trajectory from the current shaped state (x, xdot, xddot) to the new target at
rest is computed once for that DoF,

    -rate_min <= xdot <= rate_max,   |xddot| <= acc_max,   |xdddot| <= jerk_max,

and sampled every guidance tick (`SetpointShaper`). TECS flies x(t) with xdot(t) as feed-forward. The solve
runs only on a change (a few microseconds); a steady setpoint costs one comparison per tick.

Speed: the L1 and TECS steps run every guidance tick, so their arithmetic is compiled with numba
(`_l1_track`, `_l1_loiter`, `_tecs`, cached on disk); `l1_track`, `l1_loiter` and `tecs` are the typed
Python faces that return the NamedTuples. The compiled step is 3x faster than the same code interpreted.
The autopilot calls them through one compiled guidance step, `_guide`: the speed filter, L1 and TECS in one
call per tick, their state and parameters in two arrays (G_* and P_* indices), so a tick builds no Python
objects between the navigator's setpoint and the attitude setpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from cosim.jit import jit

G = 9.80665
_HALF_PI = 0.5 * math.pi


@jit()
def wrap_pi(a: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class L1Params:
    period_s: float = 15.0  # ArduPilot default 17 s; a little tighter for the search legs
    damping: float = 0.75
    bank_max_rad: float = math.radians(40.0)
    loiter_tau_s: float = 2.0


class LateralCommand(NamedTuple):
    lat_accel_mps2: float
    bank_rad: float
    crosstrack_m: float  # > 0: right of the track
    l1_m: float


def l1_distance_m(groundspeed_mps: float, p: L1Params = L1Params()) -> float:
    return p.damping * p.period_s * max(groundspeed_mps, 1.0) / math.pi


@jit()
def bank_from_accel(a_lat_mps2: float, bank_max_rad: float) -> float:
    b = math.atan(a_lat_mps2 / G)
    return max(-bank_max_rad, min(bank_max_rad, b))


@jit()
def _l1_track(prev_e, prev_n, next_e, next_n, pos_e, pos_n, vel_e, vel_n, period_s, damping, bank_max_rad):
    vg = math.hypot(vel_e, vel_n)
    vg_eff = max(vg, 1.0)
    l1 = damping * period_s * vg_eff / math.pi
    ab_e, ab_n = next_e - prev_e, next_n - prev_n
    ab_len = math.hypot(ab_e, ab_n)
    if ab_len < 1e-6:  # degenerate leg: steer at the point
        ab_e, ab_n = next_e - pos_e, next_n - pos_n
        ab_len = max(math.hypot(ab_e, ab_n), 1e-6)
        prev_e, prev_n = pos_e, pos_n
    ue, un = ab_e / ab_len, ab_n / ab_len
    ae, an = pos_e - prev_e, pos_n - prev_n
    xtrack = ae * un - an * ue  # cross(A->pos, AB): > 0 right of track
    along = ae * ue + an * un
    course = math.atan2(vel_e, vel_n) if vg > 0.1 else math.atan2(ue, un)
    dist_a = math.hypot(ae, an)
    if dist_a > l1 and along < 0.0 and along < -0.7071 * dist_a:
        # behind the start and far: head for the start point first
        eta = wrap_pi(math.atan2(-ae, -an) - course)
    else:
        s = max(-1.0, min(1.0, -xtrack / l1))
        eta1 = max(-0.25 * math.pi, min(0.25 * math.pi, math.asin(s)))
        eta2 = wrap_pi(math.atan2(ue, un) - course)
        eta = eta1 + eta2
    eta = max(-_HALF_PI, min(_HALF_PI, eta))
    a = 4.0 * damping * damping * vg_eff * vg_eff * math.sin(eta) / l1
    return a, bank_from_accel(a, bank_max_rad), xtrack, l1


def l1_track(prev_e: float, prev_n: float, next_e: float, next_n: float, pos_e: float, pos_n: float,
             vel_e: float, vel_n: float, p: L1Params = L1Params()) -> LateralCommand:
    """Follow the straight track prev -> next. Velocities are ground velocities (m/s)."""
    return LateralCommand(*_l1_track(float(prev_e), float(prev_n), float(next_e), float(next_n), float(pos_e),
                                     float(pos_n), float(vel_e), float(vel_n), p.period_s, p.damping,
                                     p.bank_max_rad))


@jit()
def _l1_loiter(ctr_e, ctr_n, radius_m, direction, pos_e, pos_n, vel_e, vel_n, period_s, damping, bank_max_rad,
               loiter_tau_s):
    vg = max(math.hypot(vel_e, vel_n), 1.0)
    l1 = damping * period_s * vg / math.pi
    re, rn = pos_e - ctr_e, pos_n - ctr_n
    d = math.hypot(re, rn)
    if d < 1e-6:
        re, rn, d = 0.0, 1.0, 1e-6
    re, rn = re / d, rn / d
    if direction > 0:  # the tangent in the flying direction
        te, tn = rn, -re
    else:
        te, tn = -rn, re
    err = d - radius_m  # > 0 outside
    chi_d = math.atan2(te, tn) + direction * math.atan2(err, 0.5 * l1)
    course = math.atan2(vel_e, vel_n)
    a_ff = direction * vg * vg / max(d, 0.5 * radius_m) if err < l1 else 0.0
    a = a_ff + vg * wrap_pi(chi_d - course) / loiter_tau_s
    return a, bank_from_accel(a, bank_max_rad), err, l1


def l1_loiter(ctr_e: float, ctr_n: float, radius_m: float, direction: int, pos_e: float, pos_n: float,
              vel_e: float, vel_n: float, p: L1Params = L1Params()) -> LateralCommand:
    """Circle of radius_m about the centre; direction +1 clockwise (right turns), -1 anticlockwise."""
    return LateralCommand(*_l1_loiter(float(ctr_e), float(ctr_n), float(radius_m), float(direction), float(pos_e),
                                      float(pos_n), float(vel_e), float(vel_n), p.period_s, p.damping,
                                      p.bank_max_rad, p.loiter_tau_s))


# --- TECS ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TecsParams:
    tau_h_s: float = 3.0  # height error -> climb rate demand (ArduPilot TECS_TIME_CONST 5 s)
    tau_v_s: float = 5.0
    climb_max_mps: float = 2.5  # this airframe: 2.6 m/s best climb at 18 m/s, 2 h variant
    sink_max_mps: float = 2.5
    accel_max_mps2: float = 1.0
    thr_cruise: float = 0.776  # trimmed cruise throttle (overwritten from the trim)
    thr_min: float = 0.0
    thr_max: float = 1.0
    edot_max: float = G * 2.5  # total-energy rate at full throttle above cruise, m^2/s^3
    k_thr: float = 0.5
    ki_thr: float = 0.05
    k_roll_thr: float = 0.25  # extra throttle per (1/cos(phi) - 1): a 30 deg turn costs ~25 % more power
    pitch_trim_rad: float = 0.0
    k_pitch: float = 1.0
    ki_pitch: float = 0.1
    pitch_max_rad: float = math.radians(15.0)
    pitch_min_rad: float = math.radians(-15.0)
    k_roll_pitch: float = 0.06  # nose-up per (1/cos(phi) - 1), rad: the higher alpha of a banked turn

    def as_array(self) -> np.ndarray:
        """The parameters in field order, as the compiled TECS step takes them (`_TECS_ORDER`)."""
        return np.array([getattr(self, f.name) for f in fields(self)], dtype=float)


# the order `_tecs` unpacks its parameter array in; checked against TecsParams' fields at import
_TECS_ORDER = ("tau_h_s", "tau_v_s", "climb_max_mps", "sink_max_mps", "accel_max_mps2", "thr_cruise", "thr_min",
               "thr_max", "edot_max", "k_thr", "ki_thr", "k_roll_thr", "pitch_trim_rad", "k_pitch", "ki_pitch",
               "pitch_max_rad", "pitch_min_rad", "k_roll_pitch")
if tuple(f.name for f in fields(TecsParams)) != _TECS_ORDER:
    raise ImportError("TecsParams' fields no longer match the order _tecs unpacks them in (_TECS_ORDER)")


class TecsState(NamedTuple):
    i_thr: float = 0.0
    i_pitch: float = 0.0


class TecsOutput(NamedTuple):
    throttle: float
    pitch_rad: float
    hdot_sp_mps: float
    edot_err: float


@jit()
def _tecs(h_sp_m, v_sp_mps, h_m, hdot_mps, v_mps, vdot_mps2, roll_rad, dt_s, i_thr, i_pitch, p, hdot_ff_mps,
          vdot_ff_mps2):
    (tau_h_s, tau_v_s, climb_max_mps, sink_max_mps, accel_max_mps2, thr_cruise, thr_min, thr_max, edot_max,
     k_thr, ki_thr, k_roll_thr, pitch_trim_rad, k_pitch, ki_pitch, pitch_max_rad, pitch_min_rad,
     k_roll_pitch) = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13],
                      p[14], p[15], p[16], p[17])
    hdot_sp = max(-sink_max_mps, min(climb_max_mps, hdot_ff_mps + (h_sp_m - h_m) / tau_h_s))
    vdot_sp = max(-accel_max_mps2, min(accel_max_mps2, vdot_ff_mps2 + (v_sp_mps - v_mps) / tau_v_s))
    v = max(v_mps, 5.0)
    edot_sp = G * hdot_sp + v * vdot_sp
    edot = G * hdot_mps + v * vdot_mps2
    bdot_sp = G * hdot_sp - v * vdot_sp
    bdot = G * hdot_mps - v * vdot_mps2
    e_err = (edot_sp - edot) / edot_max
    turn = 1.0 / max(math.cos(roll_rad), 0.5) - 1.0
    thr_ff = thr_cruise + edot_sp / edot_max * (thr_max - thr_cruise) + k_roll_thr * turn
    thr_raw = thr_ff + k_thr * e_err + i_thr
    if thr_min < thr_raw < thr_max or (thr_raw >= thr_max) == (e_err < 0):  # anti-windup
        i_thr = max(-0.5, min(0.5, i_thr + ki_thr * e_err * dt_s))
    thr = max(thr_min, min(thr_max, thr_raw))
    b_err = (bdot_sp - bdot) / (v * G)
    pitch_raw = pitch_trim_rad + bdot_sp / (v * G) + k_pitch * b_err + i_pitch + k_roll_pitch * turn
    if pitch_min_rad < pitch_raw < pitch_max_rad or (pitch_raw >= pitch_max_rad) == (b_err < 0):
        i_pitch = max(-0.2, min(0.2, i_pitch + ki_pitch * b_err * dt_s))
    pitch = max(pitch_min_rad, min(pitch_max_rad, pitch_raw))
    return thr, pitch, hdot_sp, e_err, i_thr, i_pitch


def tecs(h_sp_m: float, v_sp_mps: float, h_m: float, hdot_mps: float, v_mps: float, vdot_mps2: float,
         roll_rad: float, dt_s: float, st: TecsState, p: TecsParams | np.ndarray = TecsParams(),
         hdot_ff_mps: float = 0.0, vdot_ff_mps2: float = 0.0) -> tuple[TecsOutput, TecsState]:
    """One TECS step: throttle from the total energy rate error, pitch from the energy balance rate error.

    hdot_ff / vdot_ff: the shaped setpoints' own rates, added to the demands before the clip. `p` may be
    the parameters' `as_array()`, which a caller stepping every tick keeps to save the conversion."""
    arr = p if isinstance(p, np.ndarray) else p.as_array()
    thr, pitch, hdot_sp, e_err, i_thr, i_pitch = _tecs(
        float(h_sp_m), float(v_sp_mps), float(h_m), float(hdot_mps), float(v_mps), float(vdot_mps2),
        float(roll_rad), float(dt_s), float(st.i_thr), float(st.i_pitch), arr, float(hdot_ff_mps),
        float(vdot_ff_mps2))
    return TecsOutput(thr, pitch, hdot_sp, e_err), TecsState(i_thr, i_pitch)


# --- the compiled guidance step ------------------------------------------------------------------------

# The autopilot's state the compiled step carries from tick to tick, in one array (index names):
# the complementary-filtered airspeed and its integrator, the speed rate TECS feeds back, TECS's two
# integrators, whether the speed filter has started, and the last cross-track error (metres, > 0 right).
G_V_F, G_V_I, G_VDOT, G_I_THR, G_I_PITCH, G_STARTED, G_XTRACK = range(7)
GUIDE_STATE_SIZE = 7


# The guidance step's parameters, in one array (index names): L1's period, damping and bank limit, the
# loiter's course time constant, the speed filter's omega and the speed rate's low-pass time constant (the
# attitude setpoint's bank limit is an argument: the climb-out and the search differ).
P_PERIOD, P_DAMPING, P_L1_BANK, P_LOITER_TAU, P_OMEGA, P_VDOT_TAU = range(6)


def guide_params(l1: L1Params, omega: float, vdot_tau_s: float) -> np.ndarray:
    """The parameter array `_guide` takes (P_* indices)."""
    return np.array([l1.period_s, l1.damping, l1.bank_max_rad, l1.loiter_tau_s, omega, vdot_tau_s])


@jit()
def _guide(g, p, tecs_p, loiter, a_e, a_n, b_e, b_n, radius_m, direction, h_ref_m, hdot_ff_mps, v_ref_mps,
           vdot_ff_mps2, bank_lim_rad, thr_fixed, dt_s, accel_x_mps2, has_accel, t_s, pos_e, pos_n, alt_m, vel_e,
           vel_n, climb_mps, v_air_mps, roll_rad, pitch_rad, yaw_rad):
    """One guidance tick after the navigator: the speed filter, L1 (a track a -> b, or a loiter about b) and
    TECS, in one compiled call. The estimate comes last, as the fields of the autopilot's NavState. Updates the
    state array g (G_* indices) and returns (bank, pitch, throttle); bank is clipped to bank_lim_rad and the
    throttle is thr_fixed when that is >= 0 (the climb-out's full throttle, or 0 with the motor stopped). The
    filter and the speed rate are the autopilot's (its docstring); p holds the parameters (P_* indices)."""
    vdot = accel_x_mps2 - G * math.sin(pitch_rad) if has_accel else 0.0
    omega = p[P_OMEGA]
    if g[G_STARTED] == 0.0:
        g[G_V_F] = v_air_mps
        g[G_V_I] = 0.0
        g[G_STARTED] = 1.0
    else:
        err = v_air_mps - g[G_V_F]
        g[G_V_I] += err * omega * omega * dt_s
        g[G_V_F] += (g[G_V_I] + vdot + err * omega * 1.4142135623730951) * dt_s
    a = min(1.0, dt_s / p[P_VDOT_TAU])
    g[G_VDOT] += a * (vdot + g[G_V_I] - g[G_VDOT])
    if loiter:
        _, bank, xtrack, _ = _l1_loiter(b_e, b_n, radius_m, direction, pos_e, pos_n, vel_e, vel_n, p[P_PERIOD],
                                        p[P_DAMPING], p[P_L1_BANK], p[P_LOITER_TAU])
    else:
        _, bank, xtrack, _ = _l1_track(a_e, a_n, b_e, b_n, pos_e, pos_n, vel_e, vel_n, p[P_PERIOD], p[P_DAMPING],
                                       p[P_L1_BANK])
    g[G_XTRACK] = xtrack
    thr, pitch, _, _, i_thr, i_pitch = _tecs(h_ref_m, v_ref_mps, alt_m, climb_mps, g[G_V_F], g[G_VDOT], roll_rad,
                                             dt_s, g[G_I_THR], g[G_I_PITCH], tecs_p, hdot_ff_mps, vdot_ff_mps2)
    g[G_I_THR] = i_thr
    g[G_I_PITCH] = i_pitch
    if thr_fixed >= 0.0:
        thr = thr_fixed
    return max(-bank_lim_rad, min(bank_lim_rad, bank)), pitch, thr


# --- setpoint shaping ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ShaperLimits:
    rate_max: float  # per second, in the setpoint's unit
    rate_min: float  # the (positive) limit on the falling rate
    acc_max: float
    jerk_max: float


ALTITUDE_LIMITS = ShaperLimits(rate_max=2.0, rate_min=2.0, acc_max=0.5, jerk_max=0.5)  # m/s, m/s^2, m/s^3
AIRSPEED_LIMITS = ShaperLimits(rate_max=0.8, rate_min=0.8, acc_max=0.5, jerk_max=1.0)


def altitude_limits(p: TecsParams) -> ShaperLimits:
    """Altitude shaping inside TECS's climb and sink limits (80 %: TECS keeps headroom to correct)."""
    return ShaperLimits(0.8 * p.climb_max_mps, 0.8 * p.sink_max_mps, ALTITUDE_LIMITS.acc_max,
                        ALTITUDE_LIMITS.jerk_max)


class SetpointShaper:
    """One-DoF jerk-limited setpoint (ruckig). `update(target, t)` returns (x, xdot, xddot) at time t."""

    def __init__(self, limits: ShaperLimits):
        from ruckig import InputParameter, Ruckig, Trajectory

        self._otg = Ruckig(1)
        self._inp = InputParameter(1)
        self.set_limits(limits)
        self._traj = Trajectory(1)
        self._target: float | None = None
        self._t0 = 0.0
        self._state = (0.0, 0.0, 0.0)
        self._moving = False
        self.solves = 0

    def set_limits(self, limits: ShaperLimits) -> None:
        """New rate, acceleration and jerk limits, used from the next setpoint change on."""
        self.limits = limits
        self._inp.max_velocity = [limits.rate_max]
        self._inp.min_velocity = [-limits.rate_min]
        self._inp.max_acceleration = [limits.acc_max]
        self._inp.max_jerk = [limits.jerk_max]

    def reset(self, value: float) -> None:
        """Hold value with no motion (a start, or a mode that flies its own setpoint)."""
        self._target = value
        self._state = (value, 0.0, 0.0)
        self._moving = False

    def update(self, target: float, t_s: float) -> tuple[float, float, float]:
        if self._target is None:
            self.reset(target)
        elif target != self._target:
            if self._moving:  # re-plan from where the shaped setpoint is now, with its rate and acceleration
                self._sample(t_s)
            x, v, a = self._state
            inp = self._inp
            inp.current_position, inp.current_velocity, inp.current_acceleration = [x], [v], [a]
            inp.target_position, inp.target_velocity, inp.target_acceleration = [target], [0.0], [0.0]
            self._otg.calculate(inp, self._traj)
            self.solves += 1
            self._target, self._t0, self._moving = target, t_s, True
        if self._moving:
            self._sample(t_s)
        return self._state

    def _sample(self, t_s: float) -> None:
        tr = self._traj
        dt = t_s - self._t0
        if dt >= tr.duration:
            self._state = (self._target, 0.0, 0.0)
            self._moving = False
            return
        p, v, a = tr.at_time(dt)
        self._state = (p[0], v[0], a[0])
