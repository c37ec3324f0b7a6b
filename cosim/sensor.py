"""Camera footprints and the detection model.

A footprint is the patch of sea one sensor frame sees, in the local frame. The grid flight model's
footprint is its cell (an axis-aligned square); attitude-true footprints of the flying models are
polygons. Detection is cookie-cutter: inside the footprint a present target is detected with
POD = 1 - miss probability, outside never.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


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


def dcm_body_to_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Direction cosine matrix C_nb taking body-frame vectors to NED, aerospace Z-Y-X Euler angles.

        C_nb = Rz(yaw) Ry(pitch) Rx(roll)
             = [[ c_t c_p,  s_r s_t c_p - c_r s_p,  c_r s_t c_p + s_r s_p],
                [ c_t s_p,  s_r s_t s_p + c_r c_p,  c_r s_t s_p - s_r c_p],
                [ -s_t,     s_r c_t,                c_r c_t            ]]

    with r = roll, t = pitch, p = yaw (heading, clockwise from north). Body x forward, y right, z down:
    positive roll is right wing down, positive pitch nose up.
    """
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    ct, st = math.cos(pitch_rad), math.sin(pitch_rad)
    cp, sp = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[ct * cp, sr * st * cp - cr * sp, cr * st * cp + sr * sp],
                     [ct * sp, sr * st * sp + cr * cp, cr * st * sp - sr * cp],
                     [-st, sr * ct, cr * ct]])


def camera_corner_rays_body(hfov_deg: float, vfov_deg: float) -> np.ndarray:
    """The four corner rays of a camera looking along body z (down), as rows (x, y, z) in the body frame.

    The horizontal field of view spans body y (across track, along the wings), the vertical one body x
    (along track): corner = (+-tan(vfov/2), +-tan(hfov/2), 1). Order: forward-left, aft-left, aft-right,
    forward-right, which walks the rim once (the polygon's orientation is fixed later).
    """
    tv = math.tan(math.radians(vfov_deg) / 2.0)
    th = math.tan(math.radians(hfov_deg) / 2.0)
    return np.array([[tv, -th, 1.0], [-tv, -th, 1.0], [-tv, th, 1.0], [tv, th, 1.0]])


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


def _clip_to_range(d_ned: np.ndarray, alt_m: float, range_m: float) -> np.ndarray:
    """Ground point (north, east offsets from nadir) of ray `d_ned`, or range_m along its bearing if it
    misses the sea or lands further; straight up has no bearing and gives the nadir."""
    hor = math.hypot(d_ned[0], d_ned[1])
    if d_ned[2] > 0.0 and alt_m * hor <= range_m * d_ned[2]:
        return alt_m * d_ned[:2] / d_ned[2]
    if hor == 0.0:
        return np.zeros(2)
    return range_m * d_ned[:2] / hor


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
    pose = (east_m, north_m, alt_m, roll_rad, pitch_rad, yaw_rad)
    if not all(math.isfinite(v) for v in pose) or alt_m <= 0.0:
        # No sea in view, and no garbage either: an empty footprint leaves the belief untouched.
        finite = math.isfinite(east_m) and math.isfinite(north_m)
        nadir = np.array([east_m, north_m]) if finite else np.zeros(2)
        return GroundProjection(np.empty((0, 2)), nadir, True, 0.0)
    range_m = max_range_factor * alt_m
    if mounting == "gimbal":
        roll_rad = pitch_rad = 0.0
    c_nb = dcm_body_to_ned(roll_rad, pitch_rad, yaw_rad)
    rays = camera_corner_rays_body(hfov_deg, vfov_deg) @ c_nb.T  # rows: corner rays in NED
    down = rays[:, 2]
    horizontal = np.hypot(rays[:, 0], rays[:, 1])
    # Compare h |d_hor| <= R d_down rather than dividing, so a ray at the horizon never makes an infinity.
    hits = (down > 0.0) & (alt_m * horizontal <= range_m * down)
    b = c_nb[:, 2]  # the optical axis is body z
    bore_ne = _clip_to_range(b, alt_m, range_m)
    boresight_en = np.array([east_m + bore_ne[1], north_m + bore_ne[0]])
    if hits.all():
        ne = alt_m * rays[:, :2] / down[:, None]
        corners = np.column_stack([east_m + ne[:, 1], north_m + ne[:, 0]])
        return GroundProjection(corners, boresight_en, False, range_m)
    # Degraded: the range polygon (east, north offsets from nadir) cut by the pyramid's four side planes.
    # A ground point g = nadir + (de, dn) seen from p = nadir + (0, 0, -h) lies inside side i when
    # n_i . (dn, de, h) >= 0; with fov < 180 deg the four half-spaces bound just the forward nappe.
    angles = np.arange(_RANGE_POLYGON_SIDES) * (2.0 * math.pi / _RANGE_POLYGON_SIDES)
    region = np.column_stack([range_m * np.cos(angles), range_m * np.sin(angles)])
    for i in range(4):
        n_i = np.cross(rays[i], rays[(i + 1) % 4])
        if n_i @ b < 0.0:
            n_i = -n_i
        region = _clip_convex(region, n_i[1], n_i[0], n_i[2] * alt_m)
    if len(region) < 3:
        region = np.empty((0, 2))
    return GroundProjection(region + [east_m, north_m], boresight_en, True, range_m)


