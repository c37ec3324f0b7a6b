"""Exports of a run into its folder: `mission.plan` (as first uploaded), `flown.plan` (as executed),
`mission.waypoints` (QGC WPL 110), `flight.tlog`, `track.geojson`, `footprints.geojson`, `run.kml` (datum,
belief, track, footprints, mission, finds and the truth once found, for Google Earth) and `probability.nc`
(the belief as a CF-netCDF probability grid over time, for GIS).

`write_exports(result, out_dir, mission_log)` is called by `cosim.report.write_run` on its temporary folder,
so the exports land atomically with the rest of the run.
"""

from __future__ import annotations

from pathlib import Path

from cosim.export.geojson import write_geojson
from cosim.export.kml import write_kml
from cosim.export.netcdf import write_probability_nc
from cosim.export.plan import write_plan
from cosim.export.wpl import write_wpl


def write_exports(result, out_dir: Path, mission_log=None) -> list[Path]:
    """`mission_log` is the `MissionLog` of the run's `MavlinkMissionLayer` (None: GeoJSON, KML and netCDF
    only, e.g. grid)."""
    out_dir = Path(out_dir)
    log = mission_log
    written = write_geojson(result, out_dir)
    if getattr(getattr(result, "drift", None), "n_targets", 0):  # the belief over time needs drifted targets
        written.append(write_probability_nc(result, out_dir / "probability.nc"))
    written.append(write_kml(result, out_dir / "run.kml", log))
    if log is None:
        return written
    lat, lon = log.frame.to_latlon(*log.home)
    home = (float(lat), float(lon), float(log.home_alt_amsl_m))
    first = log.first_mission
    written.append(write_plan(out_dir / "mission.plan", first, home, log.cruise_speed_mps, log.fence, log.rally))
    written.append(write_plan(out_dir / "flown.plan", log.flown_items(), home, log.cruise_speed_mps, log.fence,
                              log.rally))
    written.append(write_wpl(first, out_dir / "mission.waypoints", home))
    if log.tlog is not None:
        written.append(log.tlog.write(out_dir / "flight.tlog"))
    return written
