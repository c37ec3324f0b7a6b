"""Particle weights per target and the negative-information update.

Particle positions come from the drift (they never move here); the filter owns only weights. Weights are
kept unnormalised: they start at 1/N each and their sum is the probability that the target is still
undetected, so `w *= (1 - POD)` inside a searched footprint is exactly the search-theory update
POC' = POC (1 - POD) / (1 - POS) once renormalised. A find retires that target's belief.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.jit import KERNEL_DTYPES, jit


def centroid(east_m: np.ndarray, north_m: np.ndarray, weights: np.ndarray) -> tuple[float, float]:
    """Weighted centroid; the plain mean if every weight is zero."""
    total = float(weights.sum())
    if total <= 0.0:
        return float(np.mean(east_m)), float(np.mean(north_m))
    return float(np.dot(weights, east_m) / total), float(np.dot(weights, north_m) / total)


def eta_square(east_m: np.ndarray, north_m: np.ndarray, weights: np.ndarray, eta: float
               ) -> tuple[float, float, float]:
    """Smallest axis-aligned square centred on the weighted centroid that holds a fraction eta of the weight.

    Returns (centre_east_m, centre_north_m, half_side_m). A particle at Chebyshev distance d from the
    centroid lies inside a square of half-side h iff d <= h, so h is the weighted eta-quantile of d.
    """
    if not 0.0 < eta <= 1.0:
        raise ValueError(f"eta must be in (0, 1], got {eta}")
    ce, cn = centroid(east_m, north_m, weights)
    d = np.maximum(np.abs(east_m - ce), np.abs(north_m - cn))
    w = weights if weights.sum() > 0 else np.ones_like(d)
    order = np.argsort(d, kind="stable")
    cum = np.cumsum(w[order])
    k = int(np.searchsorted(cum, eta * cum[-1] * (1.0 - 1e-12)))
    return ce, cn, float(d[order[min(k, len(d) - 1)]])


def probability_found(weights) -> float:
    """1 - the weight left, at least 0: a weight sum of 10,000 particles can round a hair above 1."""
    return max(0.0, 1.0 - float(np.sum(weights)))


def mass_in_square(east_m, north_m, weights, centre_e, centre_n, half_side_m) -> float:
    inside = (np.abs(east_m - centre_e) <= half_side_m) & (np.abs(north_m - centre_n) <= half_side_m)
    return float(weights[inside].sum())


@jit()
def _grid_sum(east_m, north_m, weights, e0_m, n0_m, cell_m, nx, ny):
    """probability_grid's one pass: each particle's cell, its weight added in particle order (as np.add.at)."""
    grid = np.zeros(ny * nx)
    for k in range(east_m.shape[0]):
        fi = math.floor((east_m[k] - e0_m) / cell_m)
        fj = math.floor((north_m[k] - n0_m) / cell_m)
        if fi >= 0 and fi < nx and fj >= 0 and fj < ny:  # (a NaN position fails every comparison)
            grid[int(fj) * nx + int(fi)] += weights[k]
    return grid.reshape(ny, nx)


def probability_grid(east_m, north_m, weights, e0_m: float, n0_m: float, cell_m: float, nx: int, ny: int
                     ) -> np.ndarray:
    """Weight per cell on a grid with south-west corner (e0, n0); array [j_north, i_east].

    Compiled (the planners call it every plan): one pass in the positions' own precision (float32 rows stay
    float32, as numpy computes them), the same sums as the numpy formulation, bit for bit."""
    east_m, north_m = np.asarray(east_m), np.asarray(north_m)
    w = np.asarray(weights, dtype=float)
    if east_m.dtype in KERNEL_DTYPES and north_m.dtype == east_m.dtype and east_m.shape == w.shape:
        t = east_m.dtype.type
        return _grid_sum(east_m, north_m, w, t(e0_m), t(n0_m), t(cell_m), int(nx), int(ny))
    i = np.floor((east_m - e0_m) / cell_m).astype(np.int64)
    j = np.floor((north_m - n0_m) / cell_m).astype(np.int64)
    ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    grid = np.zeros(ny * nx)
    np.add.at(grid, j[ok] * nx + i[ok], w[ok])
    return grid.reshape(ny, nx)


class Belief:
    """Weights for each target's particles; `observe` applies one sensor frame."""

    def __init__(self, particles_per_target: list[int]):
        self.weights = [np.full(n, 1.0 / n) for n in particles_per_target]
        self.found = [False] * len(particles_per_target)

    @property
    def n_targets(self) -> int:
        return len(self.weights)

    def active(self) -> list[int]:
        return [k for k, f in enumerate(self.found) if not f]

    def mass(self, k: int) -> float:
        """Probability that target k is still undetected (by this belief)."""
        return float(self.weights[k].sum())

    def pos(self, k: int) -> float:
        """Probability that the search so far found target k, by this belief (`probability_found`)."""
        return probability_found(self.weights[k])

    def observe(self, k: int, inside: np.ndarray, pod) -> float:
        """Multiply the weights of target k's particles inside the footprint by (1 - pod).

        `inside` is a boolean mask or an index array; `pod` one probability for all of them, or (with an
        index array) one per index, each in [0, 1] (a lateral-range model's per-particle probability).
        Returns the probability mass removed (the POS of this frame before normalisation). Weights never
        increase.
        """
        if self.found[k]:
            return 0.0
        w = self.weights[k]
        if np.ndim(pod):
            q = np.clip(np.asarray(pod, dtype=float), 0.0, 1.0)
            before = w[inside]
            w[inside] = before * (1.0 - q)
            return float(np.dot(before, q))
        before = float(w[inside].sum())
        w[inside] *= (1.0 - pod)
        return before * pod

    def retire(self, k: int) -> None:
        """Target k was found: its belief leaves the search."""
        self.found[k] = True
