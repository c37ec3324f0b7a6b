"""What a short block of the simulation thread costs the computing around it, on this machine.

The MAVLink path blocks the loop thread in MAVSDK for each lockstep mission upload (65 of them, 3-4 ms
each, in bench_cosim.py's flight). This flies bench_cosim.py's loop (no MAVLink) with the same number of
pauses of the same length, once sleeping (the thread blocks, the core idles) and once spinning (the thread
stays on the core), and prints each against the loop without pauses, pauses excluded. On a virtual machine
whose idle core the host gives away, the frames after a sleep run slower (cold caches); spinning shows what
the pause itself costs. Interleaved, ROUNDS rounds, best of each.

    python benchmarks/bench_idle.py
"""

from __future__ import annotations

import time

from cosim import drift, loop, scenario
from cosim.campaign import _preload
from cosim.flight import flying

PAUSE_S = 0.0037  # a lockstep upload's wall time in bench_cosim.py's flight
EVERY_FRAMES = 100  # 6602 frames, 65 uploads
ROUNDS = 3

_preload()
sc = scenario.load("paper-10km").with_overrides(
    targets={"count": 2}, uav={"endurance_s": 3600.0}, search={"flight": "jsbsim", "planner": "bnb35"})
inst = drift.make_instance(sc, 1)
cloud = drift.drift(inst).blind()
loop.run(sc.with_overrides(targets={"count": 1, "particles": 1000}), seed=1)  # kernels loaded

state = {"mode": None, "frames": 0, "paused_s": 0.0}
step = flying.FlyingModel.step


def paused_step(self):
    state["frames"] += 1
    if state["mode"] and state["frames"] % EVERY_FRAMES == 0:
        t0 = time.perf_counter()
        if state["mode"] == "sleep":
            time.sleep(PAUSE_S)
        else:
            while time.perf_counter() - t0 < PAUSE_S:
                pass
        state["paused_s"] += time.perf_counter() - t0
    return step(self)


flying.FlyingModel.step = paused_step
best: dict[str, float] = {}
for _ in range(ROUNDS):
    for mode in (None, "sleep", "spin"):
        state.update(mode=mode, frames=0, paused_s=0.0)
        t0 = time.perf_counter()
        loop.run(sc, instance=inst, drift_result=cloud, mavlink=False)
        wall = time.perf_counter() - t0 - state["paused_s"]
        best[str(mode)] = min(best.get(str(mode), float("inf")), wall)
base = best["None"]
print(f"loop without pauses: {base:.2f} s (best of {ROUNDS})")
for mode in ("sleep", "spin"):
    print(f"with a {PAUSE_S * 1e3:.1f} ms {mode} every {EVERY_FRAMES} frames: {best[mode]:.2f} s without the pauses "
          f"themselves, {best[mode] / base:.2f} of the loop without pauses")
