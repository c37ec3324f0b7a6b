"""The vehicle knows its ground stations (ArduPilot's SYSID_MYGCS / SYSID_ENFORCE): strangers may read but not
change anything; MAVLink 2 signing refuses unsigned or badly signed writes; NaN command parameters are DENIED."""

from __future__ import annotations

import math
import time
from datetime import datetime, timezone

import pytest
from pymavlink.dialects.v20 import common as M

from cosim.geo import LocalFrame
from cosim.mavlink.tlog import TlogRecorder
from cosim.mavlink.vehicle import (INTERNAL_SYSID, UdpVehicleLink, Vehicle, free_udp_port, load_signing_key)
from cosim.mission import MISSION, waypoints_to_items
from planners.base import Waypoint

FRAME = LocalFrame(53.72, 7.19)
T0 = datetime(2024, 6, 1, 12, tzinfo=timezone.utc)
KEY = bytes(range(32))


def _items(n=4):
    return waypoints_to_items([Waypoint(100.0 * i, 50.0 * i) for i in range(n)], FRAME, 100.0, 18.0)


class Station:
    """A pymavlink peer of the vehicle with its own system id, address and (optionally) signing key."""

    def __init__(self, vehicle: Vehicle, sysid: int, addr, key: bytes | None = None):
        self.vehicle, self.addr = vehicle, addr
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=190)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)

    def tx(self, msg):
        self.vehicle.receive(msg.pack(self.mav), addr=self.addr)

    def upload(self, items):
        self.tx(M.MAVLink_mission_count_message(1, 1, len(items), MISSION))
        for it in items:
            self.tx(M.MAVLink_mission_item_int_message(1, 1, it.seq, it.frame, it.command, it.current,
                                                       it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                       it.x, it.y, it.z, MISSION))

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.tx(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))


class Bench:
    def __init__(self, **kw):
        self.out = []  # (message, addr, signed bytes or None)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self.vehicle = Vehicle(self._send, clock=lambda: 0.0, **kw)
        self.vehicle.is_internal_addr = lambda addr: addr == "internal"
        self.layer = Station(self.vehicle, INTERNAL_SYSID, "internal")  # the mission layer's own MAVSDK GCS

    def _send(self, buf, addr, signed=None):
        for m in self.parser.parse_buffer(buf) or []:
            self.out.append((m, addr, signed))

    def take(self, kind):
        got = [m for m, _, _ in self.out if m.get_type() == kind]
        self.out.clear()
        return got


def _state(v: Vehicle):
    return ([it.key() for it in v.lists[MISSION]], v.mode, v.current, v.armed, dict(v.params))


def test_a_stranger_changes_nothing_but_may_read():
    b = Bench()
    items = _items(5)
    b.layer.upload(items)
    b.layer.command(M.MAV_CMD_MISSION_START, 0, 0)
    before = _state(b.vehicle)
    assert before[0] == [it.key() for it in items] and before[1] == "AUTO"
    b.out.clear()
    stranger = Station(b.vehicle, 77, "radio")
    stranger.tx(M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_ALL))
    assert [a.type for a in b.take("MISSION_ACK")] == [M.MAV_MISSION_DENIED]
    stranger.tx(M.MAVLink_mission_count_message(1, 1, 0, MISSION))  # a count of 0 is a clear too
    assert [a.type for a in b.take("MISSION_ACK")] == [M.MAV_MISSION_DENIED]
    stranger.upload(_items(2))
    stranger.tx(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12))  # LOITER
    stranger.tx(M.MAVLink_mission_set_current_message(1, 1, 3))
    for cmd, params in ((M.MAV_CMD_NAV_RETURN_TO_LAUNCH, ()), (M.MAV_CMD_COMPONENT_ARM_DISARM, (0,)),
                        (M.MAV_CMD_DO_SET_MODE, (1, 11)), (M.MAV_CMD_MISSION_START, (2, 0))):
        stranger.command(cmd, *params)
        assert [a.result for a in b.take("COMMAND_ACK")] == [M.MAV_RESULT_DENIED]
    stranger.tx(M.MAVLink_param_set_message(1, 1, b"NAV_ACC_RAD", 1.0, M.MAV_PARAM_TYPE_REAL32))
    assert _state(b.vehicle) == before
    assert b.vehicle.stats["refused"] >= 10
    # ... but reads everything
    stranger.tx(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert [c.count for c in b.take("MISSION_COUNT")] == [len(items)]
    stranger.tx(M.MAVLink_mission_request_int_message(1, 1, 2, MISSION))
    assert [i.seq for i in b.take("MISSION_ITEM_INT")] == [2]
    stranger.tx(M.MAVLink_param_request_list_message(1, 1))
    assert len(b.take("PARAM_VALUE")) == len(b.vehicle.params)
    stranger.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert len(b.out) == 2 and b.out[0][0].result == M.MAV_RESULT_ACCEPTED
    assert b.out[1][0].get_type() == "HOME_POSITION"


def test_the_configured_ground_station_still_works():
    b = Bench()
    b.layer.upload(_items(5))
    gcs = Station(b.vehicle, 255, "qgc")
    gcs.tx(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12))
    assert b.vehicle.mode == "LOITER"
    gcs.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert b.vehicle.mode == "RTL" and b.take("COMMAND_ACK")[-1].result == M.MAV_RESULT_ACCEPTED
    gcs.tx(M.MAVLink_mission_clear_all_message(1, 1, MISSION))
    assert b.vehicle.lists[MISSION] == []
    new = _items(3)
    gcs.upload(new)
    assert [it.key() for it in b.vehicle.lists[MISSION]] == [it.key() for it in new]
    # another id becomes a ground station only by configuration
    b2 = Bench(gcs_sysids=(255, 42))
    Station(b2.vehicle, 42, "x").upload(new)
    assert len(b2.vehicle.lists[MISSION]) == len(new)


