"""The point-mass flight model: bank-limited coordinated turns in wind, flown by the same autopilot.

State: position (local east/north), altitude, heading psi, bank phi, airspeed V. Integrated at the
guidance rate with the same estimator, navigator, L1 guidance, commander and battery as the JSBSim model:

    phi      first-order, rate-limited response to the L1 bank command (control.roll_response)
    psi_dot  = g tan(phi) / V                                  coordinated turn
    V        held at the setpoint (first order, tau 2 s)
    h_dot    = clip((h_sp - h) / tau_h, -sink_max, climb_max)   (TECS's climb demand, flown exactly)
    ground velocity = V (sin psi, cos psi) + wind               (wind at altitude from the forcing)

Start in the air at search altitude, or `start="takeoff"`: launched from home at 3 m and 15 m/s, then the
autopilot's TAKEOFF climb-out (climbing at TECS's climb limit).

Power: P = P_cruise / cos(phi)^1.5 + m g max(h_dot, 0) / 0.53, with P_cruise the JSBSim model's trimmed
level electrical power at this airspeed, altitude and battery (trimmed once and cached). The 1.5 power
is level-turn induced drag at constant speed (D ~ n^2 dominates near best L/D; n = 1/cos phi; power to
hold speed grows between n and n^2); 0.53 is thrust power to battery power (0.75 propeller x 0.70 drive,
aircraft/README.md). Turbulence is not modelled here.
"""

from __future__ import annotations

import math
from datetime import datetime, timedelta
from functools import lru_cache

import numpy as np

from cosim.autopilot import Autopilot, NavState
from cosim.autopilot import commander as _cmd
from cosim.autopilot import control as _ctl
from cosim.autopilot import estimator as _est
from cosim.autopilot.guidance import G, TecsParams
from cosim.autopilot.navigator import LOITER_RADIUS_M
from cosim.flight import Frame
from cosim.flight import aircraft as ac
from cosim.flight import energy as _energy
from cosim.flight.jsbsim import AutopilotFlight, LAUNCH_AIRSPEED_MPS, LAUNCH_HEIGHT_M, STARTS, Pose, _check_rates, square_footprint
from cosim.geo import LocalFrame

THRUST_TO_BATTERY = 0.75 * 0.70
AIRSPEED_TAU_S = 2.0


@lru_cache(maxsize=32)
def cruise_trim(airspeed_mps: float, altitude_m: float, battery_h: int) -> tuple[float, float]:
    """(electrical power W, mass kg) of the JSBSim model trimmed in level cruise."""
    t = ac.trim_cruise(ac.new_fdm(), airspeed_mps, altitude_m, ac.BATTERIES[battery_h])
    return t["electrical_power_w"], t["mass_kg"]


