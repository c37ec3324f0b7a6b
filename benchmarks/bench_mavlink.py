"""MAVLink layer cost: mission upload time for 10, 100 and 1000 items through MAVSDK to our vehicle, and the
real-time factor of a JSBSim flight with the mission layer against the same flight bare, in the same run:
first a JSBSimFlight over a fixed lawnmower, then the real loop (`cosim.loop.run`, planner, belief, replans)
on one scenario instance with `mavlink=True` and `mavlink=False`.

    python benchmarks/bench_mavlink.py [--scenario scenarios/demo.toml] [--endurance-s S] [--repeats 2]
                                       [--skip-uploads]
"""

from __future__ import annotations

import time
from datetime import datetime, timezone

import numpy as np

from cosim.flight.jsbsim import JSBSimFlight, square_footprint
from cosim.geo import LocalFrame
from cosim.mavlink.gcs import GroundStation
from cosim.mavlink.layer import MavlinkMissionLayer
from cosim.mavlink.vehicle import UdpVehicleLink, Vehicle, free_udp_port
from cosim.mission import waypoints_to_items
from planners.base import Waypoint

FRAME = LocalFrame(53.72, 7.19)
T0 = datetime(2024, 6, 1, 12, tzinfo=timezone.utc)


def uploads() -> None:
    port = free_udp_port()
    v = Vehicle()
    link = UdpVehicleLink(v, [f"udpout:127.0.0.1:{port}"])
    gcs = GroundStation(f"udpin://127.0.0.1:{port}", on_listening=link.start)
    try:
        for n in (10, 100, 1000):
            items = waypoints_to_items([Waypoint(10.0 * i, 5.0 * (i % 7)) for i in range(n)], FRAME, 100.0,
                                       rtl=False)
            t = []
            for _ in range(3):
                t0 = time.perf_counter()
                gcs.upload(items)
                t.append(time.perf_counter() - t0)
            print(f"upload {n:5d} items: {min(t) * 1e3:8.1f} ms (best of 3), {min(t) / n * 1e6:6.1f} us/item")
    finally:
        gcs.close()
        link.close()


def lawnmower(legs: int = 8, length_m: float = 1500.0, spacing_m: float = 200.0) -> list[Waypoint]:
    out = []
    for k in range(legs):
        y = k * spacing_m
        xs = (-length_m / 2, length_m / 2) if k % 2 == 0 else (length_m / 2, -length_m / 2)
        out += [Waypoint(xs[0], y), Waypoint(xs[1], y)]
    return out


def model():
    return JSBSimFlight(frame=FRAME, start_time=T0, forcing=None, airspeed_mps=18.0, altitude_m=100.0,
                        endurance_s=7200.0, footprint_fn=square_footprint(100.0), rng=np.random.default_rng(7))


def fly(m) -> tuple[float, float]:
    wps = lawnmower()
    t0 = time.perf_counter()
    m.set_waypoints(wps)
    while m.step() is not None:
        pass
    return time.perf_counter() - t0, m.frame().t_s


def rtf() -> None:
    bare_s, sim_s = fly(model())
    layer = MavlinkMissionLayer(model(), FRAME, (0.0, 0.0), area_half_size_m=3000.0, start_time=T0)
    try:
        layer_s, sim2_s = fly(layer)
    finally:
        layer.close()
    bare2_s, _ = fly(model())  # bare again: one warm-up order effect either way
    bare_s = min(bare_s, bare2_s)
    print(f"JSBSim lawnmower {sim_s:.0f} s simulated: bare {sim_s / bare_s:.1f} x real time, "
          f"MAVLink layer {sim2_s / layer_s:.1f} x real time, cost {100 * (layer_s / bare_s - 1):.1f} % "
          f"(target < 20 %); {len(layer.tlog)} tlog frames")


def loop_rtf(scenario: str, endurance_s: float | None, repeats: int = 2) -> None:
    """The whole loop, layer on against off, on the same instance and drift; the truth is moved far away so
    no find cuts either run short and both fly the whole endurance (the same flight, replans included)."""
    from cosim import drift as _drift
    from cosim import loop
    from cosim.scenario import load

    sc = load(scenario)
    if endurance_s is not None:
        sc = sc.model_copy(update={"uav": sc.uav.model_copy(update={"endurance_s": endurance_s})})
    endurance_s = sc.uav.endurance_s
    inst = _drift.make_instance(sc)
    dr = _drift.drift(inst).blind()
    runs = {}
    # alternated and the best of each kept: on a shared machine two bare runs differ by 10 % or more, and
    # alternating spreads warm-up and load changes over both
    for layered in (False, True) * repeats:
        r = loop.run(sc, flight="jsbsim", instance=inst, drift_result=dr, mavlink=layered)
        prev = runs.get(layered)
        if prev is None or r.wall_time_s / r.sim_time_s < prev.wall_time_s / prev.sim_time_s:
            runs[layered] = r
    bare, lay = runs[False], runs[True]
    for name, r in (("bare loop", bare), ("MAVLink loop", lay)):
        print(f"{name:13s}: {r.sim_time_s:7.0f} s simulated in {r.wall_time_s:6.1f} s wall = "
              f"{r.sim_time_s / r.wall_time_s:6.1f} x real time ({r.plans} plans, planner {r.planner_wall_s:.1f} s, "
              f"ended: {r.end_reason})")
    # per simulated second, in case the two runs end a few frames apart
    cost = (lay.wall_time_s / lay.sim_time_s) / (bare.wall_time_s / bare.sim_time_s) - 1.0
    print(f"loop {sc.name} (jsbsim, endurance {endurance_s:.0f} s): MAVLink layer cost {100 * cost:.1f} % "
          f"(target < 20 %)")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="demo", help="scenario file or shipped name")
    ap.add_argument("--endurance-s", type=float, help="override the scenario's endurance")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each, alternated (best kept)")
    ap.add_argument("--skip-uploads", action="store_true")
    a = ap.parse_args()
    if not a.skip_uploads:
        uploads()
        rtf()
    loop_rtf(a.scenario, a.endurance_s, a.repeats)
