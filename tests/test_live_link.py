"""Live link: `cosim run --mavlink udpout:... --realtime F` lets an external ground station (here pymavlink,
as MAVProxy or QGroundControl would) see a fixed-wing autopilot, download the mission and order RTL, which
the aircraft flies: the run ends normally and its track shows RTL from the command on."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import time
from pathlib import Path

from pymavlink import mavutil

from cosim.mavlink.vehicle import free_udp_port

ROOT = Path(__file__).resolve().parent.parent
# Pointmass, a target 6 km out (the aircraft is still on its way when the RTL comes), and a short endurance
# so a run that missed the command still ends well inside the test's time.
TINY = """name = "live-link"
seed = 2
[takeoff]
lat_deg = 53.722827
lon_deg = 7.192965
[targets]
distance_m = 6000
spread_m = 200
particles = 200
[uav]
endurance_s = 1200.0
[search]
planner = "spiral"
flight = "pointmass"
"""
REALTIME = 20.0


def _recv(m, kind, deadline, cond=lambda msg: True):
    while time.monotonic() < deadline:
        msg = m.recv_match(type=kind, blocking=True, timeout=0.5)
        if msg is not None and cond(msg):
            return msg
    raise AssertionError(f"no {kind} in time")


def _download(m, deadline):
    """The mission protocol's download, as a ground station does it: list, count, each item, ACK."""
    m.mav.mission_request_list_send(1, 1, mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    count = _recv(m, "MISSION_COUNT", time.monotonic() + 2.0).count
    items = []
    for seq in range(count):
        m.mav.mission_request_int_send(1, 1, seq, mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
        items.append(_recv(m, "MISSION_ITEM_INT", time.monotonic() + 2.0, lambda msg, s=seq: msg.seq == s))
    m.mav.mission_ack_send(1, 1, mavutil.mavlink.MAV_MISSION_ACCEPTED, mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    assert time.monotonic() < deadline
    return items


def test_external_ground_station_downloads_the_mission_and_orders_rtl(tmp_path):
    port = free_udp_port()
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    (tmp_path / "tiny.toml").write_text(TINY)
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", str(tmp_path / "tiny.toml"), "--out", str(out),
                             "--no-map", "--mavlink", f"udpout:127.0.0.1:{port}", "--realtime", str(REALTIME)],
                            cwd=ROOT, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        deadline = time.monotonic() + 60.0
        hb = _recv(m, "HEARTBEAT", deadline, lambda msg: msg.get_srcSystem() == 1)
        assert hb.type == mavutil.mavlink.MAV_TYPE_FIXED_WING
        assert hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID
        # the loop uploads its first plan right after the heartbeat starts: wait until a mission is there
        items = []
        while not any(it.command == mavutil.mavlink.MAV_CMD_NAV_WAYPOINT for it in items):
            assert time.monotonic() < deadline, "no mission to download"
            items = _download(m, deadline)
        assert items[-1].command == mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
        assert [it.seq for it in items] == list(range(len(items)))
        # order RTL once the aircraft is well away from home (over home an RTL is done at once), by the
        # simulated time the position reports carry
        pos = _recv(m, "GLOBAL_POSITION_INT", deadline, lambda msg: msg.time_boot_ms >= 60_000)
        t_cmd_s = pos.time_boot_ms / 1000.0
        m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = _recv(m, "COMMAND_ACK", deadline,
                    lambda msg: msg.command == mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
        text, _ = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        m.close()
    assert proc.returncode == 0, text
    rows = list(csv.DictReader(open(out / "track.csv")))
    # position reports come once a simulated second: allow that much (plus the pacer's slack) for the command
    later = [r["mode"] for r in rows if float(r["t_s"]) > t_cmd_s + 1.0 + 2.0 * REALTIME * 0.05]
    assert later and all(mode == "RTL" for mode in later), sorted(set(later))
    assert "AUTO" in [r["mode"] for r in rows if float(r["t_s"]) < t_cmd_s]
    assert "returned home" in text or "ground station" in text, text
