"""The ground-station side: a MAVSDK 4 (`MissionRaw`) client that uploads, downloads, clears and starts
missions on the vehicle over a real MAVLink connection.

All calls block on the wall clock while MAVSDK runs the transfer; the caller's simulated clock stands still
meanwhile (the lockstep contract), and the vehicle must be pumped by its own thread (`UdpVehicleLink`).
No MAVSDK subscription is held: a callback would run on MAVSDK's thread and take the GIL from the
simulation for every message it reports.

A lost final MISSION_ACK makes MAVSDK report TIMEOUT although the vehicle committed the mission; `upload`
then downloads and compares instead of blindly uploading again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from cosim.mission import FENCE, MISSION, RALLY, Item


class GcsError(RuntimeError):
    pass


@dataclass
class UploadReport:
    mission_type: int
    items: int
    attempts: int
    wall_s: float
    verified_by_download: bool = False


def to_mavsdk(item: Item):
    from mavsdk.plugins.mission_raw import MissionItem

    return MissionItem(item.seq, item.frame, item.command, item.current, item.autocontinue, item.param1, item.param2,
                       item.param3, item.param4, int(item.x), int(item.y), float(item.z), item.mission_type)


def from_mavsdk(mi) -> Item:
    return Item(int(mi.seq), int(mi.frame), int(mi.command), int(mi.current), int(mi.autocontinue), float(mi.param1),
                float(mi.param2), float(mi.param3), float(mi.param4), int(mi.x), int(mi.y), float(mi.z),
                int(mi.mission_type))


def same_items(a, b) -> bool:
    """Equal as MAVLink carries them (the `current` flag is the vehicle's business, not the mission's)."""
    return len(a) == len(b) and all(x.key() == y.key() for x, y in zip(a, b))


class GroundStation:
    def __init__(self, url: str = "udpin://127.0.0.1:14540", connect_timeout_s: float = 10.0,
                 attempts: int = 3, quiet: bool = True, on_listening=None):
        """Connect and wait for an autopilot's heartbeat. `on_listening()` runs once the connection is bound,
        before the wait: start a local vehicle's link there, so its first heartbeat (sent the moment its
        thread starts, then once a second) reaches a ground station that is already listening."""
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mission_raw import MissionRaw

        if quiet:
            _quiet_mavsdk()
        self.url = url
        self.attempts = attempts
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            self.mavsdk.add_any_connection(url)
            if on_listening is not None:
                on_listening()
            self.system = self.mavsdk.first_autopilot(connect_timeout_s)
        except BaseException:
            self.mavsdk.destroy()
            raise
        if self.system is None:
            self.mavsdk.destroy()
            raise GcsError(f"no autopilot heartbeat on {url} within {connect_timeout_s} s")
        self.mission = MissionRaw(self.system)
        # No mission-progress subscription: nothing reads it, and its callbacks would take the GIL from
        # MAVSDK's thread on every MISSION_CURRENT (thousands per simulated hour).
        self.reports: list[UploadReport] = []

    # -- transfers -------------------------------------------------------------------------------------------
    def _upload_call(self, mtype: int):
        return {MISSION: self.mission.upload_mission, FENCE: self.mission.upload_geofence,
                RALLY: self.mission.upload_rally_points}[mtype]

    def download(self, mission_type: int = MISSION) -> list[Item]:
        from mavsdk.plugins.mission_raw import MissionRawError

        call = {MISSION: self.mission.download_mission, FENCE: self.mission.download_geofence,
                RALLY: self.mission.download_rallypoints}[mission_type]
        last = None
        for _ in range(self.attempts):
            try:
                return [from_mavsdk(m) for m in (call() or [])]
            except MissionRawError as e:
                if e.result.name == "NO_MISSION_AVAILABLE":
                    return []
                last = e
        raise GcsError(f"download of mission type {mission_type} failed: {last}")

    def upload(self, items: list[Item], mission_type: int = MISSION) -> UploadReport:
        """Upload and make sure the vehicle holds exactly `items`; on TIMEOUT (a lost final ACK looks the
        same as a failed transfer) download and compare before trying again."""
        from mavsdk.plugins.mission_raw import MissionRawError

        t0 = time.perf_counter()
        wire = [to_mavsdk(it) for it in items]
        last = None
        for attempt in range(1, self.attempts + 1):
            try:
                self._upload_call(mission_type)(wire)
                rep = UploadReport(mission_type, len(items), attempt, time.perf_counter() - t0)
                self.reports.append(rep)
                return rep
            except MissionRawError as e:
                last = e
                if e.result.name in ("TIMEOUT", "TRANSFER_CANCELLED", "PROTOCOL_ERROR", "BUSY", "ERROR"):
                    try:
                        held = self.download(mission_type)
                    except GcsError:
                        held = None
                    if held is not None and same_items(held, items):
                        rep = UploadReport(mission_type, len(items), attempt, time.perf_counter() - t0, True)
                        self.reports.append(rep)
                        return rep
                    continue
                break
        raise GcsError(f"upload of {len(items)} items (mission type {mission_type}) failed: {last}")

    def clear(self) -> None:
        self.mission.clear_mission()

    def start(self) -> None:
        self.mission.start_mission()

    def set_current(self, seq: int) -> None:
        self.mission.set_current_mission_item(seq)

    def close(self) -> None:
        if self.mavsdk is not None:  # closing twice is harmless
            self.mavsdk.destroy()
            self.mavsdk = None


_QUIET = False


def _quiet_mavsdk() -> None:
    """MAVSDK logs every retry to stdout; keep warnings and errors only (once per process)."""
    global _QUIET
    if _QUIET:
        return
    try:
        from mavsdk import LogLevel, log_subscribe

        log_subscribe(lambda level, msg, f, line: int(level) < int(LogLevel.WARN))
        _QUIET = True
    except Exception:  # noqa: BLE001 - logging is cosmetic
        pass
