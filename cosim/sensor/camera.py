"""Camera geometry: the nadir footprint, the attitude-true projection of a camera frame onto the sea.

A footprint is the patch of sea one sensor frame sees, in the local frame. The grid flight model's
footprint is its cell (an axis-aligned square, `RectFootprint`); attitude-true footprints of the flying
models are convex polygons (`cosim.sensor.coverage.PolygonFootprint`) of the corners projected here.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from cosim.jit import jit
from cosim.sensor.kernels import _clip_convex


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


# --- Attitude-true footprints -------------------------------------------------------------------------
#
# Frames: the local frame is east/north metres (x east, y north). The maths uses NED (north, east, down)
# because the aerospace Euler angles are defined there; the two differ only in the order of the first two
# axes. The sea is the plane down = 0; the aircraft is at down = -alt_m.

MOUNTINGS = ("strapdown", "gimbal")
_RANGE_POLYGON_SIDES = 64  # range limit of a degraded frame: an inscribed 64-gon, at most 0.12 % short of R


@jit()
def _dcm_rows(roll_rad, pitch_rad, yaw_rad):
    """`dcm_body_to_ned`'s rows as three tuples (compiled: `_pose_corners` calls it every sensor frame)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    ct, st = math.cos(pitch_rad), math.sin(pitch_rad)
    cp, sp = math.cos(yaw_rad), math.sin(yaw_rad)
    return ((ct * cp, sr * st * cp - cr * sp, cr * st * cp + sr * sp),
            (ct * sp, sr * st * sp + cr * cp, cr * st * sp - sr * cp),
            (-st, sr * ct, cr * ct))


def dcm_body_to_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Direction cosine matrix C_nb taking body-frame vectors to NED, aerospace Z-Y-X Euler angles.

        C_nb = Rz(yaw) Ry(pitch) Rx(roll)
             = [[ c_t c_p,  s_r s_t c_p - c_r s_p,  c_r s_t c_p + s_r s_p],
                [ c_t s_p,  s_r s_t s_p + c_r c_p,  c_r s_t s_p - s_r c_p],
                [ -s_t,     s_r c_t,                c_r c_t            ]]

    with r = roll, t = pitch, p = yaw (heading, clockwise from north). Body x forward, y right, z down:
    positive roll is right wing down, positive pitch nose up.
    """
    return np.array(_dcm_rows(float(roll_rad), float(pitch_rad), float(yaw_rad)))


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
    range). It runs once per sensor frame: a normal frame is one compiled call (`_pose_corners`); numpy
    cuts the rare degraded region."""
    pose = (east_m, north_m, alt_m, roll_rad, pitch_rad, yaw_rad)
    if not all(math.isfinite(v) for v in pose) or alt_m <= 0.0:
        # No sea in view, and no garbage either: an empty footprint leaves the belief untouched.
        finite = math.isfinite(east_m) and math.isfinite(north_m)
        return np.empty((0, 2)), ((east_m, north_m) if finite else (0.0, 0.0)), True, 0.0
    range_m = max_range_factor * alt_m
    if mounting == "gimbal":
        roll_rad = pitch_rad = 0.0
    rays_b = _corner_rays_body(hfov_deg, vfov_deg)
    corners, hit = _pose_corners(float(east_m), float(north_m), float(alt_m), float(roll_rad), float(pitch_rad),
                                 float(yaw_rad), rays_b, float(range_m))
    bore = None
    if boresight:  # the optical axis is body z
        rows = _dcm_rows(float(roll_rad), float(pitch_rad), float(yaw_rad))
        bore_n, bore_e = _clip_to_range(rows[0][2], rows[1][2], rows[2][2], alt_m, range_m)
        bore = (east_m + bore_e, north_m + bore_n)
    if hit:
        return corners, bore, False, range_m
    # Degraded: the range polygon (east, north offsets from nadir) cut by the pyramid's four side planes.
    # A ground point g = nadir + (de, dn) seen from p = nadir + (0, 0, -h) lies inside side i when
    # n_i . (dn, de, h) >= 0; with fov < 180 deg the four half-spaces bound just the forward nappe.
    c_nb = dcm_body_to_ned(roll_rad, pitch_rad, yaw_rad)
    rays = rays_b @ c_nb.T  # rows: corner rays in NED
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
def _pose_corners(east_m, north_m, alt_m, roll_rad, pitch_rad, yaw_rad, rays_b, range_m):
    """Where the four body-frame corner rays rays_b, turned to NED by C_nb (`dcm_body_to_ned`), meet the sea,
    rows (east, north), and whether all of them do within range. Compares h |d_hor| <= R d_down rather
    than dividing, so a ray at the horizon never makes an infinity."""
    (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = _dcm_rows(roll_rad, pitch_rad, yaw_rad)
    out = np.empty((4, 2))
    for i in range(4):
        bx, by, bz = rays_b[i, 0], rays_b[i, 1], rays_b[i, 2]
        dn = bx * c00 + by * c01 + bz * c02
        de = bx * c10 + by * c11 + bz * c12
        dd = bx * c20 + by * c21 + bz * c22
        if not (dd > 0.0 and alt_m * math.hypot(dn, de) <= range_m * dd):
            return out, False
        out[i, 0] = east_m + alt_m * de / dd
        out[i, 1] = north_m + alt_m * dn / dd
    return out, True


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
