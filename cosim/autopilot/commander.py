"""Commander: the one owner of the flight mode, the failsafes and the end of a flight (PX4's commander).

Modes (ArduPlane names): TAKEOFF climbs out from the launch at full throttle (then AUTO, or LOITER without a
mission), AUTO flies the mission, LOITER circles (the mission's end, or where a ground station ordered it),
RTL flies home and circles there. Nothing else writes the mode: the autopilot, the MAVLink layer and
rehearsal *request* one (`request(mode, source)`), and the commander decides, recording every request with
its source and answer in `requests`:

  * a failsafe RTL (energy reserve, left area) owns the aircraft to the end: every other request is refused;
  * a ground station may leave its own RTL (AUTO, LOITER) but a new mission upload does not;
  * a ground station's LOITER holds until a ground station (or a failsafe) changes it: a replan does not;
  * during TAKEOFF only RTL (any source) and the end of the climb-out ("autopilot") change the mode.

Failsafes and ends, checked every guidance tick (`failsafes`):

  * energy: RTL when E_left <= E_home (1 + margin) + E_reserve (cosim.flight.energy), with E_home from the
    wind along the way home, the best return airspeed and the climb; the margin grows with turbulence;
  * cannot return: the flight ends at once when home cannot be reached at all (no return airspeed makes
    MIN_PROGRESS_MPS over the ground into the wind), or when an RTL is under way and the energy left no longer
    covers E_home even with the reserve (the aircraft would come down short of home: it says so now);
  * geofence: RTL when |east| or |north| from home exceeds the area's half-size;
  * home reached: "returned home" only when RTL is the mode and the aircraft is within the home acceptance
    radius (the loiter radius plus HOME_ACCEPT_MARGIN_M);
  * COM_LOW_BAT_ACT 0 turns the energy checks off (a ground station may, as in PX4 and ArduPlane);
  * battery exhausted: at zero energy the motor stops and the aircraft glides down; the flight ends on the
    surface as failed, "battery exhausted: ditched X km from home";
  * time limit: a flight that reaches `max_flight_s` of simulated time ends failed with that reason;
  * failure (the run ends, recorded with its reason): sea impact (a structure contact wet or the CG at the
    surface), a non-finite state, stall/spin (alpha outside [ALPHA_MIN, ALPHA_MAX] for more than 2 s, or a roll
    rate beyond 4 rad/s, twice the full-aileron rate, for more than 0.5 s).

`check_failure` is a pure function over the frozen `Health` sample and the timers it returns.
"""

from __future__ import annotations

import math
from typing import NamedTuple

AUTO, LOITER, RTL, TAKEOFF = "AUTO", "LOITER", "RTL", "TAKEOFF"
MODES = (AUTO, LOITER, RTL, TAKEOFF)
# who may ask for a mode
SOURCES = ("autopilot", "mission", "gcs", "energy", "area", "rehearsal")
FAILSAFE_SOURCES = ("energy", "area")
FAILSAFE_REASON = {"energy": "energy reserve", "area": "left area"}
ALPHA_MAX_RAD = math.radians(18.0)  # CL_max at 14 deg; well past it the wing is stalled
ALPHA_MIN_RAD = math.radians(-10.0)
ALPHA_TIME_S = 2.0
ROLL_RATE_MAX_RPS = 4.0
ROLL_RATE_TIME_S = 0.5
HOME_ACCEPT_MARGIN_M = 20.0  # on the loiter radius: circling home in gusts stays within this


class Health(NamedTuple):
    alt_agl_m: float
    wet: bool
    alpha_rad: float
    roll_rate_rps: float
    finite: bool


class FailureTimers(NamedTuple):
    alpha_s: float = 0.0
    roll_rate_s: float = 0.0


class ModeRequest(NamedTuple):
    t_s: float
    mode: str
    source: str
    accepted: bool
    reason: str  # why it was refused ("" when accepted)


