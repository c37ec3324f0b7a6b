"""Flight models behind one interface.

A flight model is given waypoints (`set_waypoints`) and advanced one sensor frame at a time (`step`),
returning a `Frame`: the time, the pose and the footprint seen since the last frame. The loop does the
sensing, the belief update and the replanning, so every flight model shares them.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol


class Frame(NamedTuple):
    """One sensor frame (a NamedTuple: the flying models make two a second for hours of flight)."""

    t_s: float
    east_m: float
    north_m: float
    alt_m: float
    heading_rad: float
    airspeed_mps: float
    groundspeed_mps: float
    footprint: object  # has contains(east, north) -> bool mask, area_m2 (swept since the last frame)
    reached: int = 0  # waypoints reached during this frame
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    energy_left_wh: float | None = None  # None where the model has no battery (grid)
    mode: str = "AUTO"  # commander mode: AUTO, RTL, LOITER
    course_rad: float | None = None  # direction of the ground velocity (heading is the nose); None: heading


class FlightModel(Protocol):
    name: str

    def set_waypoints(self, waypoints) -> None: ...

    def step(self) -> Frame | None:
        """Advance one frame; None when the waypoints are done (the loop then replans or stops)."""

    @property
    def time_left_s(self) -> float: ...

    @property
    def exhausted(self) -> bool:
        """True when the endurance (or energy) limit ends the flight."""

    # Flying models also offer: `frame()` (the current state as a Frame), `end_reason: str | None` (why
    # the flight ended, e.g. "energy reserve: returned home") and `failure: str | None` (set when the run
    # failed inside the simulation: sea impact, stall spin, non-finite state).


FLIGHT_MODELS = ("grid", "pointmass", "jsbsim")


def make(name: str, **kwargs) -> FlightModel:
    if name == "grid":
        from cosim.flight.grid import GridFlight

        return GridFlight(**kwargs)
    if name == "pointmass":
        from cosim.flight.pointmass import PointMassFlight

        return PointMassFlight(**kwargs)
    if name == "jsbsim":
        from cosim.flight.jsbsim import JSBSimFlight

        return JSBSimFlight(**kwargs)
    raise ValueError(f"unknown flight model '{name}'; available: {', '.join(FLIGHT_MODELS)}")


__all__ = ["FLIGHT_MODELS", "Frame", "FlightModel", "make"]
