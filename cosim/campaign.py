"""Campaigns: seeded scenario instances x planners x flight models on Dask, into a resumable store.

One task per scenario instance (scenario variant, seed): drift it once, then fly every requested planner
under every requested flight model on that cloud, so all comparisons are paired. Tasks run on Dask
(`distributed`): a `LocalCluster` with one single-threaded worker process per core by default, or an
existing cluster given by its scheduler address. Each worker loads OpenDrift and the landmask once (a
worker plugin at registration, and a guard on the first task) and keeps them between tasks. A worker that
dies has its task rescheduled elsewhere by the scheduler; a task that raises is retried (`retries`).

The client writes each task's rows to the store (`cosim.store`, SQLite in WAL mode) in one transaction
as the task finishes; re-running the same command skips the stored rows, so a killed campaign resumes and
loses at most the tasks in flight. A run that fails inside (an exception, JSBSim diverging) is a row with
status "failed" and its reason; the campaign goes on. Bad input (scenario keys, sweep keys and values,
planner names, flight models, forcing files, targets on land) is found before any task starts.

Sweeps: `--sweep KEY=V1,V2,...` (repeatable; several sweeps give their product) turns each value into a
scenario variant via `Scenario.with_overrides`, e.g. `targets.distance_m=10000,20000,30000`,
`targets.spread_m=300,600`, `uav.endurance_s=3600,7200`, `forcing.synthetic.wind_speed_mps=4,10`,
`forcing.turbulence=off,light`. The variant ("targets.distance_m=20000") is part of each row's key.

Running on a cluster by hand
----------------------------
Start a scheduler on one machine and one single-threaded worker process per core on each machine (all
with this package and its data installed, and the same Python environment)::

    dask scheduler --port 8786                       # prints tcp://<host>:8786
    dask worker tcp://<host>:8786 --nworkers auto --nthreads 1
    cosim campaign scenarios/paper-20km.toml --runs 500 --planners spiral,bnb35 --flight grid,jsbsim \\
        --scheduler tcp://<host>:8786 --store runs/campaigns.sqlite
    cosim report runs/campaigns.sqlite --out runs/report

The client (the `cosim campaign` process) holds the store, so the store path is local to it; workers
write nothing but their drift cache (`~/.cache/cosim/drift`, or `COSIM_CACHE_DIR`): every variant of a
sweep that leaves the drift alone (altitude, detection model, object size) reuses the instance's drift,
as does a later campaign on the same scenarios and seeds. Set `COSIM_CACHE_DIR` on the workers if their
home directory is not writable (a read-only cache only costs speed).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import socket
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

from cosim import drift as _drift
from cosim import loop
from cosim.cli import DEFAULT_STORE, PAPER_PLANNERS  # noqa: F401 (the parser, and its defaults, live in the CLI)
from cosim.metrics import format_table, paper_table
from cosim.scenario import Scenario, ScenarioError, parse_sweep, with_setting

TASK_RETRIES = 2

# --------------------------------------------------------------------------------------------------
# Worker side: preload once per process, one task per instance


_PRELOAD_LOCK = threading.Lock()
_PRELOADED = False


def _preload() -> None:
    """Import OpenDrift's Leeway and build the landmask once per process (about 10 s; then kept)."""
    global _PRELOADED
    with _PRELOAD_LOCK:
        if _PRELOADED:
            return
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from opendrift.models.leeway import Leeway  # noqa: F401
        _drift.landmask()
        _PRELOADED = True


try:
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPlugin
except ImportError:  # distributed missing: run_instance still works one by one
    _WorkerPlugin = object


class PreloadPlugin(_WorkerPlugin):
    """Loads OpenDrift and the landmask when a worker joins, so the first task does not pay for it."""

    name = "cosim-preload"

    def setup(self, worker=None):
        logging.getLogger("opendrift").setLevel(logging.WARNING)
        _preload()


def _as_list(x: str | Iterable[str]) -> list[str]:
    return [x] if isinstance(x, str) else list(x)


def _failed(scenario: Scenario, seed: int, planner: str, flight: str, reason: str, tb: str | None = None) -> dict:
    row = {"scenario": scenario.name, "seed": seed, "planner": planner, "flight": flight, "status": "failed",
           "reason": reason}
    if tb:
        row["traceback"] = tb
    return row


