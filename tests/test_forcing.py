"""Forcing: the synthetic field against its closed forms, the OpenDrift readers against the aircraft's
view of the same source, real forecast files, and the errors a user can cause."""

from __future__ import annotations

import logging
import math
import warnings
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
import pytest

from cosim import forcing
from cosim.scenario import Scenario, ScenarioError

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "forcing"
AROME = DATA / "AROME_MetCoOp_00_DEF_20160114_subset.nc"
NORDIC = DATA / "Nordic_subset.nc"

UTC = timezone.utc
T0 = datetime(2024, 6, 1, 6, 0, tzinfo=UTC)
# Open water in the German Bight, between Helgoland and Sylt.
LAT, LON = 54.5, 7.6


def scenario(forcing_cfg: dict | None = None, source: Path | None = None, **top) -> Scenario:
    data = {
        "start_time": T0,
        "takeoff": {"lat_deg": LAT, "lon_deg": LON},
        "targets": {"distance_m": 2000.0},
        "forcing": forcing_cfg or {},
        **top,
    }
    if source is not None:
        data["source"] = str(source)
    return Scenario.model_validate(data)


def needs_data():
    if not DATA.is_dir():
        pytest.skip(f"real forcing test data not found at {DATA}")


# --------------------------------------------------------------------------------------------------
# Meteorological convention


def test_wind_from_west_blows_east():
    east, north = forcing.met_to_vector(10.0, 270.0)
    assert east > 0 and abs(east - 10.0) < 1e-12
    assert abs(north) < 1e-9


@pytest.mark.parametrize("from_deg, towards", [(0.0, (0, -1)), (90.0, (-1, 0)), (180.0, (0, 1)),
                                               (225.0, (math.sqrt(0.5), math.sqrt(0.5)))])
def test_met_to_vector_quadrants(from_deg, towards):
    east, north = forcing.met_to_vector(4.0, from_deg)
    assert east == pytest.approx(4.0 * towards[0], abs=1e-9)
    assert north == pytest.approx(4.0 * towards[1], abs=1e-9)


def test_met_vector_round_trip():
    speed = np.array([0.5, 3.0, 7.0, 12.0, 25.0])
    from_deg = np.array([0.0, 45.0, 181.0, 270.0, 359.5])
    s, d = forcing.vector_to_met(*forcing.met_to_vector(speed, from_deg))
    np.testing.assert_allclose(s, speed, rtol=1e-12)
    np.testing.assert_allclose(d, from_deg, atol=1e-9)
    assert forcing.vector_to_met(0.0, 0.0) == (0.0, 0.0)


# --------------------------------------------------------------------------------------------------
# Synthetic tide and wind


def tide_only(src, t):
    """Tidal part of the synthetic current (total minus residual)."""
    cfg = scenario().forcing.synthetic
    e, n = src.current_at(t, LAT, LON)
    return e - cfg.residual_east_mps, n - cfg.residual_north_mps


def test_m2_period():
    assert forcing.M2_PERIOD_S / 3600.0 == pytest.approx(12.4206, abs=1e-4)


def test_tide_repeats_after_one_period_and_reverses_after_half():
    src = forcing.build(scenario())
    period = timedelta(seconds=forcing.M2_PERIOD_S)
    for k in range(7):
        t = T0 + timedelta(hours=1.7 * k)
        e0, n0 = src.current_at(t, LAT, LON)
        e1, n1 = src.current_at(t + period, LAT, LON)
        assert (e1, n1) == pytest.approx((e0, n0), abs=1e-9)
        te0, tn0 = tide_only(src, t)
        te1, tn1 = tide_only(src, t + period / 2)
        assert (te1, tn1) == pytest.approx((-te0, -tn0), abs=1e-9)
        assert math.hypot(te0, tn0) > 0.1  # not trivially zero


