"""What a planner's path does to the belief, flown: swath, revisits, effort per target, POS against time.

    PYTHONPATH=. python docs/campaigns/planner_flown.py paper-20km pos-rate,bnb50 jsbsim 1 6 > flown.jsonl
    PYTHONPATH=. python docs/campaigns/planner_flown.py --table flown.jsonl

Each instance is flown blind (the hidden truth moved 10,000 km away, as in planner_blind.py), so every
planner flies its whole search and the final belief POS is the probability that its path finds the
target. `--flight` may be grid or jsbsim (through the MAVLink layer, as a campaign flies it). For every
frame the footprint the frame adds (the camera's swept hull less the previous footprint; the grid
model's cell) is rasterised at 5 m in the frame that drifts with each target's cloud (the cloud's mean
displacement), which gives per target:

- `unique_km2`: the water-frame area seen at least once while searching that target (local or
  reposition plans); `swept_km2`: the area summed over those frames (each pass counted), so `revisit` = 1 - unique / swept is the share of the effort spent on water
  already seen;
- `local_s`, `transit_s`, `reposition_s`: the time under each kind of plan (the planner's labels);
  `km2_per_min`: unique area per minute of local search;
- the POS at 30, 60, 90 min and at the end, the mean groundspeed and |bank| while searching locally, and
  on the grid the share of diagonal moves.

`PR_OPTS` overrides pos-rate's options, as in planner_blind.py; `FLOWN_TRACKS=DIR` also saves each run's
frames, the clouds' centroids and the pass counts to DIR/<seed>-<planner>-<flight>.npz.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys

import numpy as np

PIXEL_M = 5.0
HALF_EXTENT_M = 15000.0
PASS_GAP_FRAMES = 20  # a pixel seen again after this many frames unseen is a new pass (10 s at 2 Hz)


def _kind(label: str) -> tuple[str, int | None]:
    m = re.search(r"target (\d+)", label)
    k = int(m.group(1)) if m else None
    for kind in ("transit", "reposition"):
        if label.startswith(kind):
            return kind, k
    return ("local", k) if k is not None else ("other", None)


def flown_rows(scenario_name: str, planner_names: list[str], flight: str, seeds):
    from cosim import drift as D
    from cosim import loop
    from cosim import scenario as S

    sc = S.load(scenario_name)
    for seed in seeds:
        inst = D.make_instance(sc, seed)
        res = D.drift(inst)
        blind = res.blind()
        tt = np.arange(0.0, sc.uav.endurance_s + 61.0, 60.0)
        cen = []
        for k in range(res.n_targets):
            c = np.array([[float(np.mean(a)) for a in res.positions(k, t)] for t in tt])
            cen.append(c)
        n_px = int(2 * HALF_EXTENT_M / PIXEL_M)
        for p in planner_names:
            counts = [np.zeros((n_px, n_px), np.uint8) for _ in range(res.n_targets)]
            last_seen = [np.full((n_px, n_px), -10**6, np.int32) for _ in range(res.n_targets)]
            origin = [c[0] for c in cen]
            frames = []
            current = {"label": ""}

            def make(scenario, name, _make=loop.make_planner, current=current):
                planner = _make(scenario, name)
                plan = planner.plan

                def wrapped(view):
                    out = plan(view)
                    current["label"] = out.label
                    return out

                planner.plan = wrapped
                return planner

            loop.make_planner = make

            def watch(frame, model, counts=counts, frames=frames, current=current, last_seen=last_seen):
                fp = frame.footprint
                frames.append((frame.t_s, frame.groundspeed_mps, abs(frame.roll_rad), frame.heading_rad, frame.east_m,
                               frame.north_m, _kind(current["label"])[1] if _kind(current["label"])[1] is not None else -1, 0.0))
                kind, target = _kind(current["label"])
                if kind == "transit" or target is None or frame.mode != "AUTO":
                    return  # a pass over a cloud in transit or on the way home is not search effort
                index = len(frames)
                corners = np.asarray(fp.corners(), float)
                for k in (target,):
                    de = np.interp(frame.t_s, tt, cen[k][:, 0]) - origin[k][0]
                    dn = np.interp(frame.t_s, tt, cen[k][:, 1]) - origin[k][1]
                    lo = np.floor((corners.min(axis=0) - (de, dn) - origin[k] + HALF_EXTENT_M) / PIXEL_M).astype(int)
                    hi = np.ceil((corners.max(axis=0) - (de, dn) - origin[k] + HALF_EXTENT_M) / PIXEL_M).astype(int)
                    lo = np.clip(lo, 0, n_px - 1)
                    hi = np.clip(hi, 0, n_px - 1)
                    if hi[0] <= lo[0] or hi[1] <= lo[1]:
                        continue
                    ii, jj = np.meshgrid(np.arange(lo[0], hi[0]), np.arange(lo[1], hi[1]), indexing="ij")
                    we = (ii + 0.5) * PIXEL_M - HALF_EXTENT_M + origin[k][0] + de
                    wn = (jj + 0.5) * PIXEL_M - HALF_EXTENT_M + origin[k][1] + dn
                    mask = np.asarray(fp.contains(we.ravel(), wn.ravel()), bool).reshape(we.shape)
                    if mask.any():
                        # A new pass over a pixel: not seen in the last PASS_GAP_FRAMES frames (a frame's
                        # footprint overlaps the last ones; a camera that wobbles sees the same water again).
                        a, b = ii[mask], jj[mask]
                        new = index - last_seen[k][a, b] > PASS_GAP_FRAMES
                        first = int((counts[k][a, b] == 0).sum())
                        frames[-1] = frames[-1][:-1] + (first * PIXEL_M**2,)  # water first seen now
                        counts[k][a[new], b[new]] = np.minimum(counts[k][a[new], b[new]].astype(np.int64) + 1, 255)
                        last_seen[k][a, b] = index

            try:
                r = loop.run(sc, planner=p, flight=flight, seed=seed, drift_result=blind, instance=inst, watch=watch)
            finally:
                loop.make_planner = make.__defaults__[0]
            d = r.metrics.as_dict()
            labels = r.labels + [(r.sim_time_s, "end")]
            span = {}
            for (t0, lab), (t1, _) in zip(labels[:-1], labels[1:]):
                key = _kind(lab)
                span[key] = span.get(key, 0.0) + (t1 - t0)
            local_intervals = [(t0, t1) for (t0, lab), (t1, _) in zip(labels[:-1], labels[1:])
                               if _kind(lab)[0] == "local"]
            fr = np.array(frames)
            if os.environ.get("FLOWN_TRACKS"):  # the water-frame tracks, for maps
                np.savez_compressed(f"{os.environ['FLOWN_TRACKS']}/{seed}-{p}-{flight}.npz", frames=fr, tt=tt,
                                    centroids=np.array(cen), counts=np.array(counts))
            on = np.zeros(len(fr), bool)
            for t0, t1 in local_intervals:
                on |= (fr[:, 0] > t0) & (fr[:, 0] <= t1)
            diag = None
            if flight == "grid":
                h = fr[:, 3]
                moving = np.r_[False, np.abs(np.diff(fr[:, 0])) > 0]
                dmod = np.abs(((h / (0.25 * math.pi)) % 2) - 1) < 0.5  # odd multiples of 45 deg
                diag = float(np.mean(dmod[on & moving])) if (on & moving).any() else None

            def at(minutes, curve=d["pos_curve"]):
                return max([q for t, q in curve if t <= minutes * 60.0], default=0.0)

            per = []
            for k in range(res.n_targets):
                c = counts[k]
                unique = float((c > 0).sum()) * PIXEL_M**2 / 1e6
                swept = float(c.sum()) * PIXEL_M**2 / 1e6
                loc = span.get(("local", k), 0.0)
                per.append(dict(target=k, local_s=loc, transit_s=span.get(("transit", k), 0.0),
                                reposition_s=span.get(("reposition", k), 0.0), unique_km2=unique,
                                swept_km2=swept, revisit=(1.0 - unique / swept) if swept else None,
                                km2_per_min=unique / (loc / 60.0) if loc else None))
            yield dict(seed=seed, planner=p, flight=flight, targets=res.n_targets, pos=d["belief_pos"],
                       pos30=at(30), pos60=at(60), pos90=at(90), sim_time_s=r.sim_time_s,
                       gs_local=float(fr[on, 1].mean()) if on.any() else None,
                       bank_local_deg=float(np.degrees(fr[on, 2].mean())) if on.any() else None,
                       diagonal=diag, per_target=per, planner_wall_s=r.planner_wall_s, wall_s=r.wall_time_s)


def table(path: str) -> str:
    rows = [json.loads(line) for line in open(path)]
    out = ["| seed | targets | planner | flight | POS 30/60/90/end | local min per target | transit min | "
           "repos. min | unique km2 | revisit | km2 per local min | gs local m/s | bank deg | diagonal |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        per = r["per_target"]
        loc = " / ".join(f"{q['local_s'] / 60:.0f}" for q in per)
        tr = sum(q["transit_s"] for q in per) / 60
        rp = sum(q["reposition_s"] for q in per) / 60
        un = sum(q["unique_km2"] for q in per)
        sw = sum(q["swept_km2"] for q in per)
        lm = sum(q["local_s"] for q in per) / 60
        out.append(f"| {r['seed']} | {r['targets']} | {r['planner']} | {r['flight']} | "
                   f"{r['pos30']:.2f}/{r['pos60']:.2f}/{r['pos90']:.2f}/{r['pos']:.2f} | {loc} | {tr:.0f} | {rp:.0f} | "
                   f"{un:.2f} | {1 - un / sw if sw else 0:.2f} | {un / lm if lm else 0:.3f} | "
                   f"{r['gs_local'] or 0:.1f} | {r['bank_local_deg'] or 0:.0f} | "
                   f"{'' if r['diagonal'] is None else format(r['diagonal'], '.2f')} |")
    return "\n".join(out)


if __name__ == "__main__":
    if sys.argv[1] == "--table":
        print(table(sys.argv[2]))
    else:
        sys.path.insert(0, "docs/campaigns")
        from planner_blind import _pos_rate_options_from_env

        _pos_rate_options_from_env()
        name, planners_csv, flight, s0, s1 = sys.argv[1:6]
        for row in flown_rows(name, planners_csv.split(","), flight, range(int(s0), int(s1) + 1)):
            print(json.dumps(row), flush=True)
