"""Geometry against closed forms: the local frame, the cell grid, the footprint."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from cosim.geo import CellGrid, LocalFrame, destination, distance_m
from cosim.sensor import RectFootprint, nadir_footprint_side_m

FRAME = LocalFrame(53.722827, 7.192965)


@given(st.floats(-120_000, 120_000), st.floats(-120_000, 120_000))
@example(0.0, 0.0003538565478251898)  # a fresh clone's hypothesis run drew this one
@settings(max_examples=60, deadline=None)
def test_local_frame_round_trip(east_m, north_m):
    """Exact to 0.1 mm, except within 1 mm of the centre: PROJ's aeqd returns the centre itself for points
    within EPS10 = 1e-10 rad (0.64 mm on the earth) of it (PROJ src/projections/aeqd.cpp), so there the
    round trip lands on the centre, under 1 mm off."""
    lat, lon = FRAME.to_latlon(east_m, north_m)
    e2, n2 = FRAME.to_local(lat, lon)
    tol = 1e-4 if math.hypot(east_m, north_m) > 1e-3 else 1e-3
    assert abs(e2 - east_m) < tol and abs(n2 - north_m) < tol


@pytest.mark.parametrize("bearing_deg", [0, 45, 90, 180, 270, 333])
def test_distance_and_bearing_from_origin_are_exact(bearing_deg):
    lat, lon = destination(FRAME.lat0_deg, FRAME.lon0_deg, bearing_deg, 20_000.0)
    e, n = FRAME.to_local(lat, lon)
    assert math.hypot(e, n) == pytest.approx(20_000.0, abs=0.01)
    assert math.degrees(math.atan2(e, n)) % 360 == pytest.approx(bearing_deg % 360, abs=1e-4)


def test_a_metre_east_is_a_metre_north():
    # The paper's public code used one degree step for both axes (59 m east-west at 54 N). Here 100 m
    # east and 100 m north are both 100 m on the ground.
    lat_e, lon_e = FRAME.to_latlon(100.0, 0.0)
    lat_n, lon_n = FRAME.to_latlon(0.0, 100.0)
    assert distance_m(FRAME.lat0_deg, FRAME.lon0_deg, lat_e, lon_e) == pytest.approx(100.0, abs=1e-3)
    assert distance_m(FRAME.lat0_deg, FRAME.lon0_deg, lat_n, lon_n) == pytest.approx(100.0, abs=1e-3)
    # and in degrees they differ by 1/cos(lat), as they must
    assert (lon_e - FRAME.lon0_deg) / (lat_n - FRAME.lat0_deg) == pytest.approx(
        1 / math.cos(math.radians(53.722827)), rel=3e-3)


def test_cell_grid_indices_and_centres():
    g = CellGrid(100.0, 125_000.0)
    assert g.n_cells == 2500  # the paper's 250 km grid of 100 m cells
    i, j = g.index(0.0, 0.0)
    assert (int(i), int(j)) == (1250, 1250)
    e, n = g.centre(i, j)
    assert (float(e), float(n)) == (50.0, 50.0)
    assert g.snap(-1.0, 199.0) == (-50.0, 150.0)
    i2, j2 = g.index(e + 100.0, n)
    assert (int(i2) - int(i), int(j2) - int(j)) == (1, 0)


def test_footprint_side_from_field_of_view():
    assert nadir_footprint_side_m(100.0, 53.13) == pytest.approx(100.0, rel=1e-3)
    assert nadir_footprint_side_m(100.0, 90.0) == pytest.approx(200.0)


def test_rect_footprint_contains_half_open():
    f = RectFootprint.square(0.0, 0.0, 100.0)
    e = np.array([-50.0, 49.999, 50.0, 0.0, 0.0])
    n = np.array([0.0, 0.0, 0.0, -50.0, 50.0])
    assert f.contains(e, n).tolist() == [True, True, False, True, False]
    assert f.area_m2 == 10_000.0


def test_point_converter_matches_pyproj_to_a_centimetre_along_a_flight():
    from cosim.geo import PointConverter

    frame = LocalFrame(53.72, 7.19)
    conv = PointConverter(frame)
    rng = np.random.default_rng(5)
    e, n = 9000.0, -4000.0
    worst_m = worst_deg = 0.0
    for _ in range(3000):  # a wandering 20 km track, 0-40 m between calls
        e += float(rng.uniform(-40.0, 40.0))
        n += float(rng.uniform(-40.0, 40.0))
        lat, lon = (float(v) for v in frame.to_latlon(e, n))
        fe, fn = conv.to_local(lat, lon)
        worst_m = max(worst_m, math.hypot(fe - e, fn - n))
        flat, flon = conv.to_latlon(e, n)
        worst_deg = max(worst_deg, abs(flat - lat), abs(flon - lon))
    assert worst_m < 0.005 and worst_deg < 5e-8  # MAVLink's integer lat/lon resolve 1e-7 deg
    assert conv.to_latlon(0.0, 0.0) == pytest.approx((53.72, 7.19), abs=1e-9)  # a far jump re-references
