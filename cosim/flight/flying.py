"""The flying tick: one loop for every flight model that flies, the physics behind a small plant protocol.

Each guidance tick (guidance_hz, 10 Hz as ArduPlane's navigation and TECS) runs, in this order:

    wind      every wind_update_s: the forcing's wind at the aircraft -> the plant; the way home is re-planned
              (energy.plan_return: wind triangle along the home track, best-range airspeed, climb)
    health    the plant's health sample -> the commander (sea impact, stall/spin, non-finite state)
    commander failsafes and ends: energy reserve / area RTL, cannot return, returned home, time limit
    estimator the estimate the autopilot flies on (truth or the GPS/IMU Kalman filter)
    autopilot navigator -> L1 + TECS -> attitude setpoint (throttle 0 with the motor stopped)
    plant     holds the setpoint for one tick (JSBSim: physics_hz / guidance_hz steps; point mass: integrated)
    battery   trapezoid of the electrical power over the tick, never below zero; at zero the motor stops

The wind comes first because it is the world's, not the aircraft's: it changes whatever the aircraft's health,
and a wind update alone leaves the tick one where nothing is decided. A tick where nothing is decided (most of
them, the wind updates' included) runs the health, commander, estimator and autopilot steps above
as one compiled call (cosim.autopilot.step, parameters from `_steady_setup`); any other tick runs through
the Python objects, which make every decision. Both fly the same flight to the last bit (`compiled_tick`).

A `Plant` is the physics only: its true state, the accelerometer's specific force, a health sample, the wind,
one tick under a setpoint and the electrical power. `JSBSimPlant` (cosim.flight.jsbsim) and `PointMassPlant`
(cosim.flight.pointmass) implement it; `FlyingModel` is everything else, once. A sensor frame is
guidance_hz / frame_hz ticks; `step()` returns its `Frame` with the footprint from `footprint_fn(prev, pose)`.

Every flight ends: battery exhausted (ditched), sea impact or another failure, home reached, cannot return,
mission complete (the loop's decision), or `max_flight_s` of simulated time ("time limit", failed).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from datetime import datetime, timedelta
from functools import lru_cache
from typing import NamedTuple, Protocol

import numpy as np

from cosim.autopilot import Autopilot, NavState
from cosim.autopilot import commander as _cmd
from cosim.autopilot import control as _ctl
from cosim.autopilot import estimator as _est
from cosim.autopilot import step as _step
from cosim.autopilot.guidance import TecsParams
from cosim.autopilot.navigator import LOITER_RADIUS_M
from cosim.flight import Frame
from cosim.flight import aircraft as ac
from cosim.flight import energy as _energy
from cosim.geo import LocalFrame
from cosim.sensor import RectFootprint

STARTS = ("air", "takeoff")
TURBULENCE_LEVELS = ("off", "light", "moderate", "severe")
# Catapult or hand launch from the home point on the shore (JSBSim's ground plane, at 0 ft, is the sea
# level): released wings level at 3 m with 1.25 x the 12 m/s stall speed, then the TAKEOFF climb-out.
LAUNCH_HEIGHT_M = 3.0
LAUNCH_AIRSPEED_MPS = 15.0
LAUNCH_CALM_MPS = 1.0  # below this wind a launch keeps its default heading (north)
FLIGHT_TIME_LIMIT_FACTOR = 3.0  # max_flight_s default: this times the battery's design endurance
POWER_CURVE_SPEEDS_MPS = tuple(float(v) for v in range(13, 29))  # trimmed until trim fails or throttle is high
RETURN_THROTTLE_MAX = 0.95  # the return plans only speeds trimmed at or below this throttle (gust headroom)


class Pose(NamedTuple):
    """True pose handed to the footprint function (local frame, SI)."""

    t_s: float
    east_m: float
    north_m: float
    alt_m: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float


class Cruise(NamedTuple):
    """The plant's trimmed level cruise at the search airspeed and altitude."""

    power_w: float
    throttle: float
    pitch_rad: float
    mass_kg: float


