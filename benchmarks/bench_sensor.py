"""Sensor hot path: footprint tests on 20,000 particles and the footprint projection, microseconds per call.

The loop calls `contains` on every unfound target's particles twice per second, and projects two poses per
frame (`frame_footprint`). Three particle clouds around a 100 m footprint: spread 2 km (early in a search:
few particles near the footprint), 150 m and 60 m (late: most of them near or inside). Each figure is the
best of 5 repeats.

    python benchmarks/bench_sensor.py
"""

from __future__ import annotations

import math
import time

import numpy as np
import shapely

from cosim.sensor import (Camera, PolygonFootprint, Pose, RectFootprint, frame_footprint, project_footprint,
                          swept_footprint)

N = 20_000


def best_us(f, reps):
    f()
    best = math.inf
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(reps):
            f()
        best = min(best, (time.perf_counter() - t) / reps)
    return best * 1e6


cam = Camera.for_nadir_side(100.0, 100.0)
level = Pose(300.0, 200.0, 100.0, 0.0, 0.0, 0.0)
banked = Pose(300.0, 200.0, 100.0, math.radians(30.0), math.radians(3.0), math.radians(40.0))
rect = RectFootprint.square(300.0, 200.0, 100.0)
poly = PolygonFootprint(cam.footprint(banked))
swept = frame_footprint(cam, Pose(300.0 - 9.0 * math.sin(0.7), 200.0 - 9.0 * math.cos(0.7), 100.0,
                                  math.radians(30.0), math.radians(3.0), math.radians(31.0)), banked)
prepared = shapely.Polygon(poly.corners())
shapely.prepare(prepared)
prepared_swept = shapely.Polygon(swept.corners())
shapely.prepare(prepared_swept)

rng = np.random.default_rng(1)
print(f"contains() on {N} points, us per call (polygon: bbox prefilter + half-planes, numpy)")
swept_label = f"swept {len(swept.corners())}"
print(f"{'cloud sd':>9} {'inside':>7} {'rect':>7} {'polygon 4':>10} {swept_label:>9} "
      f"{'shapely 4':>10} {'shapely sw':>11} {'shapely/polygon':>16}")
for sd_m in (2000.0, 150.0, 60.0):
    e = rng.normal(300.0, sd_m, N)
    n = rng.normal(200.0, sd_m, N)
    assert (poly.contains(e, n) == shapely.contains_xy(prepared, e, n)).all()
    t_rect = best_us(lambda: rect.contains(e, n), 300)
    t_poly = best_us(lambda: poly.contains(e, n), 300)
    t_swept = best_us(lambda: swept.contains(e, n), 300)
    t_shp = best_us(lambda: shapely.contains_xy(prepared, e, n), 30)
    t_shp_sw = best_us(lambda: shapely.contains_xy(prepared_swept, e, n), 30)
    print(f"{sd_m:>8.0f}m {int(poly.contains(e, n).sum()):>7} {t_rect:>7.1f} {t_poly:>10.1f} {t_swept:>9.1f} "
          f"{t_shp:>10.1f} {t_shp_sw:>11.1f} {t_shp / t_poly:>15.1f}x")

print("\nfootprint construction, us per call")
corners0, corners1 = cam.footprint(level), cam.footprint(banked)
steep = Pose(0.0, 0.0, 100.0, math.radians(80.0), 0.0, 0.0)
rows = [
    ("project_footprint, level", lambda: project_footprint(0.0, 0.0, 100.0, 0.0, 0.0, 0.0, 53.13, 53.13)),
    ("Camera.project, 30 deg bank", lambda: cam.project(banked)),
    ("Camera.project, 80 deg bank (degraded, clipped)", lambda: cam.project(steep)),
    ("PolygonFootprint(4 corners)", lambda: PolygonFootprint(corners1)),
    ("swept_footprint (hull of 8 corners)", lambda: swept_footprint(corners0, corners1)),
    ("frame_footprint (2 projections + sweep)", lambda: frame_footprint(cam, level, banked)),
]
for label, f in rows:
    print(f"{label:<50} {best_us(f, 2000):>8.1f}")
t_frame = best_us(lambda: frame_footprint(cam, level, banked), 2000)
e, n = rng.normal(300.0, 2000.0, N), rng.normal(200.0, 2000.0, N)
t_c = best_us(lambda: swept.contains(e, n), 300)
print(f"\none frame, 2 targets x {N} particles (2 km cloud): frame_footprint + 2 contains = "
      f"{t_frame + 2 * t_c:.0f} us, {2 * (t_frame + 2 * t_c) / 1e3:.2f} ms per simulated second at 2 Hz")
