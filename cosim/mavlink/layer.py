"""The mission layer: puts a real MAVLink link between the loop and a flying model.

`MavlinkMissionLayer` wraps a flight model and looks like one. `set_waypoints` turns the planner's
waypoints into mission items, uploads them with MAVSDK (ground-station side) over UDP on loopback to our
vehicle endpoint, starts the mission the first time, and only what the vehicle committed reaches the wrapped
model's navigator. Transfers are lockstep: the loop thread blocks in MAVSDK (wall clock) while the vehicle
thread answers, so no simulated time passes; for each, the loop thread and the layer's threads share one core
(`cosim.mavlink.affinity`). Each frame streams telemetry, MISSION_CURRENT and
MISSION_ITEM_REACHED, and commands from the configured ground stations (RTL, mode, set current, parameter
sets, a new mission from an external GCS on the live link; the vehicle refuses strangers) are applied between
frames on the loop thread. Mode changes are requests to the flight model's commander, which decides.

It records what the exports need in `log` (a `MissionLog`): every upload, what became active when, which
items were reached, the fence, rally and home, and the `.tlog` of every frame both ways.
"""

from __future__ import annotations

import dataclasses
import math
import queue
import time
from dataclasses import dataclass, field

from cosim.geo import PointConverter
from cosim.mavlink.affinity import SharedCore
from cosim.mavlink.gcs import GroundStation
from cosim.mavlink.tlog import TlogRecorder, past_epoch_s
from cosim.mavlink.vehicle import Telemetry, UdpVehicleLink, Vehicle, free_udp_port
from cosim.mission import (FENCE, FRAME_GLOBAL_RELATIVE_ALT_INT, MISSION, NAV_LOITER_TIME, NAV_LOITER_UNLIM,
                           NAV_WAYPOINT, POSITION_COMMANDS, RALLY, Item, NavMission, fence_items, items_to_waypoints,
                           rally_items, waypoints_to_items)

# Rates on simulated time: a GCS watching at real time sees 1 Hz position, and the per-frame cost stays small
TELEMETRY_FAST_PERIOD_S = 1.0  # position, attitude, HUD
TELEMETRY_SLOW_PERIOD_S = 5.0  # status, battery, home, MISSION_CURRENT
# the modes the vehicle reports for the model's (the commander's); every other is AUTO
_VEHICLE_MODES = {"TAKEOFF": "TAKEOFF", "RTL": "RTL", "LOITER": "LOITER"}
# A turn point this close to the last position item of the flown mission is left out: a replan just after a
# waypoint (the corner it would cut is shorter than the track's own wander).
TURN_POINT_MIN_M = 25.0


@dataclass
class Activation:
    t_s: float
    upload: int  # index into MissionLog.uploads
    start_seq: int  # the item the navigator started from
    east_m: float | None = None  # where the aircraft was when it took this mission (None: at the start)
    north_m: float | None = None
    alt_m: float | None = None  # its height above home then
    mode: str | None = None  # the mode it was in then (AUTO: it left a leg half flown; RTL: the mission waits)


