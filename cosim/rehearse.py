"""Mission rehearsal: fly a QGroundControl `.plan` or QGC WPL 110 file with the JSBSim aircraft under a
scenario's wind and report what it would do (duration, energy, reserve, items reached, cross-track error,
bank, swept area and, with targets, the probability the plan finds them).

The plan's home is taken as the scenario's takeoff point (the local frame's origin is the plan's home).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from cosim.scenario import Scenario, ScenarioError


def load_items(plan_path: Path):
    """(mission items, fence, rally, home (lat, lon, alt) or None, warnings) from a .plan or WPL 110 file."""
    from cosim.export.plan import SUPPORTED_COMMANDS, read_plan
    from cosim.export.wpl import read_wpl

    plan_path = Path(plan_path)
    try:
        head = plan_path.read_text()[:16]
    except OSError as e:
        raise ScenarioError(plan_path, "file", f"cannot read: {e}") from None
    if head.startswith("QGC WPL"):
        try:
            items, home = read_wpl(plan_path)
        except ValueError as e:
            raise ScenarioError(plan_path, "file", str(e)) from None
        for k, it in enumerate(items):
            if it.command not in SUPPORTED_COMMANDS:
                raise ScenarioError(plan_path, f"line {k + 2}", f"item {k}: command {it.command} is not supported")
        return items, [], [], home, []
    pd = read_plan(plan_path)
    return pd.items, pd.fence, pd.rally, pd.home, pd.warnings


def rehearse(plan_path, scenario: Scenario, out_dir=None) -> dict:
    """Fly the plan; return the report (also written as summary.json and track.csv into out_dir if given)."""
    from cosim import forcing as _forcing
    from cosim.flight.jsbsim import JSBSimFlight
    from cosim.geo import LocalFrame
    from cosim.mission import items_to_waypoints
    from cosim.sensor import Camera, Pose as CameraPose, frame_coverage

    items, fence, rally, home, warnings = load_items(plan_path)
    sc = scenario
    if home is None or (home[0] == 0 and home[1] == 0):
        lat0, lon0 = sc.uav.start if isinstance(getattr(sc.uav, "start", None), tuple) else (None, None)
        if lat0 is None and items:
            lat0, lon0 = items[0].x / 1e7, items[0].y / 1e7
        home = (lat0, lon0, 0.0)
    frame = LocalFrame(float(home[0]), float(home[1]))
    nav = items_to_waypoints(items, frame, home_alt_amsl_m=float(home[2]), airspeed_mps=sc.uav.airspeed_mps)
    warnings = warnings + nav.warnings
    fov = sc.uav.camera_fov_deg
    camera = Camera(fov, fov, mounting=sc.uav.camera_mount)

    def footprint(prev, pose):
        cur = CameraPose(pose.east_m, pose.north_m, pose.alt_m, pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
        # frame_coverage returns (new coverage, this frame's projection); the coverage is the footprint
        if prev is None or prev is pose:
            return frame_coverage(camera, None, cur)[0]
        return frame_coverage(camera, CameraPose(prev.east_m, prev.north_m, prev.alt_m, prev.roll_rad,
                                                 prev.pitch_rad, prev.yaw_rad), cur)[0]

    model = JSBSimFlight(frame=frame, start_time=sc.start_time, forcing=_forcing.build(sc),
                         airspeed_mps=nav.speed_mps or sc.uav.airspeed_mps, altitude_m=sc.uav.altitude_m,
                         endurance_s=sc.uav.endurance_s, footprint_fn=footprint,
                         rng=np.random.default_rng(0), turbulence=sc.forcing.turbulence,
                         area_half_size_m=None, frame_hz=sc.search.frame_hz,
                         start="takeoff" if nav.takeoff_alt_m is not None else "air", home=(0.0, 0.0))
    e0 = model.energy_left_wh
    model.set_waypoints(nav.waypoints)
    rows, xtrack, bank, area, reached = [], 0.0, 0.0, 0.0, 0
    f = model.frame()
    while True:
        nxt = model.step()
        if nxt is None:
            if nav.ends_with_rtl and not model.exhausted and model.mode != "RTL":
                model.autopilot.commander.order_rtl("mission RTL")
                model.autopilot.navigator.return_to_launch(f.east_m, f.north_m)
                continue
            break
        f = nxt
        reached += f.reached
        xtrack = max(xtrack, abs(getattr(model.autopilot, "crosstrack_m", 0.0)))
        bank = max(bank, abs(math.degrees(f.roll_rad)))
        area += float(getattr(f.footprint, "area_m2", 0.0))
        rows.append((f.t_s, f.east_m, f.north_m, f.alt_m, f.roll_rad, f.airspeed_mps, f.energy_left_wh, f.mode))
        if f.t_s > sc.uav.endurance_s * 1.5:
            break
    e_left = model.energy_left_wh
    cap = model.battery.energy_wh
    report = {
        "plan": str(plan_path), "scenario": sc.name, "duration_s": round(f.t_s, 2),
        "energy_used_wh": round(e0 - e_left, 3), "energy_left_wh": round(e_left, 3),
        "reserve_margin": round(e_left / cap, 4) if cap else None,
        "items": len(items), "items_reached": reached, "waypoints": len(nav.waypoints),
        "max_crosstrack_m": round(xtrack, 2), "max_bank_deg": round(bank, 2),
        "area_swept_km2": round(area / 1e6, 4), "end_reason": model.end_reason if model.exhausted else "completed",
        "failure": getattr(model, "failure", None), "warnings": warnings,
        "probability_of_finding": None,  # missing: belief update along the footprints (see report)
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(report, indent=2) + "\n")
        with open(out / "track.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t_s", "east_m", "north_m", "alt_m", "roll_deg", "airspeed_mps", "energy_left_wh", "mode"])
            for r in rows:
                w.writerow([f"{r[0]:.2f}", f"{r[1]:.2f}", f"{r[2]:.2f}", f"{r[3]:.2f}", f"{math.degrees(r[4]):.2f}",
                            f"{r[5]:.3f}", f"{r[6]:.3f}", r[7]])
    return report
