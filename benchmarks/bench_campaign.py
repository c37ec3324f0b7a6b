"""Campaign throughput: runs per hour per core for each flight model, and the projected wall time of the
paper's full table (3 distances x 5 planners x 500 instances).

1. Serial, in this process (one core), the way a campaign task works: drift a paper instance once, then
   fly the five planners on it. Grid: every distance, `--instances` seeds each. Point-mass and JSBSim:
   paper-20km, `--flying-instances` seeds (they are slow). Runs end as in a campaign (all found, endurance,
   RTL), so the figures are what a campaign pays, drift included.
2. The same grid work through `run_dask_campaign` on a LocalCluster with one worker per core, to measure
   the parallel efficiency (scheduling, the store, the workers' own cores) that the projection uses.

Projection: 500 x sum over distances of (mean task seconds per instance) / cores / efficiency.

    python benchmarks/bench_campaign.py [--instances 2] [--flying-instances 1] [--flights grid,pointmass,jsbsim]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

PLANNERS = ["spiral", "boustrophedon", "bnb15", "bnb35", "bnb50"]
DISTANCES = ["paper-10km", "paper-20km", "paper-30km"]
TABLE_INSTANCES = 500


def serial(sc, seeds, flight):
    from cosim import campaign

    tasks = []
    for s in seeds:
        t0 = time.perf_counter()
        rows = campaign.run_instance(sc, s, PLANNERS, flight, use_cache=False)
        tasks.append((time.perf_counter() - t0, rows))
    return tasks


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--instances", type=int, default=2, help="grid instances per distance")
    ap.add_argument("--flying-instances", type=int, default=1, help="paper-20km instances for pointmass/jsbsim")
    ap.add_argument("--flights", default="grid,pointmass,jsbsim")
    ap.add_argument("--dask-instances", type=int, default=0, help="grid instances per distance on the "
                    "LocalCluster (default 2 per core)")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    os.environ.setdefault("COSIM_CACHE_DIR", tempfile.mkdtemp(prefix="bench-campaign-cache-"))

    from cosim import campaign, scenario

    t0 = time.perf_counter()
    campaign._preload()
    print(f"one-off per worker process: OpenDrift import + landmask {time.perf_counter() - t0:.1f} s")
    flights = args.flights.split(",")
    rates = {}
    per_distance = {}
    if "grid" in flights:
        n_runs = 0
        total = 0.0
        for name in DISTANCES:
            sc = scenario.load(name)
            tasks = serial(sc, range(1000, 1000 + args.instances), "grid")
            secs = [t for t, _ in tasks]
            per_distance[name] = sum(secs) / len(secs)
            n_runs += sum(len(r) for _, r in tasks)
            total += sum(secs)
            ok = [r for _, rows in tasks for r in rows if r["status"] == "ok"]
            print(f"grid {name}: {len(tasks)} instances x {len(PLANNERS)} planners, {per_distance[name]:.1f} s per "
                  f"instance (drift {sum(r['drift_wall_s'] for r in ok) / len(ok):.1f} s),"
                  f" success {sum(r['found'] for r in ok)}/{sum(r['targets'] for r in ok)}")
        rates["grid"] = 3600.0 * n_runs / total
    for flight in [f for f in flights if f != "grid"]:
        sc = scenario.load("paper-20km")
        tasks = serial(sc, range(1000, 1000 + args.flying_instances), flight)
        n_runs = sum(len(r) for _, r in tasks)
        total = sum(t for t, _ in tasks)
        rates[flight] = 3600.0 * n_runs / total
        rows = [r for _, rr in tasks for r in rr]
        print(f"{flight} paper-20km: {len(tasks)} instances x {len(PLANNERS)} planners in {total:.0f} s; per run "
              + ", ".join(f"{r['planner']} {r.get('wall_time_s', float('nan')):.0f} s ({r.get('end_reason', r['status'])}, "
                          f"{r.get('sim_time_s', 0) / 60:.0f} sim min)" for r in rows))

    eff = 1.0
    if "grid" in flights:
        n = args.dask_instances or 2 * cores
        variants = campaign.make_variants([scenario.load(name) for name in DISTANCES])
        import distributed

        t0 = time.perf_counter()
        cluster = distributed.LocalCluster(n_workers=cores, threads_per_worker=1, processes=True,
                                           dashboard_address=None)
        client = distributed.Client(cluster)
        client.register_plugin(campaign.PreloadPlugin(), name=campaign.PreloadPlugin.name)
        startup = time.perf_counter() - t0
        try:
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                res = campaign.run_dask_campaign(variants, n, PLANNERS, ["grid"], seed=2000, client=client,
                                                 store_path=Path(tmp) / "bench.sqlite", progress=False)
                wall = time.perf_counter() - t0
                from cosim.store import load_runs

                df = load_runs(Path(tmp) / "bench.sqlite")
        finally:
            client.close()
            cluster.close()
        task_s = df.groupby(["scenario", "seed"])["task_wall_s"].first().sum()
        serial_s = n * sum(per_distance.values())
        eff = serial_s / (wall * cores)
        print(f"dask LocalCluster, {cores} workers: start + worker preload {startup:.1f} s; {res.done} grid runs "
              f"({n} instances x 3 distances) in {wall:.1f} s wall; task seconds {task_s:.1f} (serial {serial_s:.1f}); "
              f"parallel efficiency vs serial {eff:.2f}; {3600 * res.done / wall / cores:.0f} runs/h/core")
        table_wall = TABLE_INSTANCES * wall / n + startup
        print(f"paper table, grid, measured end to end on the cluster: {table_wall / 3600:.2f} h projected")
        eff = min(1.0, eff)

    print()
    print(f"{'flight':<10}{'runs/h/core':>12}")
    for f, r in rates.items():
        print(f"{f:<10}{r:>12.0f}")
    n_table = len(DISTANCES) * len(PLANNERS) * TABLE_INSTANCES
    if per_distance:
        core_s = TABLE_INSTANCES * sum(per_distance.values())
        print(f"paper table, grid ({n_table} runs): {core_s / 3600:.2f} core-hours; projected wall on this "
              f"{cores}-core machine {core_s / cores / max(eff, 1e-6) / 3600:.2f} h (efficiency {eff:.2f}; target < 1 h)")
    if "jsbsim" in rates:
        core_h = n_table / rates["jsbsim"]
        print(f"paper table, jsbsim ({n_table} runs): {core_h:.0f} core-hours = {core_h:.0f} h on one worker core, "
              f"{core_h / cores:.0f} h on this machine, {core_h / 64:.1f} h on 64 worker cores")
    if "pointmass" in rates:
        core_h = n_table / rates["pointmass"]
        print(f"paper table, pointmass ({n_table} runs): {core_h:.1f} core-hours")


if __name__ == "__main__":
    main()
