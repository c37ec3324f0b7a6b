"""Commander: flight modes and failsafes.

Modes (ArduPlane names): TAKEOFF climbs out from the launch at full throttle (then AUTO, or LOITER
without a mission), AUTO flies the mission, LOITER circles (the mission's end, or home), RTL flies home
and circles there. Failsafes, checked every guidance tick:

  * energy: RTL when E_left <= E_home (1 + margin) + E_reserve (cosim.flight.energy.rtl_due), E_home
    from the distance home, the forecast wind along the way and the cruise power;
  * geofence: RTL when |east| or |north| from home exceeds the area's half-size;
  * failure (the run ends, recorded with its reason): sea impact (a structure contact wet or the CG at
    the surface), a non-finite state, stall/spin (alpha outside [ALPHA_MIN, ALPHA_MAX] for more than
    2 s, or a roll rate beyond 4 rad/s, twice the full-aileron rate, for more than 0.5 s).

`check_failure` is a pure function over the frozen `Health` sample and the timers it returns.
"""

from __future__ import annotations

import math
from typing import NamedTuple

AUTO, LOITER, RTL, TAKEOFF = "AUTO", "LOITER", "RTL", "TAKEOFF"
ALPHA_MAX_RAD = math.radians(18.0)  # CL_max at 14 deg; well past it the wing is stalled
ALPHA_MIN_RAD = math.radians(-10.0)
ALPHA_TIME_S = 2.0
ROLL_RATE_MAX_RPS = 4.0
ROLL_RATE_TIME_S = 0.5


class Health(NamedTuple):
    alt_agl_m: float
    wet: bool
    alpha_rad: float
    roll_rate_rps: float
    finite: bool


class FailureTimers(NamedTuple):
    alpha_s: float = 0.0
    roll_rate_s: float = 0.0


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


def outside_area(east_m: float, north_m: float, home_e: float, home_n: float, half_size_m: float | None) -> bool:
    if half_size_m is None:
        return False
    return abs(east_m - home_e) > half_size_m or abs(north_m - home_n) > half_size_m


class Commander:
    def __init__(self):
        self.mode = AUTO
        self.rtl_reason: str | None = None
        self.failure: str | None = None
        self._timers = FailureTimers()

    def health(self, h: Health, dt_s: float) -> str | None:
        if self.failure is None:
            self.failure, self._timers = check_failure(h, self._timers, dt_s)
        return self.failure

    def health_of(self, alt_agl_m: float, wet: bool, alpha_rad: float, roll_rate_rps: float, finite: bool,
                  dt_s: float) -> str | None:
        """`health` from the values, for the flight models' every-tick call: a healthy sample with no timer
        running (the usual case) is decided without building the Health sample; the result is the same."""
        if (finite and not wet and alt_agl_m > 0.0 and ALPHA_MIN_RAD <= alpha_rad <= ALPHA_MAX_RAD
                and abs(roll_rate_rps) <= ROLL_RATE_MAX_RPS and self.failure is None
                and not (self._timers.alpha_s or self._timers.roll_rate_s)):
            return None
        return self.health(Health(alt_agl_m, wet, alpha_rad, roll_rate_rps, finite), dt_s)

    def order_rtl(self, reason: str) -> bool:
        """Switch to RTL (once); True if this call changed the mode."""
        if self.mode == RTL:
            return False
        self.mode = RTL
        self.rtl_reason = reason
        return True