def check_failure(h: Health, timers: FailureTimers, dt_s: float) -> tuple[str | None, FailureTimers]:
    if not h.finite:
        return "non-finite state", timers
    if h.wet or h.alt_agl_m <= 0.0:
        return "sea impact", timers
    a = timers.alpha_s + dt_s if not (ALPHA_MIN_RAD <= h.alpha_rad <= ALPHA_MAX_RAD) else 0.0
    r = timers.roll_rate_s + dt_s if abs(h.roll_rate_rps) > ROLL_RATE_MAX_RPS else 0.0
    t = FailureTimers(a, r)
    if a > ALPHA_TIME_S:
        return "stall/spin: angle of attack beyond limits", t
    if r > ROLL_RATE_TIME_S:
        return "stall/spin: roll rate beyond limits", t
    return None, t


def reserve_due(energy_left_wh: float, energy_home_wh: float, reserve_wh: float, margin: float) -> bool:
    """The energy failsafe's trigger: E_left <= E_home (1 + margin) + E_reserve."""
    return energy_left_wh <= energy_home_wh * (1.0 + margin) + reserve_wh


def outside_area(east_m: float, north_m: float, home_e: float, home_n: float, half_size_m: float | None) -> bool:
    if half_size_m is None:
        return False
    return abs(east_m - home_e) > half_size_m or abs(north_m - home_n) > half_size_m


