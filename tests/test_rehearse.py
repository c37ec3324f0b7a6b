"""Rehearsal: a .plan we write flies with JSBSim and reports; a bad plan stops with one ScenarioError."""

from __future__ import annotations

import json

import pytest

from cosim.export.plan import write_plan
from cosim.geo import LocalFrame
from cosim.mission import waypoints_to_items
from cosim.rehearse import rehearse
from cosim.scenario import ScenarioError, load
from planners.base import Waypoint


def test_rehearse_flies_a_plan_and_reports(tmp_path):
    sc = load("scenarios/demo.toml")
    fr = LocalFrame(53.72, 7.19)
    its = waypoints_to_items([Waypoint(-600, 300), Waypoint(600, 300), Waypoint(600, 600)], fr, 100.0, 18.0)
    plan = write_plan(tmp_path / "r.plan", its, (53.72, 7.19, 0.0), 18.0)
    rep = rehearse(plan, sc, tmp_path / "out")
    assert rep["items_reached"] == 3 and rep["energy_used_wh"] > 0 and rep["area_swept_km2"] > 0
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["duration_s"] == rep["duration_s"]
    assert (tmp_path / "out" / "track.csv").exists()


def test_rehearse_rejects_a_bad_plan(tmp_path):
    p = tmp_path / "bad.plan"
    p.write_text("{")
    with pytest.raises(ScenarioError):
        rehearse(p, load("scenarios/demo.toml"))
