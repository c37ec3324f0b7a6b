"""The command line: outputs of a run, and one clear error (exit 2, nothing written) for every bad input."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from cosim import cli


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


GOOD = """
name = "cli-test"
seed = 2
[takeoff]
lat_deg = 53.722827
lon_deg = 7.192965
[targets]
count = 1
distance_m = 3000
spread_m = 300
particles = 300
[uav]
endurance_s = 1200
[search]
planner = "spiral"
"""


def test_run_writes_summary_track_and_map(tmp_path, capsys):
    sc = _write(tmp_path / "s.toml", GOOD)
    out = tmp_path / "out"
    assert cli.main(["run", str(sc), "--out", str(out), "--planner", "bnb15"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ("scenario", "seed", "planner", "flight", "targets", "found", "success_rate",
                "time_to_first_find_s", "first_target_found", "search_bound", "status", "sim_time_s",
                "wall_time_s"):
        assert key in summary
    assert summary["planner"] == "bnb15" and summary["flight"] == "grid" and summary["seed"] == 2
    rows = list(csv.DictReader(open(out / "track.csv")))
    assert {"t_s", "lat_deg", "lon_deg", "alt_m"} <= set(rows[0])
    assert float(rows[-1]["t_s"]) == pytest.approx(summary["sim_time_s"], abs=1e-3)
    assert (out / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "search-theory bound" in capsys.readouterr().out


BAD = {
    "unknown key": (GOOD.replace("spread_m", "spred_m"), "targets.spred_m", "spread_m"),
    "unknown table": (GOOD + "\n[uavv]\nx = 1\n", "uavv", "allowed keys"),
    "wrong type": (GOOD.replace("particles = 300", 'particles = "many"'), "targets.particles", "integer"),
    "out of range": (GOOD.replace("endurance_s = 1200", "endurance_s = -5"), "uav.endurance_s", "greater than"),
    "unknown planner": (GOOD.replace('planner = "spiral"', 'planner = "spirall"'), "search.planner", "bnb15"),
    "bad planner option": (GOOD + "\n[search.options.bnb]\nnodecap = 5\n", "search.options.bnb.nodecap", "node_cap"),
    "bad enum": (GOOD + '\n[forcing]\ncurrent = "tidal"\n', "forcing.current", "'synthetic'"),
    "missing forcing file": (GOOD + '\n[forcing]\ncurrent = "file"\nfiles = ["nowhere.nc"]\n', "forcing.files",
                             "nowhere.nc"),
    "target on land": (GOOD.replace("distance_m = 3000", "positions = [{lat_deg = 53.596, lon_deg = 7.206}]"),
                       "targets.positions[0]", "on land"),
    "not toml": ("this is = = not toml", None, "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_gives_one_clear_error_and_no_output(case, tmp_path, capsys):
    text, key, hint = BAD[case]
    sc = _write(tmp_path / "bad.toml", text)
    out = tmp_path / "out"
    code = cli.main(["run", str(sc), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert str(sc) in err
    if key:
        assert key in err
    assert hint in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]


def test_unreadable_forcing_file(tmp_path, capsys):
    garbage = _write(tmp_path / "garbage.nc", "not a netCDF file at all")
    sc = _write(tmp_path / "s.toml", GOOD + '\n[forcing]\ncurrent = "file"\nfiles = ["garbage.nc"]\n')
    assert cli.main(["run", str(sc), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "garbage.nc" in err and "forcing.files" in err
    assert not (tmp_path / "out").exists() and garbage.exists()


def test_bad_cli_arguments(tmp_path, capsys):
    sc = _write(tmp_path / "s.toml", GOOD)
    assert cli.main(["run", str(sc), "--planner", "nope"]) == 2
    assert "known planners" in capsys.readouterr().err
    assert cli.main(["run", str(sc), "--flight", "jet"]) == 2
    assert "available: grid" in capsys.readouterr().err
    assert cli.main(["campaign", str(sc), "--runs", "0"]) == 2
    assert cli.main(["run", str(tmp_path / "missing.toml")]) == 2
    assert "not found" in capsys.readouterr().err


def test_set_changes_one_key_for_a_run_and_names_its_own_folder(tmp_path, capsys, monkeypatch):
    sc = _write(tmp_path / "s.toml", GOOD)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(sc), "--no-map", "--set", "uav.endurance_s=600", "--set",
                     "targets.spread_m=150"]) == 0
    out = tmp_path / "runs" / "cli-test-2-spiral-uav.endurance_s=600-targets.spread_m=150"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["endurance_s"] == 600.0  # an integer for a float key is taken as that number
    assert summary["settings"]["seed_spread_m"] == 150.0
    assert cli.main(["run", str(sc), "--no-map"]) == 0  # the plain run keeps its own folder
    assert (tmp_path / "runs" / "cli-test-2-spiral" / "summary.json").exists() and out.exists()


@pytest.mark.parametrize("spec, key, value", [
    ("start_time=2024-06-01T12:00:00Z", "start_time", "2024-06-01 12:00:00+00:00"),
    ("name=2024", "name", "2024"),  # a text key keeps the text
    ("forcing.turbulence=severe", "forcing.turbulence", "severe"),
    ("uav.endurance_s=3600", "uav.endurance_s", "3600.0"),  # an integer for a float key
    ("search.connectivity=4", "search.connectivity", "4"),
])
def test_set_reads_values_as_the_toml_file_would(spec, key, value):
    from cosim import scenario

    sc = scenario.load("paper-20km")
    k, v, raw = scenario.parse_set(spec)
    got = scenario.with_setting(sc, k, v, option="--set", raw=raw)
    node = got
    for part in key.split("."):
        node = getattr(node, part)
    assert str(node) == value


def test_set_and_sweep_reach_a_planners_options_the_file_does_not_have():
    # [search.options.<planner>] is a table per planner: a key of one the file lacks makes the table (the
    # planner checks the key: tested below), so a variant needs no copy of the scenario
    from cosim import scenario

    sc = scenario.load("paper-20km")
    assert "pos-rate" not in sc.search.options
    k, v, raw = scenario.parse_set("search.options.pos-rate.wind_aware=false")
    got = scenario.with_setting(sc, k, v, option="--set", raw=raw)
    assert got.search.options["pos-rate"] == {"wind_aware": False}
    assert got.search.planner_options("pos-rate")["wind_aware"] is False
    assert sc.search.options == {}  # the loaded scenario is left as it was
    swept = [scenario.with_setting(sc, key, value, raw=r)
             for key, value, r in [("search.options.bnb50.node_cap", 1000, "1000")]]
    assert swept[0].search.options["bnb50"] == {"node_cap": 1000}
    from cosim.campaign import make_variants

    variants = make_variants([sc], ["search.options.pos-rate.wind_aware=false,true"])
    assert [v.label for v in variants] == ["search.options.pos-rate.wind_aware=false",
                                           "search.options.pos-rate.wind_aware=true"]
    assert [v.scenario.search.options["pos-rate"]["wind_aware"] for v in variants] == [False, True]


SET_BAD = {
    "unknown key": ("uav.endurance=600", "--set uav.endurance", "endurance_s"),
    "unknown table": ("uavv.x=1", "--set uavv.x", "not a table"),
    "wrong value": ("forcing.turbulence=stormy", "--set forcing.turbulence", "severe"),
    "no value": ("uav.endurance_s", "--set", "KEY=VALUE"),
    "unknown planner option": ("search.options.spiral.bogus=1", "--set search.options.spiral.bogus", "allowed:"),
    "option of no planner": ("search.options.nosuch.x=1", "--set search.options.nosuch", "known planners"),
    "below the options table": ("search.options.spiral.a.b=1", "--set search.options.spiral.a.b",
                                "not a table"),
}


@pytest.mark.parametrize("case", sorted(SET_BAD))
@pytest.mark.parametrize("command", ["run", "plan", "rehearse"])
def test_a_bad_set_is_one_error_naming_the_key_and_nothing_is_written(case, command, tmp_path, capsys):
    spec, key, hint = SET_BAD[case]
    sc = _write(tmp_path / "s.toml", GOOD)
    out = tmp_path / "out"
    argv = {"run": ["run", str(sc)], "plan": ["plan", str(sc)],
            "rehearse": ["rehearse", str(Path(__file__).parent / "data" / "plans" / "qgc" /
                                         "mendoza_relative_null_alt.plan"), "--scenario", str(sc)]}[command]
    assert cli.main(argv + ["--out", str(out), "--set", spec]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert key in err and hint in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["s.toml"]


def test_failed_run_keeps_the_earlier_results(tmp_path):
    sc = _write(tmp_path / "s.toml", GOOD)
    out = tmp_path / "out"
    assert cli.main(["run", str(sc), "--out", str(out), "--no-map"]) == 0
    before = (out / "summary.json").read_text()
    bad = _write(tmp_path / "bad.toml", GOOD.replace('planner = "spiral"', 'planner = "x"'))
    assert cli.main(["run", str(bad), "--out", str(out)]) == 2
    assert (out / "summary.json").read_text() == before


def test_console_script_exit_code(tmp_path):
    sc = _write(tmp_path / "bad.toml", GOOD.replace("spread_m", "spred_m"))
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", str(sc)], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 2
    assert "targets.spred_m" in proc.stderr and not (tmp_path / "runs").exists()


def test_campaign_prints_the_papers_table_and_stores_paired_runs(tmp_path, capsys):
    import sqlite3

    sc = _write(tmp_path / "s.toml", GOOD)
    store = tmp_path / "c.sqlite"
    assert cli.main(["campaign", str(sc), "--runs", "3", "--planners", "spiral,bnb15", "--workers", "1",
                     "--no-progress", "--store", str(store), "--out", str(tmp_path / "report")]) == 0
    text = capsys.readouterr().out
    assert "spiral" in text and "bnb15" in text and "300" in text  # the seed spread is printed
    rows = sqlite3.connect(store).execute("SELECT planner, seed, status FROM runs").fetchall()
    assert len(rows) == 6 and {r[2] for r in rows} == {"ok"}
    # paired: both planners flew the same instances
    assert sorted(r[1] for r in rows if r[0] == "spiral") == sorted(r[1] for r in rows if r[0] == "bnb15") == [0, 1, 2]
    assert (tmp_path / "report" / "runs.csv").is_file()


@pytest.mark.parametrize("case", ["target on land", "missing forcing file", "unknown key"])
def test_campaign_bad_input_is_one_error_not_failed_rows(case, tmp_path, capsys):
    text, key, hint = BAD[case]
    sc = _write(tmp_path / "bad.toml", text)
    out = tmp_path / "camp"
    store = tmp_path / "c.sqlite"
    code = cli.main(["campaign", str(sc), "--runs", "2", "--planners", "spiral", "--workers", "1",
                     "--no-progress", "--store", str(store), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and key in err and hint in err, err
    assert not out.exists() and not store.exists()


SCHEMA_ERRORS = {
    "count disagrees with positions": (
        GOOD.replace("count = 1\ndistance_m = 3000", "count = 3\npositions = [{lat_deg = 53.8, lon_deg = 7.25}]"),
        "targets", "leave 'count' out"),
    "name escapes runs/": (GOOD.replace('name = "cli-test"', 'name = "../../evil"'), "name", "matching"),
    "bool is not a count": (GOOD.replace("particles = 300", "particles = true"), "targets.particles", "integer"),
    "range names the allowed values": (GOOD.replace("endurance_s = 1200", "endurance_s = 0"), "uav.endurance_s",
                                       "allowed: a float: 0 < value <= 86400"),
    "enum names the allowed values": (GOOD + "\n[forcing]\nturbulence = \"strong\"\n", "forcing.turbulence",
                                      "'severe'"),
    "nan is refused": (GOOD + "\n[forcing.synthetic]\ntide_phase_deg = nan\n", "forcing.synthetic.tide_phase_deg",
                       "finite"),
}


@pytest.mark.parametrize("case", sorted(SCHEMA_ERRORS))
def test_schema_errors_name_key_and_allowed_values(case, tmp_path, capsys):
    text, key, hint = SCHEMA_ERRORS[case]
    sc = _write(tmp_path / "bad.toml", text)
    assert cli.main(["run", str(sc), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f": {key}:" in err and hint in err, err
    assert not (tmp_path / "out").exists()


def test_preset_keeps_its_defining_option(tmp_path):
    from cosim import scenario

    sc = scenario.load(_write(tmp_path / "s.toml", GOOD + "\n[search.options.bnb]\nsearch_time_s = 600\nnode_cap = 5000\n"
                              "\n[search.options.bnb50]\nhorizon_cells = 8\n"))
    import planners

    assert planners.make("bnb15", sc.search.planner_options("bnb15")).options.search_time_s == 900
    p50 = planners.make("bnb50", sc.search.planner_options("bnb50")).options
    assert (p50.search_time_s, p50.node_cap, p50.horizon_cells) == (3000, 5000, 8)
    assert planners.make("bnb", sc.search.planner_options("bnb")).options.search_time_s == 600


def test_same_seed_same_result_across_processes(tmp_path):
    """Two separate processes, empty caches, different hash seeds: identical summary and track."""
    import os

    sc = _write(tmp_path / "s.toml", GOOD.replace('planner = "spiral"', 'planner = "bnb15"'))
    outs = []
    for hashseed in ("1", "2"):
        out = tmp_path / f"out{hashseed}"
        env = {**os.environ, "PYTHONHASHSEED": hashseed, "COSIM_CACHE_DIR": str(tmp_path / f"cache{hashseed}")}
        proc = subprocess.run([sys.executable, "-m", "cosim", "run", str(sc), "--out", str(out), "--no-map"],
                              capture_output=True, text=True, env=env, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        summary = json.loads((out / "summary.json").read_text())
        for key in ("wall_time_s", "planner_wall_s", "drift_wall_s"):
            summary.pop(key)
        outs.append((summary, (out / "track.csv").read_text()))
    assert outs[0] == outs[1]


def test_version_and_every_argument_has_help(capsys):
    import argparse

    from cosim import __version__

    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"cosim {__version__}"
    parser = cli._parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert {"run", "rehearse", "campaign", "report", "demo", "list"} <= set(subs.choices)
    for name, sub in subs.choices.items():
        for action in sub._actions:
            assert action.help, f"cosim {name}: {action.dest} has no help"


def test_list_prints_names_from_the_real_registries(capsys):
    import planners

    from cosim import leeway
    from cosim.flight import FLIGHT_MODELS

    def listed(what):
        assert cli.main(["list", what]) == 0
        return [ln.split()[0] for ln in capsys.readouterr().out.splitlines()]

    assert listed("planners") == planners.names()
    assert listed("flights") == list(FLIGHT_MODELS)
    assert listed("detection") == ["cookie-cutter", "inverse-cube", "camera"]
    assert {"demo", "paper-10km", "paper-20km", "paper-30km"} <= set(listed("scenarios"))
    assert cli.main(["list", "objects"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(leeway.object_types())
    assert any(ln.split()[:2] == ["26", "LIFE-RAFT-NB-1"] for ln in lines)
    with pytest.raises(SystemExit) as e:
        cli.main(["list", "aircraft"])
    assert e.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_help_and_list_load_no_dask_opendrift_or_numba():
    """Building the parser, --help and `list` answer without the heavy imports (the start-up issue)."""
    code = ("import sys, contextlib, io\nfrom cosim import cli\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    for argv in (['list', 'flights'], ['list', 'objects'], ['list', 'scenarios'], ['list', 'detection']):\n"
            "        assert cli.main(argv) == 0\n"
            "    for argv in (['--help'], ['run', '--help'], ['campaign', '--help']):\n"
            "        try:\n            cli.main(argv)\n        except SystemExit:\n            pass\n"
            "heavy = ('distributed', 'dask', 'opendrift', 'numba', 'matplotlib', 'roaring_landmask', 'pandas')\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in heavy))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_land_answers_for_points_come_from_the_disk_cache(monkeypatch):
    """A second process (here: the memory cache dropped) answers a checked point without the landmask."""
    from cosim import drift as _drift

    lat, lon = [53.80, 53.596], [7.25, 7.206]  # sea, land (the target-on-land case above)
    first = _drift.on_land(lat, lon)
    assert first.tolist() == [False, True]
    monkeypatch.setattr(_drift, "_LAND_POINTS", None)

    def no_mask():
        raise AssertionError("the landmask was built for a cached point")

    monkeypatch.setattr(_drift, "landmask", no_mask)
    assert _drift.on_land(lat, lon).tolist() == [False, True]
    with pytest.raises(AssertionError, match="landmask"):
        _drift.on_land([53.81], [7.25])  # a new point does need the mask


def test_a_run_whose_drift_is_cached_loads_neither_opendrift_nor_the_landmask(tmp_path):
    import os

    sc = _write(tmp_path / "s.toml", GOOD)
    env = {**os.environ, "COSIM_CACHE_DIR": str(tmp_path / "cache")}
    code = ("import sys\nfrom cosim import cli\nassert cli.main(sys.argv[1:]) == 0\n"
            "print('MODULES', 'opendrift' in sys.modules, 'opendrift.readers.reader_global_landmask' in sys.modules)\n")
    seen = []
    for i in range(2):
        proc = subprocess.run([sys.executable, "-c", code, "run", str(sc), "--out", str(tmp_path / f"o{i}")],
                              capture_output=True, text=True, env=env, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        seen.append(proc.stdout.strip().splitlines()[-1])
        assert (tmp_path / f"o{i}" / "map.png").is_file() and (tmp_path / f"o{i}" / "probability.nc").is_file()
    assert seen == ["MODULES True True", "MODULES False False"]


def test_progress_reads_simulated_time_and_finds_from_the_truth_queries():
    """The progress bar's source: the loop asks each unfound target's truth once per frame."""
    import numpy as np

    from cosim.drift import DriftResult

    z = np.zeros((3, 4), dtype=np.float32)
    dr = DriftResult(np.array([0.0, 60.0, 120.0]), [z, z], [z, z], [np.zeros(3)] * 2, [np.zeros(3)] * 2,
                     cached=True)
    seen = []
    w = cli._watched(dr, lambda t, finds: seen.append((t, finds)))
    assert isinstance(w, DriftResult) and w.cached and w.east_m[0] is z  # shared, not copied
    for t in (0.0, 1.0, 2.0):
        w.truth(0, t), w.truth(1, t)
    for t in (3.0, 4.0):  # target 1 was found at t = 2: only target 0 is asked for
        w.truth(0, t)
    assert [t for t, _ in seen] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert [f for _, f in seen] == [0, 0, 0, 0, 1]
    assert w.truth(0, 30.0) == dr.truth(0, 30.0)
