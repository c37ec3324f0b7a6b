"""Camera footprints and the detection model.

A footprint is the patch of sea one sensor frame sees, in the local frame. The grid flight model's
footprint is its cell (an axis-aligned square); attitude-true footprints of the flying models are
polygons. Detection is cookie-cutter: inside the footprint a present target is detected with
POD = 1 - miss probability, outside never.

The attitude-true footprints are on the co-simulation's per-frame path (two frames a second for hours,
each tested against every unfound target's 10,000 particles), so their geometry and the containment test
are compiled (numba, cached on disk) with the same arithmetic, in the same order, as the plain float
definitions, and a `TiledCloud` lets a frame read only the particles that can be near the footprint.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cosim.jit import jit


def nadir_footprint_side_m(altitude_m: float, fov_deg: float) -> float:
    """Side of the square seen straight down from `altitude_m` with a square field of view `fov_deg`."""
    return 2.0 * altitude_m * math.tan(math.radians(fov_deg) / 2.0)


@dataclass(frozen=True)
class RectFootprint:
    """Axis-aligned rectangle [east0, east1) x [north0, north1) in metres."""

    east0_m: float
    east1_m: float
    north0_m: float
    north1_m: float

    @classmethod
    def square(cls, centre_east_m: float, centre_north_m: float, side_m: float) -> "RectFootprint":
        h = side_m / 2.0
        return cls(centre_east_m - h, centre_east_m + h, centre_north_m - h, centre_north_m + h)

    @property
    def area_m2(self) -> float:
        return (self.east1_m - self.east0_m) * (self.north1_m - self.north0_m)

    def contains(self, east_m, north_m):
        e, n = np.asarray(east_m), np.asarray(north_m)
        return (e >= self.east0_m) & (e < self.east1_m) & (n >= self.north0_m) & (n < self.north1_m)

    def corners(self) -> np.ndarray:
        return np.array([[self.east0_m, self.north0_m], [self.east1_m, self.north0_m],
                         [self.east1_m, self.north1_m], [self.east0_m, self.north1_m]])


class Detector:
    """Cookie-cutter detection with a miss probability, drawing from the sensor stream."""

    def __init__(self, pod: float, rng: np.random.Generator):
        if not 0.0 <= pod <= 1.0:
            raise ValueError(f"POD must be in [0, 1], got {pod}")
        self.pod = pod
        self.rng = rng

    def detect(self, target_inside: bool) -> bool:
        if not target_inside or self.pod <= 0.0:
            return False
        if self.pod >= 1.0:
            return True
        return bool(self.rng.random() < self.pod)


# --- Attitude-true footprints -------------------------------------------------------------------------
#
# Frames: the local frame is east/north metres (x east, y north). The maths uses NED (north, east, down)
# because the aerospace Euler angles are defined there; the two differ only in the order of the first two
# axes. The sea is the plane down = 0; the aircraft is at down = -alt_m.

MOUNTINGS = ("strapdown", "gimbal")
_RANGE_POLYGON_SIDES = 64  # range limit of a degraded frame: an inscribed 64-gon, at most 0.12 % short of R


def _dcm_rows(roll_rad: float, pitch_rad: float, yaw_rad: float) -> list[list[float]]:
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    ct, st = math.cos(pitch_rad), math.sin(pitch_rad)
    cp, sp = math.cos(yaw_rad), math.sin(yaw_rad)
    return [[ct * cp, sr * st * cp - cr * sp, cr * st * cp + sr * sp],
            [ct * sp, sr * st * sp + cr * cp, cr * st * sp - sr * cp],
            [-st, sr * ct, cr * ct]]


def dcm_body_to_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Direction cosine matrix C_nb taking body-frame vectors to NED, aerospace Z-Y-X Euler angles.

        C_nb = Rz(yaw) Ry(pitch) Rx(roll)
             = [[ c_t c_p,  s_r s_t c_p - c_r s_p,  c_r s_t c_p + s_r s_p],
                [ c_t s_p,  s_r s_t s_p + c_r c_p,  c_r s_t s_p - s_r c_p],
                [ -s_t,     s_r c_t,                c_r c_t            ]]

    with r = roll, t = pitch, p = yaw (heading, clockwise from north). Body x forward, y right, z down:
    positive roll is right wing down, positive pitch nose up.
    """
    return np.array(_dcm_rows(roll_rad, pitch_rad, yaw_rad))


