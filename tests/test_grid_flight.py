"""The grid flight model: neighbouring cells only, honest metres and seconds, the endurance stop."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cosim.flight.grid import GridFlight
from cosim.geo import CellGrid
from planners.base import Waypoint

GRID = CellGrid(100.0, 10_000.0)


@given(st.lists(st.tuples(st.floats(-9_000, 9_000), st.floats(-9_000, 9_000)), min_size=1, max_size=5),
       st.sampled_from([4, 8]))
@settings(max_examples=40, deadline=None)
def test_moves_are_to_neighbouring_cells_with_the_right_time(points, connectivity):
    f = GridFlight(GRID, 18.0, 1e6, connectivity=connectivity)
    f.set_waypoints([Waypoint(e, n) for e, n in points])
    prev = f.frame()
    while (fr := f.step()) is not None:
        di = round((fr.east_m - prev.east_m) / 100.0)
        dj = round((fr.north_m - prev.north_m) / 100.0)
        assert max(abs(di), abs(dj)) == 1
        if connectivity == 4:
            assert abs(di) + abs(dj) == 1
        step_m = 100.0 * math.hypot(di, dj)
        assert fr.t_s - prev.t_s == pytest.approx(step_m / 18.0)
        # the footprint is the cell the UAV is in
        assert fr.footprint.contains(fr.east_m, fr.north_m)
        assert fr.footprint.area_m2 == pytest.approx(100.0 * 100.0)
        prev = fr
    # ended in the last waypoint's cell
    assert GRID.snap(*points[-1]) == (prev.east_m, prev.north_m)


def test_diagonal_then_straight_time():
    f = GridFlight(GRID, 20.0, 1e6, connectivity=8)
    f.set_waypoints([Waypoint(350.0, 150.0)])  # 3 east, 1 north of the origin cell
    frames = []
    while (fr := f.step()) is not None:
        frames.append(fr)
    assert len(frames) == 3
    assert frames[-1].t_s == pytest.approx((math.sqrt(2) * 100 + 2 * 100) / 20.0)


def test_stops_at_the_endurance_limit():
    f = GridFlight(GRID, 10.0, 95.0)  # 10 s per cell: 9 moves fit in 95 s
    f.set_waypoints([Waypoint(5_000.0, 50.0)])
    n = 0
    while f.step() is not None:
        n += 1
    assert n == 9 and f.exhausted and f.t_s == pytest.approx(90.0)
