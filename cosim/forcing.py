"""Wind and current: one source, two consumers.

This module owns the environment the scenario asks for (`[forcing]`): the sea-surface current and the
10 m wind, each from one of

- `synthetic`: a German-Bight-like analytic field (`SyntheticForcing`): an M2 rotary tidal current plus
  a constant residual, and a 10 m wind whose speed swings and whose direction veers sinusoidally;
- `constant`: fixed current and wind (`ConstantForcing`);
- `file`: CF-netCDF or ROMS-native model output (`forcing.files`), read by OpenDrift's own readers.

Both consumers ask the same `ForcingSource`:

- OpenDrift (drift of the targets, `cosim.drift`) gets `opendrift_readers()`, to `add_reader` in order;
- the aircraft (flight models, energy, return-home planning) asks `current_at`, `wind10_at` and
  `wind_at_altitude`, which answer from the same source as OpenDrift: analytic fields are evaluated by
  the same functions, files are sampled through OpenDrift readers of the same files.

Conventions: vectors are (east_mps, north_mps), pointing where the water or air moves TOWARDS; the
meteorological (speed, from-direction) form appears only at the edges (`met_to_vector`,
`vector_to_met`). Times are `datetime`s; naive ones are taken as UTC (as OpenDrift uses them).
The synthetic and constant fields are spatially uniform; their functions still take positions so a
spatially varying field can replace them without touching the callers.

OpenDrift takes ~10 s to import, so it is imported inside the functions that need it: importing this
module, and using synthetic or constant forcing for the aircraft only, never loads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import ClassVar, Protocol

import numpy as np

from cosim.scenario import ConstantForcing, Scenario, ScenarioError, SyntheticForcing

KEY = "forcing.files"

# Tide phase and wind cycle count from a fixed epoch, not from the scenario start, so two scenarios that
# overlap in time see the same tide.
REFERENCE_EPOCH = datetime(2000, 1, 1, tzinfo=timezone.utc)

# M2 (principal lunar semidiurnal) angular speed 28.9841042 deg/h (Schureman 1958, Manual of Harmonic
# Analysis and Prediction of Tides), i.e. a period of 12.4206012 h.
M2_SPEED_DEG_PER_H = 28.9841042
M2_PERIOD_S = 360.0 / M2_SPEED_DEG_PER_H * 3600.0

# Aerodynamic roughness length of the open sea: WMO Guide to Instruments and Methods of Observation
# (WMO-No. 8), Vol. I, Chapter 5 (surface wind), Davenport-Wieringa terrain classification, class 1
# "sea, open water": z0 = 0.0002 m. Charnock's relation z0 = 0.011 u*^2 / g gives the same order
# (1e-4 to 3e-4 m) for 5-10 m/s winds.
SEA_ROUGHNESS_M = 0.0002
WIND_REFERENCE_HEIGHT_M = 10.0

# OpenDrift's names for the four variables the scenario assigns, as (x, y) vector pairs.
CURRENT_VARS = ("x_sea_water_velocity", "y_sea_water_velocity")
WIND_VARS = ("x_wind", "y_wind")

_UTC = timezone.utc


# --------------------------------------------------------------------------------------------------
# Pure maths


def met_to_vector(speed_mps, from_deg):
    """Meteorological (speed, direction the wind blows FROM, clockwise from north) -> (east, north)
    of the vector the air moves TOWARDS."""
    speed = np.asarray(speed_mps, float)
    rad = np.radians(np.asarray(from_deg, float))
    return -speed * np.sin(rad), -speed * np.cos(rad)


def vector_to_met(east_mps, north_mps):
    """(east, north) towards-vector -> (speed_mps, from_deg in [0, 360)). Calm air reports 0 deg."""
    east = np.asarray(east_mps, float)
    north = np.asarray(north_mps, float)
    speed = np.hypot(east, north)
    from_deg = np.mod(np.degrees(np.arctan2(-east, -north)), 360.0)
    # arctan2 of signed zeros gives 180 deg for calm air; 0 is the usual report for "no direction".
    from_deg = np.where(speed > 0.0, from_deg, 0.0)
    # mod can round a tiny negative angle up to exactly 360.
    from_deg = np.where(from_deg >= 360.0, 0.0, from_deg)
    return speed[()], from_deg[()]


def log_wind_factor(alt_m, z0_m: float = SEA_ROUGHNESS_M, ref_m: float = WIND_REFERENCE_HEIGHT_M):
    """Neutral logarithmic wind profile: u(z) / u(10 m) = ln(z / z0) / ln(10 m / z0).

    Below the 10 m reference the factor stays 1: the aircraft never flies that low except at take-off
    and landing, where the log law near the waves is poor anyway and the 10 m wind is the safer figure.
    """
    z = np.maximum(np.asarray(alt_m, float), ref_m)
    return (np.log(z / z0_m) / math.log(ref_m / z0_m))[()]


def seconds_since_epoch(time: datetime) -> float:
    """Seconds from `REFERENCE_EPOCH`; a naive datetime is UTC."""
    if isinstance(time, np.datetime64):
        return float((time - np.datetime64("2000-01-01T00:00:00")) / np.timedelta64(1, "s"))
    if time.tzinfo is None:
        time = time.replace(tzinfo=_UTC)
    return (time - REFERENCE_EPOCH).total_seconds()


def tidal_current(t_s, major_mps, minor_mps, major_axis_deg, phase_deg):
    """Current of one tidal constituent as an ellipse, (east, north) in m/s, at `t_s` seconds from the
    reference epoch.

    The vector is  major * cos(psi) * a + minor * sin(psi) * b,  psi = omega * t - phase, where `a` points
    along the major axis (`major_axis_deg` clockwise from north) and `b` 90 deg clockwise from it: the
    vector turns clockwise, as tidal currents in the open North Sea mostly do (Coriolis). Speed peaks at
    `major` (psi = 0, pi: flood and ebb) and drops to `minor` at slack-rotation (psi = pi/2).
    """
    psi = 2.0 * np.pi * np.asarray(t_s, float) / M2_PERIOD_S - np.radians(phase_deg)
    theta = math.radians(major_axis_deg)
    along = major_mps * np.cos(psi)
    across = minor_mps * np.sin(psi)
    east = along * math.sin(theta) + across * math.cos(theta)
    north = along * math.cos(theta) - across * math.sin(theta)
    return east, north


def swinging_wind(t_s, speed_mps, swing_mps, from_deg, veer_deg, period_h):
    """10 m wind (east, north towards-vector) whose speed and from-direction oscillate in phase:
    speed = speed + swing * sin(2 pi t / T), from = from + veer * sin(2 pi t / T), t from the epoch.
    The wind freshens as it veers, as behind a passing trough; speed never drops below calm."""
    s = np.sin(2.0 * np.pi * np.asarray(t_s, float) / (period_h * 3600.0))
    speed = np.maximum(speed_mps + swing_mps * s, 0.0)
    return met_to_vector(speed, from_deg + veer_deg * s)


# --------------------------------------------------------------------------------------------------
# Vector fields (one per quantity: current or wind)


class VectorField(Protocol):
    kind: ClassVar[str]  # "synthetic", "constant" or "file"

    def at(self, time: datetime, lat_deg, lon_deg) -> tuple[np.ndarray, np.ndarray]: ...


def _shape(lat_deg, lon_deg) -> tuple[int, ...]:
    return np.broadcast_shapes(np.shape(lat_deg), np.shape(lon_deg))


def _uniform(east, north, lat_deg, lon_deg):
    if isinstance(lat_deg, float) and isinstance(lon_deg, float):  # one point (the aircraft's): no broadcast
        return np.float64(east), np.float64(north)
    shape = _shape(lat_deg, lon_deg)
    return (np.broadcast_to(np.asarray(east, float), shape).copy()[()],
            np.broadcast_to(np.asarray(north, float), shape).copy()[()])


@dataclass(frozen=True)
class SyntheticCurrent:
    cfg: SyntheticForcing
    kind: ClassVar[str] = "synthetic"

    def at(self, time, lat_deg, lon_deg):
        c = self.cfg
        e, n = tidal_current(seconds_since_epoch(time), c.tide_major_mps, c.tide_minor_mps,
                             c.tide_major_axis_deg, c.tide_phase_deg)
        return _uniform(e + c.residual_east_mps, n + c.residual_north_mps, lat_deg, lon_deg)


@dataclass(frozen=True)
class SyntheticWind:
    cfg: SyntheticForcing
    kind: ClassVar[str] = "synthetic"

    def at(self, time, lat_deg, lon_deg):
        c = self.cfg
        e, n = swinging_wind(seconds_since_epoch(time), c.wind_speed_mps, c.wind_speed_swing_mps,
                             c.wind_from_deg, c.wind_veer_deg, c.wind_period_h)
        return _uniform(e, n, lat_deg, lon_deg)


@dataclass(frozen=True)
class ConstantVector:
    east_mps: float
    north_mps: float
    kind: ClassVar[str] = "constant"

    def at(self, time, lat_deg, lon_deg):
        return _uniform(self.east_mps, self.north_mps, lat_deg, lon_deg)


def constant_current(cfg: ConstantForcing) -> ConstantVector:
    return ConstantVector(cfg.current_east_mps, cfg.current_north_mps)


def constant_wind(cfg: ConstantForcing) -> ConstantVector:
    east, north = met_to_vector(cfg.wind_speed_mps, cfg.wind_from_deg)
    return ConstantVector(float(east), float(north))


# --------------------------------------------------------------------------------------------------
# OpenDrift reader for the analytic fields

_FIELD_READER_CLASS = None


def _field_reader_class():
    """OpenDrift `ContinuousReader` serving analytic `VectorField`s (class built on first use, so that
    importing this module does not import OpenDrift)."""
    global _FIELD_READER_CLASS
    if _FIELD_READER_CLASS is not None:
        return _FIELD_READER_CLASS
    from opendrift.readers.basereader.continuous import ContinuousReader

    class FieldReader(ContinuousReader):
        """Offers exactly the vector pairs it is given, everywhere and at all times.

        Geographic (`+proj=latlong`): OpenDrift then takes x/y components as east/north and does not
        rotate them (variables.get_variables_interpolated_xy skips rotation for geographic readers).
        """

        def __init__(self, name: str, fields: dict[tuple[str, str], VectorField]):
            self._fields = dict(fields)
            self.name = name
            self.variables = [v for pair in self._fields for v in pair]
            self.proj4 = "+proj=latlong"
            self.xmin, self.xmax, self.ymin, self.ymax = -180.0, 180.0, -90.0, 90.0
            self.start_time = self.end_time = self.time_step = None  # valid at all times
            super().__init__()

        def get_variables(self, requested_variables, time=None, x=None, y=None, z=None):
            if isinstance(requested_variables, str):
                requested_variables = [requested_variables]
            lon = np.atleast_1d(np.asarray(x, float))
            lat = np.atleast_1d(np.asarray(y, float))
            out = {"time": time, "x": lon, "y": lat, "z": z}
            for (xv, yv), field in self._fields.items():
                if xv in requested_variables or yv in requested_variables:
                    east, north = field.at(time, lat, lon)
                    out[xv] = np.array(east, float, ndmin=1)
                    out[yv] = np.array(north, float, ndmin=1)
            return out

    _FIELD_READER_CLASS = FieldReader
    return FieldReader


# --------------------------------------------------------------------------------------------------
# Files


def _accepted_names(pair: tuple[str, str]) -> str:
    """The standard names OpenDrift maps onto an (x, y) pair, from OpenDrift's own tables."""
    from opendrift.readers.basereader import BaseReader

    aliases = BaseReader.variable_aliases
    names = [f"{pair[0]}/{pair[1]}"]
    names += [f"{a}/{b}" for a, b in zip([a for a, t in aliases.items() if t == pair[0]],
                                         [a for a, t in aliases.items() if t == pair[1]])
              if "baroclinic" not in a]
    ex = BaseReader.xy2eastnorth_mapping.get(pair[0], [])
    ey = BaseReader.xy2eastnorth_mapping.get(pair[1], [])
    ex, ey = ([ex], [ey]) if isinstance(ex, str) else (ex, ey)
    east_north = [f"{a}/{b}" for a, b in zip(ex, ey)]
    names += east_north[:2]
    if len(east_north) > 2:
        names.append(f"or {len(east_north) - 2} more eastward_/northward_ variants")
    return ", ".join(names)