def run_instance(scenario: Scenario, seed: int, planner_names: list[str], flight: str | list[str] = "grid",
                 pairs: list[tuple[str, str]] | None = None, use_cache: bool = True) -> list[dict]:
    """Drift one instance once and fly each planner under each flight model on that cloud.

    Returns one summary dict per (planner, flight), planner-major; a run that raises becomes a row with
    status "failed" and its reason, the other runs go on. `pairs` restricts the (planner, flight) runs (a
    resumed campaign flies only what is missing). The drift goes through the disk cache (`use_cache=False`
    skips it): the drift depends on the instance, not on the sensor or the aircraft, so a sweep's variants
    of one seed (`uav.altitude_m`, the detection model, `targets.size_m`), a resumed task and a later
    campaign of the same scenarios drift each instance once (some 20 s of CPU each) and read it after.
    """
    task_t0 = time.perf_counter()
    flights = _as_list(flight)
    todo = list(pairs) if pairs is not None else [(p, f) for p in planner_names for f in flights]
    worker = f"{socket.gethostname()}:{os.getpid()}"
    rows: list[dict] = []
    try:
        _preload()
        instance = _drift.make_instance(scenario, seed)
        t0 = time.perf_counter()
        result = _drift.drift(instance, use_cache=use_cache)
        drift_wall = 0.0 if result.cached else time.perf_counter() - t0
    except ScenarioError:
        raise  # bad input: one clear message (a campaign checks inputs before starting, see check_inputs)
    except Exception as exc:  # the whole instance fails: record it for every run
        reason = f"drift failed: {type(exc).__name__}: {exc}"
        return [dict(_failed(scenario, seed, p, f, reason, traceback.format_exc(limit=5)), worker=worker,
                     task_wall_s=time.perf_counter() - task_t0) for p, f in todo]
    for name, fl in todo:
        try:
            res = loop.run(scenario, planner=name, flight=fl, instance=instance, drift_result=result)
            summary = res.summary()
            summary.pop("pos_curve", None)
            if summary["status"] != "ok":
                summary["reason"] = summary.get("failure") or "failed"
        except Exception as exc:
            summary = _failed(scenario, seed, name, fl, f"{type(exc).__name__}: {exc}", traceback.format_exc(limit=5))
        summary["drift_wall_s"] = round(drift_wall, 3)
        summary["worker"] = worker
        rows.append(summary)
    task_wall = time.perf_counter() - task_t0
    for r in rows:
        r["task_wall_s"] = round(task_wall, 3)
    return rows


def _task(fn: Callable, scenario: Scenario, seed: int, pairs: list[tuple[str, str]]) -> list[dict]:
    """The Dask task: never raises for a run's own failure, so one bad instance cannot stop a campaign.

    (ScenarioError does not survive pickling across processes either, so it becomes failed rows here.)
    """
    try:
        planners = list(dict.fromkeys(p for p, _ in pairs))
        flights = list(dict.fromkeys(f for _, f in pairs))
        return fn(scenario, seed, planners, flights, pairs=pairs)
    except Exception as exc:
        tb = traceback.format_exc(limit=5)
        return [_failed(scenario, seed, p, f, f"{type(exc).__name__}: {exc}", tb) for p, f in pairs]


def check_inputs(scenario: Scenario, seed: int, runs: int = 1) -> None:
    """Fail fast on bad input before any worker starts: forcing files, their coverage, and the target
    placement of every seed (bearings are drawn per seed; drawing them costs no drift)."""
    from cosim import forcing as _forcing

    source = _forcing.build(scenario)
    for s in range(seed, seed + runs):
        _drift.check_coverage(_drift.make_instance(scenario, s), source)


# --------------------------------------------------------------------------------------------------
# Sweeps


