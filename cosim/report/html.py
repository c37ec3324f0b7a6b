"""The run report: report.html, one self-contained page per run folder.

For a SAR coordinator or researcher reading one run: the outcome in a line, the key metrics (as in
summary.json, times in minutes), the map, probability of success over time against the search-theory
bound, the flight (altitude, speeds, energy, modes) for the flying models, the finds with their positions,
and links to the other files of the folder. Images are embedded as PNG data URIs and there are no scripts
or external URLs, so the page opens anywhere, offline, and survives being mailed on its own. Every piece
of text from the scenario or the run goes through `html.escape`.
"""

from __future__ import annotations

import base64
import io
import json
import math
from datetime import timedelta
from html import escape
from pathlib import Path
from urllib.parse import quote

import numpy as np

from cosim.belief import probability_found

MAX_LABEL_ROWS = 200  # planner decisions listed; a long replanning run has thousands and they add little
MODE_COLOURS = {"AUTO": "#dbe9f6", "LOITER": "#fde7c4", "RTL": "#f6d5d5", "TAKEOFF": "#e0f0d8", "LAND": "#e6dcf0"}
PLOT_DPI = 90  # small PNGs: the page stays a few hundred kB and the plots cost little per run

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 1.5em auto;
       max-width: 70em; padding: 0 1em; color: #1d1d1f; line-height: 1.4; }
