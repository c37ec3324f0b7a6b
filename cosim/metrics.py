"""Run and campaign metrics, and the bounds printed beside them.

Per run: targets, found, success rate (found / targets), time to each find, time to the first find,
whether the first target (index 0 of the instance) was found, and the probability of success over time
(1 - the mean remaining belief mass: what the negative information says the search has achieved).

The search bound (`cloud_bound`, `search_bound` in a summary) is computed from the actual cloud and holds
for every planner and every detection model here. Write w_j for particle j's prior weight, P_j for the
probability the belief says the search found it (1 - w_j,end / w_j), so the belief's POS = sum_j w_j P_j.

1. Each credit a frame gives particle j raises its pass's detection probability by some Delta >= 0 and
   multiplies its weight by 1 - q with q = Delta / (1 - p_old) (`cosim.sensor.detection`; the
   cookie-cutter's Delta is the POD of each look). The chance of surviving all looks is at least
   1 - sum Delta (union bound), so P_j <= x_j := min(1, sum of j's Deltas).
2. The effort a target took is Z = sum over credits of Delta_j a_j, with a_j particle j's share of area
   where it was (its cell's area over the particles in its cell at the drift output the frame fell in,
   cells of the footprint's side): the area the credited probability covered, measured by the cloud
   itself. It is raised to W V T (effective sweep width x speed x time on scene) when that is larger.
3. Then sum_j a*_j x_j <= Z with a*_j = the smallest share particle j had at any output the search used
   (its densest moment: where the cloud piled up on a coast the shares are small, and so is the effort
   needed to clear it), and the most mass any allocation of Z could remove is the fractional knapsack
   max sum w_j x_j over 0 <= x_j <= 1 with sum a*_j x_j <= Z: take the particles densest first (w/a*
   descending) until Z is spent. That is the heaviest area Z of the cloud, each particle in its densest
   moment. Nothing in the argument depends on the path (the planner), on p (the model) or on the
   cloud's shape, so POS <= bound in every run, stranded clouds included (tests/test_metrics.py).

A run's bound stops where its search stopped, at its last find, and counts for each target only the
frames that saw it. For comparing success rates the summary also has `whole_search_bound`: the same
argument for the mean over the targets with all the search time the flight had, from its first look at any
target's particles to its end plus the search time the flight model still had (0 after the energy reserve),
shared between the targets in the best way: one knapsack over every target's particles (weight / number of
targets) with area shares of all of them together, each at its densest moment to that end
(`whole_search_bound`). A search could not beat it in expectation, so a campaign's success rate
is set beside it.

The Gaussian figure of the earlier versions is kept beside it as `gaussian_seed_bound`: the cookie-cutter
limit 1 - exp(-Z / (2 pi sigma^2)) for a stationary circular normal target of the seed spread sigma
(Koopman; Stone, Theory of Optimal Search). It is a bound only while the cloud stays that Gaussian; a
cloud stranded on a coast, much denser, beats it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def gaussian_seed_bound(sweep_width_m: float, speed_mps: float, time_on_scene_s: float, sigma_m: float,
                        searched_area_m2: float = 0.0) -> float:
    """The Gaussian-seed figure 1 - exp(-Z / (2 pi sigma^2)) (see the module docstring: not always a bound).

    Z = W V T, or the area the footprint actually covered on scene if that is larger.
    """
    if time_on_scene_s <= 0.0:
        return 0.0
    if sigma_m <= 0.0:
        return 1.0
    z_m2 = max(sweep_width_m * speed_mps * time_on_scene_s, searched_area_m2)
    return 1.0 - math.exp(-z_m2 / (2.0 * math.pi * sigma_m**2))


CELL_KEY_LIMIT = 2 ** 30  # |cell index| below this: (i, j) packs into one int64, i * 2^31 + j


def area_shares(east_m, north_m, cell_m: float) -> np.ndarray:
    """Each particle's share of area: cell_m^2 over the number of particles in its cell (square cells
    of side cell_m on the local frame). A particle without a finite position gets a whole cell."""
    e, n = np.asarray(east_m, dtype=float), np.asarray(north_m, dtype=float)
    ok = np.isfinite(e) & np.isfinite(n)
    shares = np.full(e.shape, cell_m * cell_m)
    if ok.any():
        i = np.floor(e[ok] / cell_m)
        j = np.floor(n[ok] / cell_m)
        if max(float(np.abs(i).max()), float(np.abs(j).max())) < CELL_KEY_LIMIT:
            # one integer per cell: a 1-D unique is 15x faster than the 2-D one over (i, j) column pairs
            key = i.astype(np.int64) * (2 * CELL_KEY_LIMIT) + j.astype(np.int64)
            _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
        else:  # cells beyond 2^30 of them from the origin (a particle at 10^11 m): the column pairs
            _, inverse, counts = np.unique(np.stack([i.astype(np.int64), j.astype(np.int64)]), axis=1,
                                           return_inverse=True, return_counts=True)
        shares[ok] = cell_m * cell_m / counts[inverse.ravel()]
    return shares


def cloud_bound(prior_weights, shares_m2, effort_m2: float) -> float:
    """The most prior mass effort `effort_m2` could remove: max sum w_j x_j with 0 <= x_j <= 1 and
    sum a_j x_j <= Z (fractional knapsack, densest w/a first; the last particle taken in part)."""
    w = np.asarray(prior_weights, dtype=float)
    a = np.asarray(shares_m2, dtype=float)
    if effort_m2 <= 0.0 or w.size == 0:
        return 0.0
    order = np.argsort(-(w / a), kind="stable")
    cum_a = np.cumsum(a[order])
    whole = int(np.searchsorted(cum_a, effort_m2, side="right"))
    mass = float(w[order[:whole]].sum())
    if whole < w.size:
        left = effort_m2 - (cum_a[whole - 1] if whole else 0.0)
        mass += float(w[order[whole]]) * left / float(a[order[whole]])
    return min(1.0, mass)


class EffortLedger:
    """One target's effort for `cloud_bound`: sum of credited Delta x area share, per drift output used.

    `shares(o)` is the particles' area shares at drift output o (made once each, on first use); `add`
    charges the credits of one frame at output o; `bound` is the cloud bound for the larger of this
    effort and `floor_m2` (W V T)."""

    def __init__(self, prior_weights, positions_at_output, cell_m: float):
        self.prior = np.asarray(prior_weights, dtype=float)
        self._positions = positions_at_output
        self.cell_m = cell_m
        self._shares: dict[int, np.ndarray] = {}
        self.effort_m2 = 0.0

    def shares(self, o: int) -> np.ndarray:
        s = self._shares.get(o)
        if s is None:
            s = self._shares[o] = area_shares(*self._positions(o), self.cell_m)
        return s

    def add(self, o: int, idx, delta) -> None:
        """Charge credits Delta (one per selected particle, or one for all) to particles `idx` (indices
        or a mask) at output o."""
        sel = self.shares(o)[idx]
        self.effort_m2 += float(np.dot(sel, delta)) if np.ndim(delta) else float(sel.sum()) * float(delta)

    def bound(self, floor_m2: float = 0.0) -> float:
        effort = max(self.effort_m2, floor_m2)
        if effort <= 0.0:
            return 0.0
        if not self._shares:  # nothing was ever credited: a share map is still needed for W V T
            self.shares(0)
        densest = np.minimum.reduce(list(self._shares.values()))
        return cloud_bound(self.prior, densest, effort)


def whole_search_bound(result, ledgers, t_first_s: float | None, t_end_s: float,
                       time_left_s: float, sweep_rate_m2_s: float, cell_m: float) -> float:
    """The cloud bound of the whole search the flight could have flown, for the mean over its targets: all
    the time from its first look at any target's particles to its end, plus the search time the flight
    model still had (0 after the energy reserve), however it had been shared between the targets (a find
    stops the search's clock on that target, not the aircraft). One fractional knapsack over every target's
    particles (weight / number of targets), each at its densest moment from the first look to that end,
    with area shares of all the targets' particles together (a pass over two overlapping clouds clears
    both). The run's own bound (`search_bound`) holds its belief POS; this one is what a campaign's success
    rate is set beside: a search could not beat it in expectation. `result` is the run's drift
    (cosim.drift.DriftResult: `bracket`, and positions per target and output)."""
    n = len(ledgers)
    if n == 0 or t_first_s is None:
        return 0.0
    left = max(0.0, float(time_left_s or 0.0))
    first, last = result.bracket(t_first_s)[0], result.bracket(t_end_s + left)[0]
    densest = None
    for o in range(first, last + 1):
        e = np.concatenate([result.east_m[k][o] for k in range(n)])
        nn = np.concatenate([result.north_m[k][o] for k in range(n)])
        sh = area_shares(e, nn, cell_m)
        densest = sh if densest is None else np.minimum(densest, sh)
    prior = np.concatenate([ledger.prior / n for ledger in ledgers])
    effort = max(sum(ledger.effort_m2 for ledger in ledgers), sweep_rate_m2_s * (t_end_s - t_first_s + left))
    return cloud_bound(prior, densest, effort)


@dataclass
class RunMetrics:
    targets: int
    found: list[bool]
    find_times_s: list[float | None]
    time_on_scene_s: list[float]
    bound_per_target: list[float]  # cloud_bound per target
    pos_curve: list[tuple[float, float]] = field(default_factory=list)
    gaussian_bound_per_target: list[float] = field(default_factory=list)  # gaussian_seed_bound per target
    effort_m2_per_target: list[float] = field(default_factory=list)  # the Z each bound was computed for
    effective_sweep_width_m: float | None = None  # W of the detection model (integral of its curve)
    # the cloud bound of the whole search the flight could have flown, mean over targets (whole_search_bound)
    whole_search_bound: float | None = None

    @property
    def n_found(self) -> int:
        return int(sum(self.found))

    @property
    def success_rate(self) -> float:
        return self.n_found / self.targets if self.targets else 0.0

    @property
    def time_to_first_find_s(self) -> float | None:
        times = [t for t in self.find_times_s if t is not None]
        return min(times) if times else None

    @property
    def first_target_found(self) -> bool:
        return bool(self.found[0]) if self.found else False

    @property
    def search_bound(self) -> float:
        """Bound on the belief POS of this run: the mean of the per-target cloud bounds."""
        return float(np.mean(self.bound_per_target)) if self.bound_per_target else 0.0

    @property
    def gaussian_seed_bound(self) -> float:
        return float(np.mean(self.gaussian_bound_per_target)) if self.gaussian_bound_per_target else float("nan")

    @property
    def belief_pos(self) -> float:
        return self.pos_curve[-1][1] if self.pos_curve else 0.0

    def as_dict(self) -> dict:
        return {
            "targets": self.targets,
            "found": self.n_found,
            "found_per_target": list(map(bool, self.found)),
            "success_rate": self.success_rate,
            "time_to_find_s": self.find_times_s,
            "time_to_first_find_s": self.time_to_first_find_s,
            "first_target_found": self.first_target_found,
            "time_on_scene_s": self.time_on_scene_s,
            "search_bound": self.search_bound,
            "search_bound_per_target": self.bound_per_target,
            "whole_search_bound": self.whole_search_bound,
            "gaussian_seed_bound": self.gaussian_seed_bound,
            "gaussian_seed_bound_per_target": self.gaussian_bound_per_target,
            "search_effort_m2_per_target": [round(z, 1) for z in self.effort_m2_per_target],
            "effective_sweep_width_m": (None if self.effective_sweep_width_m is None
                                        else round(self.effective_sweep_width_m, 3)),
            "belief_pos": self.belief_pos,
            "pos_curve": [[round(t, 1), round(p, 6)] for t, p in self.pos_curve],
        }


@dataclass
class TableRow:
    planner: str
    runs: int
    success_rate: float
    mean_time_to_first_find_min: float | None
    first_target_success_rate: float
    mean_bound: float


def paper_table(summaries: list[dict]) -> list[TableRow]:
    """The paper's table from run summaries: one row per planner, in order of first appearance.

    Success rate = found targets / targets over all runs; mean time to the first find over the runs that
    found one; success on the first target = share of runs whose first target was found.
    """
    rows = []
    for planner in dict.fromkeys(s["planner"] for s in summaries):
        runs = [s for s in summaries if s["planner"] == planner and s.get("status") == "ok"]
        if not runs:
            continue
        targets = sum(s["targets"] for s in runs)
        found = sum(s["found"] for s in runs)
        ttf = [s["time_to_first_find_s"] for s in runs if s["time_to_first_find_s"] is not None]
        rows.append(TableRow(
            planner=planner,
            runs=len(runs),
            success_rate=found / targets if targets else 0.0,
            mean_time_to_first_find_min=(float(np.mean(ttf)) / 60.0) if ttf else None,
            first_target_success_rate=float(np.mean([s["first_target_found"] for s in runs])),
            mean_bound=float(np.mean([s["search_bound"] for s in runs])),
        ))
    return rows


def format_table(rows: list[TableRow], caption: str) -> str:
    head = f"{'planner':<16}{'runs':>6}{'success':>10}{'t first find':>14}{'first target':>14}{'bound':>8}"
    lines = [caption, head, "-" * len(head)]
    for r in rows:
        ttf = f"{r.mean_time_to_first_find_min:.1f} min" if r.mean_time_to_first_find_min is not None else "-"
        lines.append(f"{r.planner:<16}{r.runs:>6}{r.success_rate:>10.3f}{ttf:>14}"
                     f"{r.first_target_success_rate:>14.3f}{r.mean_bound:>8.3f}")
    return "\n".join(lines)
