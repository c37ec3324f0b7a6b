"""Coverage and tiling: which particles a frame covers, once per pass, over a drifting cloud.

`NewCoverage` is what one camera frame adds (the swept hull less the previous footprint), `TiledCloud`
lets a frame read only the particles that can be near the footprint, and `BeliefCoverage` finds each
target's particles inside a footprint over a drift result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cosim.jit import KERNEL_DTYPES, jit
from cosim.sensor.camera import MOUNTINGS, Camera, GroundProjection, Pose, _project
from cosim.sensor.kernels import (_NOT_CONVEX, _coverage_geometry, _indices_inside, _inside,
                                  _inside_of, _point_inside, _polygon_setup, _prefilter_box, convex_hull_en)


# --- A drifting cloud in tiles -------------------------------------------------------------------------
#
# A 100 m footprint over a cloud of 10,000 particles a few km wide sees a handful of them, yet a pass
# over the cloud reads every position. Between two drift outputs a particle moves on a line, p(f) =
# p0 + f (p1 - p0), and that arithmetic is monotone in f even rounded (each rounding is monotone), so for
# f in [f_s, f_s+1] the computed p(f) lies between the computed p(f_s) and p(f_s+1), exactly. Sorting the
# particles into spatial tiles and keeping each tile's bounding box over each of S sub-intervals of the
# drift interval lets a frame test the few tiles whose box meets the footprint's and skip the rest.

_TILE_PARTICLES = 64
_TILE_SUBINTERVALS = 16  # a power of two, so the sub-interval ends s / S are exact in float32


@jit()
def _tile_cloud(e0, n0, e1, n1, per_tile, subintervals):
    """Tiles of `per_tile` particles: sorted into strips by east at mid-interval, each strip by north;
    returns (order, starts, boxes [subinterval, tile, (e lo, e hi, n lo, n hi)])."""
    count = e0.shape[0]
    real = e0.dtype.type
    half = real(0.5)
    mid_e = np.empty(count, e0.dtype)
    mid_n = np.empty(count, e0.dtype)
    for j in range(count):
        mid_e[j] = e0[j] + half * (e1[j] - e0[j])
        mid_n[j] = n0[j] + half * (n1[j] - n0[j])
    order = np.argsort(mid_e, kind="mergesort")
    tiles = (count + per_tile - 1) // per_tile
    strips = max(1, int(round(math.sqrt(tiles))))
    strip_len = per_tile * max(1, (tiles + strips - 1) // strips)  # whole tiles: none spans two strips
    for a in range(0, count, strip_len):
        b = min(a + strip_len, count)
        part = order[a:b]
        order[a:b] = part[np.argsort(mid_n[part], kind="mergesort")]
    starts = np.empty(tiles + 1, np.int64)
    for t in range(tiles):
        starts[t] = t * per_tile
    starts[tiles] = count
    boxes = np.empty((subintervals, tiles, 4))
    for s in range(subintervals):
        for t in range(tiles):
            boxes[s, t, 0], boxes[s, t, 1] = np.inf, -np.inf
            boxes[s, t, 2], boxes[s, t, 3] = np.inf, -np.inf
    for t in range(tiles):
        for j in order[starts[t]:starts[t + 1]]:
            for s in range(subintervals + 1):
                f = real(s / subintervals)
                e = np.float64(e0[j] + f * (e1[j] - e0[j]))
                n = np.float64(n0[j] + f * (n1[j] - n0[j]))
                for r in (s - 1, s):
                    if r < 0 or r >= subintervals:
                        continue
                    if e != e or n != n:  # not a number: no box holds it, so the tile is always searched
                        boxes[r, t, 0], boxes[r, t, 1] = -np.inf, np.inf
                        boxes[r, t, 2], boxes[r, t, 3] = -np.inf, np.inf
                        continue
                    boxes[r, t, 0] = min(boxes[r, t, 0], e)
                    boxes[r, t, 1] = max(boxes[r, t, 1], e)
                    boxes[r, t, 2] = min(boxes[r, t, 2], n)
                    boxes[r, t, 3] = max(boxes[r, t, 3], n)
    return order, starts, boxes


@jit()
def _indices_inside_tiled(e0, n0, e1, n1, order, starts, boxes, frac, g, split):
    """`_indices_inside` over the tiles whose box for frac's sub-interval meets the footprint's box;
    frac in [0, 1]. e0 .. n1 are in tile order; the indices returned are the original ones, ascending."""
    if not g[0] < g[1]:
        return np.empty(0, np.int64)
    real = e0.dtype.type
    f = real(frac)
    if f == 0.0:  # exactly the first output, as DriftResult.positions takes it
        e1, n1 = e0, n0
    lo_e, hi_e, lo_n, hi_n = _prefilter_box(g, e0)
    subintervals = boxes.shape[0]
    s = min(int(np.float64(f) * subintervals), subintervals - 1)
    near = np.empty(starts.shape[0] - 1, np.bool_)
    room = 0
    for t in range(starts.shape[0] - 1):
        near[t] = ((boxes[s, t, 1] > g[0]) & (boxes[s, t, 0] < g[1])
                   & (boxes[s, t, 3] > g[2]) & (boxes[s, t, 2] < g[3]))
        room += near[t] * (starts[t + 1] - starts[t])
    if room == 0:  # far from the cloud, or in a gap of it
        return np.empty(0, np.int64)
    candidates = np.empty(room, np.int64)
    c = 0
    for t in range(starts.shape[0] - 1):
        if near[t]:
            for j in range(starts[t], starts[t + 1]):
                e = e0[j] + f * (e1[j] - e0[j])
                n = n0[j] + f * (n1[j] - n0[j])
                candidates[c] = j
                c += (e >= lo_e) & (e <= hi_e) & (n >= lo_n) & (n <= hi_n)
    return np.sort(order[_inside_of(e0, n0, e1, n1, f, candidates, c, g, split)])


class TiledCloud:
    """One target's particles over one drift interval (outputs i and i + 1, `DriftResult.rows`), in
    spatial tiles with a bounding box per tile and sub-interval (see above), for
    `footprint.indices_inside_tiled`. Made once per interval (a few ms for 10,000 particles); the rows
    are one float dtype, float32 or float64 (anything else is taken as float64)."""

    def __init__(self, e0, n0, e1, n1):
        rows = [np.asarray(a) for a in (e0, n0, e1, n1)]
        if not (rows[0].dtype in KERNEL_DTYPES and all(a.dtype == rows[0].dtype for a in rows)):
            rows = [a.astype(float) for a in rows]
        self.rows = tuple(np.ascontiguousarray(a) for a in rows)
        self.order, self.starts, self.boxes = _tile_cloud(*self.rows, _TILE_PARTICLES, _TILE_SUBINTERVALS)
        self.tiled_rows = tuple(a[self.order] for a in self.rows)


class BeliefCoverage:
    """Which of each target's belief particles a footprint covers, over a drift result (`DriftResult`).

    A camera footprint (one with `indices_inside_tiled`) tests the particles in tiles of the current drift
    interval, interpolating only the few near it; the tiles are made once per target and interval. Any other
    footprint (the grid's cells) tests all the interpolated positions."""

    def __init__(self, result):
        self._result = result
        self._clouds: dict[int, tuple[int, TiledCloud]] = {}  # target -> (drift interval, its tiles)

    def covered(self, k: int, fp, t_s: float):
        """(inside, seen): target k's particles inside fp at t_s (indices, or a mask for untiled footprints),
        and whether there are any; `inside` is what `Belief.observe` takes."""
        if hasattr(fp, "indices_inside_tiled"):
            i, frac = self._result.bracket(t_s)
            cloud = self._clouds.get(k)
            if cloud is None or cloud[0] != i:
                cloud = self._clouds[k] = (i, TiledCloud(*self._result.rows(k, i)))
            inside = fp.indices_inside_tiled(cloud[1], frac)
            return inside, inside.size > 0
        inside = fp.contains(*self._result.positions(k, t_s))
        return inside, bool(inside.any())

    def positions_of(self, k: int, idx: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(east_m, north_m) of target k's particles `idx` at t_s, as `DriftResult.positions` forms them."""
        i, frac = self._result.bracket(t_s)
        e0, n0, e1, n1 = self._result.rows(k, i)
        if frac == 0.0:
            return e0[idx].astype(float), n0[idx].astype(float)
        e0, n0 = e0[idx], n0[idx]
        return (e0 + frac * (e1[idx] - e0)).astype(float), (n0 + frac * (n1[idx] - n0)).astype(float)


class _ConvexTest:
    """The tests of a convex footprint (PolygonFootprint) or of a frame's new coverage (NewCoverage), all
    through the same compiled test (`_inside`) on `_kernel` = (the footprint's array, split)."""

    _kernel: tuple[np.ndarray, int]

    def contains(self, east_m, north_m):
        """Boolean mask (the shape of the broadcast inputs) of the points in the open interior."""
        e, n = np.asarray(east_m, dtype=float), np.asarray(north_m, dtype=float)
        if e.shape != n.shape:
            e, n = np.broadcast_arrays(e, n)
        shape = e.shape
        e, n = e.ravel(), n.ravel()
        g, split = self._kernel
        inside = np.zeros(e.size, dtype=bool)
        inside[_indices_inside(e, n, e, n, 0.0, g, split)] = True
        return inside.reshape(shape)

    def contains_point(self, east_m: float, north_m: float) -> bool:
        """`contains` for one point, as a bool (the truth check of every frame)."""
        g, split = self._kernel
        return bool(_point_inside(float(east_m), float(north_m), g, split))

    def indices_inside(self, e0, n0, e1, n1, frac: float) -> np.ndarray:
        """Indices (ascending) of the particles inside when particle j is at p0_j + frac (p1_j - p0_j).

        With the rows of `DriftResult.rows(k, i)` and frac of `DriftResult.bracket` this is
        `flatnonzero(contains(*positions))`, bit for bit, without making the positions: one pass over the
        particles. The rows are 1-d arrays of one float dtype (float32 or float64, the precision the
        positions are formed in; anything else is taken as float64)."""
        if not (e0.dtype in KERNEL_DTYPES and n0.dtype == e0.dtype and e1.dtype == e0.dtype
                and n1.dtype == e0.dtype):
            e0, n0, e1, n1 = (np.asarray(a, dtype=float) for a in (e0, n0, e1, n1))
        if frac == 0.0:  # exactly the first output, as DriftResult.positions takes it
            e1, n1 = e0, n0
        g, split = self._kernel
        return _indices_inside(e0, n0, e1, n1, frac, g, split)

    def indices_inside_tiled(self, cloud: TiledCloud, frac: float) -> np.ndarray:
        """`indices_inside(*cloud.rows, frac)`, searching only the tiles that can hold a particle inside
        (the loop's path: a few hundred particles read instead of the cloud)."""
        if not 0.0 <= frac <= 1.0:  # outside the interval the tiles' boxes say nothing
            return self.indices_inside(*cloud.rows, frac)
        g, split = self._kernel
        return _indices_inside_tiled(*cloud.tiled_rows, cloud.order, cloud.starts, cloud.boxes, frac, g, split)


class PolygonFootprint(_ConvexTest):
    """A convex polygon footprint in metres; same interface as `RectFootprint`.

    `contains` is the open interior (a point on an edge or vertex is outside, as shapely's `contains`).
    The test is compiled (numba), not shapely: a bounding-box pass, then for the few candidates one
    half-plane per edge, n_i . p > c_i with n_i the inward edge normal. On 20,000 points it takes 11-65 us
    (spread 2 km down to 60 m about a 100 m footprint), 1.5-2.5x less than the numpy formulation it
    replaced and 15-40x less than shapely.contains_xy on a prepared polygon (benchmarks/bench_sensor.py).
    Convexity is what makes the half-plane test exact, so a non-convex outline is refused.
    """

    def __init__(self, corners, degraded: bool = False):
        v = np.ascontiguousarray(corners, dtype=float).reshape(-1, 2)
        if not np.isfinite(v).all():
            raise ValueError("footprint corners must be finite")
        w, area2, g, convex = _polygon_setup(v)
        if not convex:
            raise ValueError(_NOT_CONVEX)
        self._set(w, area2, g, degraded)

    @classmethod
    def _made(cls, w: np.ndarray, area2: float, g: np.ndarray, degraded: bool) -> "PolygonFootprint":
        """From `_polygon_setup`'s results (the hot path makes them for two polygons in one call)."""
        fp = cls.__new__(cls)
        fp._set(w, area2, g, degraded)
        return fp

    def _set(self, w, area2, g, degraded) -> None:
        self._v = w
        self._area_m2 = area2 / 2.0
        self.degraded = bool(degraded)
        self._kernel = (g, g.shape[0])
        self._polygon = None

    @property
    def area_m2(self) -> float:
        return self._area_m2

    def corners(self) -> np.ndarray:
        """Vertices, counter-clockwise, rows (east, north)."""
        return self._v.copy()

    @property
    def polygon(self):
        """The footprint as a shapely Polygon (for export and plots; the hot path does not use it)."""
        if self._polygon is None:
            import shapely

            self._polygon = shapely.Polygon(self._v) if len(self._v) >= 3 else shapely.Polygon()
        return self._polygon

    def __repr__(self) -> str:
        return (f"PolygonFootprint({len(self._v)} vertices, {self._area_m2:.1f} m2"
                f"{', degraded' if self.degraded else ''})")


def swept_footprint(prev_corners, corners, degraded: bool = False) -> PolygonFootprint:
    """What the camera swept between two frames: the convex hull of both frames' corners.

    For a constant attitude and straight flight the hull is exactly the swept region (the Minkowski sum
    of the footprint and the displacement), so frames 9 m apart leave no strip however short the
    footprint. When the attitude changes it is not exact either way. It overclaims the wedges a rotating or
    swinging footprint never covers, and it misses the slivers where a corner's arc bulges past its chord
    (a sagitta of r (1 - cos(dpsi / 2)), 0.7 m for the far corner of a strapdown footprint 220 m from the
    turn centre at 9 deg per frame). Measured against a 200-step sweep at 100 m, 53 deg fov, 18 m/s, 2 Hz
    (tests/test_sensor.py): a steady 30 deg turn overclaims 2.3 % and misses 0.13 %; a 60 deg/s roll-in
    overclaims 8 % and misses nothing. The union of the two frames alone would miss 1.7 % of the turn's
    sweep, in a strip. The overclaim falls as 1/n with n sensor frames per interval, so a faster sensor
    rate is the cure if manoeuvres matter. The exact union would be non-convex and need shapely on the
    hot path (15-40x slower than the compiled convex test).
    """
    pts = np.concatenate([np.asarray(prev_corners, dtype=float).reshape(-1, 2),
                          np.asarray(corners, dtype=float).reshape(-1, 2)])
    return PolygonFootprint(convex_hull_en(pts), degraded=degraded)


def frame_footprint(camera: Camera, prev_pose: Pose | None, pose: Pose) -> PolygonFootprint:
    """The footprint one sensor frame credits: swept from the previous frame's pose to this one.

    Degraded if either end is. With no previous frame (the first of a flight) it is this frame alone.
    """
    now = camera.project(pose)
    if prev_pose is None:
        return PolygonFootprint(now.corners_en, degraded=now.degraded)
    before = camera.project(prev_pose)
    return swept_footprint(before.corners_en, now.corners_en, degraded=before.degraded or now.degraded)


@dataclass(frozen=True)
class NewCoverage(_ConvexTest):
    """What one sensor frame adds: the footprint swept since the last frame minus the last frame's own
    footprint.

    Frames at 2 Hz overlap by most of a footprint, so crediting the whole swept hull every frame would
    look at each particle (and draw a detection for the truth) about footprint-length / (V dt) times per
    pass, turning any miss probability into almost certain detection. Crediting only the new area gives
    one look per pass, as the grid model's one look per cell. The previous footprint lies inside the hull,
    so the new area is exactly area(hull) - area(previous). `contains` (and `indices_inside`) is the open
    interior of the hull less the open interior of the previous footprint, in one compiled pass.
    """

    swept: PolygonFootprint
    previous: PolygonFootprint | None

    @property
    def degraded(self) -> bool:
        return self.swept.degraded

    @property
    def area_m2(self) -> float:
        prev = self.previous.area_m2 if self.previous is not None else 0.0
        return max(0.0, self.swept.area_m2 - prev)

    @cached_property
    def _kernel(self) -> tuple[np.ndarray, int]:
        g, split = self.swept._kernel
        # a previous footprint without area contains nothing, so it takes nothing away
        if self.previous is not None and self.previous.area_m2 > 0.0:
            g = np.concatenate((g, self.previous._kernel[0]))
        return g, split

    def corners(self) -> np.ndarray:
        return self.swept.corners()


def _new_coverage(before: np.ndarray, before_degraded: bool, now: np.ndarray, now_degraded: bool) -> NewCoverage:
    """NewCoverage of a frame from the two projections' corners (float64 rows east, north)."""
    hv, ha2, hg, pv, pa2, pg, g, split, convex = _coverage_geometry(before, now)
    if not convex:
        raise ValueError(_NOT_CONVEX)
    coverage = NewCoverage(PolygonFootprint._made(hv, ha2, hg, before_degraded or now_degraded),
                           PolygonFootprint._made(pv, pa2, pg, before_degraded))
    coverage.__dict__["_kernel"] = (g, split)  # made in the same call: fill the cached_property
    return coverage


def frame_coverage(camera: Camera, prev_pose: Pose | None, pose: Pose,
                   prev_projection: GroundProjection | None = None) -> tuple[NewCoverage, GroundProjection]:
    """The area one sensor frame newly covers (see NewCoverage), and this frame's projection so the next
    frame can reuse it as its `prev_projection` instead of projecting the same pose again."""
    now = camera.project(pose)
    if prev_pose is None:
        return NewCoverage(PolygonFootprint(now.corners_en, degraded=now.degraded), None), now
    before = prev_projection if prev_projection is not None else camera.project(prev_pose)
    corners = [np.ascontiguousarray(p.corners_en, dtype=float).reshape(-1, 2) for p in (before, now)]
    return _new_coverage(corners[0], before.degraded, corners[1], now.degraded), now


def coverage_footprint_fn(camera: Camera):
    """The `footprint_fn(prev_pose, pose)` the flying models call once per sensor frame: what the camera
    newly covers since the previous frame (NewCoverage, as `frame_coverage`). Poses are any objects with
    east_m, north_m, alt_m, roll_rad, pitch_rad, yaw_rad; each pose is projected once (the last projection
    is reused as the next frame's previous one)."""
    if camera.mounting not in MOUNTINGS:
        raise ValueError(f"camera mounting must be one of {', '.join(MOUNTINGS)}; got '{camera.mounting}'")
    optics = (camera.hfov_deg, camera.vfov_deg, camera.mounting, camera.max_range_factor)
    last: dict = {}

    def project(p: tuple) -> tuple[np.ndarray, bool]:
        corners, _, degraded, _ = _project(*p, *optics, boresight=False)
        return corners, degraded

    def footprint(prev, pose) -> NewCoverage:
        cur = (pose.east_m, pose.north_m, pose.alt_m, pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
        corners, degraded = project(cur)
        if prev is None or prev is pose:
            return NewCoverage(PolygonFootprint(corners, degraded=degraded), None)
        before = (prev.east_m, prev.north_m, prev.alt_m, prev.roll_rad, prev.pitch_rad, prev.yaw_rad)
        b_corners, b_degraded = last["projection"] if last.get("pose") == before else project(before)
        last["pose"], last["projection"] = cur, (corners, degraded)
        return _new_coverage(b_corners, b_degraded, corners, degraded)

    return footprint