def test_the_layers_system_id_is_trusted_on_its_own_link_only():
    b = Bench()
    b.layer.upload(_items(4))
    n = len(_items(4))
    assert len(b.vehicle.lists[MISSION]) == n
    spoof = Station(b.vehicle, INTERNAL_SYSID, "radio")  # MAVSDK's id, from outside
    spoof.tx(M.MAVLink_mission_clear_all_message(1, 1, MISSION))
    assert len(b.vehicle.lists[MISSION]) == n


def test_commits_say_whose_they_are():
    seen = []
    b = Bench()
    b.vehicle.on_commit = lambda t, items: seen.append((len(items), b.vehicle.commit_is_internal))
    b.layer.upload(_items(3))
    Station(b.vehicle, 255, "qgc").tx(M.MAVLink_mission_clear_all_message(1, 1, MISSION))
    assert seen == [(len(_items(3)), True), (0, False)]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_parameters_are_denied(bad):
    b = Bench()
    b.layer.upload(_items(4))
    gcs = Station(b.vehicle, 255, "qgc")
    b.vehicle.mode = "LOITER"
    for cmd, params in ((M.MAV_CMD_MISSION_START, (bad, 0)), (M.MAV_CMD_MISSION_START, (0, bad)),
                        (M.MAV_CMD_COMPONENT_ARM_DISARM, (bad,)), (M.MAV_CMD_DO_SET_MODE, (1, bad, 0)),
                        (M.MAV_CMD_DO_SET_MISSION_CURRENT, (bad,)), (M.MAV_CMD_REQUEST_MESSAGE, (bad,))):
        gcs.command(cmd, *params)
        assert [a.result for a in b.take("COMMAND_ACK")] == [M.MAV_RESULT_DENIED], cmd
    assert b.vehicle.mode == "LOITER" and b.vehicle.armed
    # reserved parameters may be NaN (MAVSDK sends them so): RTL is still taken
    gcs.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)
    assert b.take("COMMAND_ACK")[-1].result == M.MAV_RESULT_ACCEPTED and b.vehicle.mode == "RTL"


