"""pos-rate: receding-horizon probability of success per unit time over a heading lattice a fixed wing can fly.

Owns the lattice, its branch and bound, target switching and the planner's state for one run.

- Lattice: from the aircraft's position and heading, `horizon_steps` steps (`flying_horizon_steps` on a
  flying model) of `step_m` (default: the footprint side), each an arc that changes the heading by one of
  five values in [-D, D]. For a flying model D = min(step / R, MAX_FLYING_TURN_RAD = 2 rad) with R the turn
  radius at the planning bank (the flight model's, or `bank_deg`), times (groundspeed / airspeed)^2 for
  wind and `turn_margin`, so every candidate is flyable (an arc of radius >= R; the waypoints are each
  step's mid and end points, turns a fixed wing fillets at R). For the grid model (turn radius 0) headings
  are multiples of 45 deg and a step is the move to the neighbouring cell that way (D = 90 deg), which
  takes sqrt 2 of the time on a diagonal.
- Score: the target's unfound weight times the POD, binned on the flight grid's cells at the middle of the
  horizon; a step observes the cells of its sample points, each cell once, shifted by the cloud's drift
  between the sample's time and the binning time (the particles the aircraft sees then are where the drift
  takes them). Grid: the end cell. Flying, `camera = "strapdown"` (default): what the body-fixed camera
  sees from the bank the step's arc needs, its footprint swung outside the turn (`step_samples`; a
  straight step samples its mid and end points, a hard turn a band up to some 2 altitudes out, the sweep
  that made the paper's zig-zagging B&B outfly the lawnmower under JSBSim, docs/campaigns/planners.md);
  `"nadir"`: the mid and end points of every step. The objective is the observed mass per second
  of flight, J / T. With `frontier_bonus` b > 0 a cell's mass counts (1 + b f) times, f the share of its
  8 neighbours holding less than a quarter of its mass (searched water, or the cloud's edge;
  `frontier_weighted`): the searched region then grows compactly, without unsearched holes that cost a
  return later. The search is the same on the reweighted grid.
- Bound: a node with g observed after time tau, r steps (at most s samples each) left, is bounded by
  (g + U) / (tau + r dt_min), U the smaller of the r s heaviest cells of the window and the sum over the
  next q = 1..r steps of s times the heaviest cell within q steps' reach, the camera's farthest sample
  included (`reach_bounds`): every
  completion observes at most r s new cells, each within reach, and takes at least r dt_min. Admissible,
  so with the node budget not hit the best path is exact (tests check against exhaustive enumeration).
  An incumbent from a greedy rollout starts the search.
- Receding horizon: the first `execute_steps` (`flying_execute_steps`) steps are flown, then the planner
  asks again.
- Targets: going to each target first is valued by the best split of the time left between it and
  another target: C_a(t) + C_b(T - transit_a - t - transit_ab) maximised over the stay t, C(t) the sum of
  a target's heaviest cells at its forecast arrival, COVER_EFFICIENCY cells per step's time
  (`cover_cells_per_step`; the flown camera sweep's 1.5 new cells per step lost 5 targets of 40 under
  JSBSim, docs/campaigns/planners.md), plus
  EARLY_WEIGHT times what that schedule finds by a quarter of T (finding sooner breaks ties;
  `_allocation`). With `conditional` (default) a target's capacity is divided by its remaining weight:
  the probability of finding it given that it is not found yet (Bayes; a target searched without a find
  is no less certain to be in its remaining cloud). With `adaptive` (default) a schedule counts that a
  find at the first target sends the aircraft on at once: b's share is the expectation over the find time
  at a, P(find in each stay interval) C_b(what is left then) + P(no find) C_b(T - t - ...). The aircraft
  works on the best first target, and leaves it when its own best schedule leaves at once (every later
  departure is worth less); another must beat the current one by
  `switch_margin` of probability to draw it away (hysteresis), and the choice stands for `retarget_s`
  unless a target is found (the other targets are not scored in between: that is most of the planning
  cost with two targets). This replaced a rule by probability per second over transit plus one horizon,
  which let a searched-out target's dregs hold the aircraft (no better in paired campaigns either).
  Transit aims at the nearest point of the target's eta-square at the forecast arrival time
  (intercept-aware: where the cloud will be), re-aimed every `transit_replan_s`. On a flying model with
  `wind_aware` (default) transits, the legs between targets and the way home are timed at the groundspeed
  in the wind the planner estimates from its own track (`WindEstimate`: between two plans on one nose
  heading, ground displacement less air displacement; `leg_time_s`): 20 km upwind in the shipped
  scenarios' 10 m/s takes twice the time it takes downwind. If nothing is in reach
  (the neighbourhood is searched out) it flies to the heaviest cell of the target's belief, drift
  included.
- Cost: the kernel (`_lattice_bnb`, compiled by cosim.jit) steps by precomputed rotations (`_step_tables`,
  no trigonometry per node) and the reach bound is a compiled running maximum (`_reach_bounds`).
  The camera samples are precomputed per heading change (`_sample_tables`) and rotated per node; a hard
  turn takes up to 6 of them and loosens the bound, so flying models plan 5 steps (8 steps took a third
  of a JSBSim run's wall, 5 take 3-4 %).
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from cosim import belief
from cosim.jit import jit
from planners import register
from planners.base import Options, Plan, TargetView, View, Waypoint
from planners.bnb import eta_square_binned, warm_belief_kernels
from planners.common import fly_home, intercept, waypoint

LATTICE_FRACTIONS = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])  # heading changes per step, times D
# Per step. The mid/end waypoints of an arc of radius r turning d are a polyline inscribed in it, turning d / 2
# at each vertex, which a fixed wing can fillet at r cos(d / 4): with r >= turn_margin R (1.15 R by default)
# that is >= R up to d = 4 acos(1 / 1.15) = 2.06 rad. (It was 1.0 rad until the turns' camera sweep was
# scored: tighter turns then pay, docs/campaigns/planners.md.)
MAX_FLYING_TURN_RAD = 2.0
COVER_EFFICIENCY = 0.8  # of a step's cells a real path sees new (overlap at turns, cells already searched)
ALLOCATION_SPLITS = 65  # stay times tried in the allocation between targets
EARLY_WEIGHT = 0.05  # weight of what an allocation finds in the first quarter of the time left
CAMERA_SAMPLE_CELLS = 1.0  # along a banked step, the camera's samples are at most this many cells apart (outermost)
MAX_CAPACITY_HALF_CELLS = 75  # the capacity window is at most 150 cells across


def step_arc(x: float, y: float, h: float, delta: float, step_m: float, grid_mode: bool, cell_m: float):
    """One lattice step: (x, y, heading, metres flown, mid x, mid y) after turning by delta, by plain trigonometry.

    Flying: an arc of length step_m turning uniformly by delta (bearing clockwise from north). Grid: the
    heading snapped to 45 deg, a move to the neighbouring cell that way (its length is cell or sqrt 2 cell).
    The planner's kernel steps by precomputed rotations instead (`_Lattice`); this is the reference the
    tests hold it to and what turns a chosen sequence into waypoints.
    """
    h2 = h + delta
    if grid_mode:
        h2 = round(h2 / (0.25 * math.pi)) * 0.25 * math.pi
        di, dj = round(math.sin(h2)), round(math.cos(h2))
        return x + di * cell_m, y + dj * cell_m, h2, cell_m * math.hypot(di, dj), x + di * cell_m, y + dj * cell_m
    if abs(delta) < 1e-9:
        return (x + step_m * math.sin(h), y + step_m * math.cos(h), h2, step_m,
                x + 0.5 * step_m * math.sin(h), y + 0.5 * step_m * math.cos(h))
    radius = step_m / abs(delta)
    chord = 2.0 * radius * math.sin(0.5 * abs(delta))
    half = 2.0 * radius * math.sin(0.25 * abs(delta))
    return (x + chord * math.sin(h + 0.5 * delta), y + chord * math.cos(h + 0.5 * delta), h2, step_m,
            x + half * math.sin(h + 0.25 * delta), y + half * math.cos(h + 0.25 * delta))


def _cell(mass_shape, e0, n0, cell_m, x, y):
    ny, nx = mass_shape
    i = int(math.floor((x - e0) / cell_m))
    j = int(math.floor((y - n0) / cell_m))
    if 0 <= i < nx and 0 <= j < ny:
        return j * nx + i
    return -1


def _step_tables(deltas: np.ndarray, step_m: float, grid_mode: bool) -> np.ndarray:
    """Per heading change k, what a step needs without trigonometry in the search:

    flying: [cos d, sin d, cos d/2, sin d/2, cos d/4, sin d/4, chord, mid chord] (the end lies a chord along
    h + d/2, the mid point a mid chord along h + d/4, the new heading is h + d: rotations by angle addition);
    grid: [d / 45 deg, 0, ...] (the snapped heading's index change).
    """
    out = np.zeros((len(deltas), 8))
    for k, d in enumerate(deltas):
        d = float(d)
        if grid_mode:
            out[k, 0] = d / (0.25 * math.pi)
            continue
        ad = abs(d)
        chord = step_m if ad < 1e-9 else 2.0 * (step_m / ad) * math.sin(0.5 * ad)
        half = 0.5 * step_m if ad < 1e-9 else 2.0 * (step_m / ad) * math.sin(0.25 * ad)
        out[k] = (math.cos(d), math.sin(d), math.cos(0.5 * d), math.sin(0.5 * d), math.cos(0.25 * d),
                  math.sin(0.25 * d), chord, half)
    return out


G0_MPS2 = 9.80665


def step_samples(delta: float, step_m: float, cell_m: float, camera: tuple[float, float, float] | None = None
                 ) -> np.ndarray:
    """The points a flying step observes, for heading north from the origin: rows (east, north, time fraction).

    Without a camera model (None: a nadir footprint one cell wide) the step's mid and end points, as the
    lattice always took them. With `camera = (altitude_m, half_fov_rad, airspeed_mps)` a strapdown camera:
    the step is an arc of radius r = step / |delta| flown at the bank phi = atan(v^2 / (g r)), so the camera
    looks across from alt tan(phi - a) to alt tan(phi + a) outside the turn (a the half field of view).
    That span is cut into bins at most a cell wide, and each bin's centre is sampled at fractions along the
    arc spaced at most CAMERA_SAMPLE_CELLS cells on the outermost bin's track (its length step + |delta| *
    offset). A straight step gives the mid and end points, as without a camera.
    """
    ad = abs(delta)
    if camera is None or ad < 1e-9:
        fractions, offsets = (0.5, 1.0), (0.0,)
    else:
        alt, half_fov, v = camera
        bank = math.atan(v * v * ad / (G0_MPS2 * step_m))
        lo, hi = alt * math.tan(bank - half_fov), alt * math.tan(min(bank + half_fov, 1.5))
        n_lat = max(1, math.ceil((hi - lo) / cell_m - 1e-9))
        offsets = tuple(lo + (q + 0.5) * (hi - lo) / n_lat for q in range(n_lat))
        far = max(abs(o) for o in offsets)
        n_f = max(2, math.ceil((step_m + ad * far) / (CAMERA_SAMPLE_CELLS * cell_m) - 1e-9))
        fractions = tuple((q + 1) / n_f for q in range(n_f))
    out = []
    for f in fractions:
        a = f * delta  # heading change so far; the point lies a chord along half of it
        chord = f * step_m if ad < 1e-9 else 2.0 * (step_m / ad) * math.sin(0.5 * abs(a))
        pe, pn = chord * math.sin(0.5 * a), chord * math.cos(0.5 * a)
        # outward: left of the heading in a right (clockwise, delta > 0) turn, right of it in a left turn
        sign = -1.0 if delta > 0 else 1.0
        for o in offsets:
            out.append((pe + sign * o * math.cos(a), pn - sign * o * math.sin(a), f))
    return np.array(out, dtype=np.float64)


def _sample_tables(deltas: np.ndarray, step_m: float, cell_m: float, camera) -> tuple[np.ndarray, np.ndarray, float]:
    """Every heading change's `step_samples`, padded: (samples [k, q, (east, north, fraction)], counts [k], the
    farthest sample's distance from its step's start). A plan's lattice uses the same few tables every time:
    they are made once per process (`_SAMPLE_TABLES`; the search only reads them)."""
    key = (np.asarray(deltas, dtype=np.float64).tobytes(), step_m, cell_m, camera)
    got = _SAMPLE_TABLES.get(key)
    if got is None:
        rows = [step_samples(float(d), step_m, cell_m, camera) for d in deltas]
        width = max(len(r) for r in rows)
        samp = np.zeros((len(rows), width, 3))
        for k, r in enumerate(rows):
            samp[k, :len(r)] = r
        nsamp = np.array([len(r) for r in rows], dtype=np.int64)
        reach = float(max(np.hypot(samp[k, :nsamp[k], 0], samp[k, :nsamp[k], 1]).max() for k in range(len(rows))))
        if len(_SAMPLE_TABLES) > 64:
            _SAMPLE_TABLES.clear()
        got = _SAMPLE_TABLES[key] = (samp, nsamp, reach)
    return got


_SAMPLE_TABLES: dict = {}


def _sample_world(x: float, y: float, h: float, row) -> tuple[float, float]:
    """A sample row of heading north moved to (x, y) and turned to heading h (as the kernel does)."""
    s, c = math.sin(h), math.cos(h)
    return x + row[0] * c + row[1] * s, y - row[0] * s + row[1] * c


_GRID_DI = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)  # heading index k: bearing k * 45 deg
_GRID_DJ = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)


@jit(nogil=True, inline="always")
def _fast_step(tab, k, x, y, s, c, h, step_m, grid_mode, cell_m):
    """`step_arc` from precomputed tables: (x, y, sin h, cos h, h, metres, mid x, mid y); h is only kept on the
    grid (its index), the flying heading lives in (sin h, cos h)."""
    if grid_mode:
        q = int(round(h / (0.25 * math.pi) + tab[k, 0]))
        di = _GRID_DI[q % 8]
        dj = _GRID_DJ[q % 8]
        length = cell_m * (1.4142135623730951 if di != 0 and dj != 0 else 1.0)
        x2, y2 = x + di * cell_m, y + dj * cell_m
        return x2, y2, s, c, q * 0.25 * math.pi, length, x2, y2
    sh = s * tab[k, 2] + c * tab[k, 3]
    ch = c * tab[k, 2] - s * tab[k, 3]
    sq = s * tab[k, 4] + c * tab[k, 5]
    cq = c * tab[k, 4] - s * tab[k, 5]
    return (x + tab[k, 6] * sh, y + tab[k, 6] * ch, s * tab[k, 0] + c * tab[k, 1], c * tab[k, 0] - s * tab[k, 1],
            h, step_m, x + tab[k, 7] * sq, y + tab[k, 7] * cq)


@jit(nogil=True, inline="always")
def _fast_cell(ny, nx, e0, n0, inv_cell, x, y):
    fi = (x - e0) * inv_cell
    fj = (y - n0) * inv_cell
    if fi < 0.0 or fj < 0.0 or fi >= nx or fj >= ny:
        return -1
    return int(fj) * nx + int(fi)


@jit(nogil=True, inline="always")
def _observe(m, visits, marked, d, samp, nsamp, k, grid_mode, ny, nx, e0, n0, inv_cell, x, y, s, c, t0, t2, x2, y2,
             ve, vn, t_rep):
    """Mark the cells step k's samples see (row d of `marked`) and return the new mass they add.

    Grid: the end cell. Flying: samp[k, q] = (east, north, time fraction) of sample q for heading north from
    the origin, rotated to heading h (sin h = s, cos h = c) and moved to (x, y). Each sample is looked up at
    its position minus the drift (ve, vn) * (time - t_rep); a cell counts once along the whole path.
    """
    gain = 0.0
    if grid_mode:
        ce = _fast_cell(ny, nx, e0, n0, inv_cell, x2 - ve * (t2 - t_rep), y2 - vn * (t2 - t_rep))
        marked[d, 0] = ce
        if ce >= 0:
            if visits[ce] == 0:
                gain += m[ce]
            visits[ce] += 1
        return gain
    for q in range(nsamp[k]):
        ex, nx_, f = samp[k, q, 0], samp[k, q, 1], samp[k, q, 2]
        tq = t0 + f * (t2 - t0)
        cq = _fast_cell(ny, nx, e0, n0, inv_cell, x + ex * c + nx_ * s - ve * (tq - t_rep),
                        y - ex * s + nx_ * c - vn * (tq - t_rep))
        marked[d, q] = cq
        if cq >= 0:
            if visits[cq] == 0:
                gain += m[cq]
            visits[cq] += 1
    return gain


@jit(nogil=True, inline="always")
def _unmark(visits, marked, d):
    for q in range(marked.shape[1]):
        if marked[d, q] >= 0:
            visits[marked[d, q]] -= 1
        marked[d, q] = -1


@jit(nogil=True)
def _lattice_bnb(mass, reach_bound, e0, n0, cell_m, x0, y0, h0, tab, samp, nsamp, step_m, speed, grid_mode, horizon,
                 node_cap, ve, vn, t_rep):
    """Depth-first branch and bound over heading sequences; see the module docstring.

    Returns (best choice indices, best rate J / T in mass per second, expansions, capped). Times are from
    now; a sample at time t is looked up at its position minus the drift (ve, vn) * (t - t_rep).
    """
    ny, nx = mass.shape
    inv_cell = 1.0 / cell_m
    m = mass.ravel()
    nd = tab.shape[0]
    spp = 1 if grid_mode else samp.shape[1]  # most samples a step takes
    desc = np.sort(m)[::-1]
    S = np.zeros(horizon * spp + 1)
    for k in range(1, horizon * spp + 1):
        S[k] = S[k - 1] + (desc[k - 1] if k - 1 < len(desc) else 0.0)
    dt_min = step_m / speed
    visits = np.zeros(nx * ny, np.int64)
    X = np.zeros(horizon + 1)
    Y = np.zeros(horizon + 1)
    SH = np.zeros(horizon + 1)
    CH = np.zeros(horizon + 1)
    H = np.zeros(horizon + 1)
    T = np.zeros(horizon + 1)
    G = np.zeros(horizon + 1)
    marked = np.full((horizon + 1, spp), -1, np.int64)
    probe = np.full((1, spp), -1, np.int64)
    nxt = np.zeros(horizon + 1, np.int64)
    cur = np.zeros(horizon, np.int64)
    best_choices = np.zeros(horizon, np.int64)
    X[0], Y[0], SH[0], CH[0], H[0] = x0, y0, math.sin(h0), math.cos(h0), h0
    c0 = _fast_cell(ny, nx, e0, n0, inv_cell, x0 + ve * t_rep, y0 + vn * t_rep)
    if c0 >= 0:
        visits[c0] += 1

    # Greedy rollout: the first incumbent (most new mass per second of the step, ties to the first choice).
    for d in range(horizon):
        pick, pick_gain = 0, -1.0
        for k in range(nd):
            x2, y2, s2, c2, h2, length, xm, ym = _fast_step(tab, k, X[d], Y[d], SH[d], CH[d], H[d], step_m,
                                                            grid_mode, cell_m)
            t2 = T[d] + length / speed
            gain = _observe(m, visits, probe, 0, samp, nsamp, k, grid_mode, ny, nx, e0, n0, inv_cell, X[d], Y[d],
                            SH[d], CH[d], T[d], t2, x2, y2, ve, vn, t_rep)
            _unmark(visits, probe, 0)
            rate = gain / (length / speed)
            if rate > pick_gain:
                pick, pick_gain = k, rate
        x2, y2, s2, c2, h2, length, xm, ym = _fast_step(tab, pick, X[d], Y[d], SH[d], CH[d], H[d], step_m,
                                                        grid_mode, cell_m)
        T[d + 1] = T[d] + length / speed
        G[d + 1] = G[d] + _observe(m, visits, marked, d + 1, samp, nsamp, pick, grid_mode, ny, nx, e0, n0, inv_cell,
                                   X[d], Y[d], SH[d], CH[d], T[d], T[d + 1], x2, y2, ve, vn, t_rep)
        X[d + 1], Y[d + 1], SH[d + 1], CH[d + 1], H[d + 1] = x2, y2, s2, c2, h2
        cur[d] = pick
    best = G[horizon] / T[horizon]
    best_choices[:] = cur
    for d in range(horizon, 0, -1):
        _unmark(visits, marked, d)

    expansions, capped, d = 0, False, 0
    nxt[0] = 0
    while True:
        if d == horizon:
            rate = G[d] / T[d]
            if rate > best:
                best = rate
                best_choices[:] = cur
        if d == horizon or nxt[d] >= nd:
            if d == 0:
                break
            _unmark(visits, marked, d)
            d -= 1
            continue
        if nxt[d] == 0:
            if expansions >= node_cap:
                capped = True
                break
            expansions += 1
        k = nxt[d]
        nxt[d] += 1
        x2, y2, s2, c2, h2, length, xm, ym = _fast_step(tab, k, X[d], Y[d], SH[d], CH[d], H[d], step_m, grid_mode,
                                                        cell_m)
        t2 = T[d] + length / speed
        g2 = G[d] + _observe(m, visits, marked, d + 1, samp, nsamp, k, grid_mode, ny, nx, e0, n0, inv_cell, X[d],
                             Y[d], SH[d], CH[d], T[d], t2, x2, y2, ve, vn, t_rep)
        ce = _fast_cell(ny, nx, e0, n0, inv_cell, x2 - ve * (t2 - t_rep), y2 - vn * (t2 - t_rep))
        r = horizon - d - 1
        rest = S[r * spp]
        if ce >= 0 and reach_bound[r, ce] < rest:
            rest = reach_bound[r, ce]
        bound = (g2 + rest) / (t2 + r * dt_min)
        if bound <= best:
            _unmark(visits, marked, d + 1)
            continue
        X[d + 1], Y[d + 1], SH[d + 1], CH[d + 1], H[d + 1], T[d + 1], G[d + 1] = x2, y2, s2, c2, h2, t2, g2
        cur[d] = k
        d += 1
        nxt[d] = 0
    return best_choices, best, expansions, capped


@jit(nogil=True)
def _max_along_rows(a, r):
    """Maximum over the 2 r + 1 cells of each row around each cell, outside the grid counting as 0 (a >= 0)."""
    ny, nx = a.shape
    out = np.empty((ny, nx), a.dtype)
    for j in range(ny):
        for i in range(nx):
            best = 0.0
            for q in range(max(0, i - r), min(nx, i + r + 1)):
                if a[j, q] > best:
                    best = a[j, q]
            out[j, i] = best
    return out


@jit(nogil=True)
def _dilate(a, r):
    """Maximum over the (2 r + 1)-cell square around each cell, outside the grid counting as 0 (a >= 0): the
    separable filter, rows then columns."""
    return np.ascontiguousarray(_max_along_rows(np.ascontiguousarray(_max_along_rows(a, r).T), r).T)


@jit(nogil=True)
def _reach_bounds(mass, halves, spp):
    horizon = len(halves) - 1
    out = np.zeros((horizon + 1, mass.size))
    box = mass.copy()
    acc = np.zeros(mass.size)
    done = 0
    for q in range(1, horizon + 1):
        # The box of half-width w_q is the box of w_(q-1) dilated by the difference (max is associative).
        box = _dilate(box, halves[q] - done)
        done = halves[q]
        acc += box.ravel()
        out[q] = spp * acc
    return out


def reach_bounds(mass: np.ndarray, cell_m: float, step_m: float, speed_mps: float, grid_mode: bool, horizon: int,
                 drift_mps: tuple[float, float], samples_per_step: int = 2, offset_m: float = 0.0) -> np.ndarray:
    """B[r, c]: most mass r more steps can add from a node whose end sample is in cell c.

    The samples of the q-th step from there lie within q steps (plus the drift over q steps, plus a cell for
    where in its cell the node is, plus `offset_m`, the farthest a flying step's sample lies from its arc) of
    it, so each adds at most the heaviest cell of that box: B[r] = samples per step * sum over q = 1..r of the
    box maximum of half-width w_q cells. Admissible; the kernel uses the smaller of this and the r heaviest
    cells of the window.
    """
    drift = math.hypot(*drift_mps) * step_m / speed_mps
    halves = np.zeros(horizon + 1, np.int64)
    for q in range(1, horizon + 1):
        halves[q] = ((q if grid_mode else math.ceil((q * step_m + offset_m) / cell_m)) + math.ceil(q * drift / cell_m)
                     + 1)
    return _reach_bounds(np.ascontiguousarray(mass, dtype=np.float64), halves, 1 if grid_mode else samples_per_step)


def frontier_weighted(mass: np.ndarray, bonus: float, depleted: float = 0.25) -> np.ndarray:
    """mass * (1 + bonus * the share of a cell's 8 neighbours holding less than `depleted` of its mass).

    Cells beside searched water (or the cloud's edge) weigh more, so the searched region grows compactly
    instead of leaving unsearched holes that cost a return later. The window's own border is not an edge:
    the grid is extended by its edge values.
    """
    ny, nx = mass.shape
    padded = np.empty((ny + 2, nx + 2))  # np.pad(mass, 1, mode="edge"), without its Python overhead
    padded[1:-1, 1:-1] = mass
    padded[0, 1:-1], padded[-1, 1:-1] = mass[0], mass[-1]
    padded[:, 0], padded[:, -1] = padded[:, 1], padded[:, -2]
    low = np.zeros(mass.shape)
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            if di or dj:
                low += padded[1 + dj:1 + dj + ny, 1 + di:1 + di + nx] < depleted * mass
    return mass * (1.0 + bonus * low / 8.0)


def lattice_search(mass: np.ndarray, origin_m: tuple[float, float], cell_m: float, start: tuple[float, float, float],
                   deltas: np.ndarray, step_m: float, speed_mps: float, grid_mode: bool, horizon: int,
                   node_cap: int, drift_mps: tuple[float, float] = (0.0, 0.0), t_rep_s: float = 0.0,
                   camera: tuple[float, float, float] | None = None):
    """Best heading sequence: (choice indices, rate in mass per second, expansions, capped).

    `camera` (flying only): (altitude_m, half_fov_rad, airspeed_mps) of a strapdown camera whose banked
    footprint the steps observe (`step_samples`); None: the mid and end points of each step.
    """
    mass = np.ascontiguousarray(mass, dtype=np.float64)
    deltas = np.asarray(deltas, dtype=np.float64)
    samp, nsamp, reach = _sample_tables(deltas, float(step_m), float(cell_m),
                                        None if grid_mode or camera is None else tuple(float(v) for v in camera))
    # q steps on, a sample lies within (q - 1) steps plus its own distance from its step's start
    offset = reach - float(step_m)
    choices, rate, expansions, capped = _lattice_bnb(
        mass, reach_bounds(mass, cell_m, step_m, speed_mps, grid_mode, horizon, drift_mps, samp.shape[1],
                           max(offset, 0.0)),
        float(origin_m[0]), float(origin_m[1]), float(cell_m), float(start[0]), float(start[1]), float(start[2]),
        _step_tables(deltas, float(step_m), bool(grid_mode)), samp, nsamp, float(step_m),
        float(speed_mps), bool(grid_mode), int(horizon), int(node_cap), float(drift_mps[0]), float(drift_mps[1]),
        float(t_rep_s))
    return [int(c) for c in choices], float(rate), int(expansions), bool(capped)


def path_rate(mass, origin_m, cell_m, start, deltas, choices, step_m, speed_mps, grid_mode,
              drift_mps=(0.0, 0.0), t_rep_s=0.0, camera=None) -> float:
    """The objective of one heading sequence, computed plainly (the oracle of the tests)."""
    x, y, h = start
    seen = set()
    c0 = _cell(mass.shape, origin_m[0], origin_m[1], cell_m, x + drift_mps[0] * t_rep_s, y + drift_mps[1] * t_rep_s)
    seen.add(c0)
    t = got = 0.0
    for k in choices:
        x2, y2, h2, length, xm, ym = step_arc(x, y, h, float(deltas[k]), step_m, grid_mode, cell_m)
        dt = length / speed_mps
        samples = ([(x2, y2, t + dt)] if grid_mode else
                   [(*_sample_world(x, y, h, row), t + row[2] * dt)
                    for row in step_samples(float(deltas[k]), step_m, cell_m, camera)])
        t += dt
        for sx, sy, st in samples:
            c = _cell(mass.shape, origin_m[0], origin_m[1], cell_m, sx - drift_mps[0] * (st - t_rep_s),
                      sy - drift_mps[1] * (st - t_rep_s))
            if c >= 0 and c not in seen:
                got += float(mass.ravel()[c])
                seen.add(c)
        x, y, h = x2, y2, h2
    return got / t


def leg_time_s(de_m: float, dn_m: float, airspeed_mps: float, wind_mps: tuple[float, float] = (0.0, 0.0)) -> float:
    """Time to fly (de, dn) over the ground in a steady wind: the air vector v_a u_a + w points along the leg,
    so the groundspeed is w.u + sqrt(v_a^2 - (w x u)^2), u the leg's unit vector. A leg the wind forbids (a
    headwind at or above the airspeed) is flown at a tenth of the airspeed."""
    dist = math.hypot(de_m, dn_m)
    if dist == 0.0:
        return 0.0
    ue, un = de_m / dist, dn_m / dist
    along = wind_mps[0] * ue + wind_mps[1] * un
    cross = wind_mps[0] * un - wind_mps[1] * ue
    ground = along + math.sqrt(max(airspeed_mps**2 - cross**2, 0.0))
    return dist / max(ground, 0.1 * airspeed_mps)


class WindEstimate:
    """The wind from what the planner sees: between two plans on one nose heading (within STRAIGHT_RAD)
    the ground displacement less the air displacement (airspeed along the heading) over the time between.

    Each such pair is one sample; the estimate is their running mean with the newest weighted at least
    WIND_GAIN (the wind drifts slowly). Zero until a sample (and always on the grid model, where there is
    no wind).
    """

    STRAIGHT_RAD = 0.05
    WIND_GAIN = 0.2

    def __init__(self):
        self.wind_mps = (0.0, 0.0)
        self.samples = 0
        self._last: tuple[float, float, float, float, float] | None = None

    def update(self, t_s: float, east_m: float, north_m: float, heading_rad: float, airspeed_mps: float) -> None:
        last, self._last = self._last, (t_s, east_m, north_m, heading_rad, airspeed_mps)
        if last is None:
            return
        dt = t_s - last[0]
        turn = abs((heading_rad - last[3] + math.pi) % (2.0 * math.pi) - math.pi)
        if not (5.0 <= dt <= 300.0) or turn > self.STRAIGHT_RAD:
            return
        h = last[3] + 0.5 * ((heading_rad - last[3] + math.pi) % (2.0 * math.pi) - math.pi)
        a = 0.5 * (airspeed_mps + last[4])
        we = (east_m - last[1]) / dt - a * math.sin(h)
        wn = (north_m - last[2]) / dt - a * math.cos(h)
        self.samples += 1
        g = max(1.0 / self.samples, self.WIND_GAIN)
        self.wind_mps = (self.wind_mps[0] + g * (we - self.wind_mps[0]), self.wind_mps[1] + g * (wn - self.wind_mps[1]))


class PosRateOptions(Options):
    horizon_steps: int = Field(8, ge=1, le=16, description="lattice steps per local plan")
    execute_steps: int = Field(3, ge=1, le=16, description="steps flown before planning again")
    flying_horizon_steps: int = Field(5, ge=1, le=16, description="flying models: lattice steps per local plan "
                                                                 "(each step samples the camera's sweep)")
    flying_execute_steps: int = Field(2, ge=1, le=16, description="flying models: steps flown before planning again")
    step_m: float | None = Field(None, gt=0.0, description="length of a lattice step (default: the footprint side)")
    node_cap: int = Field(100_000, ge=0, description="node expansions per local plan (0: the greedy rollout)")
    turn_margin: float = Field(1.15, ge=1.0, le=3.0, description="turns are planned at this multiple of the radius")
    eta: float = Field(0.75, gt=0.0, le=1.0, description="the eta-square aimed at in transit")
    switch_margin: float = Field(0.002, ge=0.0, le=1.0,
                                 description="another target must promise this much more probability over the "
                                             "time left to draw the aircraft away")
    frontier_bonus: float = Field(1.0, ge=0.0, le=10.0, description="extra weight of cells beside searched "
                                                                     "water, times the share of such neighbours")
    conditional: bool = Field(True, description="value each target's cells by the probability of finding it "
                                                  "given it is not found yet (its remaining weight scaled to 1)")
    adaptive: bool = Field(True, description="value a schedule knowing that a find at the first target sends the "
                                             "aircraft to the next at once")
    camera: Literal["strapdown", "nadir"] = Field(
        "strapdown", description="flying models: score what a strapdown camera sees from the bank of each step "
                                 "(its footprint swings outside the turn), or a nadir footprint one cell wide")
    bank_deg: float | None = Field(None, ge=10.0, le=45.0,
                                   description="bank of the tightest planned turn (default: the flight model's "
                                               "planning radius)")
    cover_cells_per_step: float | None = Field(
        None, gt=0.0, le=10.0, description="new cells the allocation expects per step's time (default: "
                                           "COVER_EFFICIENCY; the camera sweep's 1.5 was worse under JSBSim)")
    wind_aware: bool = Field(True, description="flying models: time transits and the allocation's legs at the "
                                               "groundspeed of the wind estimated from the flown track")
    retarget_s: float = Field(60.0, ge=0.0, description="the target choice stands this long (unless a target "
                                                        "is found); the other targets are not scored in between")
    transit_replan_s: float = Field(90.0, gt=0.0)
    intercept_iterations: int = Field(3, ge=1, le=20)


@register
class PosRate:
    """Receding-horizon probability of success per unit time; see the module docstring."""

    name: ClassVar[str] = "pos-rate"
    Options: ClassVar[type[PosRateOptions]] = PosRateOptions

    def __init__(self, options: PosRateOptions | None = None):
        self.options = options or PosRateOptions()
        self._target: int | None = None
        self._decided_t_s, self._decided_ids = -math.inf, ()  # when and among which targets it chose last
        self.stats = {"plans": 0, "local": 0, "transit": 0, "reposition": 0, "switches": 0, "expansions": 0,
                      "capped": 0}
        self.last_choices: list[int] | None = None
        self.wind = WindEstimate()
        lattice_search(np.zeros((2, 2)), (0.0, 0.0), 1.0, (0.5, 0.5, 0.0), LATTICE_FRACTIONS, 1.0, 1.0, True, 1, 10)
        lattice_search(np.zeros((2, 2)), (0.0, 0.0), 1.0, (0.5, 0.5, 0.0), LATTICE_FRACTIONS, 1.0, 1.0, False, 1, 10)
        lattice_search(np.zeros((2, 2)), (0.0, 0.0), 1.0, (0.5, 0.5, 0.0), LATTICE_FRACTIONS, 1.0, 1.0, False, 1, 10,
                       camera=(1.0, 0.4, 1.0))
        warm_belief_kernels()

    # --- geometry of this view ---
    def _lattice(self, view: View) -> tuple[np.ndarray, float, float, bool]:
        """(heading changes, step length, seconds per straight step, grid mode)."""
        lim = view.limits
        grid_mode = lim.turn_radius_m <= 0.0
        if grid_mode:
            return LATTICE_FRACTIONS * 0.5 * math.pi, lim.grid.cell_m, lim.grid.cell_m / lim.airspeed_mps, True
        opts = self.options
        step = opts.step_m or lim.footprint_m
        v = view.vehicle
        gs = max(v.groundspeed_mps, v.airspeed_mps, lim.airspeed_mps)
        base = (lim.turn_radius_m if opts.bank_deg is None
                else lim.airspeed_mps**2 / (G0_MPS2 * math.tan(math.radians(opts.bank_deg))))
        radius = opts.turn_margin * base * (gs / lim.airspeed_mps) ** 2
        d_max = min(step / radius, MAX_FLYING_TURN_RAD)
        return LATTICE_FRACTIONS * d_max, step, step / lim.airspeed_mps, False

    def _steps(self, grid_mode: bool) -> tuple[int, int]:
        """(lattice steps per local plan, steps flown before planning again) for this flight model."""
        o = self.options
        if grid_mode:
            return o.horizon_steps, o.execute_steps
        return o.flying_horizon_steps, o.flying_execute_steps

    def _camera(self, view: View) -> tuple[float, float, float] | None:
        """(altitude, half field of view, airspeed) of the strapdown camera the lattice scores, or None."""
        lim = view.limits
        if self.options.camera != "strapdown" or lim.turn_radius_m <= 0.0 or lim.altitude_m <= 0.0:
            return None
        return lim.altitude_m, math.atan(0.5 * lim.footprint_m / lim.altitude_m), lim.airspeed_mps

    def _leg_s(self, view: View, a, b) -> float:
        """Flight time from point a to point b: wind-aware on a flying model (`wind_aware`), else at airspeed."""
        wind = self.wind.wind_mps if self.options.wind_aware and view.limits.turn_radius_m > 0.0 else (0.0, 0.0)
        return leg_time_s(b[0] - a[0], b[1] - a[1], view.limits.airspeed_mps, wind)

    def plan(self, view: View) -> Plan:
        self.stats["plans"] += 1
        v = view.vehicle
        if view.limits.turn_radius_m > 0.0:
            self.wind.update(view.t_s, v.east_m, v.north_m, v.heading_rad, v.airspeed_mps)
        if not view.targets:
            return fly_home(view)
        deltas, step, dt, grid_mode = self._lattice(view)
        horizon_s = self._steps(grid_mode)[0] * dt
        alive = {tv.target_id: tv for tv in view.targets}
        keep = (self._target in alive and tuple(sorted(alive)) == self._decided_ids
                and view.t_s - self._decided_t_s < self.options.retarget_s)
        if keep or len(alive) == 1:  # only the current target's transit is needed
            if self._target not in alive:
                self._target = next(iter(alive))
            scored = {self._target: self._transit(view, alive[self._target])}
        else:
            scored = {k: self._transit(view, tv) for k, tv in alive.items()}
            # The choice stands retarget_s from this decision (not from the last plan: local plans come
            # every few steps, and counting from them never re-decided once the aircraft was on scene).
            self._decided_t_s, self._decided_ids = view.t_s, tuple(sorted(alive))
            values, leave_for = self._allocation(view, alive, scored, dt)
            best_id = max(sorted(values), key=lambda k: values[k])
            if self._target not in alive:
                self._target = best_id
            elif leave_for.get(self._target) is not None:  # the current target's best schedule leaves now
                self._target = leave_for[self._target]
                self.stats["switches"] += 1
            elif best_id != self._target and values[best_id] > values[self._target] + self.options.switch_margin:
                self._target = best_id
                self.stats["switches"] += 1
        target = alive[self._target]
        transit_s, aim, _ = scored[self._target]
        if transit_s > horizon_s:
            self.stats["transit"] += 1
            return Plan((self._wp(view, aim, grid_mode),), replan_after_s=self.options.transit_replan_s,
                        label=f"transit to target {target.target_id}")
        return self._local(view, target, deltas, step, dt, grid_mode)

    def _wp(self, view: View, p, grid_mode: bool) -> Waypoint:
        return waypoint(view, float(p[0]), float(p[1])) if grid_mode else Waypoint(float(p[0]), float(p[1]))

    def _transit(self, view: View, target: TargetView):
        """(transit seconds, aim point, particle positions at the arrival) to the target's forecast eta-square."""
        opts = self.options
        v = view.vehicle
        cell = view.limits.grid.cell_m
        t_arrive = view.t_s
        aim = (v.east_m, v.north_m)
        e = n = None
        for _ in range(opts.intercept_iterations):
            e, n = target.positions(t_arrive)
            ce, cn, half = eta_square_binned(e, n, target.weights, opts.eta, cell / 4)
            inset = max(half - cell / 2, 0.0)
            aim = (min(max(v.east_m, ce - inset), ce + inset), min(max(v.north_m, cn - inset), cn + inset))
            before = t_arrive
            t_arrive = view.t_s + self._leg_s(view, (v.east_m, v.north_m), aim)
            if abs(t_arrive - before) < 1.0:  # converged (at once when the aircraft is inside the square)
                break
        return t_arrive - view.t_s, aim, (e, n)

    def _allocation(self, view: View, alive: dict, scored: dict, dt: float) -> dict[int, float]:
        """Value of going to each target first: the probability the best split of the time left finds.

        For each target its capacity C(k), the sum of its k heaviest cells at the forecast arrival (each
        cell a step's look; a path covers about COVER_EFFICIENCY of the cells a step could, so k = that
        fraction of the seconds over dt). Going to a first, staying t there, then flying to b for the rest:
        C_a(t) + C_b(T - transit_a - t - transit_ab), maximised over t and over b, T the time left. A small
        share (EARLY_WEIGHT) of what the schedule finds by a quarter of T breaks ties towards finding sooner.
        """
        lim = view.limits
        cell = lim.grid.cell_m
        caps, centres, scale = {}, {}, {}
        for k, tv in alive.items():
            e, n = scored[k][2]
            w = np.asarray(tv.weights)
            ce, cn, half = eta_square_binned(e, n, w, 0.99, cell)
            half = min(half, MAX_CAPACITY_HALF_CELLS * cell)
            nx = max(1, int(math.ceil(2 * half / cell)))
            mass = lim.pod * belief.probability_grid(e, n, w, ce - half, cn - half, cell, nx, nx)
            caps[k] = np.concatenate(([0.0], np.cumsum(np.sort(mass.ravel())[::-1])))
            remaining = float(w.sum())  # the target's unfound probability
            scale[k] = remaining if remaining > 0.0 else 1.0
            if self.options.conditional:  # the probability of finding it, given it is not found yet
                caps[k] = caps[k] / scale[k]
                scale[k] = 1.0
            centres[k] = scored[k][1]
        t_left = view.vehicle.time_left_s
        if lim.turn_radius_m > 0.0:  # a flying model still has to come home
            t_left -= max(self._leg_s(view, centres[k], view.home) for k in alive)
        cover = self.options.cover_cells_per_step
        per_s = (COVER_EFFICIENCY if cover is None else cover) / dt

        def found(cap, seconds):
            idx = np.clip((np.maximum(seconds, 0.0) * per_s).astype(np.int64), 0, len(cap) - 1)
            return cap[idx]

        values, leave_for = {}, {}
        for a in alive:
            t_a = scored[a][0]
            span = max(t_left - t_a, 0.0)
            stay = np.linspace(0.0, span, ALLOCATION_SPLITS)
            best, best_leave = -math.inf, None
            for b in alive:
                if b == a:
                    continue
                t_ab = self._leg_s(view, centres[a], centres[b])
                early = 0.25 * t_left - t_a
                got_a = found(caps[a], stay)
                got_b = found(caps[b], span - stay - t_ab)  # b's share when a is left after the stay
                if self.options.adaptive:
                    # A find at a during the stay sends the aircraft to b at once, with more time left:
                    # P(found in (stay_(i-1), stay_i]) times b's share from stay_i, plus b's share after
                    # the full stay when a is not found.
                    p_a = np.minimum(got_a / scale[a], 1.0)
                    got_b = np.cumsum(np.diff(p_a, prepend=0.0) * got_b) + (1.0 - p_a) * got_b
                curve = (got_a + got_b
                         + EARLY_WEIGHT * (found(caps[a], np.minimum(stay, early)) + found(caps[b], early - stay - t_ab)))
                v = float(np.max(curve))
                if v > best:
                    # Leaving at once beats every later departure: this schedule's stay at a is over.
                    best, best_leave = v, (b if len(curve) > 1 and curve[0] > np.max(curve[1:]) + 1e-9 else None)
            values[a], leave_for[a] = best, best_leave
        return values, leave_for

    def _local(self, view: View, target: TargetView, deltas, step, dt, grid_mode) -> Plan:
        opts = self.options
        v = view.vehicle
        grid = view.limits.grid
        horizon, n_exec = self._steps(grid_mode)
        t_rep_rel = 0.5 * horizon * dt
        e, n = target.positions(view.t_s + t_rep_rel)
        e1, n1 = target.positions(view.t_s + t_rep_rel + 60.0)
        w = np.asarray(target.weights)
        tot = float(w.sum()) or 1.0
        drift = (float(np.dot(w, e1 - e)) / tot / 60.0, float(np.dot(w, n1 - n)) / tot / 60.0)
        camera = self._camera(view)
        # a banked camera looks up to about its altitude times tan(bank + half field) past the track: 2 altitudes
        reach = horizon * step * math.sqrt(2.0) + grid.cell_m + (2.0 * camera[0] if camera else 0.0)
        # The window on the flight grid's cells (the cells the sensor model and the grid model use).
        i0, j0 = grid.index(v.east_m - reach, v.north_m - reach)
        i1, j1 = grid.index(v.east_m + reach, v.north_m + reach)
        i0, j0 = max(0, int(i0)), max(0, int(j0))
        i1, j1 = min(grid.n_cells - 1, int(i1)), min(grid.n_cells - 1, int(j1))
        e0, n0 = i0 * grid.cell_m - grid.half_size_m, j0 * grid.cell_m - grid.half_size_m
        nx, ny = i1 - i0 + 1, j1 - j0 + 1
        mass = view.limits.pod * belief.probability_grid(e, n, target.weights, e0, n0, grid.cell_m, nx, ny)
        if opts.frontier_bonus > 0.0:
            mass = frontier_weighted(mass, opts.frontier_bonus)
        x0, y0 = (grid.snap(v.east_m, v.north_m) if grid_mode else (v.east_m, v.north_m))
        choices, rate, expansions, capped = lattice_search(
            mass, (e0, n0), grid.cell_m, (x0, y0, v.heading_rad), deltas, step, view.limits.airspeed_mps,
            grid_mode, horizon, opts.node_cap, drift, t_rep_rel, camera)
        self.stats["local"] += 1
        self.stats["expansions"] += expansions
        self.stats["capped"] += int(capped)
        self.last_choices = choices
        if rate <= 1e-12:
            return self._reposition(view, target, grid_mode)
        wps: list[Waypoint] = []
        x, y, h, t = x0, y0, v.heading_rad, 0.0
        n_exec = min(n_exec, horizon)
        t_exec = 0.0
        for q, k in enumerate(choices):
            x, y, h, length, xm, ym = step_arc(x, y, h, float(deltas[k]), step, grid_mode, grid.cell_m)
            if not grid_mode:
                wps.append(Waypoint(float(xm), float(ym)))
            wps.append(self._wp(view, (x, y), grid_mode))
            t += length / view.limits.airspeed_mps
            if q + 1 == n_exec:
                t_exec = t
        return Plan(tuple(wps), replan_after_s=max(t_exec - 1e-6, 1e-6),
                    label=f"local target {target.target_id}: {expansions} nodes{' (cap hit)' if capped else ''}, "
                          f"{rate * 3600:.3g} per hour")

    def _reposition(self, view: View, target: TargetView, grid_mode: bool) -> Plan:
        """Nothing in reach: fly to the intercept of the heaviest cell of the target's belief."""
        self.stats["reposition"] += 1
        cell = view.limits.grid.cell_m
        e, n = target.positions(view.t_s)
        w = np.asarray(target.weights)
        ce, cn, half = eta_square_binned(e, n, w, 0.99, cell)
        nx = max(1, int(math.ceil(2 * half / cell)))
        mass = belief.probability_grid(e, n, w, ce - half, cn - half, cell, nx, nx)
        j, i = np.unravel_index(int(np.argmax(mass)), mass.shape)
        pe, pn = ce - half + (i + 0.5) * cell, cn - half + (j + 0.5) * cell
        e1, n1 = target.positions(view.t_s + 60.0)
        tot = float(w.sum()) or 1.0
        ve, vn = float(np.dot(w, e1 - e)) / tot / 60.0, float(np.dot(w, n1 - n)) / tot / 60.0
        t0 = view.t_s
        ae, an, t_arr = intercept(lambda t: (pe + ve * (t - t0), pn + vn * (t - t0)), view.t_s, view.vehicle.east_m,
                                  view.vehicle.north_m, view.limits.airspeed_mps)
        return Plan((self._wp(view, (ae, an), grid_mode),),
                    replan_after_s=min(self.options.transit_replan_s, max(t_arr - view.t_s, 1.0)),
                    label=f"reposition on target {target.target_id}")