def convex_hull_en(points) -> np.ndarray:
    """Convex hull of points (rows east, north), counter-clockwise, collinear points dropped.

    Andrew's monotone chain: sort by (east, north), build the lower and upper chains keeping only left
    turns (cross product > 0). O(n log n); n is at most a few dozen here.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return np.empty((0, 2))
    p = sorted(set(map(tuple, pts.tolist())))  # lexicographic, duplicates removed (10x np.unique here)
    if len(p) < 3:
        return np.array(p)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0.0:
            lower.pop()
        lower.append(q)
    upper: list = []
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0.0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])


class PolygonFootprint:
    """A convex polygon footprint in metres; same interface as `RectFootprint`.

    `contains` is the open interior (a point on an edge or vertex is outside, as shapely's `contains`).
    The test is numpy, not shapely: a bounding-box prefilter, then for the few candidates one half-plane
    per edge, n_i . p > c_i with n_i the inward edge normal. On 20,000 particles that is 26-100 us
    (spread 2 km down to 60 m about a 100 m footprint) against 0.46-0.95 ms for shapely.contains_xy on a
    prepared polygon, 10-18x (benchmarks/bench_sensor.py). Convexity is what makes the half-plane test
    exact, so a non-convex outline is refused.
    """

    def __init__(self, corners, degraded: bool = False):
        v = np.asarray(corners, dtype=float).reshape(-1, 2)
        if not np.isfinite(v).all():
            raise ValueError("footprint corners must be finite")
        # Plain floats: a footprint has 4-8 vertices (64-odd when degraded), where numpy's per-call cost
        # would dominate; this runs once per frame.
        pts = v.tolist()
        k = len(pts)
        x0, y0 = pts[0] if k else (0.0, 0.0)
        # shoelace about a vertex: no cancellation 20 km from the origin
        area2 = 0.0
        for i in range(k if k >= 3 else 0):
            (xa, ya), (xb, yb) = pts[i], pts[(i + 1) % k]
            area2 += (xa - x0) * (yb - y0) - (xb - x0) * (ya - y0)
        if area2 < 0.0:  # make it counter-clockwise so the inward normal is the left normal
            pts.reverse()
            v = v[::-1].copy()
            area2 = -area2
        d = [(pts[(i + 1) % k][0] - pts[i][0], pts[(i + 1) % k][1] - pts[i][1]) for i in range(k)]
        if k >= 3:
            scale = max(max(abs(a), abs(b)) for a, b in d) ** 2
            turns = (d[i][0] * d[(i + 1) % k][1] - d[i][1] * d[(i + 1) % k][0] for i in range(k))
            if any(t < -1e-9 * scale for t in turns):
                raise ValueError("PolygonFootprint needs a convex polygon; take convex_hull_en(corners) "
                                 "if the hull is what is meant")
        self._v = v
        self._area_m2 = area2 / 2.0
        self.degraded = bool(degraded)
        # Inward (left) normals of the CCW edges and their offsets: inside <=> nx e + ny n > c for all i.
        self._nx = [-b for a, b in d]
        self._ny = [a for a, b in d]
        self._c = [nx * p[0] + ny * p[1] for nx, ny, p in zip(self._nx, self._ny, pts)]
        if k:
            self._lo, self._hi = v.min(axis=0).tolist(), v.max(axis=0).tolist()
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

    def contains(self, east_m, north_m):
        e, n = np.asarray(east_m, dtype=float), np.asarray(north_m, dtype=float)
        if self._area_m2 <= 0.0:
            return np.zeros(np.broadcast(e, n).shape, dtype=bool)
        if e.shape != n.shape:
            e, n = np.broadcast_arrays(e, n)
        shape = e.shape
        e, n = e.ravel(), n.ravel()  # 1-d so the masked write below lands in `inside`, scalars included
        lo, hi = self._lo, self._hi
        # Most particles are far from a 100 m footprint: four comparisons reject them, and the edge tests
        # run only on the candidates (2.7x faster on a 2 km cloud).
        inside = (e > lo[0]) & (e < hi[0]) & (n > lo[1]) & (n < hi[1])
        idx = np.flatnonzero(inside)
        if idx.size:
            es, ns = e[idx], n[idx]
            ok = es * self._nx[0] + ns * self._ny[0] > self._c[0]
            for i in range(1, len(self._c)):
                ok &= es * self._nx[i] + ns * self._ny[i] > self._c[i]
            inside[idx] = ok
        return inside.reshape(shape)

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
    hot path (10-18x slower than the convex test).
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
class NewCoverage:
    """What one sensor frame adds: the footprint swept since the last frame minus the last frame's own
    footprint.

    Frames at 2 Hz overlap by most of a footprint, so crediting the whole swept hull every frame would
    look at each particle (and draw a detection for the truth) about footprint-length / (V dt) times per
    pass, turning any miss probability into almost certain detection. Crediting only the new area gives
    one look per pass, as the grid model's one look per cell. The previous footprint lies inside the hull,
    so the new area is exactly area(hull) - area(previous).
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

    def contains(self, east_m, north_m):
        inside = self.swept.contains(east_m, north_m)
        if self.previous is not None and np.ndim(inside) and inside.any():
            # only the few candidates inside the hull need the second test
            idx = np.flatnonzero(inside)
            inside[idx] = ~self.previous.contains(np.asarray(east_m)[idx], np.asarray(north_m)[idx])
        elif self.previous is not None and not np.ndim(inside):
            inside = bool(inside) and not bool(self.previous.contains(east_m, north_m))
        return inside

    def corners(self) -> np.ndarray:
        return self.swept.corners()


def frame_coverage(camera: Camera, prev_pose: Pose | None, pose: Pose,
                   prev_projection: GroundProjection | None = None) -> tuple[NewCoverage, GroundProjection]:
    """The area one sensor frame newly covers (see NewCoverage), and this frame's projection so the next
    frame can reuse it as its `prev_projection` instead of projecting the same pose again."""
    now = camera.project(pose)
    if prev_pose is None:
        return NewCoverage(PolygonFootprint(now.corners_en, degraded=now.degraded), None), now
    before = prev_projection if prev_projection is not None else camera.project(prev_pose)
    swept = swept_footprint(before.corners_en, now.corners_en, degraded=before.degraded or now.degraded)
    return NewCoverage(swept, PolygonFootprint(before.corners_en, degraded=before.degraded)), now


def coverage_footprint_fn(camera: Camera):
    """The `footprint_fn(prev_pose, pose)` the flying models call once per sensor frame: what the camera
    newly covers since the previous frame (NewCoverage). Poses are any objects with east_m, north_m, alt_m,
    roll_rad, pitch_rad, yaw_rad; each pose is projected once (the last projection is reused as the next
    frame's previous one)."""
    last: dict = {}

    def as_pose(p) -> Pose:
        return Pose(p.east_m, p.north_m, p.alt_m, p.roll_rad, p.pitch_rad, p.yaw_rad)

    def footprint(prev, pose) -> NewCoverage:
        cur = as_pose(pose)
        if prev is None or prev is pose:
            return frame_coverage(camera, None, cur)[0]
        before = as_pose(prev)
        reuse = last.get("projection") if last.get("pose") == before else None
        coverage, last["projection"] = frame_coverage(camera, before, cur, reuse)
        last["pose"] = cur
        return coverage

    return footprint
