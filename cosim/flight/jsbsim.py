"""The 6-DOF flight model: the JSBSim aircraft sar_uav flown by the cosim autopilot in the scenario's wind.

Clock: JSBSim steps at physics_hz (120 Hz); the Python autopilot (estimator, navigator, L1 + TECS
guidance, commander) runs at guidance_hz (10 Hz, an integer divisor; ArduPlane's scheduler runs navigate
and update_alt, i.e. L1 and TECS's pitch and throttle demands, at 10 Hz: ArduPlane/ArduPlane.cpp); the
attitude loops run inside JSBSim at the physics rate (aircraft/sar_uav/systems/sar_uav_autopilot.xml).
`step()` advances one sensor frame (physics_hz / frame_hz steps) and returns a `Frame` with the footprint
from `footprint_fn(prev, pose)`.

Wind: every `wind_update_s` of simulated time the forcing's wind at the aircraft's altitude, position and
time is written to atmosphere/wind-north-fps and wind-east-fps (air-mass velocity, the direction it blows
towards; reference-jsbsim.md). Turbulence: MIL-F-8785C Dryden (turb-type 3) with the milspec severity
(light 3, moderate 4, severe 6) and the 20 ft wind speed from the scenario's wind (at least the level's
low-altitude W20, see TURBULENCE_W20_MPS), seeded through
simulation/randomseed from the run's Generator before run_ic.

Start: in the air at search altitude, trimmed (start="air"), or start="takeoff": a catapult/hand launch
from home at LAUNCH_HEIGHT_M and LAUNCH_AIRSPEED_MPS, wings level, and the autopilot's TAKEOFF climb-out at
full throttle to the search altitude, then AUTO. JSBSim's trim and run_ic zero the wind, so a trimmed
aircraft is re-initialised moving with the air mass (`_restart_in_wind`) instead of meeting the wind as a
step gust at the first wind update.

IMU: the estimator's accelerometer reads the specific force at the CG, g (Nx, Ny, -Nz) in body axes.

Energy: the battery (aircraft.battery_for_endurance) is integrated from systems/propulsion/electrical-
power-w (trapezoid at the guidance rate); the commander orders RTL when the energy left reaches what the
way home needs against the forecast wind plus the battery's reserve (cosim.flight.energy).

Position: JSBSim's geodetic lat/lon go to the local frame through geo.PointConverter: an exact conversion
(pyproj) at a reference point, refreshed every REF_REFRESH_M, plus its Jacobian in between (error
~ d^2 tan(lat) / R_earth: 2 cm at 300 m), so guidance does not call pyproj at every tick.
"""

from __future__ import annotations

import math
from datetime import datetime, timedelta
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from cosim.autopilot import Autopilot, NavState
from cosim.autopilot import commander as _cmd
from cosim.autopilot import control as _ctl
from cosim.autopilot import estimator as _est
from cosim.autopilot.guidance import TecsParams
from cosim.autopilot.navigator import LOITER_RADIUS_M
from cosim.flight import Frame
from cosim.flight import aircraft as ac
from cosim.flight import energy as _energy
from cosim.geo import LocalFrame, PointConverter
from cosim.sensor import RectFootprint

FT = ac.FT
G0 = ac.G0
# Every structure contact of sar_uav (aircraft/sar_uav/sar_uav.xml) is within 1.6 m of the CG: above this
# height none of them can touch the sea.
CONTACT_REACH_M = 5.0
TURBULENCE_SEVERITY = {"off": 0, "light": 3, "moderate": 4, "severe": 6}  # MIL-F-8785C milspec levels
# Below 1000 ft JSBSim's MIL-F-8785C model scales the intensity with the 20 ft wind only (sigma_w = 0.1 W20)
# and ignores the severity; the specification's low-altitude light / moderate / severe levels are
# W20 = 15 / 30 / 45 kt (MIL-F-8785C, 3.7.2.1). W20 is therefore the larger of the scenario's 20 ft wind
# and the level's value, so the three levels differ at search altitude too.
TURBULENCE_W20_MPS = {"off": 0.0, "light": 15 * 0.514444, "moderate": 30 * 0.514444, "severe": 45 * 0.514444}
TURB_REF_ALT_M = 6.096  # 20 ft
REF_REFRESH_M = 300.0  # the linearisation's error there is 2 cm, against the GPS's metres
STARTS = ("air", "takeoff")
# Catapult or hand launch from the home point on the shore (JSBSim's ground plane, at 0 ft, is the sea
# level): released wings level at 3 m with 1.25 x the 12 m/s stall speed, then the TAKEOFF climb-out.
LAUNCH_HEIGHT_M = 3.0
LAUNCH_AIRSPEED_MPS = 15.0