class Plant(Protocol):
    t_s: float

    def state(self) -> NavState:
        """The true state now (local frame, SI)."""

    def latlon(self) -> tuple[float, float]: ...

    def imu(self) -> tuple[float, float, float]:
        """The specific force at the CG in body axes (m/s^2), as the accelerometer measures it."""

    def health(self) -> tuple[float, bool, float, float, bool]:
        """(height above the sea m, a contact wet, alpha rad, roll rate rad/s, state finite)."""

    def set_wind(self, wind_e_mps: float, wind_n_mps: float, lat: float, lon: float) -> None: ...

    def apply(self, sp: _ctl.AttitudeSetpoint, dt_s: float, limits: _ctl.AttitudeLimits) -> None:
        """Hold the attitude setpoint for dt_s (one guidance tick)."""

    def power_w(self) -> float:
        """Electrical power drawn now (W)."""


def square_footprint(side_m: float = 100.0):
    """A stand-in footprint function: a square of side_m centred under the aircraft."""
    return lambda prev, pose: RectFootprint.square(pose.east_m, pose.north_m, side_m)


def check_rates(physics_hz: int, guidance_hz: int, frame_hz: int) -> None:
    if physics_hz <= 0 or guidance_hz <= 0 or frame_hz <= 0:
        raise ValueError("physics_hz, guidance_hz and frame_hz must be positive integers")
    if physics_hz % guidance_hz or guidance_hz % frame_hz:
        raise ValueError(f"guidance_hz ({guidance_hz}) must divide physics_hz ({physics_hz}) and frame_hz "
                         f"({frame_hz}) must divide guidance_hz")


def battery_hours(battery: ac.Battery) -> int:
    return next(h for h, b in ac.BATTERIES.items() if b is battery)


@lru_cache(maxsize=32)
def cruise_trim(airspeed_mps: float, altitude_m: float, battery_h: int) -> Cruise:
    """The JSBSim model trimmed in level cruise (a fresh instance; cached per process)."""
    fdm = ac.new_fdm()
    t = ac.trim_cruise(fdm, airspeed_mps, altitude_m, ac.BATTERIES[battery_h])
    return Cruise(t["electrical_power_w"], t["throttle"], ac.get(fdm, "attitude/theta-rad"), t["mass_kg"])


@lru_cache(maxsize=16)
def power_curve(altitude_m: float, battery_h: int) -> _energy.PowerCurve:
    """Trimmed level electrical power of the JSBSim model at every speed from 13 m/s that trims (a heavy pack
    does not trim at the slowest speeds) up to full throttle; the return plans only the speeds trimmed at or
    below RETURN_THROTTLE_MAX (`PowerCurve.v_return_max_mps`)."""
    speeds, power, mass, v_return = [], [], 0.0, None
    for v in POWER_CURVE_SPEEDS_MPS:
        try:
            c = cruise_trim(v, altitude_m, battery_h)
        except ac.AircraftError:
            if speeds:
                break  # past the fastest level speed
            continue  # below the slowest one this pack trims at
        if c.throttle > 1.0:
            break
        speeds.append(v)
        power.append(c.power_w)
        mass = c.mass_kg
        if c.throttle <= RETURN_THROTTLE_MAX:
            v_return = v
    if len(speeds) < 2 or v_return is None:
        raise ac.AircraftError(f"the aircraft trims at fewer than two airspeeds at {altitude_m:g} m")
    return _energy.PowerCurve(tuple(speeds), tuple(power), mass, v_return)


