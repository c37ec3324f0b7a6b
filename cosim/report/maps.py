"""The run map (map.png), drawn as a chart a coordinator reads: latitude/longitude (WGS84) with a graticule,
north arrow and scale bar, the GSHHG coastline as vectors, UTC times, the datum (reported positions), the
belief at takeoff as probability contours, the belief still unsearched at the find (or the end), the
searched probability drawn where and when it was searched, one colour per target, the flown track, the
hidden truth and the finds; the legend outside the chart.

The chart is an equirectangular plot in degrees with the aspect 1/cos(latitude) at its centre, so a
kilometre east is as long as a kilometre north over the few tens of kilometres a search covers.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.report import utc
from cosim.report.searched import searched_times, stop_time_s

# One colour per target: the belief (light) and what was searched of it (dark), never shared.
TARGET_COLOURS = [("#1f77b4", "#08306b"), ("#ff7f0e", "#7f2704"), ("#2ca02c", "#00441b"),
                  ("#9467bd", "#3f007d"), ("#8c564b", "#3b1f17"), ("#e377c2", "#6e1650")]
SEA, LAND, COAST = "#e8f1fa", "#e3d9b4", "#7d6b3d"
MAX_DOTS = 4000  # per target and layer: a denser scatter only hides itself


def target_colours(k: int) -> tuple[str, str]:
    return TARGET_COLOURS[k % len(TARGET_COLOURS)]


def positions_at_own_times(dr, k: int, t_s: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions of particles `idx` of target k, each at its own time t_s[j] (linear between outputs)."""
    grid = np.asarray(dr.times_s, dtype=float)
    i = np.clip(np.searchsorted(grid, t_s, side="right") - 1, 0, len(grid) - 2)
    frac = np.clip((t_s - grid[i]) / (grid[i + 1] - grid[i]), 0.0, 1.0)
    e, n = dr.east_m[k], dr.north_m[k]
    pe = e[i, idx] + frac * (e[i + 1, idx] - e[i, idx])
    pn = n[i, idx] + frac * (n[i + 1, idx] - n[i, idx])
    return pe.astype(float), pn.astype(float)


def _hdr_levels(h: np.ndarray, fractions=(0.9, 0.5)) -> list[float]:
    """Density levels enclosing the given fractions of the mass of histogram h (highest density first)."""
    flat = np.sort(h.ravel())[::-1]
    cum = np.cumsum(flat)
    if cum[-1] <= 0:
        return []
    levels = [float(flat[min(np.searchsorted(cum, f * cum[-1]), len(flat) - 1)]) for f in fractions]
    return sorted(set(v for v in levels if v > 0))


def _smooth(h: np.ndarray, passes: int = 3) -> np.ndarray:
    """Binomial smoothing ([1, 2, 1] / 4 along each axis, `passes` times): a histogram's contours without
    the noise of single particles."""
    for _ in range(passes):
        p = np.pad(h, 1)
        h = (p[:-2, 1:-1] + 2 * p[1:-1, 1:-1] + p[2:, 1:-1]) / 4
        p = np.pad(h, 1)
        h = (p[1:-1, :-2] + 2 * p[1:-1, 1:-1] + p[1:-1, 2:]) / 4
    return h


def _nice(x: float) -> float:
    """1, 2 or 5 times a power of ten, at most x."""
    p = 10.0 ** math.floor(math.log10(x))
    return max(m * p for m in (1, 2, 5) if m * p <= x)


def _dms(value: float, pos: str, neg: str, step: float) -> str:
    hemi = pos if value >= 0 else neg
    v = abs(value)
    d = int(v + 1e-9)
    m = (v - d) * 60.0
    if step >= 1.0:
        return f"{d}°{hemi}"
    if abs(m - round(m)) < 1e-6 or step * 60 >= 1:
        return f"{d}°{round(m):02d}'{hemi}"
    return f"{d}°{m:04.1f}'{hemi}"


def _graticule_step(span_deg: float) -> float:
    for step in (1 / 60, 2 / 60, 5 / 60, 10 / 60, 15 / 60, 0.5, 1.0, 2.0, 5.0):
        if span_deg / step <= 6:
            return step
    return 10.0