def test_a_signed_link_refuses_unsigned_and_badly_signed_writes():
    b = Bench(signing_key=KEY)
    b.layer.upload(_items(4))  # the layer's own link is not signed
    n = len(_items(4))
    assert len(b.vehicle.lists[MISSION]) == n
    unsigned = Station(b.vehicle, 255, "radio")
    wrong = Station(b.vehicle, 255, "radio2", key=bytes(32))
    for st in (unsigned, wrong):
        st.tx(M.MAVLink_mission_clear_all_message(1, 1, MISSION))
        st.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        st.tx(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12))
    assert len(b.vehicle.lists[MISSION]) == n and b.vehicle.mode == "AUTO"
    assert not b.take("COMMAND_ACK")
    # unsigned reads are answered, signed with the key the GCS is obeyed
    unsigned.tx(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert [c.count for c in b.take("MISSION_COUNT")] == [n]
    good = Station(b.vehicle, 255, "radio3", key=KEY)
    good.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert b.vehicle.mode == "RTL"
    # a captured signed frame replayed (from this or another address) is refused
    b.vehicle.mode = "AUTO"
    frame = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0).pack(good.mav)
    b.vehicle.receive(frame, addr="radio3")
    assert b.vehicle.mode == "RTL"
    b.vehicle.mode = "AUTO"
    for addr in ("radio3", "radio4"):
        b.vehicle.receive(frame, addr=addr)
    assert b.vehicle.mode == "AUTO"
    # what goes out is signed with the key: a strict parser (no unsigned accepted) reads it
    b.out.clear()
    good.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HEARTBEAT)
    strict = M.MAVLink(None)
    strict.signing.secret_key = KEY
    got = []
    for _, _, signed in b.out:
        assert signed is not None
        got += strict.parse_buffer(signed) or []
    assert [m.get_type() for m in got] == ["COMMAND_ACK", "HEARTBEAT"]
    assert strict.signing.goodsig_count == 2


def test_signing_key_files(tmp_path):
    import hashlib

    (tmp_path / "raw").write_bytes(KEY)
    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    (tmp_path / "pass").write_text("correct horse\n")
    (tmp_path / "empty").write_text("\n")
    assert load_signing_key(tmp_path / "raw") == KEY == load_signing_key(tmp_path / "hex")
    assert load_signing_key(tmp_path / "pass") == hashlib.sha256(b"correct horse").digest()
    with pytest.raises(ValueError, match="empty"):
        load_signing_key(tmp_path / "empty")


def test_over_udp_mavsdk_flies_while_strangers_are_refused_and_signing_holds():
    """The real stack: our MAVSDK ground station on link 0 uploads; pymavlink peers on a signed live link."""
    import socket

    from cosim.mavlink.gcs import GroundStation

    port, live = free_udp_port(), free_udp_port()
    v = Vehicle(signing_key=KEY)
    link = UdpVehicleLink(v, [f"udpout:127.0.0.1:{port}", f"udpin:127.0.0.1:{live}"])
    gcs = GroundStation(f"udpin://127.0.0.1:{port}", on_listening=link.start)
    peers = []
    try:
        items = _items(6)
        n = len(items)
        gcs.upload(items)
        gcs.start()
        assert len(v.lists[MISSION]) == n and v.mode == "AUTO"

        class Peer:  # a MAVLink 2 peer on its own UDP socket (mavutil would start in MAVLink 1)
            def __init__(self, sysid, key=None):
                self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self.st = Station(None, sysid, None, key)
                peers.append(self)

            def send(self, msg):
                self.sock.sendto(msg.pack(self.st.mav), ("127.0.0.1", live))

            def close(self):
                self.sock.close()

        stranger, unsigned_gcs, signed_gcs = Peer(66, KEY), Peer(255), Peer(255, KEY)
        loiter = M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
        for p in (stranger, unsigned_gcs):
            p.send(M.MAVLink_mission_clear_all_message(1, 1, MISSION))
            p.send(loiter)
        # the vehicle answers the stranger's signed clear with DENIED: wait for that (on conditions, not time)
        deadline = time.monotonic() + 60.0
        while (v.stats["refused"] < 2 or v.stats["bad"] < 2) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert v.stats["refused"] >= 2 and v.stats["bad"] >= 2  # the stranger's 2 refused, the unsigned 2 dropped
        assert len(v.lists[MISSION]) == n and v.mode == "AUTO"
        signed_gcs.send(loiter)
        while v.mode != "LOITER" and time.monotonic() < deadline:
            time.sleep(0.05)
        assert v.mode == "LOITER"
        assert len(gcs.download()) == n  # the internal link still works with signing on
    finally:
        for m in peers:
            m.close()
        gcs.close()
        link.close()


