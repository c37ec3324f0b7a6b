"""Planner output to the mission a flying aircraft executes (and, with the MAVLink layer, mission items).

Grid planners speak in cell centres, often one per cell. An aircraft flies legs: consecutive waypoints
on one straight line are merged into a single leg, so the autopilot's waypoint acceptance and turn
anticipation work on the real corners of the path, not on every 100 m.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Sequence

from planners.base import Waypoint


def merge_legs(waypoints: Sequence[Waypoint], start: tuple[float, float] | None = None,
               tolerance_m: float = 1.0) -> list[Waypoint]:
    """Drop every waypoint that lies on the straight line between its neighbours (within tolerance_m)
    and does not loiter or change altitude or acceptance; the first leg starts at `start` if given."""
    out: list[Waypoint] = []
    prev = start
    for i, wp in enumerate(waypoints):
        nxt = waypoints[i + 1] if i + 1 < len(waypoints) else None
        anchor = (out[-1].east_m, out[-1].north_m) if out else prev
        if (anchor is not None and nxt is not None and wp.loiter_s == 0.0 and wp.alt_m == nxt.alt_m
                and wp.acceptance_m == nxt.acceptance_m
                and _off_line_m(anchor, (nxt.east_m, nxt.north_m), (wp.east_m, wp.north_m)) <= tolerance_m
                and _between(anchor, (nxt.east_m, nxt.north_m), (wp.east_m, wp.north_m))):
            continue
        out.append(replace(wp))
    return out


def _off_line_m(a, b, p) -> float:
    ax, ay = a
    bx, by = b
    px, py = p
    dx, dy = bx - ax, by - ay
    length = math.hypot(dx, dy)
    if length == 0.0:
        return math.hypot(px - ax, py - ay)
    return abs(dx * (py - ay) - dy * (px - ax)) / length


def _between(a, b, p) -> bool:
    """p projects inside the segment a-b (so a U-turn through p is never merged away)."""
    ax, ay = a
    bx, by = b
    px, py = p
    dot = (px - ax) * (bx - ax) + (py - ay) * (by - ay)
    return 0.0 <= dot <= (bx - ax) ** 2 + (by - ay) ** 2
