"""Global-local branch and bound, the paper's own planner.

Messmer & Zell, "Evaluating UAV Path Planning Algorithms for Realistic Maritime Search and Rescue
Missions": fly towards the eta-rectangle of the current target; once inside, plan a local path over a
window (the rectangle plus a margin) for up to the search time (15/35/50 minutes, presets bnb15, bnb35,
bnb50) with branch and bound, scoring a path by the particle mass it observes; the public code caps the
search at 200,000 node expansions.

Owns the global-local logic, the local branch and bound and the planner's state for one run:

- Global: the current target follows planners.common.target_order. Outside the window the UAV flies to the
  nearest point of the target's forecast eta-square (the square at the arrival time, iterated), re-aimed
  every `transit_replan_s`.
- Local: the window is the eta-square (of the unfound weight) plus `window_margin_m`, in whole cells. The
  weights are binned on it (cosim.belief.probability_grid) at a representative forecast time, half a horizon
  ahead, and scaled by the POD. `_branch_and_bound` finds the path of `horizon_cells` moves to 4 or 8
  neighbours that observes the most mass (a cell counts once), exactly unless the node cap stops it first.
  The whole path is flown and the planner asks again after its first `execute_cells` moves (receding
  horizon). If the best path in reach observes almost nothing (the neighbourhood is searched out), the UAV
  repositions to the window's heaviest area instead of wandering.
- Time: after `search_time_s` of local search on a target the planner moves on to the next target in the
  order; after the last one a new cycle starts, so the UAV keeps searching until the run ends. The new
  cycle's order is recomputed from where the UAV is, so the target just finished usually comes first
  again (a second search_time_s there instead of a transit); `recycle = "alternate"` starts it on another
  target instead. A find also moves on.
- Score: the paper's counts a path's mass per move, so a diagonal (sqrt 2 of the flight time) is worth
  a straight move. `time_true = true` maximises mass per second of flight instead, with a bound that is
  admissible for the rate (see `_branch_and_bound`).

Differences from the public code, on purpose: the bound is admissible (so with the cap not hit the local
path is optimal, which tests check against exhaustive search), cells are metric squares, and the kernel is
compiled with numba (about 50 ns per node expansion) so a 2 h mission costs well under a second of planning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from cosim import belief
from cosim.jit import KERNEL_DTYPES, jit
from planners import preset, register
from planners.base import Options, Plan, TargetView, View, Waypoint
from planners.common import (TargetCycle, cell_waypoints, fly_home, move_time_s, path_time_s,
                             vehicle_cell, waypoint)

# Moves: 4-neighbours first, then diagonals; _REV[m] is the move undoing m.
_DI = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DJ = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)
_REV = np.array([1, 0, 3, 2, 7, 6, 5, 4], dtype=np.int64)


class BnbOptions(Options):
    search_time_s: float = Field(900.0, gt=0.0, description="local search time on a target before moving on")
    node_cap: int = Field(200_000, ge=0, description="node expansions per local plan (0: greedy rollout only)")
    window_margin_m: float = Field(300.0, ge=0.0, description="margin around the eta-square of the window")
    eta: float = Field(0.75, gt=0.0, le=1.0, description="fraction of the weight in the eta-square")
    horizon_cells: int = Field(12, ge=1, le=40, description="moves per local plan")
    execute_cells: int = Field(6, ge=1, le=40, description="moves flown before planning again")
    transit_replan_s: float = Field(90.0, gt=0.0, description="re-aim at the drifting square this often")
    reposition_fraction: float = Field(
        0.05, ge=0.0, le=1.0,
        description="reposition when the best local path observes less than this fraction of the mass of "
                    "the window's horizon_cells heaviest cells")
    intercept_iterations: int = Field(3, ge=1, le=20)
    time_true: bool = Field(
        False, description="score local paths by mass per second of flight (a diagonal takes sqrt 2 of the "
                           "time) instead of mass per move (the paper's)")
    recycle: Literal["nearest", "alternate"] = Field(
        "nearest", description="when every target had its search time, start the next cycle with the nearest "
                               "target (the paper's; often the one just searched) or with another one")

    @field_validator("execute_cells")
    @classmethod
    def _execute_within_horizon(cls, value: int, info: ValidationInfo) -> int:
        horizon = info.data.get("horizon_cells")
        if horizon is not None and value > horizon:
            raise ValueError(f"must not exceed horizon_cells ({horizon}), got {value}")
        return value


@dataclass(frozen=True)
class LocalPath:
    cells: tuple[tuple[int, int], ...]  # (i, j) in the mass grid, start first; horizon + 1 cells
    score: float  # mass observed, each cell once
    expansions: int
    capped: bool  # the node cap stopped the search: the path is the best found, not proven optimal
    moves: float = 0.0  # flight time in straight moves (a diagonal is sqrt 2)

    @property
    def rate(self) -> float:
        """Mass observed per straight move's time."""
        return self.score / self.moves if self.moves > 0 else 0.0