@dataclass
class MissionLog:
    """What the mission layer did, for the exports."""

    frame: object  # LocalFrame
    home: tuple[float, float]
    home_alt_amsl_m: float
    cruise_speed_mps: float
    uploads: list[tuple[float, list[Item]]] = field(default_factory=list)  # (t_s, items) committed
    activations: list[Activation] = field(default_factory=list)
    reached: list[tuple[float, int, int]] = field(default_factory=list)  # (t_s, upload, seq)
    fence: list[Item] = field(default_factory=list)
    rally: list[Item] = field(default_factory=list)
    end_rtl: bool = False  # the flight ended returning home
    takeoff_flown: bool = False  # the flight began with a climb-out from the launch
    transfers: list = field(default_factory=list)  # UploadReport per transfer
    # (t_s, east_m, north_m, alt_m above home, mode) of each frame where the aircraft left AUTO (RTL, LOITER)
    departures: list[tuple] = field(default_factory=list)
    tlog: TlogRecorder | None = None

    def flown_items(self) -> list[Item]:
        """The items the aircraft executed across all replans, in order: of each activation, the items from
        where it started up to the last one reached (the current one for the last activation), ending
        with RTL if the flight ended returning home.

        Where the aircraft left a leg half flown (a replan in AUTO, or leaving AUTO for RTL or a ground
        station's LOITER, `departures`), the point where it turned away becomes a waypoint at the altitude it
        flew there (`turn_point`), and where it resumed a mission after such a departure, that point too:
        the exported mission flies the path that was flown instead of cutting the corner to the next
        mission's first item, or flying on to an item it never reached before turning home. A turn point
        within TURN_POINT_MIN_M of the last position item is left out (a replan just after a waypoint). A
        loiter cut short by a replan keeps the time actually loitered. An activation made while in RTL (a
        mission that waited in the vehicle and was never flown) contributes nothing."""
        out: list[Item] = []
        acts = [a for a in self.activations if a.mode != "RTL"]
        for k, act in enumerate(acts):
            items = self.uploads[act.upload][1]
            t_next = acts[k + 1].t_s if k + 1 < len(acts) else math.inf
            dep = next((d for d in self.departures if act.t_s <= d[0] < t_next), None)
            t_cut = dep[0] if dep is not None else t_next
            reached = [(t, s) for (t, u, s) in self.reached if u == act.upload and act.t_s <= t <= t_cut]
            last = max(s for _, s in reached) if reached else act.start_seq - 1
            if k == 0 and self.takeoff_flown:  # the climb-out was flown even if a replan came before its end
                tk = next((i for i in range(act.start_seq, len(items)) if items[i].command == 22), None)
                last = max(last, tk) if tk is not None else last
            nxt = next((i for i in range(max(last + 1, act.start_seq), len(items))
                        if items[i].command in POSITION_COMMANDS), None)
            for it in items[:act.start_seq]:  # settings that stay in force (speed) before the start
                if it.command == 178 and not any(o.command == 178 for o in out[-1:]):
                    out.append(it)
            if k > 0 and self._left_auto_before(acts[k - 1], act):
                self._add_turn(out, act.east_m, act.north_m, act.alt_m)  # resumed here on the way home
            flown = list(items[act.start_seq:last + 1])
            t_at = [t for t, s in reached if s == last]
            if flown and t_at and t_cut < math.inf:  # a loiter cut short keeps the time it lasted
                flown[-1] = _loiter_cut(flown[-1], t_cut - max(t_at))
            out.extend(flown)
            if nxt is None:
                continue
            between = items[last + 1:nxt]  # DO items run as the previous item completed
            if dep is not None:  # left AUTO on the way to items[nxt]: RTL, or a ground station's LOITER
                out.extend(between)
                self._add_turn(out, dep[1], dep[2], dep[3])
            elif k + 1 < len(acts):  # replanned on the way to items[nxt]
                turn = acts[k + 1]
                if turn.mode == "AUTO" and turn.east_m is not None:
                    out.extend(between)
                    self._add_turn(out, turn.east_m, turn.north_m, turn.alt_m)
            else:  # the flight ended on the way to items[nxt]
                out.extend(items[last + 1:nxt + 1])
        out = [it for it in out if it.command != 20]  # RTL only where it really happened (below)
        kept, speed = [], None
        for it in out:  # each upload restates the speed: keep only the changes
            if it.command == 178:
                if (it.param1, it.param2) == speed:
                    continue
                speed = (it.param1, it.param2)
            kept.append(it)
        out = kept
        if self.end_rtl:
            out.append(Item(0, 2, 20))
        return [Item(i, it.frame, it.command, 1 if i == 0 else 0, it.autocontinue, it.param1, it.param2,
                     it.param3, it.param4, it.x, it.y, it.z, it.mission_type) for i, it in enumerate(out)]

    def _left_auto_before(self, prev: Activation, act: Activation) -> bool:
        """Whether the aircraft turned home (RTL) between two activations, so `act` resumed somewhere else
        (after a LOITER it resumes on the circle at the point where it began to hold: no new corner)."""
        return any(prev.t_s <= d[0] < act.t_s and d[4] == "RTL" for d in self.departures)

    def _add_turn(self, out: list[Item], east_m: float | None, north_m: float | None, alt_m: float | None) -> None:
        """Append a turn point unless it is within TURN_POINT_MIN_M of the last position item of `out`."""
        if east_m is None or north_m is None:
            return
        for it in reversed(out):
            if it.command in POSITION_COMMANDS and (it.x or it.y):
                e, n = self.frame.to_local(it.x / 1e7, it.y / 1e7)
                if math.hypot(float(e) - east_m, float(n) - north_m) < TURN_POINT_MIN_M:
                    return
                break
        out.append(self.turn_point(east_m, north_m, alt_m))

    def turn_point(self, east_m: float, north_m: float, alt_m: float | None) -> Item:
        """A NAV_WAYPOINT where the aircraft turned, at the height above home it flew there (MAVLink's
        relative-altitude frame, whatever frame the leg's own items used)."""
        lat, lon = self.frame.to_latlon(east_m, north_m)
        z = round(float(alt_m), 1) if alt_m is not None else 0.0
        return Item(0, FRAME_GLOBAL_RELATIVE_ALT_INT, NAV_WAYPOINT, param4=float("nan"),
                    x=int(round(float(lat) * 1e7)), y=int(round(float(lon) * 1e7)), z=z)

    @property
    def first_mission(self) -> list[Item]:
        return self.uploads[0][1] if self.uploads else []


