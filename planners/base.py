"""The planner interface: `plan(view) -> Plan`, in the local east/north metre frame.

A planner sees a read-only `View` (time, vehicle, home, limits, each unfound target's belief at any
requested time) and returns a `Plan` (waypoints plus when to be asked again). Planners never touch
JSBSim, MAVLink or OpenDrift; the same planner drives every flight model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, ClassVar, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict

from cosim import belief as _belief
from cosim.geo import CellGrid


@dataclass(frozen=True)
class Waypoint:
    east_m: float
    north_m: float
    alt_m: float | None = None  # None: the scenario's search altitude
    acceptance_m: float | None = None  # None: the flight model's default (grid: the waypoint's cell)
    loiter_s: float = 0.0  # 0: pass through


@dataclass(frozen=True)
class Plan:
    waypoints: tuple[Waypoint, ...]
    replan_after_s: float | None = None  # ask again after this much simulated time
    replan_on_complete: bool = True
    replan_on_find: bool = True
    label: str = ""  # what the planner is doing, for logs and maps


@dataclass(frozen=True)
class VehicleState:
    east_m: float
    north_m: float
    alt_m: float
    heading_rad: float  # clockwise from north
    airspeed_mps: float
    groundspeed_mps: float
    time_left_s: float  # until the endurance limit
    energy_left_wh: float | None = None  # None where the flight model has no battery


@dataclass(frozen=True)
class Limits:
    airspeed_mps: float
    altitude_m: float
    footprint_m: float  # side of the (nadir) camera footprint
    turn_radius_m: float  # 0 for the grid model
    grid: CellGrid
    connectivity: int  # 4 or 8 (grid model moves)
    pod: float  # what one pass over a cell is worth (cosim.loop.planning_pod: pod, or W / footprint width)
    sweep_width_m: float | None = None  # effective sweep width of the detection model (space tracks by it)
    detection_model: str | None = None  # "cookie-cutter", "inverse-cube" or "camera"


@dataclass(frozen=True)
class TargetView:
    """One unfound target's belief: particle positions come from the drift, weights from the filter."""

    target_id: int
    weights: np.ndarray  # read-only; sums to the target's remaining probability (1 before any search)
    positions_at: Callable[[float], tuple[np.ndarray, np.ndarray]] = field(repr=False)

    def positions(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(east_m, north_m) of every particle at simulated time t_s (now or a forecast)."""
        return self.positions_at(t_s)

    @property
    def mass(self) -> float:
        return float(self.weights.sum())

    def centroid(self, t_s: float) -> tuple[float, float]:
        e, n = self.positions(t_s)
        return _belief.centroid(e, n, self.weights)

    def eta_square(self, t_s: float, eta: float) -> tuple[float, float, float]:
        """(centre_east_m, centre_north_m, half_side_m) of the smallest centroid square holding eta."""
        e, n = self.positions(t_s)
        return _belief.eta_square(e, n, self.weights, eta)


@dataclass(frozen=True)
class View:
    t_s: float
    vehicle: VehicleState
    home: tuple[float, float]
    limits: Limits
    targets: tuple[TargetView, ...]  # unfound targets only
    found: tuple[int, ...] = ()  # ids found so far


class Options(BaseModel):
    """Base of every planner's options: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Planner(Protocol):
    name: ClassVar[str]
    Options: ClassVar[type[Options]]

    def plan(self, view: View) -> Plan: ...