def test_tide_speed_extremes_are_the_semi_axes():
    cfg = {"synthetic": {"tide_major_mps": 0.8, "tide_minor_mps": 0.25, "tide_major_axis_deg": 120.0,
                         "tide_phase_deg": 33.0}}
    src = forcing.build(scenario(cfg))
    times = [T0 + timedelta(seconds=s) for s in np.linspace(0, forcing.M2_PERIOD_S, 4001)]
    res = np.array([[0.04], [0.03]])
    tide = np.array([src.current_at(t, LAT, LON) for t in times]).T - res
    speed = np.hypot(*tide)
    assert speed.max() == pytest.approx(0.8, rel=1e-5)
    assert speed.min() == pytest.approx(0.25, rel=1e-4)
    # At the speed maximum the current runs along the major axis (either way).
    i = int(np.argmax(speed))
    axis_deg = math.degrees(math.atan2(tide[0, i], tide[1, i])) % 180.0
    assert axis_deg == pytest.approx(120.0, abs=0.2)


def test_residual_is_the_mean_over_a_period():
    cfg = {"synthetic": {"residual_east_mps": 0.07, "residual_north_mps": -0.02}}
    src = forcing.build(scenario(cfg))
    n = 64  # equally spaced samples average a sinusoid to zero exactly
    times = [T0 + timedelta(seconds=forcing.M2_PERIOD_S * k / n) for k in range(n)]
    mean = np.array([src.current_at(t, LAT, LON) for t in times]).mean(axis=0)
    assert mean == pytest.approx((0.07, -0.02), abs=1e-9)


def test_tide_phase_does_not_depend_on_the_scenario_start():
    a = forcing.build(scenario())
    b = forcing.build(scenario(start_time=T0 + timedelta(hours=5)))
    t = T0 + timedelta(hours=7)
    assert a.current_at(t, LAT, LON) == b.current_at(t, LAT, LON)


def test_synthetic_wind_swings_and_veers_within_bounds():
    cfg = {"synthetic": {"wind_speed_mps": 8.0, "wind_speed_swing_mps": 3.0, "wind_from_deg": 240.0,
                         "wind_veer_deg": 30.0, "wind_period_h": 10.0}}
    src = forcing.build(scenario(cfg))
    times = [T0 + timedelta(hours=h) for h in np.linspace(0, 10, 401)]
    east, north = np.array([src.wind10_at(t, LAT, LON) for t in times]).T
    speed, from_deg = forcing.vector_to_met(east, north)
    assert speed.min() == pytest.approx(5.0, abs=1e-3) and speed.max() == pytest.approx(11.0, abs=1e-3)
    assert from_deg.min() == pytest.approx(210.0, abs=0.05) and from_deg.max() == pytest.approx(270.0, abs=0.05)
    # In phase: strongest when veered furthest.
    assert from_deg[np.argmax(speed)] == pytest.approx(270.0, abs=0.05)


def test_steady_synthetic_wind_from_west_blows_east():
    cfg = {"synthetic": {"wind_speed_mps": 6.0, "wind_speed_swing_mps": 0.0, "wind_from_deg": 270.0,
                         "wind_veer_deg": 0.0}}
    east, north = forcing.build(scenario(cfg)).wind10_at(T0, LAT, LON)
    assert east == pytest.approx(6.0, abs=1e-12) and abs(north) < 1e-9