@jit(nogil=True)
def _branch_and_bound(mass, si, sj, horizon, eight, node_cap, diag_time):
    """Path of `horizon` moves from cell (si, sj) maximising the mass observed per unit of flight time.

    mass[j, i] >= 0; moves to the 4 (eight=False) or 8 neighbours inside the grid. With p_0 = start:

        J(p) = sum of m_c over the distinct cells c of {p_1, ..., p_H}

    Bound at a node (depth d, cell c reached by move a, collected g, r = H - d moves left):

        U = g + min(W_r(c, a), S_r)
        W_r(c, a) = max( max_{b != rev(a)} [m_{c+b} + W_{r-1}(c+b, b)],  W_{r-1}(c - a, rev(a)) ),  W_0 = 0
        S_r       = sum of the r largest masses

    W is the best r-move walk that may repeat cells (so never less than a real path) except that stepping
    straight back collects nothing (on a real path that cell was just visited). Both terms ignore that a cell
    counts once elsewhere, so U >= J of every completion.

    Time: a straight move takes 1, a diagonal `diag_time` (sqrt 2 for the metres flown; 1 scores per move,
    the paper's way). The objective is the rate J(p) / T(p), T the path's flight time, and the bound at a
    node with time tau so far is U / (tau + r): every completion observes at most U and takes at least r
    straight moves more, so the rate bound is admissible too. With diag_time = 1 every path takes H and the
    rate orders paths exactly as J does. The incumbent starts as a greedy rollout on the same key; children
    are tried in descending bound and cut when it is <= the incumbent's rate. At most `node_cap` nodes are
    expanded, then the incumbent is returned.

    Returns (path as flat cell indices j * nx + i, best J / T (J when diag_time is 1), expansions, capped).
    """
    ny, nx = mass.shape
    n_moves = 8 if eight else 4
    n_cells = nx * ny
    m = mass.ravel()
    nbr = np.full((n_cells, n_moves), -1, np.int64)
    for j in range(ny):
        for i in range(nx):
            for b in range(n_moves):
                i2, j2 = i + _DI[b], j + _DJ[b]
                if 0 <= i2 < nx and 0 <= j2 < ny:
                    nbr[j * nx + i, b] = j2 * nx + i2
    # W_r is needed only where the search can stand with r moves left: within H - r cells of the start.
    W = np.zeros((horizon + 1, n_cells, n_moves))
    for r in range(1, horizon + 1):
        reach = horizon - r
        for j in range(max(0, sj - reach), min(ny, sj + reach + 1)):
            for i in range(max(0, si - reach), min(nx, si + reach + 1)):
                c = j * nx + i
                top1, top2, arg1 = 0.0, 0.0, -1
                for b in range(n_moves):
                    nb = nbr[c, b]
                    if nb >= 0:
                        x = m[nb] + W[r - 1, nb, b]
                        if x > top1:
                            top1, top2, arg1 = x, top1, b
                        elif x > top2:
                            top2 = x
                for a in range(n_moves):
                    best_w = top2 if arg1 == _REV[a] else top1
                    back = nbr[c, _REV[a]]
                    if back >= 0 and W[r - 1, back, _REV[a]] > best_w:
                        best_w = W[r - 1, back, _REV[a]]
                    W[r, c, a] = best_w
    desc = np.sort(m)[::-1]
    S = np.zeros(horizon + 1)
    for r in range(1, horizon + 1):
        S[r] = S[r - 1] + (desc[r - 1] if r - 1 < n_cells else 0.0)

    # With every move taking the same time the rate orders paths as J does: J itself is compared then, in
    # exactly the paper's arithmetic (dividing by H could merge near-ties of sums of 1/N masses).
    per_second = diag_time != 1.0
    start = sj * nx + si
    visits = np.zeros(n_cells, np.int64)
    path = np.empty(horizon + 1, np.int64)
    g = np.zeros(horizon + 1)
    tau = np.zeros(horizon + 1)
    path[0] = start
    visits[start] = 1
    for d in range(horizon):  # greedy rollout: the first incumbent
        c, r = path[d], horizon - d - 1
        pick, step_best, key_best = c, 1.0, -1.0
        for b in range(n_moves):
            nb = nbr[c, b]
            if nb >= 0:
                step = diag_time if b >= 4 else 1.0
                key = ((m[nb] if visits[nb] == 0 else 0.0) + min(W[r, nb, b], S[r])) / (
                    (step + r) if per_second else 1.0)
                if key > key_best:
                    pick, step_best, key_best = nb, step, key
        path[d + 1] = pick
        g[d + 1] = g[d] + (m[pick] if visits[pick] == 0 else 0.0)
        tau[d + 1] = tau[d] + step_best
        visits[pick] += 1
    best, best_path = g[horizon] / (tau[horizon] if per_second else 1.0), path.copy()
    for d in range(1, horizon + 1):
        visits[path[d]] -= 1

    kids = np.empty((horizon, n_moves), np.int64)
    kid_step = np.empty((horizon, n_moves))
    kid_u = np.empty((horizon, n_moves))
    n_kids = np.zeros(horizon, np.int64)
    nxt = np.zeros(horizon, np.int64)
    expansions, capped, d, c = 0, False, 0, start
    while True:
        if d < horizon:  # expand the node at depth d: children sorted by bound, hopeless ones dropped
            if expansions >= node_cap:
                capped = True
                break
            expansions += 1
            r, k = horizon - d - 1, 0
            for b in range(n_moves):
                nb = nbr[c, b]
                if nb < 0:
                    continue
                step = diag_time if b >= 4 else 1.0
                u = (g[d] + (m[nb] if visits[nb] == 0 else 0.0) + min(W[r, nb, b], S[r])) / (
                    (tau[d] + step + r) if per_second else 1.0)
                if u <= best:
                    continue
                q = k
                while q > 0 and kid_u[d, q - 1] < u:
                    kid_u[d, q], kids[d, q], kid_step[d, q] = kid_u[d, q - 1], kids[d, q - 1], kid_step[d, q - 1]
                    q -= 1
                kid_u[d, q], kids[d, q], kid_step[d, q] = u, nb, step
                k += 1
            n_kids[d], nxt[d] = k, 0
        else:  # a leaf: a complete path
            leaf = g[d] / (tau[d] if per_second else 1.0)
            if leaf > best:
                best = leaf
                best_path[:] = path
            visits[path[d]] -= 1
            d -= 1
        while True:  # descend into the next child that can still win, backtracking as needed
            if nxt[d] < n_kids[d] and kid_u[d, nxt[d]] > best:
                c = kids[d, nxt[d]]
                tau[d + 1] = tau[d] + kid_step[d, nxt[d]]
                nxt[d] += 1
                g[d + 1] = g[d] + (m[c] if visits[c] == 0 else 0.0)
                visits[c] += 1
                d += 1
                path[d] = c
                break
            if d == 0:
                return best_path, best, expansions, capped
            visits[path[d]] -= 1
            d -= 1
    return best_path, best, expansions, capped


