"""Blind runs: each planner's expected success on paired instances, without the luck of the draw.

    PYTHONPATH=. python docs/campaigns/planner_blind.py paper-20km pos-rate,bnb35 1 30 > blind.jsonl
    PYTHONPATH=. python docs/campaigns/planner_blind.py --compare blind.jsonl pos-rate bnb35
    PYTHONPATH=. python docs/campaigns/planner_blind.py --truths 4 paper-20km pos-rate 1 30 > truths.jsonl
    PYTHONPATH=. python docs/campaigns/planner_blind.py --compare-truths a.jsonl b.jsonl

The hidden truth is moved 10,000 km away, so no run ends on a find and every planner flies its whole
search. The truth is one more draw from the belief's own distribution (forcing.truth_error off), so a
run's final belief POS is the probability that the path finds the target (the paper's success, in
expectation; after a real find a planner could still redirect to the other target, which this leaves
out). A paired difference of POS over the same instances has a far smaller spread than one of 0/1
successes, which is what made tuning at N = 30 possible (docs/campaigns/planners.md).

`--truths K` flies each instance K times instead, with K truths drawn from the belief's own particles
(numpy Generator seeded 1000 + seed, so every planner and variant meets the same truths) and counts real
finds: what a campaign measures, with K times the draws. `PR_OPTS='{"adaptive": false}'` in the
environment overrides pos-rate's options (a variant without a scenario file), `PR_CONST='{"COVER_EFFICIENCY":
0.6}'` its module constants.

Per instance it also prints where the truth lies in the belief at 1 h: the share of the belief's
probability in cells denser than the truth's own (uniform on [0, 1] when truth and belief agree).
Rows: JSON, one per instance and planner, with the POS at 30, 60 and 90 min and the cloud bound.
"""

from __future__ import annotations

import copy
import json
import sys

import numpy as np


def blind_rows(scenario_name: str, planner_names: list[str], seeds):
    from cosim import belief, loop
    from cosim import drift as D
    from cosim import scenario as S

    sc = S.load(scenario_name)
    for seed in seeds:
        inst = D.make_instance(sc, seed)
        res = D.drift(inst)
        blind = res.blind()
        hdr = []
        for k in range(res.n_targets):
            e, n = res.positions(k, 3600.0)
            te, tn = res.truth(k, 3600.0)
            g = belief.probability_grid(e, n, np.full(len(e), 1.0 / len(e)), te - 5000.0, tn - 5000.0, 100.0, 100,
                                        100)
            hdr.append(float(g[g > g[50, 50]].sum()))
        for p in planner_names:
            d = loop.run(sc, planner=p, flight="grid", seed=seed, drift_result=blind, instance=inst).metrics.as_dict()

            def at(minutes, curve=d["pos_curve"]):
                return max([q for t, q in curve if t <= minutes * 60.0], default=0.0)

            yield dict(seed=seed, planner=p, targets=res.n_targets, pos=d["belief_pos"], bound=d["search_bound"],
                       pos30=at(30), pos60=at(60), pos90=at(90), truth_hdr_1h=hdr, on_scene_s=d["time_on_scene_s"])


def _pos_rate_options_from_env() -> None:
    import os

    import planners.posrate as PR

    for name, value in json.loads(os.environ.get("PR_CONST", "{}")).items():  # module constants
        if not hasattr(PR, name):
            raise SystemExit(f"PR_CONST: planners.posrate has no constant {name}")
        setattr(PR, name, value)
    opts = json.loads(os.environ.get("PR_OPTS", "{}"))
    if not opts:
        return
    init = PR.PosRate.__init__

    def patched(self, options=None):
        init(self, options)
        self.options = self.options.model_copy(update=opts)

    PR.PosRate.__init__ = patched


def truth_rows(scenario_name: str, planner: str, seeds, k_truths: int):
    from cosim import drift as D
    from cosim import loop
    from cosim import scenario as S

    sc = S.load(scenario_name)
    for seed in seeds:
        inst = D.make_instance(sc, seed)
        res = D.drift(inst)
        rng = np.random.default_rng(1000 + seed)
        for j in range(k_truths):
            r2 = copy.copy(res)
            idx = [int(rng.integers(0, res.east_m[k].shape[1])) for k in range(res.n_targets)]
            r2.truth_east_m = [np.asarray(res.east_m[k][:, i], float) for k, i in enumerate(idx)]
            r2.truth_north_m = [np.asarray(res.north_m[k][:, i], float) for k, i in enumerate(idx)]
            m = loop.run(sc, planner=planner, flight="grid", seed=seed, drift_result=r2, instance=inst).metrics
            yield dict(seed=seed, j=j, targets=m.targets, found=m.n_found, pos=m.belief_pos)


def compare_truths(path_a: str, path_b: str) -> str:
    """Success of a minus b over the runs both hold, per instance summed over its truths, bootstrap over instances."""
    a = {(r["seed"], r["j"]): r for r in map(json.loads, open(path_a))}
    b = {(r["seed"], r["j"]): r for r in map(json.loads, open(path_b))}
    keys = sorted(set(a) & set(b))
    seeds = sorted({k[0] for k in keys})
    fa = np.array([sum(a[k]["found"] for k in keys if k[0] == s) for s in seeds], float)
    fb = np.array([sum(b[k]["found"] for k in keys if k[0] == s) for s in seeds], float)
    tg = np.array([sum(a[k]["targets"] for k in keys if k[0] == s) for s in seeds], float)
    idx = np.random.default_rng(20240601).integers(0, len(seeds), (2000, len(seeds)))
    lo, hi = np.quantile((fa - fb)[idx].sum(axis=1) / tg[idx].sum(axis=1), [0.025, 0.975])
    return (f"{len(seeds)} instances, {len(keys)} runs: success {fa.sum() / tg.sum():.3f} vs {fb.sum() / tg.sum():.3f}, "
            f"paired difference {(fa - fb).sum() / tg.sum():+.3f} [{lo:+.3f}, {hi:+.3f}]")


def compare(path: str, a: str, b: str) -> str:
    rows = [json.loads(line) for line in open(path)]
    pa = {r["seed"]: r["pos"] for r in rows if r["planner"] == a}
    pb = {r["seed"]: r["pos"] for r in rows if r["planner"] == b}
    seeds = sorted(set(pa) & set(pb))
    d = np.array([pa[s] - pb[s] for s in seeds])
    rng = np.random.default_rng(20240601)
    boot = d[rng.integers(0, len(d), (2000, len(d)))].mean(axis=1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return (f"{a} - {b}: N = {len(d)}, expected success {np.mean([pa[s] for s in seeds]):.3f} vs "
            f"{np.mean([pb[s] for s in seeds]):.3f}, paired difference {d.mean():+.3f} [{lo:+.3f}, {hi:+.3f}]")


if __name__ == "__main__":
    if sys.argv[1] == "--compare":
        print(compare(*sys.argv[2:5]))
    elif sys.argv[1] == "--compare-truths":
        print(compare_truths(*sys.argv[2:4]))
    elif sys.argv[1] == "--truths":
        _pos_rate_options_from_env()
        k, name, planner, s0, s1 = sys.argv[2:7]
        for row in truth_rows(name, planner, range(int(s0), int(s1) + 1), int(k)):
            print(json.dumps(row), flush=True)
    else:
        _pos_rate_options_from_env()
        for row in blind_rows(sys.argv[1], sys.argv[2].split(","), range(int(sys.argv[3]), int(sys.argv[4]) + 1)):
            print(json.dumps(row), flush=True)
