"""The MAVLink layer: our vehicle endpoint against the mission protocol checklist, MAVSDK and MAVProxy."""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from cosim.geo import LocalFrame
from cosim.mavlink.vehicle import HEARTBEAT_PERIOD_S, ITEM_TIMEOUT_S, UdpVehicleLink, Vehicle, free_udp_port
from cosim.mission import (DO_CHANGE_SPEED, FENCE, MISSION, NAV_RETURN_TO_LAUNCH, NAV_WAYPOINT, RALLY, Item,
                           fence_items, items_to_waypoints, rally_items, waypoints_to_items)
from planners.base import Waypoint

FRAME = LocalFrame(53.72, 7.19)
T0 = datetime(2024, 6, 1, 12, tzinfo=timezone.utc)


def sample_items(n: int = 8) -> list[Item]:
    wps = [Waypoint(200.0 * i, 150.0 * (i % 3), None if i % 2 else 120.0, None if i % 3 else 35.0,
                    30.0 if i == 2 else 0.0) for i in range(n)]
    return waypoints_to_items(wps, FRAME, 100.0, 18.0)


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class Bench:
    """A vehicle driven by hand: a pymavlink 'GCS' packs messages, replies are parsed back."""

    def __init__(self, **kw):
        self.clock = Clock()
        self.out: list = []
        self.commits: list = []
        self.commands: list = []
        self.vehicle = Vehicle(self._send, clock=self.clock, on_commit=lambda t, it: self.commits.append((t, it)),
                               on_command=lambda n, a: self.commands.append((n, a)), **kw)
        self.gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True

    def _send(self, buf, addr):
        self.out.extend(self.parser.parse_buffer(buf) or [])

    def tx(self, msg):
        self.vehicle.receive(msg.pack(self.gcs), addr="gcs")

    def take(self, kind=None):
        got = [m for m in self.out if kind is None or m.get_type() == kind]
        self.out.clear()
        return got

    def item_msg(self, it: Item):
        return M.MAVLink_mission_item_int_message(1, 1, it.seq, it.frame, it.command, it.current, it.autocontinue,
                                                  it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z,
                                                  it.mission_type)

    def upload(self, items, mtype=MISSION):
        self.tx(M.MAVLink_mission_count_message(1, 1, len(items), mtype))
        for it in items:
            self.tx(self.item_msg(it))


def keys(items):
    return [it.key() for it in items]


# -- the protocol checklist, deterministic (no sockets, a hand clock) ------------------------------------------
def test_upload_commits_atomically_on_the_last_item_and_acks():
    b = Bench()
    items = sample_items()
    b.vehicle.lists[MISSION] = old = sample_items(3)
    b.tx(M.MAVLink_mission_count_message(1, 1, len(items), MISSION))
    assert [m.seq for m in b.take("MISSION_REQUEST_INT")] == [0]
    for it in items[:-1]:
        b.tx(b.item_msg(it))
        assert b.vehicle.lists[MISSION] is old  # the old mission flies until the last item arrives
    b.take()
    b.tx(b.item_msg(items[-1]))
    acks = b.take("MISSION_ACK")
    assert [a.type for a in acks] == [M.MAV_MISSION_ACCEPTED]
    assert acks[0].target_system == 255 and acks[0].target_component == 190
    assert keys(b.vehicle.lists[MISSION]) == keys(items)
    assert len(b.commits) == 1


def test_repeated_count_restarts_the_transfer():
    b = Bench()
    items = sample_items()
    b.tx(M.MAVLink_mission_count_message(1, 1, len(items), MISSION))
    for it in items[:3]:
        b.tx(b.item_msg(it))
    b.take()
    b.tx(M.MAVLink_mission_count_message(1, 1, len(items), MISSION))
    assert [m.seq for m in b.take("MISSION_REQUEST_INT")] == [0]
    for it in items:
        b.tx(b.item_msg(it))
    assert [a.type for a in b.take("MISSION_ACK")] == [M.MAV_MISSION_ACCEPTED]
    assert keys(b.vehicle.lists[MISSION]) == keys(items)


def test_out_of_order_item_is_re_requested_and_a_timeout_re_requests_then_cancels():
    b = Bench()
    items = sample_items()
    b.tx(M.MAVLink_mission_count_message(1, 1, len(items), MISSION))
    b.tx(b.item_msg(items[0]))
    b.take()
    b.tx(b.item_msg(items[2]))  # item 1 was lost
    assert [m.seq for m in b.take("MISSION_REQUEST_INT")] == [1]
    b.tx(b.item_msg(items[0]))  # an old duplicate: ignored
    assert b.take("MISSION_REQUEST_INT") == []
    assert b.vehicle.lists[MISSION] == []
    for k in range(5):  # silence: re-request the expected item on each timeout
        b.clock.t += 0.3
        b.vehicle.tick()
        assert [m.seq for m in b.take("MISSION_REQUEST_INT")] == [1]
    b.clock.t += 0.3
    b.vehicle.tick()
    assert [a.type for a in b.take("MISSION_ACK")] == [M.MAV_MISSION_OPERATION_CANCELLED]
    assert b.vehicle.lists[MISSION] == [] and b.commits == []


