"""Planner timing: milliseconds per plan() call and planner wall seconds per simulated hour of a grid mission.

Belief: a synthetic cloud per target of 10,000 particles, Gaussian with 600 m standard deviation, drifting
at a constant velocity plus a random walk (the spread grows to about 900 m in 2 h), stored every 60 s and
linearly interpolated like drift output, so `positions(t)` costs what an interpolation over every particle
costs. Randomness comes from one seeded numpy Generator.

Two measurements per planner:
1. per call: plan() on fresh planners, from the takeoff (transit) and from the cloud's centroid (on scene);
2. per mission: a minimal grid flight model following the lead engineer's rules (waypoints snapped to
   cells, one move per cell_m / airspeed, diagonal while both offsets are non-zero for 8-connectivity,
   east-west first for 4; the footprint is the UAV's cell and multiplies the weights inside by 1 - POD;
   asked again on completion, on a find and after replan_after_s). Only plan() is timed. By default the
   hidden truth is never found (--find to draw one), so every planner works for the whole mission: the
   worst case for planning time.

3. against a JSBSim run (`--jsbsim PLANNER`, default pos-rate; `none` to skip): one real `cosim.loop.run` of a
   shipped scenario (`--jsbsim-scenario`, default paper-20km, instance `--jsbsim-seed`) with the JSBSim
   aircraft and the MAVLink mission layer, the truth moved away so the search lasts until the battery's
   reserve. It prints the run's wall seconds per simulated hour, the planner's share of them
   (`planner_wall_s`, only plan() calls) and their ratio: the issue's budget for pos-rate is < 5 %.
   The drift comes from the cache when it is there (else OpenDrift runs once, some 20-40 s).

`--turn-radius-m` tells the planners a fixed wing's turn radius (the IAMSAR patterns then plan loops and
skip-line orders as for a flying model; the minimal flight model still hops cells). `--option NAME.KEY=V`
passes planner options (e.g. bnb50.time_true=true).

Figures are printed, not asserted. Run: python benchmarks/bench_planners.py [--help]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

import planners
from cosim.geo import CellGrid
from planners.base import Limits, TargetView, VehicleState, View


class SyntheticCloud:
    """Particles every `frame_s` seconds: Gaussian seed, constant drift, random-walk spreading."""

    def __init__(self, rng: np.random.Generator, centre_m: tuple[float, float], sigma_m: float,
                 n_particles: int, drift_mps: tuple[float, float], diffusivity_m2ps: float,
                 duration_s: float, frame_s: float = 60.0):
        self.frame_s = frame_s
        n_frames = int(math.ceil(duration_s / frame_s)) + 2
        step_m = math.sqrt(2.0 * diffusivity_m2ps * frame_s)
        e0 = centre_m[0] + rng.normal(0.0, sigma_m, n_particles)
        n0 = centre_m[1] + rng.normal(0.0, sigma_m, n_particles)
        walk_e = np.cumsum(rng.normal(0.0, step_m, (n_frames, n_particles)), axis=0)
        walk_n = np.cumsum(rng.normal(0.0, step_m, (n_frames, n_particles)), axis=0)
        walk_e[0] = walk_n[0] = 0.0
        t = np.arange(n_frames)[:, None] * frame_s
        self.east = e0 + drift_mps[0] * t + walk_e
        self.north = n0 + drift_mps[1] * t + walk_n

    def positions(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        x = min(max(t_s / self.frame_s, 0.0), len(self.east) - 1.000001)
        k = int(x)
        f = x - k
        return (self.east[k] + f * (self.east[k + 1] - self.east[k]),
                self.north[k] + f * (self.north[k + 1] - self.north[k]))


DEFAULT_PLANNERS = ("spiral,boustrophedon,bnb15,bnb35,bnb50,expanding-square,sector,parallel-track,"
                    "creeping-line")
OPTIONS: dict[str, dict] = {}  # planner name -> options, from --option


def make_planner(name: str):
    return planners.make(name, OPTIONS.get(name))


def make_limits(connectivity: int, turn_radius_m: float = 0.0) -> Limits:
    return Limits(airspeed_mps=18.0, altitude_m=100.0, footprint_m=100.0, turn_radius_m=turn_radius_m,
                  grid=CellGrid(100.0, 125_000.0), connectivity=connectivity, pod=1.0)


def make_view(t_s, east_m, north_m, time_left_s, limits, clouds, weights, found) -> View:
    targets = tuple(TargetView(k, weights[k], clouds[k].positions)
                    for k in range(len(clouds)) if k not in found)
    vehicle = VehicleState(east_m, north_m, limits.altitude_m, 0.0, limits.airspeed_mps,
                           limits.airspeed_mps, time_left_s)
    return View(t_s, vehicle, (0.0, 0.0), limits, targets, tuple(sorted(found)))


def per_call_ms(name, limits, clouds, repeats) -> tuple[float, float]:
    """Median ms of plan() from the takeoff and from the first target's centroid, fresh planner each time."""
    weights = [np.full(len(c.east[0]), 1.0 / len(c.east[0])) for c in clouds]
    ce, cn = np.mean(clouds[0].east[0]), np.mean(clouds[0].north[0])
    out = []
    for east_m, north_m in ((0.0, 0.0), (float(ce), float(cn))):
        samples = []
        for _ in range(repeats):
            planner = make_planner(name)
            view = make_view(0.0, east_m, north_m, 7200.0, limits, clouds, weights, set())
            t0 = time.perf_counter()
            planner.plan(view)
            samples.append(time.perf_counter() - t0)
        out.append(1e3 * statistics.median(samples))
    return out[0], out[1]