h1 { font-size: 1.4em; margin-bottom: 0.2em; }
h2 { font-size: 1.1em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
.outcome { font-size: 1.1em; padding: 0.5em 0.8em; border-radius: 4px; background: #e6f2e6; }
.outcome.failed { background: #f8dcdc; font-weight: bold; }
table { border-collapse: collapse; margin: 0.4em 0; }
th, td { border: 1px solid #ddd; padding: 0.2em 0.6em; text-align: left; vertical-align: top; }
th { background: #f4f4f4; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
img { max-width: 100%; height: auto; border: 1px solid #ddd; }
.note { color: #666; font-size: 0.9em; }
"""


def write_report_html(result, path, map_png: Path | None = None) -> Path:
    """Write report.html for `result` (a cosim.loop.RunResult) at `path`; the other files of the run are
    those already in `path`'s folder (linked relatively, so the folder can move). Returns `path`."""
    path = Path(path)
    s = result.summary()
    frame = result.instance.frame
    flying = _has_energy(result.track)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{escape(_title(s))}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>{escape(_title(s))}</h1>",
        _outcome(s),
        "<h2>Key metrics</h2>",
        _metrics_table(s),
        "<h2>Per target</h2>",
        _targets_table(result, s),
        "<h2>Map</h2>",
        _map_section(map_png),
        "<h2>Probability of success over time</h2>",
        _img(_pos_plot_png(s, result.finds), "probability of success over time with the search-theory bound"),
        '<p class="note">Belief POS: 1 &minus; the mean remaining belief mass (what the negative information '
        "says the search achieved). Bound: cookie-cutter limit 1 &minus; exp(&minus;Z / 2&pi;&sigma;&sup2;) "
        f"with &sigma; = the seed spread ({s['settings']['seed_spread_m']:.0f} m), from the time on scene at "
        "the end of the run.</p>",
    ]
    if flying:
        spans = _mode_spans(result.track)
        flight_png = _flight_plot_png(result.track, spans, result.finds)
        parts += ["<h2>Flight</h2>", _img(flight_png, "altitude, speeds and energy left over time"),
                  "<h3>Modes flown</h3>", _modes_table(spans)]
    parts += ["<h2>Finds</h2>", _finds_table(result, frame)]
    if result.labels:
        parts.append(_labels_section(result.labels))
    parts += ["<h2>Settings</h2>", _settings_table(result, s),
              "<h2>Files of this run</h2>", _files_list(path),
              "</body></html>"]
    path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return path


def _title(s: dict) -> str:
    return f"{s['scenario']}, seed {s['seed']}: planner {s['planner']}, flight model {s['flight']}"


def _has_energy(track: dict) -> bool:
    e = np.asarray(track.get("energy_left_wh", []), dtype=float)
    return bool(len(e)) and bool(np.isfinite(e).any())


def _min(t_s: float | None, digits: int = 1) -> str:
    return "&ndash;" if t_s is None else f"{t_s / 60.0:.{digits}f}"


def _outcome(s: dict) -> str:
    ttf = s["time_to_first_find_s"]
    found = f"Found {s['found']} of {s['targets']} target{'s' if s['targets'] != 1 else ''}"
    first = "no find" if ttf is None else f"first find at {ttf / 60.0:.1f} min"
    ended = f"run ended after {s['sim_time_s'] / 60.0:.1f} min ({escape(str(s['end_reason']))})"
    if s["status"] != "ok":
        reason = escape(str(s["failure"] or s["status"]))
        return (f'<p class="outcome failed" id="outcome">FAILED: {reason}. {escape(found)}, {first}; '
                f"{ended}.</p>")
    return f'<p class="outcome" id="outcome">{escape(found)}, {first}; {ended}.</p>'


def _row(key: str, label: str, value: str, unit: str = "", num: bool = True) -> str:
    # The id lets tests (and scripts scraping reports) find a value without parsing the label text.
    cls = ' class="num"' if num else ""
    return f'<tr><th>{label}</th><td{cls} id="m-{key}">{value}</td><td>{unit}</td></tr>'


def _metrics_table(s: dict) -> str:
    per_find = ", ".join(f"{k}: {_min(t)}" for k, t in enumerate(s["time_to_find_s"]))
    on_scene = ", ".join(f"{k}: {_min(t)}" for k, t in enumerate(s["time_on_scene_s"]))
    bounds = ", ".join(f"{k}: {b:.3f}" for k, b in enumerate(s["search_bound_per_target"]))
    rows = [
        _row("targets", "targets", str(s["targets"])),
        _row("found", "found", str(s["found"])),
        _row("success_rate", "success rate (found / targets)", f"{s['success_rate']:.2f}"),
        _row("first_target_found", "first target (0) found", "yes" if s["first_target_found"] else "no", num=False),
        _row("time_to_first_find_s", "time to first find", _min(s["time_to_first_find_s"]), "min"),
        _row("time_to_find_s", "time to each find (target: time)", per_find, "min"),
        _row("belief_pos", "belief probability of success (POS)", f"{s['belief_pos']:.3f}"),
        _row("search_bound", "search-theory bound (mean over targets)", f"{s['search_bound']:.3f}"),
        _row("search_bound_per_target", "bound per target (target: bound)", bounds),
        _row("time_on_scene_s", "time on scene per target (target: time)", on_scene, "min"),
    ]
    if s["energy_left_wh"] is not None:
        rows += [_row("energy_used_wh", "energy used", f"{s['energy_used_wh']:.1f}", "Wh"),
                 _row("energy_left_wh", "energy left", f"{s['energy_left_wh']:.1f}", "Wh")]
    drift = "cached" if s["drift_cached"] else f"{s['drift_wall_s']:.2f}"
    rows += [
        _row("sim_time_s", "simulated time", _min(s["sim_time_s"]), "min"),
        _row("wall_time_s", "wall time of the search", f"{s['wall_time_s']:.2f}", "s"),
        _row("planner_wall_s", "of it in the planner", f"{s['planner_wall_s']:.2f}", "s"),
        _row("drift_wall_s", "wall time of the drift", drift, "" if s["drift_cached"] else "s",
             num=not s["drift_cached"]),
        _row("plans", "plans (planner calls)", str(s["plans"])),
        _row("status", "status", escape(str(s["status"])), num=False),
        _row("end_reason", "end reason", escape(str(s["end_reason"])), num=False),
    ]
    if s["failure"]:
        rows.append(_row("failure", "failure", escape(str(s["failure"])), num=False))
    return "<table>\n" + "\n".join(rows) + "\n</table>"


def _targets_table(result, s: dict) -> str:
    # Per-target belief POS from the final weights: a found target's weights froze at the find, so this is
    # what the path achieved for it, and their mean is the run's belief POS.
    weights = result.weights
    rows = ["<tr><th>target</th><th>reported lat [deg]</th><th>reported lon [deg]</th><th>found</th>"
            "<th>time to find [min]</th><th>time on scene [min]</th><th>belief POS</th><th>bound</th></tr>"]
    for k in range(s["targets"]):
        lat, lon = s["targets_reported_latlon"][k]
        pos = "&ndash;" if weights is None else f"{probability_found(weights[k]):.3f}"
        rows.append(f'<tr><td class="num">{k}</td><td class="num">{lat:.6f}</td><td class="num">{lon:.6f}</td>'
                    f"<td>{'yes' if s['found_per_target'][k] else 'no'}</td>"
                    f'<td class="num">{_min(s["time_to_find_s"][k])}</td>'
                    f'<td class="num">{_min(s["time_on_scene_s"][k])}</td>'
                    f'<td class="num" id="t{k}-belief_pos">{pos}</td>'
                    f'<td class="num" id="t{k}-bound">{s["search_bound_per_target"][k]:.3f}</td></tr>')
    return "<table>\n" + "\n".join(rows) + "\n</table>"


def _map_section(map_png: Path | None) -> str:
    if map_png is not None and Path(map_png).is_file():
        uri = "data:image/png;base64," + base64.b64encode(Path(map_png).read_bytes()).decode("ascii")
        return (f'<img src="{uri}" alt="map: belief particles, UAV track, hidden truth and finds">'
                '<p class="note">Also in this folder as <a href="map.png">map.png</a>.</p>')
    return '<p class="note">No map for this run (written without map.png).</p>'


def _img(png: bytes, alt: str) -> str:
    return f'<img src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}" alt="{escape(alt)}">'


def _figure_png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    # No Software/URL metadata: the page must hold nothing that looks like a link out.
    fig.savefig(buf, format="png", dpi=PLOT_DPI, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _pos_plot_png(s: dict, finds) -> bytes:
    plt = _pyplot()
    curve = np.asarray(s["pos_curve"], dtype=float).reshape(-1, 2)
    # layout="none": fixed margins below; OpenDrift's import turns on figure.autolayout for every figure,
    # and the tight layout would cost more than drawing.
    fig, ax = plt.subplots(figsize=(8, 3.4), layout="none")
    ax.step(curve[:, 0] / 60.0, curve[:, 1], where="post", c="tab:blue", lw=1.5, label="belief POS")
    ax.axhline(s["search_bound"], c="k", ls="--", lw=1,
               label=f"search-theory bound {s['search_bound']:.3f} (mean over targets)")
    for i, f in enumerate(sorted(finds, key=lambda f: f.t_s)):
        ax.axvline(f.t_s / 60.0, c="goldenrod", ls=":", lw=1.5, label="find" if i == 0 else None)
        ax.annotate(f"target {f.target}", (f.t_s / 60.0, 0.97), xycoords=("data", "axes fraction"),
                    rotation=90, va="top", ha="right", fontsize=8)
    ax.set_xlim(0.0, max(s["sim_time_s"] / 60.0, 1e-3))
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("time since takeoff [min]")
    ax.set_ylabel("probability of success [-]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.subplots_adjust(left=0.09, right=0.98, top=0.96, bottom=0.15)
    return _figure_png(fig)


def _mode_spans(track: dict) -> list[tuple[str, float, float]]:
    """(mode, start_s, end_s) for each stretch of one commander mode."""
    modes = list(track["mode"])
    t = np.asarray(track["t_s"], dtype=float)
    if not modes:
        return []
    spans = []
    start = 0
    for i in range(1, len(modes) + 1):
        if i == len(modes) or modes[i] != modes[start]:
            end_s = t[i] if i < len(modes) else t[-1]
            spans.append((str(modes[start]), float(t[start]), float(end_s)))
            start = i
    return spans


def _flight_plot_png(track: dict, spans, finds) -> bytes:
    plt = _pyplot()
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Patch

    t_min = np.asarray(track["t_s"], dtype=float) / 60.0
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.2), sharex=True, layout="none")
    axes[0].plot(t_min, track["alt_m"], c="tab:blue", lw=1)
    axes[0].set_ylabel("altitude [m]")
    axes[1].plot(t_min, track["airspeed_mps"], c="tab:blue", lw=0.8, label="airspeed")
    axes[1].plot(t_min, track["groundspeed_mps"], c="tab:orange", lw=0.8, label="groundspeed")
    axes[1].set_ylabel("speed [m/s]")
    axes[1].legend(loc="lower right", fontsize=8)
    axes[2].plot(t_min, track["energy_left_wh"], c="tab:green", lw=1)
    axes[2].set_ylabel("energy left [Wh]")
    axes[2].set_xlabel("time since takeoff [min]")
    # Mode stretches as background bands, one collection per mode and axis: a replanning run switches
    # mode dozens of times, and one axvspan per stretch would cost more than the rest of the report.
    by_mode: dict[str, list] = {}
    for mode, t0_s, t1_s in spans:
        t0, t1 = t0_s / 60.0, t1_s / 60.0
        by_mode.setdefault(mode, []).append([(t0, 0.0), (t1, 0.0), (t1, 1.0), (t0, 1.0)])
    for ax in axes:
        for mode, rects in by_mode.items():
            ax.add_collection(PolyCollection(rects, facecolors=MODE_COLOURS.get(mode, "#eeeeee"), edgecolors="none",
                                             transform=ax.get_xaxis_transform(), zorder=0))
        for f in finds:
            ax.axvline(f.t_s / 60.0, c="goldenrod", ls=":", lw=1.2)
        ax.grid(alpha=0.3)
    axes[0].legend([Patch(color=MODE_COLOURS.get(m, "#eeeeee")) for m in by_mode], [f"mode {m}" for m in by_mode],
                   loc="lower right", fontsize=8, ncol=max(1, len(by_mode)))
    axes[0].set_xlim(t_min[0], max(t_min[-1], t_min[0] + 1e-3))
    fig.subplots_adjust(left=0.1, right=0.98, top=0.98, bottom=0.08, hspace=0.08)
    return _figure_png(fig)


def _modes_table(spans) -> str:
    """Time per mode, then every stretch (folded when long: loiters between missions come and go)."""
    total: dict[str, list] = {}
    for mode, t0_s, t1_s in spans:
        total.setdefault(mode, [0, 0.0])
        total[mode][0] += 1
        total[mode][1] += t1_s - t0_s
    head = ["<tr><th>mode</th><th>stretches</th><th>total time [min]</th></tr>"]
    head += [f'<tr><td>{escape(m)}</td><td class="num">{n}</td><td class="num" id="mode-{escape(m)}">'
             f"{_min(t_s)}</td></tr>" for m, (n, t_s) in total.items()]
    rows = ["<tr><th>mode</th><th>from [min]</th><th>to [min]</th><th>duration [s]</th></tr>"]
    rows += [f'<tr><td>{escape(mode)}</td><td class="num">{_min(t0_s)}</td><td class="num">{_min(t1_s)}</td>'
             f'<td class="num">{t1_s - t0_s:.1f}</td></tr>' for mode, t0_s, t1_s in spans]
    changes = "<table>\n" + "\n".join(rows) + "\n</table>"
    if len(spans) > 12:
        changes = f"<details><summary>{len(spans)} stretches of one mode, in order</summary>{changes}</details>"
    return "<table>\n" + "\n".join(head) + "\n</table>\n" + changes


def _finds_table(result, frame) -> str:
    if not result.finds:
        return "<p>No target was found.</p>"
    start = result.scenario.start_time
    rows = ["<tr><th>target</th><th>time [min]</th><th>clock (UTC)</th><th>lat [deg]</th><th>lon [deg]</th>"
            "<th>east of takeoff [km]</th><th>north of takeoff [km]</th></tr>"]
    for i, f in enumerate(sorted(result.finds, key=lambda f: f.t_s)):
        lat, lon = frame.to_latlon(f.east_m, f.north_m)  # (lat, lon), in that order
        clock = (start + timedelta(seconds=f.t_s)).strftime("%Y-%m-%d %H:%M:%S") if start else "&ndash;"
        rows.append(f'<tr><td class="num">{f.target}</td><td class="num" id="find{i}-t">{_min(f.t_s)}</td>'
                    f"<td>{clock}</td>"
                    f'<td class="num" id="find{i}-lat">{float(lat):.6f}</td>'
                    f'<td class="num" id="find{i}-lon">{float(lon):.6f}</td>'
                    f'<td class="num">{f.east_m / 1e3:.3f}</td><td class="num">{f.north_m / 1e3:.3f}</td></tr>')
    return "<table>\n" + "\n".join(rows) + "\n</table>"


def _labels_section(labels) -> str:
    rows = ["<tr><th>time [min]</th><th>planner's note</th></tr>"]
    for t_s, text in labels[:MAX_LABEL_ROWS]:
        rows.append(f'<tr><td class="num">{_min(t_s)}</td><td>{escape(str(text))}</td></tr>')
    more = (f'<p class="note">First {MAX_LABEL_ROWS} of {len(labels)} shown.</p>'
            if len(labels) > MAX_LABEL_ROWS else "")
    # <details> folds the list without any script
    return (f"<h2>Planner decisions</h2><details><summary>{len(labels)} plan notes</summary>"
            f"<table>\n" + "\n".join(rows) + f"\n</table>{more}</details>")


def _settings_table(result, s: dict) -> str:
    sc = result.scenario
    items = [("takeoff lat, lon [deg]", f"{sc.takeoff.lat_deg:.6f}, {sc.takeoff.lon_deg:.6f}"),
             ("search start (UTC)", str(sc.start_time))]
    for key, value in s["settings"].items():
        if isinstance(value, float) and math.isfinite(value):
            value = f"{value:g}"
        elif isinstance(value, (dict, list)):
            value = json.dumps(value, sort_keys=True)
        items.append((key, str(value)))
    rows = [f"<tr><th>{escape(k)}</th><td>{escape(v)}</td></tr>" for k, v in items]
    return "<table>\n" + "\n".join(rows) + "\n</table>"


def _files_list(path: Path) -> str:
    files = sorted(p for p in path.parent.iterdir() if p.is_file() and p.name != path.name
                   and not p.name.startswith("."))
    if not files:
        return "<p>No other files.</p>"
    items = [f'<li><a href="{escape(quote(p.name))}">{escape(p.name)}</a> '
             f'<span class="note">({_size(p.stat().st_size)})</span></li>' for p in files]
    return "<ul>\n" + "\n".join(items) + "\n</ul>"


def _size(n_bytes: int) -> str:
    return f"{n_bytes} B" if n_bytes < 1024 else f"{n_bytes / 1024:.0f} kB" if n_bytes < 1024**2 \
        else f"{n_bytes / 1024**2:.1f} MB"