@lru_cache(maxsize=32)
def cruise_trim(airspeed_mps: float, altitude_m: float, battery_h: int) -> tuple[float, float, float]:
    """(electrical power W, throttle, pitch rad) of the model trimmed in level cruise (a fresh instance)."""
    fdm = ac.new_fdm()
    t = ac.trim_cruise(fdm, airspeed_mps, altitude_m, ac.BATTERIES[battery_h])
    return t["electrical_power_w"], t["throttle"], ac.get(fdm, "attitude/theta-rad")


class Pose(NamedTuple):
    """True pose handed to the footprint function (local frame, SI)."""

    t_s: float
    east_m: float
    north_m: float
    alt_m: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float


def square_footprint(side_m: float = 100.0):
    """A stand-in footprint function: a square of side_m centred under the aircraft."""
    return lambda prev, pose: RectFootprint.square(pose.east_m, pose.north_m, side_m)


def _check_rates(physics_hz: int, guidance_hz: int, frame_hz: int) -> None:
    if physics_hz <= 0 or guidance_hz <= 0 or frame_hz <= 0:
        raise ValueError("physics_hz, guidance_hz and frame_hz must be positive integers")
    if physics_hz % guidance_hz or guidance_hz % frame_hz:
        raise ValueError(f"guidance_hz ({guidance_hz}) must divide physics_hz ({physics_hz}) and frame_hz "
                         f"({frame_hz}) must divide guidance_hz")


class AutopilotFlight:
    """The flight-model API both flying models share, on top of their `autopilot`, battery and true state.

    Subclasses set autopilot, battery, cruise_power_w, energy_left_wh, _energy_home_wh, _exhausted,
    footprint_fn, _pose and provide `_true_state()` (the NavState of the aircraft now).
    """

    @property
    def exhausted(self) -> bool:
        return self._exhausted

    @property
    def mode(self) -> str:
        return self.autopilot.mode

    @property
    def waypoints_left(self) -> int:
        return self.autopilot.navigator.waypoints_left

    @property
    def time_left_s(self) -> float:
        if self._exhausted:
            return 0.0
        return _energy.time_left_s(self.energy_left_wh, self._energy_home_wh, self.battery, self.cruise_power_w)

    def set_waypoints(self, waypoints) -> None:
        s = self._true_state()
        self.autopilot.set_mission(list(waypoints), s.east_m, s.north_m)
        self._complete_signalled = False

    def frame(self, reached: int = 0, footprint=None) -> Frame:
        s = self._true_state()
        fp = footprint if footprint is not None else self.footprint_fn(self._pose, self._pose)
        return Frame(s.t_s, s.east_m, s.north_m, s.alt_m, s.yaw_rad % (2 * math.pi), s.airspeed_mps,
                     math.hypot(s.vel_e_mps, s.vel_n_mps), fp, reached, s.roll_rad, s.pitch_rad,
                     self.energy_left_wh, self.autopilot.mode, math.atan2(s.vel_e_mps, s.vel_n_mps) % (2 * math.pi))

    def _end(self, failure: str | None = None, reason: str | None = None) -> None:
        self._exhausted = True
        self.failure = failure
        self.end_reason = reason if failure is None else f"failure: {failure}"


