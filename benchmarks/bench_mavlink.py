"""MAVLink layer cost: mission upload time for 10, 100 and 1000 items through MAVSDK to our vehicle, and the
real-time factor of a JSBSim flight with the mission layer against the same flight bare, in the same run.

Until the loop integration lands this flies a JSBSimFlight over a simple lawnmower waypoint list.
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
    link = UdpVehicleLink(v, [f"udpout:127.0.0.1:{port}"]).start()
    gcs = GroundStation(f"udpin://127.0.0.1:{port}")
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


if __name__ == "__main__":
    uploads()
    rtf()