@dataclass(frozen=True)
class Variant:
    """One scenario as run in a campaign: the base scenario with the sweep's settings applied."""

    scenario: Scenario
    label: str  # "" without a sweep, else "key=value[;key=value]"

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def content_hash(self) -> str:
        from cosim.drift import forcing_dump

        dump = {**self.scenario.model_dump(mode="json"), "forcing": forcing_dump(self.scenario)}
        return hashlib.sha256(json.dumps(dump, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _toml_text(value) -> str:
    """A swept value as the label (and the `--set` it becomes) shows it: booleans as TOML writes them."""
    return ("true" if value else "false") if isinstance(value, bool) else str(value)


def make_variants(scenarios: list[Scenario], sweeps: list[str] | None = None) -> list[Variant]:
    variants = [Variant(sc, "") for sc in scenarios]
    for spec in sweeps or []:
        key, values = parse_sweep(spec)
        raws = [t.strip() for t in spec.partition("=")[2].split(",") if t.strip()]  # as typed, for text keys
        variants = [Variant(with_setting(v.scenario, key, val, raw=raw),
                            ";".join(filter(None, [v.label, f"{key}={_toml_text(val)}"])))
                    for v in variants for val, raw in zip(values, raws)]
    seen = set()
    for v in variants:
        if (v.name, v.label) in seen:
            raise ScenarioError(v.scenario.source, "name",
                                f"two scenarios of the campaign are both named '{v.name}'; give them distinct names")
        seen.add((v.name, v.label))
    return variants


# --------------------------------------------------------------------------------------------------
# The campaign client


@dataclass
class CampaignResult:
    campaign: str
    store: Path
    total: int  # runs the campaign asks for
    skipped: int  # already in the store
    done: int  # stored by this call
    failed: int  # of those, failed
    wall_s: float
    lost_tasks: list[str] = field(default_factory=list)


def default_campaign_name(variants: list[Variant], sweeps: list[str] | None = None) -> str:
    names = "+".join(dict.fromkeys(v.name for v in variants))
    return names + "".join(f"|{s}" for s in sweeps or [])


def _row_settings(v: Variant) -> dict:
    sc = v.scenario
    return {"variant": v.label, "scenario_hash": v.content_hash, "distance_m": sc.targets.distance_m,
            "spread_m": sc.targets.spread_m, "particles": sc.targets.particles, "endurance_s": sc.uav.endurance_s,
            "wind_speed_mps": (sc.forcing.synthetic.wind_speed_mps if sc.forcing.wind == "synthetic" else
                               sc.forcing.constant.wind_speed_mps if sc.forcing.wind == "constant" else None),
            "turbulence": sc.forcing.turbulence, "miss_probability": sc.search.detection.miss_probability}


def _open_client(scheduler: str | None, workers: int | None):
    import distributed

    if scheduler:
        try:
            return distributed.Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            from cosim.cli import UsageError

            raise UsageError(f"--scheduler: cannot connect to {scheduler}: {exc}") from None
    import dask

    n = workers or os.cpu_count() or 1
    # No heartbeat time-to-live: on a loaded machine (a campaign at nice 19 beside other work) a busy worker
    # can miss its heartbeats for minutes, and the scheduler would restart it and throw away the task in
    # flight. The nanny still restarts a worker that dies, and the task is then retried.
    with dask.config.set({"distributed.scheduler.worker-ttl": None}):
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.ERROR)
    return distributed.Client(cluster), cluster


def run_dask_campaign(variants: list[Variant], runs: int, planner_names: list[str], flights: list[str],
                      seed: int = 0, store_path: str | Path = DEFAULT_STORE, campaign: str | None = None,
                      scheduler: str | None = None, workers: int | None = None, client=None, progress: bool = True,
                      retry_failed: bool = False, task_fn: Callable = run_instance,
                      spec: dict | None = None) -> CampaignResult:
    """Run (or resume) a campaign on Dask; rows go to the store as each instance finishes.

    `client`: an existing `distributed.Client` (else one is made from `scheduler`, or a LocalCluster with
    `workers` processes). `task_fn`: the unit of work, `run_instance`-like (tests inject failures here).
    """
    from cosim import store as _store

    t0 = time.perf_counter()
    campaign = campaign or default_campaign_name(variants)
    store_path = Path(store_path)
    con = _store.connect(store_path)
    try:
        stored = _store.scenario_hashes(con, campaign)
        for v in variants:
            old = stored.get((v.name, v.label), set()) - {v.content_hash}
            if old:
                from cosim.cli import UsageError

                raise UsageError(f"--store {store_path}: campaign '{campaign}' already holds runs of scenario "
                                 f"'{v.name}'{f' [{v.label}]' if v.label else ''} made from different scenario "
                                 "settings; give another --campaign name or --store")
        _store.record_campaign(con, campaign, spec or {})
        done = _store.done_keys(con, campaign, include_failed=not retry_failed)
        seeds = [seed + i for i in range(runs)]
        pairs_all = [(p, f) for p in planner_names for f in flights]
        tasks = []  # (variant, seed, missing pairs)
        for s in seeds:  # seed-major: early results cover every scenario
            for v in variants:
                missing = [(p, f) for p, f in pairs_all if (v.name, v.label, s, p, f) not in done]
                if missing:
                    tasks.append((v, s, missing))
        total = runs * len(variants) * len(pairs_all)
        todo = sum(len(t[2]) for t in tasks)
        result = CampaignResult(campaign, store_path, total, total - todo, 0, 0, 0.0)
        if not tasks:
            result.wall_s = time.perf_counter() - t0
            return result

        own_client = client is None
        cluster = None
        if any(f != "grid" for f in flights):
            # compile (or load) the flying models' kernels here first: on a fresh install the workers then
            # load numba's cache instead of each compiling the same kernels at once
            from cosim.loop import warm_kernels

            warm_kernels()
        if own_client:
            client, cluster = _open_client(scheduler, workers)
        bar = None
        futures = {}  # before the try: the handler below cancels whatever was submitted
        try:
            client.register_plugin(PreloadPlugin(), name=PreloadPlugin.name)
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=total, initial=total - todo, unit="run", desc=campaign[:40], dynamic_ncols=True,
                           smoothing=0.05)
                bar.set_postfix(failed=0)
            import distributed

            for v, s, missing in tasks:
                fut = client.submit(_task, task_fn, v.scenario, s, missing, pure=False, retries=TASK_RETRIES,
                                    key=f"cosim-instance-{v.name}-{v.label}-{s}-{os.urandom(4).hex()}")
                futures[fut] = (v, s, missing)
            for fut in distributed.as_completed(list(futures)):
                v, s, missing = futures.pop(fut)
                try:
                    rows = fut.result()
                except Exception as exc:  # the task was lost (KilledWorker after retries, cancelled)
                    reason = f"task lost: {type(exc).__name__}: {exc}"
                    rows = [_failed(v.scenario, s, p, f, reason) for p, f in missing]
                    result.lost_tasks.append(f"{v.name} {v.label} seed {s}: {reason}")
                extra = _row_settings(v)
                store_rows = []
                for r in rows:
                    row = _store.row_from_summary(r)
                    row.update(extra, campaign=campaign, scenario=v.name, seed=s)
                    store_rows.append(row)
                _store.write_rows(con, store_rows, replace=retry_failed)
                result.done += len(store_rows)
                result.failed += sum(r["status"] != "ok" for r in store_rows)
                if bar:
                    bar.update(len(store_rows))
                    bar.set_postfix(failed=result.failed)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
        finally:
            if bar:
                bar.close()
            if own_client:
                client.close()
                if cluster is not None:
                    cluster.close()
    finally:
        con.close()
    result.wall_s = time.perf_counter() - t0
    return result


