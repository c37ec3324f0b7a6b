"""Flight-model speed: bare JSBSim steps/s for sar_uav vs the full JSBSimFlight loop, in one process.

Bare: trimmed sar_uav, fdm.run() in a tight loop (the ceiling). Loop: JSBSimFlight with the autopilot
(10 Hz guidance, inner loops in JSBSim), light turbulence, a 10 m/s wind and a square footprint stand-in,
flying a lawnmower pattern; physics steps per wall second, and the real-time factor of a 2 h flight
extrapolated from SIM_S simulated. Targets: loop/bare >= 0.5, >= 300 x real time on one core.

    python benchmarks/bench_flight.py [sim_seconds]
"""

from __future__ import annotations

import sys
import time
from datetime import datetime, timezone

import numpy as np

from cosim.flight import aircraft as ac
from cosim.flight.jsbsim import JSBSimFlight, square_footprint
from cosim.flight.pointmass import PointMassFlight
from cosim.forcing import ConstantVector, ForcingSource
from cosim.geo import LocalFrame
from planners.base import Waypoint

PHYSICS_HZ = 120


def bare(sim_s: float, repeats: int = 3) -> float:
    best = 0.0
    for _ in range(repeats):
        fdm = ac.new_fdm(1.0 / PHYSICS_HZ)
        ac.trim_cruise(fdm, 18.0, 100.0, ac.BATTERIES[2])
        n = int(sim_s * PHYSICS_HZ)
        run = fdm.run
        t0 = time.perf_counter()
        for _ in range(n):
            run()
        best = max(best, n / (time.perf_counter() - t0))
    return best


def lawnmower() -> list[Waypoint]:
    wps = []
    for k in range(12):
        e = 200.0 * k
        wps += [Waypoint(e, 0.0), Waypoint(e, 4000.0)] if k % 2 == 0 else [Waypoint(e, 4000.0), Waypoint(e, 0.0)]
    return wps


def loop(cls, sim_s: float, repeats: int = 3, estimator: str = "truth") -> tuple[float, float]:
    """(physics steps per wall second, simulated seconds per wall second)."""
    forcing = ForcingSource(ConstantVector(0.0, 0.0), ConstantVector(6.0, -5.0))
    best = (0.0, 0.0)
    for _ in range(repeats):
        kw = {"turbulence": "light"} if cls is JSBSimFlight else {}
        kw["estimator"] = estimator
        m = cls(LocalFrame(53.72, 7.19), datetime(2024, 6, 1, tzinfo=timezone.utc), forcing, 18.0, 100.0, 7200.0,
                square_footprint(100.0), np.random.default_rng(3), **kw)
        m.set_waypoints(lawnmower())
        frames = int(sim_s * 2)
        t0 = time.perf_counter()
        for _ in range(frames):
            if m.step() is None:
                m.set_waypoints(lawnmower())
        wall = time.perf_counter() - t0
        if wall > 0 and sim_s / wall > best[1]:
            best = (m.t_s * PHYSICS_HZ / wall, m.t_s / wall)
    return best


def shaper_cost(n: int = 20000) -> tuple[float, float]:
    """(microseconds per tick with a steady setpoint, microseconds per setpoint change incl. the ruckig solve)."""
    from cosim.autopilot.guidance import SetpointShaper, TecsParams, altitude_limits

    sh = SetpointShaper(altitude_limits(TecsParams()))
    sh.update(100.0, 0.0)
    t0 = time.perf_counter()
    for k in range(n):
        sh.update(100.0, k * 0.05)
    steady = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    for k in range(n):
        sh.update(100.0 + (k % 2) * 30.0, n * 0.05 + k * 0.05)
    change = (time.perf_counter() - t0) / n * 1e6
    return steady, change


def main() -> None:
    sim_s = float(sys.argv[1]) if len(sys.argv) > 1 else 600.0
    b = bare(min(sim_s, 120.0))
    steps, rtf = loop(JSBSimFlight, sim_s)
    steps_k, rtf_k = loop(JSBSimFlight, sim_s, repeats=1, estimator="kalman")
    _, rtf_pm = loop(PointMassFlight, sim_s, repeats=1)
    print(f"bare JSBSim (sar_uav, {PHYSICS_HZ} Hz):        {b:10.0f} steps/s  ({b / PHYSICS_HZ:7.0f} x real time)")
    print(f"JSBSimFlight loop (autopilot 10 Hz):  {steps:10.0f} steps/s  ({rtf:7.0f} x real time)")
    print(f"ratio loop / bare:                    {steps / b:10.2f}   (target >= 0.5)")
    print(f"2 h flight: {7200.0 / rtf:.1f} s wall, {rtf:.0f} x real time (target >= 300), "
          f"extrapolated from {sim_s:g} s simulated")
    print(f"  with the kalman estimator (loop default): {steps_k:10.0f} steps/s ({rtf_k:7.0f} x real time, "
          f"ratio {steps_k / b:.2f})")
    print(f"PointMassFlight:                      {rtf_pm:10.0f} x real time")
    steady_us, change_us = shaper_cost()
    print(f"ruckig setpoint shaper: {steady_us:.2f} us per tick (steady), {change_us:.1f} us per change (solve)")


if __name__ == "__main__":
    main()
