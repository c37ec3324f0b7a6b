"""The lockstep co-simulation loop: plan, fly one frame, sense, update the belief, replan.

Simulated time from the scenario start (takeoff) drives everything; nothing waits on the wall clock.
The loop is the same for every flight model: the flight model yields frames (pose + footprint), the loop
applies the negative information to each unfound target's particles inside the footprint, checks the
hidden truth with the detection model, and asks the planner again on mission end, on a find, and on the
planner's own schedule.

A rehearsal (cosim.rehearse) is a run whose mission comes from a file (`FileMission`): the same loop, sensing
and belief, but the file's items are uploaded once over MAVLink and flown as they are, never replanned; the
file's RTL item (through the commander, as a "rehearsal" request) or the energy reserve sends the aircraft
home.
"""

from __future__ import annotations

import gc
import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from cosim import drift as _drift
from cosim.belief import Belief
from cosim import flight as _flight
from cosim.flight import Frame
from cosim.geo import CellGrid
from cosim.mission import merge_legs
from cosim.metrics import EffortLedger, RunMetrics, gaussian_seed_bound, whole_search_bound
from cosim.scenario import Scenario, ScenarioError, make_planner
from cosim.sensor import BeliefCoverage, Camera, Detector, Look, PassCredit, coverage_footprint_fn, make_detection
from planners.base import Limits, Plan, TargetView, VehicleState, View, Waypoint

G0_MPS2 = 9.80665
PLANNING_BANK_DEG = 30.0  # the turn radius planners are told about (the autopilot may bank to bank_max_deg)
TRACK_COLUMNS = ("t_s", "east_m", "north_m", "alt_m", "heading_rad", "airspeed_mps", "groundspeed_mps",
                 "roll_rad", "pitch_rad", "energy_left_wh")

POS_CURVE_STEP_S = 60.0


@dataclass
class Find:
    target: int
    t_s: float
    east_m: float
    north_m: float


@dataclass
class FileMission:
    """A mission from a file, flown as it is: uploaded once, never replanned (`cosim rehearse`)."""

    items: list  # cosim.mission.Item, as read (and checked) from the file
    home: tuple[float, float]  # the plan's home in the local frame (east, north)
    home_alt_amsl_m: float = 0.0
    fence: list = field(default_factory=list)
    rally: list = field(default_factory=list)
    start: str = "air"  # "takeoff": launched from home; "air": over home at altitude_m, heading_deg
    altitude_m: float = 100.0  # flown before the first item
    heading_deg: float | None = 0.0  # None: the flight model's choice (a launch faces into the wind)
    ends_with_rtl: bool = False  # the file's last item returns home: RTL when the items are done


