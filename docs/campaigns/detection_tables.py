"""The tables of docs/campaigns/detection.md from the campaign store (cosim.report.campaign does the statistics).

    PYTHONPATH=. python docs/campaigns/detection_tables.py runs/detection.sqlite > /tmp/tables.md

Campaign "detection-comparison": per distance and object, each planner under each flight model, with the
loss against grid paired by instance (bootstrap) and by target (exact McNemar). Campaign
"detection-altitude": per object, success against altitude, with the paired difference against 100 m
(the paper's altitude). Every table gives the mean belief POS, the mean cloud bound and the number of
runs whose POS exceeds their bound (0, or the bound is broken).
"""

from __future__ import annotations

import sys

import numpy as np

from cosim.report import campaign as R

OBJECTS = {"26": "life raft (LIFE-RAFT-NB-1, 2 m)", "1": "person in the water (PIW-1, 0.5 m)"}


def _settings(variant: str) -> dict:
    return dict(part.split("=", 1) for part in variant.split(";") if "=" in part)


def _ci(v, lo, hi) -> str:
    return R._ci(v, lo, hi)


def _wsw(g) -> str:
    import json

    w = [json.loads(s).get("effective_sweep_width_m") for s in g["summary_json"]]
    w = [x for x in w if x is not None]
    return f"{np.mean(w):.1f}" if w else "-"


def comparison(df) -> str:
    pt, fc = R.paper_table(df), R.flight_comparison(df)
    lines = []
    for (sc, var), cell in pt.groupby(["scenario", "variant"], sort=False):
        obj = OBJECTS.get(_settings(var).get("targets.object_type"), var)
        g = df[(df["scenario"] == sc) & (df["variant"] == var)]
        n_inst = g["seed"].nunique()
        lines += [f"#### {sc}, {obj}: {n_inst} instances (seeds {g['seed'].min()}..{g['seed'].max()})", ""]
        head = ["planner", "flight", "N", "success [Wilson 95 %]", "success [bootstrap 95 %]",
                "grid - model [paired bootstrap]", "targets lost/gained", "McNemar p", "mean POS", "mean bound",
                "runs POS > bound", "W (m)"]
        rows = []
        for r in cell.itertuples():
            f = fc[(fc["scenario"] == sc) & (fc["variant"] == var) & (fc["planner"] == r.planner) &
                   (fc["flight"] == r.flight)]
            f = f.iloc[0] if len(f) else None
            ref = f is None or f["flight"] == f["reference"]
            gr = g[(g["planner"] == r.planner) & (g["flight"] == r.flight) & (g["status"] == "ok")]
            rows.append([r.planner, r.flight, f"{r.n}" + (f" ({r.failed} failed)" if r.failed else ""),
                         _ci(r.success_rate, r.success_wilson_lo, r.success_wilson_hi),
                         _ci(r.success_rate, r.success_lo, r.success_hi),
                         "-" if ref else _ci(f["loss"], f["loss_lo"], f["loss_hi"]) + f" (N = {f['n']})",
                         "-" if ref else f"{f['lost_targets']}/{f['gained_targets']}",
                         "-" if ref else f"{f['mcnemar_p']:.3g}",
                         f"{r.pos:.3f}", f"{r.bound:.3f}", r.pos_over_bound, _wsw(gr)])
        lines += R._md(head, rows) + [""]
    return "\n".join(lines)


