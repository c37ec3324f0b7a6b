"""Soak: seeded JSBSim searches in strong wind and turbulence, checked for outcomes that contradict the track.

Each run: paper-10km with one target whose truth is hidden (moved 10,000 km away, so the search flies until
a failsafe or the battery ends it), the spiral planner, the JSBSim aircraft with the 1 h battery through the
MAVLink mission layer (as `cosim run` flies), a constant wind of 6-16 m/s from one of eight directions and
light, moderate or severe Dryden turbulence, all drawn from the run's index with a numpy Generator.

A run is dishonest when its summary contradicts its track or the battery:
  * energy left < 0, or used + left != capacity;
  * status "ok" while the end reason is a failure, or "failed" without a failure;
  * "returned home" farther from home than the commander's acceptance radius;
  * a flight still in the air at the end without an end reason that says why (every flight must end).

    python benchmarks/soak_outcomes.py [--runs 100] [--particles 500]

Prints one line per run and the table of outcomes (the note of issue 9 quotes it).
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
import time

import numpy as np

from cosim import drift, loop, scenario
from cosim.autopilot.commander import HOME_ACCEPT_MARGIN_M
from cosim.autopilot.navigator import LOITER_RADIUS_M

DIRECTIONS_DEG = (0, 45, 90, 135, 180, 225, 270, 315)
TURBULENCE = ("light", "moderate", "severe")


def case(k: int) -> dict:
    rng = np.random.default_rng([9, k])
    return {"wind_mps": round(float(rng.uniform(6.0, 16.0)), 1), "from_deg": DIRECTIONS_DEG[k % 8],
            "turbulence": TURBULENCE[int(rng.integers(0, 3))], "seed": 1000 + k}


def fly(c: dict, particles: int = 500, mavlink: bool = True):
    sc = scenario.load("paper-10km").with_overrides(
        targets={"count": 1, "particles": particles},
        uav={"endurance_s": 3600.0, "start": "takeoff"},
        forcing={"wind": "constant", "current": "synthetic", "turbulence": c["turbulence"],
                 "constant": {"wind_speed_mps": c["wind_mps"], "wind_from_deg": float(c["from_deg"])}},
        search={"flight": "jsbsim", "planner": "spiral"})
    inst = drift.make_instance(sc, c["seed"])
    cloud = drift.drift(inst).blind()  # the truth is never found
    return loop.run(sc, instance=inst, drift_result=cloud, mavlink=mavlink)


def check(res) -> list[str]:
    """What in this run's summary contradicts its track or its battery (empty: honest)."""
    s = res.summary()
    bad = []
    cap, used, left = s["energy_capacity_wh"], s["energy_used_wh"], s["energy_left_wh"]
    if left is None or left < 0:
        bad.append(f"energy left {left}")
    elif abs(used + left - cap) > 1e-6:
        bad.append(f"used {used} + left {left} != capacity {cap}")
    if s["status"] == "ok" and s["failure"]:
        bad.append("status ok with a failure")
    if s["status"] == "failed" and not s["failure"]:
        bad.append("status failed without a failure")
    end_home_m = math.hypot(res.track["east_m"][-1], res.track["north_m"][-1])
    if "returned home" in (s["end_reason"] or "") and end_home_m > LOITER_RADIUS_M + HOME_ACCEPT_MARGIN_M:
        bad.append(f"returned home {end_home_m:.0f} m from home")
    if not s["end_reason"]:
        bad.append("no end reason")
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--particles", type=int, default=500)
    args = ap.parse_args(argv)
    outcomes: collections.Counter = collections.Counter()
    reserves, dishonest = [], 0
    t0 = time.perf_counter()
    for k in range(args.first, args.first + args.runs):
        c = case(k)
        res = fly(c, args.particles)
        s = res.summary()
        bad = check(res)
        dishonest += bool(bad)
        reason = s["end_reason"]
        key = reason.split(":")[0] if reason.startswith("failure") is False else reason.split(":")[1].strip()
        if reason.startswith("failure: battery exhausted"):
            key = "battery exhausted (ditched)"
        elif reason.startswith("failure: cannot return home"):
            key = "cannot return home"
        elif "returned home" in reason:
            key = reason
        outcomes[(s["status"], key)] += 1
        if "returned home" in reason:
            reserves.append(s["energy_left_wh"] / s["energy_capacity_wh"])
        end_m = math.hypot(res.track["east_m"][-1], res.track["north_m"][-1])
        print(f"{k:3d} wind {c['wind_mps']:4.1f} m/s from {c['from_deg']:3d} {c['turbulence']:8s} "
              f"{s['status']:6s} {reason[:90]:90s} t {s['sim_time_s'] / 60:5.1f} min left "
              f"{s['energy_left_wh']:6.1f} Wh end {end_m:6.0f} m from home {'DISHONEST: ' + '; '.join(bad) if bad else ''}",
              flush=True)
    n = args.runs
    print(f"\n{n} runs in {time.perf_counter() - t0:.0f} s wall; dishonest outcomes: {dishonest}")
    print(f"{'status':8s} {'outcome':45s} runs")
    for (status, key), count in sorted(outcomes.items(), key=lambda kv: -kv[1]):
        print(f"{status:8s} {key:45s} {count}")
    if reserves:
        r = np.array(reserves)
        print(f"returned home with {100 * r.min():.1f}-{100 * r.max():.1f} % of the usable energy left "
              f"(median {100 * np.median(r):.1f} %; the reserve is 20 %)")
    return 1 if dishonest else 0


if __name__ == "__main__":
    sys.exit(main())
