"""OpenDrift Leeway runs: belief particles and one truth element per target, positions at any time.

One Leeway run per scenario instance drifts, for every target, `particles` belief elements plus one extra
element that is the hidden truth (a twin experiment: the truth is drawn from the same seeding distribution
and gets its own leeway coefficients and jibes). Outputs are kept in the local metre frame and linearly
interpolated in time between outputs. Results are cached in memory and on disk per instance, so every
planner and flight model of a campaign sees exactly the same cloud.

OpenDrift draws its random numbers from numpy's global generator; we seed it from the instance's drift
stream (an integer taken from the passed-in Generator) and restore the global state afterwards, so the
drift is a deterministic function of the scenario and seed.
"""

from __future__ import annotations

import bisect
import dataclasses
import hashlib
import json
import logging
import os
import tempfile
import warnings
from dataclasses import dataclass
from functools import cached_property
from datetime import timedelta
from pathlib import Path

import numpy as np

from cosim import __version__
from cosim.geo import LocalFrame, destination
from cosim.scenario import Scenario, ScenarioError

# Bump when the stored drift layout or its meaning changes, so stale caches are not reused.
_CACHE_LAYOUT = 1


# --------------------------------------------------------------------------------------------------
# Landmask: one per process (OpenDrift keeps its roaring-landmask in a module global; building it takes
# several seconds, so every check here goes through the same object). Answers for single points (the
# reported positions a scenario instance checks) are also kept on disk beside the drift cache, so a
# process that finds its drift cached never builds the mask, nor imports OpenDrift.


def landmask():
    from opendrift.readers.reader_global_landmask import get_mask

    return get_mask()


_LAND_POINTS: dict[str, bool] | None = None
_LAND_POINTS_MAX = 64  # larger queries (a raster) go straight to the mask


def _land_points_path() -> Path:
    from importlib.metadata import version

    return cache_dir().parent / f"land-points-{version('roaring-landmask')}.json"  # per mask version


def _land_points() -> dict[str, bool]:
    global _LAND_POINTS
    if _LAND_POINTS is None:
        try:
            _LAND_POINTS = {str(k): bool(v) for k, v in json.loads(_land_points_path().read_text()).items()}
        except (OSError, ValueError, AttributeError):  # none yet, or damaged: asked again, never trusted
            _LAND_POINTS = {}
    return _LAND_POINTS


def on_land(lat_deg, lon_deg) -> np.ndarray:
    lat = np.atleast_1d(np.asarray(lat_deg, dtype=float))
    lon = np.atleast_1d(np.asarray(lon_deg, dtype=float))
    if lat.size > _LAND_POINTS_MAX:
        return np.asarray(landmask().contains_many(lon, lat), dtype=bool)
    known = _land_points()
    keys = [f"{a!r},{o!r}" for a, o in zip(lat.tolist(), lon.tolist())]  # exact floats, as asked
    if all(k in known for k in keys):
        return np.array([known[k] for k in keys], dtype=bool)
    land = np.asarray(landmask().contains_many(lon, lat), dtype=bool)
    known.update(zip(keys, land.tolist()))
    path = _land_points_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.json")
        with os.fdopen(fd, "w") as fh:
            json.dump(known, fh)
        os.replace(tmp, path)  # atomic; concurrent writers lose at most each other's new points
    except OSError:
        pass  # a read-only cache folder only costs speed
    return land


# --------------------------------------------------------------------------------------------------
# Scenario instances


STREAMS = ("targets", "drift", "sensor", "turbulence", "estimator", "truth-forcing", "truth-drift")  # append only


def stream(seed: int, name: str) -> np.random.Generator:
    """Independent generator for one concern (drift, sensor, ...) of one instance seed."""
    return np.random.default_rng(np.random.SeedSequence([seed, STREAMS.index(name)]))


@dataclass(frozen=True)
class Instance:
    """A scenario with its random draws made: how many targets, and where they were reported."""

    scenario: Scenario
    seed: int
    targets_latlon: tuple[tuple[float, float], ...]

    @cached_property
    def frame(self) -> LocalFrame:
        return LocalFrame(self.scenario.takeoff.lat_deg, self.scenario.takeoff.lon_deg)

    @property
    def n_targets(self) -> int:
        return len(self.targets_latlon)

    @property
    def duration_s(self) -> float:
        """Simulated time the drift must cover after takeoff."""
        return self.scenario.uav.endurance_s + self.scenario.drift.margin_s