def test_next_due_is_the_earliest_wall_clock_duty_and_tick_meets_it():
    """The link sleeps until `next_due_s` (or a datagram): at that moment `tick` must have its duty, and
    not before. Heartbeat and MISSION_CURRENT once a second; during an upload the item timeout."""
    b = Bench()
    b.clock.t = 10.0
    assert b.vehicle.next_due_s() == 0.0  # a fresh vehicle announces itself at once
    b.vehicle.tick()
    assert len(b.take("HEARTBEAT")) == 1
    assert b.vehicle.next_due_s() == pytest.approx(10.0 + HEARTBEAT_PERIOD_S)
    b.clock.t = 10.1
    items = sample_items(4)
    b.tx(M.MAVLink_mission_count_message(1, 1, len(items), MISSION))  # item 0 requested at 10.1
    assert b.vehicle.next_due_s() == pytest.approx(10.1 + ITEM_TIMEOUT_S)
    b.clock.t = 10.1 + ITEM_TIMEOUT_S - 1e-6  # just before: nothing is due
    b.take()
    b.vehicle.tick()
    assert b.take() == []
    b.clock.t = b.vehicle.next_due_s()  # at the deadline the re-request goes out
    b.vehicle.tick()
    assert [m.seq for m in b.take("MISSION_REQUEST_INT")] == [0]
    assert b.vehicle.next_due_s() == pytest.approx(b.clock.t + ITEM_TIMEOUT_S)
    b.upload(items)
    assert b.vehicle.next_due_s() == pytest.approx(10.0 + HEARTBEAT_PERIOD_S)  # committed: no timeout left
    # a request time where now - last < timeout still holds at now = last + timeout (rounding): the deadline
    # and tick's test are the same expression, so the link never wakes to find nothing due
    b.clock.t = 16383.893157804452
    b.vehicle.tick()  # the heartbeat due since 11 s goes out
    b.tx(M.MAVLink_mission_count_message(1, 1, len(items), MISSION))
    b.take()
    assert b.vehicle.next_due_s() == b.clock.t + ITEM_TIMEOUT_S
    b.clock.t = b.vehicle.next_due_s()
    b.vehicle.tick()
    assert [m.seq for m in b.take("MISSION_REQUEST_INT")] == [0]


def test_udp_link_sleeps_until_a_duty_instead_of_polling_and_closes_at_once():
    """The vehicle thread wakes for datagrams and its next duty only (each wake takes the GIL from the
    simulation thread); a 60 s poll bound must not hold up close()."""
    import select as _select

    import cosim.mavlink.vehicle as vehicle_module

    wakes = []

    class Counting:
        @staticmethod
        def select(r, w, x, t):
            wakes.append(t)
            return _select.select(r, w, x, t)

    v = Vehicle()
    link = UdpVehicleLink(v, [f"udpout:127.0.0.1:{free_udp_port()}"], poll_s=60.0)
    real = vehicle_module.select
    vehicle_module.select = Counting
    try:
        link.start()
        deadline = time.monotonic() + 120.0  # a generous bound on a condition, never a fixed wait
        while len(wakes) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(wakes) >= 3
        # every sleep but the first (due at once) lasts until the next heartbeat: a polling loop sleeps 50 ms
        assert all(t > 0.5 * HEARTBEAT_PERIOD_S for t in wakes[1:3])
        assert v.stats["tx"] >= 2  # and the heartbeats went out
        with v.lock:  # no duty left: the thread's next sleep is the 60 s bound, which only close() may cut
            v._next_hb_s = v._next_mc_s = math.inf
        n = len(wakes)
        while time.monotonic() < deadline and not any(t >= 59.0 for t in wakes[n:]):
            time.sleep(0.05)
        assert any(t >= 59.0 for t in wakes[n:])
        link.close()
    finally:
        vehicle_module.select = real
    assert not link._thread.is_alive()  # woken by close(), not by the 60 s bound (close joins for 2 s)


def test_repeated_last_item_is_re_acked_and_count_zero_clears():
    b = Bench()
    items = sample_items(4)
    b.upload(items)
    b.take()
    b.tx(b.item_msg(items[-1]))  # the GCS lost our ACK and sends the last item again
    assert [a.type for a in b.take("MISSION_ACK")] == [M.MAV_MISSION_ACCEPTED]
    assert len(b.commits) == 1 and b.vehicle.stats["reacks"] == 1
    b.tx(M.MAVLink_mission_count_message(1, 1, 0, MISSION))
    assert [a.type for a in b.take("MISSION_ACK")] == [M.MAV_MISSION_ACCEPTED]
    assert b.vehicle.lists[MISSION] == []


def test_transfer_state_is_per_partner_and_type():
    b = Bench(gcs_sysids=(255, 254))  # two ground stations the vehicle takes missions from
    items, fence = sample_items(4), fence_items(FRAME, 1000.0)
    b.tx(M.MAVLink_mission_count_message(1, 1, len(items), MISSION))
    b.tx(M.MAVLink_mission_count_message(1, 1, len(fence), FENCE))
    other = M.MAVLink(None, srcSystem=254, srcComponent=1)
    b.vehicle.receive(M.MAVLink_mission_count_message(1, 1, 1, RALLY).pack(other), addr="other")
    for it in fence:
        b.tx(b.item_msg(it))
    for it in items:
        b.tx(b.item_msg(it))
    r = rally_items(FRAME, (0.0, 0.0), 100.0)[0]
    b.vehicle.receive(b.item_msg(r).pack(other), addr="other")
    assert keys(b.vehicle.lists[MISSION]) == keys(items)
    assert keys(b.vehicle.lists[FENCE]) == keys(fence)
    assert keys(b.vehicle.lists[RALLY]) == [r.key()]


def test_download_clear_all_and_set_current():
    b = Bench()
    items = sample_items(5)
    b.upload(items)
    b.take()
    b.tx(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert [c.count for c in b.take("MISSION_COUNT")] == [len(items)]
    b.tx(M.MAVLink_mission_request_message(1, 1, 3, MISSION))  # deprecated form answered with ITEM_INT
    got = b.take("MISSION_ITEM_INT")
    assert len(got) == 1 and got[0].seq == 3 and got[0].x == items[3].x
    b.tx(M.MAVLink_mission_ack_message(1, 1, 0, MISSION))
    b.tx(M.MAVLink_mission_set_current_message(1, 1, 2))
    assert b.vehicle.current == 2 and ("set_current", 2) in b.commands
    assert b.take("MISSION_CURRENT")[-1].seq == 2
    b.tx(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 4, 0, 0, 0, 0, 0, 0))
    assert b.take("COMMAND_ACK")[0].result == M.MAV_RESULT_ACCEPTED and b.vehicle.current == 4
    b.tx(M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_ALL))
    assert b.take("MISSION_ACK")[0].type == M.MAV_MISSION_ACCEPTED and b.vehicle.lists[MISSION] == []