def test_the_tlog_is_streamed_with_a_bounded_buffer():
    rec = TlogRecorder(0.0, buffer_bytes=4096)
    frame = bytes(range(40))
    peak = 0
    for i in range(20_000):
        rec.t_s = i * 0.01
        rec.record(i % 2, frame)
        peak = max(peak, rec.buffered_bytes)
    assert peak <= 4096 + 48 and len(rec) == 20_000
    data = rec.data()
    assert len(data) == 20_000 * 48
    stamps = [int.from_bytes(data[k:k + 8], "big") for k in range(0, len(data), 48)]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert all(data[k + 8:k + 48] == frame for k in range(0, len(data), 48 * 997))
    capped = TlogRecorder(0.0, max_bytes=48 * 10)
    for _ in range(15):
        capped.record(0, frame)
    assert len(capped) == 10 and capped.dropped == 5


def test_streams_packed_when_the_tlog_goes_out_give_the_same_file_byte_for_byte():
    """With no live link the telemetry streams are stamped and numbered at once and packed when the buffer
    goes out (`record_later`): the tlog equals the one packed frame by frame, through buffer flushes, with the
    other frames (item reached, mode, MISSION_CURRENT) interleaved, and the buffer stays bounded."""
    from cosim.mavlink.vehicle import Telemetry

    def fly(later: bool, buffer_bytes: int):
        rec = TlogRecorder(T0.timestamp(), buffer_bytes=buffer_bytes)
        v = Vehicle(record=rec.record, record_later=rec.record_later if later else None)
        v.streams_to_peers = not later
        v.lists[MISSION] = _items(6)
        peak = 0
        for k in range(1500):
            rec.t_s = 0.5 * k
            if k % 2 == 0:
                tel = Telemetry(rec.t_s, 53.72 + 1e-5 * k, 7.19 - 2e-5 * k, 100.0 + k % 7, 99.0, 1.5, -17.9, 0.1,
                                0.3 * math.sin(k), 0.02, 0.01 * k, 18.0, 17.5 + k % 3, 42, 100 - k // 20, 22.2,
                                0.05 * k)
                v.send_telemetry(tel, slow=k % 10 == 0)
            if k % 37 == 5:
                v.item_reached(k % 6)
                v.set_current((k + 1) % 6)
            if k % 211 == 0:
                v.set_mode("RTL" if k % 2 else "AUTO")
            peak = max(peak, rec.buffered_bytes)
        return rec, v, peak

    eager, v_eager, _ = fly(False, 4096)
    for buffer_bytes in (4096, 1 << 20):  # flushed to the file many times, and never
        later, v_later, peak = fly(True, buffer_bytes)
        assert later.data() == eager.data() and len(later) == len(eager) > 2500
        assert later.data() == eager.data()  # read twice: packed once, the same again
        assert v_later.mav.seq == v_eager.mav.seq and v_later.stats["tx"] == v_eager.stats["tx"]
        assert peak <= buffer_bytes + 7 * (8 + 12 + 255)
    assert v_later.telemetry == v_eager.telemetry
    # the cap counts frames recorded for later at their longest: it is never exceeded, and a record that
    # would not fit is dropped whole
    capped = TlogRecorder(0.0, max_bytes=1000)
    sizes = [12 + M.MAVLink_attitude_message.unpacker.size] * 3
    for _ in range(10):
        capped.record_later(1, sizes, lambda: [b"\xfd" + b"\x00" * 20] * 3)
    reserved = 3 * (8 + sizes[0])
    assert len(capped) == 3 * (1000 // reserved) and capped.dropped == 30 - len(capped)
    assert len(capped.data()) == len(capped) * 29 == capped.buffered_bytes  # packed: counted at their size
    # once packed (a flush), a record counts at its real size: the room it reserved beyond that is free again
    flushed = TlogRecorder(0.0, buffer_bytes=1, max_bytes=1000)
    for _ in range(20):
        flushed.record_later(1, sizes, lambda: [b"\xfd" + b"\x00" * 20] * 3)
    assert len(flushed) == 3 * ((1000 - reserved) // 87 + 1) > len(capped) and len(flushed.data()) == len(flushed) * 29
    # a record whose frames cannot be made is left out and counted; it stops neither the recorder nor the
    # thread that happened to pack it, and the next records are written
    rec = TlogRecorder(0.0, buffer_bytes=1)
    rec.record(0, b"\xfd" * 12)
    rec.record_later(1, sizes, lambda: [][0])
    rec.record_later(1, sizes, lambda: [b"\xfd" * 12] * 3)
    rec.record(0, b"\xfd" * 12)
    assert rec.dropped == 3 and "IndexError" in rec.pack_error
    assert len(rec) == 5 and len(rec.data()) == 5 * 20
    # a frame with a value that is not finite is packed at once: what it raises, it raises to the sender
    nan = TlogRecorder(0.0)
    v = Vehicle(record=nan.record, record_later=nan.record_later)
    v.streams_to_peers = False
    with pytest.raises(ValueError):
        v.send_telemetry(Telemetry(1.0, 53.7, 7.2, math.nan, 100.0))
    assert len(nan) == 0 and v.mav.seq == 0


def test_the_layer_logs_our_uploads_only_and_a_ground_station_clear_circles(tmp_path):
    import socket

    from cosim.flight.pointmass import PointMassFlight
    from cosim.mavlink.layer import MavlinkMissionLayer

    live = free_udp_port()
    model = PointMassFlight(frame=FRAME, start_time=T0, forcing=None, airspeed_mps=18.0, altitude_m=100.0,
                            endurance_s=3600.0)
    layer = MavlinkMissionLayer(model, FRAME, (0.0, 0.0), area_half_size_m=3000.0, start_time=T0,
                                live=[f"udpin:127.0.0.1:{live}"])
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        layer.set_waypoints([Waypoint(-500.0, 0.0), Waypoint(500.0, 0.0), Waypoint(500.0, 400.0)])
        for _ in range(50):
            layer.step()
        ours = [it.key() for it in layer.log.uploads[0][1]]

        def send(sysid, msg):
            sock.sendto(msg.pack(Station(None, sysid, None).mav), ("127.0.0.1", live))

        send(66, M.MAVLink_mission_clear_all_message(1, 1, MISSION))  # a stranger: refused
        deadline = time.monotonic() + 60.0
        while layer.vehicle.stats["refused"] < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        layer.step()
        assert layer.waypoints_left > 0 and len(layer.vehicle.lists[MISSION]) == len(ours)
        send(255, M.MAVLink_mission_clear_all_message(1, 1, MISSION))  # the ground station: obeyed
        while layer.vehicle.lists[MISSION] and time.monotonic() < deadline:
            time.sleep(0.05)
        layer.step()
        assert layer.vehicle.lists[MISSION] == [] and layer.waypoints_left == 0  # circles where it is
        assert len(layer.log.uploads) == 1 and [it.key() for it in layer.log.first_mission] == ours
    finally:
        sock.close()
        layer.close()


def test_a_layer_run_with_no_live_link_logs_the_telemetry_a_live_link_run_sends():
    """Through the whole layer (its threads, MAVSDK, transfers), the tlog of a run with no live link, whose
    streams are packed when the tlog goes out, holds the same telemetry frames at the same stamps as the tlog
    of the same run with a live link, whose streams are packed and sent at once (heartbeats on the wall
    clock differ between runs, so only the stream payloads and their stamps are compared)."""
    from cosim.flight.pointmass import PointMassFlight
    from cosim.mavlink.layer import MavlinkMissionLayer

    streams = {M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_VFR_HUD,
               M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_HOME_POSITION}

    def telemetry(live):
        model = PointMassFlight(frame=FRAME, start_time=T0, forcing=None, airspeed_mps=18.0, altitude_m=100.0,
                                endurance_s=3600.0)
        layer = MavlinkMissionLayer(model, FRAME, (0.0, 0.0), area_half_size_m=3000.0, start_time=T0, live=live)
        try:
            assert layer.vehicle.streams_to_peers == bool(live)
            layer.set_waypoints([Waypoint(-500.0, 0.0), Waypoint(500.0, 0.0), Waypoint(500.0, 400.0)])
            for _ in range(400):
                layer.step()
            layer.set_waypoints([Waypoint(0.0, 800.0)])
            for _ in range(300):
                layer.step()
        finally:
            layer.close()
        data, out = layer.tlog.data(), []
        k = 0
        while k < len(data):
            stamp, n = int.from_bytes(data[k:k + 8], "big"), data[k + 9]
            frame = data[k + 8:k + 8 + 12 + n]
            msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
            if msg_id in streams:
                out.append((stamp // 1000, msg_id, frame[10:10 + n]))  # ms: a heartbeat may shift it 4 us
            k += 8 + 12 + n
        return out

    quiet, live = telemetry(None), telemetry([f"udpin:127.0.0.1:{free_udp_port()}"])
    assert len(quiet) > 1000 and quiet == live
