"""The vehicle side of MAVLink: a fixed-wing autopilot endpoint that ground stations talk to.

`Vehicle` is the protocol engine and does no I/O: feed it received bytes (`receive`) and call `tick()`
now and then (heartbeat, MISSION_CURRENT, transfer timeouts, all on the wall clock); it hands every
outgoing frame to `send(buf, addr)`. It owns the committed mission, fence and rally lists, the upload and
download transfer state per (partner system, partner component, mission type), the current item, the mode,
arming, parameters and the telemetry it streams. It knows nothing about the simulation loop: what matters
to the aircraft leaves through two callbacks, `on_commit(mission_type, items)` and `on_command(name, arg)`,
which are called with the vehicle lock held and must only queue work.

Who may change what, as ArduPilot does with SYSID_MYGCS / SYSID_ENFORCE: mission writes and clears, mode
changes, commands and parameter sets are taken only from the configured ground-station system ids
(`gcs_sysids`, default 255: QGroundControl and MAVProxy) and from the mission layer's own MAVSDK ground
station (system id 245) on its own link; anyone may read telemetry, the mission lists and the parameters. A
stranger's write is refused (MISSION_ACK / COMMAND_ACK DENIED, or ignored) and counted in `stats["refused"]`.
With a `signing_key` (MAVLink 2 message signing, pymavlink's implementation) every link but the mission
layer's own signs what the vehicle sends and accepts unsigned or badly signed messages only if they read.
Commands whose parameters that matter are NaN or infinite are answered DENIED.

`UdpVehicleLink` runs a `Vehicle` on a thread over UDP sockets (`udpout:HOST:PORT` sends to a listening
ground station, `udpin:HOST:PORT` binds and answers whoever writes), so the vehicle keeps heartbeating
and answering while the caller is blocked in a MAVSDK call.
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Callable, NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from cosim.autopilot.params import ParamTable, static_table
from cosim.mavlink.wire import StreamPacker, max_frame_bytes, with_seq
from cosim.mission import (COMMANDS_BY_TYPE, FENCE, GLOBAL_FRAMES, MISSION, POSITION_COMMANDS, RALLY, Item,
                           FRAME_MISSION)

M = mavlink
MISSION_TYPES = (MISSION, FENCE, RALLY)
MAX_ITEMS = 5000  # per list; a count above this is answered NO_SPACE
ITEM_TIMEOUT_S = 0.25  # re-request the expected item after this much silence (mavlink.io: 250 ms per item)
RETRIES = 5  # then cancel with OPERATION_CANCELLED
HEARTBEAT_PERIOD_S = 1.0
MISSION_CURRENT_PERIOD_S = 1.0

# Custom modes use ArduPlane's numbering, which MAVProxy and QGC know for fixed wings; ours is a subset.
CUSTOM_MODES = {"MANUAL": 0, "CIRCLE": 1, "AUTO": 10, "RTL": 11, "LOITER": 12, "GUIDED": 15, "TAKEOFF": 13}
MODE_OF_CUSTOM = {v: k for k, v in CUSTOM_MODES.items()}
# PX4 encodes main/sub mode in custom_mode bytes 2 and 3; MAVSDK sends these to any autopilot.
PX4_MODES = {(4, 4): "AUTO", (4, 5): "RTL", (4, 3): "LOITER", (4, 2): "TAKEOFF", (4, 6): "LAND"}

# The parameters of a vehicle with no autopilot behind it (protocol tests): the autopilot's defaults. A vehicle
# in a run serves the autopilot's own table instead (cosim.autopilot.Autopilot.params), bound to the values
# the aircraft flies with, so a ground station reads the truth and a PARAM_SET changes the flight.
DEFAULT_PARAMS = {
    "NAV_ACC_RAD": 90.0,  # waypoint acceptance radius, m (ArduPlane WP_RADIUS)
    "NAV_LOITER_RAD": 80.0,  # loiter radius, m
    "FW_AIRSPD_TRIM": 18.0,  # cruise airspeed, m/s
    "FW_R_LIM": 40.0,  # bank limit, deg
    "FW_L1_PERIOD": 15.0,  # L1 period, s
    "RTL_RETURN_ALT": 100.0,  # m above home
    "BAT_CRIT_THR": 0.20,  # reserve fraction kept for the return
    "GF_ACTION": 3.0,  # geofence breach action: 3 = return
}

# Ground stations (ArduPilot's SYSID_MYGCS default; QGroundControl and MAVProxy use 255), and the system id
# MAVSDK gives a ground-station configuration: the mission layer's own GCS, trusted on its own link only.
GCS_SYSIDS = (255,)
INTERNAL_SYSID = 245

# What changes the vehicle; everything else (heartbeats, mission downloads, parameter reads) anyone may send.
WRITE_MESSAGES = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CLEAR_ALL",
                            "MISSION_SET_CURRENT", "SET_MODE", "COMMAND_LONG", "COMMAND_INT", "PARAM_SET"})
# Commands that only ask for a message back: reads.
READ_COMMANDS = frozenset({M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                           M.MAV_CMD_GET_HOME_POSITION})
# The parameters each command acts on (0-based); NaN or infinity in one of them is answered DENIED. Others are
# "reserved" and may be NaN (MAVSDK fills unused parameters with NaN).
USED_PARAMS = {M.MAV_CMD_COMPONENT_ARM_DISARM: (0,), M.MAV_CMD_MISSION_START: (0, 1),
               M.MAV_CMD_DO_SET_MODE: (0, 1, 2), M.MAV_CMD_DO_SET_MISSION_CURRENT: (0,),
               M.MAV_CMD_REQUEST_MESSAGE: (0,)}
_READ_IDS = frozenset(getattr(M, f"MAVLINK_MSG_ID_{name}") for name in (
    "HEARTBEAT", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK",
    "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "RADIO_STATUS"))


def load_signing_key(path) -> bytes:
    """The 32-byte MAVLink 2 signing key in file `path`: 32 raw bytes, 64 hex digits, or a passphrase
    whose SHA-256 is the key (what MAVProxy's `signing setup PASSPHRASE` uses). ValueError if empty."""
    import hashlib
    from pathlib import Path

    raw = Path(path).read_bytes()
    if len(raw) == 32:
        return raw
    text = raw.decode("utf-8", "replace").strip()
    if not text:
        raise ValueError(f"{path}: empty key file; give 32 bytes, 64 hex digits or a passphrase")
    if len(text) == 64 and all(c in "0123456789abcdefABCDEF" for c in text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode("utf-8")).digest()


def _signing_timestamp() -> int:
    """MAVLink 2 signing time: 10 us units since 2015-01-01 00:00 UTC."""
    return int((time.time() - 1420070400) * 1e5)


CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)