class FlyingModel(ABC):
    """The flight-model API of the flying models (pointmass, jsbsim): one tick, one battery, one commander.

    Subclasses build their plant in `_make_plant(...)` and return it with the cruise trim."""

    name = "flying"
    flies = True
    models_turbulence = True

    def __init__(self, frame: LocalFrame, start_time: datetime, forcing, airspeed_mps: float = 18.0,
                 altitude_m: float = 100.0, endurance_s: float = 7200.0, footprint_fn=None,
                 rng: np.random.Generator | None = None, turbulence: str = "off",
                 area_half_size_m: float | None = None, physics_hz: int = 120, guidance_hz: int = 10,
                 frame_hz: int = 2, start: str = "air", start_east_m: float = 0.0, start_north_m: float = 0.0,
                 start_heading_deg: float | None = None, home: tuple[float, float] = (0.0, 0.0),
                 estimator: str = "truth", loiter_radius_m: float = LOITER_RADIUS_M,
                 wind_update_s: float = 5.0, bank_max_deg: float = 40.0, max_flight_s: float | None = None):
        check_rates(physics_hz, guidance_hz, frame_hz)
        if turbulence not in TURBULENCE_LEVELS:
            raise ValueError(f"turbulence '{turbulence}' unknown; allowed: {', '.join(TURBULENCE_LEVELS)}")
        if start not in STARTS:
            raise ValueError(f"start '{start}' unknown; allowed: {', '.join(STARTS)}")
        if not 35.0 <= bank_max_deg <= 45.0:
            raise ValueError(f"bank_max_deg must be within 35..45, got {bank_max_deg}")
        self.frame_ref = frame
        self.start_time = start_time
        self.forcing = forcing
        self.airspeed_mps = float(airspeed_mps)
        self.altitude_m = float(altitude_m)
        self.endurance_s = float(endurance_s)
        self.footprint_fn = footprint_fn or square_footprint()
        self.turbulence = turbulence
        self.physics_hz, self.guidance_hz, self.frame_hz = physics_hz, guidance_hz, frame_hz
        self.ticks_per_frame = guidance_hz // frame_hz
        self.dt_tick_s = 1.0 / guidance_hz
        self.wind_update_s = wind_update_s
        self.home = (float(home[0]), float(home[1]))
        self.battery = ac.battery_for_endurance(endurance_s)
        self.max_flight_s = float(max_flight_s) if max_flight_s is not None else \
            FLIGHT_TIME_LIMIT_FACTOR * self.battery.endurance_h * 3600.0
        self.reserve_margin = _energy.reserve_margin(turbulence)
        self.speed_margin_mps = _energy.TURBULENCE_SPEED_MARGIN_MPS[turbulence]
        rng = rng if rng is not None else np.random.default_rng(0)
        self.start = start
        if start == "takeoff":
            start_east_m, start_north_m = self.home
        self._home_latlon = tuple(float(v) for v in frame.to_latlon(*self.home))
        if start_heading_deg is None:
            start_heading_deg = self.launch_heading_deg(start, start_east_m, start_north_m)
        self.start_heading_deg = float(start_heading_deg)
        self.plant, cruise = self._make_plant(rng, start, float(start_east_m), float(start_north_m),
                                              float(start_heading_deg))
        est_rng = np.random.default_rng(rng.integers(0, 2 ** 63 - 1))
        self.cruise_power_w = cruise.power_w
        self.power_curve = power_curve(self.altitude_m, battery_hours(self.battery))
        tp = TecsParams(thr_cruise=cruise.throttle, pitch_trim_rad=cruise.pitch_rad)
        lim = _ctl.AttitudeLimits(bank_max_rad=math.radians(bank_max_deg))
        self.autopilot = Autopilot(self.airspeed_mps, self.altitude_m, self.battery, self.home, area_half_size_m,
                                   loiter_radius_m, tecs_params=tp, limits=lim)
        if start == "takeoff":
            self.autopilot.start_takeoff(start_east_m, start_north_m, math.radians(start_heading_deg))
        self.estimator = _est.make(estimator, est_rng, self.dt_tick_s)
        self.energy_left_wh = self.battery.energy_wh
        self._p_prev_w = self.plant.power_w()
        self._next_wind_s = self.wind_update_s
        self._state = self.plant.state()
        self.return_plan: _energy.ReturnPlan | None = None
        self._plan_return(*self.plant.latlon())
        self._complete_signalled = False
        self.roll_override_rad: float | None = None  # tests and manoeuvres: hold this bank instead of L1
        self.ditch_position: tuple[float, float] | None = None  # where an empty battery brought it down
        self.estimate: NavState = self._state  # what the autopilot flew on in the last tick
        self._pose = self._pose_of(self._state)
        # the compiled tick (cosim.autopilot.step) for the ticks where nothing is decided; False: every tick
        # runs through the Python objects (the same flight, bit for bit: tests/test_flight.py)
        self.compiled_tick = True
        self.steady_ticks = 0  # ticks the compiled step flew
        self._steady_p = _step.new_params()
        self._est_out = np.zeros(len(NavState._fields))
        # the estimator's arrays the compiled tick takes, for the truth estimator (which has none; unused)
        self._no_gain = np.zeros((0, 7))
        self._truth_args = (np.zeros(14), np.zeros(3), np.zeros(4), np.zeros(6), np.zeros(3), np.zeros(3),
                            np.zeros(2), np.zeros(6), np.zeros((6, 7)), (0.0, 0.0, 0.0))

    def launch_heading_deg(self, start: str, east_m: float, north_m: float) -> float:
        """Where the aircraft points at the start: a catapult launch faces into the wind at launch height, as
        crews launch (climbing out downwind, the wind's growth with height is a loss of airspeed: in 12-16 m/s
        of wind the climb-out stalls into the sea); in calm air (< LAUNCH_CALM_MPS), and in the air, north."""
        if start != "takeoff":
            return 0.0
        lat, lon = (float(v) for v in self.frame_ref.to_latlon(east_m, north_m))
        we, wn = self._wind(lat, lon, LAUNCH_HEIGHT_M)
        if math.hypot(we, wn) < LAUNCH_CALM_MPS:
            return 0.0
        return math.degrees(math.atan2(-we, -wn)) % 360.0

    @abstractmethod
    def _make_plant(self, rng, start: str, east_m: float, north_m: float, heading_deg: float
                    ) -> tuple[Plant, Cruise]:
        """The model's plant at the start, and its trimmed cruise (JSBSimFlight, PointMassFlight)."""

    # -- state -------------------------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.plant.t_s

    @property
    def commander(self) -> _cmd.Commander:
        return self.autopilot.commander

    @property
    def exhausted(self) -> bool:
        return self.autopilot.commander.ended

    @property
    def end_reason(self) -> str | None:
        return self.autopilot.commander.end_reason

    @property
    def failure(self) -> str | None:
        return self.autopilot.commander.failure

    @property
    def mode(self) -> str:
        return self.autopilot.mode

    @property
    def waypoints_left(self) -> int:
        return self.autopilot.navigator.waypoints_left

    @property
    def tecs_params(self) -> TecsParams:
        return self.autopilot.tecs_params

    @tecs_params.setter
    def tecs_params(self, params: TecsParams) -> None:
        self.autopilot.tecs_params = params

    @property
    def _energy_home_wh(self) -> float:
        return self.return_plan.energy_wh if self.return_plan is not None else 0.0

    @property
    def time_left_s(self) -> float:
        if self.exhausted:
            return 0.0
        return _energy.time_left_s(self.energy_left_wh, self._energy_home_wh, self.battery, self.cruise_power_w,
                                   self.reserve_margin)

    def latlon(self) -> tuple[float, float]:
        """Where the aircraft is now, as the plant has it (JSBSim: its geodetic position)."""
        return self.plant.latlon()

    def home_distance_m(self) -> float:
        s = self._state
        return math.hypot(s.east_m - self.home[0], s.north_m - self.home[1])

    # -- commands ------------------------------------------------------------------------------------------
    def set_waypoints(self, waypoints) -> None:
        s = self._state
        if self.autopilot.set_mission(list(waypoints), s.east_m, s.north_m):
            self._complete_signalled = False
        # refused (a failsafe RTL or a ground station's LOITER holds the aircraft): it flies on as it is, and
        # the loop is not told "mission complete" again for a mission that never started

    def request_mode(self, mode: str, source: str, reason: str | None = None) -> bool:
        """Ask the commander for a mode (RTL, LOITER, AUTO) on behalf of `source` (gcs, mission, rehearsal)."""
        s = self._state
        ok = self.autopilot.request_mode(mode, source, s.east_m, s.north_m, reason)
        if ok and mode == _cmd.LOITER:
            self._complete_signalled = True  # the mission is held, not complete: the loop is not asked to replan
        return ok

    # -- frames ----------------------------------------------------------------------------------------------
    @staticmethod
    def _pose_of(s: NavState) -> Pose:
        return Pose(s.t_s, s.east_m, s.north_m, s.alt_m, s.roll_rad, s.pitch_rad, s.yaw_rad)

    @property
    def gliding(self) -> bool:
        """The battery is empty and the flight has not ended yet: it will, on the surface."""
        return self.autopilot.motor_off and not self.exhausted

    def frame(self, reached: int = 0, footprint=None) -> Frame:
        s = self._state
        if footprint is None:
            pose = self._pose_of(s)  # the state now (between two sensor frames at the end of a flight)
            footprint = self.footprint_fn(pose, pose)
        fp = footprint
        return Frame(s.t_s, s.east_m, s.north_m, s.alt_m, s.yaw_rad % (2 * math.pi), s.airspeed_mps,
                     math.hypot(s.vel_e_mps, s.vel_n_mps), fp, reached, s.roll_rad, s.pitch_rad,
                     self.energy_left_wh, self.autopilot.mode, math.atan2(s.vel_e_mps, s.vel_n_mps) % (2 * math.pi))

    # -- wind and the way home ---------------------------------------------------------------------------------
    def _wind(self, lat: float, lon: float, alt_m: float) -> tuple[float, float]:
        if self.forcing is None:
            return 0.0, 0.0
        t_s = self.plant.t_s if hasattr(self, "plant") else 0.0  # the plant asks for its first wind itself
        e, n = self.forcing.wind_at_altitude(self.start_time + timedelta(seconds=t_s), lat, lon, max(alt_m, 1.0))
        e, n = float(e), float(n)
        if not (math.isfinite(e) and math.isfinite(n)):
            return 0.0, 0.0  # outside a file's cover: the coverage check upstream reports it
        return e, n

    def _plan_return(self, lat: float, lon: float) -> None:
        """The way home against the mean forecast wind at the aircraft, halfway and over home.

        The halfway sample is taken at the mean of the two ends' lat/lon (3.6 m from the local frame's midpoint
        11 km out, nothing for a wind sample), so no projection runs here."""
        s = self._state
        hla, hlo = self._home_latlon
        if self.forcing is None or self.forcing.wind_is_uniform:  # one sample is the mean of three
            we, wn = self._wind(lat, lon, self.altitude_m)
        else:
            we = wn = 0.0
            for la, lo in ((lat, lon), (0.5 * (lat + hla), 0.5 * (lon + hlo)), (hla, hlo)):
                e, n = self._wind(la, lo, self.altitude_m)
                we += e / 3.0
                wn += n / 3.0
        ret = _energy.plan_return(s.east_m, s.north_m, self.home[0], self.home[1], we, wn, self.power_curve,
                                  self.autopilot.cruise_airspeed_mps, s.alt_m, self.autopilot.navigator.altitude_m,
                                  self.speed_margin_mps)
        self.return_plan = ret
        self.autopilot.rtl_airspeed_mps = ret.airspeed_mps

    # -- the tick -------------------------------------------------------------------------------------------
    def _steady_setup(self) -> tuple[float, float] | None:
        """Fill the compiled tick's parameters from the objects; None when no tick can be a steady one now.
        Returns the altitude and airspeed setpoints the shapers are asked for."""
        ap = self.autopilot
        cmd, est = ap.commander, self.estimator
        if (not self.compiled_tick or cmd.ended or cmd.battery_empty_s is not None or ap.motor_off
                or self.roll_override_rad is not None or self.return_plan is None):
            return None
        kalman = isinstance(est, _est.GpsImuKalman)
        if kalman and not est._init:
            return None
        if not kalman and not isinstance(est, _est.Truth):
            return None
        st = ap.steady_setpoint()
        if st is None:
            return None
        sp, gate, gate_r, turn, least, v_sp = st
        ret = self.return_plan
        p = self._steady_p
        p[_step.S_LOITER] = sp.kind != "track"
        p[_step.S_A_E], p[_step.S_A_N], p[_step.S_B_E], p[_step.S_B_N] = sp.prev_e, sp.prev_n, sp.next_e, sp.next_n
        p[_step.S_RADIUS], p[_step.S_DIRECTION] = sp.radius_m, sp.direction
        p[_step.S_GATE], p[_step.S_GATE_R], p[_step.S_TURN], p[_step.S_LEAST_R] = gate, gate_r, turn, least
        p[_step.S_HOME_E], p[_step.S_HOME_N], p[_step.S_ACCEPT] = self.home[0], self.home[1], ap.home_accept_m
        p[_step.S_RTL] = cmd.mode == _cmd.RTL
        p[_step.S_RET_WH], p[_step.S_RET_M] = ret.energy_wh, ret.distance_m
        p[_step.S_REACHABLE] = math.isfinite(ret.energy_wh)
        p[_step.S_ENERGY_FS] = cmd.energy_failsafe
        p[_step.S_RESERVE_WH], p[_step.S_MARGIN] = ap.battery.reserve_wh, self.reserve_margin
        p[_step.S_AREA] = -1.0 if ap.area_half_size_m is None else ap.area_half_size_m
        p[_step.S_KALMAN] = kalman
        if kalman:
            p[_step.S_NEXT_GPS_S], p[_step.S_FIX_DT_S] = est._next_gps_s, est._F_dt
            gain = est._K_ss if est._K_ss is not None else self._no_gain  # (none: a fix goes to the Python tick)
            # (the noise block and the gain change only in a Python tick, after which this runs again)
            est_arrays = (est._z, est._bias, est._sig_tick, est._x, est._u_prev, est._u_sum, est._acc, est.x_post,
                          gain, est._sig_gps)
        else:
            est_arrays = self._truth_args
        self._steady_kalman = kalman
        self._steady_arrays = (p, ap._g, ap._guide_p, ap._tecs_arr, self._est_out) + est_arrays
        p[_step.S_DT_S] = self.dt_tick_s
        p[_step.S_T_END_S] = self.max_flight_s  # (a wind update is made before the tick: never due in it)
        p[_step.S_BANK_LIM] = ap.limits.bank_max_rad
        return float(sp.alt_m), v_sp

    def _steady_tick(self, s: NavState, setpoints: tuple[float, float]) -> bool:
        """One tick through the compiled step if it is a steady one (True), else nothing done (False)."""
        plant, ap, est = self.plant, self.autopilot, self.estimator
        cmd = ap.commander
        alt, wet, alpha, p_rate, finite = plant.health()
        f0, f1, f2 = plant.imu()
        h_ref, hdot_ff, _ = ap.alt_shaper.update(setpoints[0], s.t_s)  # (the Python tick repeats these: the
        v_ref, vdot_ff, _ = ap.speed_shaper.update(setpoints[1], s.t_s)  # same target at the same time)
        kalman = self._steady_kalman
        code, bank, pitch, thr, d, zi, fixed, accel_x = _step.steady_tick(
            *self._steady_arrays, est._zi if kalman else 0, self.energy_left_wh, cmd.timers_running, alt, wet,
            alpha, p_rate, finite, f0, f1, f2, float(h_ref), float(hdot_ff), float(v_ref), float(vdot_ff), *s)
        if code != _step.STEADY_OK:
            return False
        cmd.record_tick(s.t_s, d)
        if kalman:
            est._zi, est.accel_x_mps2 = zi, accel_x
            if fixed:
                est._next_gps_s += est.gps_period_s
                self._steady_p[_step.S_NEXT_GPS_S] = est._next_gps_s
        plant.apply(_ctl.AttitudeSetpoint(bank, pitch, thr), self.dt_tick_s, ap.limits)
        self.steady_ticks += 1
        return True

    def step(self) -> Frame | None:
        ap = self.autopilot
        cmd = ap.commander
        if cmd.ended:
            return None
        if ap.mode != _cmd.RTL and ap.navigator.complete and not self._complete_signalled and not ap.motor_off:
            self._complete_signalled = True  # (gliding down on an empty battery, the flight goes on to its end)
            return None
        reached = 0
        plant, estimator = self.plant, self.estimator
        dt = self.dt_tick_s
        s = self._state
        steady = self._steady_setup()
        last_steady = False
        for _ in range(self.ticks_per_frame):
            if s.t_s >= self._next_wind_s:  # the weather first: a compiled tick can then fly this tick too
                self._next_wind_s += self.wind_update_s
                lat, lon = plant.latlon()
                we, wn = self._wind(lat, lon, s.alt_m)
                plant.set_wind(we, wn, lat, lon)
                self._plan_return(lat, lon)
                if steady is not None:
                    steady = self._steady_setup()  # the new way home and the next wind time
            last_steady = steady is not None and self._steady_tick(s, steady)
            if not last_steady:
                alt, wet, alpha, p_rate, finite = plant.health()
                if cmd.health_of(alt, wet, alpha, p_rate, finite, dt) is not None:
                    self._ended(s)
                    return None
                ap.failsafes(s, self.energy_left_wh, self.return_plan, self.reserve_margin)
                if s.t_s >= self.max_flight_s and not cmd.ended:
                    cmd.fail(f"time limit: {self.max_flight_s / 3600.0:.1f} h of simulated flight",
                             self.home_distance_m())
                if cmd.ended:
                    self._ended(s)
                    return None
                imu = plant.imu()
                est = estimator.update(s, imu)
                self.estimate = est
                sp, r = ap.update(est, dt, getattr(estimator, "accel_x_mps2", imu[0]))
                reached += r
                if self.roll_override_rad is not None:
                    sp = sp._replace(roll_rad=self.roll_override_rad)
                plant.apply(sp, dt, ap.limits)
            p = 0.0 if ap.motor_off else plant.power_w()
            self.energy_left_wh = _energy.integrate_wh(self.energy_left_wh, 0.5 * (p + self._p_prev_w), dt)
            self._p_prev_w = p
            if self.energy_left_wh <= 0.0 and not ap.motor_off:
                ap.motor_off = True  # the motor and avionics stop; the aircraft glides down
                self._p_prev_w = 0.0
                cmd.battery_exhausted(s.t_s)
            s = plant.state()
            self._state = s
            if not last_steady or ap.motor_off:
                steady = self._steady_setup()  # what the Python tick (or the empty battery) decided
        if last_steady:
            self.estimate = NavState(*self._est_out.tolist())
        prev = self._pose
        self._pose = self._pose_of(s)
        return self.frame(reached, self.footprint_fn(prev, self._pose))

    def _ended(self, s: NavState) -> None:
        if self.autopilot.commander.battery_empty_s is not None:
            self.ditch_position = (s.east_m, s.north_m)