def make_instance(scenario: Scenario, seed: int | None = None) -> Instance:
    """Draw the instance of `scenario` for `seed` (default: the scenario's own seed)."""
    seed = scenario.seed if seed is None else int(seed)
    t = scenario.targets
    src = scenario.source
    # Forcing files are opened and checked (variables, time span; space for given positions) before the
    # landmask is built: a wrong file is reported in seconds, not after the landmask's load.
    from cosim import forcing as _forcing

    source = _forcing.preflight(scenario)
    if t.positions is not None:
        lats = [p.lat_deg for p in t.positions]
        lons = [p.lon_deg for p in t.positions]
        if source is not None:
            check_coverage(Instance(scenario, seed, tuple(zip(lats, lons))), source)
        land = on_land(lats, lons)
        for k, is_land in enumerate(land):
            if is_land:
                raise ScenarioError(src, f"targets.positions[{k}]",
                                    f"({lats[k]:.5f} N, {lons[k]:.5f} E) is on land; targets must be at sea")
        positions = tuple(zip(lats, lons))
    else:
        rng = stream(seed, "targets")
        lo, hi = t.count_range()
        count = int(rng.integers(lo, hi + 1))
        positions = []
        for _ in range(count):
            for _attempt in range(2000):
                bearing = float(rng.uniform(0.0, 360.0))
                lat, lon = destination(scenario.takeoff.lat_deg, scenario.takeoff.lon_deg, bearing, t.distance_m)
                if not on_land(lat, lon)[0]:
                    positions.append((lat, lon))
                    break
            else:
                raise ScenarioError(src, "targets.distance_m",
                                    f"no position at sea found {t.distance_m:.0f} m from the takeoff; "
                                    "choose another distance or give explicit 'positions'")
        positions = tuple(positions)
    half = scenario.search.grid_size_m / 2.0
    frame = LocalFrame(scenario.takeoff.lat_deg, scenario.takeoff.lon_deg)
    for k, (lat, lon) in enumerate(positions):
        e, n = frame.to_local(lat, lon)
        if max(abs(float(e)), abs(float(n))) > half:
            raise ScenarioError(src, "targets", f"target {k} at ({lat:.5f}, {lon:.5f}) lies outside the "
                                f"{scenario.search.grid_size_m / 1000:.0f} km search grid (search.grid_size_m)")
    return Instance(scenario, seed, positions)


# --------------------------------------------------------------------------------------------------
# Drift results


BLIND_OFFSET_M = 1e7  # DriftResult.blind: 10,000 km