@dataclass
class RunResult:
    scenario: Scenario
    instance: _drift.Instance
    drift: _drift.DriftResult
    planner: str
    flight: str
    metrics: RunMetrics
    track: dict[str, np.ndarray]  # TRACK_COLUMNS, plus "mode" (list of str)
    finds: list[Find]
    plans: int
    end_reason: str
    sim_time_s: float
    wall_time_s: float
    planner_wall_s: float
    status: str = "ok"
    labels: list[tuple[float, str]] = field(default_factory=list)
    weights: list[np.ndarray] | None = None  # final belief weights per target
    footprints: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (t_s, corners east/north)
    energy_start_wh: float | None = None
    failure: str | None = None
    mission_log: object | None = None  # the MAVLink layer's MissionLog (flying models), for the exports
    ditch_position: tuple[float, float] | None = None  # where an empty battery brought the aircraft down
    rehearsal: dict | None = None  # what a rehearsal adds (cosim.rehearse): the plan, its wind, items, landing

    def summary(self) -> dict:
        sc = self.scenario
        return {
            "scenario": sc.name,
            "seed": self.instance.seed,
            "planner": self.planner,
            "flight": self.flight,
            **self.metrics.as_dict(),
            "status": self.status,
            "end_reason": self.end_reason,
            "failure": self.failure,
            "energy_capacity_wh": None if self.energy_start_wh is None else round(self.energy_start_wh, 3),
            "energy_used_wh": self.energy_used_wh,
            "energy_left_wh": self.energy_left_wh,
            "ditched_latlon": (None if self.ditch_position is None else
                               [round(float(v), 6) for v in self.instance.frame.to_latlon(*self.ditch_position)]),
            "sim_time_s": round(self.sim_time_s, 3),
            "wall_time_s": round(self.wall_time_s, 3),
            "planner_wall_s": round(self.planner_wall_s, 4),
            "drift_wall_s": 0.0 if self.drift.cached else round(self.drift.wall_time_s, 3),
            "drift_cached": self.drift.cached,
            "plans": self.plans,
            "targets_reported_latlon": [list(p) for p in self.instance.targets_latlon],
            "finds": [{"target": f.target, "t_s": round(f.t_s, 2),
                       "lat_deg": float(self.instance.frame.to_latlon(f.east_m, f.north_m)[0]),
                       "lon_deg": float(self.instance.frame.to_latlon(f.east_m, f.north_m)[1])}
                      for f in self.finds],
            "settings": {
                "seed_spread_m": sc.targets.spread_m,
                "particles": sc.targets.particles,
                "object_type": sc.targets.object_type,
                "airspeed_mps": sc.uav.airspeed_mps,
                "altitude_m": sc.uav.altitude_m,
                "endurance_s": sc.uav.endurance_s,
                "footprint_m": self.footprint_m,
                "miss_probability": sc.search.detection.miss_probability,
                "detection": sc.search.detection.model_dump(),
                "target_size_m": sc.target_size_m,
                "camera_resolution_px": sc.uav.camera_resolution_px,
                "cell_m": sc.search.cell_m,
                "connectivity": sc.search.connectivity,
                "planner_options": sc.search.planner_options(self.planner),
                "turbulence": sc.forcing.turbulence if self.flight == "jsbsim" else "off",
                "camera_mount": sc.uav.camera_mount,
                "estimator": sc.uav.estimator if self.flight != "grid" else None,
            },
            **({} if self.rehearsal is None else {"rehearsal": self.rehearsal}),
        }

    @property
    def energy_left_wh(self) -> float | None:
        e = self.track["energy_left_wh"]
        return None if self.energy_start_wh is None or np.isnan(e[-1]) else round(float(e[-1]), 3)

    @property
    def energy_used_wh(self) -> float | None:
        """Capacity minus what is left, so used + left = capacity exactly (both rounded to the mWh)."""
        left = self.energy_left_wh
        return None if left is None else round(round(self.energy_start_wh, 3) - left, 3)

    @property
    def footprint_m(self) -> float:
        return self.scenario.search.cell_m if self.flight == "grid" else self.scenario.footprint_m


def _views(result: _drift.DriftResult, belief: Belief):
    out = []
    for k in belief.active():
        w = belief.weights[k].view()
        w.flags.writeable = False
        out.append(TargetView(k, w, (lambda t, k=k: result.positions(k, t))))
    return tuple(out)


