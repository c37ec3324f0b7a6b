"""Paired success difference between two sets of campaign rows, wherever they are stored.

    PYTHONPATH=. python docs/campaigns/planner_pairs.py \
        runs/i13r.sqlite:i13r-jsbsim:pos-rate:jsbsim runs/i13-jsbsim.sqlite:i13-20km-jsbsim:bnb50:jsbsim

Each side is STORE:CAMPAIGN:PLANNER:FLIGHT (optionally :VARIANT, default the empty variant). The rows are
paired by seed (the same instance: drift, truths and the number of targets depend only on the scenario and
seed), so a planner flown later into another store is compared with the rows it must beat. Success is
found / targets pooled over the common seeds; the interval is a percentile bootstrap over instances
(2,000 resamples, numpy Generator seeded 20240601), as in planner_blind.py. Also split by the number of
targets and with the mean planner share of the runs' wall time.
"""

from __future__ import annotations

import sqlite3
import sys

import numpy as np


def rows(spec: str) -> dict[int, tuple[int, int, float, float]]:
    parts = spec.split(":")
    store, campaign, planner, flight = parts[:4]
    variant = parts[4] if len(parts) > 4 else ""
    con = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
    got = con.execute("SELECT seed, found, targets, planner_wall_s, wall_time_s FROM runs WHERE campaign = ? AND "
                      "planner = ? AND flight = ? AND variant = ? AND status = 'ok'",
                      (campaign, planner, flight, variant)).fetchall()
    if not got:
        raise SystemExit(f"{spec}: no rows")
    return {int(s): (int(f), int(t), float(pw or 0.0), float(w or 0.0)) for s, f, t, pw, w in got}


def compare(spec_a: str, spec_b: str) -> str:
    a, b = rows(spec_a), rows(spec_b)
    seeds = sorted(set(a) & set(b))
    fa = np.array([a[s][0] for s in seeds], float)
    fb = np.array([b[s][0] for s in seeds], float)
    tg = np.array([a[s][1] for s in seeds], float)
    idx = np.random.default_rng(20240601).integers(0, len(seeds), (2000, len(seeds)))
    lo, hi = np.quantile((fa - fb)[idx].sum(axis=1) / tg[idx].sum(axis=1), [0.025, 0.975])
    out = [f"A = {spec_a}", f"B = {spec_b}",
           f"N = {len(seeds)} instances, {int(tg.sum())} targets: success A {fa.sum() / tg.sum():.3f}, "
           f"B {fb.sum() / tg.sum():.3f}, A - B {(fa - fb).sum() / tg.sum():+.3f} [{lo:+.3f}, {hi:+.3f}]"]
    for n in sorted(set(tg)):
        m = tg == n
        out.append(f"  {int(n)} target(s): {int(m.sum())} instances, found A {int(fa[m].sum())}, B {int(fb[m].sum())} "
                   f"of {int(tg[m].sum())}")
    for name, side in (("A", a), ("B", b)):
        share = [side[s][2] / side[s][3] for s in seeds if side[s][3] > 0]
        if share:
            out.append(f"  planner share of run wall, {name}: mean {np.mean(share):.3f}, "
                       f"summed {sum(side[s][2] for s in seeds) / sum(side[s][3] for s in seeds):.3f}")
    return "\n".join(out)


if __name__ == "__main__":
    print(compare(sys.argv[1], sys.argv[2]))