class Telemetry(NamedTuple):
    """The aircraft's state as the vehicle reports it (lat/lon here because this is an edge). Immutable: the
    tlog may pack a frame's streams after the frame (`Vehicle.send_telemetry`)."""

    t_s: float = 0.0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_amsl_m: float = 0.0
    rel_alt_m: float = 0.0
    vel_n_mps: float = 0.0
    vel_e_mps: float = 0.0
    vel_d_mps: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    airspeed_mps: float = 0.0
    groundspeed_mps: float = 0.0
    throttle_pct: int = 0
    battery_pct: int = -1
    voltage_v: float = 0.0
    energy_used_wh: float = 0.0


@dataclass
class _Upload:
    count: int
    items: list
    expected: int
    last_s: float
    addr: object
    retries: int = 0


def _finite(*vals) -> bool:
    return all(math.isfinite(v) for v in vals)


_STREAMS_FAST = (M.MAVLink_global_position_int_message, M.MAVLink_attitude_message, M.MAVLink_vfr_hud_message)
_STREAMS_SLOW = _STREAMS_FAST + (M.MAVLink_sys_status_message, M.MAVLink_battery_status_message,
                                 M.MAVLink_home_position_message, M.MAVLink_mission_current_message)
# the longest each stream frame can be: what the tlog reserves for a frame it packs later
_STREAM_SIZES = {streams: [max_frame_bytes(c) for c in streams] for streams in (_STREAMS_FAST, _STREAMS_SLOW)}
_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_GPS
            | M.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE)


def _telemetry_messages(tel: Telemetry, slow: tuple | None) -> list[tuple]:
    """The stream messages of one telemetry frame as (class, constructor arguments), in `_STREAMS_FAST`
    order, then (`slow`: the home and MISSION_CURRENT fields of the moment) `_STREAMS_SLOW`'s."""
    t_ms = int(tel.t_s * 1000) & 0xFFFFFFFF
    hdg = int(round(math.degrees(tel.yaw_rad) % 360 * 100)) % 36000
    out = [
        (M.MAVLink_global_position_int_message,
         (t_ms, int(round(tel.lat_deg * 1e7)), int(round(tel.lon_deg * 1e7)), int(round(tel.alt_amsl_m * 1000)),
          int(round(tel.rel_alt_m * 1000)), _i16(tel.vel_n_mps * 100), _i16(tel.vel_e_mps * 100),
          _i16(tel.vel_d_mps * 100), hdg)),
        (M.MAVLink_attitude_message, (t_ms, tel.roll_rad, tel.pitch_rad, _wrap_pi(tel.yaw_rad), 0.0, 0.0, 0.0)),
        (M.MAVLink_vfr_hud_message, (tel.airspeed_mps, tel.groundspeed_mps, hdg // 100,
                                     max(0, min(100, tel.throttle_pct)), tel.alt_amsl_m, -tel.vel_d_mps)),
    ]
    if slow is not None:
        home, mission_current = slow
        volts = int(tel.voltage_v * 1000) & 0xFFFF
        out += [
            (M.MAVLink_sys_status_message, (_SENSORS, _SENSORS, _SENSORS, 0, volts, -1, tel.battery_pct, 0, 0, 0,
                                            0, 0, 0)),
            (M.MAVLink_battery_status_message, (0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767,
                                                [volts] + [65535] * 9, -1, -1,
                                                int(tel.energy_used_wh * 36) & 0x7FFFFFFF, tel.battery_pct)),
            (M.MAVLink_home_position_message, home),
            # the periodic MISSION_CURRENT is a stream too (a change of the current item goes to every peer at
            # once, from set_current); the mission layer's own GCS needs neither
            (M.MAVLink_mission_current_message, mission_current),
        ]
    return out


# The address the telemetry streams go to: every peer unless the link routes them (UdpVehicleLink's
# `telemetry_to`). The mission layer's own MAVSDK ground station subscribes to none of them, so sending them
# there only costs CPU on both sides; an external ground station gets them all.
TELEMETRY = "telemetry"


