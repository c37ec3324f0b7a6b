"""The whole co-simulation against bare JSBSim, in one process and one run.

Bare: the trimmed sar_uav stepped by fdm.run() alone (the ceiling), the best of BARE_REPEATS minutes of
simulated flight. Full loop:
`cosim.loop.run` on a paper-10km instance with two targets of 10,000 particles each, the bnb35 planner, the
JSBSim aircraft with the kalman estimator and the attitude-true camera, the belief update every frame; the
truth is hidden so the search flies until the battery's reserve sends it home. A short warm-up run first
loads (or, on a fresh checkout, compiles) the numba kernels. Prints physics steps per second of bare
JSBSim and of the loop without and with the MAVLink mission layer, their ratio (targets: >= 0.5 for the loop, >= 0.55 through MAVLink),
and the real-time factor (target: >= 300 x on one core). These machines are shared and a run's speed
moves by up to 30 %, so bare and both loops are measured ROUNDS times, interleaved, and each figure is
its best round (a figure is never better than what the code can do; the best round is the least
disturbed one). The same ratios by CPU time (every thread of the process, MAVSDK's included, against bare
JSBSim's CPU time) follow: on a loaded machine they move less than the wall-clock ones. For context it
also flies the scenario's flight model alone (the same aircraft, estimator, turbulence and camera
footprint, on a lawnmower, for as long as the loop flew) with no sensing, belief, planner or MAVLink: the
ceiling any loop around that flight model can reach; the loop without MAVLink beside an idle connected
mission layer (what the link's threads cost the simulation thread when nothing is sent); where the MAVLink
path's extra time goes (the simulation thread's own CPU time against the loop's, the other threads', the
transfers); and the MAVLink path with the transfers' core sharing (`cosim.mavlink.affinity`) off.

    python benchmarks/bench_cosim.py
"""

from __future__ import annotations

import resource
import time

from cosim import drift, loop, scenario
from cosim import flight as _flight
from cosim.campaign import _preload
from cosim.flight import aircraft as ac
from cosim.geo import CellGrid
from cosim.mavlink import affinity
from planners.base import Waypoint

PHYSICS_HZ = 120
BARE_REPEATS = 3


def cpu_s() -> float:
    """CPU seconds of this process, all threads (MAVSDK runs in process, as a C library on its own threads)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    return me.ru_utime + me.ru_stime


def bare_steps_per_s() -> tuple[float, float]:
    """(steps per wall second, steps per CPU second), each the best of BARE_REPEATS minutes."""
    fdm = ac.new_fdm(1.0 / PHYSICS_HZ)
    ac.trim_cruise(fdm, 18.0, 100.0, ac.battery_for_endurance(3600.0))
    run = fdm.run
    best = best_cpu = 0.0
    for _ in range(BARE_REPEATS):
        n = 60 * PHYSICS_HZ
        t0, c0 = time.perf_counter(), cpu_s()
        for _ in range(n):
            run()
        best = max(best, n / (time.perf_counter() - t0))
        best_cpu = max(best_cpu, n / max(cpu_s() - c0, 1e-9))
    return best, best_cpu


def flight_alone_s(sc, inst, sim_s: float) -> tuple[float, float]:
    """(wall s, CPU s) of the scenario's flight model flown alone for sim_s: legs 6 km long, 200 m apart."""
    grid = CellGrid(sc.search.cell_m, sc.search.grid_size_m / 2.0)
    model = _flight.from_scenario(sc.search.flight, sc, inst, grid, (0.0, 0.0))
    legs = []
    for j in range(100):  # east, then west, each line 200 m north of the last
        x0 = -3000.0 if j % 2 == 0 else 3000.0
        legs += [Waypoint(x0, 2000.0 + 200.0 * j), Waypoint(-x0, 2000.0 + 200.0 * j)]
    model.set_waypoints(legs)
    t0, c0 = time.perf_counter(), cpu_s()
    while model.t_s < sim_s and model.step() is not None:
        pass
    return time.perf_counter() - t0, cpu_s() - c0


def loop_beside_idle_link_s(sc, inst, cloud) -> float:
    """Wall s of the loop without MAVLink while a connected mission layer (vehicle thread, MAVSDK ground
    station, a mission started) idles beside it in the same process: what the link's threads cost the
    simulation thread when there is no traffic (a vehicle thread polling at 20 Hz made this 30-40 % slower)."""
    from cosim.mavlink.layer import MavlinkMissionLayer

    grid = CellGrid(sc.search.cell_m, sc.search.grid_size_m / 2.0)
    idle = MavlinkMissionLayer(_flight.from_scenario(sc.search.flight, sc, inst, grid, (0.0, 0.0)), inst.frame,
                               airspeed_mps=sc.uav.airspeed_mps)
    try:
        idle.set_waypoints([Waypoint(1000.0, 1000.0), Waypoint(2000.0, 2000.0)])
        t0 = time.perf_counter()
        loop.run(sc, instance=inst, drift_result=cloud, mavlink=False)
        return time.perf_counter() - t0
    finally:
        idle.close()


_preload()
sc = scenario.load("paper-10km").with_overrides(
    targets={"count": 2}, uav={"endurance_s": 3600.0}, search={"flight": "jsbsim", "planner": "bnb35"})
inst = drift.make_instance(sc, 1)
cloud = drift.drift(inst).blind()