def local_path(mass: np.ndarray, start: tuple[int, int], horizon: int, connectivity: int = 8,
               node_cap: int = 200_000, time_true: bool = False) -> LocalPath:
    """Best path of `horizon` moves over mass[j, i] from start (i, j); see `_branch_and_bound`.

    time_true=False: the most mass in `horizon` moves (the paper's score: a diagonal counts as one move);
    True: the most mass per second of flight (a diagonal takes sqrt 2 of a straight move's time).

    Only cells within `horizon` moves of the start can matter, so the kernel sees that crop of the grid.
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity}")
    ny, nx = mass.shape
    si, sj = start
    if not (0 <= si < nx and 0 <= sj < ny):
        raise ValueError(f"start {start} outside the {nx} x {ny} grid")
    if nx * ny < 2:
        raise ValueError("the grid needs at least two cells to move in")
    i0, i1 = max(0, si - horizon), min(nx, si + horizon + 1)
    j0, j1 = max(0, sj - horizon), min(ny, sj + horizon + 1)
    crop = np.ascontiguousarray(mass[j0:j1, i0:i1], dtype=np.float64)
    flat, _rate, expansions, capped = _branch_and_bound(crop, si - i0, sj - j0, int(horizon), connectivity == 8,
                                                int(node_cap), math.sqrt(2.0) if time_true else 1.0)
    w = i1 - i0
    cells = tuple((int(c % w) + i0, int(c // w) + j0) for c in flat)
    return LocalPath(cells, path_score(mass, cells), int(expansions), bool(capped), path_moves(cells))


def path_moves(cells) -> float:
    """Flight time of a cell path in straight moves (a diagonal is sqrt 2)."""
    return float(sum(math.sqrt(2.0) if (a[0] != b[0] and a[1] != b[1]) else 1.0 for a, b in zip(cells[:-1], cells[1:])))


def path_score(mass: np.ndarray, cells) -> float:
    """Mass observed along a path, each cell once, the start excluded (it is where the UAV already is)."""
    return float(sum(mass[j, i] for i, j in set(cells[1:]) - {cells[0]}))


def eta_square_binned(east_m: np.ndarray, north_m: np.ndarray, weights: np.ndarray, eta: float,
                      bin_m: float) -> tuple[float, float, float]:
    """Like cosim.belief.eta_square, with the half-side rounded up to a multiple of bin_m.

    A histogram of the Chebyshev distances instead of a sort (about 20 times faster on 10,000 particles);
    the square still holds at least eta and is at most one bin larger. The window is whole cells anyway.
    """
    w = weights if float(weights.sum()) > 0.0 else np.ones_like(weights)
    ce, cn = belief.centroid(east_m, north_m, w)
    # Stray or undefined positions go in one far bin: they can only make the square larger.
    far_bins = 1e6
    e, n, w = np.asarray(east_m), np.asarray(north_m), np.asarray(w, dtype=float)
    if e.dtype in KERNEL_DTYPES and n.dtype == e.dtype and e.shape == w.shape:
        t = e.dtype.type  # the positions' own precision, as numpy computes with them
        k = _chebyshev_bin(e, n, w, t(ce), t(cn), t(bin_m), t(far_bins), float(eta))
        return ce, cn, (k + 1) * bin_m
    d = np.maximum(np.abs(e - ce), np.abs(n - cn))
    cum = np.cumsum(np.bincount(np.fmin(d / bin_m, far_bins).astype(np.int64), weights=w))
    k = int(np.searchsorted(cum, eta * cum[-1] * (1.0 - 1e-12)))
    return ce, cn, (k + 1) * bin_m


def warm_belief_kernels() -> None:
    """Load (or compile) the belief kernels every plan uses, for the drift's float32 positions and float64
    ones, once per process in a planner's constructor rather than inside its first timed plan()."""
    for dtype in KERNEL_DTYPES:
        e = np.zeros(1, dtype=dtype)
        belief.probability_grid(e, e, np.ones(1), 0.0, 0.0, 1.0, 1, 1)
        eta_square_binned(e, e, np.ones(1), 0.5, 1.0)