def mission(name, limits, clouds, mission_s, rng, find: bool) -> dict:
    """Fly one mission in a minimal grid model; returns planner timing and what was observed."""
    grid = limits.grid
    planner = make_planner(name)
    weights = [np.full(len(c.east[0]), 1.0 / len(c.east[0])) for c in clouds]
    truth = [int(rng.integers(len(c.east[0]))) for c in clouds]
    found: set[int] = set()
    first_find_s = None
    cell_s = grid.cell_m / limits.airspeed_mps
    ui, uj = (int(x) for x in grid.index(0.0, 0.0))
    t_s = 0.0
    times: list[float] = []
    stalls = 0

    def ask():
        e, n = grid.centre(ui, uj)
        view = make_view(t_s, float(e), float(n), mission_s - t_s, limits, clouds, weights, found)
        t0 = time.perf_counter()
        plan = planner.plan(view)
        times.append(time.perf_counter() - t0)
        if not plan.waypoints:
            raise AssertionError(f"{name} returned an empty plan at t={t_s:.0f} s")
        cells = [tuple(int(x) for x in grid.index(w.east_m, w.north_m)) for w in plan.waypoints]
        return plan, cells, t_s

    plan, cells, t_plan = ask()
    idx = 0
    last_ask_t = t_s
    while t_s < mission_s:
        while idx < len(cells) and cells[idx] == (ui, uj):
            idx += 1
        if idx >= len(cells):
            if not plan.replan_on_complete:
                break
            if last_ask_t == t_s and len(times) > 1:
                stalls += 1  # asked twice without moving: let a move's time pass so the loop cannot spin
                t_s += cell_s
            plan, cells, t_plan = ask()
            last_ask_t = t_s
            idx = 0
            continue
        ti, tj = cells[idx]
        di, dj = int(np.sign(ti - ui)), int(np.sign(tj - uj))
        if limits.connectivity == 4 and di != 0:
            dj = 0
        ui, uj = ui + di, uj + dj
        t_s += cell_s * (math.sqrt(2.0) if di and dj else 1.0)
        replan = False
        for k, cloud in enumerate(clouds):
            if k in found:
                continue
            e, n = cloud.positions(t_s)
            ci, cj = grid.index(e, n)
            inside = (ci == ui) & (cj == uj)
            weights[k][inside] *= 1.0 - limits.pod
            if find and inside[truth[k]] and rng.random() < limits.pod:
                found.add(k)
                first_find_s = t_s if first_find_s is None else first_find_s
                replan = replan or plan.replan_on_find
        if not [k for k in range(len(clouds)) if k not in found]:
            break
        if plan.replan_after_s is not None and t_s - t_plan >= plan.replan_after_s:
            replan = True
        if replan:
            plan, cells, t_plan = ask()
            last_ask_t = t_s
            idx = 0
    pos = [max(0.0, 1.0 - float(w.sum())) for w in weights]
    return {"calls": len(times), "total_s": sum(times), "mean_ms": 1e3 * statistics.mean(times),
            "max_ms": 1e3 * max(times), "pos": pos, "found": sorted(found), "first_find_s": first_find_s,
            "stalls": stalls, "stats": getattr(planner, "stats", None)}