warm = scenario.load("paper-10km").with_overrides(
    targets={"count": 1, "particles": 1000}, uav={"endurance_s": 3600.0},
    search={"flight": "jsbsim", "planner": "bnb35"})
t0 = time.perf_counter()
loop.run(warm, seed=1)
print(f"warm-up run (kernels loaded or compiled): {time.perf_counter() - t0:.1f} s")

ROUNDS = 2
TARGETS = {"full loop": 0.5, "full loop + MAVLink": 0.55}
bare = bare_cpu = 0.0
alone = alone_cpu = beside = unshared = float("inf")
best: dict[str, tuple] = {}  # label -> (result, wall s, (simulation thread CPU s, other threads' CPU s)), fastest round
least_cpu: dict[str, float] = {}  # label -> the least process CPU s of any round


def unshared_mavlink_s() -> float:
    """Wall s of the MAVLink path with the transfers' core sharing (cosim.mavlink.affinity) off."""
    affinity.SHARE_CORE = False
    try:
        t0 = time.perf_counter()
        loop.run(sc, instance=inst, drift_result=cloud, mavlink=True)
        return time.perf_counter() - t0
    finally:
        affinity.SHARE_CORE = True


for r in range(ROUNDS):
    b, bc = bare_steps_per_s()
    bare, bare_cpu = max(bare, b), max(bare_cpu, bc)
    if r % 2:  # the off run on either side of the on run, by round
        unshared = min(unshared, unshared_mavlink_s())
    for label, mavlink in (("full loop", False), ("full loop + MAVLink", True)):
        t0, c0, s0 = time.perf_counter(), cpu_s(), time.thread_time()
        res = loop.run(sc, instance=inst, drift_result=cloud, mavlink=mavlink)
        wall, cpu, sim_cpu = time.perf_counter() - t0, cpu_s() - c0, time.thread_time() - s0
        if label not in best or wall < best[label][1]:
            best[label] = (res, wall, (sim_cpu, cpu - sim_cpu))
        least_cpu[label] = min(cpu, least_cpu.get(label, cpu))
    w, c = flight_alone_s(sc, inst, best["full loop"][0].sim_time_s)
    alone, alone_cpu = min(alone, w), min(alone_cpu, c)
    if not r % 2:
        unshared = min(unshared, unshared_mavlink_s())
    beside = min(beside, loop_beside_idle_link_s(sc, inst, cloud))
results = [(label, res, wall, least_cpu[label]) for label, (res, wall, _) in best.items()]

print(f"bare JSBSim sar_uav:  {bare:9.0f} steps/s ({bare / PHYSICS_HZ:6.0f} x real time), best of "
      f"{ROUNDS * BARE_REPEATS} minutes simulated; loops: best of {ROUNDS} rounds")
for label, res, wall, cpu in results:
    full = res.sim_time_s * PHYSICS_HZ / wall
    print(f"{label + ':':<21} {full:9.0f} steps/s ({res.sim_time_s / wall:6.0f} x real time): "
          f"{res.sim_time_s:.0f} s flown in {wall:.1f} s wall ({cpu:.1f} s CPU, every thread), planner "
          f"{res.planner_wall_s:.2f} s, {len(res.track['t_s'])} sensor frames, ended: {res.end_reason}")
    print(f"  ratio to bare:       {full / bare:9.2f}  (target >= {TARGETS[label]}); by CPU time "
          f"{res.sim_time_s * PHYSICS_HZ / cpu / bare_cpu:.2f} (bare {bare_cpu:.0f} steps per CPU s); a 2 h "
          f"search takes {7200.0 / (res.sim_time_s / wall):.1f} s wall (target >= 300 x real time)")
(sim_loop, _), (sim_mav, others) = best["full loop"][2], best["full loop + MAVLink"][2]
transfers_s = sum(t.wall_s for t in best["full loop + MAVLink"][0].mission_log.transfers)
print(f"context, where the MAVLink path's extra time goes (best rounds): the simulation thread's own CPU "
      f"{sim_mav:.2f} s against {sim_loop:.2f} s in the loop, every other thread of the process (the vehicle "
      f"link's, MAVSDK's, numpy's) {others:.2f} s; the lockstep transfers {transfers_s:.2f} s of wall")
print(f"context, the MAVLink path without holding each transfer on one core (cosim.mavlink.affinity off): "
      f"{unshared:.2f} s against {best['full loop + MAVLink'][1]:.2f} s with it, ratio "
      f"{best['full loop + MAVLink'][1] / unshared:.2f} of the time")
sim_s = best["full loop"][0].sim_time_s
print(f"context, the flight model alone (autopilot tick, plant, camera footprint; no sensing, belief, planner or "
      f"MAVLink): {sim_s * PHYSICS_HZ / alone:9.0f} steps/s, ratio to bare {sim_s * PHYSICS_HZ / alone / bare:.2f} "
      f"(by CPU {sim_s * PHYSICS_HZ / alone_cpu / bare_cpu:.2f}): the ceiling of any loop around it")
print(f"context, the loop beside an idle MAVLink link in the same process (vehicle thread and MAVSDK connected, "
      f"a mission started, no traffic): {beside:.2f} s against {best['full loop'][1]:.2f} s alone, ratio "
      f"{best['full loop'][1] / beside:.2f} (1.00: the idle link costs the simulation thread nothing)")