@jit()
def _chebyshev_bin(east_m, north_m, w, ce, cn, bin_m, far_bins, eta):
    """eta_square_binned's histogram in one compiled pass: the first bin of Chebyshev distance from (ce, cn)
    at which the weight summed outwards reaches eta of the total (the numpy formulation's bincount, cumsum
    and searchsorted, summed in the same order: the same bin)."""
    n = east_m.shape[0]
    bins = np.empty(n, np.int64)
    top = 0
    for k in range(n):
        b = max(abs(east_m[k] - ce), abs(north_m[k] - cn)) / bin_m
        b = far_bins if math.isnan(b) else min(b, far_bins)  # (np.fmin: a NaN distance goes to the far bin)
        bins[k] = int(b)
        top = max(top, bins[k])
    weight = np.zeros(top + 1)
    for k in range(n):
        weight[bins[k]] += w[k]
    total = 0.0
    for b in range(top + 1):
        total += weight[b]
    threshold = eta * total * (1.0 - 1e-12)
    cum = 0.0
    for b in range(top + 1):
        cum += weight[b]
        if cum >= threshold:
            return b
    return top + 1


@register
class BranchAndBound:
    """Global-local branch and bound; see the module docstring."""

    name: ClassVar[str] = "bnb"
    Options: ClassVar[type[BnbOptions]] = BnbOptions

    def __init__(self, options: BnbOptions | None = None):
        self.options = options or BnbOptions()
        self._cycle = TargetCycle(dwell_s=self.options.search_time_s,
                                  avoid_repeat=self.options.recycle == "alternate")
        self._session_start_s: float | None = None  # start of the local search on the current target
        # For logs and tests: the last window (i0, j0, i1, j1) in grid cells, inclusive, and local path.
        self.last_window: tuple[int, int, int, int] | None = None
        self.last_local: LocalPath | None = None
        self.stats = {"plans": 0, "local": 0, "transit": 0, "reposition": 0, "expansions": 0, "capped": 0}
        # Load (or compile) the kernel now, once per process, rather than inside the first timed plan():
        # about 0.5 s from numba's disk cache, several seconds when the cache has to be built.
        local_path(np.zeros((2, 2)), (0, 0), 1)
        warm_belief_kernels()

    def plan(self, view: View) -> Plan:
        self.stats["plans"] += 1
        if not view.targets:
            return fly_home(view)
        target, changed = self._cycle.current(view)
        if changed:
            self._session_start_s = None
        if (self._session_start_s is not None
                and view.t_s - self._session_start_s >= self.options.search_time_s):
            target = self._cycle.advance(view)
            self._session_start_s = None

        opts = self.options
        grid = view.limits.grid
        t_rep_s = view.t_s + 0.5 * opts.horizon_cells * move_time_s(view)
        east_m, north_m = target.positions(t_rep_s)
        square = eta_square_binned(east_m, north_m, target.weights, opts.eta, grid.cell_m / 4)
        window = self._window(view, square)
        ui, uj = vehicle_cell(view)
        i0, j0, i1, j1 = window
        if not (i0 <= ui <= i1 and j0 <= uj <= j1):
            return self._transit(view, target)
        if self._session_start_s is None:
            self._session_start_s = view.t_s
        return self._local(view, target, east_m, north_m, window, (ui, uj))

    def _window(self, view: View, square: tuple[float, float, float]) -> tuple[int, int, int, int]:
        """Cells of the eta-square plus the margin, clipped to the grid, at least 3 x 3."""
        grid = view.limits.grid
        ce, cn, half_m = square
        reach_m = half_m + self.options.window_margin_m
        i0, j0 = grid.index(ce - reach_m, cn - reach_m)
        i1, j1 = grid.index(ce + reach_m, cn + reach_m)
        ic, jc = grid.index(ce, cn)
        i0, j0 = min(int(i0), int(ic) - 1), min(int(j0), int(jc) - 1)
        i1, j1 = max(int(i1), int(ic) + 1), max(int(j1), int(jc) + 1)
        last = grid.n_cells - 1
        return max(0, i0), max(0, j0), min(last, i1), min(last, j1)

    def _transit(self, view: View, target: TargetView) -> Plan:
        """Towards the nearest cell of the eta-square at the forecast arrival time."""
        opts = self.options
        v = view.vehicle
        cell_m = view.limits.grid.cell_m
        t_arrive_s = view.t_s
        aim = (v.east_m, v.north_m)
        for _ in range(opts.intercept_iterations):
            east_m, north_m = target.positions(t_arrive_s)
            ce, cn, half_m = eta_square_binned(east_m, north_m, target.weights, opts.eta, cell_m / 4)
            inset_m = max(half_m - cell_m / 2, 0.0)  # aim at a cell centre inside, not on the edge
            aim = (min(max(v.east_m, ce - inset_m), ce + inset_m), min(max(v.north_m, cn - inset_m), cn + inset_m))
            t_arrive_s = view.t_s + math.hypot(aim[0] - v.east_m, aim[1] - v.north_m) / view.limits.airspeed_mps
        self.stats["transit"] += 1
        return Plan((waypoint(view, *aim),), replan_after_s=opts.transit_replan_s,
                    label=f"transit to target {target.target_id}")

    def _local(self, view: View, target: TargetView, east_m: np.ndarray, north_m: np.ndarray,
               window: tuple[int, int, int, int], uav: tuple[int, int]) -> Plan:
        opts = self.options
        grid = view.limits.grid
        i0, j0, i1, j1 = window
        nx, ny = i1 - i0 + 1, j1 - j0 + 1
        mass = view.limits.pod * belief.probability_grid(
            east_m, north_m, target.weights, i0 * grid.cell_m - grid.half_size_m,
            j0 * grid.cell_m - grid.half_size_m, grid.cell_m, nx, ny)
        lp = local_path(mass, (uav[0] - i0, uav[1] - j0), opts.horizon_cells, view.limits.connectivity,
                        opts.node_cap, opts.time_true)
        self.last_window = window
        self.last_local = lp
        self.stats["local"] += 1
        self.stats["expansions"] += lp.expansions
        self.stats["capped"] += int(lp.capped)

        k = min(opts.horizon_cells, mass.size)
        window_best = float(np.partition(mass.ravel(), mass.size - k)[mass.size - k:].sum())
        if window_best > 0.0 and lp.score < opts.reposition_fraction * window_best:
            return self._reposition(view, target, mass, window, uav)

        cells = [(i + i0, j + j0) for i, j in lp.cells]
        # Stop the executed part at the end of this target's search time (at least one move).
        left_s = self._session_start_s + opts.search_time_s - view.t_s
        n_exec = 1
        while n_exec < opts.execute_cells and path_time_s(view, cells[:n_exec + 1]) < left_s:
            n_exec += 1
        # Asked again just before the n_exec-th move completes, so that move is the last one flown.
        replan_s = max(path_time_s(view, cells[:n_exec + 1]) - 1e-6, 1e-6)
        label = (f"local target {target.target_id}: {lp.expansions} nodes"
                 f"{' (cap hit)' if lp.capped else ''}, observes {lp.score:.3g}")
        return Plan(cell_waypoints(view, cells[1:]), replan_after_s=replan_s, label=label)

    def _reposition(self, view: View, target: TargetView, mass: np.ndarray,
                    window: tuple[int, int, int, int], uav: tuple[int, int]) -> Plan:
        """The neighbourhood is searched out: fly to where a horizon's worth of search pays most.

        Score of a cell: mass of the 5 x 5 cells around it / (moves to get there + horizon), a rate of
        mass per move; the best one is the target.
        """
        i0, j0, _, _ = window
        ny, nx = mass.shape
        pad = np.zeros((ny + 5, nx + 5))
        pad[3:-2, 3:-2] = mass  # so that box[j, i] sums mass over [j-2, j+2] x [i-2, i+2]
        integral = pad.cumsum(0).cumsum(1)
        box = integral[5:, 5:] - integral[:-5, 5:] - integral[5:, :-5] + integral[:-5, :-5]
        jj, ii = np.mgrid[0:ny, 0:nx]
        moves = np.maximum(np.abs(ii - (uav[0] - i0)), np.abs(jj - (uav[1] - j0)))
        if view.limits.connectivity == 4:
            moves = np.abs(ii - (uav[0] - i0)) + np.abs(jj - (uav[1] - j0))
        j, i = np.unravel_index(int(np.argmax(box / (moves + self.options.horizon_cells))), mass.shape)
        self.stats["reposition"] += 1
        e, n = view.limits.grid.centre(int(i) + i0, int(j) + j0)
        travel_s = float(moves[j, i]) * move_time_s(view)
        return Plan((Waypoint(float(e), float(n)),),
                    replan_after_s=min(self.options.transit_replan_s, max(travel_s, move_time_s(view))),
                    label=f"reposition on target {target.target_id}")


preset("bnb15", "bnb", search_time_s=900.0)
preset("bnb35", "bnb", search_time_s=2100.0)
preset("bnb50", "bnb", search_time_s=3000.0)
