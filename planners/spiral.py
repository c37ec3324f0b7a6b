"""Expanding square spiral, the paper's simplest baseline (IAMSAR expanding square search, SS).

Messmer & Zell, "Evaluating UAV Path Planning Algorithms for Realistic Maritime Search and Rescue
Missions": fly to the centroid of the unfound particles of the current target, then fly an outward square
spiral with legs of 1, 1, 2, 2, 3, 3, ... cells until the target is found or the time is up.

Owns the spiral geometry and the planner's state for one run (current target, the fixed spiral):

- Transit: fly to the intercept of the drifting centroid (planners.common.intercept), asking again every
  `transit_replan_s` so the aim follows the forecast. Once the intercept is less than one replan interval
  away the spiral is laid down and stays fixed in the ground frame (the paper's behaviour; the cloud drifts
  under it, which is the gap the IAMSAR datum-buoy practice closes).
- Spiral: leg k (from 0) is k // 2 + 1 cells long and turns 90 degrees from the one before; waypoints are
  the leg corners at cell centres, starting at the centroid's cell. Enough legs are laid to outlast the
  endurance; if they run out anyway the same spiral is extended.
- Targets are searched in planners.common.target_order; a find of the current target moves on to the next.
  The spiral never gives up on a target by itself: the search continues until a find or the end of the run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

from pydantic import Field

from planners import register
from planners.base import Options, Plan, TargetView, View
from planners.common import (TargetCycle, cell_of, cell_waypoints, fly_home, intercept_centroid,
                             move_time_s, resume_index, vehicle_cell, waypoint)

# Clockwise, so that stepping +1 through it is a right turn.
_HEADINGS = ("north", "east", "south", "west")
_STEP = {"north": (0, 1), "east": (1, 0), "south": (0, -1), "west": (-1, 0)}
_MAX_LEGS = 20_000  # 10,000 cells across: beyond any endurance at 100 m cells


class SpiralOptions(Options):
    first_leg: Literal["north", "east", "south", "west", "into_drift"] = Field(
        "north", description="direction of the first leg; into_drift: the axis closest to against the drift")
    turn: Literal["right", "left"] = Field("right", description="turn direction at each corner")
    transit_replan_s: float = Field(90.0, gt=0.0, description="re-aim at the drifting centroid this often")
    intercept_iterations: int = Field(4, ge=1, le=20)


def leg_cells(k: int) -> int:
    """Length in cells of leg k (from 0): 1, 1, 2, 2, 3, 3, ..."""
    return k // 2 + 1


def spiral_corners(centre: tuple[int, int], first_leg: str, turn: str, n_legs: int
                   ) -> list[tuple[int, int]]:
    """Cells [centre, corner after leg 0, corner after leg 1, ...] of an outward square spiral."""
    d0 = _HEADINGS.index(first_leg)
    sign = 1 if turn == "right" else -1
    i, j = centre
    corners = [(i, j)]
    for k in range(n_legs):
        di, dj = _STEP[_HEADINGS[(d0 + sign * k) % 4]]
        length = leg_cells(k)
        i, j = i + di * length, j + dj * length
        corners.append((i, j))
    return corners


def cells_in_legs(n_legs: int) -> int:
    """Cells flown in the first n legs: m (m + 1) for n = 2m, (m + 1)^2 for n = 2m + 1."""
    m = n_legs // 2
    return m * (m + 1) if n_legs % 2 == 0 else (m + 1) ** 2


def legs_for_time(time_s: float, move_s: float) -> int:
    """Fewest legs (at least 4, one full turn) whose cells take at least time_s to fly."""
    cells_needed = max(0.0, time_s) / move_s
    n = 4
    while n < _MAX_LEGS and cells_in_legs(n) < cells_needed:
        n += 1
    return n


@dataclass
class _Spiral:
    target_id: int
    centre: tuple[int, int]
    first_leg: str
    corners: list[tuple[int, int]] = field(default_factory=list)


@register
class Spiral:
    """Expanding square spiral around the drifting centroid; see the module docstring."""

    name: ClassVar[str] = "spiral"
    Options: ClassVar[type[SpiralOptions]] = SpiralOptions

    def __init__(self, options: SpiralOptions | None = None):
        self.options = options or SpiralOptions()
        self._cycle = TargetCycle()
        self._spiral: _Spiral | None = None

    def plan(self, view: View) -> Plan:
        if not view.targets:
            return fly_home(view)
        target, changed = self._cycle.current(view)
        if changed:
            self._spiral = None
        if self._spiral is None:
            e, n, t_arrive_s = intercept_centroid(view, target, self.options.intercept_iterations)
            if t_arrive_s - view.t_s > self.options.transit_replan_s:
                return Plan((waypoint(view, e, n),), replan_after_s=self.options.transit_replan_s,
                            label=f"transit to target {target.target_id}")
            self._spiral = self._lay(view, target, cell_of(view, e, n))
            return self._fly(view, 1 if vehicle_cell(view) == self._spiral.corners[0] else 0)
        return self._fly(view, resume_index(self._spiral.corners, vehicle_cell(view)))

    def _lay(self, view: View, target: TargetView, centre: tuple[int, int]) -> _Spiral:
        first = self.options.first_leg
        if first == "into_drift":
            first = _into_drift(view, target)
        spiral = _Spiral(target.target_id, centre, first)
        n_legs = legs_for_time(view.vehicle.time_left_s, move_time_s(view))
        spiral.corners = spiral_corners(centre, first, self.options.turn, n_legs)
        return spiral

    def _fly(self, view: View, k: int) -> Plan:
        """The spiral from corner k on (k from resume_index on a re-ask mid-spiral)."""
        spiral = self._spiral
        assert spiral is not None
        if k >= len(spiral.corners):
            # Endurance outlasted the legs laid (a longer run than the vehicle said): extend the same spiral.
            more = legs_for_time(max(view.vehicle.time_left_s, 3600.0), move_time_s(view))
            n_legs = min(len(spiral.corners) - 1 + more, _MAX_LEGS)
            spiral.corners = spiral_corners(spiral.centre, spiral.first_leg, self.options.turn, n_legs)
            k = resume_index(spiral.corners, vehicle_cell(view))
            k = min(k, len(spiral.corners) - 1)
        return Plan(cell_waypoints(view, spiral.corners[k:]), replan_after_s=None,
                    label=f"spiral target {spiral.target_id}")


def _into_drift(view: View, target: TargetView, lookahead_s: float = 600.0) -> str:
    """The axis direction closest to against the centroid's drift (IAMSAR: first leg into the drift)."""
    e0, n0 = target.centroid(view.t_s)
    e1, n1 = target.centroid(view.t_s + lookahead_s)
    ve, vn = e1 - e0, n1 - n0
    if math.hypot(ve, vn) < 1e-6:
        return "north"
    if abs(ve) >= abs(vn):
        return "west" if ve > 0 else "east"
    return "south" if vn > 0 else "north"