def altitude(df, reference_m: float = 100.0) -> str:
    pt = R.paper_table(df)
    pt["object"] = [_settings(v).get("targets.object_type") for v in pt["variant"]]
    pt["altitude_m"] = [float(_settings(v).get("uav.altitude_m", "nan")) for v in pt["variant"]]
    lines = []
    for (obj, pl, fl), cell in pt.groupby(["object", "planner", "flight"], sort=False):
        cell = cell.sort_values("altitude_m")
        lines += [f"#### {OBJECTS.get(obj, obj)}: {pl}, {fl}", ""]
        ref_var = cell[cell["altitude_m"] == reference_m]["variant"]
        base = None
        if len(ref_var):
            base = R._ok_by_seed(df[df["variant"] == ref_var.iloc[0]], pl, fl)
        head = ["altitude (m)", "N", "success [Wilson 95 %]", "success [bootstrap 95 %]",
                f"model - {reference_m:.0f} m [paired bootstrap]", "targets gained/lost", "McNemar p", "mean POS",
                "mean bound", "runs POS > bound", "W (m)"]
        rows = []
        for r in cell.itertuples():
            g = df[df["variant"] == r.variant]
            runs = R._ok_by_seed(g, pl, fl)
            diff, gl, p = "-", "-", "-"
            if base is not None and r.altitude_m != reference_m:
                seeds = runs.index.intersection(base.index)
                a, b = runs.loc[seeds], base.loc[seeds]
                d = R.bootstrap_ratio(a["found"].to_numpy(float) - b["found"].to_numpy(float),
                                      b["targets"].to_numpy(float))
                lost, gained = R.discordant_targets(b, a)
                diff = _ci(*d) + f" (N = {len(seeds)})"
                gl, p = f"{gained}/{lost}", f"{R.mcnemar_exact(lost, gained):.3g}"
            rows.append([f"{r.altitude_m:.0f}", r.n, _ci(r.success_rate, r.success_wilson_lo, r.success_wilson_hi),
                         _ci(r.success_rate, r.success_lo, r.success_hi), diff, gl, p, f"{r.pos:.3f}",
                         f"{r.bound:.3f}", r.pos_over_bound, _wsw(runs.reset_index())])
        lines += R._md(head, rows) + [""]
    return "\n".join(lines)


def repeat_check(df) -> str:
    """The altitude sweep's 100 m rows against the comparison's boustrophedon/pointmass rows at 10 km: the
    same instance, drift and truth, so the same run (identical finds, POS and bound)."""
    alt = df[(df["campaign"] == "detection-altitude") & df["variant"].str.contains("uav.altitude_m=100;|uav.altitude_m=100$")]
    cmp_ = df[(df["campaign"] == "detection-comparison") & (df["scenario"] == "paper-10km") &
              (df["planner"] == "boustrophedon") & (df["flight"] == "pointmass")]
    cols = ["found", "belief_pos", "search_bound", "time_to_first_find_s"]
    n = same = 0
    for r in alt.itertuples():
        obj = _settings(r.variant).get("targets.object_type")
        m = cmp_[(cmp_["seed"] == r.seed) & cmp_["variant"].str.endswith(f"targets.object_type={obj}")]
        if len(m):
            n += 1
            a, b = m.iloc[0], r._asdict()
            same += all((a[c] == b[c]) or (a[c] != a[c] and b[c] != b[c]) for c in cols)
    return f"{same} of {n} repeated runs identical"


def main(store: str) -> None:
    df = R.load(store)
    failed = df[df["status"] != "ok"]
    print(f"{len(df)} runs, {len(failed)} failed, {R.pos_over_bound(df[df['status'] == 'ok'])} with POS above "
          "their cloud bound.\n")
    pt = R.paper_table(df)
    above = pt[pt["success_wilson_lo"] > pt["bound"]]
    print("Cells whose success is above their mean cloud bound beyond its Wilson interval (not a breach: a find "
          f"freezes its target's POS and bound, see the note): {len(above)} of "
          f"{len(pt)}" + "".join(f"; {r.scenario} [{r.variant}] {r.planner}/{r.flight}" for r in above.itertuples())
          + ".\n")
    print(f"Repeat check (altitude 100 m against the comparison): {repeat_check(df)}.\n")
    ok = df[df["status"] == "ok"]
    for (camp, pl), g in ok.groupby(["campaign", "planner"]):
        # the truth is drawn like a particle (a twin experiment), so found targets >= the POS's sum in expectation
        print(f"Calibration, {camp} {pl}: {int(g['found'].sum())} targets found of {int(g['targets'].sum())}, "
              f"the belief's POS sums to {float((g['belief_pos'] * g['targets']).sum()):.1f}.\n")
    for name, fn in (("detection-comparison", comparison), ("detection-altitude", altitude)):
        part = df[df["campaign"] == name]
        if len(part):
            print(f"### {name}\n")
            print(fn(part))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/detection.sqlite")