def run(scenario: Scenario, planner: str | None = None, flight: str | None = None, seed: int | None = None,
        drift_result: _drift.DriftResult | None = None, instance: _drift.Instance | None = None,
        live: list[str] | None = None, realtime: float | None = None, mavlink: bool = True,
        mavlink_key: bytes | None = None, mission: FileMission | None = None, watch=None) -> RunResult:
    """Fly one scenario instance with one planner and flight model; the drift is cached per instance.

    The flying models get their missions as real MAVLink missions: MAVSDK (ground station) uploads every
    plan over UDP on loopback to our vehicle endpoint, whose committed mission is what the navigator flies
    (cosim.mavlink.layer). `live` adds outgoing links for an external ground station and `realtime` paces
    the simulation at that many times wall time (None: as fast as it goes). `mavlink=False` hands the
    waypoints to the navigator directly (only for measuring what the MAVLink layer costs).

    `mission` flies a file's mission instead of a planner's (a rehearsal; flying models only): the planner is
    "rehearsal". `watch(frame, model)` is called after every frame (a rehearsal's own measurements).
    """
    planner = "rehearsal" if mission is not None else planner or scenario.search.planner
    flight = flight or scenario.search.flight
    if flight not in _flight.FLIGHT_MODELS:
        raise ScenarioError(scenario.source, "search.flight",
                            f"unknown flight model '{flight}'; available: {', '.join(_flight.FLIGHT_MODELS)}")
    if mission is not None and flight == "grid":
        raise ScenarioError(scenario.source, "search.flight", "a mission from a file needs a flying model "
                            "(pointmass or jsbsim), not grid")
    plan_obj = None if mission is not None else make_planner(scenario, planner)
    instance = instance or _drift.make_instance(scenario, seed)
    result = drift_result or _drift.drift(instance)
    _spare_the_long_lived()  # (once per process; OpenDrift and the landmask are loaded by now)
    # The run's wall time starts here: the landmask load (once per process) and the drift have their own.
    wall0 = time.perf_counter()

    sc = scenario
    grid = CellGrid(sc.search.cell_m, sc.search.grid_size_m / 2.0)
    home = (0.0, 0.0) if mission is None else mission.home  # a planner's takeoff is the frame origin
    model = (_flight.from_scenario(flight, sc, instance, grid, home) if mission is None
             else _mission_model(flight, sc, instance, mission))
    flying = model.flies
    layered = flying and (mavlink or mission is not None)
    pacer = None
    if layered:
        from cosim.mavlink.layer import MavlinkMissionLayer, Pacer

        pacer = Pacer(realtime) if realtime else None
        # a file's mission: its own fence and rally points (none: no area fence), its home's AMSL altitude
        where = (dict(altitude_m=sc.uav.altitude_m, area_half_size_m=sc.search.grid_size_m / 2.0) if mission is None
                 else dict(altitude_m=mission.altitude_m, home_alt_amsl_m=mission.home_alt_amsl_m, takeoff=False))
        model = MavlinkMissionLayer(model, instance.frame, home, airspeed_mps=sc.uav.airspeed_mps,
                                    start_time=sc.start_time, live=live, mavlink_key=mavlink_key, **where)
    try:
        out = _fly(sc, instance, result, planner, flight, plan_obj, model, grid, home, flying, wall0, pacer,
                   mission, watch)
    except BaseException:
        if layered:
            try:
                model.close()
            except Exception:
                pass  # the loop's own error is the one to report
        raise
    if layered:
        model.close()
    return out


_GC_LOCK = threading.Lock()
_gc_spared = False  # whether this process's long-lived objects are frozen already


def _spare_the_long_lived() -> None:
    """Once per process, before its first flight: collect, then move every object alive (the imports,
    OpenDrift, numba's and JSBSim's modules, the landmask, the caches: 200,000-400,000 of them) out of the
    cyclic garbage collector's reach (`gc.freeze`), so that a full collection walks only what came after.

    A full collection over all of them took 0.1-0.35 s: a `cosim run paper-20km --flight jsbsim` made eight
    (0.67 s of its 13.7 s), and in one process about every second MAVLink flight of the benchmark had one
    (0.35 s of a 5 s flight). Those objects live as long as the process anyway. The collection before the
    freeze frees whatever cyclic garbage there is, so none is kept: the flights' own objects (a model and its
    plant point at each other) stay collectable as before, and memory does not grow from run to run. If
    someone else froze objects already (`gc.get_freeze_count()` not zero), their choice stands and nothing
    is done."""
    global _gc_spared
    with _GC_LOCK:
        if _gc_spared:
            return
        _gc_spared = True
        if gc.get_freeze_count() == 0:
            gc.collect()
            gc.freeze()


