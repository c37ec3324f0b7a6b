"""Cell paths merged into straight legs."""

from hypothesis import given, settings, strategies as st

from cosim.mission import merge_legs
from planners.base import Waypoint


def _wps(points):
    return [Waypoint(float(e), float(n)) for e, n in points]


def test_collinear_cells_become_one_leg():
    path = _wps([(100 * i, 0) for i in range(1, 8)] + [(700, 100 * j) for j in range(1, 5)])
    legs = merge_legs(path, start=(0.0, 0.0))
    assert [(w.east_m, w.north_m) for w in legs] == [(700.0, 0.0), (700.0, 400.0)]


def test_u_turn_and_loiter_are_kept():
    path = _wps([(100, 0), (200, 0), (100, 0)])
    assert len(merge_legs(path, start=(0.0, 0.0))) == 2  # the turn-back point at 200 m stays
    loiter = [Waypoint(100, 0), Waypoint(200, 0, loiter_s=60), Waypoint(300, 0)]
    assert [w.loiter_s for w in merge_legs(loiter, start=(0.0, 0.0))] == [60, 0]


@given(st.lists(st.tuples(st.integers(-5, 5), st.integers(-5, 5)), min_size=1, max_size=30))
@settings(max_examples=100, deadline=None)
def test_merged_path_passes_every_original_point(cells):
    path = _wps([(100 * i, 100 * j) for i, j in cells])
    legs = merge_legs(path, start=(0.0, 0.0))
    pts = [(0.0, 0.0)] + [(w.east_m, w.north_m) for w in legs]
    assert (legs[-1].east_m, legs[-1].north_m) == (path[-1].east_m, path[-1].north_m)

    def on_some_leg(p):
        for (ax, ay), (bx, by) in zip(pts, pts[1:]):
            cross = (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax)
            dot = (p[0] - ax) * (bx - ax) + (p[1] - ay) * (by - ay)
            if abs(cross) < 1e-6 and -1e-6 <= dot <= (bx - ax) ** 2 + (by - ay) ** 2 + 1e-6:
                return True
        return False

    assert all(on_some_leg((w.east_m, w.north_m)) for w in path)