def _loiter_cut(item: Item, loitered_s: float) -> Item:
    """A loiter item as flown when a replan or a departure ended it after `loitered_s`: a timed loiter keeps
    the time it lasted (never more than its own), an unlimited one becomes a timed one; others unchanged."""
    if item.command == NAV_LOITER_TIME and loitered_s < item.param1:
        return dataclasses.replace(item, param1=round(max(loitered_s, 0.0), 1))
    if item.command == NAV_LOITER_UNLIM:
        return dataclasses.replace(item, command=NAV_LOITER_TIME, param1=round(max(loitered_s, 0.0), 1),
                                   param2=0.0, param4=0.0)
    return item


class Pacer:
    """Paces simulated time at `factor` x wall time (live link); factor <= 0 or None: as fast as possible."""

    def __init__(self, factor: float | None):
        self.factor = factor
        self._wall0: float | None = None
        self._sim0 = 0.0

    def wait_until(self, sim_t_s: float) -> None:
        if not self.factor or self.factor <= 0:
            return
        now = time.perf_counter()
        if self._wall0 is None:
            self._wall0, self._sim0 = now, sim_t_s
            return
        due = self._wall0 + (sim_t_s - self._sim0) / self.factor
        if due > now:
            time.sleep(due - now)


class MavlinkMissionLayer:
    def __init__(self, model, frame, home: tuple[float, float] = (0.0, 0.0), *, altitude_m: float | None = None,
                 airspeed_mps: float | None = None, area_half_size_m: float | None = None,
                 home_alt_amsl_m: float = 0.0, start_time=None, live: list[str] | str | None = None,
                 takeoff: bool | None = None, connect_timeout_s: float = 10.0, drop=None,
                 mavlink_key: bytes | None = None, share_core: bool | None = None):
        """`share_core`: hold the simulation thread and the layer's threads on one core during each lockstep
        transfer (`cosim.mavlink.affinity`; None: `affinity.SHARE_CORE`, on)."""
        self.model = model
        self.geo = frame
        self.home = (float(home[0]), float(home[1]))
        self.altitude_m = float(altitude_m if altitude_m is not None else getattr(model, "altitude_m", 100.0))
        self.airspeed_mps = airspeed_mps if airspeed_mps is not None else getattr(model, "airspeed_mps", None)
        self.area_half_size_m = area_half_size_m
        self.takeoff = (getattr(model, "mode", "") == "TAKEOFF") if takeoff is None else takeoff
        lat, lon = frame.to_latlon(*self.home)
        self.home_alt_amsl_m = home_alt_amsl_m
        self.tlog = TlogRecorder(past_epoch_s(start_time))
        self.log = MissionLog(frame, self.home, home_alt_amsl_m, float(self.airspeed_mps or 0.0), tlog=self.tlog)
        self.log.takeoff_flown = getattr(model, "mode", "") == "TAKEOFF"
        self._events: queue.SimpleQueue = queue.SimpleQueue()
        ap = getattr(model, "autopilot", None)
        # commits carry whether they are our own (the mission layer's GCS) or an external ground station's
        self.vehicle = Vehicle(on_commit=lambda t, items: self._events.put(("commit", t, items,
                                                                            self.vehicle.commit_is_internal)),
                               signing_key=mavlink_key,
                               on_command=lambda name, arg: self._events.put(("command", name, arg)),
                               on_param=lambda name, value: self._events.put(("param", name, value)),
                               record=self.tlog.record, record_later=self.tlog.record_later, drop=drop,
                               params=ap.params if ap is not None else None, mode_owner=ap is not None)
        self.vehicle.home = (float(lat), float(lon), home_alt_amsl_m)
        self.core = SharedCore(share_core)  # before the layer's threads start: it finds them as the new ones
        port = free_udp_port()
        live = [live] if isinstance(live, str) else list(live or [])
        # the streams go to the live links only (the tlog records them all the same): see vehicle.TELEMETRY
        self.link = UdpVehicleLink(self.vehicle, [f"udpout:127.0.0.1:{port}", *live],
                                   telemetry_to=list(range(1, 1 + len(live))))
        try:
            self.gcs = GroundStation(f"udpin://127.0.0.1:{port}", connect_timeout_s=connect_timeout_s,
                                     on_listening=self.link.start)
        except Exception:
            self.link.close()
            raise
        self.core.adopt_new_threads()
        self._nav: NavMission | None = None
        self._nav_upload = -1
        self._wp_index = 0
        self._started = False
        self._next_slow_s = -math.inf
        self._next_fast_s = -math.inf
        self._last_frame = None
        self._closed = False
        self.transfer_wall_s = 0.0
        self._latlon = PointConverter(frame)  # telemetry positions: mm from pyproj's, at a fortieth of the cost
        self._send_telemetry(model.frame())

    # -- the flight-model API (delegated) ------------------------------------------------------------------
    def __getattr__(self, name):
        # only called for what this class does not define: time_left_s, exhausted, waypoints_left, mode,
        # end_reason, failure, battery, energy_left_wh, autopilot, ...
        if name == "model":
            raise AttributeError(name)
        return getattr(self.model, name)

    def frame(self, *args, **kwargs):
        return self.model.frame(*args, **kwargs)

    def set_waypoints(self, waypoints) -> None:
        """Upload the waypoints as a mission (lockstep) and let the vehicle hand it to the navigator."""
        items = waypoints_to_items(list(waypoints), self.geo, self.altitude_m, self.airspeed_mps,
                                   takeoff=self.takeoff and not self._started, rtl=True)
        self.upload_items(items)

    def upload_items(self, items, fence=None, rally=None) -> None:
        """Upload ready-made mission items (a rehearsed .plan) as they are, lockstep; the first upload also
        sends the fence (given, else the scenario area if known) and rally points (given, else home) and
        starts the mission."""
        t0 = time.perf_counter()
        self._drain()
        if not self._started:
            if fence:
                self.log.fence = list(fence)
            elif self.area_half_size_m:
                self.log.fence = fence_items(self.geo, self.area_half_size_m, self.home)
            self.log.rally = list(rally) if rally else rally_items(self.geo, self.home, self.altitude_m)
        items = list(items)
        with self.core.transfer():  # the MAVSDK calls only
            if not self._started:
                if self.log.fence:
                    self.log.transfers.append(self.gcs.upload(self.log.fence, FENCE))
                self.log.transfers.append(self.gcs.upload(self.log.rally, RALLY))
            self.log.transfers.append(self.gcs.upload(items, MISSION))
            if not self._started:
                self.gcs.start()
                self._started = True
        self.transfer_wall_s += time.perf_counter() - t0
        self._drain()

    def step(self):
        self._drain()
        f = self.model.step()
        if f is not None:
            self.on_frame(f)
        else:
            self._end_check()
        return f

    # -- vehicle -> model ----------------------------------------------------------------------------------
    def _t_now(self) -> float:
        return self._last_frame.t_s if self._last_frame is not None else 0.0

    def _drain(self) -> None:
        if self._events.empty():
            return  # the common case, every frame: no exception raised and caught
        while True:
            try:
                ev = self._events.get_nowait()
            except queue.Empty:
                return
            if ev[0] == "commit":
                _, mtype, items, ours = ev
                if mtype == MISSION and (items or ours):
                    self.log.uploads.append((self._t_now(), items))
                    self._activate(len(self.log.uploads) - 1, 0)
                elif mtype == MISSION and getattr(self.model, "mode", None) != "RTL":
                    # a ground station cleared the mission: circle where it is; the exports keep the uploads
                    self.model.set_waypoints([])
            elif ev[0] == "param":
                reason = self.vehicle.apply_param(ev[1], ev[2])  # on the loop thread, between frames
                if reason is not None:
                    self.vehicle.statustext(reason)
            else:
                self._command(ev[1], ev[2])

    def _activate(self, upload: int, start_seq: int) -> None:
        items = self.log.uploads[upload][1]
        nav = items_to_waypoints(items, self.geo, start=start_seq, home=self.home,
                                 home_alt_amsl_m=self.home_alt_amsl_m, airspeed_mps=self.airspeed_mps)
        self._nav, self._nav_upload, self._wp_index = nav, upload, 0
        f = self._last_frame
        where = (None, None, None) if f is None else (f.east_m, f.north_m, f.alt_m)
        self.log.activations.append(Activation(self._t_now(), upload, start_seq, *where,
                                               getattr(self.model, "mode", None)))
        if getattr(self.model, "mode", None) == "RTL":
            return  # the failsafe (or a GCS RTL) owns the aircraft; the mission waits in the vehicle
        self.model.set_waypoints(nav.waypoints)
        if nav.seq_of_waypoint:
            self.vehicle.set_current(nav.seq_of_waypoint[0])

    def _command(self, name: str, arg) -> None:
        """A ground station's command, applied on the loop thread: mode changes are requests to the commander."""
        model = self.model
        if name == "mode" and arg in ("RTL", "LOITER", "AUTO"):
            granted = self._request(arg, "gcs")
            if granted and arg == "AUTO" and self.log.uploads and self._nav is not None:
                self._activate(len(self.log.uploads) - 1, self.vehicle.current)
            self.vehicle.mode_answered(arg, granted)  # the ground station's COMMAND_ACK says what was decided
        elif name in ("mission_start", "set_current"):
            if self.log.uploads and (getattr(model, "mode", None) != "RTL" or self._request("AUTO", "gcs")):
                self._activate(len(self.log.uploads) - 1, int(arg))

    def _request(self, mode: str, source: str, reason: str | None = None) -> bool:
        """Ask the commander for a mode; the vehicle reports what it decided, and why when it refused."""
        request = getattr(self.model, "request_mode", None)
        if request is None:
            return False
        ok = request(mode, source, reason)
        if not ok:
            last = self.model.autopilot.commander.requests[-1]
            self.vehicle.statustext(f"{mode} refused: {last.reason}")
        self.vehicle.set_mode(self._mode_name())
        return ok

    def request_rtl(self, source: str = "mission", reason: str | None = None) -> bool:
        """RTL on behalf of the mission (its RTL item) or rehearsal, through the commander."""
        return self._request("RTL", source, reason)

    def _mode_name(self) -> str:
        return _VEHICLE_MODES.get(getattr(self.model, "mode", "AUTO"), "AUTO")

    # -- model -> vehicle ----------------------------------------------------------------------------------
    def on_frame(self, f) -> None:
        self.tlog.t_s = f.t_s
        before = self._last_frame.mode if self._last_frame is not None else None
        if before == "AUTO" and f.mode in ("RTL", "LOITER"):
            self.log.departures.append((f.t_s, f.east_m, f.north_m, f.alt_m, f.mode))  # where it left the mission
        self._last_frame = f
        nav = self._nav
        for _ in range(int(f.reached)):
            if nav is None or self._wp_index >= len(nav.seq_of_waypoint):
                break
            seq = nav.seq_of_waypoint[self._wp_index]
            self.vehicle.item_reached(seq)
            self.log.reached.append((f.t_s, self._nav_upload, seq))
            self._wp_index += 1
            if self._wp_index < len(nav.seq_of_waypoint):
                self.vehicle.set_current(nav.seq_of_waypoint[self._wp_index])
            else:
                items = self.log.uploads[self._nav_upload][1]
                self.vehicle.set_current(min(seq + 1, len(items) - 1) if nav.ends_with_rtl else len(items))
        self.vehicle.set_mode(_VEHICLE_MODES.get(f.mode, "AUTO"))  # the frame's is the model's mode now
        if f.t_s >= self._next_fast_s:
            self._next_fast_s = f.t_s + TELEMETRY_FAST_PERIOD_S
            self._send_telemetry(f)

    def _send_telemetry(self, f) -> None:
        pos = getattr(self.model, "latlon", None)  # a flying model's own position (JSBSim's), else the frame's
        lat, lon = pos() if pos is not None else (math.nan, math.nan)
        if not (math.isfinite(lat) and math.isfinite(lon)):
            lat, lon = self._latlon.to_latlon(f.east_m, f.north_m)
        course = f.heading_rad if f.course_rad is None else f.course_rad  # the ground velocity, not the nose
        ve = f.groundspeed_mps * math.sin(course)
        vn = f.groundspeed_mps * math.cos(course)
        bat = getattr(self.model, "battery", None)
        cap = getattr(bat, "energy_wh", None)
        pct = -1
        used = 0.0
        if f.energy_left_wh is not None and cap:
            pct = max(0, min(100, int(round(100.0 * f.energy_left_wh / cap))))
            used = cap - f.energy_left_wh
        slow = f.t_s >= self._next_slow_s
        if slow:
            self._next_slow_s = f.t_s + TELEMETRY_SLOW_PERIOD_S
        tel = Telemetry(f.t_s, float(lat), float(lon), self.home_alt_amsl_m + f.alt_m, f.alt_m, vn, ve, 0.0,
                        f.roll_rad, f.pitch_rad, f.heading_rad, f.airspeed_mps, f.groundspeed_mps, 0, pct,
                        float(getattr(bat, "voltage_v", 0.0) or 0.0), used)
        self.vehicle.send_telemetry(tel, slow=slow)

    def _end_check(self) -> None:
        if getattr(self.model, "exhausted", False):
            reason = getattr(self.model, "end_reason", None) or ""
            self.log.end_rtl = "returned home" in reason

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._end_check()
        self.core.release()
        try:
            self.gcs.close()
        finally:
            self.link.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
