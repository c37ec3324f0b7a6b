"""Navigator: the mission (waypoint list), waypoint acceptance, loiter, return to launch.

Acceptance follows ArduPlane (AP_L1_Control::turn_distance and ArduPlane verify_nav_wp): a waypoint is
reached

  * within its acceptance radius: the waypoint's own `acceptance_m`, else
        r = min(WP_RADIUS, L1) * min(1, turn_angle / 90 deg),   WP_RADIUS = 90 m by default,
    where turn_angle is the change of course onto the next leg (a straight pass-through is accepted
    only close to the point; the last waypoint counts as a 90 deg turn); or
  * on crossing the line through the waypoint perpendicular to the leg (so a missed radius never makes
    the aircraft turn back).

A waypoint with `loiter_s` > 0 is circled for that long before the next leg. Mission waypoints
(cosim.mission.MissionWaypoint) may also carry ArduPlane's loiter and landing behaviours:

  * `loiter_radius_m` / `loiter_direction`: the circle's radius and sense (+1 clockwise, MAVLink's sign);
  * `loiter_turns`: circled until the bearing from the centre has swept turns x 360 deg, counted from
    the moment the aircraft is on the circle (ArduPlane verify_loiter_turns sums the bearing change);
  * `loiter_to_alt`: circled until the altitude is within LOITER_ALT_TOL_M of the item's (ArduPlane
    NAV_LOITER_TO_ALT), the altitude read from `alt_m_fn` (the autopilot's estimate);
  * `land`: the leg to it descends on the straight glide slope from the previous waypoint's altitude to
    LAND_FLARE_ALT_M over the land point (ArduPlane's flare height); passing the land point, or reaching
    the flare height within WP_RADIUS_M of it, ends the mission and the flight model stops there (its
    ground plane is the sea at home's level: it has no runway to roll out on, so the flight ends at the
    flare rather than at a touchdown the model would score as a sea impact).

When the list is done the aircraft circles the last waypoint. RTL flies a track from where it was ordered to home, then circles
home. The navigator holds the mission state; its output is a frozen `NavSetpoint` for guidance.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

from cosim.jit import jit

WP_RADIUS_M = 90.0  # ArduPlane WP_RADIUS default
LOITER_RADIUS_M = 80.0  # a 25 deg bank circle at 18 m/s is 71 m
LOITER_ALT_TOL_M = 5.0  # NAV_LOITER_TO_ALT is done within this of its altitude
LOITER_ON_CIRCLE = 0.25  # turns are counted once within this fraction of the radius of the circle
LAND_FLARE_ALT_M = 3.0  # ArduPlane LAND_FLARE_ALT: the glide slope ends this high over the land point
# what a steady setpoint holds on (`Navigator.steady`): nothing (a circle), the leg's waypoint, home (RTL track)
GATE_NONE, GATE_LEG, GATE_HOME = 0, 1, 2


class NavSetpoint(NamedTuple):
    kind: str  # "track" or "loiter"
    prev_e: float
    prev_n: float
    next_e: float  # track target, or loiter centre
    next_n: float
    alt_m: float
    radius_m: float = LOITER_RADIUS_M
    direction: int = 1  # loiter: +1 clockwise


@jit()
def turn_distance_m(wp_radius_m: float, l1_m: float, turn_angle_rad: float) -> float:
    """ArduPlane's acceptance distance for a waypoint followed by a turn of turn_angle_rad (compiled: the
    compiled tick's `leg_reached` calls it too)."""
    d90 = min(wp_radius_m, l1_m)
    a = abs(turn_angle_rad)
    return d90 if a >= 0.5 * math.pi else d90 * a / (0.5 * math.pi)


@jit()
def passed_line(prev_e, prev_n, wp_e, wp_n, pos_e, pos_n) -> bool:
    """True once pos is beyond the line through wp perpendicular to the leg prev -> wp (compiled: the
    compiled tick, cosim.autopilot.step, calls it too)."""
    le, ln = wp_e - prev_e, wp_n - prev_n
    if le * le + ln * ln < 1e-6:
        return False
    return (pos_e - wp_e) * le + (pos_n - wp_n) * ln > 0.0


