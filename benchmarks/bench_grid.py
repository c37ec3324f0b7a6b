"""Grid-model runs: seconds per planner for a 2 h mission, and the projected wall time of the paper's table.

One paper-20km instance (2 targets, 10,000 particles each) is drifted once; every planner then flies the
full 2 h endurance (the targets are made unfindable by moving the truth far away, so no run ends early and
the figures are for the whole mission). The projection of the paper's full table (3 distances x 5 planners
x 500 instances) uses the drift time plus the planner runs per instance, spread over this machine's cores.

    python benchmarks/bench_grid.py
"""

from __future__ import annotations

import os
import time

import numpy as np

from cosim import drift, loop, scenario

PLANNERS = ["spiral", "boustrophedon", "bnb15", "bnb35", "bnb50"]

sc = scenario.load("paper-20km").with_overrides(targets={"count": 2})
inst = drift.make_instance(sc, 1)
from cosim.campaign import _preload

_preload()  # OpenDrift import and landmask: one-off per process, not part of the drift figure
t0 = time.perf_counter()
res = drift.run_leeway(inst).blind()  # hide the truth: every run flies the whole endurance
t_drift = time.perf_counter() - t0
print(f"drift: {inst.n_targets} targets x {sc.targets.particles} particles x "
      f"{res.times_s[-1] / 3600:.1f} h in {t_drift:.2f} s")
print(f"{'planner':<14}{'run s':>8}{'planner s':>11}{'sim min':>9}{'moves':>7}{'plans':>7}{'belief POS':>12}")
per_instance = t_drift
for name in PLANNERS:
    t = time.perf_counter()
    r = loop.run(sc, planner=name, instance=inst, drift_result=res)
    wall = time.perf_counter() - t
    per_instance += wall
    print(f"{name:<14}{wall:>8.2f}{r.planner_wall_s:>11.2f}{r.sim_time_s / 60:>9.1f}{len(r.track['t_s']):>7}"
          f"{r.plans:>7}{r.metrics.belief_pos:>12.3f}")
cores = os.cpu_count() or 1
total_h = 3 * 500 * per_instance / cores / 3600
print(f"per instance (drift + 5 planners): {per_instance:.1f} s; paper's full table 3 x 5 x 500 on {cores} cores: "
      f"{total_h:.2f} h projected (runs that find early end sooner: this is an upper figure)")
print("target: every planner's 2 h run at most 1 s")