def _mission_model(flight: str, sc: Scenario, instance: _drift.Instance, mission: FileMission):
    """The flying model for a file's mission: the scenario's aircraft, forcing and camera, started from the
    plan's home (launched, or in the air heading for the first leg) at the mission's first altitude, with no
    area failsafe (a plan may fly anywhere; its fence is its own)."""
    from cosim import forcing as _forcing

    fov = sc.uav.camera_fov_deg
    return _flight.make(flight, frame=instance.frame, start_time=sc.start_time, forcing=_forcing.build(sc),
                        airspeed_mps=sc.uav.airspeed_mps, altitude_m=mission.altitude_m,
                        endurance_s=sc.uav.endurance_s,
                        footprint_fn=coverage_footprint_fn(Camera(fov, fov, mounting=sc.uav.camera_mount)),
                        rng=_drift.stream(instance.seed, "turbulence"),
                        turbulence=sc.forcing.turbulence if flight == "jsbsim" else "off",  # as from_scenario
                        area_half_size_m=None,
                        frame_hz=sc.search.frame_hz, start=mission.start, start_east_m=mission.home[0],
                        start_north_m=mission.home[1], start_heading_deg=mission.heading_deg, home=mission.home,
                        estimator=sc.uav.estimator, bank_max_deg=sc.uav.bank_max_deg)


def planning_pod(model: str, pod: float, sweep_width_m: float, footprint_m: float) -> float:
    """What one pass over a footprint-wide cell is worth to a planner: the cookie-cutter's pod, else the
    coverage factor of one pass, W / footprint width (at most 1): search theory's POD of a swath as wide as
    the cell for a sensor of sweep width W. A person in the water seen from 100 m (W = 61 m under a 100 m
    footprint) is 0.61 searched by one pass, not 1: the planners read it to weigh a cell's remaining mass."""
    if model == "cookie-cutter" or not (sweep_width_m and footprint_m > 0.0):
        return pod
    return min(1.0, sweep_width_m / footprint_m)