def test_the_last_one_point_wind_is_remembered_and_never_stale():
    """A flight model asks one point three times per wind update (aircraft, way home, turbulence): the
    field is evaluated once, a new time or place is evaluated afresh, and the one-point answer is the
    array path's value to the last bit."""
    cfg = {"synthetic": {"wind_speed_mps": 8.0, "wind_speed_swing_mps": 3.0, "wind_from_deg": 240.0,
                         "wind_veer_deg": 30.0, "wind_period_h": 2.0}}
    src = forcing.build(scenario(cfg))
    field = src.wind
    calls = []

    class Counting:
        kind = field.kind

        def at(self, time, lat_deg, lon_deg):
            calls.append((time, lat_deg, lon_deg))
            return field.at(time, lat_deg, lon_deg)

    src.wind = Counting()
    t1 = T0 + timedelta(minutes=20)
    a = src.wind10_at(t1, LAT, LON)
    assert src.wind10_at(t1, LAT, LON) == a and src.wind_at_altitude(t1, LAT, LON, 100.0) is not None
    assert len(calls) == 1
    b = src.wind10_at(t1 + timedelta(seconds=5), LAT, LON)
    c = src.wind10_at(t1 + timedelta(seconds=5), LAT + 0.01, LON)
    assert len(calls) == 3 and b != a
    arrays = src.wind10_at(t1, np.array([LAT, LAT]), np.array([LON, LON]))  # arrays: never remembered
    assert len(calls) == 4 and arrays[0].shape == (2,)
    src.wind = forcing.ConstantVector(1.0, 2.0)  # another field answers the same point afresh
    assert src.wind10_at(t1 + timedelta(seconds=5), LAT + 0.01, LON) == (1.0, 2.0)
    assert (float(arrays[0][0]), float(arrays[1][0])) == (float(a[0]), float(a[1]))
    zero_d = field.at(t1 + timedelta(seconds=5), np.array(LAT + 0.01), np.array(LON))  # 0-d: numpy's broadcast
    assert (float(zero_d[0]), float(zero_d[1])) == (float(c[0]), float(c[1]))


def test_constant_forcing_and_array_positions():
    cfg = {"current": "constant", "wind": "constant",
           "constant": {"current_east_mps": 0.3, "current_north_mps": -0.2, "wind_speed_mps": 9.0,
                        "wind_from_deg": 270.0}}
    src = forcing.build(scenario(cfg))
    lat = np.array([54.0, 54.5, 55.0])
    lon = np.array([7.0, 7.5, 8.0])
    e, n = src.current_at(T0, lat, lon)
    assert e.shape == (3,) and np.allclose(e, 0.3) and np.allclose(n, -0.2)
    e, n = src.wind10_at(T0, lat, lon)
    assert np.allclose(e, 9.0) and np.all(np.abs(n) < 1e-9)


# --------------------------------------------------------------------------------------------------
# Wind at altitude


def test_log_law_factor_at_100_m():
    z0 = forcing.SEA_ROUGHNESS_M
    assert z0 == 0.0002
    assert forcing.log_wind_factor(100.0) == pytest.approx(math.log(100 / z0) / math.log(10 / z0), rel=1e-12)
    assert forcing.log_wind_factor(10.0) == 1.0
    assert forcing.log_wind_factor(2.0) == 1.0  # never scaled down below 10 m
    assert forcing.log_wind_factor(0.0) == 1.0


def test_wind_at_altitude_scales_the_10m_wind():
    src = forcing.build(scenario())
    e10, n10 = src.wind10_at(T0, LAT, LON)
    e, n = src.wind_at_altitude(T0, LAT, LON, 100.0)
    k = math.log(100 / 0.0002) / math.log(10 / 0.0002)
    assert (e, n) == pytest.approx((e10 * k, n10 * k), rel=1e-12)
    e, n = src.wind_at_altitude(T0, np.array([LAT, LAT]), np.array([LON, LON]), np.array([5.0, 300.0]))
    assert e[0] == pytest.approx(e10) and e[1] == pytest.approx(e10 * forcing.log_wind_factor(300.0))


# --------------------------------------------------------------------------------------------------
# OpenDrift readers agree with the aircraft's view


def _naive(t: datetime) -> datetime:
    return t.astimezone(UTC).replace(tzinfo=None)


