"""The 6-DOF flight model: the JSBSim aircraft sar_uav flown by the cosim autopilot in the scenario's wind.

`JSBSimPlant` is the physics behind cosim.flight.flying's `Plant` protocol; `JSBSimFlight` is the flying
model (the shared tick of flying.FlyingModel) on that plant.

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

Energy: the battery (aircraft.battery_for_endurance) is integrated by the flying tick from
systems/propulsion/electrical-power-w (trapezoid at the guidance rate); at zero the throttle is held at 0.

Position: JSBSim's geodetic lat/lon go to the local frame through geo.PointConverter: an exact conversion
(pyproj) at a reference point, refreshed every REF_REFRESH_M, plus its Jacobian in between (error
~ d^2 tan(lat) / R_earth: 2 cm at 300 m), so guidance does not call pyproj at every tick.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.autopilot import NavState
from cosim.autopilot import control as _ctl
from cosim.flight import aircraft as ac
from cosim.flight.flying import (LAUNCH_AIRSPEED_MPS, LAUNCH_HEIGHT_M, STARTS, Cruise, FlyingModel, Pose,
                                 battery_hours, cruise_trim, flying_from_scenario, square_footprint)
from cosim.geo import PointConverter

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


class JSBSimPlant:
    """sar_uav in JSBSim: trimmed at the start, then physics_hz / guidance_hz steps per tick."""

    def __init__(self, model: FlyingModel, rng: np.random.Generator, start: str, east_m: float, north_m: float,
                 heading_deg: float):
        self.model = model
        self.physics_hz = model.physics_hz
        self.steps_per_tick = model.physics_hz // model.guidance_hz
        seed = int(rng.integers(1, 2 ** 31 - 1))
        fdm = ac.new_fdm(1.0 / self.physics_hz)
        self.fdm = fdm
        frame = model.frame_ref
        lat, lon = frame.to_latlon(east_m, north_m)
        lat, lon = float(lat), float(lon)
        ac.put(fdm, "simulation/randomseed", seed)
        ac.put(fdm, "ic/lat-geod-deg", lat)
        ac.put(fdm, "ic/long-gc-deg", lon)
        self._t_steps = 0
        h0, v0 = (LAUNCH_HEIGHT_M, LAUNCH_AIRSPEED_MPS) if start == "takeoff" else (model.altitude_m,
                                                                                    model.airspeed_mps)
        we, wn = model._wind(lat, lon, h0)
        self.wind_en = (we, wn)
        trim = ac.trim_cruise(fdm, v0, h0, model.battery, heading_deg)
        self.trim = trim
        theta0 = ac.get(fdm, "attitude/theta-rad")
        if start == "takeoff":  # TECS and the energy budget work from the cruise trim, not the launch
            self.cruise = cruise_trim(model.airspeed_mps, model.altitude_m, battery_hours(model.battery))
        else:
            self.cruise = Cruise(trim["electrical_power_w"], trim["throttle"], theta0, trim["mass_kg"])
        if we or wn:
            self._restart_in_wind(heading_deg, theta0, we, wn)
        self.turbulence = model.turbulence
        if TURBULENCE_SEVERITY[self.turbulence]:
            ac.put(fdm, "atmosphere/turb-type", 3)
            ac.put(fdm, "atmosphere/turbulence/milspec/severity", TURBULENCE_SEVERITY[self.turbulence])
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
        self._conv = PointConverter(frame, REF_REFRESH_M)
        self._last_latlon = (lat, lon)
        self._s = self._read()
        if we or wn:  # JSBSim's true airspeed was computed in run_ic, before the wind: the trim's holds
            self._s = self._s._replace(airspeed_mps=v0)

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

    def _set_turb_wind(self, lat: float, lon: float) -> None:
        e, n = self.model._wind(lat, lon, TURB_REF_ALT_M)
        w20 = max(math.hypot(e, n), TURBULENCE_W20_MPS[self.turbulence])
        ac.put(self.fdm, "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps", w20 / FT)

    # -- the Plant protocol ------------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self._t_steps / self.physics_hz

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

    def state(self) -> NavState:
        return self._s

    def latlon(self) -> tuple[float, float]:
        return self._rd[0](), self._rd[1]()

    def imu(self) -> tuple[float, float, float]:
        # the specific force at the CG, body axes: JSBSim's load factors times g (Nz is positive up, body z down)
        rd = self._rd
        return rd[13]() * G0, rd[14]() * G0, -rd[15]() * G0

    def health(self) -> tuple[float, bool, float, float, bool]:
        # The structure contacts are within CONTACT_REACH_M of the CG, so above that height none can be wet
        # and their WOW flags are not read.
        s, rd = self._s, self._rd
        alpha = rd[10]()
        alt = s.alt_m
        finite = math.isfinite(alt) and math.isfinite(s.airspeed_mps) and math.isfinite(alpha)
        wet = alt < CONTACT_REACH_M and any(w() > 0.5 for w in self._wow)
        return alt, wet, alpha, rd[11](), finite

    def set_wind(self, wind_e_mps: float, wind_n_mps: float, lat: float, lon: float) -> None:
        self.wind_en = (wind_e_mps, wind_n_mps)
        self._set_we(wind_e_mps / FT)
        self._set_wn(wind_n_mps / FT)
        if self.turbulence != "off":
            self._set_turb_wind(lat, lon)

    def apply(self, sp: _ctl.AttitudeSetpoint, dt_s: float, limits: _ctl.AttitudeLimits) -> None:
        self._set_roll(sp.roll_rad)
        self._set_pitch(sp.pitch_rad)
        self._set_thr(sp.throttle)
        run = self._run
        for _ in range(self.steps_per_tick):
            run()
        self._t_steps += self.steps_per_tick
        self._s = self._read()

    def power_w(self) -> float:
        return self._rd[12]()


class JSBSimFlight(FlyingModel):
    name = "jsbsim"

    def _make_plant(self, rng, start, east_m, north_m, heading_deg):
        plant = JSBSimPlant(self, rng, start, east_m, north_m, heading_deg)
        return plant, plant.cruise

    @property
    def fdm(self):
        return self.plant.fdm

    @property
    def trim(self) -> dict:
        return self.plant.trim

    @property
    def steps_per_tick(self) -> int:
        return self.plant.steps_per_tick


def from_scenario(sc, instance, grid, home):
    return flying_from_scenario(JSBSimFlight, sc, instance, grid, home)


__all__ = ["JSBSimFlight", "JSBSimPlant", "Pose", "STARTS", "TURBULENCE_SEVERITY", "cruise_trim",
           "square_footprint"]
