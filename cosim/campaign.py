"""Many runs: seeded scenario instances x planners, on the same clouds, and the paper's table.

One task per scenario instance: drift it once, then fly every requested planner on that cloud, so the
comparison between planners is paired. Tasks run in local worker processes (the issue "campaigns at
scale" moves this onto Dask). OpenDrift and its landmask are loaded once in the parent before the workers
fork, so each worker starts with them in memory.
"""

from __future__ import annotations

import os
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed

from cosim import drift as _drift
from cosim import loop
from cosim.metrics import format_table, paper_table
from cosim.scenario import Scenario, ScenarioError


def run_instance(scenario: Scenario, seed: int, planner_names: list[str], flight: str = "grid") -> list[dict]:
    """Drift one instance and fly each planner on it; failures become rows with status 'failed'."""
    rows = []
    try:
        instance = _drift.make_instance(scenario, seed)
        result = _drift.drift(instance)
    except ScenarioError:
        raise  # bad input stops the campaign with its one clear message, not a row per seed
    except Exception as exc:  # the whole instance fails: record it for every planner
        reason = f"drift failed: {type(exc).__name__}: {exc}"
        return [{"scenario": scenario.name, "seed": seed, "planner": p, "flight": flight, "status": "failed",
                 "reason": reason} for p in planner_names]
    for name in planner_names:
        try:
            res = loop.run(scenario, planner=name, flight=flight, instance=instance, drift_result=result)
            summary = res.summary()
            summary.pop("pos_curve", None)
            rows.append(summary)
        except Exception as exc:
            rows.append({"scenario": scenario.name, "seed": seed, "planner": name, "flight": flight,
                         "status": "failed", "reason": f"{type(exc).__name__}: {exc}",
                         "traceback": traceback.format_exc(limit=5)})
    return rows


def check_inputs(scenario: Scenario, seed: int) -> None:
    """Fail fast on bad input before any worker starts: forcing files, their coverage, target placement."""
    from cosim import forcing as _forcing

    instance = _drift.make_instance(scenario, seed)
    _drift.check_coverage(instance, _forcing.build(scenario))


def _preload() -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from opendrift.models.leeway import Leeway  # noqa: F401
    _drift.landmask()


def run_campaign(scenario: Scenario, runs: int, planner_names: list[str], seed: int = 0, workers: int | None = None,
                 flight: str = "grid", progress: bool = True) -> list[dict]:
    workers = workers or os.cpu_count() or 1
    seeds = [seed + i for i in range(runs)]
    _preload()
    rows: list[dict] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=runs * len(planner_names), unit="run", desc=scenario.name)
    if workers <= 1:
        for s in seeds:
            got = run_instance(scenario, s, planner_names, flight)
            rows.extend(got)
            if bar:
                bar.update(len(got))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run_instance, scenario, s, planner_names, flight) for s in seeds]
            for fut in as_completed(futures):
                got = fut.result()
                rows.extend(got)
                if bar:
                    bar.update(len(got))
                    bar.set_postfix(failed=sum(r["status"] != "ok" for r in rows))
    if bar:
        bar.close()
    order = {p: i for i, p in enumerate(planner_names)}
    rows.sort(key=lambda r: (r["seed"], order[r["planner"]]))
    return rows


def table_text(scenario: Scenario, rows: list[dict], runs: int, seed: int) -> str:
    failed = sum(r["status"] != "ok" for r in rows)
    caption = (f"{scenario.name}: N = {runs} instances per planner (seeds {seed}..{seed + runs - 1}), "
               f"seed spread {scenario.targets.spread_m:.0f} m, {scenario.targets.particles} particles per target, "
               f"endurance {scenario.uav.endurance_s / 3600:.1f} h, miss probability "
               f"{scenario.search.detection.miss_probability:g}"
               + (f", {failed} failed runs excluded" if failed else ""))
    return format_table(paper_table(rows), caption)