class Vehicle:
    def __init__(self, send: Callable[[bytes, object], None] | None = None, *, sysid: int = 1, compid: int = 1,
                 clock: Callable[[], float] = time.monotonic, on_commit=None, on_command=None, on_param=None,
                 record: Callable[[int, bytes], None] | None = None,
                 record_later: Callable[[int, list[int], Callable[[], list[bytes]]], None] | None = None,
                 drop: Callable[[str, object], bool] | None = None,
                 params: ParamTable | dict | None = None, item_timeout_s: float = ITEM_TIMEOUT_S,
                 retries: int = RETRIES, mode_owner: bool = False, gcs_sysids=GCS_SYSIDS,
                 internal_sysid: int | None = INTERNAL_SYSID, signing_key: bytes | None = None):
        self.send = send or (lambda buf, addr: None)
        self.sysid, self.compid = sysid, compid
        self.gcs_sysids = frozenset(int(s) for s in gcs_sysids)
        self.internal_sysid = internal_sysid
        # Whether a peer address is the mission layer's own link (UdpVehicleLink sets it; without a
        # transport every address is).
        self.is_internal_addr: Callable[[object], bool] = lambda addr: True
        self.signing_key = signing_key
        self._stream_timestamps: dict = {}  # (link id, system, component) -> last signed timestamp seen
        self._signer = None
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError("a MAVLink 2 signing key is 32 bytes")
            self._signer = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
            self._signer.signing.secret_key = bytes(signing_key)
            self._signer.signing.sign_outgoing = True
            self._signer.signing.timestamp = _signing_timestamp()
        self.clock = clock
        self.on_commit = on_commit or (lambda mtype, items: None)
        self.on_command = on_command or (lambda name, arg: None)
        # on_param(name, value): a PARAM_SET the table accepted; the owner applies it on its own thread (the
        # vehicle answers the new value at once). Default: applied here (a table with nothing behind it).
        self.on_param = on_param or (lambda name, value: self.apply_param(name, value))
        self.record = record  # record(direction 0 in / 1 out, frame bytes)
        # record_later(direction, longest frame sizes, make frames): record frames packed later (the tlog's)
        self.record_later = record_later
        # whether a peer takes the telemetry streams (UdpVehicleLink: a live link); if not, they go only to
        # `record`, or to `record_later` when given
        self.streams_to_peers = True
        self.drop = drop  # drop(direction "in"/"out", msg) -> True to lose the message (tests, link models)
        self.item_timeout_s, self.retries = item_timeout_s, retries
        self.lock = threading.RLock()
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._packer = StreamPacker(self.mav)
        self._parsers: dict = {}
        self.lists: dict[int, list[Item]] = {t: [] for t in MISSION_TYPES}
        self.current = 0
        self.mode = "AUTO"
        # mode_owner: a commander behind the vehicle decides mode requests (on_command "mode") and reports the
        # mode it chose through set_mode; without one the vehicle takes the requested mode itself
        self.mode_owner = mode_owner
        self._mode_acks: list[tuple] = []  # (mode, command, sysid, compid, addr) waiting for the commander
        self.armed = True  # the simulation launches armed; a GCS may disarm on paper only
        if params is None or isinstance(params, dict):
            params = static_table(DEFAULT_PARAMS if params is None else params)
        self.params: ParamTable = params
        self._pending_params: dict[str, float] = {}  # accepted, not yet applied by the owner
        self._statustext_id = 0
        self.telemetry = Telemetry()
        self.home = (0.0, 0.0, 0.0)  # lat, lon, alt AMSL
        self._uploads: dict[tuple, _Upload] = {}
        self._done: dict[tuple, tuple[int, object]] = {}  # last committed upload per key: (count, addr)
        self._downloads: dict[tuple, list[Item]] = {}
        self._next_hb_s = 0.0
        self._next_mc_s = 0.0
        self._origin: tuple[int, object] = (internal_sysid, None)  # sender of the message being handled
        self.stats = {"rx": 0, "tx": 0, "bad": 0, "commits": 0, "reacks": 0, "rerequests": 0, "cancels": 0,
                      "refused": 0}

    # -- I/O ---------------------------------------------------------------------------------------------
    def _send(self, msg, addr=None) -> None:
        if self.drop is not None and self.drop("out", msg):
            return
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256  # pack() does not count; MAVLink.send would
        self._out(buf, addr, msg)

    def _stream(self, cls, addr, *args) -> None:
        """Send a stream message given as its constructor's arguments, packed without a message object
        (`wire.StreamPacker`: the same bytes), unless a link model or a signing key needs the object."""
        if self.drop is not None or self._signer is not None:
            self._send(cls(*args), addr)
            return
        self._out(self._packer.pack(cls, *args), addr, None)

    def _out(self, buf: bytes, addr, msg) -> None:
        self.stats["tx"] += 1
        if self.record is not None:
            self.record(1, buf)
        if self._signer is None:
            self.send(buf, addr)
        else:  # the same message signed, for the links that leave the machine
            signed = bytes(msg.pack(self._signer))
            self._signer.seq = (self._signer.seq + 1) % 256
            self.send(buf, addr, signed=signed)

    def receive(self, data: bytes, addr=None) -> None:
        """Parse and handle received bytes; nothing in them can raise out of here or corrupt the lists."""
        with self.lock:
            parser = self._parsers.get(addr)
            if parser is None:
                if len(self._parsers) > 64:  # forget parsers of old peers rather than grow without end
                    self._parsers.clear()
                parser = M.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
                parser.robust_parsing = True
                if self.signing_key is not None and not self.is_internal_addr(addr):
                    parser.signing.secret_key = bytes(self.signing_key)
                    parser.signing.timestamp = _signing_timestamp()  # replays older than a minute fail
                    # one replay record for all peers: a captured frame sent again from another port fails too
                    parser.signing.stream_timestamps = self._stream_timestamps
                    parser.signing.allow_unsigned_callback = lambda mav, msg_id: msg_id in _READ_IDS
                self._parsers[addr] = parser
            try:
                msgs = parser.parse_buffer(bytes(data)) or []
            except Exception:  # noqa: BLE001 - a parser failure is a bad packet, never a crash
                self._parsers.pop(addr, None)
                self.stats["bad"] += 1
                return
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    self.stats["bad"] += 1
                    continue
                if self.drop is not None and self.drop("in", msg):
                    continue
                self.stats["rx"] += 1
                if self.record is not None:
                    self.record(0, bytes(msg.get_msgbuf()))
                try:
                    self._handle(msg, addr)
                except Exception:  # noqa: BLE001 - a message we cannot act on is ignored, the rest goes on
                    self.stats["bad"] += 1

    def tick(self) -> None:
        """Wall-clock duties: heartbeat, MISSION_CURRENT, upload timeouts."""
        with self.lock:
            now = self.clock()
            if now >= self._next_hb_s:
                self._next_hb_s = now + HEARTBEAT_PERIOD_S
                self._send(self.heartbeat_msg())
            if now >= self._next_mc_s:
                self._next_mc_s = now + MISSION_CURRENT_PERIOD_S
                self._send(self.mission_current_msg())
            for key, up in list(self._uploads.items()):
                if now < up.last_s + self.item_timeout_s:  # the deadline next_due_s gives, to the last bit
                    continue
                if up.retries >= self.retries:
                    del self._uploads[key]
                    self.stats["cancels"] += 1
                    self._send(M.MAVLink_mission_ack_message(key[0], key[1], M.MAV_MISSION_OPERATION_CANCELLED,
                                                             key[2]), up.addr)
                    continue
                up.retries += 1
                up.last_s = now
                self.stats["rerequests"] += 1
                self._request(key, up)

    def next_due_s(self) -> float:
        """The clock time of the next wall-clock duty `tick` has (heartbeat, MISSION_CURRENT, an upload's
        item timeout): a transport that sleeps until then, or until a datagram, misses none of them."""
        with self.lock:
            due = min(self._next_hb_s, self._next_mc_s)
            for up in self._uploads.values():
                due = min(due, up.last_s + self.item_timeout_s)
            return due

    # -- outgoing messages ---------------------------------------------------------------------------------
    def heartbeat_msg(self):
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.mode in ("AUTO", "RTL", "LOITER", "TAKEOFF", "GUIDED"):
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_GENERIC, base,
                                           CUSTOM_MODES.get(self.mode, 10), status, 3)

    def _mission_current_fields(self) -> tuple:
        n = len(self.lists[MISSION])
        state = M.MISSION_STATE_NO_MISSION if n == 0 else (
            M.MISSION_STATE_ACTIVE if self.mode == "AUTO" and self.current < n else
            M.MISSION_STATE_COMPLETE if self.current >= n else M.MISSION_STATE_PAUSED)
        return min(self.current, 65535), n, state, 1 if self.mode == "AUTO" else 0

    def mission_current_msg(self):
        return M.MAVLink_mission_current_message(*self._mission_current_fields())

    def _home_fields(self) -> tuple:
        lat, lon, alt = self.home
        return (int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), 0.0, 0.0, 0.0,
                [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.telemetry.t_s * 1e6))

    def _home_msg(self):
        return M.MAVLink_home_position_message(*self._home_fields())

    def _version_msg(self):
        return M.MAVLink_autopilot_version_message(CAPABILITIES, (1 << 24) | (0 << 16), 0, 0, 0, [0] * 8, [0] * 8,
                                                   [0] * 8, 0, 0, 0x0C05_1A00, [0] * 18)

    def _param_value(self, name: str) -> float:
        return self._pending_params.get(name, self.params.value(name)) if name in self.params else math.nan

    def _param_msg(self, name: str):
        names = self.params.names()
        return M.MAVLink_param_value_message(name.encode(), float(self._param_value(name)), M.MAV_PARAM_TYPE_REAL32,
                                             len(names), names.index(name))

    def apply_param(self, name: str, value: float) -> str | None:
        """Apply an accepted PARAM_SET to the table (the owner's thread); None, or why it was refused."""
        with self.lock:
            reason = self.params.set(name, value)
            if self._pending_params.get(name) == value:
                del self._pending_params[name]
            return reason

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_WARNING) -> None:
        """Tell the ground stations something: STATUSTEXT carries 50 characters; a longer text goes in chunks
        with one id and chunk_seq 0, 1, ... (MAVLink 2), the last shorter than 50 (or ending in a NUL)."""
        with self.lock:
            data = text.encode("ascii", "replace")
            chunks = [data[k:k + 50] for k in range(0, max(len(data), 1), 50)]
            if len(chunks[-1]) == 50:
                chunks.append(b"")
            sid = 0
            if len(chunks) > 1:
                self._statustext_id = self._statustext_id % 65535 + 1
                sid = self._statustext_id
            for seq, chunk in enumerate(chunks):
                self._send(M.MAVLink_statustext_message(severity, chunk, sid, seq))

    def send_telemetry(self, tel: Telemetry, slow: bool = True) -> None:
        """Stream the aircraft's state: position, attitude and HUD always; status, battery, home and
        MISSION_CURRENT when `slow` (the caller decides the rates, on simulated time). When no peer takes the
        streams (`streams_to_peers` False: no live link) and the tlog can pack them later
        (`record_later`), they are numbered and stamped now and packed when the tlog writes them out; a frame
        with a value that is not finite is packed now, so that whatever it raises is raised here, as before."""
        with self.lock:
            self.telemetry = tel
            now = (self._home_fields(), self._mission_current_fields()) if slow else None  # the state of now
            if (self.streams_to_peers or self.record_later is None or self.drop is not None
                    or self._signer is not None or not all(map(math.isfinite, tel))):
                for cls, args in _telemetry_messages(tel, now):
                    self._stream(cls, TELEMETRY, *args)
                return
            classes = _STREAMS_SLOW if slow else _STREAMS_FAST
            seq0 = self.mav.seq
            self.mav.seq = (seq0 + len(classes)) % 256
            self.stats["tx"] += len(classes)
            packer = self._packer
            self.record_later(1, _STREAM_SIZES[classes], lambda: [
                packer.pack_as((seq0 + i) % 256, cls, *args)
                for i, (cls, args) in enumerate(_telemetry_messages(tel, now))])

    def item_reached(self, seq: int) -> None:
        with self.lock:
            self._send(M.MAVLink_mission_item_reached_message(seq))

    def set_current(self, seq: int) -> None:
        """The navigator moved on (or a GCS asked): remember and announce it."""
        with self.lock:
            if seq != self.current:
                self.current = seq
                self._send(self.mission_current_msg())

    def set_mode(self, mode: str) -> None:
        if mode == self.mode:
            return  # every frame asks; unchanged, there is nothing to say (a change is made under the lock)
        with self.lock:
            if mode != self.mode:
                self.mode = mode
                self._send(self.heartbeat_msg())

    # -- incoming messages ---------------------------------------------------------------------------------
    def _for_me(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid, M.MAV_COMP_ID_ALL)

    def _handle(self, msg, addr) -> None:
        t = msg.get_type()
        h = _HANDLERS.get(t)
        if h is None or not self._for_me(msg):
            return
        if t in WRITE_MESSAGES and not self._may_write(msg, addr):
            self._refuse(t, msg, addr)
            return
        self._origin = (msg.get_srcSystem(), addr)
        h(self, msg, addr)

    @property
    def commit_is_internal(self) -> bool:
        """Whether the change being handled (read it inside `on_commit`) comes from the mission layer's own
        ground station on its own link, rather than from an external ground station."""
        src, addr = self._origin
        return src == self.internal_sysid and self.is_internal_addr(addr)

    def _may_write(self, msg, addr) -> bool:
        """SYSID_MYGCS/SYSID_ENFORCE: a configured ground station, or the mission layer's own on its link;
        reading commands (REQUEST_MESSAGE, ...) from anyone."""
        src = msg.get_srcSystem()
        if src in self.gcs_sysids or (src == self.internal_sysid and self.is_internal_addr(addr)):
            return True
        return msg.get_type() in ("COMMAND_LONG", "COMMAND_INT") and msg.command in READ_COMMANDS

    def _refuse(self, t: str, msg, addr) -> None:
        """A stranger's write changes nothing; transfers and commands get their DENIED, the rest nothing."""
        self.stats["refused"] += 1
        if t in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
            self._ack(self._key(msg, msg.mission_type), M.MAV_MISSION_DENIED, addr)
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            self._send(M.MAVLink_command_ack_message(msg.command, M.MAV_RESULT_DENIED, 0, 0, msg.get_srcSystem(),
                                                     msg.get_srcComponent()), addr)

    def _key(self, msg, mtype) -> tuple:
        return (msg.get_srcSystem(), msg.get_srcComponent(), int(mtype))

    def _request(self, key, up: _Upload) -> None:
        self._send(M.MAVLink_mission_request_int_message(key[0], key[1], up.expected, key[2]), up.addr)

    def _ack(self, key, result, addr) -> None:
        self._send(M.MAVLink_mission_ack_message(key[0], key[1], result, key[2]), addr)

    def _commit(self, mtype: int, items: list[Item]) -> None:
        self.lists[mtype] = items
        self.stats["commits"] += 1
        if mtype == MISSION:
            self.current = 0
        self.on_commit(mtype, list(items))
        if mtype == MISSION:
            self._send(self.mission_current_msg())

    def _h_count(self, msg, addr) -> None:
        mtype = msg.mission_type
        if mtype not in MISSION_TYPES:
            self._ack(self._key(msg, mtype), M.MAV_MISSION_UNSUPPORTED, addr)
            return
        key = self._key(msg, mtype)
        self._done.pop(key, None)
        if msg.count == 0:  # count 0 is a clear
            self._uploads.pop(key, None)
            self._commit(mtype, [])
            self._ack(key, M.MAV_MISSION_ACCEPTED, addr)
            return
        if msg.count > MAX_ITEMS:
            self._uploads.pop(key, None)
            self._ack(key, M.MAV_MISSION_NO_SPACE, addr)
            return
        # a repeated count restarts the transfer from item 0
        up = _Upload(msg.count, [], 0, self.clock(), addr)
        self._uploads[key] = up
        self._request(key, up)

    def _h_item(self, msg, addr) -> None:
        mtype = msg.mission_type
        key = self._key(msg, mtype)
        up = self._uploads.get(key)
        if up is None:
            done = self._done.get(key)
            if done is not None and msg.seq == done[0] - 1:
                # our ACK was lost and the GCS sent the last item again: answer it again
                self.stats["reacks"] += 1
                self._ack(key, M.MAV_MISSION_ACCEPTED, addr)
            return
        up.addr = addr
        if msg.seq != up.expected:
            if msg.seq > up.expected:  # a gap: ask again for what we need (an older duplicate is ignored)
                self.stats["rerequests"] += 1
                self._request(key, up)
            up.last_s = self.clock()
            return
        item, err = _item_of(msg, mtype)
        if err is not None:
            del self._uploads[key]
            self._ack(key, err, addr)
            return
        up.items.append(item)
        up.expected += 1
        up.retries = 0
        up.last_s = self.clock()
        if up.expected < up.count:
            self._request(key, up)
            return
        del self._uploads[key]
        self._done[key] = (up.count, addr)
        self._commit(mtype, up.items)
        self._ack(key, M.MAV_MISSION_ACCEPTED, addr)

    def _h_request_list(self, msg, addr) -> None:
        mtype = msg.mission_type
        key = self._key(msg, mtype)
        if mtype not in MISSION_TYPES:
            self._ack(key, M.MAV_MISSION_UNSUPPORTED, addr)
            return
        snap = list(self.lists[mtype])
        self._downloads[key] = snap  # items are served from this snapshot even if a commit happens meanwhile
        self._send(M.MAVLink_mission_count_message(key[0], key[1], len(snap), mtype), addr)

    def _h_request(self, msg, addr) -> None:
        mtype = msg.mission_type
        key = self._key(msg, mtype)
        if mtype not in MISSION_TYPES:
            return
        snap = self._downloads.get(key, self.lists[mtype])
        if not 0 <= msg.seq < len(snap):
            self._ack(key, M.MAV_MISSION_INVALID_SEQUENCE, addr)
            return
        it = snap[msg.seq]
        # the deprecated MISSION_REQUEST is answered with MISSION_ITEM_INT too (the checklist)
        self._send(M.MAVLink_mission_item_int_message(key[0], key[1], it.seq, it.frame, it.command,
                                                      1 if (mtype == MISSION and it.seq == self.current) else 0,
                                                      it.autocontinue, it.param1, it.param2, it.param3,
                                                      it.param4, it.x, it.y, it.z, mtype), addr)

    def _h_ack(self, msg, addr) -> None:
        self._downloads.pop(self._key(msg, msg.mission_type), None)

    def _h_clear_all(self, msg, addr) -> None:
        mtype = msg.mission_type
        types = MISSION_TYPES if mtype == M.MAV_MISSION_TYPE_ALL else (mtype,)
        if not all(t in MISSION_TYPES for t in types):
            self._ack(self._key(msg, mtype), M.MAV_MISSION_UNSUPPORTED, addr)
            return
        for t in types:
            self._uploads.pop(self._key(msg, t), None)
            self._commit(t, [])
        self._ack(self._key(msg, mtype), M.MAV_MISSION_ACCEPTED, addr)

    def _set_current_from_gcs(self, seq: int) -> bool:
        if not 0 <= seq < len(self.lists[MISSION]):
            return False
        self.current = seq
        self.on_command("set_current", seq)
        self._send(self.mission_current_msg())
        return True

    def _h_set_current(self, msg, addr) -> None:
        if not self._set_current_from_gcs(msg.seq):
            self._send(self.mission_current_msg())  # MISSION_CURRENT with the unchanged seq says "refused"

    def _mode_of(self, base_mode: int, custom: int) -> str | None:
        if custom in MODE_OF_CUSTOM:
            return MODE_OF_CUSTOM[custom]
        return PX4_MODES.get(((custom >> 16) & 0xFF, (custom >> 24) & 0xFF)) or (
            "AUTO" if ((custom >> 16) & 0xFF) == 4 else None)

    def _change_mode(self, mode: str | None) -> bool:
        if mode not in ("AUTO", "RTL", "LOITER"):
            return False
        if not self.mode_owner:
            self.mode = mode
        self.on_command("mode", mode)
        self._send(self.heartbeat_msg())
        return True

    def _h_set_mode(self, msg, addr) -> None:
        self._change_mode(self._mode_of(msg.base_mode, msg.custom_mode))

    def _h_command(self, msg, addr) -> None:
        c = msg.command
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        result = M.MAV_RESULT_UNSUPPORTED
        after = None
        if not _finite(*(p[i] for i in USED_PARAMS.get(c, ()))):
            result = M.MAV_RESULT_DENIED  # NaN or infinity where the command reads a value
        elif c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if _finite(p[0]):
                self.armed = p[0] >= 0.5
                self.on_command("arm", self.armed)
                result = M.MAV_RESULT_ACCEPTED
            else:
                result = M.MAV_RESULT_DENIED
        elif c == M.MAV_CMD_MISSION_START:
            first = int(p[0]) if _finite(p[0]) and p[0] >= 0 else 0
            if self.lists[MISSION] and first < len(self.lists[MISSION]):
                self.current = first
                if not self.mode_owner:
                    self.mode = "AUTO"
                self.on_command("mission_start", first)
                result = M.MAV_RESULT_ACCEPTED
                after = self.mission_current_msg()
            else:
                result = M.MAV_RESULT_DENIED
        elif c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = self._mode_command("RTL", c, msg, addr)
        elif c == M.MAV_CMD_DO_SET_MODE:
            mode = None
            if _finite(p[1], p[2]):
                # PX4 style (p2 main mode, p3 sub mode) first, then ArduPilot style (p2 the custom mode)
                mode = PX4_MODES.get((int(p[1]), int(p[2]))) if int(p[2]) else None
                mode = mode or MODE_OF_CUSTOM.get(int(p[1]))
            result = self._mode_command(mode, c, msg, addr)
        elif c == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = _finite(p[0]) and self._set_current_from_gcs(int(p[0]))
            result = M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED
        elif c in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_GET_HOME_POSITION):
            mid = (int(p[0]) if _finite(p[0]) else -1) if c == M.MAV_CMD_REQUEST_MESSAGE else (
                M.MAVLINK_MSG_ID_AUTOPILOT_VERSION if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
                else M.MAVLINK_MSG_ID_HOME_POSITION)
            maker = {M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._version_msg,
                     M.MAVLINK_MSG_ID_HOME_POSITION: self._home_msg,
                     M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat_msg,
                     M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current_msg}.get(mid)
            if maker is not None:
                result = M.MAV_RESULT_ACCEPTED
                after = maker()
        if result is not None:  # None: a mode change the commander answers (mode_answered)
            self._send(M.MAVLink_command_ack_message(c, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()),
                       addr)
        if after is not None:
            self._send(after, addr)

    def _mode_command(self, mode: str | None, command: int, msg, addr) -> int | None:
        """A mode change by COMMAND_LONG. Without a commander behind the vehicle it is taken and ACCEPTED at
        once; with one, an external ground station's ACK waits for its decision (`mode_answered`), so it is never told
        ACCEPTED for a change the commander refuses (a failsafe RTL owns the aircraft, a launch is on)."""
        if mode not in ("AUTO", "RTL", "LOITER"):
            return M.MAV_RESULT_DENIED
        if not self.mode_owner or self.commit_is_internal:
            # (the mission layer's own ground station starts the mission from inside the loop, lockstep: it
            # cannot wait for a decision the loop takes after the call returns)
            self._change_mode(mode)
            return M.MAV_RESULT_ACCEPTED
        self._mode_acks.append((mode, command, msg.get_srcSystem(), msg.get_srcComponent(), addr))
        self._change_mode(mode)
        return None

    def mode_answered(self, mode: str, granted: bool) -> None:
        """The commander's decision on a mode a ground station asked for: its COMMAND_ACK goes out now,
        ACCEPTED, or TEMPORARILY_REJECTED (valid, but not now: MAVLink's word for a refused mode change)."""
        with self.lock:
            for i, (m, command, sysid, compid, addr) in enumerate(self._mode_acks):
                if m == mode:
                    del self._mode_acks[i]
                    result = M.MAV_RESULT_ACCEPTED if granted else M.MAV_RESULT_TEMPORARILY_REJECTED
                    self._send(M.MAVLink_command_ack_message(command, result, 0, 0, sysid, compid), addr)
                    return

    def _h_param_list(self, msg, addr) -> None:
        for name in self.params.names():
            self._send(self._param_msg(name), addr)

    def _h_param_read(self, msg, addr) -> None:
        name = _param_name(msg.param_id)
        names = self.params.names()
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._send(self._param_msg(names[msg.param_index]), addr)
        elif name in self.params:
            self._send(self._param_msg(name), addr)

    def _h_param_set(self, msg, addr) -> None:
        name = _param_name(msg.param_id)
        if name not in self.params:
            self.statustext(f"PARAM_SET {name}: unknown parameter")
            return  # the protocol: no PARAM_VALUE for an unknown parameter
        value = float(msg.param_value)
        reason = self.params.check(name, value)
        if reason is None:
            self._pending_params[name] = value
            self.on_param(name, value)
        else:
            self.statustext(reason)
        self._send(self._param_msg(name), addr)  # the value now in force (unchanged when refused)


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00")