class _CpuTimed:
    """A planner whose plan() calls are also timed in this thread's CPU seconds (the loop times their wall)."""

    def __init__(self, planner):
        self._planner = planner
        self.cpu_s = 0.0

    def plan(self, view):
        t0 = time.thread_time()
        try:
            return self._planner.plan(view)
        finally:
            self.cpu_s += time.thread_time() - t0

    def __getattr__(self, name):
        return getattr(self._planner, name)


def jsbsim_share(planner: str, scenario_name: str, seed: int) -> dict:
    """Planner time against the whole run's, in one JSBSim run of a shipped scenario (truth hidden).

    Wall: the loop's planner_wall_s over the run's wall. CPU: plan()'s thread CPU over the process's CPU
    (every thread: MAVSDK runs in process, as a C library on its own threads). On a
    loaded machine the CPU share is the steadier figure: a plan() call that is preempted counts whole
    time slices of other processes in its wall time.
    """
    from cosim import drift, loop, scenario
    from cosim.campaign import _preload

    _preload()
    loop.warm_kernels()
    sc = scenario.load(scenario_name).with_overrides(search={"flight": "jsbsim", "planner": planner})
    inst = drift.make_instance(sc, seed)
    cloud = drift.drift(inst).blind()  # never found: the planner works until the reserve sends it home
    timed: list[_CpuTimed] = []
    make = loop.make_planner

    def make_timed(*args, **kwargs):
        timed.append(_CpuTimed(make(*args, **kwargs)))
        return timed[-1]

    make_planner(planner)  # the planner's kernels loaded before the run's clock starts, as in a campaign
    loop.make_planner = make_timed
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        res = loop.run(sc, instance=inst, drift_result=cloud)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        loop.make_planner = make
    hours = res.sim_time_s / 3600.0
    return {"targets": cloud.n_targets, "sim_h": hours, "wall_per_h": wall / hours,
            "planner_per_h": res.planner_wall_s / hours, "plans": res.plans, "end": res.end_reason,
            "share": res.planner_wall_s / wall, "cpu_per_h": cpu / hours, "planner_cpu_per_h": timed[0].cpu_s / hours,
            "cpu_share": timed[0].cpu_s / cpu}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planners", default=DEFAULT_PLANNERS)
    ap.add_argument("--option", action="append", default=[], metavar="NAME.KEY=VALUE",
                    help="planner option, e.g. bnb50.time_true=true (repeatable)")
    ap.add_argument("--turn-radius-m", type=float, default=0.0, help="turn radius told to the planners")
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--sigma-m", type=float, default=600.0)
    ap.add_argument("--distance-km", type=float, default=20.0, help="first target's distance from takeoff")
    ap.add_argument("--targets", type=int, default=1, choices=(1, 2))
    ap.add_argument("--connectivity", type=int, default=8, choices=(4, 8))
    ap.add_argument("--mission-s", type=float, default=7200.0)
    ap.add_argument("--repeats", type=int, default=20, help="per-call timing repeats")
    ap.add_argument("--find", action="store_true", help="draw a hidden truth per target that can be found")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jsbsim", default="pos-rate", metavar="PLANNER",
                    help="planner flown in one JSBSim run for its share of the run's wall time ('none': skip)")
    ap.add_argument("--jsbsim-scenario", default="paper-20km")
    ap.add_argument("--jsbsim-seed", type=int, default=0)
    args = ap.parse_args()

    for spec in args.option:
        key, _, value = spec.partition("=")
        name, _, opt = key.rpartition(".")
        if not name or not opt or not value:
            ap.error(f"--option {spec!r}: expected NAME.KEY=VALUE")
        low = value.lower()
        OPTIONS.setdefault(name, {})[opt] = (low == "true" if low in ("true", "false") else
                                             float(value) if any(c in value for c in ".e") else
                                             int(value) if value.lstrip("-").isdigit() else value)
    rng = np.random.default_rng(args.seed)
    limits = make_limits(args.connectivity, args.turn_radius_m)
    d_m = 1000.0 * args.distance_km
    centres = [(0.3 * d_m, 0.954 * d_m), (-0.6 * d_m, 0.5 * d_m)][:args.targets]
    drifts = [(0.25, 0.15), (-0.1, 0.3)]
    t0 = time.perf_counter()
    clouds = [SyntheticCloud(rng, c, args.sigma_m, args.particles, v, 31.0, args.mission_s + 3600.0)
              for c, v in zip(centres, drifts)]
    print(f"clouds: {args.targets} x {args.particles} particles, sigma {args.sigma_m:.0f} m, first at "
          f"{args.distance_km:.0f} km; built in {time.perf_counter() - t0:.1f} s")
    print(f"grid: 100 m cells, {args.connectivity}-connected, 18 m/s, POD 1; mission {args.mission_s:.0f} s")

    t0 = time.perf_counter()
    planners.bnb.local_path(np.ones((3, 3)), (1, 1), 2)  # numba: load the cached kernel (or compile it)
    print(f"bnb kernel load/compile, once per process: {time.perf_counter() - t0:.2f} s")
    # The sensor-footprint scale of a perfect cookie cutter: POS <= 1 - exp(-Z / (2 pi sigma^2)).
    transit_s = d_m / limits.airspeed_mps
    z_m2 = limits.airspeed_mps * max(args.mission_s - transit_s, 0.0) * limits.footprint_m
    sigma_arrive = math.sqrt(args.sigma_m ** 2 + 2.0 * 31.0 * transit_s)
    print(f"reference: stationary cookie-cutter bound on POS for one target (sigma {sigma_arrive:.0f} m at "
          f"arrival, {args.mission_s - transit_s:.0f} s on scene): "
          f"{1.0 - math.exp(-z_m2 / (2.0 * math.pi * sigma_arrive ** 2)):.3f}")
    print()
    header = (f"{'planner':<18}{'transit ms':>11}{'on-scene ms':>12}{'calls':>7}{'mean ms':>9}{'max ms':>8}"
              f"{'mission s':>10}{'s/sim h':>9}  POS per target / notes")
    print(header)
    print("-" * len(header))
    for name in args.planners.split(","):
        transit_ms, scene_ms = per_call_ms(name, limits, clouds, args.repeats)
        res = mission(name, limits, clouds, args.mission_s, np.random.default_rng(args.seed + 1), args.find)
        notes = " ".join(f"{p:.3f}" for p in res["pos"])
        if args.find:
            notes += f"; found {res['found']}" + (f" first at {res['first_find_s'] / 60:.1f} min"
                                                  if res["first_find_s"] is not None else "")
        st = res["stats"]
        if st:
            notes += (f"; local {st['local']}, capped {st['capped']}, nodes/local "
                      f"{st['expansions'] / max(st['local'], 1):.0f}, reposition {st['reposition']}")
        if res["stalls"]:
            notes += f"; {res['stalls']} stalls"
        per_hour = res["total_s"] / (args.mission_s / 3600.0)
        print(f"{name:<18}{transit_ms:>11.2f}{scene_ms:>12.2f}{res['calls']:>7}{res['mean_ms']:>9.2f}"
              f"{res['max_ms']:>8.2f}{res['total_s']:>10.3f}{per_hour:>9.3f}  {notes}")
    if args.jsbsim != "none":
        j = jsbsim_share(args.jsbsim, args.jsbsim_scenario, args.jsbsim_seed)
        print()
        print(f"JSBSim run, {args.jsbsim_scenario} seed {args.jsbsim_seed} ({j['targets']} target(s), truth hidden), "
              f"{args.jsbsim}: {j['sim_h']:.2f} h simulated, {j['plans']} plans, ended: {j['end']}")
        print(f"  wall: run {j['wall_per_h']:.2f} s per simulated hour, planner {j['planner_per_h']:.3f} s: "
              f"{100.0 * j['share']:.1f} % of the run's wall time (issue 13: < 5 %)")
        print(f"  CPU:  run {j['cpu_per_h']:.2f} s per simulated hour, planner {j['planner_cpu_per_h']:.3f} s: "
              f"{100.0 * j['cpu_share']:.1f} % of the run's CPU time")


if __name__ == "__main__":
    main()
