"""One local metric frame: east/north metres around an origin, and the conversion to and from lat/lon.

All planning, sensing and flight geometry works in this frame. Lat/lon appear only at the edges (scenario
files, OpenDrift, exports). The frame is an azimuthal equidistant projection on WGS84 centred on the
origin (pyproj), so distances and bearings from the origin are exact and a 250 km area distorts by
well under 0.1 %; unlike the paper's public code, a metre east is a metre north.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pyproj import Geod, Transformer

WGS84 = Geod(ellps="WGS84")


@dataclass(frozen=True)
class LocalFrame:
    lat0_deg: float
    lon0_deg: float
    _fwd: Transformer = field(init=False, repr=False, compare=False)
    _inv: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        proj = (
            f"+proj=aeqd +lat_0={self.lat0_deg} +lon_0={self.lon0_deg} "
            "+x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs"
        )
        object.__setattr__(self, "_fwd", Transformer.from_crs("EPSG:4326", proj, always_xy=True))
        object.__setattr__(self, "_inv", Transformer.from_crs(proj, "EPSG:4326", always_xy=True))

    def to_local(self, lat_deg, lon_deg):
        """(lat, lon) in degrees -> (east_m, north_m); scalars or arrays."""
        east_m, north_m = self._fwd.transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        return east_m, north_m

    def to_latlon(self, east_m, north_m):
        """(east_m, north_m) -> (lat_deg, lon_deg); scalars or arrays."""
        lon, lat = self._inv.transform(np.asarray(east_m, float), np.asarray(north_m, float))
        return lat, lon

    def __getstate__(self):
        return {"lat0_deg": self.lat0_deg, "lon0_deg": self.lon0_deg}

    def __setstate__(self, state):
        object.__setattr__(self, "lat0_deg", state["lat0_deg"])
        object.__setattr__(self, "lon0_deg", state["lon0_deg"])
        self.__post_init__()


class PointConverter:
    """Fast single-point conversion in one LocalFrame, for callers that convert one moving point many
    times a second (the aircraft's position at the guidance rate, telemetry).

    Each direction keeps a reference point converted exactly (pyproj) and the conversion's Jacobian there
    (central differences over 1e-4 deg or 10 m); within `refresh_m` of it a point is converted by the
    Jacobian, farther away the reference moves to the point. The linearisation error is second order, the
    largest term the change of the longitude scale with latitude, d_e d_n tan(lat) / R_earth: 2 mm at
    refresh_m = 100 m and 54 deg N (tests/test_geometry.py), below the 1.1 cm of MAVLink's 1e-7 deg
    integers. One exact conversion costs about 40 us, the linear one under 1 us.
    """

    def __init__(self, frame: LocalFrame, refresh_m: float = 100.0):
        self.frame = frame
        self.refresh_m = refresh_m
        self._fwd: tuple | None = None  # lat, lon, e, n, de/dlat, dn/dlat, de/dlon, dn/dlon
        self._inv: tuple | None = None  # e, n, lat, lon, dlat/de, dlon/de, dlat/dn, dlon/dn

    def _ref_local(self, lat: float, lon: float) -> tuple:
        d, f = 1e-4, self.frame
        e0, n0 = (float(v) for v in f.to_local(lat, lon))
        (ea, eb), (na, nb) = f.to_local(np.array([lat + d, lat - d]), np.array([lon, lon]))
        (ec, ed), (nc, nd) = f.to_local(np.array([lat, lat]), np.array([lon + d, lon - d]))
        self._fwd = (lat, lon, e0, n0, (ea - eb) / (2 * d), (na - nb) / (2 * d), (ec - ed) / (2 * d),
                     (nc - nd) / (2 * d))
        return self._fwd

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        r = self._fwd or self._ref_local(lat_deg, lon_deg)
        dla, dlo = lat_deg - r[0], lon_deg - r[1]
        e = r[2] + r[4] * dla + r[6] * dlo
        n = r[3] + r[5] * dla + r[7] * dlo
        if (e - r[2]) ** 2 + (n - r[3]) ** 2 > self.refresh_m ** 2:
            r = self._ref_local(lat_deg, lon_deg)
            e, n = r[2], r[3]
        return e, n

    def _ref_latlon(self, east_m: float, north_m: float) -> tuple:
        d, f = 10.0, self.frame
        la0, lo0 = (float(v) for v in f.to_latlon(east_m, north_m))
        (la, lb), (loa, lob) = f.to_latlon(np.array([east_m + d, east_m - d]), np.array([north_m, north_m]))
        (lc, ld), (loc, lod) = f.to_latlon(np.array([east_m, east_m]), np.array([north_m + d, north_m - d]))
        self._inv = (east_m, north_m, la0, lo0, (la - lb) / (2 * d), (loa - lob) / (2 * d), (lc - ld) / (2 * d),
                     (loc - lod) / (2 * d))
        return self._inv

    def to_latlon(self, east_m: float, north_m: float) -> tuple[float, float]:
        r = self._inv
        if r is None or (east_m - r[0]) ** 2 + (north_m - r[1]) ** 2 > self.refresh_m ** 2:
            r = self._ref_latlon(east_m, north_m)
        de, dn = east_m - r[0], north_m - r[1]
        return r[2] + r[4] * de + r[6] * dn, r[3] + r[5] * de + r[7] * dn


def destination(lat_deg: float, lon_deg: float, bearing_deg: float, distance_m: float) -> tuple[float, float]:
    """Point at `distance_m` along the geodesic from (lat, lon) with initial bearing (clockwise from north)."""
    lon2, lat2, _ = WGS84.fwd(lon_deg, lat_deg, bearing_deg, distance_m)
    return float(lat2), float(lon2)


def distance_m(lat1_deg, lon1_deg, lat2_deg, lon2_deg):
    """Geodesic distance in metres."""
    _, _, d = WGS84.inv(lon1_deg, lat1_deg, lon2_deg, lat2_deg)
    return d


@dataclass(frozen=True)
class CellGrid:
    """Square cells of `cell_m` on a square of side 2 * half_size_m centred on the frame origin.

    Cell (i, j): i counts east, j counts north, both from the south-west corner. The same metre size
    east-west and north-south.
    """

    cell_m: float
    half_size_m: float

    @property
    def n_cells(self) -> int:
        return int(round(2 * self.half_size_m / self.cell_m))

    def index(self, east_m, north_m):
        """Cell indices (i, j) of points; arrays allowed. Points outside give indices outside [0, n)."""
        i = np.floor((np.asarray(east_m) + self.half_size_m) / self.cell_m).astype(np.int64)
        j = np.floor((np.asarray(north_m) + self.half_size_m) / self.cell_m).astype(np.int64)
        return i, j

    def centre(self, i, j):
        """Centre (east_m, north_m) of cell (i, j)."""
        e = (np.asarray(i) + 0.5) * self.cell_m - self.half_size_m
        n = (np.asarray(j) + 0.5) * self.cell_m - self.half_size_m
        return e, n

    def snap(self, east_m: float, north_m: float) -> tuple[float, float]:
        """Centre of the cell holding a point."""
        i, j = self.index(east_m, north_m)
        e, n = self.centre(i, j)
        return float(e), float(n)

    def inside(self, east_m, north_m):
        h = self.half_size_m
        e, n = np.asarray(east_m), np.asarray(north_m)
        return (e >= -h) & (e < h) & (n >= -h) & (n < h)