def _fly(sc: Scenario, instance: _drift.Instance, result: _drift.DriftResult, planner: str, flight: str, plan_obj,
         model, grid: CellGrid, home: tuple[float, float], flying: bool, wall0: float, pacer,
         mission: FileMission | None = None, watch=None) -> RunResult:
    pod = sc.search.detection.pod
    detection = make_detection(sc, flight)  # the belief and the truth's detector both use it
    sweep_width_m = detection.sweep_width_m()
    detector = Detector(pod, _drift.stream(instance.seed, "sensor"))
    turn_radius_m = sc.uav.airspeed_mps**2 / (G0_MPS2 * math.tan(math.radians(PLANNING_BANK_DEG))) if flying else 0.0
    footprint_m = sc.footprint_m if flying else grid.cell_m
    limits = Limits(airspeed_mps=sc.uav.airspeed_mps, altitude_m=sc.uav.altitude_m, footprint_m=footprint_m,
                    turn_radius_m=turn_radius_m, grid=grid, connectivity=sc.search.connectivity,
                    pod=planning_pod(detection.name, pod, sweep_width_m, footprint_m), sweep_width_m=sweep_width_m,
                    detection_model=detection.name)
    n_targets = instance.n_targets
    belief = Belief([sc.targets.particles] * n_targets)
    finds: list[Find] = []
    on_scene = [0.0] * n_targets
    area_on_scene = [0.0] * n_targets
    track: list[tuple] = []
    pos_curve: list[tuple[float, float]] = [(0.0, 0.0)]
    planner_wall = 0.0
    n_plans = 0
    labels: list[tuple[float, str]] = []

    coverage = BeliefCoverage(result)  # camera footprints test the particles in tiles of the drift interval
    # The cloud bound's effort per target: credited probability x each particle's share of area.
    ledgers = [EffortLedger(np.full(sc.targets.particles, 1.0 / sc.targets.particles),
                            lambda o, k=k: (result.east_m[k][o], result.north_m[k][o]), limits.footprint_m)
               for k in range(n_targets)]
    per_pass = detection.per_pass
    if per_pass:  # each particle's (and the truth's) best look of its current pass
        credits = [PassCredit(sc.targets.particles) for _ in range(n_targets)]
        truth_credits = [PassCredit(1) for _ in range(n_targets)]
    last = {"frame": None, "index": 0}
    first_look = {"t_s": None}  # when the first frame that saw any target's particles began
    one = np.zeros(1, dtype=np.int64)

    def looked(k: int, frame_dt_s: float, area_m2: float, t_s: float) -> None:
        """A frame that saw some of target k's particles: it counts as time and area on scene."""
        on_scene[k] += frame_dt_s
        area_on_scene[k] += area_m2
        if first_look["t_s"] is None:
            first_look["t_s"] = t_s - frame_dt_s

    def sense(frame: Frame, frame_dt_s: float) -> bool:
        """Apply one frame to the belief and the truth; True if something was found."""
        found_now = False
        fp, t_s = frame.footprint, frame.t_s
        output = result.bracket(t_s)[0]
        if per_pass:
            # Lateral-range models look at every particle in the region of this frame (the swept camera
            # footprint, or the inverse-cube cut-off about the track) and credit its best look of the pass.
            look = Look.of_frames(frame, last["frame"])
            region = detection.region(look) if hasattr(detection, "region") else getattr(fp, "swept", fp)
            last["index"] += 1
        last["frame"] = frame
        point_test = hasattr(fp, "contains_point")  # camera footprints test one point without numpy
        for k in belief.active():
            te, tn = result.truth(k, t_s)
            if per_pass:
                inside, seen = coverage.covered(k, region, t_s)
                if seen:
                    looked(k, frame_dt_s, fp.area_m2, t_s)
                    idx = np.flatnonzero(inside) if inside.dtype == bool else inside
                    p = detection.probability(look, *coverage.positions_of(k, idx, t_s))
                    q, gain = credits[k].credit(last["index"], idx, p)
                    belief.observe(k, idx, q)
                    ledgers[k].add(output, idx, gain)
                hit = False
                truth_in_view = (region.contains_point(te, tn) if hasattr(region, "contains_point")
                                 else bool(region.contains(te, tn)))
                if truth_in_view:
                    q_truth, _ = truth_credits[k].credit(last["index"], one, detection.probability(look, [te], [tn]))
                    hit = detector.draw(float(q_truth[0]))
            else:
                inside, seen = coverage.covered(k, fp, t_s)
                if seen:
                    # Effort counts for a target only in frames that see some of its particles: a frame that
                    # sees none removes none of its probability (so the bound stays a bound, and tight).
                    looked(k, frame_dt_s, fp.area_m2, t_s)
                    belief.observe(k, inside, pod)
                    ledgers[k].add(output, inside, pod)
                hit = detector.detect(fp.contains_point(te, tn) if point_test else bool(fp.contains(te, tn)))
            if hit:
                belief.retire(k)
                finds.append(Find(k, frame.t_s, te, tn))
                found_now = True
        return found_now

    def ask(frame: Frame) -> Plan:
        nonlocal planner_wall, n_plans
        vehicle = VehicleState(frame.east_m, frame.north_m, frame.alt_m, frame.heading_rad, frame.airspeed_mps,
                               frame.groundspeed_mps, model.time_left_s, frame.energy_left_wh)
        view = View(frame.t_s, vehicle, home, limits, _views(result, belief), tuple(f.target for f in finds))
        t0 = time.perf_counter()
        p = plan_obj.plan(view)
        planner_wall += time.perf_counter() - t0
        n_plans += 1
        if p.label:
            labels.append((frame.t_s, p.label))
        # Flying models get legs (cell paths merged), at the search altitude unless the planner says otherwise.
        model.set_waypoints(merge_legs(p.waypoints, start=(frame.east_m, frame.north_m)) if flying else p.waypoints)
        return p

    modes: list[str] = []
    footprints: list[tuple[float, np.ndarray]] = []

    def record(frame: Frame) -> None:
        track.append((frame.t_s, frame.east_m, frame.north_m, frame.alt_m, frame.heading_rad,
                      frame.airspeed_mps, frame.groundspeed_mps, frame.roll_rad, frame.pitch_rad,
                      np.nan if frame.energy_left_wh is None else frame.energy_left_wh))
        modes.append(frame.mode)
        if flying:
            footprints.append((frame.t_s, frame.footprint.corners()))
        if frame.t_s - pos_curve[-1][0] >= POS_CURVE_STEP_S:
            pos_curve.append((frame.t_s, _pos(belief)))
        if watch is not None:
            watch(frame, model)

    def record_end(last_frame: Frame) -> Frame:
        """The track ends where the flight ended, between two sensor frames; returns the last frame."""
        end = model.frame()
        if end.t_s > last_frame.t_s:
            record(end)
            return end
        return last_frame

    frame = model.frame()
    energy_start = model.battery.energy_wh if flying else None  # the usable capacity: used + left adds up to it
    record(frame)
    # The first frame stands for one move (grid) or one sensor period (flying models) of looking.
    first_dt_s = grid.cell_m / sc.uav.airspeed_mps if not flying else 1.0 / sc.search.frame_hz
    sense(frame, first_dt_s)
    if mission is None:
        plan = ask(frame)
    else:  # the file's items, once, as they are; the navigator reads its altitude for loiter-to-altitude
        flown = model.model  # (the MAVLink layer's)
        flown.autopilot.navigator.alt_m_fn = lambda: flown.estimate.alt_m
        model.upload_items(mission.items, mission.fence, mission.rally)
        plan = Plan((), replan_on_complete=False, replan_on_find=False, label="")
    plan_t = frame.t_s
    end_reason = "endurance"
    idle = 0
    searching = n_targets > 0  # with no targets (a rehearsal without any) the flight alone decides the end
    while True:
        if searching and not belief.active():
            end_reason = "all targets found"
            break
        nxt = model.step()
        if nxt is None:
            if model.exhausted:
                end_reason = getattr(model, "end_reason", None) or "endurance"
                if flying:
                    frame = record_end(frame)
                break
            if mission is not None and mission.ends_with_rtl and model.mode != "RTL":
                model.request_rtl("rehearsal", "mission RTL")  # the file's RTL item: fly home, the flight ends there
                continue
            if not plan.replan_on_complete:
                end_reason = "mission complete" if mission is None else "mission complete: circling the last waypoint"
                break
            idle += 1
            if idle > 2:  # the planner keeps returning nothing left to fly
                end_reason = "planner gave no more waypoints"
                break
            plan, plan_t = ask(frame), frame.t_s
            continue
        idle = 0
        frame_dt_s = nxt.t_s - frame.t_s
        frame = nxt
        if pacer is not None:
            pacer.wait_until(frame.t_s)
        record(frame)
        found = sense(frame, frame_dt_s)
        if searching and not belief.active():
            end_reason = "all targets found"
            break
        if (found and plan.replan_on_find) or (
                plan.replan_after_s is not None and frame.t_s - plan_t >= plan.replan_after_s):
            plan, plan_t = ask(frame), frame.t_s

    if flying and getattr(model, "gliding", False):
        # the battery emptied: whatever the search did, the flight ends on the surface (ditched), not here
        while not model.exhausted:
            nxt = model.step()
            if nxt is not None:
                frame = nxt
                record(frame)
        frame = record_end(frame)
        end_reason = model.end_reason
    t_end = frame.t_s
    pos_curve.append((t_end, _pos(belief)))
    sigma = sc.targets.spread_m
    wvt = [sweep_width_m * sc.uav.airspeed_mps * on_scene[k] for k in range(n_targets)]
    bounds = [ledgers[k].bound(wvt[k]) for k in range(n_targets)]
    gaussian = [gaussian_seed_bound(sweep_width_m, sc.uav.airspeed_mps, on_scene[k], sigma, area_on_scene[k])
                for k in range(n_targets)]
    effort = [max(ledgers[k].effort_m2, wvt[k]) for k in range(n_targets)]
    found_flags = [bool(belief.found[k]) for k in range(n_targets)]
    find_times = [None] * n_targets
    for f in finds:
        find_times[f.target] = f.t_s
    whole = whole_search_bound(result, ledgers, first_look["t_s"], t_end, getattr(model, "time_left_s", 0.0),
                               sweep_width_m * sc.uav.airspeed_mps, limits.footprint_m)
    metrics = RunMetrics(n_targets, found_flags, find_times, on_scene, bounds, pos_curve, gaussian, effort,
                         sweep_width_m, whole)
    arr = np.array(track, dtype=float)
    track_cols = dict(zip(TRACK_COLUMNS, arr.T))
    track_cols["mode"] = modes
    failure = getattr(model, "failure", None)
    return RunResult(sc, instance, result, planner, flight, metrics, track_cols, finds, n_plans, end_reason, t_end,
                     time.perf_counter() - wall0, planner_wall, status="failed" if failure else "ok", labels=labels,
                     weights=belief.weights if n_targets else None, footprints=footprints, energy_start_wh=energy_start, failure=failure,
                     mission_log=getattr(model, "log", None) if flying else None,
                     ditch_position=getattr(model, "ditch_position", None))