class PointMassFlight(AutopilotFlight):
    name = "pointmass"

    def __init__(self, frame: LocalFrame, start_time: datetime, forcing, airspeed_mps: float = 18.0,
                 altitude_m: float = 100.0, endurance_s: float = 7200.0, footprint_fn=None,
                 rng: np.random.Generator | None = None, turbulence: str = "off",
                 area_half_size_m: float | None = None, physics_hz: int = 120, guidance_hz: int = 10,
                 frame_hz: int = 2, start: str = "air", start_east_m: float = 0.0, start_north_m: float = 0.0,
                 start_heading_deg: float = 0.0, home: tuple[float, float] = (0.0, 0.0),
                 estimator: str = "truth", loiter_radius_m: float = LOITER_RADIUS_M,
                 wind_update_s: float = 5.0, bank_max_deg: float = 40.0):
        _check_rates(physics_hz, guidance_hz, frame_hz)  # physics_hz unused: integration at guidance rate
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
        self.guidance_hz, self.frame_hz = guidance_hz, frame_hz
        self.ticks_per_frame = guidance_hz // frame_hz
        self.dt_tick_s = 1.0 / guidance_hz
        self.wind_update_s = wind_update_s
        self.home = (float(home[0]), float(home[1]))
        self.battery = ac.battery_for_endurance(endurance_s)
        hours = next(h for h, b in ac.BATTERIES.items() if b is self.battery)
        self.cruise_power_w, self.mass_kg = cruise_trim(self.airspeed_mps, self.altitude_m, hours)
        rng = rng if rng is not None else np.random.default_rng(0)
        est_rng = np.random.default_rng(rng.integers(0, 2 ** 63 - 1))
        self.limits = _ctl.AttitudeLimits(bank_max_rad=math.radians(bank_max_deg))
        self.autopilot = Autopilot(self.airspeed_mps, self.altitude_m, self.battery, self.home, area_half_size_m,
                                   loiter_radius_m, limits=self.limits)
        self.estimator = _est.make(estimator, est_rng, self.dt_tick_s)
        self._ticks = 0
        self.e, self.n, self.h = float(start_east_m), float(start_north_m), self.altitude_m
        self.psi = math.radians(start_heading_deg)
        self.phi = 0.0
        self.v = self.airspeed_mps
        if start == "takeoff":  # launched from home, the same climb-out as the JSBSim model
            self.e, self.n = self.home
            self.h, self.v = LAUNCH_HEIGHT_M, LAUNCH_AIRSPEED_MPS
            self.autopilot.start_takeoff(self.e, self.n, self.psi)
        self.hdot = 0.0
        self._wind_en = self._wind(self.e, self.n)
        self._next_wind_s = wind_update_s
        self._energy_home_wh = 0.0
        self._update_energy_home()
        self.energy_left_wh = self.battery.energy_wh
        self._p_prev_w = self._power()
        self._complete_signalled = False
        self._exhausted = False
        self.end_reason: str | None = None
        self.failure: str | None = None
        self.roll_override_rad: float | None = None
        self._pose = self._pose_now()
        self.estimate = self._truth()  # what the autopilot flew on in the last tick

    @property
    def tecs_params(self) -> TecsParams:
        """The autopilot's TECS parameters: the model's climb and speed response follow the same set."""
        return self.autopilot.tecs_params

    @tecs_params.setter
    def tecs_params(self, params: TecsParams) -> None:
        self.autopilot.tecs_params = params

    @property
    def t_s(self) -> float:
        return self._ticks / self.guidance_hz

    def _wind(self, e: float, n: float) -> tuple[float, float]:
        if self.forcing is None:
            return 0.0, 0.0
        lat, lon = self.frame_ref.to_latlon(e, n)
        we, wn = self.forcing.wind_at_altitude(self.start_time + timedelta(seconds=self.t_s), float(lat),
                                               float(lon), max(self.h, 1.0))
        we, wn = float(we), float(wn)
        return (we, wn) if math.isfinite(we) and math.isfinite(wn) else (0.0, 0.0)

    def _update_energy_home(self) -> None:
        he, hn = self.home
        we = wn = 0.0
        for f in (0.0, 0.5, 1.0):
            w = self._wind(self.e + f * (he - self.e), self.n + f * (hn - self.n))
            we += w[0] / 3.0
            wn += w[1] / 3.0
        self._energy_home_wh = _energy.energy_to_home_wh(self.e, self.n, he, hn, self.airspeed_mps, we, wn,
                                                         self.cruise_power_w)

    def _power(self) -> float:
        p = self.cruise_power_w / max(math.cos(self.phi), 0.3) ** 1.5
        return p + self.mass_kg * G * max(self.hdot, 0.0) / THRUST_TO_BATTERY

    def _truth(self) -> NavState:
        ve = self.v * math.sin(self.psi) + self._wind_en[0]
        vn = self.v * math.cos(self.psi) + self._wind_en[1]
        return NavState(self.t_s, self.e, self.n, self.h, ve, vn, self.hdot, self.v, self.phi, 0.0, self.psi)

    def _pose_now(self) -> Pose:
        return Pose(self.t_s, self.e, self.n, self.h, self.phi, 0.0, self.psi)

    def _true_state(self) -> NavState:
        return self._truth()

    def step(self) -> Frame | None:
        if self._exhausted:
            return None
        ap = self.autopilot
        if ap.mode != _cmd.RTL and ap.navigator.complete and not self._complete_signalled:
            self._complete_signalled = True
            return None
        reached = 0
        dt = self.dt_tick_s
        tp = self.tecs_params
        prev_vel = None
        for _ in range(self.ticks_per_frame):
            s = self._truth()
            if s.t_s >= self._next_wind_s:
                self._next_wind_s += self.wind_update_s
                self._wind_en = self._wind(self.e, self.n)
                self._update_energy_home()
                s = self._truth()
            ap.failsafes(s, self.energy_left_wh, self._energy_home_wh)
            if ap.home_reached:
                self._end(reason=f"{ap.commander.rtl_reason}: returned home")
                return None
            # the point mass's accelerometer: its own kinematic acceleration (velocity change over the last
            # tick) seen as a body-axis specific force
            acc = (0.0, 0.0, 0.0) if prev_vel is None else tuple((a - b) / dt for a, b in zip(
                (s.vel_e_mps, s.vel_n_mps, s.climb_mps), prev_vel))
            prev_vel = (s.vel_e_mps, s.vel_n_mps, s.climb_mps)
            imu = _est.specific_force_from_accel_enu(acc, s.roll_rad, s.pitch_rad, s.yaw_rad)
            self.estimate = self.estimator.update(s, imu)
            sp, r = ap.update(self.estimate, dt)
            reached += r
            phi_c = sp.roll_rad if self.roll_override_rad is None else self.roll_override_rad
            h_sp = ap.setpoint.alt_m if ap.setpoint is not None else self.altitude_m
            # integrate one tick: midpoint heading for the position
            phi1 = _ctl.roll_response(self.phi, phi_c, dt, self.limits)
            phi_mid = 0.5 * (self.phi + phi1)
            dpsi = G * math.tan(phi_mid) / max(self.v, 1.0) * dt
            psi_mid = self.psi + 0.5 * dpsi
            self.e += (self.v * math.sin(psi_mid) + self._wind_en[0]) * dt
            self.n += (self.v * math.cos(psi_mid) + self._wind_en[1]) * dt
            self.psi = (self.psi + dpsi) % (2 * math.pi)
            self.phi = phi1
            self.hdot = max(-tp.sink_max_mps, min(tp.climb_max_mps, (h_sp - self.h) / tp.tau_h_s))
            self.h += self.hdot * dt
            self.v += (self.autopilot.airspeed_mps - self.v) * (1.0 - math.exp(-dt / AIRSPEED_TAU_S))
            self._ticks += 1
            p = self._power()
            self.energy_left_wh -= 0.5 * (p + self._p_prev_w) * dt / 3600.0
            self._p_prev_w = p
            if not all(map(math.isfinite, (self.e, self.n, self.h, self.psi))):
                self._end("non-finite state")
                return None
        prev = self._pose
        self._pose = self._pose_now()
        return self.frame(reached, self.footprint_fn(prev, self._pose))