def test_readers_offer_only_their_variables_and_match_current_at():
    import pyproj

    cfg = {"current": "constant", "wind": "synthetic",
           "constant": {"current_east_mps": 0.3, "current_north_mps": -0.2}}
    src = forcing.build(scenario(cfg))
    readers = src.opendrift_readers()
    by_var = {}
    for r in readers:
        for v in ("x_sea_water_velocity", "y_sea_water_velocity", "x_wind", "y_wind"):
            if v in r.variables:
                by_var.setdefault(v, []).append(r.name)
    assert by_var == {"x_sea_water_velocity": ["cosim_constant_current"],
                      "y_sea_water_velocity": ["cosim_constant_current"],
                      "x_wind": ["cosim_synthetic_wind"], "y_wind": ["cosim_synthetic_wind"]}
    lat = np.array([54.1, 54.6, 55.2])
    lon = np.array([6.9, 7.6, 8.1])
    wind_reader = readers[1]
    for h in (0.0, 3.3, 9.1):
        t = T0 + timedelta(hours=h)
        # As OpenDrift's Environment asks: naive UTC time, rotation to latlong requested.
        env, _ = wind_reader.get_variables_interpolated(
            ["x_wind", "y_wind"], time=_naive(t), lon=lon, lat=lat, z=np.zeros(3),
            rotate_to_proj=pyproj.Proj("+proj=latlong"))
        e, n = src.wind10_at(t, lat, lon)
        np.testing.assert_allclose(env["x_wind"], e, atol=1e-6)
        np.testing.assert_allclose(env["y_wind"], n, atol=1e-6)