def test_every_command_long_is_answered():
    b = Bench()
    b.upload(sample_items(3))
    b.take()
    cases = [(M.MAV_CMD_COMPONENT_ARM_DISARM, [1], M.MAV_RESULT_ACCEPTED),
             (M.MAV_CMD_MISSION_START, [0, 0], M.MAV_RESULT_ACCEPTED),
             (M.MAV_CMD_NAV_RETURN_TO_LAUNCH, [], M.MAV_RESULT_ACCEPTED),
             (M.MAV_CMD_DO_SET_MODE, [1, 10], M.MAV_RESULT_ACCEPTED),
             (M.MAV_CMD_REQUEST_MESSAGE, [M.MAVLINK_MSG_ID_AUTOPILOT_VERSION], M.MAV_RESULT_ACCEPTED),
             (M.MAV_CMD_REQUEST_MESSAGE, [M.MAVLINK_MSG_ID_HOME_POSITION], M.MAV_RESULT_ACCEPTED),
             (M.MAV_CMD_GET_HOME_POSITION, [], M.MAV_RESULT_ACCEPTED),
             (M.MAV_CMD_DO_SET_MODE, [1, 99], M.MAV_RESULT_DENIED),
             (M.MAV_CMD_PREFLIGHT_CALIBRATION, [], M.MAV_RESULT_UNSUPPORTED),
             (31337, [], M.MAV_RESULT_UNSUPPORTED)]
    for cmd, params, want in cases:
        p = (list(params) + [0.0] * 7)[:7]
        b.tx(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        acks = b.take("COMMAND_ACK")
        assert [(a.command, a.result) for a in acks] == [(cmd, want)], cmd
    b.tx(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                        0, 0, 0, 0, 0, 0))
    ver = b.take("AUTOPILOT_VERSION")[0]
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert ("mode", "RTL") in b.commands and ("mission_start", 0) in b.commands


def test_heartbeat_is_a_fixed_wing_and_parameters_answer():
    b = Bench()
    b.vehicle.tick()
    hb = b.take("HEARTBEAT")[0]
    assert hb.type == M.MAV_TYPE_FIXED_WING and hb.autopilot == M.MAV_AUTOPILOT_GENERIC
    b.tx(M.MAVLink_param_request_list_message(1, 1))
    names = [p.param_id for p in b.take("PARAM_VALUE")]
    assert "NAV_ACC_RAD" in names and "RTL_RETURN_ALT" in names
    b.tx(M.MAVLink_param_set_message(1, 1, b"NAV_ACC_RAD", 45.0, M.MAV_PARAM_TYPE_REAL32))
    assert b.take("PARAM_VALUE")[0].param_value == 45.0
    b.tx(M.MAVLink_param_request_read_message(1, 1, b"NAV_ACC_RAD", -1))
    assert b.take("PARAM_VALUE")[0].param_value == 45.0


def test_random_and_malformed_streams_never_crash_or_change_the_mission():
    b = Bench()
    items = sample_items(6)
    b.upload(items)
    want = keys(b.vehicle.lists[MISSION])
    rng = np.random.default_rng(1234)
    valid = [b.item_msg(it).pack(b.gcs) for it in items] + [
        M.MAVLink_mission_count_message(1, 1, 3, MISSION).pack(b.gcs),
        M.MAVLink_mission_clear_all_message(1, 1, 0).pack(b.gcs),
        M.MAVLink_command_long_message(1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0).pack(b.gcs)]
    for k in range(3000):
        r = rng.random()
        if r < 0.4:
            data = rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
        elif r < 0.8:  # a real frame with bytes flipped: the checksum must catch it
            buf = bytearray(valid[int(rng.integers(len(valid)))])
            for _ in range(int(rng.integers(1, 4))):
                buf[int(rng.integers(len(buf)))] ^= int(rng.integers(1, 256))
            data = bytes(buf)
        else:  # truncated frames and start markers followed by junk
            buf = valid[int(rng.integers(len(valid)))]
            data = buf[:int(rng.integers(1, len(buf)))] + bytes([0xFD, 0xFE])
        b.vehicle.receive(data, addr=("fuzz", k % 7))
        if k % 100 == 0:
            b.clock.t += 0.3
            b.vehicle.tick()
    assert keys(b.vehicle.lists[MISSION]) == want


def test_items_round_trip_to_waypoints_in_the_local_frame():
    wps = [Waypoint(500.0, -300.0, 80.0, 25.0), Waypoint(-200.0, 900.0, None, None, 60.0)]
    items = waypoints_to_items(wps, FRAME, 100.0, 17.0, takeoff=True)
    assert [it.command for it in items] == [22, DO_CHANGE_SPEED, NAV_WAYPOINT, 19, NAV_RETURN_TO_LAUNCH]
    nav = items_to_waypoints(items, FRAME)
    assert nav.speed_mps == 17.0 and nav.ends_with_rtl and nav.seq_of_waypoint == [2, 3]
    for got, want in zip(nav.waypoints, wps):
        assert math.hypot(got.east_m - want.east_m, got.north_m - want.north_m) < 0.05
        assert got.alt_m == (100.0 if want.alt_m is None else want.alt_m)
        assert got.acceptance_m == want.acceptance_m and got.loiter_s == want.loiter_s