def camera_corner_rays_body(hfov_deg: float, vfov_deg: float) -> np.ndarray:
    """The four corner rays of a camera looking along body z (down), as rows (x, y, z) in the body frame.

    The horizontal field of view spans body y (across track, along the wings), the vertical one body x
    (along track): corner = (+-tan(vfov/2), +-tan(hfov/2), 1). Order: forward-left, aft-left, aft-right,
    forward-right, which walks the rim once (the polygon's orientation is fixed later).
    """
    tv = math.tan(math.radians(vfov_deg) / 2.0)
    th = math.tan(math.radians(hfov_deg) / 2.0)
    return np.array([[tv, -th, 1.0], [-tv, -th, 1.0], [-tv, th, 1.0], [tv, th, 1.0]])


@functools.lru_cache(maxsize=64)
def _corner_rays_body(hfov_deg: float, vfov_deg: float) -> np.ndarray:
    """`camera_corner_rays_body`, made once per field of view (read-only: it is shared)."""
    rays = camera_corner_rays_body(hfov_deg, vfov_deg)
    rays.flags.writeable = False
    return rays


@dataclass(frozen=True, eq=False)
class GroundProjection:
    """Where one camera frame meets the sea.

    `corners_en` is a convex polygon (rows east, north) of what the camera sees within range: the four
    ray-plane intersections in a normal frame; when a corner ray misses the sea or lands beyond the
    maximum range the frame is `degraded` and the polygon is the visible region cut at that range (more
    than four vertices, or none when nothing of the sea is in view). `boresight_en` is where the optical
    axis meets the sea (the principal point), clipped to the same range. Always finite.
    """

    corners_en: np.ndarray
    boresight_en: np.ndarray
    degraded: bool
    max_range_m: float


