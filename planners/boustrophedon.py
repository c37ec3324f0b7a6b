"""Boustrophedon (lawnmower) sweep of the eta-square, the paper's second baseline (IAMSAR parallel track).

Messmer & Zell, "Evaluating UAV Path Planning Algorithms for Realistic Maritime Search and Rescue
Missions": build the smallest square around the cloud centroid that holds eta = 0.75 of its particles
(recomputed during transit), fly to it and sweep it in parallel lines one footprint apart.

Owns the sweep geometry and the planner's state for one run (current target, the fixed sweep):

- Square: cosim.belief.eta_square of the unfound weight, at the forecast time of arrival at the sweep's
  first corner (iterated like planners.common.intercept, since the square and its corners move together).
- Sweep: the cells covering the square, in lines one footprint apart (one cell in the grid model, where
  footprint = cell), each line a straight leg of two waypoints at cell centres, alternating direction,
  starting from whichever of the four corners is nearest the UAV. The step between lines is the short
  connecting leg from one line's end to the next line's start.
- While the first corner is more than `transit_replan_s` away the plan is only that corner, re-aimed every
  `transit_replan_s`; then the sweep is laid and stays fixed in the ground frame until it is complete, when
  the square of the remaining weight is recomputed and swept again.
- Targets are searched in planners.common.target_order until found; a find moves on to the next target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

from pydantic import Field

from planners import register
from planners.base import Options, Plan, TargetView, View
from planners.common import TargetCycle, cell_of, cell_waypoints, fly_home, resume_index, vehicle_cell


class BoustrophedonOptions(Options):
    eta: float = Field(0.75, gt=0.0, le=1.0, description="fraction of the weight the square must hold")
    lines: Literal["east-west", "north-south"] = Field("east-west", description="direction of the lines")
    transit_replan_s: float = Field(90.0, gt=0.0, description="re-aim at the drifting square this often")
    intercept_iterations: int = Field(3, ge=1, le=20)


def line_offsets(lo_edge_m: float, hi_edge_m: float, spacing_m: float) -> list[float]:
    """Centres of parallel lines `spacing_m` apart covering [lo_edge, hi_edge]: first half a spacing in."""
    extent_m = max(hi_edge_m - lo_edge_m, 0.0)
    n_lines = max(1, math.ceil(extent_m / spacing_m - 1e-9))
    last_m = max(lo_edge_m + spacing_m / 2, hi_edge_m - spacing_m / 2)
    # The last line is pulled in to the far edge when the extent is not a whole number of spacings.
    return [min(lo_edge_m + spacing_m / 2 + k * spacing_m, last_m) for k in range(n_lines)]


def sweep_corners(view: View, square: tuple[float, float, float], lines: str,
                  from_m: tuple[float, float]) -> list[tuple[int, int]]:
    """Cells of the sweep's waypoints (two per line) over the cells covering the square.

    Of the four ways to start (either end of either outer line) the one nearest `from_m` is chosen.
    """
    grid = view.limits.grid
    ce, cn, half_m = square
    i0, j0 = cell_of(view, ce - half_m, cn - half_m)
    i1, j1 = cell_of(view, ce + half_m, cn + half_m)
    cell_m, h = grid.cell_m, grid.half_size_m
    spacing_m = view.limits.footprint_m
    if lines == "east-west":
        offsets = line_offsets(j0 * cell_m - h, (j1 + 1) * cell_m - h, spacing_m)
        rows = _dedupe(int(grid.index(0.0, o)[1]) for o in offsets)
        tracks = [((i0, r), (i1, r)) for r in rows]
    else:
        offsets = line_offsets(i0 * cell_m - h, (i1 + 1) * cell_m - h, spacing_m)
        cols = _dedupe(int(grid.index(o, 0.0)[0]) for o in offsets)
        tracks = [((c, j0), (c, j1)) for c in cols]
    options = []
    for ordered in (tracks, tracks[::-1]):
        for flip in (False, True):
            corners = []
            for k, (a, b) in enumerate(ordered):
                corners.extend((b, a) if (k % 2 == 1) != flip else (a, b))
            options.append(corners)
    fe, fn = from_m

    def dist_to_start(corners):
        e, n = grid.centre(*corners[0])
        return math.hypot(float(e) - fe, float(n) - fn)

    return min(options, key=dist_to_start)


def _dedupe(values) -> list[int]:
    out: list[int] = []
    for v in values:
        if not out or out[-1] != v:
            out.append(v)
    return out


@dataclass
class _Sweep:
    target_id: int
    square: tuple[float, float, float]
    corners: list[tuple[int, int]]


@register
class Boustrophedon:
    """Parallel-line sweeps of the drifting eta-square; see the module docstring."""

    name: ClassVar[str] = "boustrophedon"
    Options: ClassVar[type[BoustrophedonOptions]] = BoustrophedonOptions

    def __init__(self, options: BoustrophedonOptions | None = None):
        self.options = options or BoustrophedonOptions()
        self._cycle = TargetCycle()
        self._sweep: _Sweep | None = None
        self.sweeps_laid = 0  # for logs and tests

    def plan(self, view: View) -> Plan:
        if not view.targets:
            return fly_home(view)
        target, changed = self._cycle.current(view)
        if changed:
            self._sweep = None
        if self._sweep is not None:
            k = resume_index(self._sweep.corners, vehicle_cell(view))
            if k < len(self._sweep.corners):
                return self._fly(view, k)
            self._sweep = None  # complete: sweep the recomputed square
        sweep, t_arrive_s = self._forecast(view, target)
        if t_arrive_s - view.t_s > self.options.transit_replan_s:
            return Plan(cell_waypoints(view, sweep.corners[:1]), replan_after_s=self.options.transit_replan_s,
                        label=f"transit to target {target.target_id}")
        self._sweep = sweep
        self.sweeps_laid += 1
        # A new sweep starts at its first corner even if the UAV is already over the square.
        return self._fly(view, 1 if vehicle_cell(view) == sweep.corners[0] else 0)

    def _forecast(self, view: View, target: TargetView) -> tuple[_Sweep, float]:
        """The sweep of the square at the time the UAV reaches its first corner."""
        v = view.vehicle
        t_arrive_s = view.t_s
        sweep = None
        for _ in range(self.options.intercept_iterations):
            square = target.eta_square(t_arrive_s, self.options.eta)
            corners = sweep_corners(view, square, self.options.lines, (v.east_m, v.north_m))
            sweep = _Sweep(target.target_id, square, corners)
            e, n = view.limits.grid.centre(*corners[0])
            t_arrive_s = view.t_s + math.hypot(float(e) - v.east_m, float(n) - v.north_m) / view.limits.airspeed_mps
        assert sweep is not None
        return sweep, t_arrive_s

    def _fly(self, view: View, k: int) -> Plan:
        sweep = self._sweep
        assert sweep is not None
        return Plan(cell_waypoints(view, sweep.corners[k:]), replan_after_s=None,
                    label=f"sweep target {sweep.target_id}")