# -- through MAVSDK over UDP on loopback --------------------------------------------------------------------------
def _link(**kw):
    from cosim.mavlink.gcs import GroundStation

    port = free_udp_port()
    v = Vehicle(**kw)
    link = UdpVehicleLink(v, [f"udpout:127.0.0.1:{port}"])
    gcs = GroundStation(f"udpin://127.0.0.1:{port}", on_listening=link.start)
    return v, link, gcs


def test_mavsdk_upload_then_download_gives_the_same_items():
    from cosim.mavlink.gcs import same_items

    v, link, gcs = _link()
    try:
        items = sample_items(12)
        fence, rally = fence_items(FRAME, 2000.0), rally_items(FRAME, (0.0, 0.0), 100.0)
        gcs.upload(items)
        gcs.upload(fence, FENCE)
        gcs.upload(rally, RALLY)
        assert same_items(gcs.download(), items)
        assert same_items(gcs.download(FENCE), fence)
        assert same_items(gcs.download(RALLY), rally)
        gcs.start()
        assert v.mode == "AUTO"
        gcs.clear()
        assert gcs.download() == []
    finally:
        gcs.close()
        link.close()


def test_mavsdk_upload_survives_20_percent_loss_both_ways():
    from cosim.mavlink.gcs import same_items

    rng = np.random.default_rng(20)

    def drop(direction, msg):
        return msg.get_type().startswith("MISSION") and rng.random() < 0.2

    v, link, gcs = _link(drop=drop)
    try:
        items = sample_items(20)
        gcs.upload(items)
        assert same_items(v.lists[MISSION], items)
        drops_before = v.stats["rx"]
        assert drops_before > 0
    finally:
        gcs.close()
        link.close()


def test_mavsdk_lost_final_ack_is_verified_not_blindly_retried():
    from cosim.mavlink.gcs import same_items

    lost = {"n": 0}

    def drop(direction, msg):
        # lose every ACK of the first transfer: MAVSDK times out although the vehicle committed
        if direction == "out" and msg.get_type() == "MISSION_ACK" and v.stats["commits"] <= 1 and lost["n"] < 10:
            lost["n"] += 1
            return True
        return False

    v, link, gcs = _link(drop=drop)
    try:
        items = sample_items(6)
        rep = gcs.upload(items)
        assert same_items(v.lists[MISSION], items)
        assert v.stats["commits"] == 1  # verified by download, not uploaded again
        assert rep.verified_by_download or v.stats["reacks"] >= 1
    finally:
        gcs.close()
        link.close()


def _flown_path(flown, frame):
    """(east, north) of the flown items with a position, in order."""
    out = []
    for it in flown:
        if it.command == NAV_WAYPOINT:
            e, n = frame.to_local(it.x / 1e7, it.y / 1e7)
            out.append((float(e), float(n)))
    return out


def test_flown_mission_keeps_the_point_where_a_replan_turned_off_a_half_flown_leg():
    """A replan 600 m into a 2 km leg: the flown mission goes to where the aircraft turned (within a frame's
    flight of it), not straight from the start to the new mission's first waypoint."""
    from cosim.flight.pointmass import PointMassFlight
    from cosim.mavlink.layer import MavlinkMissionLayer

    model = PointMassFlight(frame=FRAME, start_time=T0, forcing=None, airspeed_mps=18.0, altitude_m=100.0,
                            endurance_s=3600.0)
    layer = MavlinkMissionLayer(model, FRAME, (0.0, 0.0), area_half_size_m=5000.0, start_time=T0)
    try:
        layer.set_waypoints([Waypoint(0.0, 2000.0)])
        f = None
        while f is None or f.north_m < 600.0:
            f = layer.step()
        turned = (f.east_m, f.north_m)
        layer.set_waypoints([Waypoint(1500.0, 800.0)])
        while True:
            f = layer.step()
            if f is None or f.reached:
                break
        flown = layer.log.flown_items()
    finally:
        layer.close()
    path = _flown_path(flown, FRAME)
    assert len(path) == 2, flown
    assert math.hypot(path[0][0] - turned[0], path[0][1] - turned[1]) < 20.0  # a frame at 18 m/s is 9 m
    assert math.hypot(path[1][0] - 1500.0, path[1][1] - 800.0) < 1.0
    assert flown[-1].command != NAV_RETURN_TO_LAUNCH  # it never went home
    # the item it never reached (0, 2000) is not in the flown mission
    assert all(math.hypot(e - 0.0, n - 2000.0) > 500.0 for e, n in path)


def test_flown_mission_ends_where_the_aircraft_turned_home():
    """A ground station's RTL 700 m into a leg: the flown mission ends with the turn point and RTL, not the
    unreached waypoint the aircraft was flying to."""
    from cosim.flight.pointmass import PointMassFlight
    from cosim.mavlink.layer import MavlinkMissionLayer

    model = PointMassFlight(frame=FRAME, start_time=T0, forcing=None, airspeed_mps=18.0, altitude_m=100.0,
                            endurance_s=3600.0)
    layer = MavlinkMissionLayer(model, FRAME, (0.0, 0.0), area_half_size_m=5000.0, start_time=T0)
    try:
        layer.set_waypoints([Waypoint(0.0, 3000.0), Waypoint(2000.0, 3000.0)])
        f = None
        while f is None or f.north_m < 700.0:
            f = layer.step()
        assert layer.request_rtl("gcs", "test")
        turned = (f.east_m, f.north_m)
        for _ in range(300):
            if layer.step() is None:
                break
        layer.log.end_rtl = True  # (the flight would end at home; it is enough that it turned there)
        flown = layer.log.flown_items()
    finally:
        layer.close()
    path = _flown_path(flown, FRAME)
    assert flown[-1].command == NAV_RETURN_TO_LAUNCH
    assert len(path) == 1, flown
    assert math.hypot(path[0][0] - turned[0], path[0][1] - turned[1]) < 20.0


