"""The autopilot, split as PX4 splits it: estimator -> navigator -> guidance -> control, with a commander.

    estimator  (estimator.py)  sensors -> NavState (truth pass-through or a Kalman filter)
    navigator  (navigator.py)  mission items, acceptance, loiter, RTL          -> NavSetpoint
    guidance   (guidance.py)   L1 lateral guidance and TECS (pure functions)   -> AttitudeSetpoint
    control    (control.py)    attitude limits; the attitude loops themselves run inside JSBSim
                               (aircraft/sar_uav/systems/sar_uav_autopilot.xml) or, for the point-mass
                               model, as a first-order roll response
    commander  (commander.py)  modes TAKEOFF / AUTO / LOITER / RTL, energy and geofence failsafes, failures

Takeoff (`start_takeoff`, ArduPlane's NAV_TAKEOFF after a catapult or hand launch): wings held near level
(bank limited to TAKEOFF_BANK_MAX) on the launch heading by L1 on a line from the launch point, full
throttle, and TECS pitch with the altitude setpoint at the search altitude, so the climb demand sits at
TECS's climb limit and pitch trades the surplus against speed. Within TAKEOFF_DONE_M of the search
altitude the mode becomes AUTO (LOITER without a mission) and the first leg starts where the aircraft is.

`Autopilot` wires the stages for one guidance tick; every flight model that flies (pointmass, jsbsim) uses
the same object, so the two models differ only in the plant.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

from cosim.autopilot import commander as _cmd
from cosim.autopilot.control import AttitudeLimits, AttitudeSetpoint
from cosim.autopilot.guidance import (AIRSPEED_LIMITS, L1Params, SetpointShaper, TecsParams, TecsState,
                                     _l1_loiter, _l1_track, _tecs, altitude_limits, l1_track)
from cosim.autopilot.navigator import LOITER_RADIUS_M, Navigator, NavSetpoint
from cosim.flight import energy as _energy

TAKEOFF_BANK_MAX_RAD = math.radians(15.0)  # ArduPlane limits roll near the ground (LEVEL_ROLL_LIMIT 5 deg)
TAKEOFF_DONE_M = 5.0
TAKEOFF_LINE_M = 10_000.0
# DO_CHANGE_SPEED is clamped to the airframe's envelope (ArduPlane clamps to AIRSPEED_MIN/MAX likewise)
AIRSPEED_MIN_MPS = 13.0
AIRSPEED_MAX_MPS = 28.0


class NavState(NamedTuple):
    """The estimated vehicle state the autopilot flies on (local frame, SI). A NamedTuple, not a frozen
    dataclass: the flight models build two per guidance tick, and a tuple is 4x cheaper to make."""

    t_s: float
    east_m: float
    north_m: float
    alt_m: float
    vel_e_mps: float  # ground velocity
    vel_n_mps: float
    climb_mps: float
    airspeed_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float


class Autopilot:
    def __init__(self, airspeed_mps: float, altitude_m: float, battery, home=(0.0, 0.0),
                 area_half_size_m: float | None = None, loiter_radius_m: float = LOITER_RADIUS_M,
                 l1: L1Params = L1Params(), tecs_params: TecsParams = TecsParams(),
                 limits: AttitudeLimits = AttitudeLimits()):
        self.airspeed_mps = airspeed_mps  # the TECS airspeed setpoint (the mission may change it)
        self.cruise_airspeed_mps = airspeed_mps
        self.altitude_m = altitude_m
        self.battery = battery
        self.home = (float(home[0]), float(home[1]))
        self.area_half_size_m = area_half_size_m
        self.l1 = replace(l1, bank_max_rad=min(l1.bank_max_rad, limits.bank_max_rad))
        self.limits = limits
        self.navigator = Navigator(altitude_m, self.home[0], self.home[1], loiter_radius_m)
        self.commander = _cmd.Commander()
        self._tecs = TecsState()
        self._v_prev: float | None = None
        self._vdot = 0.0
        self.setpoint: NavSetpoint | None = None
        self.crosstrack_m = 0.0
        self._takeoff: tuple[float, float, float] | None = None  # launch east, north, heading
        # jerk-limited altitude and airspeed setpoints (ruckig; solved only when a setpoint changes)
        self.alt_shaper = SetpointShaper(altitude_limits(tecs_params))
        self.speed_shaper = SetpointShaper(AIRSPEED_LIMITS)
        self.alt_shaper.reset(altitude_m)
        self.speed_shaper.reset(airspeed_mps)
        self.tecs_params = tecs_params  # also the compiled step's parameter array

    @property
    def tecs_params(self) -> TecsParams:
        return self._tecs_params

    @tecs_params.setter
    def tecs_params(self, params: TecsParams) -> None:
        # the compiled TECS step reads an array and the altitude shaper the climb/sink limits: both follow here,
        # so new parameters reach every part of the autopilot, not only the climb-out (which reads them live)
        self._tecs_params = params
        self._tecs_arr = params.as_array()
        self.alt_shaper.set_limits(altitude_limits(params))

    def start_takeoff(self, east_m: float, north_m: float, heading_rad: float) -> None:
        """Climb out from a launch at (east, north) on heading_rad; the mission follows at altitude."""
        self._takeoff = (east_m, north_m, heading_rad)
        self.commander.mode = _cmd.TAKEOFF

    @property
    def mode(self) -> str:
        return self.commander.mode

    def set_mission(self, waypoints, east_m: float, north_m: float) -> None:
        if self.commander.mode == _cmd.RTL:
            return  # the failsafe owns the aircraft
        self.navigator.set_mission(waypoints, east_m, north_m)
        if self.commander.mode != _cmd.TAKEOFF:  # the climb-out finishes first
            self.commander.mode = _cmd.AUTO if waypoints else _cmd.LOITER

    def failsafes(self, s: NavState, energy_left_wh: float, energy_home_wh: float) -> None:
        if self.commander.mode == _cmd.RTL:
            return
        reason = None
        if _energy.rtl_due(energy_left_wh, energy_home_wh, self.battery):
            reason = "energy reserve"
        elif _cmd.outside_area(s.east_m, s.north_m, *self.home, self.area_half_size_m):
            reason = "left area"
        if reason is not None and self.commander.order_rtl(reason):
            self.navigator.return_to_launch(s.east_m, s.north_m)

    @property
    def home_reached(self) -> bool:
        return self.commander.mode == _cmd.RTL and self.navigator.loiter_centre is not None

    def update(self, s: NavState, dt_s: float) -> tuple[AttitudeSetpoint, int]:
        """One guidance tick: navigator -> L1 + TECS. Returns the attitude setpoint and waypoints reached."""
        if self.commander.mode == _cmd.TAKEOFF:
            if s.alt_m < self.altitude_m - TAKEOFF_DONE_M:
                return self._climb_out(s, dt_s), 0
            nav = self.navigator
            nav.prev = (s.east_m, s.north_m)
            self.alt_shaper.reset(s.alt_m)  # shape the last metres from where the climb-out left off
            self.commander.mode = _cmd.AUTO if not nav.complete else _cmd.LOITER
            if nav.complete and nav.loiter_centre is None:
                nav.loiter_centre = (s.east_m, s.north_m)
        vg = math.hypot(s.vel_e_mps, s.vel_n_mps)
        l1_m = self.l1.damping * self.l1.period_s * max(vg, 1.0) / math.pi
        sp, reached = self.navigator.update(s.east_m, s.north_m, s.t_s, l1_m)
        self.setpoint = sp
        # DO_CHANGE_SPEED: the shaper ramps TECS to the new setpoint, within what the airframe flies
        wanted = self.navigator.speed_mps
        v_sp = self.cruise_airspeed_mps if wanted is None else min(max(wanted, AIRSPEED_MIN_MPS), AIRSPEED_MAX_MPS)
        self.airspeed_mps = v_sp
        if self.commander.mode == _cmd.AUTO and self.navigator.complete:
            self.commander.mode = _cmd.LOITER
        # the compiled L1 and TECS steps, called directly (l1_track / tecs are their typed faces)
        p = self.l1
        # (floats: a mission's integer or numpy coordinates would each compile another specialisation)
        if sp.kind == "track":
            _, bank, self.crosstrack_m, _ = _l1_track(float(sp.prev_e), float(sp.prev_n), float(sp.next_e),
                                                      float(sp.next_n), s.east_m, s.north_m, s.vel_e_mps,
                                                      s.vel_n_mps, p.period_s, p.damping, p.bank_max_rad)
        else:
            _, bank, self.crosstrack_m, _ = _l1_loiter(float(sp.next_e), float(sp.next_n), float(sp.radius_m),
                                                       float(sp.direction), s.east_m, s.north_m, s.vel_e_mps,
                                                       s.vel_n_mps, p.period_s, p.damping, p.bank_max_rad,
                                                       p.loiter_tau_s)
        thr, pitch = self._tecs_step(float(sp.alt_m), s, dt_s, shaped=True)
        lim = self.limits.bank_max_rad
        return AttitudeSetpoint(max(-lim, min(lim, bank)), pitch, thr), reached

    def _tecs_step(self, alt_sp_m: float, s: NavState, dt_s: float, shaped: bool = False) -> tuple[float, float]:
        """(throttle, pitch) from one TECS step towards alt_sp_m and the airspeed setpoint."""
        v = s.airspeed_mps
        if self._v_prev is not None and dt_s > 0:
            a = min(1.0, dt_s / 0.5)  # 0.5 s low-pass on the differentiated airspeed
            self._vdot += a * ((v - self._v_prev) / dt_s - self._vdot)
        self._v_prev = v
        if shaped:
            h_ref, hdot_ff, _ = self.alt_shaper.update(alt_sp_m, s.t_s)
            v_ref, vdot_ff, _ = self.speed_shaper.update(self.airspeed_mps, s.t_s)
        else:
            h_ref, hdot_ff, v_ref, vdot_ff = alt_sp_m, 0.0, self.airspeed_mps, 0.0
        st = self._tecs
        thr, pitch, _, _, i_thr, i_pitch = _tecs(float(h_ref), float(v_ref), s.alt_m, s.climb_mps, v, self._vdot,
                                                 s.roll_rad, dt_s, st.i_thr, st.i_pitch, self._tecs_arr,
                                                 float(hdot_ff), float(vdot_ff))
        self._tecs = TecsState(i_thr, i_pitch)
        return thr, pitch

    def _climb_out(self, s: NavState, dt_s: float) -> AttitudeSetpoint:
        e0, n0, hdg = self._takeoff
        lat = l1_track(e0, n0, e0 + TAKEOFF_LINE_M * math.sin(hdg), n0 + TAKEOFF_LINE_M * math.cos(hdg),
                       s.east_m, s.north_m, s.vel_e_mps, s.vel_n_mps, self.l1)
        self.setpoint = NavSetpoint("track", e0, n0, e0 + TAKEOFF_LINE_M * math.sin(hdg),
                                    n0 + TAKEOFF_LINE_M * math.cos(hdg), self.altitude_m)
        self.crosstrack_m = lat.crosstrack_m
        _, pitch = self._tecs_step(self.altitude_m, s, dt_s)
        bank = max(-TAKEOFF_BANK_MAX_RAD, min(TAKEOFF_BANK_MAX_RAD, lat.bank_rad))
        return AttitudeSetpoint(bank, pitch, self.tecs_params.thr_max)


__all__ = ["Autopilot", "NavState"]
