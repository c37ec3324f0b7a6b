"""Drift budget: 2 targets x 10,000 particles x 5 h, and its accuracy against a 60 s time-step reference.

Prints the one-off costs (OpenDrift import, landmask), the wall time of the drift at the scenario's
default settings and at alternatives, and for each the median and 95th percentile distance between the
same particle's position after 5 h and the 60 s reference (same OpenDrift seed, so the same seeding and
leeway coefficients; jibes are random per step, so the per-particle difference includes the jibes that
happened differently -- we also report the centroid offset and the spread ratio, which do not).

    python benchmarks/bench_drift.py
"""

from __future__ import annotations

import time

import numpy as np

t0 = time.perf_counter()
import warnings

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from opendrift.models.leeway import Leeway  # noqa: F401
t_import = time.perf_counter() - t0

from cosim import drift, scenario  # noqa: E402

t0 = time.perf_counter()
drift.landmask()
t_mask = time.perf_counter() - t0

sc = scenario.load("paper-20km").with_overrides(
    targets={"count": 2}, uav={"endurance_s": 5 * 3600 - 1800.0}, drift={"margin_s": 1800.0})
inst = drift.make_instance(sc, 4)
assert inst.n_targets == 2 and sc.targets.particles == 10_000


def final(res):
    return np.concatenate([res.east_m[k][-1] for k in range(2)]), np.concatenate([res.north_m[k][-1] for k in range(2)])


def timed(**kw):
    t = time.perf_counter()
    res = drift.run_leeway(inst, **kw)
    return res, time.perf_counter() - t


print(f"one-off: OpenDrift Leeway import {t_import:.1f} s, landmask {t_mask:.1f} s (once per process)")
ref, t_ref = timed(time_step_s=60.0, output_step_s=900.0)
re, rn = final(ref)
print(f"reference: 60 s steps (Leeway steps forward Euler): {t_ref:.2f} s, {ref.times_s[-1] / 3600:.1f} h, "
      f"{sum(e.shape[1] for e in ref.east_m)} particles")
print(f"{'time step':>10} {'wall s':>8} {'vs ref':>7} {'median m':>9} {'p95 m':>8} "
      f"{'centroid m':>11} {'spread ratio':>13}")
for dt in [900.0, 450.0, 300.0, 180.0]:
    res, wall = timed(time_step_s=dt, output_step_s=900.0)
    e, n = final(res)
    d = np.hypot(e - re, n - rn)
    c = np.hypot(e.mean() - re.mean(), n.mean() - rn.mean())
    spread = np.sqrt(e.var() + n.var()) / np.sqrt(re.var() + rn.var())
    mark = "  <- default" if dt == sc.drift.time_step_s else ""
    print(f"{dt:>10.0f} {wall:>8.2f} {wall / t_ref:>7.2f} {np.median(d):>9.1f} "
          f"{np.percentile(d, 95):>8.1f} {c:>11.1f} {spread:>13.3f}{mark}")
print("budget: the default must take at most 5 s on this machine (import and landmask aside)")