def test_mission_layer_flies_what_the_vehicle_committed_and_logs_it(tmp_path):
    from pymavlink import mavutil

    from cosim.flight.pointmass import PointMassFlight
    from cosim.mavlink.layer import MavlinkMissionLayer

    from cosim.forcing import ConstantVector, ForcingSource, log_wind_factor

    # a 6 m/s northerly crosswind at 100 m on the east-west legs: the nose crabs, the track does not
    wind = ForcingSource(ConstantVector(0.0, 0.0), ConstantVector(0.0, 6.0 / float(log_wind_factor(100.0))))
    model = PointMassFlight(frame=FRAME, start_time=T0, forcing=wind, airspeed_mps=18.0, altitude_m=100.0,
                            endurance_s=3600.0)
    layer = MavlinkMissionLayer(model, FRAME, (0.0, 0.0), area_half_size_m=3000.0, start_time=T0)
    try:
        layer.set_waypoints([Waypoint(-500.0, 0.0), Waypoint(500.0, 0.0), Waypoint(500.0, 400.0)])
        assert layer.waypoints_left == 3 and layer.mode in ("AUTO", "TAKEOFF")
        n = 0
        while layer.step() is not None and n < 2000:
            n += 1
        assert [s for _, _, s in layer.log.reached] == [1, 2, 3]
        layer.set_waypoints([Waypoint(0.0, 800.0)])  # a replan
        for _ in range(20):
            layer.step()
        assert len(layer.log.uploads) == 2
        assert layer.gcs.download()[1].command == NAV_WAYPOINT
        flown = layer.log.flown_items()
        # the replan's upload restates the same speed: the flown mission keeps one speed change
        assert [it.command for it in flown] == [DO_CHANGE_SPEED, 16, 16, 16, 16]
    finally:
        layer.close()
    path = layer.tlog.write(tmp_path / "flight.tlog")
    mlog = mavutil.mavlink_connection(str(path))
    kinds = {}
    last_t = 0.0
    pos = []
    vehicle_seqs = []
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        if m.get_srcSystem() == 1:
            vehicle_seqs.append(m.get_seq())
        kinds[m.get_type()] = kinds.get(m.get_type(), 0) + 1
        assert m._timestamp >= last_t
        last_t = m._timestamp
        if m.get_type() == "GLOBAL_POSITION_INT":
            pos.append(m)
    assert kinds["MISSION_ITEM_INT"] >= 5 and kinds["GLOBAL_POSITION_INT"] > 100
    # the reported velocity points where the aircraft goes (its track), not where the nose points
    crab = []
    chords = []
    for a, b in zip(pos, pos[1:]):
        e0, n0 = FRAME.to_local(a.lat * 1e-7, a.lon * 1e-7)
        e1, n1 = FRAME.to_local(b.lat * 1e-7, b.lon * 1e-7)
        chords.append((math.atan2(float(e1 - e0), float(n1 - n0)), b))
    for (before, _), (track, b) in zip(chords, chords[1:]):
        steady = abs(math.remainder(track - before, 2 * math.pi)) < math.radians(0.5)  # a straight leg
        if steady and abs(math.sin(track)) > 0.99 and math.hypot(b.vx, b.vy) > 1000:  # east-west, flying
            assert abs(math.remainder(math.atan2(b.vy, b.vx) - track, 2 * math.pi)) < math.radians(1.0)
            crab.append(abs(math.remainder(math.radians(b.hdg / 100.0) - track, 2 * math.pi)))
    assert len(crab) > 20 and np.median(crab) > math.radians(15.0)  # asin(6 / 18) = 19.5 deg of crab
    assert kinds["MISSION_ITEM_REACHED"] == 3 and kinds["HEARTBEAT"] >= 1
    assert last_t < time.time() - 86400  # stamps on a past date
    # every frame the vehicle sent counts in one sequence, as a ground station's link-loss figure expects
    assert len(vehicle_seqs) > 300
    assert all((b - a) % 256 == 1 for a, b in zip(vehicle_seqs, vehicle_seqs[1:]))