def _item_of(msg, mtype: int) -> tuple[Item | None, int | None]:
    """A received item as an Item, or the MAV_MISSION_RESULT that refuses it."""
    if msg.get_type() == "MISSION_ITEM":  # deprecated float form: lat/lon in degrees
        if not _finite(msg.x, msg.y):
            return None, M.MAV_MISSION_INVALID_PARAM5_X
        x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
    else:
        x, y = int(msg.x), int(msg.y)
    if msg.command not in COMMANDS_BY_TYPE[mtype]:
        return None, M.MAV_MISSION_UNSUPPORTED
    positional = msg.command in POSITION_COMMANDS
    if positional:
        if msg.frame not in GLOBAL_FRAMES:
            return None, M.MAV_MISSION_UNSUPPORTED_FRAME
        if not (-900_000_000 <= x <= 900_000_000):
            return None, M.MAV_MISSION_INVALID_PARAM5_X
        if not (-1_800_000_000 <= y <= 1_800_000_000):
            return None, M.MAV_MISSION_INVALID_PARAM6_Y
        if not _finite(msg.z):
            return None, M.MAV_MISSION_INVALID_PARAM7
    elif msg.frame not in GLOBAL_FRAMES + (FRAME_MISSION,):
        return None, M.MAV_MISSION_UNSUPPORTED_FRAME
    for k, v in enumerate((msg.param1, msg.param2, msg.param3)):
        if math.isinf(v):
            return None, M.MAV_MISSION_INVALID_PARAM1 + k
    item = Item(msg.seq, msg.frame, msg.command, msg.current, 1 if msg.autocontinue else 0, msg.param1, msg.param2,
                msg.param3, msg.param4, x, y, msg.z, mtype)
    return item, None