def _clip_convex(poly: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """Keep the part of convex polygon `poly` (rows x, y) where a x + b y + c >= 0 (Sutherland-Hodgman)."""
    if len(poly) == 0:
        return poly
    s = poly[:, 0] * a + poly[:, 1] * b + c
    out = []
    k = len(poly)
    for i in range(k):
        j = (i + 1) % k
        if s[i] >= 0.0:
            out.append(poly[i])
        if (s[i] >= 0.0) != (s[j] >= 0.0):
            f = s[i] / (s[i] - s[j])
            out.append(poly[i] + f * (poly[j] - poly[i]))
    return np.array(out).reshape(-1, 2)


def _clip_to_range(d_north: float, d_east: float, d_down: float, alt_m: float,
                   range_m: float) -> tuple[float, float]:
    """Ground point (north, east offsets from nadir) of ray d (NED), or range_m along its bearing if it
    misses the sea or lands further; straight up has no bearing and gives the nadir."""
    hor = math.hypot(d_north, d_east)
    if d_down > 0.0 and alt_m * hor <= range_m * d_down:
        return alt_m * d_north / d_down, alt_m * d_east / d_down
    if hor == 0.0:
        return 0.0, 0.0
    return range_m * d_north / hor, range_m * d_east / hor


def project_footprint(east_m: float, north_m: float, alt_m: float, roll_rad: float, pitch_rad: float,
                      yaw_rad: float, hfov_deg: float, vfov_deg: float, mounting: str = "strapdown",
                      max_range_factor: float = 10.0) -> GroundProjection:
    """Project a nadir camera's field of view onto the sea from the aircraft's pose.

    Each corner ray d_b (body frame, see `camera_corner_rays_body`) is turned to NED, d = C_nb d_b, and
    meets the sea plane (down = 0, aircraft at down = -h) at parameter s = h / d_down:

        north = north_0 + h d_north / d_down,   east = east_0 + h d_east / d_down   (needs d_down > 0)

    The section of a convex pyramid by a plane is convex, so the four points are the whole footprint.
    Closed forms for a level heading-north aircraft in a roll phi with across-track half-fov a: the
    principal point is h tan(phi) to the LEFT of track for a right bank (the belly faces outward of the
    turn), the edges at h tan(phi - a) and h tan(phi + a) to the left, each of half-length
    h tan(vfov/2) cos(a) / cos(phi -+ a).

    `mounting`: "strapdown" fixes the camera to the airframe (the footprint moves and stretches with bank
    and pitch); "gimbal" is a roll/pitch-stabilised mount that keeps the camera straight down with the
    image rows across the heading, so only yaw (and position) moves the footprint -- as strapdown at zero
    roll and pitch.

    A corner ray at or above the horizon never meets the sea, and one landing beyond R = max_range_factor
    x h sees it too obliquely to trust a cookie-cutter detection. Then the frame is flagged degraded and
    the footprint is the exact visible region cut at range R: the disc of radius R about the nadir
    (an inscribed polygon, so never larger than the disc) clipped by the four half-planes where
    the pyramid's side planes cross the sea, n_i . (g - p) >= 0 with n_i = d_i x d_{i+1} pointing
    inward. A pose at or below the sea or not finite gives an empty degraded footprint.
    """
    if mounting not in MOUNTINGS:
        raise ValueError(f"camera mounting must be one of {', '.join(MOUNTINGS)}; got '{mounting}'")
    corners, bore, degraded, range_m = _project(east_m, north_m, alt_m, roll_rad, pitch_rad, yaw_rad,
                                                hfov_deg, vfov_deg, mounting, max_range_factor)
    return GroundProjection(corners, np.array(bore), degraded, range_m)


def _project(east_m, north_m, alt_m, roll_rad, pitch_rad, yaw_rad, hfov_deg, vfov_deg, mounting,
             max_range_factor, boresight: bool = True) -> tuple[np.ndarray, tuple | None, bool, float]:
    """`project_footprint`'s work: (corners, boresight (east, north) or None if not asked, degraded,
    range). It runs once per sensor frame, so the scalar work is plain floats and compiled code; numpy
    does the ray rotation (one product, the same call as ever, so the corners are bit for bit the same)
    and the rare degraded clip."""
    pose = (east_m, north_m, alt_m, roll_rad, pitch_rad, yaw_rad)
    if not all(math.isfinite(v) for v in pose) or alt_m <= 0.0:
        # No sea in view, and no garbage either: an empty footprint leaves the belief untouched.
        finite = math.isfinite(east_m) and math.isfinite(north_m)
        return np.empty((0, 2)), ((east_m, north_m) if finite else (0.0, 0.0)), True, 0.0
    range_m = max_range_factor * alt_m
    if mounting == "gimbal":
        roll_rad = pitch_rad = 0.0
    rows = _dcm_rows(roll_rad, pitch_rad, yaw_rad)
    c_nb = np.array(rows)
    rays = _corner_rays_body(hfov_deg, vfov_deg) @ c_nb.T  # rows: corner rays in NED
    horizontal = np.hypot(rays[:, 0], rays[:, 1])
    bore = None
    if boresight:  # the optical axis is body z
        bore_n, bore_e = _clip_to_range(rows[0][2], rows[1][2], rows[2][2], alt_m, range_m)
        bore = (east_m + bore_e, north_m + bore_n)
    corners, hit = _ray_corners(rays, horizontal, float(east_m), float(north_m), float(alt_m), float(range_m))
    if hit:
        return corners, bore, False, range_m
    # Degraded: the range polygon (east, north offsets from nadir) cut by the pyramid's four side planes.
    # A ground point g = nadir + (de, dn) seen from p = nadir + (0, 0, -h) lies inside side i when
    # n_i . (dn, de, h) >= 0; with fov < 180 deg the four half-spaces bound just the forward nappe.
    b = c_nb[:, 2]
    angles = np.arange(_RANGE_POLYGON_SIDES) * (2.0 * math.pi / _RANGE_POLYGON_SIDES)
    region = np.column_stack([range_m * np.cos(angles), range_m * np.sin(angles)])
    for i in range(4):
        n_i = np.cross(rays[i], rays[(i + 1) % 4])
        if n_i @ b < 0.0:
            n_i = -n_i
        region = _clip_convex(region, n_i[1], n_i[0], n_i[2] * alt_m)
    if len(region) < 3:
        region = np.empty((0, 2))
    return region + [east_m, north_m], bore, True, range_m


@jit()
def _ray_corners(rays, horizontal, east_m, north_m, alt_m, range_m):
    """Where the four rays (rows north, east, down) meet the sea, rows (east, north), and whether all of
    them do within range. Compares h |d_hor| <= R d_down rather than dividing, so a ray at the horizon
    never makes an infinity."""
    out = np.empty((4, 2))
    for i in range(4):
        dn, de, dd = rays[i, 0], rays[i, 1], rays[i, 2]
        if not (dd > 0.0 and alt_m * horizontal[i] <= range_m * dd):
            return out, False
        out[i, 0] = east_m + alt_m * de / dd
        out[i, 1] = north_m + alt_m * dn / dd
    return out, True


@jit()
def _hull(p):
    """Andrew's monotone chain on rows (east, north): the hull, counter-clockwise, collinear points
    dropped. Sort by (east, north) (stable, so of equal points the first is kept), build the lower and
    upper chains keeping only left turns (cross product > 0). O(n log n)."""
    order = np.argsort(p[:, 1], kind="mergesort")
    order = order[np.argsort(p[order, 0], kind="mergesort")]
    q = np.empty_like(p)
    m = 0
    for i in order:
        if m == 0 or p[i, 0] != q[m - 1, 0] or p[i, 1] != q[m - 1, 1]:
            q[m] = p[i]
            m += 1
    if m < 3:
        return q[:m].copy()
    chain = np.empty((2 * m, 2))
    c = 0
    for sweep in range(2):  # lower chain left to right, then upper chain right to left
        start = c
        for r in range(m):
            i = r if sweep == 0 else m - 1 - r
            x, y = q[i, 0], q[i, 1]
            while c - start >= 2:
                ox, oy, ax, ay = chain[c - 2, 0], chain[c - 2, 1], chain[c - 1, 0], chain[c - 1, 1]
                if (ax - ox) * (y - oy) - (ay - oy) * (x - ox) > 0.0:
                    break
                c -= 1
            chain[c, 0], chain[c, 1] = x, y
            c += 1
        c -= 1  # each chain's last point starts the other
    return chain[:c].copy()


def convex_hull_en(points) -> np.ndarray:
    """Convex hull of points (rows east, north), counter-clockwise, collinear points dropped.

    Andrew's monotone chain: sort by (east, north), build the lower and upper chains keeping only left
    turns (cross product > 0). O(n log n); n is at most a few dozen here.
    """
    pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return np.empty((0, 2))
    return _hull(pts)


# --- Convex polygons for the compiled test ---------------------------------------------------------
#
# A convex footprint is handed to the kernels as one float64 array: its bounding box (east lo, east hi,
# north lo, north hi), then (nx, ny, c) per edge with n the inward edge normal, so the open interior is
# lo < p < hi and nx e + ny n > c for every edge. A footprint without area has the empty box
# (+inf, -inf, +inf, -inf). A NewCoverage appends its previous footprint's array after `split`: inside the
# first, not inside the second. The arithmetic is the same expressions, in the same order, as the plain
# float and numpy code it replaced (numba fuses no multiply-adds without fastmath), so the footprints and
# the sets inside are bit for bit the same.

@jit()
def _polygon_setup(v):
    """A convex polygon's vertices counter-clockwise (a copy of rows v, reversed if they ran clockwise),
    twice its area, its kernel array (above) and whether it is convex (every turn left, to 1e-9 of the
    longest edge squared)."""
    k = v.shape[0]
    area2 = 0.0
    if k >= 3:
        # shoelace about a vertex: no cancellation 20 km from the origin
        x0, y0 = v[0, 0], v[0, 1]
        for i in range(k):
            j = i + 1 if i + 1 < k else 0
            area2 += (v[i, 0] - x0) * (v[j, 1] - y0) - (v[j, 0] - x0) * (v[i, 1] - y0)
    w = np.empty_like(v)
    if area2 < 0.0:  # make it counter-clockwise so the inward normal is the left normal
        for i in range(k):
            w[i] = v[k - 1 - i]
        area2 = -area2
    else:
        w[:] = v
    d = np.empty_like(w)
    for i in range(k):
        j = i + 1 if i + 1 < k else 0
        d[i, 0], d[i, 1] = w[j, 0] - w[i, 0], w[j, 1] - w[i, 1]
    convex = True
    if k >= 3:
        big = 0.0
        for i in range(k):
            big = max(big, abs(d[i, 0]), abs(d[i, 1]))
        tol = -1e-9 * (big * big)
        for i in range(k):
            j = i + 1 if i + 1 < k else 0
            if d[i, 0] * d[j, 1] - d[i, 1] * d[j, 0] < tol:
                convex = False
    if area2 / 2.0 > 0.0:
        g = np.empty(4 + 3 * k)
        g[0], g[1], g[2], g[3] = w[:, 0].min(), w[:, 0].max(), w[:, 1].min(), w[:, 1].max()
        for i in range(k):
            # inward (left) normal of the edge and its offset: inside <=> nx e + ny n > c
            g[4 + 3 * i] = -d[i, 1]
            g[5 + 3 * i] = d[i, 0]
            g[6 + 3 * i] = -d[i, 1] * w[i, 0] + d[i, 0] * w[i, 1]
    else:
        g = np.array([np.inf, -np.inf, np.inf, -np.inf])
    return w, area2, g, convex


@jit()
def _coverage_geometry(before, now):
    """One frame's NewCoverage in one call: the hull of both frames' corners and the previous footprint,
    each as `_polygon_setup`, and the NewCoverage's kernel array and split."""
    hull = _hull(np.concatenate((before, now)))
    hv, ha2, hg, h_convex = _polygon_setup(hull)
    pv, pa2, pg, p_convex = _polygon_setup(before)
    # a previous footprint without area contains nothing, so it takes nothing away
    g = np.concatenate((hg, pg)) if pa2 / 2.0 > 0.0 else hg.copy()
    return hv, ha2, hg, pv, pa2, pg, g, hg.shape[0], h_convex and p_convex


_NOT_CONVEX = "PolygonFootprint needs a convex polygon; take convex_hull_en(corners) if the hull is what is meant"


# --- The containment test, compiled ------------------------------------------------------------------

_KERNEL_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


@jit(inline="always")
def _mark_convex(e, n, g, lo, hi, flag):
    """flag[q] = whether (e[q], n[q]) is in the open interior of the polygon g[lo:hi]. Edge by edge over
    all the points, every comparison made: the loops vectorise, and near a footprint a point is inside
    about as often as not, where a branch per comparison would mispredict."""
    lo_e, hi_e, lo_n, hi_n = g[lo], g[lo + 1], g[lo + 2], g[lo + 3]
    for q in range(e.shape[0]):
        flag[q] = (e[q] > lo_e) & (e[q] < hi_e) & (n[q] > lo_n) & (n[q] < hi_n)
    for i in range(lo + 4, hi, 3):
        nx, ny, c = g[i], g[i + 1], g[i + 2]
        for q in range(e.shape[0]):
            flag[q] &= e[q] * nx + n[q] * ny > c


@jit()
def _inside(e, n, g, split):
    """The test: whether each (e[q], n[q]) (float64) is in the first polygon of `g` and not in the
    second, if there is one; uint8 flags."""
    inside = np.empty(e.shape[0], np.uint8)
    _mark_convex(e, n, g, 0, split, inside)
    if split < g.shape[0]:
        before = np.empty(e.shape[0], np.uint8)
        _mark_convex(e, n, g, split, g.shape[0], before)
        for q in range(e.shape[0]):
            inside[q] &= 1 - before[q]
    return inside


@jit()
def _point_inside(e, n, g, split):
    pt_e, pt_n = np.empty(1), np.empty(1)
    pt_e[0], pt_n[0] = e, n
    return _inside(pt_e, pt_n, g, split)[0] == 1


@jit(inline="always")
def _prefilter_box(g, rows):
    """The footprint's box widened by a relative 1e-6 (more than float32's rounding) and rounded to the
    rows' precision, so comparing positions in that precision keeps every particle the float64 box keeps."""
    real = rows.dtype.type
    return (real(g[0] - 1e-6 * abs(g[0]) - 1e-30), real(g[1] + 1e-6 * abs(g[1]) + 1e-30),
            real(g[2] - 1e-6 * abs(g[2]) - 1e-30), real(g[3] + 1e-6 * abs(g[3]) + 1e-30))


@jit(inline="always")
def _inside_of(e0, n0, e1, n1, f, candidates, count, g, split):
    """The exact stage: those of the first `count` candidates (indices into the rows) inside at f, in
    the candidates' order."""
    e, n = np.empty(count), np.empty(count)
    for q in range(count):
        j = candidates[q]
        e[q] = np.float64(e0[j] + f * (e1[j] - e0[j]))
        n[q] = np.float64(n0[j] + f * (n1[j] - n0[j]))
    inside = _inside(e, n, g, split)
    out = np.empty(count, np.int64)
    m = 0
    for q in range(count):
        out[m] = candidates[q]
        m += inside[q]
    return out[:m]


@jit()
def _indices_inside(e0, n0, e1, n1, frac, g, split):
    """Indices j with p_j = p0_j + frac (p1_j - p0_j) inside (`_inside`), ascending.

    The positions are formed in the arrays' precision (frac rounded to it, as numpy forms
    `e0 + frac * (e1 - e0)` for a Python float frac), then widened to float64 for the test. A box pass in
    the arrays' precision (`_prefilter_box`) rejects nearly every particle of a cloud much larger than the
    footprint and vectorises; its candidates, gathered eight flags at a time, take the exact test.
    """
    count = e0.shape[0]
    if not g[0] < g[1]:  # the empty box: nothing is inside
        return np.empty(0, np.int64)
    real = e0.dtype.type
    f = real(frac)
    lo_e, hi_e, lo_n, hi_n = _prefilter_box(g, e0)
    words = (count + 7) // 8
    box = np.zeros(8 * words, np.uint8)
    for j in range(count):
        e = e0[j] + f * (e1[j] - e0[j])
        n = n0[j] + f * (n1[j] - n0[j])
        box[j] = (e >= lo_e) & (e <= hi_e) & (n >= lo_n) & (n <= hi_n)
    flags8 = box.view(np.uint64)
    candidates = np.empty(count + 8, np.int64)  # + 8: every particle of an eight is written, the boxed kept
    c = 0
    for w in range(words):
        if flags8[w]:
            for j in range(8 * w, 8 * w + 8):
                candidates[c] = j
                c += box[j]
    return _inside_of(e0, n0, e1, n1, f, candidates, c, g, split)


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
        if not (rows[0].dtype in _KERNEL_DTYPES and all(a.dtype == rows[0].dtype for a in rows)):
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
        if not (e0.dtype in _KERNEL_DTYPES and n0.dtype == e0.dtype and e1.dtype == e0.dtype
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


@dataclass(frozen=True)
class Pose:
    """Aircraft position (local metres, altitude above the sea) and Z-Y-X attitude (yaw = heading)."""

    east_m: float
    north_m: float
    alt_m: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0

    @classmethod
    def of_frame(cls, frame) -> "Pose":
        """From a flight `Frame`; its heading is taken as the nose direction (yaw), not the track, since
        the camera is fixed to the nose whatever the wind does to the track."""
        return cls(frame.east_m, frame.north_m, frame.alt_m, frame.roll_rad, frame.pitch_rad,
                   frame.heading_rad)


@dataclass(frozen=True)
class Camera:
    """A nadir camera: horizontal fov across track (body y), vertical fov along track (body x)."""

    hfov_deg: float
    vfov_deg: float
    mounting: str = "strapdown"
    max_range_factor: float = 10.0  # rays landing further than this x altitude make the frame degraded

    def __post_init__(self):
        for key in ("hfov_deg", "vfov_deg"):
            v = getattr(self, key)
            if not 0.0 < v < 180.0:
                raise ValueError(f"camera {key} must be in (0, 180) degrees; got {v}")
        if self.mounting not in MOUNTINGS:
            raise ValueError(f"camera mounting must be one of {', '.join(MOUNTINGS)}; got '{self.mounting}'")
        if not self.max_range_factor > 0.0:
            raise ValueError(f"camera max_range_factor must be > 0; got {self.max_range_factor}")

    @classmethod
    def for_nadir_side(cls, side_m: float, alt_m: float, mounting: str = "strapdown") -> "Camera":
        """The square camera whose level footprint at `alt_m` is `side_m` wide: fov = 2 atan(side / 2h)."""
        fov_deg = math.degrees(2.0 * math.atan(side_m / (2.0 * alt_m)))
        return cls(fov_deg, fov_deg, mounting)

    def project(self, pose: Pose) -> GroundProjection:
        return project_footprint(pose.east_m, pose.north_m, pose.alt_m, pose.roll_rad, pose.pitch_rad,
                                 pose.yaw_rad, self.hfov_deg, self.vfov_deg, self.mounting,
                                 self.max_range_factor)

    def footprint(self, pose: Pose) -> np.ndarray:
        """Footprint corners (rows east, north); `project` also says whether the frame is degraded."""
        return self.project(pose).corners_en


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
