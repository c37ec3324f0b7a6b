"""End-to-end runs with the flying models: planners' waypoints through the autopilot, real JSBSim."""

import json
import math

import numpy as np
import pytest

from cosim import cli, drift, loop
from cosim.flight import aircraft
from cosim.flight.jsbsim import JSBSimFlight
from conftest import make_scenario

NEAR = {"distance_m": 2500, "spread_m": 300, "particles": 600}


def _hidden(sc, seed=0):
    inst = drift.make_instance(sc, seed)
    cloud = drift.run_leeway(inst).blind()  # never found: the battery ends the search
    return inst, cloud


def test_battery_limited_search_returns_home_with_the_reserve():
    sc = make_scenario(targets=NEAR, uav={"endurance_s": 3600.0}, search={"planner": "bnb15", "flight": "jsbsim"})
    inst, cloud = _hidden(sc)
    res = loop.run(sc, instance=inst, drift_result=cloud)
    battery = aircraft.battery_for_endurance(3600.0)
    assert res.status == "ok"
    assert res.end_reason == "energy reserve: returned home"
    e, n = res.track["east_m"][-1], res.track["north_m"][-1]
    assert math.hypot(e, n) < 200.0  # over home
    assert res.energy_left_wh >= battery.reserve_wh * 0.97
    assert res.energy_used_wh == pytest.approx(battery.energy_wh - res.energy_left_wh, abs=0.01)
    # the search lasted close to the variant's endurance: the energy went into flying, not idling
    assert 0.75 * 3600.0 < res.sim_time_s < 1.1 * 3600.0
    # the camera footprint follows the bank: some frames saw far more than a level 100 m footprint
    roll = np.abs(res.track["roll_rad"])
    assert roll.max() > math.radians(20)


def test_forced_dive_into_the_sea_ends_the_run_as_failed(monkeypatch, tmp_path, capsys):
    real_step = JSBSimFlight.step

    def diving(self):
        if self.t_s > 60.0:
            self.roll_override_rad = math.radians(120.0)  # roll past the vertical: the nose drops into the sea
        return real_step(self)

    monkeypatch.setattr(JSBSimFlight, "step", diving)
    sc = make_scenario(targets=NEAR, uav={"endurance_s": 3600.0}, search={"planner": "spiral", "flight": "jsbsim"})
    res = loop.run(sc)
    assert res.status == "failed" and res.failure == "sea impact"
    assert res.end_reason == "failure: sea impact"
    assert res.sim_time_s < 200.0 and res.track["alt_m"][-1] < 20.0
    # the CLI writes the failed run and says so with exit code 1 (bad input would be 2)
    src = tmp_path / "s.toml"
    src.write_text('name = "dive"\n[takeoff]\nlat_deg = 53.722827\nlon_deg = 7.192965\n'
                   '[targets]\ndistance_m = 2500\nparticles = 300\n[uav]\nendurance_s = 3600\n'
                   '[search]\nflight = "jsbsim"\n')
    assert cli.main(["run", str(src), "--out", str(tmp_path / "out"), "--no-map"]) == 1
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["failure"] == "sea impact"
    assert "FAILED" in capsys.readouterr().out


@pytest.mark.parametrize("flight", ["pointmass", "jsbsim"])
def test_flying_models_find_a_target_on_the_path(flight):
    # still water, no spread: the raft sits where the planner sends the aircraft
    sc = make_scenario(targets={"distance_m": None, "positions": [{"lat_deg": 53.76, "lon_deg": 7.19}],
                                "spread_m": 0.0, "particles": 50},
                       forcing={"current": "constant", "wind": "constant"},
                       search={"planner": "spiral", "flight": flight})
    res = loop.run(sc)
    assert res.metrics.found == [True]
    dist_m = math.hypot(*res.instance.frame.to_local(53.76, 7.19))
    # a fixed wing flies there at about its airspeed (plus the time to turn from the start heading)
    assert dist_m / 18.0 * 0.9 < res.finds[0].t_s < dist_m / 18.0 + 90.0
    cols = {"roll_rad", "pitch_rad", "energy_left_wh"}
    assert cols <= set(res.track) and len(res.footprints) == len(res.track["t_s"])
    assert res.summary()["energy_used_wh"] > 0


WARM_CHECK = """
import sys
sys.path.insert(0, {tests!r})
import numba
from cosim import loop, sensor
from cosim.autopilot import estimator, guidance
from cosim.sensor import camera, coverage, detection, kernels
from conftest import make_scenario

def signatures():
    return {{(m.__name__, n): len(d.signatures)
             for m in (sensor, camera, coverage, detection, kernels, guidance, estimator) for n, d in vars(m).items()
             if isinstance(d, numba.core.registry.CPUDispatcher)}}

loop.warm_kernels()
before = signatures()
sc = make_scenario(targets={{"distance_m": None, "positions": [{{"lat_deg": 53.76, "lon_deg": 7.19}}],
                            "spread_m": 0.0, "particles": 50}},
                   forcing={{"current": "constant", "wind": "constant"}},
                   search={{"planner": "spiral", "flight": "jsbsim", "detection": {{"model": "camera"}}}})
res = loop.run(sc)
assert res.metrics.found == [True]
after = signatures()
print({{k: (before[k], after[k]) for k in after if after[k] != before[k]}})
"""


def test_warm_kernels_leaves_nothing_for_a_run_to_compile():
    # in a fresh process, so that no earlier test has compiled the kernels already
    import subprocess
    import sys
    from pathlib import Path

    tests = str(Path(__file__).parent)
    out = subprocess.run([sys.executable, "-c", WARM_CHECK.format(tests=tests)], capture_output=True, text=True,
                         timeout=300, cwd=str(Path(tests).parent))
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "{}"  # no kernel gained a compiled signature in the run
