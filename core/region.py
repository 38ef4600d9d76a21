"""Boundary of a visible region  T \\ (O_1 ∪ ... ∪ O_k)  in a target plane, for many queries.

Every query q has one convex *target* polygon T (rank -1) and convex *occluder* polygons O_j
(rank j >= 0), all counter-clockwise in the target's 2-D frame and already clipped to T. The
visible region's boundary is made of

* the pieces of T's edges not covered by any occluder (oriented as T), and
* the pieces of each O_j's edges not covered by another occluder and not lying on T's
  boundary (reversed: the visible side of an occluder edge is its outside); T's side is
  covered alongside an edge taken as lying on it.

Coincident edges are the normal case in aligned scenes (a shared edge between two faces that
project side by side, an occluder edge flush with the light's edge). They are resolved as the
limit of dilating occluder j by δ·(1 + j·τ), δ -> 0: an edge lying on a half-plane line of Y is
inside Y when the two run in opposite directions, or in the same direction and rank(Y) >
rank(edge's polygon). The limit keeps exactly one copy of a doubled boundary and none of an
interior seam, so no area is counted twice and no slit is lost. Before that, occluder corners
within the tolerance of a target side's line are moved onto it, and then the ends of an
occluder's side that lies along another occluder's edge one way round only (its ends within
the tolerance of the edge's line, not the edge's of its own) onto the edge's line; and an
edge's end is taken as on a side's line only where it lies within the tolerance of the side
itself. An edge nearly parallel to a side crosses its line far from where an end comes close
to it, and that crossing must be where the occluder's own sides end, or the region's boundary
does not close.

Everything is flat numpy over (edge, occluder) pairs; no loop per query.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clip import polygon_area_2d
from .generators import expand_ranges
from .polygons import hull_2d


@dataclass
class BoundaryPieces:
    """Oriented boundary pieces: the visible region is on the left of a -> b.

    query (K,), poly (K,) index of the polygon the piece lies on, slot (K,) its edge slot,
    a, b (K,2) endpoints, t0, t1 (K,) their parameters along the polygon edge (in its own
    direction), reversed (K,) bool: True for occluder edges (traversed b->a of the edge).
    """

    query: np.ndarray
    poly: np.ndarray
    slot: np.ndarray
    a: np.ndarray
    b: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    reversed: np.ndarray


def _edges(verts, nv):
    N, V, _ = verts.shape
    idx = np.arange(V)
    nxt = (idx[None, :] + 1) % np.maximum(nv, 1)[:, None]
    A = verts
    B = np.take_along_axis(verts, nxt[:, :, None], axis=1)
    valid = idx[None, :] < nv[:, None]
    return A, B, valid


def _halfplane_d(Y_A, Y_B, X):
    """Signed distance (inside positive, for a CCW polygon) of points X to lines Y_A->Y_B.

    Y_A, Y_B: (n,V,2); X: (n,2). Returns (n,V)."""
    dirv = Y_B - Y_A
    L = np.linalg.norm(dirv, axis=-1)
    Ls = np.where(L > 0, L, 1.0)
    m = np.stack([-dirv[..., 1], dirv[..., 0]], axis=-1) / Ls[..., None]
    return ((X[:, None, :] - Y_A) * m).sum(-1), dirv, L


def narrow_thin(poly, nv, tol):
    """:func:`narrow_polygons`, measured only on the polygons thin on average
    (:func:`thin_polygons`, which the narrow ones all are): the convex polygons that bound
    nothing measurable."""
    tol = np.broadcast_to(np.asarray(tol, float), nv.shape)
    out = thin_polygons(poly, nv, tol)
    w = np.flatnonzero(out)
    out[w] = narrow_polygons(poly[w], nv[w], tol[w])
    return out


def thin_loop(loop2, tol):
    """Whether a closed loop of 2-D points (n,2) bounds nothing measurable: thinner than
    ``tol`` on average (:func:`thin_polygons`) and, where it is convex (its area at least 0.9
    of its hull's), narrower than ``tol`` across (:func:`narrow_polygons` of its hull). A
    wedge thin on average but wider than ``tol`` across bounds a measurable part; a thin loop
    that is not convex (a bent sliver) is taken as thin, as before."""
    n = np.array([len(loop2)])
    if not thin_polygons(loop2[None], n, np.array([tol]))[0]:
        return False
    h = hull_2d(loop2)
    if len(h) < 3 or abs(polygon_area_2d(loop2[None], n)[0]) < 0.9 * abs(polygon_area_2d(h[None], np.array([len(h)]))[0]):
        return True
    return bool(narrow_polygons(h[None], np.array([len(h)]), np.array([tol]))[0])


def _on_side(d, X, YA, dirv, YL, tq):
    """(n,V) whether points X (n,2), at signed distances d (n,V) from the lines of the sides
    YA + [0,1]·dirv (n,V,2), lie within ``tq`` (n,1) of the sides themselves (only the few
    within it of the line are measured)."""
    out = np.abs(d) <= tq
    i, k = np.nonzero(out)
    rel = X[i] - YA[i, k]
    u = np.clip((rel * dirv[i, k]).sum(-1) / np.where(YL[i, k] > 0, YL[i, k] ** 2, 1.0), 0.0, 1.0)
    out[i, k] = np.linalg.norm(rel - u[:, None] * dirv[i, k], axis=-1) <= tq[i, 0]
    return out


def _pair_intervals(A, B, valid, nv, pe, py, eA, eB, e_q, e_rank, rank, tol):
    """For each (edge, occluder) pair, the parameter interval [lo, hi] of the edge inside the
    occluder. Pairs are grouped by the occluder's vertex count so that a 4-gon is tested on
    4 half-planes even when a 33-gon light shares the padded arrays."""
    lo = np.zeros(len(pe))
    hi = np.ones(len(pe))
    nonempty = np.zeros(len(pe), bool)
    if len(pe) == 0:
        return lo, hi, nonempty
    ny = nv[py]
    width = 2 ** np.ceil(np.log2(np.maximum(ny, 3))).astype(np.int64)
    for w in np.unique(width):
        g = np.flatnonzero(width == w)
        w = int(min(w, A.shape[1]))
        pg, yg = pe[g], py[g]
        YA, YB = A[yg, :w], B[yg, :w]
        d0, dirv, YL = _halfplane_d(YA, YB, eA[pg])
        d1, _, _ = _halfplane_d(YA, YB, eB[pg])
        tq = tol[e_q[pg]][:, None]
        # an edge shorter than the tolerance has no reliable direction: a convex polygon is
        # the same without its half-plane
        Yvalid = valid[yg, :w] & (YL > tq)
        coinc = (np.abs(d0) <= tq) & (np.abs(d1) <= tq)
        same = ((eB[pg] - eA[pg])[:, None, :] * dirv).sum(-1) > 0
        coinc_inside = ~same | (rank[yg] > e_rank[pg])[:, None]
        # an end within the tolerance of the side itself is on its line; one only near the
        # line's extension keeps its side: an edge nearly parallel to the line crosses it far
        # from that end (where the side ends), and taken as on it, it would not cross at all
        d0 = np.where(_on_side(d0, eA[pg], YA, dirv, YL, tq), 0.0, d0)
        d1 = np.where(_on_side(d1, eB[pg], YA, dirv, YL, tq), 0.0, d1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ts = np.where(d0 != d1, d0 / np.where(d0 != d1, d0 - d1, 1.0), 0.0)
        h_lo = np.where((d0 < 0) & (d1 >= 0), ts, 0.0)
        h_hi = np.where((d0 >= 0) & (d1 < 0), ts, 1.0)
        h_empty = (d0 < 0) & (d1 < 0)
        h_lo = np.where(coinc, 0.0, h_lo)
        h_hi = np.where(coinc, 1.0, h_hi)
        h_empty = np.where(coinc, ~coinc_inside, h_empty)
        h_lo = np.where(Yvalid, h_lo, 0.0)
        h_hi = np.where(Yvalid, h_hi, 1.0)
        h_empty &= Yvalid
        lo[g] = h_lo.max(axis=1)
        hi[g] = h_hi.min(axis=1)
        nonempty[g] = ~h_empty.any(axis=1) & (hi[g] > lo[g])
    return lo, hi, nonempty


def visible_boundary(verts: np.ndarray, nv: np.ndarray, query: np.ndarray, rank: np.ndarray,
                     tol: np.ndarray) -> BoundaryPieces:
    """Boundary pieces of T_q minus the union of the occluders of q, for every query q.

    verts (N,V,2), nv (N,), query (N,) sorted ascending, rank (N,) with exactly one -1 (the
    target) per query, tol (Q,) absolute coincidence tolerance per query (2-D units).
    """
    N, V, _ = verts.shape
    A, B, valid = _edges(verts, nv)
    e_poly, e_slot = np.nonzero(valid)
    eA, eB = A[e_poly, e_slot], B[e_poly, e_slot]
    e_q = query[e_poly]
    e_len = np.linalg.norm(eB - eA, axis=1)
    keep = e_len > tol[e_q]
    e_poly, e_slot, eA, eB, e_q = e_poly[keep], e_slot[keep], eA[keep], eB[keep], e_q[keep]
    e_rank = rank[e_poly]
    E = len(e_poly)

    Q = len(tol)
    is_occ = rank >= 0
    occ_idx = np.flatnonzero(is_occ)                 # occluder polygons, sorted by query
    occ_count = np.bincount(query[occ_idx], minlength=Q)
    occ_start = np.concatenate([[0], np.cumsum(occ_count)[:-1]])
    target_of = np.full(Q, -1, np.int64)
    target_of[query[~is_occ]] = np.flatnonzero(~is_occ)

    # --- occluder edges lying on the target's boundary are not visible boundary
    drop = np.zeros(E, bool)
    oe = np.flatnonzero(e_rank >= 0)
    if len(oe):
        t = target_of[e_q[oe]]
        TA, TB = A[t], B[t]
        d0, dirv, TL = _halfplane_d(TA, TB, eA[oe])
        d1, _, _ = _halfplane_d(TA, TB, eB[oe])
        tq = tol[e_q[oe]][:, None]
        same = ((eB[oe] - eA[oe])[:, None, :] * dirv).sum(-1) > 0
        on_line = (np.abs(d0) <= tq) & (np.abs(d1) <= tq) & same & valid[t] & (TL > tq)
        drop[oe] = on_line.any(axis=1)
        # and the target's side is covered alongside it: the occluder reaches the target's
        # boundary there. The side's own ends can lie farther than the tolerance from the
        # edge's line (the two at a small angle, the edge shorter), so that the half-planes
        # leave the side uncovered, and the region's boundary would open where the edge was
        i, j = np.nonzero(on_line)
        side = np.full(A.shape[:2], -1, np.int64)
        side[e_poly, e_slot] = np.arange(E)
        c_e = side[t[i], j]
        L2 = np.where(TL[i, j] > 0, TL[i, j] ** 2, 1.0)
        ta = ((eA[oe[i]] - TA[i, j]) * dirv[i, j]).sum(-1) / L2
        tb = ((eB[oe[i]] - TA[i, j]) * dirv[i, j]).sum(-1) / L2
        c_lo, c_hi = np.clip(np.minimum(ta, tb), 0.0, 1.0), np.clip(np.maximum(ta, tb), 0.0, 1.0)
        k = (c_e >= 0) & (c_hi > c_lo)
        cover = (c_e[k], c_lo[k], c_hi[k])
    else:
        cover = (np.zeros(0, np.int64), np.zeros(0), np.zeros(0))

    # --- (edge, occluder) pairs within the same query
    pe, py = expand_ranges(occ_start[e_q], occ_start[e_q] + occ_count[e_q])
    py = occ_idx[py]
    ok = py != e_poly[pe]
    pe, py = pe[ok], py[ok]

    lo, hi, nonempty = _pair_intervals(A, B, valid, nv, pe, py, eA, eB, e_q, e_rank, rank, tol)
    pe = np.concatenate([pe[nonempty], cover[0]])
    lo = np.concatenate([lo[nonempty], cover[1]])
    hi = np.concatenate([hi[nonempty], cover[2]])

    # --- uncovered parts of each edge: [0,1] minus the union of its intervals
    # sentinels [-1,0] and [1,2] per edge make every gap lie between two sorted intervals
    ar = np.arange(E)
    all_e = np.concatenate([pe, ar, ar])
    all_lo = np.concatenate([lo, np.full(E, -1.0), np.full(E, 1.0)])
    all_hi = np.concatenate([hi, np.zeros(E), np.full(E, 2.0)])
    order = np.lexsort((all_lo, all_e))
    se, slo, shi = all_e[order], all_lo[order], all_hi[order]
    run_max = np.maximum.accumulate(shi + 4.0 * se) - 4.0 * se   # segmented running max
    prev_max = np.concatenate([[-np.inf], run_max[:-1]])
    same_edge = np.concatenate([[False], se[1:] == se[:-1]])
    gap = same_edge & (slo > prev_max)
    g_e, g0, g1 = se[gap], prev_max[gap], slo[gap]
    g0, g1 = np.clip(g0, 0.0, 1.0), np.clip(g1, 0.0, 1.0)
    good = (g1 - g0) * np.linalg.norm(eB[g_e] - eA[g_e], axis=1) > tol[e_q[g_e]]
    good &= ~drop[g_e]
    g_e, g0, g1 = g_e[good], g0[good], g1[good]

    pa = eA[g_e] + g0[:, None] * (eB[g_e] - eA[g_e])
    pb = eA[g_e] + g1[:, None] * (eB[g_e] - eA[g_e])
    rev = e_rank[g_e] >= 0
    a = np.where(rev[:, None], pb, pa)
    b = np.where(rev[:, None], pa, pb)
    return BoundaryPieces(query=e_q[g_e], poly=e_poly[g_e], slot=e_slot[g_e], a=a, b=b,
                          t0=np.where(rev, g1, g0), t1=np.where(rev, g0, g1), reversed=rev)


#: coincidence tolerance of the 2-D union relative to the target's size, the floor under the
#: scene's ε (which merges features smaller than ε, as ε-visibility does)
RELATIVE_TOLERANCE = 1e-9


def coincidence_tolerance(extent, epsilon):
    """Per-query tolerance: the larger of ε and 1e-9 of the target's extent (2-D units)."""
    return np.maximum(RELATIVE_TOLERANCE * np.asarray(extent, float), max(float(epsilon), 1e-300))


def extent(poly, nv):
    """Largest side of each padded 2-D polygon's bounding box (N,; 0 for an empty one)."""
    if len(nv) == 0:
        return np.zeros(0)
    valid = (np.arange(poly.shape[1])[None, :] < nv[:, None])[..., None]
    hi = np.where(valid, poly, -np.inf).max(1)
    lo = np.where(valid, poly, np.inf).min(1)
    return np.where(nv >= 1, (hi - lo).max(1), 0.0)


def thin_polygons(poly, nv, tol):
    """True for padded 2-D polygons narrower than ``tol`` (N,): twice the area over the
    perimeter is their mean width. Such a polygon is a line seen edge-on: it hides nothing
    measurable, and its near-parallel sides would only confuse the coincidence rules."""
    V = poly.shape[1]
    idx = np.arange(V)
    nxt = (idx[None, :] + 1) % np.maximum(nv, 1)[:, None]
    b = np.take_along_axis(poly, nxt[:, :, None], axis=1)
    L = np.where(idx[None, :] < nv[:, None], np.linalg.norm(b - poly, axis=-1), 0.0).sum(1)
    width = 2 * np.abs(polygon_area_2d(poly, nv)) / np.maximum(L, 1e-300)
    # a polygon shrunk to a point has area and perimeter of rounding noise: their ratio means
    # nothing, so anything that fits in the tolerance is thin too
    return (width <= tol) | (extent(poly, nv) <= tol) | (nv < 3)


def narrow_polygons(poly, nv, tol):
    """True for padded convex 2-D polygons narrower than ``tol`` (N,) across: their least
    width (over the directions across their sides, the largest distance of a corner from a
    side's line) is within it, or they fit in it. Narrower ones are thin
    (:func:`thin_polygons`) too; a wedge can be thin by its mean width and still cover more
    than ``tol`` across."""
    V = poly.shape[1]
    width = np.empty(len(nv))
    step = max(1, 2_000_000 // max(V * V, 1))
    for s in range(0, len(nv), step):
        p, b, ok = _edges(poly[s:s + step], nv[s:s + step])
        e = b - p
        L = np.linalg.norm(e, axis=-1)
        side = ok & (L > 0)
        m = np.stack([-e[..., 1], e[..., 0]], -1) / np.where(side, L, 1.0)[..., None]
        # (n, side k, corner j): the distance of corner j from side k's line
        dist = np.abs(np.einsum("nkd,nkjd->nkj", m, p[:, None, :, :] - p[:, :, None, :]))
        far = np.where(ok[:, None, :], dist, 0.0).max(2)
        width[s:s + step] = np.where(side, far, np.inf).min(1)
    return (width <= tol) | (extent(poly, nv) <= tol) | (nv < 3)


def _snap(poly, r, v, m, c, d, reach):
    """Corners (r, v) of padded 2-D polygons moved onto lines m·x = c, at signed distances d
    from them (one row per (corner, line) the corner is near; a corner may have several). A
    corner near one line goes to its foot there. Near two or more, it goes to the crossing of
    the nearest line with the near line whose crossing with it lies closest (a corner where
    the lines meet; a line split by a corner near it gives two that cross there, or nowhere),
    where that crossing is within ``reach`` (per polygon) of it, else to the nearest line's
    foot: a corner far off (two nearly parallel lines, a sharp corner, where a point within
    the tolerance of both lines lies up to tol / sin(φ/2) from it) would move too far."""
    if len(r) == 0:
        return poly
    out = poly.copy()
    key = r * poly.shape[1] + v
    order = np.lexsort((np.abs(d), key))
    r, v, m, c, d, key = r[order], v[order], m[order], c[order], d[order], key[order]
    head, n_near = _runs(key)                      # each corner's rows, its nearest first
    g = np.repeat(np.arange(len(head)), n_near)    # the corner of each row
    r0, v0 = r[head], v[head]
    foot = poly[r0, v0] - d[head][:, None] * m[head]
    out[r0, v0] = foot
    # the other lines of a corner near two or more: their crossings with its nearest, the
    # closest of them taken
    o = np.setdiff1d(np.arange(len(key)), head)
    if len(o):
        h = head[g[o]]
        m1, c1, mj, cj = m[h], c[h], m[o], c[o]
        det = m1[:, 0] * mj[:, 1] - m1[:, 1] * mj[:, 0]
        ok = np.abs(det) > 1e-12
        sdet = np.where(ok, det, 1.0)
        X = np.stack([(c1 * mj[:, 1] - cj * m1[:, 1]) / sdet, (m1[:, 0] * cj - mj[:, 0] * c1) / sdet], -1)
        far = np.where(ok, np.linalg.norm(X - poly[r[o], v[o]], axis=-1), np.inf)
        by = np.lexsort((far, g[o]))
        sel = by[_runs(g[o][by])[0]]               # per corner, its closest crossing
        gp = g[o][sel]
        good = far[sel] <= reach[r0[gp]]
        out[r0[gp], v0[gp]] = np.where(good[:, None], X[sel], foot[gp])
    return out


def _target_lines(poly, nv, T2, tnv, tol):
    """The (corner, line) rows of :func:`_snap` for every occluder corner within ``tol`` (N,)
    of a side's line of its target polygon (T2 (N,K,2), tnv (N,))."""
    ta, tb, tok = _edges(T2, tnv)
    e = tb - ta
    L = np.linalg.norm(e, axis=-1)
    tok &= L > tol[:, None]
    m = np.stack([-e[..., 1], e[..., 0]], -1) / np.where(tok, L, 1.0)[..., None]    # (N,J,2)
    off = (ta * m).sum(-1)                                                            # (N,J)
    d = np.einsum("nvd,njd->nvj", poly, m) - off[:, None, :]                          # (N,V,J)
    ok = np.arange(poly.shape[1])[None, :] < nv[:, None]
    r, v, j = np.nonzero((np.abs(d) <= tol[:, None, None]) & tok[:, None, :] & ok[:, :, None])
    return r, v, m[r, j], off[r, j], d[r, v, j]


def snap_to_target(poly, nv, T2, tnv, tol):
    """Padded 2-D occluder polygons (N,V,2) with every corner within ``tol`` (N,) of a side's
    line of its target polygon (T2 (N,K,2), tnv (N,)) moved onto that line, and onto the
    target's corner where it is within ``tol`` of two sides' lines and within twice ``tol`` of
    that corner (else onto the nearest line; :func:`_snap`). Where an occluder's side runs
    nearly parallel to a target side, their lines cross at an angle θ, and a corner a distance
    d off the target's line puts that crossing d/θ along it from the corner: the target's side
    would leave the occluder there, far from where the occluder's own sides end (a gap in the
    region's boundary). On the line, the crossing is the corner."""
    return _snap(poly, *_target_lines(poly, nv, T2, tnv, tol), 2 * tol)


def _occluder_lines(poly, nv, oq, tol, budget=1_000_000):
    """The (corner, line) rows of :func:`_snap` for the sides of occluders (N,V,2) that lie
    along another occluder's edge one way round only: both the side's ends within ``tol``
    (N,) of the edge's line, the two overlapping by more than ``tol`` along the edge, and an
    end of the edge farther than ``tol`` from the side's line (a short side along a longer
    edge at a small angle). The coincidence rules then take the side as on the edge, but the
    edge as leaving the side's polygon where it crosses the side's line, not where the side
    ends, which leaves a hole in the region's boundary; with the side's ends moved onto the
    edge's line the two are one line both ways round. Only where that crossing lies farther
    than ``tol`` from the side's ends (from one corner a hole is left: see the README's "Not
    yet"). Every corner of the query's occluders within 1e-6 ``tol`` of a moved one (the
    same mesh vertex, as the neighbouring faces give it) gets the same line, or the seam
    between them would open. Occluders of one
    query (``oq``, sorted) only; pairs go through in blocks of about ``budget``."""
    A, B, valid = _edges(poly, nv)
    L = np.linalg.norm(B - A, axis=-1)
    er, ek = np.nonzero(valid & (L > tol[:, None]))
    empty = (np.zeros(0, np.int64),) * 2 + (np.zeros((0, 2)),) + (np.zeros(0),) * 2
    if len(er) < 2:
        return empty
    ea, eb, eL, eq = A[er, ek], B[er, ek], L[er, ek], oq[er]
    u = (eb - ea) / eL[:, None]
    mn = np.stack([-u[:, 1], u[:, 0]], -1)
    c = (ea * mn).sum(-1)
    # each query's edges padded to a power of two; the (side, edge) pairs of a bucket's
    # queries at once, or of a block of one query's sides where it alone is larger
    q_start, q_n = _runs(eq)
    width = 2 ** np.ceil(np.log2(np.maximum(q_n, 2))).astype(np.int64)
    found = []
    for w in np.unique(width):
        qs = np.flatnonzero(width == w)
        nq = max(1, budget // int(w * w))
        ni = int(min(w, max(1, budget // int(w))))
        for s0 in range(0, len(qs), nq):
            qb = qs[s0:s0 + nq]
            ok = np.arange(w)[None, :] < q_n[qb][:, None]
            idx = np.where(ok, q_start[qb][:, None] + np.arange(w)[None, :], 0)       # (Qb,w)
            mT, cj = mn[idx].transpose(0, 2, 1), c[idx][:, None, :]
            for i0 in range(0, int(w), ni):
                ii_ok, ii = ok[:, i0:i0 + ni], idx[:, i0:i0 + ni]
                t = tol[er[ii]][:, :, None]
                # side i's ends against edge j's line (Qb, i, j)
                da = np.matmul(ea[ii], mT) - cj
                db = np.matmul(eb[ii], mT) - cj
                near = (np.abs(da) <= t) & (np.abs(db) <= t) & ii_ok[:, :, None] & ok[:, None, :]
                near &= er[ii][:, :, None] != er[idx][:, None, :]
                q, i, j = np.nonzero(near)
                found.append((ii[q, i], idx[q, j], da[q, i, j], db[q, i, j]))
    i, j, da, db = (np.concatenate(x) for x in zip(*found))
    t = tol[er[i]]
    # then (for the few near) the edge's ends against the side's line, and their overlap
    fa = ((ea[j] - ea[i]) * mn[i]).sum(-1)
    fb = ((eb[j] - ea[i]) * mn[i]).sum(-1)
    ua = ((ea[i] - ea[j]) * u[j]).sum(-1)
    ub = ((eb[i] - ea[j]) * u[j]).sum(-1)
    along = np.minimum(np.maximum(ua, ub), eL[j]) - np.maximum(np.minimum(ua, ub), 0.0) > t
    # where the lines cross, along the side from its start (nowhere if parallel): within the
    # tolerance of one of its ends (two sides from one corner, or ending where the other does) the
    # side is left as it is; moved there, it opened chains at 40 random boxes' vertex 290
    with np.errstate(divide="ignore", invalid="ignore"):
        s_x = np.where(da != db, da / np.where(da != db, da - db, 1.0), np.inf) * eL[i]
    off_end = (s_x < -t) | (s_x > eL[i] + t)
    one_way = ((np.abs(fa) > t) | (np.abs(fb) > t)) & along & off_end
    i, j = i[one_way], j[one_way]
    if len(i) == 0:
        return empty
    V = poly.shape[1]
    r = er[i]
    rows_key = np.concatenate([r * V + ek[i], r * V + (ek[i] + 1) % nv[r]])
    rows_j = np.concatenate([j, j])
    # the moved corners, and the lines of each
    mkey, at = np.unique(rows_key, return_inverse=True)
    order = np.argsort(at, kind="stable")
    l_start, l_n = _runs(at[order])
    mr, mv = mkey // V, mkey % V
    # every corner of the query at a moved corner's point, with that corner's lines
    cr, cv = np.nonzero(np.arange(V)[None, :] < nv[:, None])
    c_start, c_n = _runs(oq[cr])
    cq = np.searchsorted(oq[cr][c_start], oq[mr])
    k, pos = expand_ranges(c_start[cq], c_start[cq] + c_n[cq])
    same = np.linalg.norm(poly[cr[pos], cv[pos]] - poly[mr[k], mv[k]], axis=-1) <= 1e-6 * tol[mr[k]]
    k, pos = k[same], pos[same]
    kk, lp = expand_ranges(l_start[k], l_start[k] + l_n[k])
    rr, vv, jj = cr[pos[kk]], cv[pos[kk]], rows_j[order][lp]
    return rr, vv, mn[jj], c[jj], (poly[rr, vv] * mn[jj]).sum(-1) - c[jj]


def _runs(keys):
    """(start, length) of each run of equal values in a sorted array."""
    if len(keys) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    first = np.flatnonzero(np.concatenate([[True], keys[1:] != keys[:-1]]))
    return first, np.diff(np.append(first, len(keys)))


def snap_occluders(poly, nv, oq, T2, tnv, tol):
    """Occluder corners moved onto their target's sides (:func:`snap_to_target`), then the
    ends of sides that lie along another occluder's edge one way round only onto that edge's
    line (:func:`_occluder_lines`, on the corners as the first step left them): a corner on a
    target side's line as well goes onto the crossing of the two where it is within twice
    ``tol``, else it stays on the target's line (:func:`_snap`)."""
    poly = snap_to_target(poly, nv, T2, tnv, tol)
    occ = _occluder_lines(poly, nv, oq, tol)
    if len(occ[0]) == 0:
        return poly
    tgt = _target_lines(poly, nv, T2, tnv, tol)
    # a corner on a target side's line (a rounding off it) has that line as its nearest
    mine = np.isin(tgt[0] * poly.shape[1] + tgt[1], occ[0] * poly.shape[1] + occ[1])
    return _snap(poly, *(np.concatenate([x[mine], y]) for x, y in zip(tgt, occ)), 2 * tol)


def union_boundary(T2, tnv, occ, tol, pair_budget=2_000_000):
    """visible_boundary over targets (rank -1) and their projected occluders (ranks 0..).

    T2 (Q,K,2) target polygons in their 2-D frames; occ: ProjectedOccluders with queries
    0..Q-1; tol (Q,). Occluders thinner than the tolerance on average (:func:`thin_polygons`: a
    line seen edge-on) are left out, but for wedges wider than it across
    (:func:`narrow_polygons`), which hide a measurable part of the target (the tip of a thin
    cell cut off by an occluder). Occluder corners within the tolerance of a target side's
    line are moved onto it, and the ends of a side lying along another occluder's edge one way
    round only onto the edge's line (:func:`snap_occluders`). Queries go through
    in groups of about ``pair_budget`` (edge, occluder, half-plane) triples, which bounds the
    memory whatever the polygons' sizes. Returns the BoundaryPieces and, per piece, whether it
    lies on the target and the row (target q, or occluder row of ``occ``) it lies on."""
    Q = len(T2)
    rows = None
    if len(occ.query):
        tq = tol[occ.query]
        keep = ~narrow_thin(occ.poly, occ.nv, tq)
        if not keep.all():
            occ = occ.take(keep)
            rows = np.flatnonzero(keep)          # an occluder's row in the ``occ`` given
    Vm = max(T2.shape[1], occ.poly.shape[1])
    n_occ = np.bincount(occ.query, minlength=Q)
    edges = tnv + np.bincount(occ.query, weights=occ.nv, minlength=Q).astype(np.int64)
    cost = edges * np.maximum(n_occ, 1) * Vm
    group = np.cumsum(cost) // max(pair_budget, 1)
    o_start = np.concatenate([[0], np.cumsum(n_occ)])
    parts = []
    for g in np.unique(group):
        qs = np.flatnonzero(group == g)
        q0, q1 = qs[0], qs[-1] + 1
        r0, r1 = o_start[q0], o_start[q1]
        oq = occ.query[r0:r1]
        opoly = snap_occluders(occ.poly[r0:r1], occ.nv[r0:r1], oq, T2[oq], tnv[oq], tol[oq])
        parts.append(_union_group(T2[q0:q1], tnv[q0:q1], opoly, occ.nv[r0:r1],
                                  occ.query[r0:r1] - q0, tol[q0:q1], Vm, q0, r0))
    if not parts:
        return _union_group(T2[:0], tnv[:0], occ.poly[:0], occ.nv[:0], occ.query[:0], tol[:0], Vm, 0, 0)
    bps, is_t, src = zip(*parts)
    cat = lambda name: np.concatenate([getattr(b, name) for b in bps])
    bp = BoundaryPieces(**{k: cat(k) for k in ("query", "poly", "slot", "a", "b", "t0", "t1", "reversed")})
    is_t, src = np.concatenate(is_t), np.concatenate(src)
    if rows is not None:
        src[~is_t] = rows[src[~is_t]]
    return bp, is_t, src


def _union_group(T2, tnv, opoly, onv, oq, tol, Vm, q_offset, row_offset):
    Q = len(T2)
    T2p = np.pad(T2, ((0, 0), (0, Vm - T2.shape[1]), (0, 0)))
    O2 = np.pad(opoly, ((0, 0), (0, Vm - opoly.shape[1]), (0, 0)))
    if len(oq):
        first = np.concatenate([[True], oq[1:] != oq[:-1]])
        start = np.flatnonzero(first)
        rank_occ = np.arange(len(oq)) - np.repeat(start, np.diff(np.append(start, len(oq))))
    else:
        rank_occ = np.zeros(0, np.int64)
    polys = np.concatenate([T2p, O2])
    pnv = np.concatenate([tnv, onv])
    pq = np.concatenate([np.arange(Q), oq])
    prank = np.concatenate([np.full(Q, -1), rank_occ])
    src = np.concatenate([np.arange(Q) + q_offset, np.arange(len(oq)) + row_offset])
    is_t = np.concatenate([np.ones(Q, bool), np.zeros(len(oq), bool)])
    order = np.argsort(pq, kind="stable")
    bp = visible_boundary(polys[order], pnv[order], pq[order], prank[order], tol)
    pis, psrc = is_t[order][bp.poly], src[order][bp.poly]
    bp.query = bp.query + q_offset
    return bp, pis, psrc