def flying_from_scenario(cls, sc, instance, grid, home):
    """A flying model of class `cls` for one scenario instance: the scenario's aircraft, wind, turbulence,
    camera footprint and start."""
    from cosim import drift as _drift
    from cosim import forcing as _forcing
    from cosim.sensor import Camera, coverage_footprint_fn

    fov = sc.uav.camera_fov_deg
    camera = Camera(fov, fov, mounting=sc.uav.camera_mount)
    return cls(frame=instance.frame, start_time=sc.start_time, forcing=_forcing.build(sc),
               airspeed_mps=sc.uav.airspeed_mps, altitude_m=sc.uav.altitude_m, endurance_s=sc.uav.endurance_s,
               footprint_fn=coverage_footprint_fn(camera), rng=_drift.stream(instance.seed, "turbulence"),
               turbulence=sc.forcing.turbulence if cls.models_turbulence else "off",
               area_half_size_m=sc.search.grid_size_m / 2.0, frame_hz=sc.search.frame_hz, start=sc.uav.start,
               home=home, estimator=sc.uav.estimator, bank_max_deg=sc.uav.bank_max_deg)


__all__ = ["Cruise", "FlyingModel", "LAUNCH_AIRSPEED_MPS", "LAUNCH_HEIGHT_M", "Plant", "Pose", "STARTS",
           "check_rates", "cruise_trim", "power_curve", "square_footprint"]