def _i16(v: float) -> int:
    return max(-32768, min(32767, int(round(v)))) if math.isfinite(v) else 0


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


_HANDLERS = {
    "MISSION_COUNT": Vehicle._h_count,
    "MISSION_ITEM_INT": Vehicle._h_item,
    "MISSION_ITEM": Vehicle._h_item,
    "MISSION_REQUEST_LIST": Vehicle._h_request_list,
    "MISSION_REQUEST_INT": Vehicle._h_request,
    "MISSION_REQUEST": Vehicle._h_request,
    "MISSION_ACK": Vehicle._h_ack,
    "MISSION_CLEAR_ALL": Vehicle._h_clear_all,
    "MISSION_SET_CURRENT": Vehicle._h_set_current,
    "SET_MODE": Vehicle._h_set_mode,
    "COMMAND_LONG": Vehicle._h_command,
    "COMMAND_INT": Vehicle._h_command,
    "PARAM_REQUEST_LIST": Vehicle._h_param_list,
    "PARAM_REQUEST_READ": Vehicle._h_param_read,
    "PARAM_SET": Vehicle._h_param_set,
}


# -- UDP transport ----------------------------------------------------------------------------------------
def parse_endpoint(url: str) -> tuple[str, str, int]:
    """'udpout:HOST:PORT' / 'udpin:HOST:PORT' (MAVProxy style; 'udp://' forms accepted) -> (kind, host, port)."""
    u = url.replace("://", ":")
    parts = u.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udpout", "udp"):
        raise ValueError(f"MAVLink endpoint '{url}': expected udpout:HOST:PORT or udpin:HOST:PORT")
    kind = "udpin" if parts[0] in ("udpin", "udp") else "udpout"
    return kind, parts[1] or "127.0.0.1", int(parts[2])


