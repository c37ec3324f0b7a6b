"""QGroundControl `.plan` files: write them the way QGC's loader requires, and read (validate) them back.

Writing: fileType/version/groundStation, all three of mission/geoFence/rallyPoints, mission version 2 with
firmwareType, vehicleType 1, cruise/hover speed, globalPlanAltitudeMode and plannedHomePosition; every
SimpleItem with seven params (NaN written as null), autoContinue a JSON boolean, doJumpId, and Altitude,
AltitudeMode and AMSLAltAboveTerrain together on items that have a position.

Reading: `read_plan` returns mission items (SimpleItems, survey-style ComplexItems flattened from
TransectStyleComplexItem.Items, DO_JUMP targets mapped from doJumpId to sequence numbers), the fence and
rally items and the planned home; any defect raises `cosim.scenario.ScenarioError(file, key, message)`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from cosim.mission import (ABSOLUTE_FRAMES, DO_JUMP, FENCE, FENCE_CIRCLE_EXCLUSION, FENCE_CIRCLE_INCLUSION,
                           FENCE_POLYGON_VERTEX_EXCLUSION, FENCE_POLYGON_VERTEX_INCLUSION, FRAME_GLOBAL,
                           FRAME_GLOBAL_RELATIVE_ALT, POSITION_COMMANDS, RALLY, RALLY_POINT, RELATIVE_FRAMES,
                           TERRAIN_FRAMES, Item)
from cosim.scenario import ScenarioError

GROUND_STATION = "cosim"
ALT_MODE_RELATIVE, ALT_MODE_ABSOLUTE, ALT_MODE_TERRAIN_FRAME = 1, 2, 4


def _param(v: float):
    return None if not math.isfinite(v) else float(v)


def _alt_mode(frame: int) -> int | None:
    if frame in RELATIVE_FRAMES:
        return ALT_MODE_RELATIVE
    if frame in ABSOLUTE_FRAMES:
        return ALT_MODE_ABSOLUTE
    if frame in TERRAIN_FRAMES:
        return ALT_MODE_TERRAIN_FRAME
    return None


def simple_item(it: Item, do_jump_id: int, jump_ids: dict[int, int]) -> dict:
    p = [_param(it.param1), _param(it.param2), _param(it.param3), _param(it.param4),
         it.x / 1e7, it.y / 1e7, float(it.z)]
    if it.command not in POSITION_COMMANDS:
        p[4], p[5] = 0.0, 0.0
    if it.command == DO_JUMP:  # QGC stores the target's doJumpId, not its sequence number
        p[0] = float(jump_ids.get(int(it.param1), int(it.param1) + 1))
    # QGC's items carry the non-INT frame numbers (3, 0, 10); MAVSDK and our importer map them back
    frame = {5: 0, 6: 3, 11: 10}.get(it.frame, it.frame)
    d = {"type": "SimpleItem", "autoContinue": bool(it.autocontinue), "command": int(it.command),
         "doJumpId": do_jump_id, "frame": int(frame), "params": p}
    mode = _alt_mode(frame)
    if it.command in POSITION_COMMANDS and mode is not None:
        d["Altitude"] = float(it.z)
        d["AltitudeMode"] = mode
        d["AMSLAltAboveTerrain"] = None
    return d


def plan_dict(items: list[Item], home: tuple[float, float, float], cruise_speed_mps: float,
              fence: list[Item] = (), rally: list[Item] = (), hover_speed_mps: float = 5.0) -> dict:
    """`home` is (lat, lon, alt AMSL)."""
    jump_ids = {it.seq: k + 1 for k, it in enumerate(items)}
    mission_items = [simple_item(it, k + 1, jump_ids) for k, it in enumerate(items)]
    polygons, circles, poly = [], [], []
    for it in fence:
        if it.command in (FENCE_POLYGON_VERTEX_INCLUSION, FENCE_POLYGON_VERTEX_EXCLUSION):
            poly.append([it.x / 1e7, it.y / 1e7])
            if len(poly) == int(it.param1):
                polygons.append({"inclusion": it.command == FENCE_POLYGON_VERTEX_INCLUSION, "polygon": poly,
                                 "version": 1})
                poly = []
        elif it.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            circles.append({"circle": {"center": [it.x / 1e7, it.y / 1e7], "radius": float(it.param1)},
                            "inclusion": it.command == FENCE_CIRCLE_INCLUSION, "version": 1})
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": GROUND_STATION,
        "mission": {
            "version": 2,
            "firmwareType": 0,  # MAV_AUTOPILOT_GENERIC, as our vehicle's heartbeat says
            "vehicleType": 1,  # MAV_TYPE_FIXED_WING
            "cruiseSpeed": float(cruise_speed_mps),
            "hoverSpeed": float(hover_speed_mps),
            "globalPlanAltitudeMode": ALT_MODE_RELATIVE,
            "plannedHomePosition": [float(home[0]), float(home[1]), float(home[2])],
            "items": mission_items,
        },
        "geoFence": {"version": 2, "circles": circles, "polygons": polygons},
        "rallyPoints": {"version": 2, "points": [[it.x / 1e7, it.y / 1e7, float(it.z)] for it in rally]},
    }


def write_plan(path: Path, items, home, cruise_speed_mps, fence=(), rally=()) -> Path:
    Path(path).write_text(json.dumps(plan_dict(list(items), home, cruise_speed_mps, list(fence), list(rally)),
                                     indent=4) + "\n")
    return Path(path)


# -- reading -------------------------------------------------------------------------------------------------
SUPPORTED_COMMANDS = {16: "NAV_WAYPOINT", 17: "NAV_LOITER_UNLIM", 18: "NAV_LOITER_TURNS", 19: "NAV_LOITER_TIME",
                      20: "NAV_RETURN_TO_LAUNCH", 21: "NAV_LAND", 22: "NAV_TAKEOFF", 31: "NAV_LOITER_TO_ALT",
                      177: "DO_JUMP", 178: "DO_CHANGE_SPEED", 189: "DO_LAND_START"}
SUPPORTED_FRAMES = {0, 2, 3, 5, 6, 10, 11}
FLATTENED_COMPLEX = {"survey", "CorridorScan", "StructureScan"}


class PlanData:
    def __init__(self, items, fence, rally, home, warnings):
        self.items: list[Item] = items
        self.fence: list[Item] = fence
        self.rally: list[Item] = rally
        self.home: tuple[float, float, float] | None = home
        self.warnings: list[str] = warnings


def _need(d, key, kind, where, path):
    if not isinstance(d, dict) or key not in d:
        raise ScenarioError(path, f"{where}.{key}" if where else key, "required key is missing")
    v = d[key]
    ok = isinstance(v, kind) and not (kind in ((int, float), int, float) and isinstance(v, bool))
    if not ok:
        names = {list: "a list", dict: "an object", str: "a string", bool: "a JSON boolean", int: "an integer"}
        want = names.get(kind, "a number")
        raise ScenarioError(path, f"{where}.{key}" if where else key, f"must be {want}, got {json.dumps(v)[:40]}")
    return v


def _simple(d, idx: int, where: str, path, warnings) -> dict:
    command = _need(d, "command", int, where, path)
    frame = _need(d, "frame", int, where, path)
    params = _need(d, "params", list, where, path)
    _need(d, "autoContinue", bool, where, path)
    if len(params) != 7:
        raise ScenarioError(path, f"{where}.params", f"must hold exactly 7 values, got {len(params)}")
    for k, v in enumerate(params):
        if v is None and k in (4, 5):
            raise ScenarioError(path, f"{where}.params[{k}]", "latitude/longitude may not be null")
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ScenarioError(path, f"{where}.params[{k}]", f"must be a number or null, got {json.dumps(v)[:40]}")
    if command not in SUPPORTED_COMMANDS:
        raise ScenarioError(path, where, f"item {idx}: command {command} is not supported; supported: "
                            + ", ".join(f"{c} {n}" for c, n in SUPPORTED_COMMANDS.items()))
    if frame not in SUPPORTED_FRAMES:
        raise ScenarioError(path, f"{where}.frame", f"item {idx} (command {command}): frame {frame} is not "
                            "supported; allowed: 0/5 absolute, 3/6 relative, 10/11 terrain, 2 mission")
    keys = [k in d for k in ("Altitude", "AltitudeMode", "AMSLAltAboveTerrain")]
    if any(keys) and not all(keys):
        raise ScenarioError(path, where, "Altitude, AltitudeMode and AMSLAltAboveTerrain must appear together")
    if frame in TERRAIN_FRAMES and not any("terrain" in w for w in warnings):
        warnings.append(f"item {idx}: terrain frame flown as altitude relative to home over the sea")
    if "doJumpId" in d and (isinstance(d["doJumpId"], bool) or not isinstance(d["doJumpId"], int)):
        raise ScenarioError(path, f"{where}.doJumpId", "must be an integer")
    return d


def read_plan(path: Path) -> PlanData:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(path, "file", f"cannot read: {e}") from None
    except json.JSONDecodeError as e:
        raise ScenarioError(path, "file", f"not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    if not isinstance(doc, dict):
        raise ScenarioError(path, "file", "the top level must be a JSON object")
    if _need(doc, "fileType", str, "", path) != "Plan":
        raise ScenarioError(path, "fileType", f"must be \"Plan\", got {json.dumps(doc['fileType'])}")
    if _need(doc, "version", int, "", path) != 1:
        raise ScenarioError(path, "version", f"must be 1, got {doc['version']}")
    _need(doc, "groundStation", str, "", path)
    mission = _need(doc, "mission", dict, "", path)
    fence_d = _need(doc, "geoFence", dict, "", path)
    rally_d = _need(doc, "rallyPoints", dict, "", path)
    if _need(mission, "version", int, "mission", path) != 2:
        raise ScenarioError(path, "mission.version", f"must be 2, got {mission['version']}")
    home_l = _need(mission, "plannedHomePosition", list, "mission", path)
    if len(home_l) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in home_l):
        raise ScenarioError(path, "mission.plannedHomePosition", "must be [lat, lon, alt] numbers")
    raw = _need(mission, "items", list, "mission", path)
    warnings: list[str] = []
    flat: list[tuple[dict, str]] = []
    for k, d in enumerate(raw):
        where = f"mission.items[{k}]"
        kind = _need(d, "type", str, where, path)
        if kind == "SimpleItem":
            flat.append((d, where))
        elif kind == "ComplexItem":
            cit = _need(d, "complexItemType", str, where, path)
            if cit not in FLATTENED_COMPLEX:
                raise ScenarioError(path, where, f"item {k}: complex item '{cit}' is not supported; supported: "
                                    + ", ".join(sorted(FLATTENED_COMPLEX)))
            ts = _need(d, "TransectStyleComplexItem", dict, where, path)
            inner = _need(ts, "Items", list, f"{where}.TransectStyleComplexItem", path)
            for j, sd in enumerate(inner):
                w = f"{where}.TransectStyleComplexItem.Items[{j}]"
                if _need(sd, "type", str, w, path) != "SimpleItem":
                    raise ScenarioError(path, w, "only SimpleItems can be flattened")
                flat.append((sd, w))
        else:
            raise ScenarioError(path, f"{where}.type", f"item {k}: must be SimpleItem or ComplexItem, got '{kind}'")
    items: list[Item] = []
    ids: dict[int, int] = {}
    checked = []
    for seq, (d, where) in enumerate(flat):
        _simple(d, seq, where, path, warnings)
        if "doJumpId" in d:
            ids.setdefault(int(d["doJumpId"]), seq)
        checked.append((d, where))
    for seq, (d, where) in enumerate(checked):
        p = [float("nan") if v is None else float(v) for v in d["params"]]
        if d["command"] == DO_JUMP:
            target = int(p[0])
            if target not in ids:
                raise ScenarioError(path, f"{where}.params[0]", f"item {seq}: DO_JUMP to doJumpId {target}, "
                                    "which no item has")
            p[0] = float(ids[target])
        has_pos = d["command"] in POSITION_COMMANDS
        x = int(round(p[4] * 1e7)) if has_pos and math.isfinite(p[4]) else 0
        y = int(round(p[5] * 1e7)) if has_pos and math.isfinite(p[5]) else 0
        frame = {0: 0, 3: 6, 10: 11}.get(d["frame"], d["frame"]) if has_pos else d["frame"]
        z = p[6] if math.isfinite(p[6]) else 0.0
        items.append(Item(seq, frame, d["command"], 1 if seq == 0 else 0, 1 if d["autoContinue"] else 0,
                          p[0], p[1], p[2], p[3], x, y, z))
    fence = []
    for k, poly in enumerate(_need(fence_d, "polygons", list, "geoFence", path) if "polygons" in fence_d else []):
        pts = _need(poly, "polygon", list, f"geoFence.polygons[{k}]", path)
        inc = poly.get("inclusion", True) is not False
        for lat, lon in pts:
            fence.append(Item(len(fence), FRAME_GLOBAL, FENCE_POLYGON_VERTEX_INCLUSION if inc
                              else FENCE_POLYGON_VERTEX_EXCLUSION, param1=float(len(pts)),
                              x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), mission_type=FENCE))
    for k, c in enumerate(fence_d.get("circles", []) or []):
        circ = _need(c, "circle", dict, f"geoFence.circles[{k}]", path)
        (lat, lon), r = circ["center"], float(circ["radius"])
        fence.append(Item(len(fence), FRAME_GLOBAL, FENCE_CIRCLE_INCLUSION if c.get("inclusion", True) is not False
                          else FENCE_CIRCLE_EXCLUSION, param1=r, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)),
                          mission_type=FENCE))
    rally = [Item(k, FRAME_GLOBAL_RELATIVE_ALT, RALLY_POINT, x=int(round(p[0] * 1e7)), y=int(round(p[1] * 1e7)),
                  z=float(p[2]), mission_type=RALLY) for k, p in enumerate(rally_d.get("points", []) or [])]
    return PlanData(items, fence, rally, (float(home_l[0]), float(home_l[1]), float(home_l[2])), warnings)
