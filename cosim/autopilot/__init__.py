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

Modes belong to the commander: `request_mode(mode, source)` asks it and, when it agrees, moves the navigator
(RTL: track home; LOITER: circle here). The autopilot's own requests (the end of the climb-out, the end of the
mission) use the source "autopilot"; a new mission "mission"; the failsafes "energy" / "area".

Speed for TECS (as ArduPilot's AP_TECS::_update_speed): a second-order complementary filter of the pitot
airspeed and the longitudinal acceleration, omega = SPEED_FILTER_OMEGA (TECS_SPDCMP_OMEGA, 2 rad/s),

    e = V_pitot - V_f,   I += e omega^2 dt,   V_f += (I + Vdot_acc + e omega sqrt 2) dt,
    Vdot_acc = f_x - g sin(theta)        (body-x specific force from the accelerometer, minus gravity)

and TECS flies V_f with the speed rate Vdot_acc + I (I converges on minus the accelerometer's bias), low-passed
with VDOT_TAU_S,
so TECS's speed rate comes from the accelerometer, not from differentiating pitot noise (which left the
aircraft 0.4 m/s slow and 0.5-1 m low on the Kalman estimate).

Return speed: in RTL the airspeed setpoint is `rtl_airspeed_mps`, the flight model's best-range return
airspeed for the wind on the way home (cosim.flight.energy.plan_return). With the motor stopped (an empty
battery) throttle is held at zero and the altitude setpoint is the surface: TECS's pitch keeps the speed
while the aircraft glides down.

Parameters a ground station may read and set are declared here beside what they change (`params`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from cosim.autopilot import commander as _cmd
from cosim.autopilot.control import AttitudeLimits, AttitudeSetpoint
from cosim.autopilot.guidance import (AIRSPEED_LIMITS, G_XTRACK, GUIDE_STATE_SIZE, L1Params, SetpointShaper,
                                     TecsParams, _guide, altitude_limits, guide_params)
from cosim.autopilot.navigator import LOITER_RADIUS_M, Navigator, NavSetpoint
from cosim.autopilot.params import Param, ParamTable

TAKEOFF_BANK_MAX_RAD = math.radians(15.0)  # ArduPlane limits roll near the ground (LEVEL_ROLL_LIMIT 5 deg)
TAKEOFF_DONE_M = 5.0
TAKEOFF_LINE_M = 10_000.0
# DO_CHANGE_SPEED is clamped to the airframe's envelope (ArduPlane clamps to AIRSPEED_MIN/MAX likewise)
AIRSPEED_MIN_MPS = 13.0
AIRSPEED_MAX_MPS = 28.0
SPEED_FILTER_OMEGA = 2.0  # rad/s, ArduPilot TECS_SPDCMP_OMEGA default
VDOT_TAU_S = 0.5  # low-pass on the speed rate TECS feeds back
BANK_LIMITS_DEG = (35.0, 45.0)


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
        # the compiled guidance step's state (guidance.G_*): speed filter, TECS integrators, cross-track error
        self._g = np.zeros(GUIDE_STATE_SIZE)
        self.rtl_airspeed_mps: float | None = None  # best-range return airspeed (set by the flight model)
        self.motor_off = False  # the battery is empty: no thrust, glide to the surface
        self.setpoint: NavSetpoint | None = None
        self._takeoff: tuple[float, float, float] | None = None  # launch east, north, heading
        # jerk-limited altitude and airspeed setpoints (ruckig; solved only when a setpoint changes)
        self.alt_shaper = SetpointShaper(altitude_limits(tecs_params))
        self.speed_shaper = SetpointShaper(AIRSPEED_LIMITS)
        self.alt_shaper.reset(altitude_m)
        self.speed_shaper.reset(airspeed_mps)
        self.tecs_params = tecs_params  # also the compiled step's parameter array
        self.params = self._param_table()

    @property
    def l1(self) -> L1Params:
        return self._l1

    @l1.setter
    def l1(self, l1: L1Params) -> None:
        self._l1 = l1  # the compiled guidance step reads its parameters from an array: it follows here
        self._guide_p = guide_params(l1, SPEED_FILTER_OMEGA, VDOT_TAU_S)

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

    def _param_table(self) -> ParamTable:
        """The parameters a ground station sees, each bound to the value in force (names as PX4's)."""
        nav = self

        def set_l1(v):
            nav.l1 = replace(nav.l1, period_s=v)

        def set_bank(v):
            nav.limits = replace(nav.limits, bank_max_rad=math.radians(v))
            nav.l1 = replace(nav.l1, bank_max_rad=math.radians(v))

        def set_trim(v):
            nav.cruise_airspeed_mps = v

        def set_acc(v):
            nav.navigator.wp_radius_m = v

        def set_loiter(v):
            nav.navigator.loiter_radius_m = v

        def set_bat_act(v):
            nav.commander.energy_failsafe = v == 3.0

        return ParamTable([
            Param("NAV_ACC_RAD", lambda: nav.navigator.wp_radius_m, set_acc, 5.0, 500.0,
                  "waypoint acceptance radius for a 90 deg turn (ArduPlane WP_RADIUS)", "m"),
            Param("NAV_LOITER_RAD", lambda: nav.navigator.loiter_radius_m, set_loiter, 40.0, 1000.0,
                  "loiter and RTL circle radius", "m"),
            Param("FW_AIRSPD_TRIM", lambda: nav.cruise_airspeed_mps, set_trim, AIRSPEED_MIN_MPS, AIRSPEED_MAX_MPS,
                  "cruise airspeed", "m/s"),
            Param("FW_R_LIM", lambda: math.degrees(nav.limits.bank_max_rad), set_bank, *BANK_LIMITS_DEG,
                  "bank limit", "deg"),
            Param("FW_L1_PERIOD", lambda: nav.l1.period_s, set_l1, 10.0, 30.0, "L1 period", "s"),
            Param("RTL_RETURN_ALT", lambda: nav.navigator.altitude_m, None,
                  doc="RTL flies at the search altitude above home"),
            Param("BAT_CRIT_THR", lambda: nav.battery.reserve_fraction, None,
                  doc="energy reserve fraction kept for the return; fixed by the battery variant"),
            Param("GF_ACTION", lambda: 3.0, None, doc="geofence breach action: 3 = return to launch"),
            Param("COM_LOW_BAT_ACT", lambda: 3.0 if nav.commander.energy_failsafe else 0.0, set_bat_act,
                  doc="energy failsafe: 3 = return when the reserve is reached, 0 = warn only (fly until empty)",
                  allowed=(0.0, 3.0)),
        ])

    def start_takeoff(self, east_m: float, north_m: float, heading_rad: float) -> None:
        """Climb out from a launch at (east, north) on heading_rad; the mission follows at altitude."""
        self._takeoff = (east_m, north_m, heading_rad)
        self.commander.request(_cmd.TAKEOFF, "autopilot")

    @property
    def mode(self) -> str:
        return self.commander.mode

    def set_mission(self, waypoints, east_m: float, north_m: float, source: str = "mission") -> bool:
        """A new mission; False (and nothing changes) when the commander keeps the aircraft in RTL."""
        waypoints = list(waypoints)
        cmd = self.commander
        if cmd.mode == _cmd.TAKEOFF:  # the climb-out finishes first, then flies this mission
            self.navigator.set_mission(waypoints, east_m, north_m)
            return True
        if not self.request_mode(_cmd.AUTO if waypoints else _cmd.LOITER, source, east_m, north_m, move=False):
            return False
        self.navigator.set_mission(waypoints, east_m, north_m)
        return True

    def request_mode(self, mode: str, source: str, east_m: float, north_m: float, reason: str | None = None,
                     move: bool = True) -> bool:
        """Ask the commander for a mode; when it agrees, the navigator follows (move=False: the caller moves
        it). True if the mode is now `mode`."""
        before = self.commander.mode
        if not self.commander.request(mode, source, reason):
            return False
        nav = self.navigator
        if mode == _cmd.RTL:
            nav.return_to_launch(east_m, north_m)
        elif before == _cmd.RTL:
            nav.rtl = False  # a ground station took the aircraft out of its own RTL
            nav.prev = (east_m, north_m)
        if move and mode == _cmd.LOITER:
            nav.set_mission([], east_m, north_m)  # circle here
        return True

    def failsafes(self, s: NavState, energy_left_wh: float, ret, margin: float) -> None:
        """The commander's checks this tick; a failsafe it raises becomes an RTL request with its source."""
        source = self.commander.failsafes(s.t_s, s.east_m, s.north_m, self.home, self.area_half_size_m,
                                          energy_left_wh, ret, self.battery.reserve_wh, margin,
                                          self.home_accept_m)
        if source is not None:
            self.request_mode(_cmd.RTL, source, s.east_m, s.north_m)

    @property
    def home_accept_m(self) -> float:
        return self.navigator.loiter_radius_m + _cmd.HOME_ACCEPT_MARGIN_M

    def steady_setpoint(self) -> tuple[NavSetpoint, int, float, float, float, float] | None:
        """What `update` flies while nothing changes: (setpoint, gate, radius, turn, least radius, airspeed
        setpoint), the first five from the navigator's `steady`, or None when this tick may decide something
        (the climb-out, a mission just done, a navigator state that moves). Records the setpoint and airspeed
        as `update` would."""
        mode = self.commander.mode
        if mode == _cmd.TAKEOFF:
            return None
        nav = self.navigator
        st = nav.steady()
        if st is None or (mode == _cmd.AUTO and nav.complete):
            return None
        self.setpoint = st[0]
        v_sp = self._airspeed_setpoint(mode)
        return (*st, float(v_sp))

    def _airspeed_setpoint(self, mode: str) -> float:
        """DO_CHANGE_SPEED's airspeed within what the airframe flies, the best-range return speed in RTL, else the
        cruise speed; recorded as `airspeed_mps`."""
        wanted = self.navigator.speed_mps
        if mode == _cmd.RTL and self.rtl_airspeed_mps is not None:
            wanted = self.rtl_airspeed_mps  # the speed the return's energy was planned for (faster into a headwind)
        v_sp = self.cruise_airspeed_mps if wanted is None else min(max(wanted, AIRSPEED_MIN_MPS), AIRSPEED_MAX_MPS)
        self.airspeed_mps = v_sp
        return v_sp

    @property
    def crosstrack_m(self) -> float:
        """The last tick's cross-track error (m, > 0 right of the track; on a loiter, outside the circle)."""
        return float(self._g[G_XTRACK])

    def update(self, s: NavState, dt_s: float, accel_x_mps2: float | None = None) -> tuple[AttitudeSetpoint, int]:
        """One guidance tick: navigator -> L1 + TECS. Returns the attitude setpoint and waypoints reached.

        accel_x_mps2: the accelerometer's body-x specific force, for TECS's speed rate (None: no IMU)."""
        cmd = self.commander
        if cmd.mode == _cmd.TAKEOFF:
            if s.alt_m < self.altitude_m - TAKEOFF_DONE_M and not self.motor_off:
                return self._climb_out(s, dt_s, accel_x_mps2), 0
            nav = self.navigator
            nav.prev = (s.east_m, s.north_m)
            self.alt_shaper.reset(s.alt_m)  # shape the last metres from where the climb-out left off
            cmd.request(_cmd.AUTO if not nav.complete else _cmd.LOITER, "autopilot")
            if nav.complete and nav.loiter_centre is None:
                nav.loiter_centre = (s.east_m, s.north_m)
        p = self.l1
        vg = math.hypot(s.vel_e_mps, s.vel_n_mps)
        l1_m = p.damping * p.period_s * max(vg, 1.0) / math.pi
        nav = self.navigator
        sp, reached = nav.update(s.east_m, s.north_m, s.t_s, l1_m)
        self.setpoint = sp
        # DO_CHANGE_SPEED: the shaper ramps TECS to the new setpoint, within what the airframe flies
        mode = cmd.mode
        v_sp = self._airspeed_setpoint(mode)
        if mode == _cmd.AUTO and nav.complete:
            cmd.request(_cmd.LOITER, "autopilot")
        # jerk-limited setpoints; with the motor stopped the altitude setpoint is the surface (a glide)
        h_ref, hdot_ff, _ = self.alt_shaper.update(0.0 if self.motor_off else float(sp.alt_m), s.t_s)
        v_ref, vdot_ff, _ = self.speed_shaper.update(v_sp, s.t_s)
        # (floats: a mission's integer or numpy coordinates would each compile another specialisation)
        bank, pitch, thr = _guide(self._g, self._guide_p, self._tecs_arr, sp.kind != "track", float(sp.prev_e),
                                  float(sp.prev_n), float(sp.next_e), float(sp.next_n), float(sp.radius_m),
                                  float(sp.direction), float(h_ref), float(hdot_ff), float(v_ref), float(vdot_ff),
                                  self.limits.bank_max_rad,
                                  0.0 if self.motor_off else -1.0, dt_s,
                                  0.0 if accel_x_mps2 is None else accel_x_mps2, accel_x_mps2 is not None, *s)
        return AttitudeSetpoint(bank, pitch, thr), reached

    def _climb_out(self, s: NavState, dt_s: float, accel_x_mps2: float | None) -> AttitudeSetpoint:
        """NAV_TAKEOFF: L1 on the launch line with the bank held near level, full throttle, TECS pitch towards
        the search altitude (unshaped: the climb demand sits at TECS's climb limit)."""
        e0, n0, hdg = self._takeoff
        e1, n1 = e0 + TAKEOFF_LINE_M * math.sin(hdg), n0 + TAKEOFF_LINE_M * math.cos(hdg)
        self.setpoint = NavSetpoint("track", e0, n0, e1, n1, self.altitude_m)
        bank, pitch, thr = _guide(self._g, self._guide_p, self._tecs_arr, False, e0, n0, e1, n1, 0.0, 1.0,
                                  float(self.altitude_m), 0.0, float(self.airspeed_mps), 0.0, TAKEOFF_BANK_MAX_RAD,
                                  0.0 if self.motor_off else self.tecs_params.thr_max, dt_s,
                                  0.0 if accel_x_mps2 is None else accel_x_mps2, accel_x_mps2 is not None, *s)
        return AttitudeSetpoint(bank, pitch, thr)


__all__ = ["Autopilot", "NavState"]