def test_a_transfer_holds_the_simulation_thread_and_the_layers_threads_on_one_core_then_gives_them_back():
    import threading

    from cosim.flight.pointmass import PointMassFlight
    from cosim.forcing import ConstantVector, ForcingSource
    from cosim.mavlink import affinity
    from cosim.mavlink.gcs import GcsError
    from cosim.mavlink.layer import MavlinkMissionLayer

    if not affinity.supported() or len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs Linux thread affinity (sched_setaffinity, /proc, sched_getcpu) and two allowed cores")
    mask = os.sched_getaffinity(0)
    main = threading.get_native_id()

    def model():
        calm = ForcingSource(ConstantVector(0.0, 0.0), ConstantVector(0.0, 0.0))
        return PointMassFlight(frame=FRAME, start_time=T0, forcing=calm, airspeed_mps=18.0, altitude_m=100.0,
                               endurance_s=3600.0)

    before = affinity.native_thread_ids()
    layer = MavlinkMissionLayer(model(), FRAME, (0.0, 0.0), area_half_size_m=3000.0, start_time=T0)
    try:
        helpers = set(layer.core.helpers)
        assert layer.link._thread.native_id in helpers and helpers.isdisjoint(before)
        assert len(helpers) >= 2  # the vehicle link's thread and MAVSDK's
        seen = []
        commit = layer.vehicle.on_commit

        def spy(mtype, items):  # runs on the vehicle thread, in the middle of the transfer
            seen.append((os.sched_getaffinity(main), os.sched_getaffinity(0),
                         [os.sched_getaffinity(t) for t in helpers]))
            commit(mtype, items)

        layer.vehicle.on_commit = spy
        layer.set_waypoints([Waypoint(-500.0, 0.0), Waypoint(500.0, 0.0)])
        assert len(seen) == 3  # fence, rally, mission
        for main_during, vehicle_during, helpers_during in seen:
            assert len(main_during) == 1 and main_during <= mask
            assert vehicle_during == main_during and all(h == main_during for h in helpers_during)
        # outside a transfer nothing is held: the caller's own affinity, and the same for the layer's threads
        assert os.sched_getaffinity(0) == mask
        assert all(os.sched_getaffinity(t) == mask for t in helpers)
        for _ in range(5):
            layer.step()
        layer.set_waypoints([Waypoint(0.0, 800.0)])  # a replan: one transfer, held the same way
        assert len(seen) == 4 and len(seen[-1][0]) == 1 and os.sched_getaffinity(0) == mask

        def refused(items, mission_type=MISSION):
            raise GcsError("upload refused")

        layer.gcs.upload = refused  # a transfer that fails gives the affinity back all the same
        with pytest.raises(GcsError):
            layer.set_waypoints([Waypoint(0.0, 900.0)])
        assert os.sched_getaffinity(0) == mask
        assert all(os.sched_getaffinity(t) == mask for t in helpers)
    finally:
        layer.close()

    off = MavlinkMissionLayer(model(), FRAME, (0.0, 0.0), area_half_size_m=3000.0, start_time=T0, share_core=False)
    try:
        assert not off.core.helpers
        off.set_waypoints([Waypoint(-500.0, 0.0)])
        assert os.sched_getaffinity(0) == mask
    finally:
        off.close()
    assert not layer.core.helpers  # closed: its thread ids are never pinned again (the kernel reuses them)


def test_shared_core_gives_every_thread_its_own_affinity_back_even_when_interrupted_while_pinning(monkeypatch):
    import threading

    from cosim.mavlink import affinity

    if not affinity.supported() or len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs Linux thread affinity (sched_setaffinity, /proc, sched_getcpu) and two allowed cores")
    mask = os.sched_getaffinity(0)
    core = affinity.SharedCore(True)
    stop = threading.Event()
    helper = threading.Thread(target=stop.wait)
    helper.start()
    try:
        own = {min(mask)}  # a helper whose affinity differs from the caller's gets its own back, not the caller's
        os.sched_setaffinity(helper.native_id, own)
        core.adopt_new_threads()
        assert set(core.helpers) == {helper.native_id}
        with core.transfer():
            cpu = os.sched_getaffinity(0)
            assert len(cpu) == 1 and os.sched_getaffinity(helper.native_id) == cpu
        assert os.sched_getaffinity(0) == mask and os.sched_getaffinity(helper.native_id) == own
        real = os.sched_setaffinity
        calls = []

        def interrupted(tid, cpus):  # Ctrl-C lands right after the caller was pinned, before the block runs
            real(tid, cpus)
            calls.append(tid)
            if tid == 0 and len(calls) == 2:
                raise KeyboardInterrupt

        monkeypatch.setattr(os, "sched_setaffinity", interrupted)
        with pytest.raises(KeyboardInterrupt):
            with core.transfer():
                pass
        monkeypatch.setattr(os, "sched_setaffinity", real)
        assert os.sched_getaffinity(0) == mask and os.sched_getaffinity(helper.native_id) == own
        core.release()
        with core.transfer():  # no threads left to share with: nothing is pinned
            assert os.sched_getaffinity(0) == mask
    finally:
        stop.set()
        helper.join()
        os.sched_setaffinity(0, mask)