# --------------------------------------------------------------------------------------------------
# CLI (wired into cosim.cli by the lead engineer)


def _names(text: str, option: str) -> list[str]:
    from cosim.cli import UsageError

    names = list(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    if not names:
        raise UsageError(f"{option}: give at least one name")
    return names


def prepare(args) -> tuple[list[Variant], list[str], list[str]]:
    """Check every input of a campaign command before anything runs; raise ScenarioError / UsageError."""
    from cosim import scenario as _scenario
    from cosim.cli import UsageError
    from cosim.flight import FLIGHT_MODELS

    if args.runs < 1:
        raise UsageError("--runs: must be at least 1")
    if args.seed < 0:
        raise UsageError("--seed: must be a non-negative integer")
    if args.workers is not None and args.workers < 1:
        raise UsageError("--workers: must be at least 1")
    if args.scheduler and args.workers is not None:
        raise UsageError("--workers: not with --scheduler (the cluster has its own workers)")
    planners = _names(args.planners, "--planners")
    flights = _names(args.flight, "--flight")
    for f in flights:
        if f not in FLIGHT_MODELS:
            raise UsageError(f"--flight: unknown flight model '{f}'; available: {', '.join(FLIGHT_MODELS)}")
    _check_outputs(args)
    variants = make_variants([_scenario.load(p) for p in args.scenario], args.sweep)
    for v in variants:
        for p in planners:
            _scenario.make_planner(v.scenario, p, key="--planners")
    for v in variants:
        check_inputs(v.scenario, args.seed, args.runs)
    return variants, planners, flights


def _check_outputs(args) -> None:
    """The store and the report folder, before any worker starts: a store that is not one, or a report
    folder holding files cosim did not write, stops the command (one line, exit 2)."""
    from cosim import outdir
    from cosim import store as _store
    from cosim.cli import UsageError

    try:
        _store.check_file(args.store)
    except _store.StoreError as exc:
        raise UsageError(f"--store: {exc}") from None
    if args.out:
        outdir.check(args.out)


def _write_report(df, out) -> list[Path]:
    """The campaign report into `out` (refused unless new, empty or a folder cosim wrote), all or nothing."""
    from cosim import outdir
    from cosim.report import campaign as _report

    out = Path(out)
    with outdir.staging(out, "campaign-report") as tmp:
        files = _report.write_report(df, tmp)
    return [out / p.name for p in files]


def main_campaign(args) -> int:
    from cosim.report import campaign as _report

    variants, planners, flights = prepare(args)
    spec = {"scenarios": [str(s) for s in args.scenario], "sweep": args.sweep, "runs": args.runs,
            "seed": args.seed, "planners": planners, "flights": flights}
    from cosim.cli import UsageError
    from cosim.store import StoreError

    try:
        res = run_dask_campaign(variants, args.runs, planners, flights, seed=args.seed, store_path=args.store,
                                campaign=args.campaign or default_campaign_name(variants, args.sweep),
                                scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress,
                                retry_failed=args.retry_failed, spec=spec)
    except StoreError as exc:
        raise UsageError(f"--store: {exc}") from None
    import sys

    print(f"campaign '{res.campaign}': {res.total} runs, {res.skipped} already stored, {res.done} run now "
          f"({res.failed} failed) in {res.wall_s:.1f} s; store {res.store}")
    for lost in res.lost_tasks:
        print(f"lost: {lost}", file=sys.stderr)
    df = _report.load(res.store, res.campaign)
    print(_report.text_report(df))
    if args.out:
        _write_report(df, args.out)
        print(f"report in {args.out}/")
    return 0


def main_report(args) -> int:
    from cosim.report import campaign as _report
    from cosim.store import StoreError
    from cosim.cli import UsageError

    from cosim import outdir

    outdir.check(args.out or Path(args.store).parent / "report")
    try:
        df = _report.load(args.store, args.campaign)
    except StoreError as exc:
        raise UsageError(f"STORE: {exc}") from None
    if df.empty:
        raise UsageError(f"STORE: {args.store} holds no runs" + (f" of campaign '{args.campaign}'" if args.campaign
                                                                 else ""))
    out = args.out or Path(args.store).parent / "report"
    files = _write_report(df, out)
    print(_report.text_report(df))
    print(f"report in {out}/: {', '.join(sorted(p.name for p in files))}")
    return 0


def table_text(scenario: Scenario, rows: list[dict], runs: int, seed: int) -> str:
    failed = sum(r["status"] != "ok" for r in rows)
    caption = (f"{scenario.name}: N = {runs} instances per planner (seeds {seed}..{seed + runs - 1}), "
               f"seed spread {scenario.targets.spread_m:.0f} m, {scenario.targets.particles} particles per target, "
               f"endurance {scenario.uav.endurance_s / 3600:.1f} h, miss probability "
               f"{scenario.search.detection.miss_probability:g}"
               + (f", {failed} failed runs excluded" if failed else ""))
    return format_table(paper_table(rows), caption)