def _accepted(what: str) -> str:
    if what == "current":
        return (f"current as standard names {_accepted_names(CURRENT_VARS)}, "
                "or a ROMS native file with u and v")
    return f"wind as standard names {_accepted_names(WIND_VARS)}"


def _is_roms_native(names: set[str], dims: set[str]) -> bool:
    return "ocean_time" in names | dims or ("s_rho" in names | dims and "h" in names)


def _utc(t) -> datetime | None:
    """A reader's time (naive datetime or cftime, both UTC by OpenDrift's convention) as aware UTC."""
    if t is None:
        return None
    return datetime(t.year, t.month, t.day, t.hour, t.minute, t.second, getattr(t, "microsecond", 0),
                    tzinfo=_UTC)


def _as_utc(t: datetime) -> datetime:
    return t.astimezone(_UTC) if t.tzinfo else t.replace(tzinfo=_UTC)


def _fmt_time(t: datetime | None) -> str:
    return "any time" if t is None else t.strftime("%Y-%m-%dT%H:%MZ")


class ForcingFile:
    """One model-output file: the OpenDrift reader handed to the drift, and a second reader of the same
    file for point samples (aircraft wind). Two readers, because a structured reader caches one data
    block per time around the positions last asked for and reuses it for any later position at that
    time; the aircraft's questions must not replace (or be answered from) the drift's block."""

    def __init__(self, path: Path):
        self.path = path
        self.roms = self._probe()
        self.drift_reader = self._open()
        v = set(self.drift_reader.variables)
        derived = getattr(self.drift_reader, "derived_variables", {}) or {}
        # OpenDrift 1.14 builds x/y vectors from (speed, to-direction) as speed*(cos, sin) of the
        # direction, i.e. as if it were counter-clockwise from east; a wind "to 90 deg" (east) becomes a
        # northward vector. Such derived vectors are refused rather than silently turned.
        self.derived_from_direction = {
            name for pair in (CURRENT_VARS, WIND_VARS) for name in pair
            if any("direction" in src for src in derived.get(name, []))
        }
        self.offers_current = set(CURRENT_VARS) <= v and not (set(CURRENT_VARS) & self.derived_from_direction)
        self.offers_wind = set(WIND_VARS) <= v and not (set(WIND_VARS) & self.derived_from_direction)
        self.start_time = _utc(self.drift_reader.start_time)
        self.end_time = _utc(self.drift_reader.end_time)
        self._sample_reader = None

    def _probe(self) -> bool:
        if not self.path.exists():
            raise ScenarioError(self.path, KEY, "forcing file not found; give a path to a CF-netCDF (or "
                                "ROMS native) file, absolute or relative to the scenario file's folder")
        if not self.path.is_file():
            raise ScenarioError(self.path, KEY, "is not a file; give a path to a CF-netCDF (or ROMS "
                                "native) file")
        import netCDF4

        try:
            with netCDF4.Dataset(self.path) as ds:
                names, dims = set(ds.variables), set(ds.dimensions)
        except Exception as exc:  # netCDF4 raises OSError, RuntimeError, ... depending on the damage
            raise ScenarioError(self.path, KEY, f"not a readable netCDF file ({exc}); give a CF-netCDF "
                                "file (netCDF-3 or -4) or a ROMS native history/average file") from None
        return _is_roms_native(names, dims)

    def _open(self):
        import logging
        import warnings

        # OpenDrift's readers log and warn generously while parsing; the user sees our error instead.
        od_logger = logging.getLogger("opendrift")
        level = od_logger.level
        od_logger.setLevel(logging.ERROR)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if self.roms:
                    from opendrift.readers import reader_ROMS_native

                    return reader_ROMS_native.Reader(str(self.path))
                from opendrift.readers import reader_netCDF_CF_generic

                return reader_netCDF_CF_generic.Reader(str(self.path))
        except Exception as exc:
            kind = "ROMS native" if self.roms else "CF-netCDF"
            raise ScenarioError(self.path, KEY, f"OpenDrift cannot read it as {kind} ({exc}); give a "
                                "CF-netCDF file with latitude/longitude or projected x/y coordinates "
                                "and a grid mapping, or a ROMS native file") from None
        finally:
            od_logger.setLevel(level)

    @property
    def sample_reader(self):
        if self._sample_reader is None:
            self._sample_reader = self._open()
        return self._sample_reader

    def offers(self, what: str) -> bool:
        return self.offers_current if what == "current" else self.offers_wind

    def covered(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
        """Boolean mask of the positions inside the file's grid."""
        r = self.drift_reader
        mask = np.zeros(lat_deg.shape, bool)
        try:
            idx = r.covers_positions(r.modulate_longitude(lon_deg), lat_deg)[0]
        except Exception:  # positions the projection cannot map (e.g. far off a ROMS grid)
            return mask
        mask[idx] = True
        return mask

    def coverage(self) -> str:
        try:
            area = self.drift_reader.coverage_string()
        except Exception:
            area = "unknown area"
        return f"{_fmt_time(self.start_time)} to {_fmt_time(self.end_time)} over {area}"

    def __repr__(self) -> str:
        return f"ForcingFile({str(self.path)!r}, current={self.offers_current}, wind={self.offers_wind})"


@dataclass(frozen=True)
class FileField:
    """Current or wind from the files that offer it, first file first (OpenDrift's priority order:
    a position outside the first file falls through to the next)."""

    what: str  # "current" or "wind"
    files: tuple[ForcingFile, ...]
    kind: ClassVar[str] = "file"

    def at(self, time, lat_deg, lon_deg):
        import pyproj
        from opendrift.errors import NotCoveredError

        xv, yv = CURRENT_VARS if self.what == "current" else WIND_VARS
        shape = _shape(lat_deg, lon_deg)
        lat = np.broadcast_to(np.asarray(lat_deg, float), shape).ravel()
        lon = np.broadcast_to(np.asarray(lon_deg, float), shape).ravel()
        east = np.full(lat.size, np.nan)
        north = np.full(lat.size, np.nan)
        # OpenDrift compares against naive UTC datetimes.
        t = _as_utc(time).replace(tzinfo=None)
        todo = np.arange(lat.size)
        latlong = pyproj.Proj("+proj=latlong")
        for f in self.files:
            if todo.size == 0:
                break
            r = f.sample_reader
            if not r.covers_time(t):
                continue
            lo, la = r.modulate_longitude(lon[todo]), lat[todo]
            _refresh_blocks(r, lo, la)
            try:
                env, _ = r.get_variables_interpolated([xv, yv], time=t, lon=lo, lat=la,
                                                      z=np.zeros(todo.size), rotate_to_proj=latlong)
            except NotCoveredError:
                continue
            e = np.ma.filled(np.ma.asarray(env[xv], float), np.nan)
            n = np.ma.filled(np.ma.asarray(env[yv], float), np.nan)
            ok = np.isfinite(e) & np.isfinite(n)
            east[todo[ok]], north[todo[ok]] = e[ok], n[ok]
            todo = todo[~ok]
        return east.reshape(shape)[()], north.reshape(shape)[()]


def _refresh_blocks(reader, lon_deg, lat_deg) -> None:
    """Drop a structured reader's cached data blocks when they do not contain the asked positions;
    otherwise OpenDrift interpolates from the stale block (it only logs a warning)."""
    blocks = list(getattr(reader, "var_block_before", {}).values()) + \
        list(getattr(reader, "var_block_after", {}).values())
    if not blocks:
        return
    x, y = reader.lonlat2xy(lon_deg, lat_deg)
    x, y = np.atleast_1d(x), np.atleast_1d(y)
    ok = np.isfinite(x) & np.isfinite(y)
    if not all(b.covers_positions(x[ok], y[ok]) for b in blocks):
        reader.var_block_before = {}
        reader.var_block_after = {}


# --------------------------------------------------------------------------------------------------
# The source


class BiasedField:
    """A field plus a constant (east, north) offset in m/s: the forecast error the truth drifts in."""

    kind: ClassVar[str] = "biased"

    def __init__(self, base: VectorField, east_mps: float, north_mps: float):
        self.base = base
        self.east_mps = float(east_mps)
        self.north_mps = float(north_mps)

    def at(self, time, lat_deg, lon_deg):
        east, north = self.base.at(time, lat_deg, lon_deg)
        return east + self.east_mps, north + self.north_mps


class ForcingSource:
    """Current and 10 m wind for one scenario, for OpenDrift and for the aircraft alike."""

    def __init__(self, current: VectorField, wind: VectorField, files: tuple[ForcingFile, ...] = ()):
        self.current = current
        self.wind = wind
        self.files = tuple(files)
        self._last_wind10: tuple | None = None  # (time, lat, lon, east, north, field) of the last one-point query

    def __repr__(self) -> str:
        return f"ForcingSource(current={self.current.kind}, wind={self.wind.kind}, files={list(self.files)})"

    @property
    def wind_is_uniform(self) -> bool:
        """The wind is the same everywhere at a time (synthetic and constant fields; a file's is not)."""
        return self.wind.kind in ("synthetic", "constant")

    # -- OpenDrift --------------------------------------------------------------------------------

    def opendrift_readers(self) -> list:
        """Readers to `add_reader` on an OpenDrift model, in this order.

        Analytic readers come first and offer only the variables the scenario gave them; they cover
        the globe at all times, so OpenDrift never falls through to a file for those variables even if
        the file has them too. File readers follow, in the scenario's order. The file readers are the
        same objects on every call (OpenDrift's `prepare` clears their caches per simulation).
        """
        cls = _field_reader_class()
        readers = []
        for pair, field, name in ((CURRENT_VARS, self.current, "current"), (WIND_VARS, self.wind, "wind")):
            if field.kind != "file":
                readers.append(cls(f"cosim_{field.kind}_{name}", {pair: field}))
        readers += [f.drift_reader for f in self.files]
        return readers

    def biased_readers(self, current_bias_mps, wind_bias_mps) -> list:
        """OpenDrift readers serving this forcing plus constant (east, north) biases, files included
        (sampled point by point, which is fine for the few truth elements they serve). The file readers
        follow, as in `opendrift_readers`: the biased readers answer every current and wind request, so
        the files give only what else they hold (a land mask), the same as the belief's run gets."""
        cls = _field_reader_class()
        return [cls("cosim_truth_current", {CURRENT_VARS: BiasedField(self.current, *current_bias_mps)}),
                cls("cosim_truth_wind", {WIND_VARS: BiasedField(self.wind, *wind_bias_mps)}),
                *(f.drift_reader for f in self.files)]

    # -- Aircraft ---------------------------------------------------------------------------------

    def current_at(self, time: datetime, lat_deg, lon_deg):
        """Sea-surface current (east_mps, north_mps); NaN where no file covers the position or time."""
        return self.current.at(time, lat_deg, lon_deg)

    def wind10_at(self, time: datetime, lat_deg, lon_deg):
        """10 m wind, the vector the air moves towards (east_mps, north_mps); NaN where not covered.

        The last one-point query is remembered: a flight model asks the same time and place for the
        aircraft's wind, the way home's and the turbulence's reference wind at each wind update."""
        if not (isinstance(lat_deg, float) and isinstance(lon_deg, float)):
            return self.wind.at(time, lat_deg, lon_deg)
        last, field = self._last_wind10, self.wind  # one tuple, read once: safe beside another thread's query
        if (last is not None and last[5] is field and last[0] == time and last[1] == lat_deg
                and last[2] == lon_deg):
            return last[3], last[4]
        east, north = field.at(time, lat_deg, lon_deg)
        self._last_wind10 = (time, lat_deg, lon_deg, east, north, field)
        return east, north

    def wind_at_altitude(self, time: datetime, lat_deg, lon_deg, alt_m):
        """Wind at `alt_m` above the sea: the 10 m wind scaled by the neutral log law (`log_wind_factor`)."""
        east, north = self.wind10_at(time, lat_deg, lon_deg)
        k = log_wind_factor(alt_m)
        return (east * k)[()], (north * k)[()]

    # -- Checks -----------------------------------------------------------------------------------

    def check_coverage(self, start_time: datetime, end_time: datetime, lat_min_deg: float,
                       lat_max_deg: float, lon_min_deg: float, lon_max_deg: float) -> None:
        """Raise ScenarioError (key forcing.files) unless the files that serve a file-backed current or
        wind cover every point of the lat/lon box (sampled on a 9 x 9 grid) over the whole time span.
        Several files may share the work (consecutive forecasts, nested grids)."""
        start, end = _as_utc(start_time), _as_utc(end_time)
        lat, lon = np.meshgrid(np.linspace(lat_min_deg, lat_max_deg, 9),
                               np.linspace(lon_min_deg, lon_max_deg, 9), indexing="ij")
        lat, lon = lat.ravel(), lon.ravel()
        for what, field in (("current", self.current), ("wind", self.wind)):
            if field.kind != "file":
                continue
            files = field.files
            inside = [f.covered(lat, lon) for f in files]
            bad = [i for i in range(lat.size)
                   if not _union_covers([(f.start_time, f.end_time) for f, m in zip(files, inside) if m[i]],
                                        start, end)]
            if bad:
                where = ", ".join(str(f.path) for f in files)
                have = "; ".join(f"{f.path.name} covers {f.coverage()}" for f in files)
                i = bad[0]
                raise ScenarioError(
                    where, KEY,
                    f"the {what} files do not cover what the scenario needs: {_fmt_time(start)} to "
                    f"{_fmt_time(end)} over {lon_min_deg:.2f}-{lon_max_deg:.2f}E, "
                    f"{lat_min_deg:.2f}-{lat_max_deg:.2f}N (first gap at {lon[i]:.2f}E "
                    f"{lat[i]:.2f}N); {have}; give files that cover it, or set forcing.{what} to "
                    "\"synthetic\" or \"constant\"")


    def check_time_span(self, start_time: datetime, end_time: datetime) -> None:
        """Raise ScenarioError (key forcing.files) unless the files that serve a file-backed current or
        wind together cover [start_time, end_time] in time (anywhere; space is `check_coverage`'s)."""
        start, end = _as_utc(start_time), _as_utc(end_time)
        for what, field in (("current", self.current), ("wind", self.wind)):
            if field.kind != "file":
                continue
            files = field.files
            if not _union_covers([(f.start_time, f.end_time) for f in files], start, end):
                have = "; ".join(f"{f.path.name} covers {_fmt_time(f.start_time)} to {_fmt_time(f.end_time)}"
                                 for f in files)
                raise ScenarioError(", ".join(str(f.path) for f in files), KEY,
                                    f"the {what} files do not cover the scenario's time span {_fmt_time(start)} "
                                    f"to {_fmt_time(end)}; {have}; give files that cover it, or move "
                                    f"start_time, or set forcing.{what} to \"synthetic\" or \"constant\"")


def preflight(scenario: Scenario) -> "ForcingSource | None":
    """Open and check the scenario's forcing files before anything expensive (OpenDrift's model, the
    landmask): each file readable, offering what it is asked for, and the files covering the time span.
    Returns the source (None without files); space is checked once target positions are known."""
    fc = scenario.forcing
    if "file" not in (fc.current, fc.wind):
        return None
    start, end = scenario_time_span(scenario)
    files = []
    for f in scenario.forcing_files():
        st = f.stat() if f.exists() else None
        files.append((str(f), st.st_size if st else None, st.st_mtime_ns if st else None))
    key = (tuple(files), fc.current, fc.wind, start, end, scenario.source)
    if key in _PREFLIGHT:  # a campaign checks every seed: open the files once
        return _PREFLIGHT[key]
    source = build(scenario)
    with _named_by_scenario(scenario):
        source.check_time_span(start, end)
    if len(_PREFLIGHT) >= 4:
        _PREFLIGHT.pop(next(iter(_PREFLIGHT)))
    _PREFLIGHT[key] = source
    return source


_PREFLIGHT: dict[tuple, "ForcingSource"] = {}


def _union_covers(intervals, start: datetime, end: datetime) -> bool:
    """Whether the union of [a, b] intervals (None = open end) contains [start, end]."""
    lo = datetime.min.replace(tzinfo=_UTC)
    hi = datetime.max.replace(tzinfo=_UTC)
    reached = start
    for a, b in sorted(((a or lo), (b or hi)) for a, b in intervals):
        if a > reached:
            return False
        reached = max(reached, b)
        if reached >= end:
            return True
    return reached >= end


def scenario_time_span(scenario: Scenario) -> tuple[datetime, datetime]:
    """What the drift asks the forcing for: from the last known position (start - lead time) to the end
    of the search (start + endurance + drift margin), the run rounded up to whole output steps as
    cosim.drift runs it."""
    from datetime import timedelta

    start = scenario.start_time - timedelta(seconds=scenario.targets.lead_time_s)
    run_s = scenario.targets.lead_time_s + scenario.uav.endurance_s + scenario.drift.margin_s
    step_s = scenario.drift.output_step_s
    return start, start + timedelta(seconds=math.ceil(run_s / step_s) * step_s)


def check_scenario_coverage(source: ForcingSource, scenario: Scenario, lat_min_deg: float,
                            lat_max_deg: float, lon_min_deg: float, lon_max_deg: float) -> None:
    """`ForcingSource.check_coverage` over the scenario's time span (`scenario_time_span`)."""
    start, end = scenario_time_span(scenario)
    with _named_by_scenario(scenario):
        source.check_coverage(start, end, lat_min_deg, lat_max_deg, lon_min_deg, lon_max_deg)


# --------------------------------------------------------------------------------------------------
# Building


class _named_by_scenario:
    """Re-raise a forcing file's ScenarioError so the message names the scenario file first (where the
    user fixes it), then the forcing file and what is wrong with it."""

    def __init__(self, scenario: Scenario):
        self.source = scenario.source

    def __enter__(self):
        return self

    def __exit__(self, typ, exc, tb):
        if isinstance(exc, ScenarioError) and self.source and exc.file != self.source:
            raise ScenarioError(self.source, exc.key, f"{exc.file}: {exc.message}") from None
        return False


def build(scenario: Scenario) -> ForcingSource:
    with _named_by_scenario(scenario):
        return _build(scenario)


def _build(scenario: Scenario) -> ForcingSource:
    """The forcing the scenario asks for. Files are opened (and checked) only when current or wind is
    "file"; every problem raises ScenarioError naming the file and key forcing.files."""
    fc = scenario.forcing
    wanted = [w for w, kind in (("current", fc.current), ("wind", fc.wind)) if kind == "file"]
    files: tuple[ForcingFile, ...] = ()
    if wanted:
        files = tuple(ForcingFile(p) for p in scenario.forcing_files())
        for f in files:
            if not any(f.offers(w) for w in wanted):
                refused = sorted(f.derived_from_direction)
                why = (f" (it gives {', '.join(refused)} only as speed and direction, which OpenDrift "
                       "1.14 turns into vectors with the wrong rotation)") if refused else ""
                asked = " or ".join(wanted)
                raise ScenarioError(f.path, KEY, f"offers no {asked}{why} although forcing."
                                    f"{' and forcing.'.join(wanted)} is \"file\"; accepted: "
                                    + "; ".join(_accepted(w) for w in wanted))
        for w in wanted:
            if not any(f.offers(w) for f in files):
                raise ScenarioError(", ".join(str(f.path) for f in files), KEY,
                                    f"no file offers a {w} although forcing.{w} is \"file\"; "
                                    f"accepted: {_accepted(w)}")

    def field(what: str, kind: str) -> VectorField:
        if kind == "file":
            return FileField(what, tuple(f for f in files if f.offers(what)))
        if kind == "constant":
            return constant_current(fc.constant) if what == "current" else constant_wind(fc.constant)
        return SyntheticCurrent(fc.synthetic) if what == "current" else SyntheticWind(fc.synthetic)

    return ForcingSource(field("current", fc.current), field("wind", fc.wind), files)