def test_stream_packer_writes_pymavlink_bytes_for_every_stream():
    """The telemetry fast path packs exactly what pymavlink packs, extension fields left out included."""
    from cosim.mavlink.wire import StreamPacker

    ref, ours = M.MAVLink(None, srcSystem=1, srcComponent=1), M.MAVLink(None, srcSystem=1, srcComponent=1)
    packer = StreamPacker(ours)
    cases = [
        (M.MAVLink_global_position_int_message, (123456, 537228270, 71929650, 120500, 100250, -150, 1700, 3, 9012)),
        (M.MAVLink_attitude_message, (123456, 0.31, -0.05, -2.9, 0.0, 0.0, 0.0)),
        (M.MAVLink_vfr_hud_message, (18.2, 24.9, 271, 43, 120.5, -0.4)),
        (M.MAVLink_sys_status_message, (0x2F, 0x2F, 0x2F, 0, 16100, -1, 77, 0, 0, 0, 0, 0, 0)),
        (M.MAVLink_battery_status_message, (0, 0, 1, 32767, [16100] + [65535] * 9, -1, -1, 4321, 77)),
        (M.MAVLink_heartbeat_message, (1, 8, 209, 10, 4, 3)),
        (M.MAVLink_attitude_message, (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),  # an all-zero payload keeps one byte
    ]
    for _ in range(2):  # the second round crosses no boundary but checks the sequence goes on
        for cls, args in cases:
            expected = bytes(cls(*args).pack(ref))
            ref.seq = (ref.seq + 1) % 256
            assert packer.pack(cls, *args) == expected, cls.__name__
    assert ours.seq == ref.seq == 2 * len(cases)
    ours.seq = 255
    packer.pack(*cases[0][:1], *cases[0][1])
    assert ours.seq == 0
    with pytest.raises(TypeError):
        packer.pack(M.MAVLink_attitude_message, *range(8))


def test_with_seq_renumbers_a_frame_as_pymavlink_would_have_packed_it_signed_or_not():
    from cosim.mavlink.wire import with_seq

    msg = M.MAVLink_global_position_int_message(123456, 537228270, 71929650, 120500, 100250, -150, 1700, 3, 9012)
    a, b = M.MAVLink(None, srcSystem=1, srcComponent=1), M.MAVLink(None, srcSystem=1, srcComponent=1)
    a.seq, b.seq = 17, 200
    assert with_seq(bytes(msg.pack(a)), 200) == bytes(msg.pack(b))
    key = bytes(range(32))
    for mav in (a, b):
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key, True, 3
        mav.signing.timestamp = 5_000_000
    a.seq, b.seq = 17, 200
    signed = with_seq(bytes(msg.pack(a)), 200, key)
    assert signed == bytes(msg.pack(b))
    rx = M.MAVLink(None)
    rx.signing.secret_key = key
    got = rx.parse_char(signed)
    assert got is not None and got.get_seq() == 200 and got.get_signed()
    from pymavlink.dialects.v10 import common as M1

    v1 = bytes(M1.MAVLink_heartbeat_message(1, 8, 209, 10, 4, 3).pack(M1.MAVLink(None, 1, 1)))
    assert v1[0] == 0xFE and len(v1) > 12 and with_seq(v1, 3) == v1  # MAVLink 1: left alone


def test_a_live_link_numbers_its_own_frames_so_a_ground_station_sees_no_loss():
    """Mission transfers go to the mission layer's own link only; the live link's frames still count 0, 1,
    2, ... without a gap, so a ground station's packet-loss figure is the link's, not an artefact."""
    import socket
    import threading

    from cosim.flight.pointmass import PointMassFlight
    from cosim.mavlink.layer import MavlinkMissionLayer

    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # Room for every frame of the test in the socket's receive queue: on a loaded machine the reader thread
    # can be kept off a core for longer than the default queue (some 200 datagrams) lasts, and the kernel's
    # drops would look like the numbering gaps this test looks for. SO_RCVBUFFORCE (root) passes the cap.
    for option in (getattr(socket, "SO_RCVBUFFORCE", 33), socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, 1 << 24)
            break
        except OSError:
            continue
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.2)
    got: list[bytes] = []
    stop = threading.Event()

    def read():  # until the queue is empty once the layer has closed: whatever the kernel queued is read
        while True:
            try:
                got.append(sock.recv(65536))
            except socket.timeout:
                if stop.is_set():
                    return

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    model = PointMassFlight(frame=FRAME, start_time=T0, forcing=None, airspeed_mps=18.0, altitude_m=100.0,
                            endurance_s=3600.0)
    layer = MavlinkMissionLayer(model, FRAME, (0.0, 0.0), area_half_size_m=5000.0, start_time=T0,
                                live=[f"udpout:127.0.0.1:{port}"])
    try:
        layer.set_waypoints([Waypoint(0.0, 2000.0)])
        for k in range(600):
            layer.step()
            if k % 200 == 199:  # replans: mission transfers on the internal link only
                layer.set_waypoints([Waypoint(1000.0 * (k // 200), 2000.0), Waypoint(0.0, 0.0)])
    finally:
        layer.close()  # its link thread has stopped: nothing more is sent
        stop.set()
        reader.join()
        sock.close()
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    seqs = [m.get_seq() for buf in got for m in (parser.parse_buffer(buf) or []) if m.get_srcSystem() == 1]
    assert len(seqs) > 300
    assert layer.vehicle.stats["tx"] > len(seqs) + 20  # frames the live link never saw were sent
    assert seqs[0] == 0
    gaps = [(i, a, b) for i, (a, b) in enumerate(zip(seqs, seqs[1:])) if (b - a) % 256 != 1]
    assert not gaps, f"{len(gaps)} gaps in {len(seqs)} frames (index, seq, next seq): {gaps[:5]}"


# -- MAVProxy (installed separately with --no-deps; skipped when absent) ------------------------------------------
def _mavproxy() -> list[str] | None:
    exe = os.environ.get("COSIM_MAVPROXY") or shutil.which("mavproxy.py")
    for cand in filter(None, [exe]):
        if Path(cand).exists():
            py = Path(cand).parent / "python"
            return [str(py), cand] if py.exists() else [cand]
    try:
        import MAVProxy  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-m", "MAVProxy.mavproxy"]


def test_mavproxy_loads_a_wpl_file_into_our_vehicle_and_lists_it(tmp_path):
    cmd = _mavproxy()
    if cmd is None:
        pytest.skip("MAVProxy not installed (the README's test command installs it with --no-deps)")
    from cosim.export.wpl import write_wpl

    items = sample_items(5)
    wpl = write_wpl(items, tmp_path / "m.waypoints", home=(53.72, 7.19, 0.0))
    port = free_udp_port()
    v = Vehicle()
    link = UdpVehicleLink(v, [f"udpin:127.0.0.1:{port}"]).start()
    try:
        proc = subprocess.Popen(cmd + [f"--master=udpout:127.0.0.1:{port}", "--nowait",
                                       f"--state-basedir={tmp_path}"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                cwd=tmp_path, text=True)
        # generous bounds on conditions (a loaded machine starts MAVProxy slowly), never a fixed wait
        deadline = time.monotonic() + 300
        proc.stdin.write("\n")
        proc.stdin.flush()
        # wait for the link: MAVProxy's first heartbeat here, then one of ours there (the vehicle answers whoever
        # wrote to it; the --cmd route runs before the first heartbeat)
        while time.monotonic() < deadline and v.stats["rx"] == 0:
            time.sleep(0.2)
        time.sleep(2.0 * HEARTBEAT_PERIOD_S)
        next_load = 0.0
        while time.monotonic() < deadline and len(v.lists[MISSION]) != len(items) + 1:
            if time.monotonic() >= next_load:  # (again, if MAVProxy was not ready for the first)
                proc.stdin.write(f"wp load {wpl}\n")
                proc.stdin.flush()
                next_load = time.monotonic() + 30.0
            time.sleep(0.2)
        proc.stdin.write(f"wp save {tmp_path / 'back.txt'}\n")
        proc.stdin.flush()
        while time.monotonic() < deadline and not (tmp_path / "back.txt").exists():
            time.sleep(0.2)
        time.sleep(0.5)
        proc.stdin.write("exit\n")
        proc.stdin.flush()
        try:
            out, _ = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    finally:
        link.close()
    # MAVProxy sends the file's line 0 (home) as seq 0 to a generic vehicle: home + our items
    assert len(v.lists[MISSION]) == len(items) + 1, out[-2000:]
    for got, want in zip(v.lists[MISSION][1:], items):
        assert got.command == want.command and abs(got.x - want.x) <= 1 and abs(got.y - want.y) <= 1
    back = (tmp_path / "back.txt").read_text().splitlines()
    assert back[0].startswith("QGC WPL 110") and len(back) == len(items) + 2  # + header + home


def test_flown_mission_keeps_a_speed_change_once_and_every_real_change():
    """Three uploads at 18, 18 and 22 m/s, replanned in AUTO half way along a leg each time: the flown
    mission says 18 once, then 22 where it changed, with the turn points between."""
    from cosim.mavlink.layer import Activation, MissionLog

    log = MissionLog(FRAME, (0.0, 0.0), 0.0, 18.0)
    for k, v in enumerate((18.0, 18.0, 22.0)):
        log.uploads.append((100.0 * k, waypoints_to_items([Waypoint(0.0, 1000.0 * (k + 1))], FRAME, 100.0, v)))
        log.activations.append(Activation(100.0 * k, k, 0, None if k == 0 else 0.0, None if k == 0 else 500.0 * k,
                                          100.0, mode="AUTO"))
    flown = log.flown_items()
    speeds = [it.param2 for it in flown if it.command == DO_CHANGE_SPEED]
    assert speeds == [18.0, 22.0]
    assert [it.command for it in flown] == [DO_CHANGE_SPEED, 16, 16, DO_CHANGE_SPEED, 16]
    assert [it.seq for it in flown] == list(range(len(flown)))


def _log_with(uploads):
    from cosim.mavlink.layer import MissionLog

    log = MissionLog(FRAME, (0.0, 0.0), 0.0, 18.0)
    for t, items in uploads:
        log.uploads.append((t, items))
    return log


def _wp(e, n, z=100.0):
    lat, lon = FRAME.to_latlon(e, n)
    return Item(0, 6, NAV_WAYPOINT, param4=float("nan"), x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=z)


def test_a_turn_point_flies_at_the_height_the_aircraft_had_there_in_the_relative_frame():
    """Turning home half way down a landing approach (the leg's item is a NAV_LAND at 0 m, in an absolute
    frame): the turn point is at the 60 m the aircraft had, above home, not at the land point's 0 m."""
    from cosim.mavlink.layer import Activation

    land = dataclasses.replace(_wp(0.0, 3000.0, 0.0), frame=0, command=21)
    log = _log_with([(0.0, [_wp(0.0, 1000.0), land])])
    log.activations.append(Activation(0.0, 0, 0))
    log.reached.append((60.0, 0, 0))
    log.departures.append((120.0, 0.0, 2000.0, 60.0, "RTL"))
    log.end_rtl = True
    flown = log.flown_items()
    assert [it.command for it in flown] == [NAV_WAYPOINT, NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH]
    turn = flown[1]
    assert turn.frame == 6 and turn.z == 60.0
    assert FRAME.to_local(turn.x / 1e7, turn.y / 1e7)[1] == pytest.approx(2000.0, abs=0.1)


def test_no_turn_point_for_a_replan_just_past_a_waypoint_and_a_cut_loiter_keeps_its_time():
    from cosim.mavlink.layer import TURN_POINT_MIN_M, Activation

    loiter = dataclasses.replace(_wp(0.0, 1000.0), command=19, param1=600.0, param3=80.0)
    log = _log_with([(0.0, [_wp(0.0, 500.0), loiter, _wp(0.0, 3000.0)]), (250.0, [_wp(900.0, 1000.0)])])
    log.activations.append(Activation(0.0, 0, 0))
    log.reached += [(28.0, 0, 0), (100.0, 0, 1)]  # on the loiter from 100 s; the replan comes at 250 s
    log.activations.append(Activation(250.0, 1, 0, 0.0, 1000.0 + 0.5 * TURN_POINT_MIN_M, 100.0, "AUTO"))
    flown = log.flown_items()
    assert [it.command for it in flown] == [NAV_WAYPOINT, 19, NAV_WAYPOINT]  # no turn point beside the loiter
    assert flown[1].param1 == 150.0  # loitered 150 s of its 600
    assert FRAME.to_local(flown[2].x / 1e7, flown[2].y / 1e7)[0] == pytest.approx(900.0, abs=0.1)


def test_a_ground_stations_rtl_then_auto_keeps_where_it_turned_home_and_where_it_resumed():
    from cosim.mavlink.layer import Activation

    log = _log_with([(0.0, [_wp(0.0, 4000.0), _wp(2000.0, 4000.0)])])
    log.activations.append(Activation(0.0, 0, 0))
    log.departures.append((100.0, 0.0, 1800.0, 100.0, "RTL"))  # turned home 1.8 km up the first leg
    log.activations.append(Activation(200.0, 0, 0, 0.0, 600.0, 100.0, "AUTO"))  # resumed 1.2 km closer to home
    log.reached += [(400.0, 0, 0)]
    flown = log.flown_items()
    pts = _flown_path(flown, FRAME)
    assert [round(n) for _, n in pts] == [1800, 600, 4000, 4000]
    assert [round(e) for e, _ in pts] == [0, 0, 0, 2000]