def _leeway_run(src, object_type: int, number: int, hours: float = 1.0, time_step_s: float = 900.0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from opendrift.models.leeway import Leeway

        model = Leeway(loglevel=logging.CRITICAL + 10, seed=1)
        for r in src.opendrift_readers():
            model.add_reader(r)
        model.seed_elements(lon=LON, lat=LAT, radius=0, number=number, time=_naive(T0),
                            object_type=object_type)
        model.run(duration=timedelta(hours=hours), time_step=timedelta(seconds=time_step_s),
                  time_step_output=timedelta(hours=hours))
    lon = np.asarray(model.result["lon"].values)[:, -1]
    lat = np.asarray(model.result["lat"].values)[:, -1]
    from cosim.geo import LocalFrame

    return LocalFrame(LAT, LON).to_local(lat, lon)


def test_opendrift_drift_equals_current_times_time():
    # SLDMB (object type 67) has no windage: the displacement is the current alone, although the
    # wind blows hard across it.
    cfg = {"current": "constant", "wind": "constant",
           "constant": {"current_east_mps": 0.3, "current_north_mps": -0.2, "wind_speed_mps": 12.0,
                        "wind_from_deg": 0.0}}
    east_m, north_m = _leeway_run(forcing.build(scenario(cfg)), object_type=67, number=3)
    np.testing.assert_allclose(east_m, 0.3 * 3600, atol=5.0)
    np.testing.assert_allclose(north_m, -0.2 * 3600, atol=5.0)


def test_opendrift_follows_the_synthetic_tide_and_the_wind_pushes_downwind():
    cfg = {"synthetic": {"wind_speed_mps": 10.0, "wind_speed_swing_mps": 0.0, "wind_from_deg": 270.0,
                         "wind_veer_deg": 0.0}}
    src = forcing.build(scenario(cfg))
    east_m, north_m = _leeway_run(src, object_type=67, number=2, hours=2.0, time_step_s=600.0)
    # Reference from current_at (the field is uniform in space). OpenDrift 1.14's Leeway moves its
    # elements by forward Euler with the current at the start of each step, whatever
    # drift:advection_scheme says, so the reference sums the same samples.
    steps = np.arange(12) * 600.0
    cur = np.array([src.current_at(T0 + timedelta(seconds=s), LAT, LON) for s in steps])
    ref_e, ref_n = cur.sum(axis=0) * 600.0
    assert math.hypot(ref_e, ref_n) > 500.0
    np.testing.assert_allclose(east_m, ref_e, atol=5.0)
    np.testing.assert_allclose(north_m, ref_n, atol=5.0)
    # A person in the water (type 1) drifts downwind in addition: wind from the west -> further east.
    pe, pn = _leeway_run(src, object_type=1, number=200, hours=2.0, time_step_s=600.0)
    assert np.mean(pe) - ref_e > 300.0  # ~0.96 % of 10 m/s over 2 h = 690 m downwind
    assert abs(np.mean(pn) - ref_n) < 200.0


# --------------------------------------------------------------------------------------------------
# Real forecast files


def test_arome_wind_matches_the_file_at_a_grid_point():
    needs_data()
    import xarray as xr
    from pyproj import Geod

    src = forcing.build(scenario({"wind": "file", "current": "synthetic",
                                  "files": [AROME.name]}, source=DATA / "scenario.toml"))
    ds = xr.open_dataset(AROME)
    j, i, k = 70, 60, 1
    lat = float(ds.latitude[j, i])
    lon = float(ds.longitude[j, i])
    t = datetime.fromisoformat(str(ds.time.values[k])[:19]).replace(tzinfo=UTC)
    u = float(ds.x_wind_10m[k, j, i])  # along the Lambert grid's x axis
    v = float(ds.y_wind_10m[k, j, i])
    # Azimuth of the grid's y axis here, from the file's own lat/lon of the next node north.
    az_deg = Geod(ellps="WGS84").inv(lon, lat, float(ds.longitude[j + 1, i]), float(ds.latitude[j + 1, i]))[0]
    a = math.radians(az_deg)
    want_e = u * math.cos(a) + v * math.sin(a)
    want_n = -u * math.sin(a) + v * math.cos(a)
    assert abs(az_deg) > 5.0  # the grid really is rotated here, so the check means something
    e, n = src.wind10_at(t, lat, lon)
    assert math.hypot(e, n) == pytest.approx(math.hypot(u, v), abs=0.02)
    assert (e, n) == pytest.approx((want_e, want_n), abs=0.05)
    # The OpenDrift reader (what the drift sees) is the file's.
    readers = src.opendrift_readers()
    assert [r.name for r in readers][0] == "cosim_synthetic_current"
    assert "x_wind" in readers[1].variables


def test_file_samples_far_apart_at_one_time_are_both_right():
    # OpenDrift caches one data block per time around the positions last asked for, and would answer
    # a far-away position at the same time from that block's edge.
    needs_data()
    sc = scenario({"wind": "file", "files": [AROME.name]}, source=DATA / "scenario.toml")
    t = datetime(2016, 1, 14, 0, 30, tzinfo=UTC)
    used, fresh = forcing.build(sc), forcing.build(sc)
    used.wind10_at(t, 61.0, 3.0)
    assert used.wind10_at(t, 63.5, 7.5) == fresh.wind10_at(t, 63.5, 7.5)


def test_nordic_roms_file_gives_a_current():
    needs_data()
    src = forcing.build(scenario({"current": "file", "wind": "synthetic", "files": [NORDIC.name]},
                                 source=DATA / "scenario.toml"))
    t = datetime(2016, 2, 3, 6, tzinfo=UTC)
    lat = np.array([67.2, 67.35, 67.5, 67.1])
    lon = np.array([13.0, 14.0, 13.5, 14.5])
    e, n = src.current_at(t, lat, lon)
    speed = np.hypot(e, n)
    assert np.all(np.isfinite(speed)) and np.all(speed < 2.0)
    assert speed.max() > 0.01 and np.ptp(e) > 0.001  # a real, varying field
    # Outside the grid: no value rather than a made-up one.
    e, n = src.current_at(t, 54.0, 7.0)
    assert np.isnan(e) and np.isnan(n)
    # Wind stays synthetic although a file is in use.
    assert src.wind10_at(t, 67.3, 14.0) == forcing.SyntheticWind(src.wind.cfg).at(t, 67.3, 14.0)


def test_file_outside_the_scenario_time_is_refused():
    needs_data()
    sc = scenario({"current": "file", "files": [NORDIC.name]}, source=DATA / "scenario.toml")
    src = forcing.build(sc)
    with pytest.raises(ScenarioError) as err:
        forcing.check_scenario_coverage(src, sc, 67.2, 67.5, 13.5, 14.5)
    assert err.value.key == "forcing.files"
    assert "Nordic_subset.nc" in err.value.message
    assert "2016-02-02T12:00Z" in err.value.message and "2024-06-01" in err.value.message
    # Inside time and area: no complaint. Outside the area: complaint.
    inside = scenario({"current": "file", "files": [NORDIC.name]}, source=DATA / "scenario.toml",
                      start_time=datetime(2016, 2, 2, 13, tzinfo=UTC), uav={"endurance_s": 7200.0})
    forcing.check_scenario_coverage(src, inside, 67.2, 67.5, 13.5, 14.5)
    with pytest.raises(ScenarioError, match="first gap"):
        forcing.check_scenario_coverage(src, inside, 60.0, 61.0, 13.5, 14.5)


# --------------------------------------------------------------------------------------------------
# Errors a user can cause


def test_missing_file(tmp_path):
    sc = scenario({"current": "file", "files": ["nowhere.nc"]}, source=tmp_path / "s.toml")
    with pytest.raises(ScenarioError) as err:
        forcing.build(sc)
    assert err.value.key == "forcing.files"
    assert str(tmp_path / "nowhere.nc") in err.value.message
    assert "not found" in err.value.message


def test_garbage_file(tmp_path):
    junk = tmp_path / "junk.nc"
    junk.write_text("this is not netCDF\n" * 50)
    sc = scenario({"wind": "file", "files": ["junk.nc"]}, source=tmp_path / "s.toml")
    with pytest.raises(ScenarioError) as err:
        forcing.build(sc)
    assert err.value.key == "forcing.files" and str(junk) in err.value.message
    assert "netCDF" in err.value.message


def test_file_without_the_asked_variable():
    needs_data()
    sc = scenario({"current": "file", "files": [AROME.name]}, source=DATA / "scenario.toml")
    with pytest.raises(ScenarioError) as err:
        forcing.build(sc)
    assert err.value.key == "forcing.files" and str(AROME) in err.value.message
    assert "eastward_sea_water_velocity" in err.value.message  # says what would be accepted


def _latlon_file(path: Path, variables: dict) -> Path:
    import xarray as xr

    t = np.array(["2024-06-01T00:00", "2024-06-01T12:00"], dtype="datetime64[ns]")
    lat = np.arange(53.0, 56.01, 0.25)
    lon = np.arange(5.0, 9.01, 0.25)
    shape = (t.size, lat.size, lon.size)
    ds = xr.Dataset({name: (("time", "lat", "lon"), np.full(shape, value), {"standard_name": std})
                     for name, (std, value) in variables.items()},
                    coords={"time": t,
                            "lat": ("lat", lat, {"standard_name": "latitude", "units": "degrees_north"}),
                            "lon": ("lon", lon, {"standard_name": "longitude", "units": "degrees_east"})})
    ds.to_netcdf(path)
    return path


def test_east_north_current_names_are_accepted(tmp_path):
    _latlon_file(tmp_path / "cur.nc", {"ue": ("eastward_sea_water_velocity", 0.25),
                                       "vn": ("northward_sea_water_velocity", -0.15)})
    src = forcing.build(scenario({"current": "file", "files": ["cur.nc"]}, source=tmp_path / "s.toml"))
    e, n = src.current_at(T0, LAT, LON)
    assert (e, n) == pytest.approx((0.25, -0.15), abs=1e-6)
    forcing.check_scenario_coverage(src, scenario(uav={"endurance_s": 3600.0}), 54.0, 55.0, 7.0, 8.0)


def test_wind_given_as_speed_and_direction_is_refused(tmp_path):
    # OpenDrift 1.14 would turn "to 90 deg" (east) into a northward wind; we refuse such files.
    _latlon_file(tmp_path / "wind.nc", {"ws": ("wind_speed", 10.0), "wd": ("wind_to_direction", 90.0)})
    with pytest.raises(ScenarioError) as err:
        forcing.build(scenario({"wind": "file", "files": ["wind.nc"]}, source=tmp_path / "s.toml"))
    assert err.value.key == "forcing.files" and "speed and direction" in err.value.message