class Commander:
    def __init__(self, mode: str = AUTO):
        self._mode = mode
        self.rtl_source: str | None = None
        self.mode_source = "autopilot"  # who asked for the mode in force
        self.rtl_reason: str | None = None
        self.failure: str | None = None
        self.end_reason: str | None = None  # set when the commander ends the flight (also on failures)
        self.battery_empty_s: float | None = None
        # the energy failsafe (COM_LOW_BAT_ACT 3): RTL on the reserve, and "cannot return" checks; off (0), the
        # aircraft flies on until the battery is empty, as PX4 and ArduPlane allow
        self.energy_failsafe = True
        self.requests: list[ModeRequest] = []
        self._timers = FailureTimers()
        self._home_km = 0.0
        self.t_s = 0.0

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def ended(self) -> bool:
        return self.end_reason is not None

    # -- modes ----------------------------------------------------------------------------------------
    def request(self, mode: str, source: str, reason: str | None = None) -> bool:
        """Ask for a mode; True if the commander switched to it (or was in it already)."""
        if mode not in MODES:
            raise ValueError(f"unknown mode '{mode}'; allowed: {', '.join(MODES)}")
        if source not in SOURCES:
            raise ValueError(f"unknown mode request source '{source}'; allowed: {', '.join(SOURCES)}")
        refusal = self._refusal(mode, source)
        accepted = refusal is None
        self.requests.append(ModeRequest(self.t_s, mode, source, accepted, refusal or ""))
        if not accepted:
            return False
        if mode == RTL and self._mode != RTL:
            self.rtl_source = source
            self.rtl_reason = reason or FAILSAFE_REASON.get(source) or {
                "gcs": "ground station", "mission": "mission RTL", "rehearsal": "mission RTL"}.get(source, source)
        if mode != self._mode:
            self.mode_source = source
        self._mode = mode
        return True

    def _refusal(self, mode: str, source: str) -> str | None:
        if self.ended:
            return f"the flight has ended ({self.end_reason})"
        cur = self._mode
        if cur == RTL and mode != RTL:
            if self.rtl_source in FAILSAFE_SOURCES:
                return f"the {self.rtl_reason} failsafe owns the aircraft"
            if source not in ("gcs",):
                return "returning home; only a ground station may leave RTL"
        if cur == LOITER and self.mode_source == "gcs" and source in ("mission", "autopilot") and mode != LOITER:
            return "a ground station holds the aircraft in LOITER; only it may release it"
        if cur == TAKEOFF and mode != RTL and source != "autopilot" and mode != TAKEOFF:
            return "climbing out; the mode changes when the takeoff is done"
        if mode == TAKEOFF and source != "autopilot":
            return "takeoff starts only at launch"
        return None

    # -- health -----------------------------------------------------------------------------------------
    def health(self, h: Health, dt_s: float) -> str | None:
        if self.failure is None:
            self.failure, self._timers = check_failure(h, self._timers, dt_s)
            if self.failure is not None:
                self._fail(self.failure)
        return self.failure

    def health_of(self, alt_agl_m: float, wet: bool, alpha_rad: float, roll_rate_rps: float, finite: bool,
                  dt_s: float) -> str | None:
        """`health` from the values, for the flight models' every-tick call: a healthy sample with no timer
        running (the usual case) is decided without building the Health sample; the result is the same."""
        if (finite and not wet and alt_agl_m > 0.0 and ALPHA_MIN_RAD <= alpha_rad <= ALPHA_MAX_RAD
                and abs(roll_rate_rps) <= ROLL_RATE_MAX_RPS and self.failure is None and not self.timers_running):
            return None
        return self.health(Health(alt_agl_m, wet, alpha_rad, roll_rate_rps, finite), dt_s)

    @property
    def timers_running(self) -> bool:
        """A stall/spin timer is counting (a tick with one running is decided by `health`)."""
        return bool(self._timers.alpha_s or self._timers.roll_rate_s)

    def _fail(self, failure: str) -> None:
        if self.battery_empty_s is not None:
            failure = (f"battery exhausted: ditched {self._home_km:.1f} km from home" if failure == "sea impact"
                       else f"battery exhausted, then {failure}")
        self.failure = failure
        self.end_reason = f"failure: {failure}"

    # -- failsafes and the end of a flight ----------------------------------------------------------------
    def battery_exhausted(self, t_s: float) -> None:
        if self.battery_empty_s is None:
            self.battery_empty_s = t_s

    def fail(self, failure: str, home_distance_m: float = 0.0) -> None:
        """End the flight as failed (the flight model's own checks: non-finite state, time limit)."""
        if not self.ended:
            self._home_km = home_distance_m / 1000.0
            self._fail(failure)

    def record_tick(self, t_s: float, home_distance_m: float) -> None:
        """What every tick records: its time (for the requests' log) and the distance home (for the reasons).
        `failsafes` does it; the compiled tick (cosim.autopilot.step), which found nothing to decide, too."""
        self.t_s = t_s
        self._home_km = home_distance_m / 1000.0

    def failsafes(self, t_s: float, east_m: float, north_m: float, home: tuple[float, float],
                  area_half_size_m: float | None, energy_left_wh: float, ret, reserve_wh: float, margin: float,
                  home_accept_m: float) -> str | None:
        """Check the failsafes and the end conditions; returns the failsafe source when it asks for RTL now.

        `ret` is the energy.ReturnPlan from here (None: no battery model)."""
        d_now = math.hypot(east_m - home[0], north_m - home[1])
        self.record_tick(t_s, d_now)
        if self.end_reason is not None or self.battery_empty_s is not None:
            return None  # gliding down: the surface ends it
        mode = self._mode
        if mode == RTL and d_now <= home_accept_m:
            self.end_reason = f"{self.rtl_reason}: returned home"
            return None
        e_home = 0.0
        reachable = True
        if ret is not None:  # the plan is refreshed every wind update; its energy scales with the distance now
            e_home = ret.energy_wh * d_now / ret.distance_m if ret.distance_m > 1.0 else ret.energy_wh
            reachable = math.isfinite(ret.energy_wh)
            if self.energy_failsafe and d_now > home_accept_m:
                if not reachable:
                    self.failure = (f"cannot return home: {ret.headwind_mps:.1f} m/s headwind on the way home "
                                    f"{d_now / 1000.0:.1f} km away, ground speed {ret.groundspeed_mps:.1f} m/s "
                                    f"at the fastest airspeed {ret.airspeed_mps:.0f} m/s")
                    self.end_reason = f"failure: {self.failure}"
                    return None
                if mode == RTL and energy_left_wh < e_home:
                    self.failure = (f"cannot return home: {energy_left_wh:.0f} Wh left, {e_home:.0f} Wh needed for "
                                    f"{d_now / 1000.0:.1f} km against {ret.headwind_mps:.1f} m/s headwind")
                    self.end_reason = f"failure: {self.failure}"
                    return None
        if mode == RTL:
            return None
        if (ret is not None and self.energy_failsafe and reachable
                and reserve_due(energy_left_wh, e_home, reserve_wh, margin)):
            return "energy"
        if outside_area(east_m, north_m, home[0], home[1], area_half_size_m):
            return "area"
        return None