def warm_kernels() -> None:
    """Compile, or load from numba's disk cache, the kernels a flying run uses, in this process.

    A short JSBSim flight with the Kalman estimator (past the freeze of its gain) and the camera, a loiter
    at its end, and one sensing pass over a tiled cloud of float32 particles, as the drift stores them.
    A campaign calls it before its workers start, so on a fresh install one process compiles (about 15 s)
    and the workers load the cache instead of all compiling at once."""
    from datetime import datetime, timezone

    from cosim.flight.jsbsim import JSBSimFlight
    from cosim.geo import LocalFrame
    from cosim.sensor import TiledCloud

    camera = Camera(53.13, 53.13)
    model = JSBSimFlight(LocalFrame(54.0, 7.0), datetime(2024, 6, 1, tzinfo=timezone.utc), None,
                         estimator="kalman", footprint_fn=coverage_footprint_fn(camera),
                         rng=np.random.default_rng(0))
    model.set_waypoints([Waypoint(0.0, 1000.0)])
    frame = model.frame()
    for _ in range(400):  # 200 s: the leg, then circling its end
        frame = model.step() or frame
    rng = np.random.default_rng(0)
    e0, n0 = (np.ascontiguousarray(frame.east_m + rng.normal(0.0, 80.0, (2, 1000))[i], dtype=np.float32)
              for i in range(2))
    cloud = TiledCloud(e0, n0, e0 + np.float32(5.0), n0 + np.float32(5.0))
    fp = frame.footprint
    fp.indices_inside_tiled(cloud, 0.5)
    fp.contains_point(frame.east_m, frame.north_m)
    fp.contains(e0.astype(float), n0.astype(float))
    # the lateral-range models' (camera, inverse-cube) distance to the frame's track segment
    from cosim.sensor.detection import Look, track_distance_m

    track_distance_m(Look.of_frames(frame, frame), e0, n0)


def _pos(belief: Belief) -> float:
    """Probability of success of the search flown so far, by the belief: 1 - the mean remaining mass.

    A found target's weights freeze at the find, so this is the expected success of the path, not the
    luck of the draw; it is what the search-theory bound limits.
    """
    if not belief.n_targets:
        return 0.0
    return max(0.0, 1.0 - float(np.mean([belief.mass(k) for k in range(belief.n_targets)])))
