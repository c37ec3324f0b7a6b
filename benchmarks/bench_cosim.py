"""The whole co-simulation against bare JSBSim, in one process and one run.

Bare: the trimmed sar_uav stepped by fdm.run() alone (the ceiling), the best of BARE_REPEATS minutes of
simulated flight. Full loop:
`cosim.loop.run` on a paper-10km instance with two targets of 10,000 particles each, the bnb35 planner, the
JSBSim aircraft with the kalman estimator and the attitude-true camera, the belief update every frame; the
truth is hidden so the search flies until the battery's reserve sends it home. A short warm-up run first
loads (or, on a fresh checkout, compiles) the numba kernels. Prints physics steps per second of bare
JSBSim and of the loop without and with the MAVLink mission layer, their ratio (issue 3's target: >= 0.5),
and the real-time factor (target: >= 300 x on one core). These machines are shared and a run's speed
moves by up to 30 %, so bare and both loops are measured ROUNDS times, interleaved, and each figure is
its best round (a figure is never better than what the code can do; the best round is the least
disturbed one).

    python benchmarks/bench_cosim.py
"""

from __future__ import annotations

import time

from cosim import drift, loop, scenario
from cosim.campaign import _preload
from cosim.flight import aircraft as ac

PHYSICS_HZ = 120
BARE_REPEATS = 3


def bare_steps_per_s() -> float:
    fdm = ac.new_fdm(1.0 / PHYSICS_HZ)
    ac.trim_cruise(fdm, 18.0, 100.0, ac.battery_for_endurance(3600.0))
    run = fdm.run
    best = 0.0
    for _ in range(BARE_REPEATS):
        n = 60 * PHYSICS_HZ
        t0 = time.perf_counter()
        for _ in range(n):
            run()
        best = max(best, n / (time.perf_counter() - t0))
    return best


_preload()
sc = scenario.load("paper-10km").with_overrides(
    targets={"count": 2}, uav={"endurance_s": 3600.0}, search={"flight": "jsbsim", "planner": "bnb35"})
inst = drift.make_instance(sc, 1)
cloud = drift.drift(inst)
for k in range(cloud.n_targets):
    cloud.truth_east_m[k] = cloud.truth_east_m[k] + 1e7

warm = scenario.load("paper-10km").with_overrides(
    targets={"count": 1, "particles": 1000}, uav={"endurance_s": 3600.0},
    search={"flight": "jsbsim", "planner": "bnb35"})
t0 = time.perf_counter()
loop.run(warm, seed=1)
print(f"warm-up run (kernels loaded or compiled): {time.perf_counter() - t0:.1f} s")

ROUNDS = 2
bare = 0.0
best: dict[str, tuple] = {}
for _ in range(ROUNDS):
    bare = max(bare, bare_steps_per_s())
    for label, mavlink in (("full loop", False), ("full loop + MAVLink", True)):
        t0 = time.perf_counter()
        res = loop.run(sc, instance=inst, drift_result=cloud, mavlink=mavlink)
        wall = time.perf_counter() - t0
        if label not in best or wall < best[label][1]:
            best[label] = (res, wall)
results = [(label, res, wall) for label, (res, wall) in best.items()]

print(f"bare JSBSim sar_uav:  {bare:9.0f} steps/s ({bare / PHYSICS_HZ:6.0f} x real time), best of "
      f"{ROUNDS * BARE_REPEATS} minutes simulated; loops: best of {ROUNDS} rounds")
for label, res, wall in results:
    full = res.sim_time_s * PHYSICS_HZ / wall
    print(f"{label + ':':<21} {full:9.0f} steps/s ({res.sim_time_s / wall:6.0f} x real time): "
          f"{res.sim_time_s:.0f} s flown in {wall:.1f} s wall, planner {res.planner_wall_s:.2f} s, "
          f"{len(res.track['t_s'])} sensor frames, ended: {res.end_reason}")
    print(f"  ratio to bare:       {full / bare:9.2f}  (target >= 0.5); a 2 h search takes "
          f"{7200.0 / (res.sim_time_s / wall):.1f} s wall (target >= 300 x real time)")
