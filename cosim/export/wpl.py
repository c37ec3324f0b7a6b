"""QGC WPL 110 text missions (MAVProxy, Mission Planner, pymavlink `mavwp`): write and read.

Line 0 is home (the format's convention, from ArduPilot); our mission items follow from line 1.
Fields per line, tab-separated: seq current frame command p1 p2 p3 p4 lat lon alt autocontinue.
"""

from __future__ import annotations

import math
from pathlib import Path

from cosim.mission import FRAME_GLOBAL, NAV_WAYPOINT, Item

HEADER = "QGC WPL 110"


def _num(v: float) -> str:
    if not math.isfinite(v):
        return "0"  # NaN ("unchanged") has no text form the readers accept; 0 means default for them
    return f"{v:.8f}".rstrip("0").rstrip(".") if "." in f"{v:.8f}" else str(v)


def write_wpl(items: list[Item], path: Path, home: tuple[float, float, float]) -> Path:
    """`home` is (lat, lon, alt AMSL)."""
    lat, lon, alt = home
    lines = [HEADER, "\t".join(["0", "1", str(FRAME_GLOBAL), str(NAV_WAYPOINT), "0", "0", "0", "0",
                                f"{lat:.7f}", f"{lon:.7f}", _num(alt), "1"])]
    for k, it in enumerate(items, start=1):
        lines.append("\t".join([str(k), "0", str(it.frame), str(it.command), _num(it.param1), _num(it.param2),
                                _num(it.param3), _num(it.param4), f"{it.x / 1e7:.7f}", f"{it.y / 1e7:.7f}",
                                _num(it.z), str(int(bool(it.autocontinue)))]))
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def read_wpl(path: Path) -> tuple[list[Item], tuple[float, float, float] | None]:
    """Items (without home) and home (lat, lon, alt); raises ValueError naming the line on a bad file."""
    text = Path(path).read_text().splitlines()
    if not text or not text[0].strip().startswith("QGC WPL 110"):
        raise ValueError("first line must be 'QGC WPL 110'")
    rows = []
    for n, line in enumerate(text[1:], start=2):
        if not line.strip():
            continue
        f = line.split("\t") if "\t" in line else line.split()
        if len(f) != 12:
            raise ValueError(f"line {n}: expected 12 fields, got {len(f)}")
        try:
            rows.append((int(f[0]), int(f[1]), int(f[2]), int(f[3]), *map(float, f[4:11]), int(float(f[11]))))
        except ValueError as e:
            raise ValueError(f"line {n}: {e}") from None
    home = None
    if rows and rows[0][0] == 0:
        h = rows.pop(0)
        home = (h[8], h[9], h[10])
    items = [Item(k, r[2], r[3], 0, r[11], r[4], r[5], r[6], r[7], int(round(r[8] * 1e7)), int(round(r[9] * 1e7)),
                  r[10]) for k, r in enumerate(rows)]
    return items, home
