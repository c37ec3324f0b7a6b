"""Polygon kernels: the convex hull, a convex polygon's compiled form and the containment test.

The attitude-true footprints are on the co-simulation's per-frame path (two frames a second for hours,
each tested against every unfound target's 10,000 particles), so their geometry and the containment test
are compiled (numba, cached on disk) with the same arithmetic, in the same order, as the plain float
definitions (`cosim.sensor.oracles` keeps those definitions for the tests).
"""

from __future__ import annotations

import numpy as np

from cosim.jit import jit


def _clip_convex(poly: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """Keep the part of convex polygon `poly` (rows x, y) where a x + b y + c >= 0 (Sutherland-Hodgman)."""
    if len(poly) == 0:
        return poly
    s = poly[:, 0] * a + poly[:, 1] * b + c
    out = []
    k = len(poly)
    for i in range(k):
        j = (i + 1) % k
        if s[i] >= 0.0:
            out.append(poly[i])
        if (s[i] >= 0.0) != (s[j] >= 0.0):
            f = s[i] / (s[i] - s[j])
            out.append(poly[i] + f * (poly[j] - poly[i]))
    return np.array(out).reshape(-1, 2)


@jit()
def _hull(p):
    """Andrew's monotone chain on rows (east, north): the hull, counter-clockwise, collinear points
    dropped. Sort by (east, north) (stable, so of equal points the first is kept), build the lower and
    upper chains keeping only left turns (cross product > 0). O(n log n)."""
    order = np.argsort(p[:, 1], kind="mergesort")
    order = order[np.argsort(p[order, 0], kind="mergesort")]
    q = np.empty_like(p)
    m = 0
    for i in order:
        if m == 0 or p[i, 0] != q[m - 1, 0] or p[i, 1] != q[m - 1, 1]:
            q[m] = p[i]
            m += 1
    if m < 3:
        return q[:m].copy()
    chain = np.empty((2 * m, 2))
    c = 0
    for sweep in range(2):  # lower chain left to right, then upper chain right to left
        start = c
        for r in range(m):
            i = r if sweep == 0 else m - 1 - r
            x, y = q[i, 0], q[i, 1]
            while c - start >= 2:
                ox, oy, ax, ay = chain[c - 2, 0], chain[c - 2, 1], chain[c - 1, 0], chain[c - 1, 1]
                if (ax - ox) * (y - oy) - (ay - oy) * (x - ox) > 0.0:
                    break
                c -= 1
            chain[c, 0], chain[c, 1] = x, y
            c += 1
        c -= 1  # each chain's last point starts the other
    return chain[:c].copy()


def convex_hull_en(points) -> np.ndarray:
    """Convex hull of points (rows east, north), counter-clockwise, collinear points dropped.

    Andrew's monotone chain: sort by (east, north), build the lower and upper chains keeping only left
    turns (cross product > 0). O(n log n); n is at most a few dozen here.
    """
    pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return np.empty((0, 2))
    return _hull(pts)


# --- Convex polygons for the compiled test ---------------------------------------------------------
#
# A convex footprint is handed to the kernels as one float64 array: its bounding box (east lo, east hi,
# north lo, north hi), then (nx, ny, c) per edge with n the inward edge normal, so the open interior is
# lo < p < hi and nx e + ny n > c for every edge. A footprint without area has the empty box
# (+inf, -inf, +inf, -inf). A NewCoverage appends its previous footprint's array after `split`: inside the
# first, not inside the second. The arithmetic is the same expressions, in the same order, as the plain
# float and numpy code it replaced (numba fuses no multiply-adds without fastmath), so the footprints and
# the sets inside are bit for bit the same.

@jit()
def _polygon_setup(v):
    """A convex polygon's vertices counter-clockwise (a copy of rows v, reversed if they ran clockwise),
    twice its area, its kernel array (above) and whether it is convex (every turn left, to 1e-9 of the
    longest edge squared)."""
    k = v.shape[0]
    area2 = 0.0
    if k >= 3:
        # shoelace about a vertex: no cancellation 20 km from the origin
        x0, y0 = v[0, 0], v[0, 1]
        for i in range(k):
            j = i + 1 if i + 1 < k else 0
            area2 += (v[i, 0] - x0) * (v[j, 1] - y0) - (v[j, 0] - x0) * (v[i, 1] - y0)
    w = np.empty_like(v)
    if area2 < 0.0:  # make it counter-clockwise so the inward normal is the left normal
        for i in range(k):
            w[i] = v[k - 1 - i]
        area2 = -area2
    else:
        w[:] = v
    d = np.empty_like(w)
    for i in range(k):
        j = i + 1 if i + 1 < k else 0
        d[i, 0], d[i, 1] = w[j, 0] - w[i, 0], w[j, 1] - w[i, 1]
    convex = True
    if k >= 3:
        big = 0.0
        for i in range(k):
            big = max(big, abs(d[i, 0]), abs(d[i, 1]))
        tol = -1e-9 * (big * big)
        for i in range(k):
            j = i + 1 if i + 1 < k else 0
            if d[i, 0] * d[j, 1] - d[i, 1] * d[j, 0] < tol:
                convex = False
    if area2 / 2.0 > 0.0:
        g = np.empty(4 + 3 * k)
        g[0], g[1], g[2], g[3] = w[:, 0].min(), w[:, 0].max(), w[:, 1].min(), w[:, 1].max()
        for i in range(k):
            # inward (left) normal of the edge and its offset: inside <=> nx e + ny n > c
            g[4 + 3 * i] = -d[i, 1]
            g[5 + 3 * i] = d[i, 0]
            g[6 + 3 * i] = -d[i, 1] * w[i, 0] + d[i, 0] * w[i, 1]
    else:
        g = np.array([np.inf, -np.inf, np.inf, -np.inf])
    return w, area2, g, convex


@jit()
def _coverage_geometry(before, now):
    """One frame's NewCoverage in one call: the hull of both frames' corners and the previous footprint,
    each as `_polygon_setup`, and the NewCoverage's kernel array and split."""
    hull = _hull(np.concatenate((before, now)))
    hv, ha2, hg, h_convex = _polygon_setup(hull)
    pv, pa2, pg, p_convex = _polygon_setup(before)
    # a previous footprint without area contains nothing, so it takes nothing away
    g = np.concatenate((hg, pg)) if pa2 / 2.0 > 0.0 else hg.copy()
    return hv, ha2, hg, pv, pa2, pg, g, hg.shape[0], h_convex and p_convex


_NOT_CONVEX = "PolygonFootprint needs a convex polygon; take convex_hull_en(corners) if the hull is what is meant"


# --- The containment test, compiled ------------------------------------------------------------------


@jit(inline="always")
def _mark_convex(e, n, g, lo, hi, flag):
    """flag[q] = whether (e[q], n[q]) is in the open interior of the polygon g[lo:hi]. Edge by edge over
    all the points, every comparison made: the loops vectorise, and near a footprint a point is inside
    about as often as not, where a branch per comparison would mispredict."""
    lo_e, hi_e, lo_n, hi_n = g[lo], g[lo + 1], g[lo + 2], g[lo + 3]
    for q in range(e.shape[0]):
        flag[q] = (e[q] > lo_e) & (e[q] < hi_e) & (n[q] > lo_n) & (n[q] < hi_n)
    for i in range(lo + 4, hi, 3):
        nx, ny, c = g[i], g[i + 1], g[i + 2]
        for q in range(e.shape[0]):
            flag[q] &= e[q] * nx + n[q] * ny > c


@jit()
def _inside(e, n, g, split):
    """The test: whether each (e[q], n[q]) (float64) is in the first polygon of `g` and not in the
    second, if there is one; uint8 flags."""
    inside = np.empty(e.shape[0], np.uint8)
    _mark_convex(e, n, g, 0, split, inside)
    if split < g.shape[0]:
        before = np.empty(e.shape[0], np.uint8)
        _mark_convex(e, n, g, split, g.shape[0], before)
        for q in range(e.shape[0]):
            inside[q] &= 1 - before[q]
    return inside


@jit()
def _point_inside(e, n, g, split):
    pt_e, pt_n = np.empty(1), np.empty(1)
    pt_e[0], pt_n[0] = e, n
    return _inside(pt_e, pt_n, g, split)[0] == 1


@jit(inline="always")
def _prefilter_box(g, rows):
    """The footprint's box widened by a relative 1e-6 (more than float32's rounding) and rounded to the
    rows' precision, so comparing positions in that precision keeps every particle the float64 box keeps."""
    real = rows.dtype.type
    return (real(g[0] - 1e-6 * abs(g[0]) - 1e-30), real(g[1] + 1e-6 * abs(g[1]) + 1e-30),
            real(g[2] - 1e-6 * abs(g[2]) - 1e-30), real(g[3] + 1e-6 * abs(g[3]) + 1e-30))


@jit(inline="always")
def _inside_of(e0, n0, e1, n1, f, candidates, count, g, split):
    """The exact stage: those of the first `count` candidates (indices into the rows) inside at f, in
    the candidates' order."""
    e, n = np.empty(count), np.empty(count)
    for q in range(count):
        j = candidates[q]
        e[q] = np.float64(e0[j] + f * (e1[j] - e0[j]))
        n[q] = np.float64(n0[j] + f * (n1[j] - n0[j]))
    inside = _inside(e, n, g, split)
    out = np.empty(count, np.int64)
    m = 0
    for q in range(count):
        out[m] = candidates[q]
        m += inside[q]
    return out[:m]


@jit()
def _indices_inside(e0, n0, e1, n1, frac, g, split):
    """Indices j with p_j = p0_j + frac (p1_j - p0_j) inside (`_inside`), ascending.

    The positions are formed in the arrays' precision (frac rounded to it, as numpy forms
    `e0 + frac * (e1 - e0)` for a Python float frac), then widened to float64 for the test. A box pass in
    the arrays' precision (`_prefilter_box`) rejects nearly every particle of a cloud much larger than the
    footprint and vectorises; its candidates, gathered eight flags at a time, take the exact test.
    """
    count = e0.shape[0]
    if not g[0] < g[1]:  # the empty box: nothing is inside
        return np.empty(0, np.int64)
    real = e0.dtype.type
    f = real(frac)
    lo_e, hi_e, lo_n, hi_n = _prefilter_box(g, e0)
    words = (count + 7) // 8
    box = np.zeros(8 * words, np.uint8)
    for j in range(count):
        e = e0[j] + f * (e1[j] - e0[j])
        n = n0[j] + f * (n1[j] - n0[j])
        box[j] = (e >= lo_e) & (e <= hi_e) & (n >= lo_n) & (n <= hi_n)
    flags8 = box.view(np.uint64)
    candidates = np.empty(count + 8, np.int64)  # + 8: every particle of an eight is written, the boxed kept
    c = 0
    for w in range(words):
        if flags8[w]:
            for j in range(8 * w, 8 * w + 8):
                candidates[c] = j
                c += box[j]
    return _inside_of(e0, n0, e1, n1, f, candidates, c, g, split)
