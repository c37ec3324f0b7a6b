"""Run and campaign metrics, and the search-theory bound printed beside them.

Per run: targets, found, success rate (found / targets), time to each find, time to the first find,
whether the first target (index 0 of the instance) was found, and the probability of success over time
(1 - the mean remaining belief mass: what the negative information says the search has achieved).

The bound is the cookie-cutter limit for a stationary circular normal target of spread sigma searched
with effort Z = W V T (sweep width x speed x time on scene): POS <= 1 - exp(-Z / (2 pi sigma^2))
(Koopman; Stone, Theory of Optimal Search). We take sigma = the Gaussian seed spread: the drifted cloud
is that Gaussian convolved with independent drift displacements, a mixture of Gaussians of the same
sigma, and no mixture component can be covered better than the Gaussian itself, so the bound holds for
the drifted cloud too (up to the small gain a searcher makes by moving with the drift). Time on scene for
a target is the time of the frames whose footprint saw any of its particles (a frame that sees none removes
none of its probability); the effort is the larger of W V T and the area those frames newly covered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def cookie_cutter_bound(sweep_width_m: float, speed_mps: float, time_on_scene_s: float, sigma_m: float,
                        searched_area_m2: float = 0.0) -> float:
    """Upper bound on the probability of success, 1 - exp(-Z / (2 pi sigma^2)).

    Z = W V T, or the area the footprint actually covered on scene if that is larger: a banked camera's
    stretched footprint really covers more than W V T, and the bound must hold for what was flown.
    """
    if time_on_scene_s <= 0.0:
        return 0.0
    if sigma_m <= 0.0:
        return 1.0
    z_m2 = max(sweep_width_m * speed_mps * time_on_scene_s, searched_area_m2)
    return 1.0 - math.exp(-z_m2 / (2.0 * math.pi * sigma_m**2))


@dataclass
class RunMetrics:
    targets: int
    found: list[bool]
    find_times_s: list[float | None]
    time_on_scene_s: list[float]
    bound_per_target: list[float]
    pos_curve: list[tuple[float, float]] = field(default_factory=list)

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
        """Bound on the expected success rate of this run: the mean of the per-target bounds."""
        return float(np.mean(self.bound_per_target)) if self.bound_per_target else 0.0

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