@jit()
def leg_reached(prev_e, prev_n, wp_e, wp_n, pos_e, pos_n, l1_m, wp_radius_m, turn_rad, min_radius_m, near_m):
    """`Navigator.update`'s acceptance of a plain leg's waypoint (no acceptance radius of its own, not a
    landing), as the compiled tick (cosim.autopilot.step) tests it on the tick's estimate: within
    max(min_radius_m, turn_distance_m(wp_radius_m, l1_m, turn_rad)) of the waypoint, or past its line.
    Within near_m of the radius counts as reached, so that a last-bit difference of a distance (numba's
    hypot against Python's) can only defer a tick to the Python navigator, never skip an acceptance."""
    radius = max(min_radius_m, turn_distance_m(wp_radius_m, l1_m, turn_rad))
    return (math.hypot(pos_e - wp_e, pos_n - wp_n) <= radius + near_m
            or passed_line(prev_e, prev_n, wp_e, wp_n, pos_e, pos_n))


def _float_position(wp):
    """The waypoint with its east/north as Python floats: numpy float32 coordinates would make `update`'s
    distances float32 arithmetic (a Python float meeting a float32 stays float32), some 1e-5 m off the
    float64 distance the compiled tick's `leg_reached` computes, so the two could disagree on an acceptance."""
    if type(wp.east_m) is float and type(wp.north_m) is float:
        return wp
    return dataclasses.replace(wp, east_m=float(wp.east_m), north_m=float(wp.north_m))


