"""The run map: belief particles, the flown track, the hidden truth and the finds (like the paper's figure)."""

from __future__ import annotations

import numpy as np


def plot_run(result, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from cosim.drift import on_land

    tr = result.track
    dr = result.drift
    t_end = result.sim_time_s
    fig, ax = plt.subplots(figsize=(8, 7), dpi=110)  # resized to the extent below
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"]
    xs, ys = [tr["east_m"]], [tr["north_m"]]
    found = {f.target: f for f in result.finds}
    for k in range(dr.n_targets):
        t_show = found[k].t_s if k in found else t_end
        e0, n0 = dr.positions(k, 0.0)
        e1, n1 = dr.positions(k, t_show)
        step = max(1, len(e0) // 4000)
        ax.scatter(e0[::step] / 1e3, n0[::step] / 1e3, s=1, c="0.85", lw=0, zorder=1,
                   label="belief at takeoff" if k == 0 else None)
        # Negative information: particles the camera has swept (weight down to under half) are drawn pale.
        w = result.weights[k] if result.weights is not None else np.full(len(e1), 1.0 / len(e1))
        swept = w[::step] < 0.5 / len(e1)
        es, ns = e1[::step] / 1e3, n1[::step] / 1e3
        ax.scatter(es[~swept], ns[~swept], s=1.5, c=colours[k % len(colours)], lw=0, alpha=0.5,
                   zorder=2, label=f"target {k} belief at {t_show / 60:.0f} min")
        if swept.any():
            ax.scatter(es[swept], ns[swept], s=1.5, c="0.25", lw=0, alpha=0.5, zorder=2,
                       label=f"target {k} particles searched (weight < 1/2)")
        t = dr.times_s[(dr.times_s >= 0) & (dr.times_s <= t_show)]
        truth = np.array([dr.truth(k, ti) for ti in np.append(t, t_show)])
        ax.plot(truth[:, 0] / 1e3, truth[:, 1] / 1e3, "k--", lw=1, zorder=4)
        ax.plot(truth[-1, 0] / 1e3, truth[-1, 1] / 1e3, "kx", ms=7, zorder=5)
        xs += [np.percentile(e1, [1, 99]), np.percentile(e0, [1, 99])]
        ys += [np.percentile(n1, [1, 99]), np.percentile(n0, [1, 99])]
    if result.footprints:  # flying models: what the attitude-true camera swept, frame by frame
        from matplotlib.collections import PolyCollection

        polys = [np.asarray(c, float) / 1e3 for _, c in result.footprints[::2]]
        ax.add_collection(PolyCollection(polys, facecolors="gold", edgecolors="none", alpha=0.08, zorder=2.5,
                                         label="camera footprints"))
    ax.plot(tr["east_m"] / 1e3, tr["north_m"] / 1e3, "-", c="crimson", lw=0.8, zorder=3, label="UAV track")
    ax.plot(0, 0, "^", c="k", ms=9, zorder=6, label="takeoff")
    for f in result.finds:
        ax.plot(f.east_m / 1e3, f.north_m / 1e3, "*", c="gold", mec="k", ms=16, zorder=7,
                label=f"find: target {f.target} at {f.t_s / 60:.1f} min")
    x = np.concatenate([np.ravel(a) for a in xs]) / 1e3
    y = np.concatenate([np.ravel(a) for a in ys]) / 1e3
    pad = 0.08 * max(x.max() - x.min(), y.max() - y.min(), 1.0)
    x0, x1, y0, y1 = x.min() - pad, x.max() + pad, y.min() - pad, y.max() + pad
    # Land from the same landmask OpenDrift strands particles on.
    gx, gy = np.meshgrid(np.linspace(x0, x1, 240), np.linspace(y0, y1, 240))
    lat, lon = result.instance.frame.to_latlon(gx.ravel() * 1e3, gy.ravel() * 1e3)
    land = on_land(lat, lon).reshape(gx.shape)
    ax.imshow(land, origin="lower", extent=(x0, x1, y0, y1), cmap=ListedColormap(["#e8f1fa", "#d9cfa8"]),
              vmin=0, vmax=1, zorder=0, aspect="equal")
    aspect = (x1 - x0) / (y1 - y0)
    fig.set_size_inches(min(12.0, max(5.5, 6.5 * aspect + 1.5)), 7.0)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("east of takeoff [km]")
    ax.set_ylabel("north of takeoff [km]")
    m = result.metrics
    ax.set_title(f"{result.scenario.name}, seed {result.instance.seed}, {result.planner} ({result.flight}): "
                 f"found {m.n_found}/{m.targets}\nseed spread {result.scenario.targets.spread_m:.0f} m, "
                 f"belief POS {m.belief_pos:.2f}, bound {m.search_bound:.2f}", fontsize=10)
    # Scatter dots are tiny; their legend entries get readable proxies instead of a global marker scale.
    handles, labels = ax.get_legend_handles_labels()
    from matplotlib.lines import Line2D

    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Patch

    handles = [Patch(color="gold", alpha=0.4) if isinstance(h, PolyCollection)
               else Line2D([], [], ls="", marker="o", ms=5, c=h.get_facecolor()[0]) if hasattr(h, "get_offsets")
               else h for h in handles]
    handles.append(Line2D([], [], ls="--", c="k", marker="x"))
    labels.append("hidden truth (x: at the end)")
    ax.legend(handles, labels, loc="best", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