@dataclass
class DriftResult:
    """Particle positions in the local frame at the output times; linear interpolation in between.

    times_s: output times in seconds from takeoff (the first may be negative: the report lead time).
    east_m / north_m: per target, arrays [time, particle] of the belief particles.
    truth_east_m / truth_north_m: per target, arrays [time] of the truth element.
    """

    times_s: np.ndarray
    east_m: list[np.ndarray]
    north_m: list[np.ndarray]
    truth_east_m: list[np.ndarray]
    truth_north_m: list[np.ndarray]
    wall_time_s: float = 0.0  # of the OpenDrift run that made it (one-off import excluded)
    cached: bool = False  # True when this run got it from the cache

    @property
    def n_targets(self) -> int:
        return len(self.east_m)

    def blind(self) -> "DriftResult":
        """The same drift with every truth moved BLIND_OFFSET_M east: no footprint ever reaches it, so no run
        on it ends on a find and the search flies until its battery, a failsafe or its plan ends it (the
        benchmarks, the soak and the blind planner campaigns fly this). The belief is the same."""
        return dataclasses.replace(self, truth_east_m=[np.asarray(t) + BLIND_OFFSET_M for t in self.truth_east_m])

    def bracket(self, t_s: float) -> tuple[int, float]:
        """(i, frac): t_s is frac of the way from output i to output i + 1, clamped to the drift span.

        On a list of the float64 output times (a Python float is a float64, so the arithmetic is numpy's
        on the array), kept per times_s array, which is never changed in place: this runs several times
        per sensor frame, where numpy's per-call cost would be most of it."""
        cache = self.__dict__.get("_times_cache")
        if cache is None or cache[0] is not self.times_s:
            cache = self.__dict__["_times_cache"] = (self.times_s, np.asarray(self.times_s, dtype=float).tolist())
        t = cache[1]
        t_s = float(t_s)  # widened exactly, as numpy does against float64 times
        if t_s <= t[0]:
            return 0, 0.0
        if t_s >= t[-1]:
            return len(t) - 2, 1.0
        i = bisect.bisect_right(t, t_s) - 1
        return i, (t_s - t[i]) / (t[i + 1] - t[i])

    def rows(self, k: int, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(east0, north0, east1, north1): target k's belief particles at outputs i and i + 1 (views).
        Between them `positions` is p0 + frac (p1 - p0) formed in the rows' dtype, frac from `bracket`."""
        return self.east_m[k][i], self.north_m[k][i], self.east_m[k][i + 1], self.north_m[k][i + 1]

    def positions(self, k: int, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(east_m, north_m) of target k's belief particles at time t_s (clamped to the drift span)."""
        i, a = self.bracket(t_s)
        e, n = self.east_m[k], self.north_m[k]
        if a == 0.0:
            return e[i].astype(float), n[i].astype(float)
        return e[i] + a * (e[i + 1] - e[i]), n[i] + a * (n[i + 1] - n[i])

    def truth(self, k: int, t_s: float) -> tuple[float, float]:
        i, a = self.bracket(t_s)
        e, n = self.truth_east_m[k], self.truth_north_m[k]
        return float(e[i] + a * (e[i + 1] - e[i])), float(n[i] + a * (n[i + 1] - n[i]))

    def save(self, path: Path) -> None:
        arrays = {"times_s": self.times_s, "wall_time_s": np.array(self.wall_time_s)}
        for k in range(self.n_targets):
            arrays[f"east_{k}"] = self.east_m[k]
            arrays[f"north_{k}"] = self.north_m[k]
            arrays[f"truth_east_{k}"] = self.truth_east_m[k]
            arrays[f"truth_north_{k}"] = self.truth_north_m[k]
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
        os.close(fd)
        try:
            np.savez(tmp, **arrays)
            os.replace(tmp, path)  # atomic: a reader never sees half a file
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)

    @classmethod
    def load(cls, path: Path) -> "DriftResult":
        with np.load(path) as z:
            n = sum(1 for key in z.files if key.startswith("east_"))
            return cls(
                times_s=z["times_s"],
                east_m=[z[f"east_{k}"] for k in range(n)],
                north_m=[z[f"north_{k}"] for k in range(n)],
                truth_east_m=[z[f"truth_east_{k}"] for k in range(n)],
                truth_north_m=[z[f"truth_north_{k}"] for k in range(n)],
                wall_time_s=float(z["wall_time_s"]),
            )


def _forward_fill(a: np.ndarray) -> np.ndarray:
    """[particle, time] with NaN after deactivation (stranding) -> last valid value carried on."""
    a = a.copy()
    for j in range(1, a.shape[1]):
        bad = np.isnan(a[:, j])
        a[bad, j] = a[bad, j - 1]
    return a


# How far the clouds may reach, for the forcing-coverage check: a few seed spreads plus a generous drift
# speed (tide + leeway rarely exceed 1 m/s over hours) times the drift duration.
_REACH_SPEED_MPS = 1.0


def check_coverage(instance: Instance, source) -> None:
    from cosim import forcing as _forcing

    sc = instance.scenario
    if "file" not in (sc.forcing.current, sc.forcing.wind):
        return
    reach_m = 4 * sc.targets.spread_m + _REACH_SPEED_MPS * (sc.targets.lead_time_s + instance.duration_s)
    lats, lons = [], []
    for lat, lon in instance.targets_latlon:
        for bearing in (0.0, 90.0, 180.0, 270.0):
            la, lo = destination(lat, lon, bearing, reach_m)
            lats.append(la)
            lons.append(lo)
    _forcing.check_scenario_coverage(source, sc, min(lats), max(lats), min(lons), max(lons))


def _leeway(sc, readers, seeds, od_seed: int, time_step_s: float, output_step_s: float, duration_s: float):
    """One OpenDrift Leeway run: `seeds` are (lat, lon, radius_m, number) groups, released at the report
    time (the scenario start minus its lead time). Returns (lat, lon) [element, output] forward-filled past
    deactivation, and the output times in seconds from the scenario start. OpenDrift's global numpy RNG
    is seeded from `od_seed` and restored afterwards."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from opendrift.models.leeway import Leeway
    saved_state = np.random.get_state()
    try:
        model = Leeway(loglevel=logging.CRITICAL + 10, seed=od_seed)
        for reader in readers:
            model.add_reader(reader)
        # OpenDrift works in naive UTC datetimes.
        seed_time = sc.start_time.replace(tzinfo=None) - timedelta(seconds=sc.targets.lead_time_s)
        for lat, lon, radius_m, number in seeds:
            model.seed_elements(lon=lon, lat=lat, radius=radius_m, radius_type="gaussian", number=number,
                                time=seed_time, object_type=sc.targets.object_type)
        duration = timedelta(seconds=sc.targets.lead_time_s + duration_s)
        steps_out = int(np.ceil(duration.total_seconds() / output_step_s))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model.run(duration=timedelta(seconds=steps_out * output_step_s),
                      time_step=timedelta(seconds=time_step_s),
                      time_step_output=timedelta(seconds=output_step_s))
    finally:
        np.random.set_state(saved_state)
    res = model.result
    lon = _forward_fill(np.asarray(res["lon"].values, dtype=float))
    lat = _forward_fill(np.asarray(res["lat"].values, dtype=float))
    times = np.asarray(res["time"].values)
    t_s = (times - np.datetime64(sc.start_time.replace(tzinfo=None))).astype("timedelta64[ms]").astype(float) / 1e3
    return lat, lon, t_s


def truth_bias(instance: Instance) -> tuple[tuple[float, float], tuple[float, float]]:
    """The instance's forecast error for the truth: ((current east, north), (wind east, north)) in m/s,
    drawn on the "truth-forcing" stream (zero when forcing.truth_error is off)."""
    te = instance.scenario.forcing.truth_error
    rng = stream(instance.seed, "truth-forcing")
    current = rng.normal(0.0, 1.0, 2) * te.current_sigma_mps
    wind = rng.normal(0.0, 1.0, 2) * te.wind_sigma_mps
    return (float(current[0]), float(current[1])), (float(wind[0]), float(wind[1]))


def run_leeway(instance: Instance, time_step_s: float | None = None, output_step_s: float | None = None,
               forcing=None) -> DriftResult:
    """Run OpenDrift Leeway for the instance (no cache). Step settings default to the scenario's.

    Each target is seeded as N belief elements plus one truth element in one run. With
    forcing.truth_error on, the truth is drifted again in a second run from the same start, in the
    forecast plus the instance's bias (`truth_bias`), with its own Leeway draws; the belief keeps the
    forecast."""
    import time as _time

    from cosim import forcing as _forcing

    sc = instance.scenario
    d = sc.drift
    time_step_s = d.time_step_s if time_step_s is None else time_step_s
    output_step_s = d.output_step_s if output_step_s is None else output_step_s
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import opendrift.models.leeway  # noqa: F401 - the one-off import, kept out of the timing below
    t0 = _time.perf_counter()

    source = forcing or _forcing.build(sc)
    if forcing is None:
        check_coverage(instance, source)
    od_seed = int(stream(instance.seed, "drift").integers(0, 2**31 - 1))
    n = sc.targets.particles
    seeds = [(lat, lon, sc.targets.spread_m, n + 1) for lat, lon in instance.targets_latlon]
    lat, lon, t_s = _leeway(sc, source.opendrift_readers(), seeds, od_seed, time_step_s, output_step_s,
                            instance.duration_s)
    east, north = instance.frame.to_local(lat, lon)
    east, north = np.asarray(east), np.asarray(north)
    out = DriftResult(times_s=t_s, east_m=[], north_m=[], truth_east_m=[], truth_north_m=[])
    for k in range(instance.n_targets):
        sl = slice(k * (n + 1), (k + 1) * (n + 1))
        e, nn = east[sl].T, north[sl].T  # [time, particle]
        out.east_m.append(np.ascontiguousarray(e[:, :n], dtype=np.float32))
        out.north_m.append(np.ascontiguousarray(nn[:, :n], dtype=np.float32))
        out.truth_east_m.append(e[:, n].astype(float))
        out.truth_north_m.append(nn[:, n].astype(float))
    if sc.forcing.truth_error.active:
        truth_rows = [(k + 1) * (n + 1) - 1 for k in range(instance.n_targets)]
        starts = [(lat[r, 0], lon[r, 0]) for r in truth_rows]  # where the truth was released
        out.truth_east_m, out.truth_north_m = drift_truth(instance, source, starts, truth_bias(instance), t_s,
                                                          time_step_s, output_step_s)
    out.wall_time_s = _time.perf_counter() - t0
    return out


def drift_truth(instance: Instance, source, starts, bias, times_s, time_step_s: float, output_step_s: float):
    """The truth of each target drifted from its release point `starts[k]` (lat, lon) in the forecast
    plus `bias` ((current east, north), (wind east, north)) m/s, on the "truth-drift" stream, at the
    belief's output times `times_s`: (east_m, north_m) lists of arrays.

    OpenDrift ends a run when no element is left active, so a truth that strands (or leaves a file's
    coverage) ends this run early: its last position then holds to the end, as a stranded belief
    particle's does."""
    sc = instance.scenario
    seed = int(stream(instance.seed, "truth-drift").integers(0, 2**31 - 1))
    lat, lon, t_s = _leeway(sc, source.biased_readers(*bias), [(a, o, 0.0, 1) for a, o in starts], seed,
                            time_step_s, output_step_s, instance.duration_s)
    m = len(t_s)
    if m > len(times_s) or not np.allclose(t_s, times_s[:m]):
        raise RuntimeError("the truth's drift run gave other output times than the belief's")
    pad = len(times_s) - m
    lat = np.pad(lat, ((0, 0), (0, pad)), mode="edge")
    lon = np.pad(lon, ((0, 0), (0, pad)), mode="edge")
    east, north = instance.frame.to_local(lat, lon)
    return ([np.asarray(east)[k].astype(float) for k in range(len(starts))],
            [np.asarray(north)[k].astype(float) for k in range(len(starts))])


# --------------------------------------------------------------------------------------------------
# Cache


def cache_dir() -> Path:
    return Path(os.environ.get("COSIM_CACHE_DIR", Path.home() / ".cache" / "cosim")) / "drift"


def forcing_dump(sc: Scenario) -> dict:
    """The forcing settings for hashing; `truth_error` only when it is on, so that hashes (the drift
    cache, a campaign store's variants) made before the option existed still match when it is off."""
    return sc.forcing.model_dump(mode="json", exclude=None if sc.forcing.truth_error.active else {"truth_error"})


def cache_key(instance: Instance) -> str:
    sc = instance.scenario
    files = []
    for f in sc.forcing_files():
        st = f.stat() if f.exists() else None
        files.append([str(f.resolve()), st.st_size if st else None, st.st_mtime_ns if st else None])
    from importlib.metadata import version

    payload = {
        "layout": _CACHE_LAYOUT,
        "version": __version__,
        "opendrift": version("opendrift"),
        "seed": instance.seed,
        "targets_latlon": instance.targets_latlon,
        "start_time": sc.start_time.isoformat(),
        "takeoff": sc.takeoff.model_dump(),
        "targets": sc.targets.model_dump(mode="json", exclude={"size_m"}),  # a sensor key: drifts nothing
        "forcing": forcing_dump(sc),
        "files": files,
        "drift": sc.drift.model_dump(mode="json"),
        "duration_s": instance.duration_s,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:24]


_MEMORY: dict[str, DriftResult] = {}
_MEMORY_MAX = 4


def drift(instance: Instance, use_cache: bool = True) -> DriftResult:
    """The instance's drift, from memory, the disk cache, or a fresh OpenDrift run (then cached)."""
    key = cache_key(instance)
    if use_cache and key in _MEMORY:
        # A copy marked cached: the stored result (and any RunResult holding it) keeps saying what it was.
        return dataclasses.replace(_MEMORY[key], cached=True)
    path = cache_dir() / f"{key}.npz"
    result = None
    if use_cache and path.is_file():
        try:
            result = DriftResult.load(path)
            result.cached = True
        except Exception:  # a damaged cache file is rebuilt, never trusted
            result = None
    if result is None:
        result = run_leeway(instance)
        if use_cache:
            try:
                result.save(path)
            except OSError:
                pass  # a read-only cache folder only costs speed
    if use_cache:
        if len(_MEMORY) >= _MEMORY_MAX:
            _MEMORY.pop(next(iter(_MEMORY)))
        _MEMORY[key] = result
    return result