class Navigator:
    def __init__(self, altitude_m: float, home_e: float = 0.0, home_n: float = 0.0,
                 loiter_radius_m: float = LOITER_RADIUS_M, wp_radius_m: float = WP_RADIUS_M):
        self.altitude_m = altitude_m
        self.home = (home_e, home_n)
        self.loiter_radius_m = loiter_radius_m
        self.wp_radius_m = wp_radius_m
        self.waypoints: list = []
        self.index = 0
        self.prev = (home_e, home_n)
        self.loiter_until_s: float | None = None
        self.rtl = False
        self.loiter_centre: tuple[float, float] | None = None  # set when circling (done, RTL, loiter_s)
        # Airspeed ordered by the mission (DO_CHANGE_SPEED, carried by cosim.mission.MissionWaypoint);
        # None: the autopilot's cruise speed. It stays in force to the end of the mission, RTL included.
        self.speed_mps: float | None = None
        # The altitude now, for NAV_LOITER_TO_ALT (the flight model's estimate); None: such a loiter ends at once
        self.alt_m_fn = None
        self._turns_rad: float | None = None  # loiter turns: bearing swept so far (None: not on the circle yet)
        self._bearing: float | None = None

    # -- commands -----------------------------------------------------------------------------------
    def set_mission(self, waypoints, pos_e: float, pos_n: float) -> None:
        self.waypoints = [_float_position(wp) for wp in waypoints]
        self.index = 0
        self.prev = (pos_e, pos_n)
        self.loiter_until_s = None
        self._turns_rad = self._bearing = None
        self.loiter_centre = None if self.waypoints else (pos_e, pos_n)
        self.speed_mps = None  # a new mission starts at the cruise speed unless it says otherwise

    def return_to_launch(self, pos_e: float, pos_n: float) -> None:
        if not self.rtl:
            self.rtl = True
            self.prev = (pos_e, pos_n)
            self.loiter_centre = None

    @property
    def complete(self) -> bool:
        return self.index >= len(self.waypoints)

    @property
    def waypoints_left(self) -> int:
        return max(0, len(self.waypoints) - self.index)

    def home_distance_m(self, pos_e: float, pos_n: float) -> float:
        return math.hypot(pos_e - self.home[0], pos_n - self.home[1])

    def steady(self) -> tuple[NavSetpoint, int, float, float, float] | None:
        """The setpoint `update` returns, unchanged and with no state change, for as long as the aircraft does
        not pass its gate: (setpoint, gate, radius m, turn rad, least radius m), gate one of
        GATE_LEG (the leg's waypoint not reached: `leg_reached` with the waypoint radius, the turn onto the
        next leg and the least acceptance radius false), GATE_HOME (an RTL track: farther than the radius
        from home and not past it) or GATE_NONE (a circle: always). None when the next tick may change
        something (a loiter waypoint being circled, a landing leg, an acceptance radius of its own, a speed
        change still to take). The compiled tick (cosim.autopilot.step) flies on it while the gate holds."""
        if self.rtl:
            h = self.home
            if self.loiter_centre is not None:
                return self._loiter(h, self.altitude_m), GATE_NONE, 0.0, 0.0, 0.0
            return (NavSetpoint("track", self.prev[0], self.prev[1], h[0], h[1], self.altitude_m), GATE_HOME,
                    self.loiter_radius_m, 0.0, 0.0)
        if self.complete:
            if self.loiter_centre is None:
                return None
            alt = self._alt(self.waypoints[-1]) if self.waypoints else self.altitude_m
            return self._loiter(self.loiter_centre, alt), GATE_NONE, 0.0, 0.0, 0.0
        if self.loiter_until_s is not None:
            return None
        wp = self.waypoints[self.index]
        speed = getattr(wp, "speed_mps", None)
        if (speed is not None and self.speed_mps != float(speed)) or getattr(wp, "land", False) \
                or wp.acceptance_m is not None:
            return None
        # update's radius: at least 5 m before a turn onto a next leg; the last one counts as a 90 deg turn
        least = 5.0 if self.index + 1 < len(self.waypoints) else 0.0
        return (NavSetpoint("track", self.prev[0], self.prev[1], wp.east_m, wp.north_m, self._alt(wp)), GATE_LEG,
                self.wp_radius_m, self._turn_at(wp), least)

    def _turn_at(self, wp) -> float:
        """The change of course at the current waypoint onto the next leg (rad); the last one counts as pi."""
        if self.index + 1 >= len(self.waypoints):
            return math.pi
        nxt = self.waypoints[self.index + 1]
        a_in = math.atan2(wp.east_m - self.prev[0], wp.north_m - self.prev[1])
        a_out = math.atan2(nxt.east_m - wp.east_m, nxt.north_m - wp.north_m)
        return (a_out - a_in + math.pi) % (2 * math.pi) - math.pi

    # -- per guidance tick -------------------------------------------------------------------------
    def _alt(self, wp) -> float:
        return self.altitude_m if wp is None or wp.alt_m is None else float(wp.alt_m)

    def _loiter(self, centre, alt, wp=None) -> NavSetpoint:
        r = getattr(wp, "loiter_radius_m", None) or self.loiter_radius_m
        return NavSetpoint("loiter", centre[0], centre[1], centre[0], centre[1], alt, r,
                           getattr(wp, "loiter_direction", 1))

    def _loiter_done(self, wp, pos_e: float, pos_n: float) -> bool:
        """A turns or to-altitude loiter has finished (time loiters are handled by loiter_until_s)."""
        turns = getattr(wp, "loiter_turns", 0.0)
        if turns > 0.0:
            r = getattr(wp, "loiter_radius_m", None) or self.loiter_radius_m
            d = math.hypot(pos_e - wp.east_m, pos_n - wp.north_m)
            b = math.atan2(pos_e - wp.east_m, pos_n - wp.north_m)
            if self._turns_rad is None:
                if abs(d - r) <= LOITER_ON_CIRCLE * r:
                    self._turns_rad, self._bearing = 0.0, b
                return False
            self._turns_rad += abs((b - self._bearing + math.pi) % (2 * math.pi) - math.pi)
            self._bearing = b
            return self._turns_rad >= turns * 2 * math.pi
        if getattr(wp, "loiter_to_alt", False):
            alt = self.alt_m_fn() if self.alt_m_fn is not None else None
            return alt is None or abs(alt - self._alt(wp)) <= LOITER_ALT_TOL_M
        return True

    def _circles(self, wp) -> bool:
        return getattr(wp, "loiter_turns", 0.0) > 0.0 or getattr(wp, "loiter_to_alt", False)

    def _land_alt(self, wp, pos_e: float, pos_n: float) -> float:
        """The glide slope's altitude at pos: straight from the previous waypoint's altitude to the land point's."""
        pe, pn = self.prev
        le, ln = wp.east_m - pe, wp.north_m - pn
        length2 = le * le + ln * ln
        a0 = self._alt(self.waypoints[self.index - 1]) if self.index > 0 else self.altitude_m
        end = self._alt(wp) + LAND_FLARE_ALT_M
        if length2 < 1.0:
            return end
        f = min(1.0, max(0.0, ((pos_e - pe) * le + (pos_n - pn) * ln) / length2))
        return a0 + f * (end - a0)

    def _flared(self, wp, dist_m: float) -> bool:
        alt = self.alt_m_fn() if self.alt_m_fn is not None else None
        return alt is not None and dist_m <= self.wp_radius_m and alt <= self._alt(wp) + LAND_FLARE_ALT_M

    def update(self, pos_e: float, pos_n: float, t_s: float, l1_m: float) -> tuple[NavSetpoint, int]:
        """The setpoint for this tick and how many waypoints were reached in it."""
        if self.rtl:
            h = self.home
            if self.loiter_centre is None and (math.hypot(pos_e - h[0], pos_n - h[1]) < self.loiter_radius_m
                                               or passed_line(*self.prev, *h, pos_e, pos_n)):
                self.loiter_centre = h
            if self.loiter_centre is not None:
                return self._loiter(h, self.altitude_m), 0
            return NavSetpoint("track", self.prev[0], self.prev[1], h[0], h[1], self.altitude_m), 0
        reached = 0
        while not self.complete:
            wp = self.waypoints[self.index]
            speed = getattr(wp, "speed_mps", None)
            if speed is not None:  # the change-speed item sits before this waypoint: it is passed
                self.speed_mps = float(speed)
            if self.loiter_until_s is not None:  # circling a loiter_s (or turns / to-altitude) waypoint
                if t_s < self.loiter_until_s and not (self._circles(wp) and self._loiter_done(wp, pos_e, pos_n)):
                    return self._loiter((wp.east_m, wp.north_m), self._alt(wp), wp), reached
                self.loiter_until_s = None
                self._turns_rad = self._bearing = None
                self.prev = (wp.east_m, wp.north_m)
                self.index += 1
                continue
            dist = math.hypot(pos_e - wp.east_m, pos_n - wp.north_m)
            if getattr(wp, "land", False):  # touchdown at the point: only passing its line (or a given radius)
                radius = float(wp.acceptance_m or 0.0)
            elif wp.acceptance_m is not None:
                radius = float(wp.acceptance_m)
            elif dist > max(5.0, self.wp_radius_m):  # beyond any turn distance: skip working it out
                radius = 0.0
            elif self.index + 1 < len(self.waypoints):
                radius = max(5.0, turn_distance_m(self.wp_radius_m, l1_m, self._turn_at(wp)))
            else:
                radius = turn_distance_m(self.wp_radius_m, l1_m, math.pi)
            if (dist <= radius or passed_line(*self.prev, wp.east_m, wp.north_m, pos_e, pos_n)
                    or (getattr(wp, "land", False) and self._flared(wp, dist))):
                reached += 1
                if getattr(wp, "land", False):  # touchdown point: the mission (and the flight) ends here
                    self.prev = (wp.east_m, wp.north_m)
                    self.index = len(self.waypoints)
                    self.loiter_centre = (wp.east_m, wp.north_m)
                    return NavSetpoint("track", *self.prev, wp.east_m, wp.north_m, self._alt(wp)), reached
                if wp.loiter_s > 0 or self._circles(wp):
                    self.loiter_until_s = t_s + wp.loiter_s if wp.loiter_s > 0 else math.inf
                    self._turns_rad = self._bearing = None
                    continue
                self.prev = (wp.east_m, wp.north_m)
                self.index += 1
                continue
            alt = self._land_alt(wp, pos_e, pos_n) if getattr(wp, "land", False) else self._alt(wp)
            return NavSetpoint("track", self.prev[0], self.prev[1], wp.east_m, wp.north_m, alt), reached
        if self.loiter_centre is None:
            last = self.waypoints[-1] if self.waypoints else None
            self.loiter_centre = (last.east_m, last.north_m) if last is not None else (pos_e, pos_n)
        alt = self._alt(self.waypoints[-1]) if self.waypoints else self.altitude_m
        return self._loiter(self.loiter_centre, alt), reached