class JSBSimFlight(AutopilotFlight):
    name = "jsbsim"

    def __init__(self, frame: LocalFrame, start_time: datetime, forcing, airspeed_mps: float = 18.0,
                 altitude_m: float = 100.0, endurance_s: float = 7200.0, footprint_fn=None,
                 rng: np.random.Generator | None = None, turbulence: str = "off",
                 area_half_size_m: float | None = None, physics_hz: int = 120, guidance_hz: int = 10,
                 frame_hz: int = 2, start: str = "air", start_east_m: float = 0.0, start_north_m: float = 0.0,
                 start_heading_deg: float = 0.0, home: tuple[float, float] = (0.0, 0.0),
                 estimator: str = "truth", loiter_radius_m: float = LOITER_RADIUS_M,
                 wind_update_s: float = 5.0, bank_max_deg: float = 40.0):
        _check_rates(physics_hz, guidance_hz, frame_hz)
        if turbulence not in TURBULENCE_SEVERITY:
            raise ValueError(f"turbulence '{turbulence}' unknown; allowed: {', '.join(TURBULENCE_SEVERITY)}")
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
        self.steps_per_tick = physics_hz // guidance_hz
        self.ticks_per_frame = guidance_hz // frame_hz
        self.dt_tick_s = 1.0 / guidance_hz
        self.wind_update_s = wind_update_s
        self.home = (float(home[0]), float(home[1]))
        self.battery = ac.battery_for_endurance(endurance_s)
        rng = rng if rng is not None else np.random.default_rng(0)
        seed = int(rng.integers(1, 2 ** 31 - 1))
        est_rng = np.random.default_rng(rng.integers(0, 2 ** 63 - 1))

        fdm = ac.new_fdm(1.0 / physics_hz)
        self.fdm = fdm
        self.start = start
        if start == "takeoff":
            start_east_m, start_north_m = self.home
        lat, lon = frame.to_latlon(start_east_m, start_north_m)
        lat, lon = float(lat), float(lon)
        ac.put(fdm, "simulation/randomseed", seed)
        ac.put(fdm, "ic/lat-geod-deg", lat)
        ac.put(fdm, "ic/long-gc-deg", lon)
        self._t_steps = 0
        h0, v0 = (LAUNCH_HEIGHT_M, LAUNCH_AIRSPEED_MPS) if start == "takeoff" else (self.altitude_m, self.airspeed_mps)
        we, wn = self._wind(lat, lon, h0)
        self._wind_en = (we, wn)
        trim = ac.trim_cruise(fdm, v0, h0, self.battery, start_heading_deg)
        self.trim = trim
        theta0 = ac.get(fdm, "attitude/theta-rad")
        if start == "takeoff":  # TECS and the energy budget work from the cruise trim, not the launch
            hours = next(h for h, b in ac.BATTERIES.items() if b is self.battery)
            self.cruise_power_w, thr_cruise, theta_cruise = cruise_trim(self.airspeed_mps, self.altitude_m, hours)
        else:
            self.cruise_power_w, thr_cruise, theta_cruise = trim["electrical_power_w"], trim["throttle"], theta0
        if we or wn:
            self._restart_in_wind(start_heading_deg, theta0, we, wn)
        if TURBULENCE_SEVERITY[turbulence]:
            ac.put(fdm, "atmosphere/turb-type", 3)
            ac.put(fdm, "atmosphere/turbulence/milspec/severity", TURBULENCE_SEVERITY[turbulence])
            self._set_turb_wind(lat, lon)
        pm = fdm.get_property_manager()

        def node(name):
            if not pm.hasNode(name):
                raise ac.AircraftError(f"JSBSim property '{name}' does not exist in model '{ac.AIRCRAFT_NAME}'")
            return pm.get_node(name)

        self._rd = [node(n).get_double_value for n in (
            "position/lat-geod-deg", "position/long-gc-deg", "position/h-agl-ft", "velocities/v-north-fps",
            "velocities/v-east-fps", "velocities/v-down-fps", "velocities/vtrue-fps", "attitude/phi-rad",
            "attitude/theta-rad", "attitude/psi-rad", "aero/alpha-rad", "velocities/p-rad_sec",
            ac.ELECTRICAL_POWER_W, "accelerations/Nx", "accelerations/Ny", "accelerations/Nz")]
        self._wow = [node(n).get_double_value for n in ac.CONTACT_WOW]
        self._set_roll = node(_ctl.ROLL_CMD).set_double_value
        self._set_pitch = node(_ctl.PITCH_CMD).set_double_value
        self._set_thr = node(_ctl.THROTTLE).set_double_value
        self._set_wn = node("atmosphere/wind-north-fps").set_double_value
        self._set_we = node("atmosphere/wind-east-fps").set_double_value
        self._run = fdm.run

        ac.put(fdm, _ctl.PITCH_CMD, theta0)
        ac.put(fdm, _ctl.ROLL_CMD, 0.0)
        ac.put(fdm, _ctl.HOLD, 0.0)
        ac.put(fdm, _ctl.ENABLED, 1.0)
        tp = TecsParams(thr_cruise=thr_cruise, pitch_trim_rad=theta_cruise)
        lim = _ctl.AttitudeLimits(bank_max_rad=math.radians(bank_max_deg))
        self.autopilot = Autopilot(self.airspeed_mps, self.altitude_m, self.battery, self.home, area_half_size_m,
                                   loiter_radius_m, tecs_params=tp, limits=lim)
        if start == "takeoff":
            self.autopilot.start_takeoff(start_east_m, start_north_m, math.radians(start_heading_deg))
        self.estimator = _est.make(estimator, est_rng, self.dt_tick_s)
        self.energy_left_wh = self.battery.energy_wh
        self._p_prev_w = self._rd[12]()
        self._conv = PointConverter(frame, REF_REFRESH_M)
        self._last_latlon = (lat, lon)
        self._next_wind_s = self.wind_update_s
        self._energy_home_wh = 0.0
        self._home_latlon = tuple(float(v) for v in frame.to_latlon(*self.home))
        self._update_energy_home(start_east_m, start_north_m, lat, lon)
        self._complete_signalled = False
        self._exhausted = False
        self.roll_override_rad: float | None = None  # tests and manoeuvres: hold this bank instead of L1
        self.end_reason: str | None = None
        self.failure: str | None = None
        self._state = self._read()
        self.estimate: NavState = self._state  # what the autopilot flew on in the last tick
        self._pose = self._pose_of(self._state)

    def _restart_in_wind(self, heading_deg: float, theta_rad: float, we: float, wn: float) -> None:
        """Re-initialise the trimmed aircraft moving with the air mass.

        JSBSim's trim and run_ic zero the atmosphere's wind, so an aircraft trimmed in still air would meet
        the whole wind as a step gust at the first wind update. The trimmed air-relative velocity plus the
        wind becomes the initial ground velocity (ic/vn, ve, vd), the attitude is kept, and the wind is
        written after run_ic: v_ground = v_air + w, so the airspeed and alpha of the trim are unchanged.
        """
        fdm = self.fdm
        vn, ve, vd = (ac.get(fdm, f"velocities/v-{a}-fps") for a in ("north", "east", "down"))
        ac.put(fdm, "ic/theta-rad", theta_rad)
        ac.put(fdm, "ic/phi-rad", 0.0)
        ac.put(fdm, "ic/psi-true-rad", math.radians(heading_deg))
        ac.put(fdm, "ic/vn-fps", vn + wn / FT)
        ac.put(fdm, "ic/ve-fps", ve + we / FT)
        ac.put(fdm, "ic/vd-fps", vd)
        fdm.run_ic()
        ac.put(fdm, "atmosphere/wind-east-fps", we / FT)
        ac.put(fdm, "atmosphere/wind-north-fps", wn / FT)
        ac.put(fdm, "atmosphere/wind-down-fps", 0.0)

    # -- forcing -------------------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self._t_steps / self.physics_hz

    def _wind(self, lat: float, lon: float, alt_m: float) -> tuple[float, float]:
        if self.forcing is None:
            return 0.0, 0.0
        e, n = self.forcing.wind_at_altitude(self.start_time + timedelta(seconds=self.t_s), lat, lon,
                                             max(alt_m, 1.0))
        e, n = float(e), float(n)
        if not (math.isfinite(e) and math.isfinite(n)):
            return 0.0, 0.0  # outside a file's cover: the coverage check upstream reports it
        return e, n

    def _set_turb_wind(self, lat: float, lon: float) -> None:
        e, n = self._wind(lat, lon, TURB_REF_ALT_M)
        w20 = max(math.hypot(e, n), TURBULENCE_W20_MPS[self.turbulence])
        ac.put(self.fdm, "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps", w20 / FT)

    def _update_energy_home(self, east_m: float, north_m: float, lat: float, lon: float) -> None:
        """Energy home against the mean forecast wind at the aircraft (at lat, lon), halfway and over home.

        The halfway sample is taken at the mean of the two ends' lat/lon (3.6 m from the local frame's
        midpoint 11 km out, nothing for a wind sample), so no projection runs here."""
        he, hn = self.home
        hla, hlo = self._home_latlon
        we = wn = 0.0
        for la, lo in ((lat, lon), (0.5 * (lat + hla), 0.5 * (lon + hlo)), (hla, hlo)):
            e, n = self._wind(la, lo, self.altitude_m)
            we += e / 3.0
            wn += n / 3.0
        self._energy_home_wh = _energy.energy_to_home_wh(east_m, north_m, he, hn, self.airspeed_mps, we, wn,
                                                         self.cruise_power_w)

    # -- position conversion ------------------------------------------------------------------------------
    def _read(self) -> NavState:
        r = self._rd
        lat, lon = r[0](), r[1]()
        if math.isfinite(lat) and math.isfinite(lon):
            self._last_latlon = (lat, lon)
        else:
            lat, lon = self._last_latlon
        e, n = self._conv.to_local(lat, lon)
        # aeqd grid north differs from true north by the meridian convergence (< 0.2 deg within 20 km):
        # velocities are kept in true east/north
        return NavState(self._t_steps / self.physics_hz, e, n, r[2]() * FT, r[4]() * FT, r[3]() * FT,
                        -r[5]() * FT, r[6]() * FT, r[7](), r[8](), r[9]())

    @staticmethod
    def _pose_of(s: NavState) -> Pose:
        return Pose(s.t_s, s.east_m, s.north_m, s.alt_m, s.roll_rad, s.pitch_rad, s.yaw_rad)

    def _true_state(self) -> NavState:
        return self._state

    def step(self) -> Frame | None:
        if self._exhausted:
            return None
        ap = self.autopilot
        if ap.mode != _cmd.RTL and ap.navigator.complete and not self._complete_signalled:
            self._complete_signalled = True
            return None
        reached = 0
        rd, wow = self._rd, self._wow
        dt = self.dt_tick_s
        s = self._state
        set_roll, set_pitch, set_thr, run = self._set_roll, self._set_pitch, self._set_thr, self._run
        steps, commander, estimator = self.steps_per_tick, ap.commander, self.estimator
        for _ in range(self.ticks_per_frame):
            # commander: health, energy, failsafes. The structure contacts are within CONTACT_REACH_M of
            # the CG, so above that height none can be wet and their WOW flags are not read.
            alpha, p_rate = rd[10](), rd[11]()
            alt = s.alt_m
            finite = math.isfinite(alt) and math.isfinite(s.airspeed_mps) and math.isfinite(alpha)
            wet = alt < CONTACT_REACH_M and any(w() > 0.5 for w in wow)
            failure = commander.health_of(alt, wet, alpha, p_rate, finite, dt)
            if failure is not None:
                self._end(failure)
                return None
            if s.t_s >= self._next_wind_s:
                self._next_wind_s += self.wind_update_s
                lat, lon = rd[0](), rd[1]()
                we, wn = self._wind(lat, lon, alt)
                self._set_we(we / FT)
                self._set_wn(wn / FT)
                if self.turbulence != "off":
                    self._set_turb_wind(lat, lon)
                self._update_energy_home(s.east_m, s.north_m, lat, lon)
            ap.failsafes(s, self.energy_left_wh, self._energy_home_wh)
            if ap.home_reached:
                self._end(reason=f"{ap.commander.rtl_reason}: returned home")
                return None
            # estimator -> autopilot -> JSBSim; the accelerometer reads the specific force at the CG,
            # body axes: JSBSim's load factors times g (Nz is positive up, body z is down)
            est = estimator.update(s, (rd[13]() * G0, rd[14]() * G0, -rd[15]() * G0))
            self.estimate = est
            sp, r = ap.update(est, dt)
            reached += r
            set_roll(sp.roll_rad if self.roll_override_rad is None else self.roll_override_rad)
            set_pitch(sp.pitch_rad)
            set_thr(sp.throttle)
            for _ in range(steps):
                run()
            self._t_steps += steps
            p = rd[12]()
            self.energy_left_wh -= 0.5 * (p + self._p_prev_w) * dt / 3600.0
            self._p_prev_w = p
            s = self._read()
            self._state = s
        prev = self._pose
        self._pose = self._pose_of(s)
        return self.frame(reached, self.footprint_fn(prev, self._pose))
