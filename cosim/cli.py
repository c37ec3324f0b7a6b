"""The `cosim` command: run, plan, rehearse, campaign, report, demo, list.

Bad input (scenario keys, files, planner names, arguments) stops with one message naming the file, the
key and what is accepted, exit code 2, and nothing written.

The parser is built, and `--help`, `--version` and `list` answer, without importing anything heavy: every
subcommand's handler is named as "module:function" and imported only when that command runs, so OpenDrift
and the landmask load only when something drifts, and Dask (`distributed`) only for campaigns.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

from cosim import __version__, outdir

DEFAULT_STORE = Path("runs") / "campaigns.sqlite"
PAPER_PLANNERS = "spiral,boustrophedon,bnb15,bnb35,bnb50"
# The detection models of `[search.detection] model` (the protocol and registry live in cosim/sensor/);
# listed here by name so that `cosim list` does not compile the sensor kernels to print three words.
DETECTION_MODELS = {
    "cookie-cutter": "inside the footprint a present target is seen with probability 1 - miss_probability",
    "inverse-cube": "Koopman's inverse-cube law: detection falls with the cube of the slant range",
    "camera": "the camera's pixels on target against the Johnson criteria (TTPF, N50 cycles)",
}
LISTABLE = ("planners", "flights", "detection", "scenarios", "objects")


class UsageError(Exception):
    pass


def _add_set(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help=f"set one scenario key for this {what}, e.g. forcing.turbulence=severe or "
                             "uav.endurance_s=3600 (dotted as in the TOML, the value as in TOML or plain text; "
                             "repeatable; checked like the file)")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description="Plan and rehearse UAV searches at sea.")
    p.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("run", help="fly one scenario instance with one planner",
                       description="Fly one scenario instance with one planner and write its run folder.")
    r.add_argument("scenario", help="scenario TOML file, or the name of a shipped one (see `cosim list scenarios`)")
    r.add_argument("--planner", help="planner name (default: the scenario's search.planner; see `cosim list planners`)")
    r.add_argument("--flight", help="flight model (default: the scenario's search.flight; see `cosim list flights`)")
    r.add_argument("--seed", type=int, help="instance seed (default: the scenario's seed)")
    r.add_argument("--out", type=Path, help="output folder (default runs/<scenario>-<seed>-<planner>[-<flight>]/)")
    r.add_argument("--no-map", action="store_true", help="skip map.png")
    r.add_argument("--mavlink", action="append", metavar="URL",
                   help="extra MAVLink link for an external ground station (flying models), e.g. "
                        "udpout:127.0.0.1:14550; may be repeated")
    r.add_argument("--mavlink-key", type=Path, metavar="FILE",
                   help="sign the --mavlink links (MAVLink 2 signing): FILE holds 32 bytes, 64 hex digits or a "
                        "passphrase (MAVProxy's `signing setup PASSPHRASE`); unsigned commands are then refused")
    r.add_argument("--realtime", type=float, metavar="FACTOR",
                   help="pace the simulation at FACTOR x wall time (default: as fast as it goes)")
    _add_set(r, "run")
    r.add_argument("--no-progress", action="store_true", help="no progress line on stderr (it shows only on a terminal)")
    r.set_defaults(handler=cmd_run)

    h = sub.add_parser("rehearse", help="fly a QGroundControl .plan or WPL 110 file with the JSBSim aircraft")
    h.add_argument("plan", type=Path, help="QGroundControl .plan (JSON) or QGC WPL 110 .waypoints file to fly")
    h.add_argument("--scenario", help="scenario for the aircraft and, for a plan inside its area, its wind and "
                                      "targets (default: the demo's aircraft)")
    h.add_argument("--seed", type=int, help="instance seed of the scenario's targets (default: the scenario's)")
    h.add_argument("--wind", metavar="SPEED_MPS@FROM_DEG", help="fly in this constant wind (the 10 m wind, scaled to the "
                   "flight altitude by the log law), e.g. 8@270: 8 m/s from the west")
    h.add_argument("--turbulence", choices=["off", "light", "moderate", "severe"], help="Dryden turbulence")
    h.add_argument("--no-targets", action="store_true", help="fly the plan without the scenario's targets "
                   "(nothing is drifted, OpenDrift is not loaded)")
    h.add_argument("--out", type=Path, help="output folder (default runs/rehearse-<plan name>/)")
    _add_set(h, "rehearsal's scenario (the demo's without --scenario)")
    h.set_defaults(handler=cmd_rehearse)

    pl = sub.add_parser("plan", help="plan the whole search as one mission (takeoff, every leg, return) to hand "
                                     "to the pilot")
    pl.add_argument("scenario", help="scenario TOML file, or the name of a shipped one")
    pl.add_argument("--planner", help="planner name (default: the scenario's search.planner)")
    pl.add_argument("--seed", type=int, help="instance seed (default: the scenario's seed)")
    pl.add_argument("--out", type=Path, required=True, help="output folder")
    pl.add_argument("--no-map", action="store_true", help="skip map.png")
    _add_set(pl, "plan")
    pl.set_defaults(handler=cmd_plan)

    c = sub.add_parser("campaign", help="seeded instances x planners x flight models on Dask, into a store")
    c.add_argument("scenario", nargs="+", help="scenario TOML files or shipped scenario names")
    c.add_argument("--runs", type=int, required=True, help="seeded instances per scenario (variant)")
    c.add_argument("--planners", default=PAPER_PLANNERS, help=f"comma-separated planners (default {PAPER_PLANNERS})")
    c.add_argument("--flight", default="grid", help="comma-separated flight models: grid,pointmass,jsbsim")
    c.add_argument("--seed", type=int, default=0, help="first instance seed (instances use seed, seed+1, ...)")
    c.add_argument("--store", type=Path, default=DEFAULT_STORE, help=f"result store (default {DEFAULT_STORE})")
    c.add_argument("--campaign", help="campaign name in the store (default: the scenario names and sweeps)")
    c.add_argument("--scheduler", help="address of a running Dask scheduler, tcp://HOST:PORT")
    c.add_argument("--workers", type=int, help="local worker processes (default one per core)")
    c.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="run each value as a scenario variant, e.g. targets.distance_m=10000,20000 (repeatable)")
    c.add_argument("--retry-failed", action="store_true", help="run the stored failed runs again")
    c.add_argument("--out", type=Path, help="also write the report (md, csv, png, html) into this folder")
    c.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    c.set_defaults(handler="cosim.campaign:main_campaign")

    rp = sub.add_parser("report", help="tables and plots of a campaign store")
    rp.add_argument("store", type=Path, help="campaign result store (SQLite), as written by `cosim campaign`")
    rp.add_argument("--out", type=Path, help="output folder (default: <store folder>/report)")
    rp.add_argument("--campaign", help="only this campaign (default: every campaign in the store)")
    rp.set_defaults(handler="cosim.campaign:main_report")

    d = sub.add_parser("demo", help="run scenarios/demo.toml and say where the results are")
    d.add_argument("--out", type=Path, help="output folder (default runs/demo-4-bnb35-jsbsim/)")
    d.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    d.set_defaults(handler=cmd_demo)

    ls = sub.add_parser("list", help="list planners, flight models, detection models, shipped scenarios or "
                                     "Leeway object types")
    ls.add_argument("what", choices=LISTABLE, help="what to list: " + ", ".join(LISTABLE))
    ls.set_defaults(handler=cmd_list)
    return p


def _load(path: str, settings: list[str] | None = None):
    """The scenario at `path` (a file or a shipped name) with each `--set KEY=VALUE` applied, in order."""
    from cosim import scenario

    sc = scenario.load(path)
    for spec in settings or []:
        key, value, raw = scenario.parse_set(spec)
        sc = scenario.with_setting(sc, key, value, option="--set", raw=raw)
    return sc


def _check_planners(names: list[str], scenario) -> None:
    from cosim.scenario import make_planner

    for name in names:
        make_planner(scenario, name, key="--planner(s)")


def _check_flight(flight: str) -> None:
    from cosim.flight import FLIGHT_MODELS

    for name in flight.split(","):
        if name not in FLIGHT_MODELS:
            raise UsageError(f"--flight: unknown flight model '{name}'; available: {', '.join(FLIGHT_MODELS)}")


# --------------------------------------------------------------------------------------------------
# Progress on stderr (a terminal only: piped output and tests get the summary alone)


class Progress:
    """One status line on stderr: the phase, then (searching) a bar of simulated minutes with the finds so far,
    updated in place. (Energy is not shown: the loop reports no progress of its own; simulated time and
    finds are read from its calls for the truth, see `_watched`.)"""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr.isatty()
        self._bar = None
        self._t0 = time.perf_counter()

    def phase(self, text: str) -> None:
        if not self.enabled:
            return
        self.close()
        sys.stderr.write(f"\rcosim: {text}\x1b[K")
        sys.stderr.flush()

    def search(self, total_s: float, n_targets: int):
        """A tqdm bar over simulated minutes; returns the callback (t_s, finds) for it, or None."""
        if not self.enabled:
            return None
        from tqdm import tqdm

        sys.stderr.write("\r\x1b[K")
        self._bar = tqdm(total=round(total_s / 60.0, 1), unit="sim min", file=sys.stderr, leave=False,
                         desc=f"cosim: searching (found 0/{n_targets})", mininterval=0.5,
                         bar_format="{desc}: {n:.1f}/{total:.1f} sim min |{bar:20}| [{elapsed}]")
        bar, last = self._bar, [0.0, -1]

        def update(t_s: float, finds: int) -> None:
            minutes = round(min(t_s, total_s) / 60.0, 1)
            if minutes - last[0] >= 0.5 or finds != last[1]:
                bar.update(minutes - last[0])
                last[0] = minutes
                if finds != last[1]:
                    last[1] = finds
                    bar.set_description_str(f"cosim: searching (found {finds}/{n_targets})")
        return update

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self.enabled:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()


def _watched(drift_result, callback):
    """The drift result, seen through a subclass whose `truth(k, t_s)` also reports the loop's simulated time.

    The loop asks for each unfound target's truth once per frame, so the latest time asked is the search's
    simulated time and the targets no longer asked for (since the previous frame) are the finds. Arrays are
    shared, not copied."""
    import dataclasses

    base = type(drift_result)
    n = drift_result.n_targets

    class Watched(base):
        def truth(self, k, t_s):
            seen = self.__dict__.setdefault("_seen", [-1.0, set(), set()])  # [time, asked now, asked before]
            if t_s != seen[0]:
                seen[2], seen[1] = seen[1], set()
                seen[0] = t_s
                callback(float(t_s), n - len(seen[2]) if seen[2] else 0)
            seen[1].add(k)
            return super().truth(k, t_s)

    fields = {f.name: getattr(drift_result, f.name) for f in dataclasses.fields(drift_result)}
    return Watched(**fields)


# --------------------------------------------------------------------------------------------------
# Commands


def cmd_run(args) -> int:
    from cosim import drift as _drift
    from cosim import loop
    from cosim.report import default_run_dir, write_run

    sc = _load(args.scenario, getattr(args, "set", None))
    planner = args.planner or sc.search.planner
    flight = args.flight or sc.search.flight
    _check_planners([planner], sc)
    if "," in flight:
        raise UsageError(f"--flight: one flight model per run, got '{flight}' (campaigns take a list)")
    _check_flight(flight)
    if args.seed is not None and args.seed < 0:
        raise UsageError("--seed: must be a non-negative integer")
    if getattr(args, "realtime", None) is not None and args.realtime <= 0:
        raise UsageError("--realtime: must be a positive factor (e.g. 1 for real time, 10 for ten times faster)")
    if (getattr(args, "mavlink", None) or getattr(args, "realtime", None)) and flight == "grid":
        raise UsageError("--mavlink/--realtime: need a flying model (--flight pointmass or jsbsim); the grid "
                         "model has no autopilot to talk to")
    for url in getattr(args, "mavlink", None) or []:
        if not url.startswith(("udpout:", "udpin:", "tcpout:", "tcpin:", "udp:", "tcp:")):
            raise UsageError(f"--mavlink: '{url}' is not a MAVLink URL; use e.g. udpout:127.0.0.1:14550")
    out = args.out or default_run_dir(sc.name, sc.seed if args.seed is None else args.seed, planner, flight,
                                      getattr(args, "set", None) or ())
    outdir.check(out)  # before the run: never write into (or wipe) a folder cosim did not make
    key = _mavlink_key(args)
    progress = Progress(not getattr(args, "no_progress", False))
    try:
        progress.phase("checking the scenario instance (targets at sea)...")
        instance = _drift.make_instance(sc, args.seed)
        progress.phase(f"drift: {instance.n_targets} target(s) x {sc.targets.particles} particles "
                       "(OpenDrift Leeway, unless cached)...")
        drift_result = _drift.drift(instance)
        update = progress.search(sc.uav.endurance_s, instance.n_targets)
        if update is not None:
            drift_result = _watched(drift_result, update)
        result = loop.run(sc, planner=planner, flight=flight, instance=instance, drift_result=drift_result,
                          live=getattr(args, "mavlink", None), realtime=getattr(args, "realtime", None),
                          mavlink_key=key)
        progress.phase(f"writing {out}/ ...")
        t0 = time.perf_counter()
        write_run(result, out, with_map=not getattr(args, "no_map", False))
        write_s = time.perf_counter() - t0
    finally:
        progress.close()
    s = result.summary()
    _print_run(s, out, result, write_s)
    return 0 if s["status"] == "ok" else 1  # a run that failed inside the simulation (2 is bad input)


def _mavlink_key(args) -> bytes | None:
    path = getattr(args, "mavlink_key", None)
    if path is None:
        return None
    if not getattr(args, "mavlink", None):
        raise UsageError("--mavlink-key: signs the --mavlink links; give --mavlink URL too")
    from cosim.mavlink.vehicle import load_signing_key

    try:
        return load_signing_key(path)
    except (OSError, ValueError) as exc:
        raise UsageError(f"--mavlink-key: {getattr(exc, 'strerror', None) or exc} ({path}); give a file with 32 "
                         "bytes, 64 hex digits or a passphrase") from None


def _print_run(s: dict, out: Path, result=None, write_s: float | None = None) -> None:
    ttf = s["time_to_first_find_s"]
    print(f"{s['scenario']} seed {s['seed']} planner {s['planner']} ({s['flight']}): "
          f"found {s['found']}/{s['targets']} (success rate {s['success_rate']:.2f}), "
          f"first find {'-' if ttf is None else f'{ttf / 60:.1f} min'}, first target "
          f"{'found' if s['first_target_found'] else 'not found'}; ended: {s['end_reason']} at "
          f"{s['sim_time_s'] / 60:.1f} min")
    from cosim.report import object_type_name

    number = s["settings"]["object_type"]
    name = object_type_name(number)
    print(f"  object {number if name is None else f'{name} ({number})'}, {s['settings']['particles']} particles "
          f"per target, seed spread {s['settings']['seed_spread_m']:.0f} m")
    start = getattr(getattr(result, "scenario", None), "start_time", None)
    for f in s["finds"]:
        clock = ""
        if start is not None:
            from datetime import timedelta

            clock = f" ({(start + timedelta(seconds=f['t_s'])).strftime('%H:%M:%S')} UTC)"
        print(f"  find: target {f['target']} at {f['t_s'] / 60:.1f} min{clock}, "
              f"{f['lat_deg']:.5f} N {f['lon_deg']:.5f} E")
    print(f"  belief POS {s['belief_pos']:.3f}  search-theory bound {s['search_bound']:.3f} (cloud bound; "
          f"{s['settings']['detection']['model']} sweep width {s['effective_sweep_width_m']:.0f} m, time on scene "
          f"{', '.join(f'{t / 60:.1f}' for t in s['time_on_scene_s'])} min; Gaussian-seed figure "
          f"{s['gaussian_seed_bound']:.3f}; for all the search time the flight had "
          f"{'-' if s.get('whole_search_bound') is None else format(s['whole_search_bound'], '.3f')})")
    drift = "cached" if s["drift_cached"] else f"{s['drift_wall_s']:.2f} s"
    wrote = "" if write_s is None else f", outputs {write_s:.2f} s"
    print(f"  wall: search {s['wall_time_s']:.2f} s (planner {s['planner_wall_s']:.2f} s of it), drift {drift}{wrote}")
    if s["energy_left_wh"] is not None:
        print(f"  energy used {s['energy_used_wh']:.0f} Wh, left {s['energy_left_wh']:.0f} Wh")
    if s["status"] != "ok":
        print(f"  run FAILED: {s['failure']}")
    files = sorted(p.name for p in Path(out).iterdir() if not p.name.startswith("."))
    print(f"  results in {out}/ ({', '.join(files)}); open {Path(out) / 'report.html'} in a browser")


def cmd_rehearse(args) -> int:
    from cosim import rehearse as _rehearse
    from cosim.scenario import ScenarioError

    wind = _rehearse.parse_wind(args.wind) if args.wind else None
    if args.seed is not None and args.seed < 0:
        raise UsageError("--seed: must be a non-negative integer")
    if not args.plan.is_file():
        raise ScenarioError(args.plan, None, "plan file not found; give a QGroundControl .plan or a QGC WPL 110 file")
    if args.set and not args.scenario:  # the default aircraft's scenario, with the settings
        from cosim.resources import data_dir

        args.scenario = str(data_dir("scenarios") / "demo.toml")
    sc = _load(args.scenario, args.set) if args.scenario else None
    if sc is not None and args.seed is not None:
        sc = sc.with_overrides(seed=args.seed)
    from cosim.report import settings_suffix

    out = args.out or Path("runs") / f"rehearse-{args.plan.stem}{settings_suffix(args.set)}"
    outdir.check(out)  # before the flight: never write into (or wipe) a folder cosim did not make
    # written as a run's folder (cosim.report.write_run: staged, all at once or nothing)
    turbulence = args.turbulence
    if turbulence is None and sc is not None and any(spec.partition("=")[0].strip() == "forcing.turbulence"
                                                     for spec in args.set or []):
        turbulence = sc.forcing.turbulence  # asked for on the command line: flown wherever the plan is
    report = _rehearse.rehearse(args.plan, sc, out, wind=wind, turbulence=turbulence,
                                targets=not args.no_targets)
    print("\n".join(_rehearse.summary_lines(report, out)))
    return 0 if report["status"] == "ok" else 1  # a flight that failed (2 is bad input)


def cmd_plan(args) -> int:
    from cosim import rehearse as _rehearse

    sc = _load(args.scenario, args.set)
    _check_planners([args.planner or sc.search.planner], sc)
    if args.seed is not None and args.seed < 0:
        raise UsageError("--seed: must be a non-negative integer")
    out = args.out
    with outdir.staging(out, "plan") as tmp:
        rep = _rehearse.plan_mission(sc, tmp, planner=args.planner, seed=args.seed, map_png=not args.no_map)
    print(f"{rep['scenario']} seed {rep['seed']} planner {rep['planner']}: {rep['items']} items "
          f"({rep['search_legs']} waypoints), {rep['duration_s'] / 60:.1f} min, ended: {rep['end_reason']}; "
          f"planned probability of success {rep['planned_probability_of_success']:.3f}")
    print(f"  results in {out}/ ({', '.join(sorted(p.name for p in out.iterdir()))}); wall {rep['wall_time_s']:.1f} s")
    return 0 if rep["status"] == "ok" else 1


def cmd_demo(args) -> int:
    from cosim.resources import data_dir

    args.scenario = str(data_dir("scenarios") / "demo.toml")
    args.planner = args.flight = args.seed = args.mavlink = args.realtime = None
    args.no_map = False
    print("cosim demo: drifting the demo scenario with OpenDrift and searching it (a start without a cached "
          "drift loads OpenDrift and its landmask, about 15 s; the very first also compiles the simulation's "
          "kernels, 15 s more)...")
    return cmd_run(args)


def list_items(what: str) -> list[tuple[str, str]]:
    """(name, description) of the things `cosim list WHAT` prints."""
    if what == "planners":
        import planners

        return [(n, f"preset of {planners.base_of(n)}: " + ", ".join(f"{k}={v}" for k, v in
                                                                    planners.preset_options(n).items())
                 if planners.base_of(n) != n else "planner") for n in planners.names()]
    if what == "flights":
        from cosim.flight import FLIGHT_MODELS

        about = {"grid": "the paper's cell-to-cell model: one cell per move, the cell is the footprint",
                 "pointmass": "a coordinated-turn point mass through the autopilot, camera footprints",
                 "jsbsim": "the JSBSim 6-DOF aircraft through the autopilot, camera footprints, turbulence"}
        return [(n, about.get(n, "")) for n in FLIGHT_MODELS]
    if what == "detection":
        return list(DETECTION_MODELS.items())
    if what == "scenarios":
        from cosim.resources import data_dir

        items = []
        for p in sorted(data_dir("scenarios").glob("*.toml")):
            head = []  # the leading comment block, up to its first full stop
            for line in p.read_text(encoding="utf-8").splitlines():
                if not line.startswith("#"):
                    break
                head.append(line.lstrip("# ").strip())
            text = " ".join(head)
            items.append((p.stem, text.split(". ")[0].rstrip(".") + "." if text else ""))
        return items
    if what == "objects":
        from cosim import leeway

        return [(f"{n:3d} {key}", leeway.description(n)) for n, key in leeway.object_types().items()]
    raise UsageError(f"list: unknown '{what}'; choose one of {', '.join(LISTABLE)}")


def cmd_list(args) -> int:
    items = list_items(args.what)
    width = max(len(n) for n, _ in items)
    for name, about in items:
        print(f"{name:<{width}}  {about}".rstrip())
    return 0


def _handler(spec):
    if callable(spec):
        return spec
    module, func = spec.split(":")
    return getattr(importlib.import_module(module), func)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return _handler(args.handler)(args)
    except (UsageError, outdir.OutDirError) as exc:
        print(f"cosim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `cosim list objects | head`: the reader left, nothing more to say
        sys.stdout = None
        return 0
    except Exception as exc:
        scenario = sys.modules.get("cosim.scenario")  # imported by every command that can raise it
        if scenario is not None and isinstance(exc, scenario.ScenarioError):
            print(f"cosim: error: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