def free_udp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


MAX_READS_PER_WAKE = 256


class UdpVehicleLink:
    """Runs a Vehicle on its own thread over UDP endpoints: receive, tick (heartbeat, timeouts), send."""

    def __init__(self, vehicle: Vehicle, endpoints: list[str], poll_s: float = 1.0,
                 telemetry_to: list[int] | None = None, internal_endpoint: int | None = 0):
        """`telemetry_to`: indices of the endpoints that get the telemetry streams (None: all).
        `internal_endpoint`: the index of the mission layer's own link (its MAVSDK ground station is trusted
        there only, and it is never signed); None if every endpoint leads elsewhere.
        `poll_s`: the longest the thread sleeps. It wakes on every datagram and at the vehicle's next duty
        (`Vehicle.next_due_s`), so this only bounds how late it notices `close` if the wake-up datagram were
        lost; nothing polls. Each wake takes the GIL from the simulation thread: on the 2-core development
        machine the loop's flight took 3.7 s alone and 4.8-5.2 s beside an idle link polling at 50 ms
        (benchmarks/bench_cosim.py prints the loop beside an idle link)."""
        self.vehicle = vehicle
        self.internal_endpoint = internal_endpoint
        vehicle.is_internal_addr = lambda addr: (internal_endpoint is not None and isinstance(addr, tuple)
                                                 and addr[0] == internal_endpoint)
        self.poll_s = poll_s
        self.telemetry_to = set(range(len(endpoints)) if telemetry_to is None else telemetry_to)
        vehicle.streams_to_peers = bool(self.telemetry_to)
        self._socks: list[socket.socket] = []
        self._peers: list[set] = []
        for url in endpoints:
            kind, host, port = parse_endpoint(url)
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setblocking(False)
            if kind == "udpin":
                s.bind((host, port))
                self._peers.append(set())
            else:
                s.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
                self._peers.append({(host, port)})
            self._socks.append(s)
        self._seq = [0] * len(endpoints)  # each link numbers its own frames
        vehicle.send = self._send
        self._stop = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()  # close() wakes the sleeping thread at once
        self._wake_r.setblocking(False)
        self._thread = threading.Thread(target=self._run, name="mavlink-vehicle", daemon=True)

    def start(self) -> "UdpVehicleLink":
        self._thread.start()
        return self

    def _send(self, buf: bytes, addr, signed: bytes | None = None) -> None:
        if addr == TELEMETRY:
            if not self.telemetry_to:
                return  # no live link takes the streams (the tlog has them)
            targets = [(i, p) for i, peers in enumerate(self._peers) if i in self.telemetry_to for p in peers]
        elif addr is not None:
            targets = [addr]
        else:
            targets = [(i, p) for i, peers in enumerate(self._peers) for p in peers]
        key = self.vehicle.signing_key
        framed: dict[int, bytes] = {}
        for i, peer in targets:
            out = framed.get(i)
            if out is None:  # once per link (a udpin link with two peers sends them the same frame)
                seq = self._seq[i]
                self._seq[i] = (seq + 1) & 0xFF
                out = framed[i] = (with_seq(buf, seq) if signed is None or i == self.internal_endpoint
                                   else with_seq(signed, seq, key))
            try:
                self._socks[i].sendto(out, peer)
            except OSError:
                pass  # nobody listening (yet): UDP loses it, as a radio would

    def _run(self) -> None:
        v = self.vehicle
        while not self._stop.is_set():
            wait_s = min(self.poll_s, max(0.0, v.next_due_s() - v.clock()))
            try:
                ready, _, _ = select.select([*self._socks, self._wake_r], [], [], wait_s)
            except (OSError, ValueError):
                break
            for s in ready:
                if s is self._wake_r:
                    continue  # close(): the loop's test ends it
                i = self._socks.index(s)
                for _ in range(MAX_READS_PER_WAKE):  # a flood must not starve the heartbeat and timeouts
                    try:
                        data, peer = s.recvfrom(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break  # e.g. ICMP port unreachable reported on the next read
                    self._peers[i].add(peer)
                    v.receive(data, (i, peer))
            v.tick()

    def close(self) -> None:
        self._stop.set()
        try:
            self._wake_w.send(b"\0")
        except OSError:
            pass
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        for s in (*self._socks, self._wake_r, self._wake_w):
            s.close()