def plot_run(result, path) -> list[str]:
    """Draw the run's map to `path` (PNG); returns the legend's entries, as drawn."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, PathPatch
    from matplotlib.path import Path as MplPath

    from cosim.report import coast

    frame = result.instance.frame
    sc = result.scenario
    start = sc.start_time
    tr = result.track
    dr = result.drift
    w_all = result.weights
    st_all = searched_times(result)
    t_end = float(result.sim_time_s)
    lat0 = float(frame.lat0_deg)
    handles: list = []
    labels: list[str] = []
    layers = []  # (lon, lat) arrays that set the extent
    # layout "none": OpenDrift's import turns on figure.autolayout, and the layout is fixed below
    fig = Figure(figsize=(11.0, 7.4), dpi=110, layout="none")  # no pyplot: half the import, no global state
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.08, 0.08, 0.58, 0.82))
    ax.set_facecolor(SEA)

    tlat, tlon = frame.to_latlon(tr["east_m"], tr["north_m"])
    layers.append((np.atleast_1d(tlon), np.atleast_1d(tlat)))
    contour_jobs = []
    for k in range(dr.n_targets):
        light, dark = target_colours(k)
        n = dr.east_m[k].shape[1]
        step = max(1, n // MAX_DOTS)
        t_show = stop_time_s(result, k)
        st = st_all[k]
        # the belief at takeoff, as the regions holding 50 % and 90 % of it
        e0, n0 = dr.positions(k, 0.0)
        la0, lo0 = frame.to_latlon(e0, n0)
        contour_jobs.append((k, lo0, la0))
        layers.append((np.percentile(lo0, [0.5, 99.5]), np.percentile(la0, [0.5, 99.5])))
        # what was still unsearched at t_show, where it was then
        e1, n1 = dr.positions(k, t_show)
        la1, lo1 = frame.to_latlon(e1, n1)
        unsearched = ~(st <= t_show)
        sel = np.flatnonzero(unsearched)[::step]
        ax.scatter(lo1[sel], la1[sel], s=2.0, c=light, lw=0, alpha=0.55, zorder=2)
        handles.append(Line2D([], [], ls="", marker="o", ms=5, c=light))
        labels.append(f"target {k}: belief not yet searched at {utc(start, t_show)}")
        layers.append((np.percentile(lo1, [0.5, 99.5]), np.percentile(la1, [0.5, 99.5])))
        # searched particles, where they were when the camera saw them; darker = more probability removed
        idx = np.flatnonzero(st <= t_show)
        if idx.size:
            idx = idx[::max(1, idx.size // MAX_DOTS)]
            pe, pn = positions_at_own_times(dr, k, st[idx], idx)
            sla, slo = frame.to_latlon(pe, pn)
            removed = 1.0 - np.asarray(w_all[k], float)[idx] * n
            ax.scatter(slo, sla, s=2.5, c=dark, lw=0, alpha=np.clip(0.25 + 0.6 * removed, 0, 1), zorder=2.2)
            handles.append(Line2D([], [], ls="", marker="o", ms=5, c=dark))
            labels.append(f"target {k}: searched probability, where it was searched "
                          f"({probability_removed(result, k):.0%} removed)")
        # the hidden truth until the find or the end
        times = np.append(dr.times_s[(dr.times_s >= 0) & (dr.times_s <= t_show)], t_show)
        truth = np.array([dr.truth(k, ti) for ti in times])
        ula, ulo = frame.to_latlon(truth[:, 0], truth[:, 1])
        ax.plot(ulo, ula, "--", c="k", lw=1.0, zorder=4)
        ax.plot(ulo[-1], ula[-1], "x", c="k", ms=8, mew=2, zorder=5)
        layers.append((np.atleast_1d(ulo), np.atleast_1d(ula)))
        # the datum: the position reported for this target
        dla, dlo = result.instance.targets_latlon[k]
        ax.plot(dlo, dla, "D", c=light, mec="k", ms=8, zorder=6)
        layers.append((np.array([dlo]), np.array([dla])))
    if dr.n_targets:  # (a rehearsal may drift nothing: then neither is drawn, nor named)
        report_t = -float(sc.targets.lead_time_s)
        handles.append(Line2D([], [], ls="", marker="D", c="0.6", mec="k", ms=7))
        labels.append(f"datum: reported position ({utc(start, report_t)})")
        handles.append(Line2D([], [], ls="--", c="k", marker="x", mew=2))
        labels.append("hidden truth (x: at the find or the end)")

    if result.footprints:  # flying models: what the attitude-true camera swept
        from cosim.report import footprints_latlon

        polys = [np.column_stack([flo, fla]) for _, fla, flo in footprints_latlon(result)[::2]]
        ax.add_collection(PolyCollection(polys, facecolors="gold", edgecolors="none", alpha=0.10, zorder=2.5))
        handles.append(Patch(color="gold", alpha=0.5))
        labels.append("camera footprints")
    ax.plot(tlon, tlat, "-", c="crimson", lw=0.7, alpha=0.75, zorder=3)
    handles.append(Line2D([], [], c="crimson", lw=1.5))
    labels.append(f"UAV track {utc(start, 0.0)}–{utc(start, t_end)}")
    ax.plot(sc.takeoff.lon_deg, sc.takeoff.lat_deg, "^", c="k", ms=9, zorder=6)
    handles.append(Line2D([], [], ls="", marker="^", c="k", ms=8))
    labels.append(f"takeoff {utc(start, 0.0)}")
    if len(tlon) > 1:  # where the flight ended, and how (landed, home, ditched, out of time)
        ax.plot(tlon[-1], tlat[-1], "s", c="crimson", mec="k", ms=7, zorder=6)
        handles.append(Line2D([], [], ls="", marker="s", c="crimson", mec="k", ms=6))
        why = (result.end_reason or "").replace("failure: ", "failed: ")
        labels.append(f"end {utc(start, t_end)}: {why[:80]}")
    for f in sorted(result.finds, key=lambda f: f.t_s):
        fla, flo = frame.to_latlon(f.east_m, f.north_m)
        ax.plot(flo, fla, "*", c="gold", mec="k", ms=17, zorder=7)
        handles.append(Line2D([], [], ls="", marker="*", c="gold", mec="k", ms=13))
        labels.append(f"find: target {f.target} at {utc(start, f.t_s)} ({float(fla):.4f}, {float(flo):.4f})")

    # extent: everything above, padded, at the chart's aspect
    lon = np.concatenate([np.ravel(a) for a, _ in layers])
    lat = np.concatenate([np.ravel(b) for _, b in layers])
    cos0 = math.cos(math.radians(lat0))
    x0, x1, y0, y1 = float(lon.min()), float(lon.max()), float(lat.min()), float(lat.max())
    pad = 0.06 * max((x1 - x0) * cos0, y1 - y0, 0.01)
    x0, x1, y0, y1 = x0 - pad / cos0, x1 + pad / cos0, y0 - pad, y1 + pad
    # the axes box is 0.58 x 0.82 of an 11 x 7.4 in figure: widen the shorter side to fill it
    box_aspect = (0.58 * 11.0) / (0.82 * 7.4)  # width / height of the axes, in inches
    w_km, h_km = (x1 - x0) * cos0, (y1 - y0)
    if w_km / h_km < box_aspect:
        grow = (box_aspect * h_km - w_km) / cos0 / 2
        x0, x1 = x0 - grow, x1 + grow
    else:
        grow = (w_km / box_aspect - h_km) / 2
        y0, y1 = y0 - grow, y1 + grow

    # belief at takeoff: 50 % / 90 % regions (on a 120-cell histogram of the particles)
    for k, lo0, la0 in contour_jobs:
        light, _ = target_colours(k)
        bins = [np.linspace(x0, x1, 121), np.linspace(y0, y1, 121)]
        h, xe, ye = np.histogram2d(lo0, la0, bins=bins)
        h = _smooth(h)
        levels = _hdr_levels(h)
        if levels:
            xc, yc = (xe[:-1] + xe[1:]) / 2, (ye[:-1] + ye[1:]) / 2
            ax.contour(xc, yc, h.T, levels=levels, colors=[light], linewidths=[1.0, 1.8][:len(levels)],
                       linestyles="-", zorder=2.8)
            ax.contour(xc, yc, h.T, levels=levels, colors=["k"], linewidths=0.4, linestyles=":", zorder=2.8)
        handles.append(Line2D([], [], c=light, lw=1.8))
        labels.append(f"target {k}: belief at takeoff {utc(start, 0.0)} (50 % and 90 % regions)")

    # coastline (GSHHG, full resolution), as vectors
    land = coast.land(x0, y0, x1, y1)
    verts, codes = [], []  # one compound path: matplotlib's per-patch work made 17,000 islands cost 30 s
    for rings in coast.polygons_lonlat(land):
        for ring in rings:
            c = np.full(len(ring), MplPath.LINETO, dtype=MplPath.code_type)
            c[0], c[-1] = MplPath.MOVETO, MplPath.CLOSEPOLY
            verts.append(ring)
            codes.append(c)
    if verts:
        verts, codes = np.concatenate(verts), np.concatenate(codes)  # the view's limits are set below: no per-vertex data-limit walk (1.2 M vertices on a long flight)
        from matplotlib.collections import PatchCollection

        ax.add_collection(PatchCollection([PathPatch(MplPath(verts, codes), facecolor=LAND, edgecolor=COAST, lw=0.7)],
                                          match_original=True, zorder=1), autolim=False)
    handles.append(Patch(facecolor=LAND, edgecolor=COAST))
    labels.append("land (GSHHG coastline)")

    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect(1.0 / cos0)
    _graticule(ax, x0, x1, y0, y1)
    _north_arrow(ax)
    _scale_bar(ax, x0, x1, y0, y1, cos0)
    m = result.metrics
    rehearsal = getattr(result, "rehearsal", None)
    what = f"rehearsal of {rehearsal['plan']}" if rehearsal and rehearsal.get("plan") else result.planner
    outcome = (f"found {m.n_found}/{m.targets}, belief POS {m.belief_pos:.2f}" if m.targets
               else "no targets drifted")
    spread = f", seed spread {sc.targets.spread_m:.0f} m" if m.targets else ""
    ax.set_title(f"{sc.name}, seed {result.instance.seed}, {what} ({result.flight}): {outcome}\n"
                 f"takeoff {start.strftime('%Y-%m-%d %H:%M')} UTC{spread}; "
                 "WGS84 latitude/longitude", fontsize=9.5, loc="left")
    import textwrap

    named = list(labels)
    labels = [textwrap.fill(t, 50, subsequent_indent="  ") for t in labels]
    fig.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.675, 0.90), fontsize=7.5, frameon=False,
               borderaxespad=0.0, handlelength=1.8)
    fig.savefig(path, metadata={"Software": None})
    return named


def probability_removed(result, k: int) -> float:
    """1 - the weight left of target k: the belief POS the search achieved for it."""
    from cosim.belief import probability_found

    return 0.0 if result.weights is None else probability_found(result.weights[k])


def _graticule(ax, x0, x1, y0, y1) -> None:
    from matplotlib.ticker import FixedLocator, FuncFormatter

    step = _graticule_step(max(x1 - x0, y1 - y0))
    xt = np.arange(math.ceil(x0 / step) * step, x1, step)
    yt = np.arange(math.ceil(y0 / step) * step, y1, step)
    ax.xaxis.set_major_locator(FixedLocator(xt))
    ax.yaxis.set_major_locator(FixedLocator(yt))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: _dms(v, "E", "W", step)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: _dms(v, "N", "S", step)))
    ax.tick_params(labelsize=8, top=True, right=True, labeltop=False, labelright=False, direction="in")
    ax.grid(True, c="0.45", lw=0.4, alpha=0.6, zorder=0.5)
    ax.set_axisbelow(False)


def _north_arrow(ax) -> None:
    ax.annotate("", xy=(0.05, 0.95), xytext=(0.05, 0.83), xycoords="axes fraction", zorder=9,
                arrowprops=dict(facecolor="k", edgecolor="k", width=3, headwidth=11, headlength=11))
    ax.text(0.05, 0.965, "N", transform=ax.transAxes, ha="center", va="bottom", fontsize=11, weight="bold",
            zorder=9)


def _scale_bar(ax, x0, x1, y0, y1, cos0) -> None:
    km_per_deg_lat = 111.32
    width_km = (x1 - x0) * cos0 * km_per_deg_lat
    length_km = _nice(width_km / 5.0)
    dlon = length_km / (km_per_deg_lat * cos0)
    bx, by = x0 + 0.05 * (x1 - x0), y0 + 0.05 * (y1 - y0)
    half = dlon / 2
    ax.fill([bx - 0.02 * (x1 - x0), bx + dlon + 0.02 * (x1 - x0), bx + dlon + 0.02 * (x1 - x0),
             bx - 0.02 * (x1 - x0)], [by - 0.02 * (y1 - y0)] * 2 + [by + 0.06 * (y1 - y0)] * 2,
            c="white", alpha=0.8, zorder=8.5, lw=0)
    ax.fill([bx, bx + half, bx + half, bx], [by, by, by + 0.008 * (y1 - y0), by + 0.008 * (y1 - y0)],
            c="k", zorder=9, lw=0)
    ax.fill([bx + half, bx + dlon, bx + dlon, bx + half],
            [by, by, by + 0.008 * (y1 - y0), by + 0.008 * (y1 - y0)], facecolor="white", edgecolor="k",
            zorder=9, lw=0.6)
    label = f"{length_km:g} km" if length_km >= 1 else f"{length_km * 1000:g} m"
    ax.text(bx + dlon / 2, by + 0.015 * (y1 - y0), label, ha="center", va="bottom", fontsize=8, zorder=9)
