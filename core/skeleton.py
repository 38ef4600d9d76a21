"""The visibility skeleton's 0-cells (paper §4; Durand, Drettakis and Puech 1997).

A 0-cell is a maximal free segment whose line is fixed by the generators it grazes: four edges
(E4), a vertex and two edges (VEE) or two vertices (VV). :func:`build_skeleton` finds them in
three stages, all vectorized over candidates:

1. *candidates*: generator sets whose lines are solved in closed form (Plücker null space and
   quadric for E4, a plane through the vertex for VEE, the joining line for VV). The plain
   enumeration of every set is kept as ``method="reference"``; ``method="pruned"`` (default)
   only forms sets whose generators can be tangent to a common line (each lies in the others'
   tangent wedges) and whose inner generators lie in the convex hull of the two outer ones,
   since all tangency points lie on one free segment;
2. *meeting and tangency*: the line must pass within ε of each generator (inside an edge, not
   at its ends: that is the end vertex's 0-cell) and graze it (:mod:`core.generators`);
3. *freedom*: between its outer tangency points the line crosses no face (a crossing counts
   when it is inside the face by more than ε, confirmed in float64 after embree proposes it)
   and touches no feature it does not graze; the segment then extends both ways to the first
   crossing or non-grazed feature, which is its blocker. Every other generator grazed on the
   way joins the 0-cell: such a 0-cell has more generators than its kind needs and is flagged
   ``degenerate`` (paper Fig. 6, §5.2).

A non-planar face (a quad that is not flat) is two or more planes: the skeleton is built on
the scene with those faces split into their triangles (``Scene.split_nonplanar``), so that the
creases between the triangles are feature edges that lines graze, and its blockers name the
faces the triangles come from (a 1-cell is not cut where its end only crosses a crease).

Lines lying in the plane of a face of one of their generators are the degenerate face-plane
families (Durand's FEE/FVE/FF) and are left out, as are sets whose lines are not isolated
(four edges with a one-parameter family of transversals); both are counted in the report.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import Cancelled, VisibilityError
from .generators import (Generators, _cross, _dot, _norm, _unit, build_generators, expand_ranges,
                         inside_face_strictly, unique_rows)
from .halfedge import union_labels
from .plucker import lines_through_four_batch, plucker
from .polyhedron import coincident_pieces, seen_rank
from .rays import RayOracle
from .shaft import OccluderPool
from .vertex_one_cells import _SIDE, VERTEX_COLUMNS
from .workers import join_columns, map_blocks, map_items, map_rows

#: E4, VEE, VV are the 0-cells found by the enumeration; FACE, END and CROSS the boundary
#: 0-cells where a 1-cell ends without another generator (see core.one_cells); BLOCK where a
#: VE or EEE 1-cell is cut because an end of its segments leaves its blocker face (across an edge of
#: it, or onto a face that meets it); NEAR where a 1-cell ends on a line grazing one more
#: generator that is no 0-cell, because a feature it does not graze lies within ε of it; CORNER
#: where a VE_V 1-cell of a vertex's V-cells ends on no other 0-cell (core.vertex_one_cells)
#: (new kinds are appended, so saved kind numbers keep their meaning)
KINDS = ("E4", "VEE", "VV", "FACE", "END", "CROSS", "BLOCK", "NEAR", "CORNER")
# (line, feature group) pairs the touch kernel tests at a time: its inner loop runs once per
# group and block of lines, so large blocks keep the loop's own Python (which holds the GIL and
# so runs one thread at a time) small against the work (2x faster on two threads than 400,000)
_TOUCH_PAIRS = 4_000_000
# rows taken at a time by the solves, the walks to the first crossings and the blocker walks'
# first exits: the temporaries of two threads then fit the caches (E4 solves 36 % faster than
# in blocks of 200,000)
_ROWS = 25_000


@dataclass
class ZeroCell:
    """One 0-cell: ``kind`` in E4/VEE/VV; ``edges`` feature-edge ids and ``vertices`` point ids
    it grazes (ordered along the line); ``line`` (point, unit direction); ``segment`` (2,3) ends
    of its maximal free segment; ``blockers`` the faces at those ends (-1: nothing, the segment
    leaves the scene); ``degenerate`` when it grazes more generators than its kind needs."""

    id: int
    kind: str
    edges: tuple
    vertices: tuple
    line: tuple
    segment: np.ndarray
    blockers: tuple
    degenerate: bool


# ---------------------------------------------------------------------------- geometry helpers
def _line_segment_closest(o, u, a, b):
    """Closest points of lines (o,u) and segments a->b: (t on line, s in [0,1]-unclipped on the
    segment, distance between the line and the segment's point at s clipped to [0,1])."""
    e = b - a
    return _closest_on(o, u, a, e, _dot(e, e))


def _line_edge_closest(G, o, u, edges):
    """:func:`_line_segment_closest` of lines (o,u) and feature edges ``edges`` of G, with each
    edge's b - a and its squared length taken from a table (the same bits, fewer gathers)."""
    tab = getattr(G, "_edge_vectors", None)
    if tab is None or tab[0] is not G.edge_a:
        d = G.edge_b - G.edge_a
        tab = G._edge_vectors = (G.edge_a, d, _dot(d, d))
    return _closest_on(o, u, G.edge_a[edges], tab[1][edges], tab[2][edges])


def _closest_on(o, u, a, e, ee):
    w = a - o
    ue = _dot(u, e)
    uw = _dot(u, w)
    ew = _dot(e, w)
    den = ee - ue * ue
    s = np.where(den > 1e-300 * np.maximum(ee, 1e-300), (ue * uw - ew) / np.where(den > 0, den, 1.0), 0.0)
    sc = np.clip(s, 0.0, 1.0)
    x = a + sc[..., None] * e
    t = _dot(x - o, u)
    dist = _norm(o + t[..., None] * u - x)
    return t, s, dist


def coincident_csr(scene):
    """The pieces of other faces that coincide with each convex piece of the scene (one plane,
    overlapping: :func:`core.polyhedron.coincident_pieces`), as CSR over pieces: (ptr (P+1,),
    pieces). Found once a scene (the 0-cells' walks and the 1-cells' each make their own
    :class:`_Faces`, and the 1-cells' face exits ask too)."""
    csr = getattr(scene, "_coincident_csr", None)
    if csr is None:
        a, r = coincident_pieces(OccluderPool.from_scene(scene), scene.epsilon)
        csr = scene._coincident_csr = (np.concatenate([[0], np.cumsum(np.bincount(a, minlength=len(scene.piece_nv)))]), r)
    return csr


class _Faces:
    """Triangles of the scene's convex pieces for embree, with float64 confirmation."""

    def __init__(self, scene):
        tris, piece = [], []
        pv, nv = scene.piece_verts, scene.piece_nv
        for k in range(1, pv.shape[1] - 1):
            ok = np.flatnonzero(nv > k + 1)
            tris.append(np.stack([pv[ok, 0], pv[ok, k], pv[ok, k + 1]], 1))
            piece.append(ok)
        self.scene = scene
        self.tri = np.concatenate(tris)
        self.tri_piece = np.concatenate(piece)
        self.oracle = RayOracle(self.tri)
        # a line crossing the shared part of two pieces that coincide meets both at one depth
        self.tie_ptr, self.tie_other = coincident_csr(scene)

    def free_between(self, o, u, t0, t1, eps, step):
        """(M,) bool: no confirmed crossing farther than ``step`` inside (t0, t1), and none left
        unresolved, walked from both ends (as the touches between two contacts are counted).
        A walk steps past a hit it cannot confirm (near an edge) by ``step`` and may miss a
        crossing that close behind it; walking both ways makes the answer the same for either
        orientation of the line."""
        sgn = np.where(t1 >= t0, 1.0, -1.0)
        a, b = t0 + sgn * step, t1 - sgn * step
        free = (b - a) * sgn <= 0
        i = np.flatnonzero(~free)
        if len(i):
            tc, _, unres = self.first_crossing(o[i], u[i], a[i], b[i], eps, step)
            free[i] = ~np.isfinite(tc) & ~unres
        i = np.flatnonzero(free & ((b - a) * sgn > 0))
        if len(i):
            tc, _, unres = self.first_crossing(o[i], u[i], b[i], a[i], eps, step)
            free[i] = ~np.isfinite(tc) & ~unres
        return free

    def first_crossing(self, o, u, t0, t1, eps, step, max_iter=48, skipped=False):
        """First confirmed face crossing of lines (o,u) with parameter in (t0, t1), walking in
        the sign of t1 - t0 (t1 may be ±inf): (t, piece, unresolved) with piece -1 where there
        is none and unresolved where the walk gave up after ``max_iter`` unconfirmed hits.
        skipped: also the t of the first hit stepped over unconfirmed (within ε of a piece's
        edge or corner) farther than ``step`` from t0, NaN for none; a line that crosses the
        surface there, through an edge it does not graze, ends on that edge (a feature of
        :func:`_touches`), which this walk does not see. The lines are split among threads
        (core.workers), and walked in blocks of ``_ROWS`` (their temporaries then fit the
        caches; each line walks on its own)."""
        def part(sl):
            blocks = [slice(a, min(a + _ROWS, sl.stop)) for a in range(sl.start, sl.stop, _ROWS)]
            out = join_columns([self._first_crossing_rows(o[r], u[r], t0[r], t1[r], eps, step, max_iter)
                                for r in blocks])
            return out if skipped else out[:3]

        return join_columns(map_rows(part, len(o), min_rows=4096))

    def _first_crossing_rows(self, o, u, t0, t1, eps, step, max_iter):
        sc = self.scene
        M = len(o)
        sgn = np.sign(np.where(np.isfinite(t1), t1 - t0, np.where(t1 > 0, 1.0, -1.0)))
        sgn = np.where(sgn == 0, 1.0, sgn)
        d = u * sgn[:, None]
        cur = t0.astype(float).copy()
        res_t = np.full(M, np.inf) * sgn
        res_p = np.full(M, -1, np.int64)
        res_skip = np.full(M, np.nan)
        active = np.ones(M, bool)
        unresolved = np.zeros(M, bool)
        for it in range(max_iter):
            idx = np.flatnonzero(active)
            if not len(idx):
                break
            orig = o[idx] + cur[idx, None] * u[idx]
            tri, th = self.oracle.first_hit(orig, d[idx])
            hit = tri >= 0
            tt = cur[idx] + sgn[idx] * np.where(hit, th, 0.0)
            beyond = ~hit | ((tt - t1[idx]) * sgn[idx] >= 0)
            active[idx[beyond]] = False
            cand = idx[~beyond]
            tt = tt[~beyond]
            if not len(cand):
                break
            pc = self.tri_piece[tri[~beyond]]
            n = sc.piece_normals[pc]
            nu = _dot(n, u[cand])
            graze = np.abs(nu) <= 1e-12
            tstar = (sc.piece_offsets[pc] - _dot(n, o[cand])) / np.where(graze, 1.0, nu)
            x = o[cand] + tstar[:, None] * u[cand]
            ahead = ~graze & ((tstar - cur[cand]) * sgn[cand] > 0)
            conf = ahead & inside_face_strictly(sc, x, pc, eps)
            if len(self.tie_other):
                pc, conf = self._tied(pc, conf, ahead, x, d[cand], eps)
            res_t[cand[conf]] = tstar[conf]
            res_p[cand[conf]] = pc[conf]
            active[cand[conf]] = False
            nxt = cand[~conf]
            first = np.isnan(res_skip[nxt]) & ((tt[~conf] - t0[nxt]) * sgn[nxt] > step)
            res_skip[nxt[first]] = tt[~conf][first]
            cur[nxt] = tt[~conf] + sgn[nxt] * step
            if it == max_iter - 1:
                unresolved[nxt] = True
        return res_t, res_p, unresolved, res_skip

    def _tied(self, pc, conf, ahead, x, d, eps):
        """Of the pieces crossed at x (M,3) walking along d: the piece hit (pc, confirmed where
        ``conf``) and the pieces that coincide with it and hold x strictly inside
        (``tie_other``), the one seen (:func:`core.polyhedron.tie_rank`'s rule, as V_P's: a
        piece seen from its front before one seen from behind, then the lower face id; its
        lights are no blockers here). A hit within ε of the edge of the piece hit but inside
        one that coincides with it is confirmed on that one, whichever ranks first (stepping
        past it would step past both; within ε of an edge either is the face).
        Returns the pieces and whether each is confirmed."""
        sc = self.scene
        k = np.flatnonzero(ahead & (self.tie_ptr[pc + 1] > self.tie_ptr[pc]))
        if not len(k):
            return pc, conf
        i, slot = expand_ranges(self.tie_ptr[pc[k]], self.tie_ptr[pc[k] + 1])
        i = k[i]
        q = self.tie_other[slot]
        ok = inside_face_strictly(sc, x[i], q, eps)
        i, q = i[ok], q[ok]
        F = int(sc.piece_face.max(initial=0)) + 1
        P = len(sc.piece_face)

        def key(p, dd):
            # (no lights here: a piece's rank, then the piece, so that the least key names it)
            front = _dot(sc.piece_normals[p], dd) < 0
            return seen_rank(front, False, sc.piece_face[p], F) * P + p

        best = np.where(conf, key(pc, d), np.iinfo(np.int64).max)
        np.minimum.at(best, i, key(q, d[i]))
        won = best < np.iinfo(np.int64).max
        pc = np.where(won, best % P, pc)
        return pc, conf | won


# ---------------------------------------------------------------------------- candidates
def _edge_wedge_ok(G: Generators, e, x):
    """(M,) bool: point x lies where a line through feature edge e towards it can graze e."""
    v = x - G.edge_a[e]
    th = np.arctan2((v * G.edge_y[e]).sum(1), (v * G.edge_x[e]).sum(1))
    psi = np.mod(th - G.edge_gap0[e], np.pi)
    return psi <= G.edge_gap[e] - np.pi + G.tau


def _edge_outside_cone(G: Generators, q, e):
    """(M,) bool, False where every line through convex point q (M,) that meets feature edge e
    (M,) runs into q's solid cone or out of the opposite one, so grazes no q (the cone test of
    ``Generators._tangent_convex``): e lies wholly inside either cone, by more than the angle
    that 4ε subtends at its nearest point to q (a line that meets e within ε, through q
    within ε). True for other points."""
    out = np.ones(len(q), bool)
    r = np.flatnonzero(G.point_convex[q] >= 0)
    if not len(r):
        return out
    q, e = q[r], e[r]
    p = G.point_pos[q]
    valid = G.sec_valid[q]
    n = G.sec_n[q] * G._convex_sign()[q][:, None, None]
    y0, y1 = G.edge_a[e] - p, G.edge_b[e] - p
    f0, f1 = np.einsum("mkj,mj->mk", n, y0), np.einsum("mkj,mj->mk", n, y1)
    d = y1 - y0
    t = np.clip(-_dot(y0, d) / np.maximum(_dot(d, d), 1e-300), 0.0, 1.0)
    dmin = _norm(y0 + t[:, None] * d)
    m = ((4 * G.eps / np.maximum(dmin, 1e-300) + 1e-12) * np.maximum(_norm(y0), _norm(y1)))[:, None]
    into = (~valid | (np.maximum(f0, f1) < -m)).all(1) | (~valid | (np.minimum(f0, f1) > m)).all(1)
    out[r] = ~into
    return out


def _edge_sees_segment(G: Generators, e, x0, x1):
    """(M,) bool, conservative: some point of segment x0->x1 lies in e's tangent wedge."""
    ex, ey = G.edge_x[e], G.edge_y[e]
    v0, v1 = x0 - G.edge_a[e], x1 - G.edge_a[e]
    c0 = np.stack([(v0 * ex).sum(1), (v0 * ey).sum(1)], 1)
    c1 = np.stack([(v1 * ex).sum(1), (v1 * ey).sum(1)], 1)
    th0 = np.arctan2(c0[:, 1], c0[:, 0])
    dth = np.arctan2(c0[:, 0] * c1[:, 1] - c0[:, 1] * c1[:, 0], (c0 * c1).sum(1))
    s = np.mod(np.where(dth >= 0, th0, th0 + dth) - G.edge_gap0[e], np.pi)
    lim = G.edge_gap[e] - np.pi + G.tau
    near = (np.linalg.norm(c0, axis=1) < 1e-12) | (np.linalg.norm(c1, axis=1) < 1e-12)
    return near | (s <= lim) | (s + np.abs(dth) >= np.pi)


def _edge_direction_ok(G: Generators, e, p0, p1, q0, q1):
    """(M,) bool, conservative: some direction from segment p0->p1 to segment q0->q1 can graze
    feature edge e. Those directions form the cone over the parallelogram q − p; its corners,
    seen across e, span an arc of line angles that must meet e's grazing arc."""
    ex, ey = G.edge_x[e], G.edge_y[e]
    # a point (p0 is p1) has two corners; the first corner's angle to itself is 0
    corners = [q0 - p0, q1 - p0] if p0 is p1 else [q0 - p0, q0 - p1, q1 - p0, q1 - p1]
    c = [np.stack([(v * ex).sum(1), (v * ey).sum(1)], 1) for v in corners]
    th0 = np.arctan2(c[0][:, 1], c[0][:, 0])
    turn = [np.arctan2(c[0][:, 0] * ck[:, 1] - c[0][:, 1] * ck[:, 0], (c[0] * ck).sum(1)) for ck in c[1:]]
    rel = np.stack([np.zeros(len(th0))] + turn, 1)
    lo, hi = rel.min(1), rel.max(1)
    tiny = np.stack([np.linalg.norm(ck, axis=1) for ck in c], 1).min(1) < 1e-12 * G.edge_len[e]
    s = np.mod(th0 + lo - G.edge_gap0[e], np.pi)
    lim = G.edge_gap[e] - np.pi + G.tau
    return tiny | (hi - lo >= np.pi - 1e-9) | (s <= lim) | (s + (hi - lo) >= np.pi)


def _rank_sets(v, below):
    """v sorted, and bit sets (np.packbits rows) by rank in that order: row r holds the members
    of rank >= r (below=False) or < r (below=True), so that {m: v[m] >= t} is row
    searchsorted(sorted, t, "left") of the first and {m: v[m] <= t} row
    searchsorted(sorted, t, "right") of the second."""
    order = np.argsort(v, kind="stable")
    rank = np.empty(len(v), np.int64)
    rank[order] = np.arange(len(v))
    r = np.arange(len(v) + 1)[:, None]
    return v[order], np.packbits(rank < r if below else rank >= r, axis=1)


class _BoxSets:
    """The boxes of generators gm (joint ids), queried as bit sets over gm (np.packbits rows):
    per axis, the boxes whose high side reaches a query's low side are a row of a rank table
    (:func:`_rank_sets`) of the high sides, those whose low side reaches its high side a row of
    one of the low sides, and the six rows are ANDed. These are the comparisons of a dense test
    of every box, so the sets are exact."""

    def __init__(self, G, gm):
        m0, m1 = G.gen_seg(gm)
        lo, hi = np.minimum(m0, m1), np.maximum(m0, m1)
        self.G = G
        self.tables = [(_rank_sets(hi[:, k], False), _rank_sets(lo[:, k], True)) for k in range(3)]

    def overlap(self, ga, gb):
        """(B, bytes) uint8 bit sets: the generators whose boxes overlap the box of generators
        ga[i] and gb[i], grown by 2ε."""
        a0, a1 = self.G.gen_seg(ga)
        b0, b1 = self.G.gen_seg(gb)
        lo = np.minimum(np.minimum(a0, a1), np.minimum(b0, b1)) - 2 * self.G.eps
        hi = np.maximum(np.maximum(a0, a1), np.maximum(b0, b1)) + 2 * self.G.eps
        out = None
        for k, ((s_hi, t_hi), (s_lo, t_lo)) in enumerate(self.tables):
            reach = t_hi.take(np.searchsorted(s_hi, lo[:, k], "left"), 0)
            if out is None:
                out = reach
            else:
                out &= reach
            out &= t_lo.take(np.searchsorted(s_lo, hi[:, k], "right"), 0)
        return out


def _set_bits(sets):
    """Rows and columns of the bits set in bit sets (B, bytes) (np.packbits rows), in the
    row-major order of np.nonzero on the unpacked array."""
    flat = sets.ravel()
    nz = np.flatnonzero(flat != 0)
    bit = np.flatnonzero(np.unpackbits(flat[nz]).view(bool))
    byte = nz[bit >> 3]
    row = byte // sets.shape[1]
    return row, (byte - row * sets.shape[1]) * 8 + (bit & 7)


def _blocks_of_rows(block, n, step, width=None):
    """The rows 0..n-1 of a boolean table, ``block(r0, b)`` giving rows r0..r0+b-1, computed
    in blocks of ``step`` rows on threads (core.workers.map_blocks)."""
    rows = map_blocks(block, n, step)
    return np.concatenate(rows) if rows else np.zeros((0, width if width is not None else n), bool)


def _edge_compat(G, E, rows=1 << 17):
    """(E,E) bool over generator edges E: each can be tangent to a line that reaches the other
    (False on the diagonal). Computed in blocks of about ``rows`` edge pairs."""
    n = len(E)
    C = np.zeros((n, n), bool)
    if n < 2:
        return C
    ea, eb = G.edge_a[E], G.edge_b[E]

    def block(r0, b):
        return _edge_sees_segment(G, np.repeat(E[r0:r0 + b], n), np.tile(ea, (b, 1)),
                                  np.tile(eb, (b, 1))).reshape(b, n)

    C[:] = _blocks_of_rows(block, n, max(1, rows // n))
    np.fill_diagonal(C, False)
    cc = G.edge_convex[E]
    same = (cc[:, None] == cc[None, :]) & (cc[:, None] >= 0)
    return C & C.T & ~same


def _tetra_planes(G, ga, gb):
    """The hull of generators ga and gb (B,) as four outward face planes (n (B,4,3), c (B,4),
    so that inside is n·x <= c) and whether it is a proper tetrahedron (B,)."""
    a0, a1 = G.gen_seg(ga)
    b0, b1 = G.gen_seg(gb)
    tet = np.stack([a0, a1, b0, b1], 1)                       # (B,4,3)
    vol = np.einsum("ij,ij->i", _cross(a1 - a0, b0 - a0), b1 - a0)
    ref = np.linalg.norm(a1 - a0, axis=1) * np.linalg.norm(b1 - b0, axis=1) * \
        np.linalg.norm(0.5 * (a0 + a1 - b0 - b1), axis=1)
    solid = np.abs(vol) > 1e-9 * np.maximum(ref, 1e-300)
    N = np.zeros((len(a0), 4, 3))
    Cc = np.zeros((len(a0), 4))
    for i in range(4):
        o = [k for k in range(4) if k != i]
        n = _cross(tet[:, o[1]] - tet[:, o[0]], tet[:, o[2]] - tet[:, o[0]])
        n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        # orient outward: the opposite vertex is inside
        sgn = np.sign(np.einsum("ij,ij->i", n, tet[:, i] - tet[:, o[0]]))
        n = -n * np.where(sgn == 0, 1.0, sgn)[:, None]
        N[:, i], Cc[:, i] = n, np.einsum("ij,ij->i", n, tet[:, o[0]])
    return N, Cc, solid


def _within_faces(planes, rows, x0, x1, eps):
    """Positions r (ascending) of segments x0[:, r]->x1[:, r] ((3, R) coordinates; x1 None: the
    points x0[:, r]) not beyond one face plane of the proper tetrahedron rows[r] of ``planes``
    (:func:`_tetra_planes`) by more than eps at both ends: the others :func:`_meets_hull` rejects
    when eps exceeds its 2ε by the rounding of the products. Face by face, on the rows left."""
    N, Cc, solid = planes
    NT, CT = N.transpose(1, 2, 0).copy(), Cc.T + eps                  # (4, 3, B), (4, B)
    CT[:, ~solid] = np.inf                                           # flat hulls reject nothing
    pos = np.arange(len(rows))
    for k in range(4):
        n, c = NT[k].take(rows, 1), CT[k].take(rows)
        stay = np.einsum("ij,ij->j", n, x0) <= c
        if x1 is not None:
            stay |= np.einsum("ij,ij->j", n, x1) <= c
        s = np.flatnonzero(stay)
        pos, rows, x0 = pos.take(s), rows.take(s), x0.take(s, 1)
        if x1 is not None:
            x1 = x1.take(s, 1)
    return pos


def _meets_hull(G, ga, gb, gm, planes=None, rows=None):
    """Conservative: generator gm (joint ids) can meet the convex hull of generators ga and gb
    (a generator is a segment; a point is a zero-length one). The hull is a tetrahedron, a
    triangle or a segment; the segment gm is clipped against the tetrahedron's face planes
    (Cyrus–Beck), against the triangle's plane and sides, or kept when the hull is flat.
    planes, rows: :func:`_tetra_planes` of the pairs computed once, and the pair of each gm."""
    ga, gb = np.asarray(ga), np.asarray(gb)
    m0, m1 = G.gen_seg(gm)
    eps = 2.0 * G.eps
    if planes is None:
        a0, a1 = G.gen_seg(ga)
        if np.all(np.linalg.norm(a1 - a0, axis=1) <= 1e-300):
            b0, b1 = G.gen_seg(gb)               # every hull is a triangle (point, segment)
            return _segment_meets_triangle(a0, b0, b1, m0, m1, eps)
        N, Cc, solid = _tetra_planes(G, ga, gb)
    else:
        N, Cc, solid = planes[0][rows], planes[1][rows], planes[2][rows]
    f0 = np.einsum("ikj,ij->ik", N, m0) - Cc - eps                # (M,4)
    f1 = np.einsum("ikj,ij->ik", N, m1) - Cc - eps
    out = ((f0 > 0) & (f1 > 0)).any(1)
    cross = (f0 > 0) != (f1 > 0)
    s = np.where(cross, f0 / np.where(cross, f0 - f1, 1.0), 0.0)
    lo = np.where(cross & (f0 > 0), s, 0.0).max(1)
    hi = np.where(cross & (f1 > 0), s, 1.0).min(1)
    keep = ~solid | (~out & (lo <= hi + 1e-12))
    # a point generator as one side of the hull: the hull is the triangle (point, segment)
    i = np.flatnonzero(~solid)
    a0, a1 = G.gen_seg(ga[i])
    tri = np.linalg.norm(a1 - a0, axis=1) <= 1e-300
    if tri.any():
        i, a0 = i[tri], a0[tri]
        b0, b1 = G.gen_seg(gb[i])
        keep[i] &= _segment_meets_triangle(a0, b0, b1, m0[i], m1[i], eps)
    return keep


def _segment_meets_triangle(p, q0, q1, m0, m1, eps):
    """Conservative ε-test that segment m0->m1 meets triangle (p, q0, q1) (…,3)."""
    n = _cross(q0 - p, q1 - p)
    nn = np.linalg.norm(n, axis=1)
    ok = nn > 1e-300
    n = n / np.where(ok, nn, 1.0)[:, None]
    f0 = np.einsum("ij,ij->i", n, m0 - p)
    f1 = np.einsum("ij,ij->i", n, m1 - p)
    apart = ((f0 > eps) & (f1 > eps)) | ((f0 < -eps) & (f1 < -eps))
    coplanar = (np.abs(f0) <= eps) & (np.abs(f1) <= eps)
    den = f0 - f1
    s = np.clip(np.where(np.abs(den) > 1e-300, f0 / np.where(np.abs(den) > 1e-300, den, 1.0), 0.5), 0, 1)
    x = m0 + s[:, None] * (m1 - m0)
    inside = np.ones(len(p), bool)
    for a, b in ((p, q0), (q0, q1), (q1, p)):
        side = np.einsum("ij,ij->i", _cross(b - a, x - a), n)
        inside &= side >= -eps * np.maximum(np.linalg.norm(b - a, axis=1), 1e-300)
    return ~ok | coplanar | (~apart & inside)


def _may_meet_triangles(u0, u1, d, C, eps, slack, tile=256):
    """Index pairs (i, j), row-major, among those with C[i, j], of segment i and triangle j that
    :func:`_segment_meets_triangle` (p, q0, q1, m0, m1, eps) can keep, for M segments that are
    also the far sides of M triangles with the shared corner p: u0, u1 (M,3) their ends relative
    to p (m0 - p, m1 - p, and q0 - p, q1 - p as the test forms them), d (M,3) m0 - m1 formed
    from the coordinates. First, dense in tiles of rows, by the triangle's plane: the segment is
    not beyond eps on one side of it (with the ends' distances f0, f1: |f0 + f1| - |f0 - f1| <=
    2 eps). Then, on the pairs left, by the sides: the segment lies within eps of the plane, or
    no side (a, b) has the segment beyond eps outside it (the test keeps a point x of the
    segment when every side has (n × (b - a))·(x - a) >= -eps |b - a|, linear in x; b - a is
    formed as the test forms it). A degenerate triangle, which the test keeps, passes both: its
    normal, formed as the test forms it, is all but zero. slack (a length) absorbs the rounding
    of the products."""
    m = len(u0)
    n = _cross(u0, u1)
    nn = np.linalg.norm(n, axis=1)
    n = n / np.where(nn > 1e-300, nn, 1.0)[:, None]
    nT, S = n.T.copy(), u0 + u1
    lim = 2 * (eps + slack)
    A, B = np.empty((tile, m)), np.empty((tile, m))
    ii, jj = [], []
    for r in range(0, m, tile):
        a = np.einsum("ik,kj->ij", S[r:r + tile], nT, out=A[:min(tile, m - r)])
        b = np.einsum("ik,kj->ij", d[r:r + tile], nT, out=B[:len(a)])
        np.abs(a, out=a)
        a -= np.abs(b, out=b)
        keep = a <= lim
        keep &= C[r:r + tile]
        f = np.flatnonzero(keep)
        row = f // m
        ii.append(r + row)
        jj.append(f - row * m)
    i, j = np.concatenate(ii), np.concatenate(jj)
    e = eps + slack
    x0, x1 = u0.T.take(i, 1), u1.T.take(i, 1)
    nj = nT.take(j, 1)
    keep = (np.abs(np.einsum("ij,ij->j", nj, x0)) <= e) & (np.abs(np.einsum("ij,ij->j", nj, x1)) <= e)
    inside = np.ones(len(i), bool)
    zero = np.zeros_like(u0)
    for a, ba in ((zero, u0), (u0, -d), (u1, -u1)):                  # sides (p, q0), (q0, q1), (q1, p)
        w = _cross(n, ba) / np.maximum(np.linalg.norm(ba, axis=1), 1e-300)[:, None]
        c = (np.einsum("ij,ij->i", w, a) - e).take(j)
        w = w.T.take(j, 1)
        inside &= (np.einsum("ij,ij->j", w, x0) >= c) | (np.einsum("ij,ij->j", w, x1) >= c)
    keep |= inside
    return i[keep], j[keep]


def _group_pairs(group, member, n_groups):
    """All pairs (i < j) of members within each group: (group, m_i, m_j), vectorized. ``group``
    must be sorted."""
    starts = np.searchsorted(group, np.arange(n_groups + 1))
    size = np.diff(starts)
    pos = np.arange(len(group)) - starts[group]
    later = size[group] - pos - 1                      # partners after each member
    first, second = expand_ranges(np.arange(len(group)) + 1, np.arange(len(group)) + 1 + later)
    return group[first], member[first], member[second]


def _candidates_reference(G, E, Qg):
    """Every generator set: E4 quadruples, VEE (point, edge pair), VV pairs (point ids)."""
    from itertools import combinations
    e4 = np.array(list(combinations(range(len(E)), 4)), np.int64).reshape(-1, 4)
    e4 = E[e4] if len(e4) else e4
    ep = np.array(list(combinations(range(len(E)), 2)), np.int64).reshape(-1, 2)
    vee = np.array([(q, E[a], E[b]) for q in Qg for a, b in ep], np.int64).reshape(-1, 3)
    vv = np.array(list(combinations(Qg.tolist(), 2)), np.int64).reshape(-1, 2)
    return e4, vee, vv, None


def _candidates_pruned(G, E, Qg, progress=None):
    """Generator sets that pass the tangent-wedge and hull tests, with the two generators
    assumed outermost along the line (checked after solving, so that each set is kept once).
    For each compatible pair of edges, the inner generators whose boxes meet the pair's and that
    are compatible with both (edges) or lie in both tangent wedges (points) are bit sets
    (:class:`_BoxSets`), and those beyond a face plane of the pair's tetrahedron go
    (:func:`_within_faces`); for each point, the (inner, outer) pairs of the edges it sees
    (in whose tangent wedges it lies, and not wholly inside its solid cone or the opposite one:
    :func:`_edge_outside_cone`) come from :func:`_may_meet_triangles`. The hull test runs on
    the rows left, the direction tests last."""
    nE = len(E)
    C = _edge_compat(G, E)
    e4_rows = []
    vee_rows, vee_out, inner_rows = [], [], []
    off = G.n_edges
    ea, eb, P = G.edge_a[E], G.edge_b[E], G.point_pos[Qg]
    # far above the rounding of the products (a few ulps of the coordinates), far below ε: it
    # only loosens the culls, so they never drop a row the tests would keep
    slack = 1e-10 * max(np.abs(ea).max(initial=0.0), np.abs(eb).max(initial=0.0),
                        np.abs(P).max(initial=0.0))
    eaT, ebT, PT = ea.T.copy(), eb.T.copy(), P.T.copy()
    # sees[q, e]: point Qg[q] lies in edge E[e]'s tangent wedge, and e is not wholly inside
    # the solid cone of q or the opposite one
    def wedge_rows(q0, b):
        ee, qq = np.tile(E, b), np.repeat(Qg[q0:q0 + b], nE)
        return (_edge_wedge_ok(G, ee, G.point_pos[qq]) & _edge_outside_cone(G, qq, ee)).reshape(b, nE)

    sees = _blocks_of_rows(wedge_rows, len(Qg), max(1, (1 << 17) // max(nE, 1)), nE)
    # for each compatible pair (a, d): E4 with inner edges in their hull, compatible with both;
    # VEE with a point inside their hull, not on the convex component of either
    ia, id_ = np.nonzero(np.triu(C, 1))
    if len(ia):
        Cb, edge_boxes = np.packbits(C, axis=1), _BoxSets(G, E)
    if len(ia) and len(Qg):
        point_boxes, seen = _BoxSets(G, off + Qg), np.packbits(sees.T, axis=1)
        pc, ec = G.point_convex[Qg], G.edge_convex[E]
        cv = np.unique(np.append(pc, -1))                      # cv[0] = -1: no component
        on = np.packbits(pc[None, :] == cv[:, None], axis=1)   # the points on component cv[t]
        on[0] = 0
        t = np.minimum(np.searchsorted(cv, ec), len(cv) - 1)
        erow = np.where(cv.take(t) == ec, t, 0)                # the edge's row of ``on``

    def pair_block(k0):
        a, d = ia[k0:k0 + 4096], id_[k0:k0 + 4096]
        planes = _tetra_planes(G, E[a], E[d])
        inner = edge_boxes.overlap(E[a], E[d])
        inner &= Cb.take(a, 0)
        inner &= Cb.take(d, 0)
        pa, pm = _set_bits(inner)                                  # row-major: pa is sorted
        keep = _within_faces(planes, pa, eaT.take(pm, 1), ebT.take(pm, 1), 2 * G.eps + slack)
        pa, pm = pa[keep], pm[keep]
        keep = _meets_hull(G, E[a[pa]], E[d[pa]], E[pm], planes=planes, rows=pa)
        pa, pm = pa[keep], pm[keep]
        A, D = a[pa], d[pa]
        keep = _edge_direction_ok(G, E[pm], ea.take(A, 0), eb.take(A, 0), ea.take(D, 0), eb.take(D, 0))
        pa, pm = pa[keep], pm[keep]
        # pairs of inner edges (b < c) of the same (a, d), compatible with each other
        r, b, c = _group_pairs(pa, pm, len(a))
        ok = C[b, c]
        e4 = E[np.stack([a[r[ok]], b[ok], c[ok], d[r[ok]]], 1)] if ok.any() else None
        inner_vee = None
        if len(Qg):
            ok = point_boxes.overlap(E[a], E[d])
            ok &= ~(on.take(erow.take(a), 0) | on.take(erow.take(d), 0))
            ok &= seen.take(a, 0)
            ok &= seen.take(d, 0)
            pa, pq = _set_bits(ok)
            keep = _within_faces(planes, pa, PT.take(pq, 1), None, 2 * G.eps + slack)
            pa, pq = pa[keep], pq[keep]
            keep = _meets_hull(G, E[a[pa]], E[d[pa]], off + Qg[pq], planes=planes, rows=pa)
            pa, pq = pa[keep], pq[keep]
            if len(pa):
                inner_vee = np.stack([Qg[pq], E[a[pa]], E[d[pa]]], 1)
        return e4, inner_vee

    for e4, inner_vee in map_items(pair_block, list(range(0, len(ia), 4096)),
                                   done=lambda f: progress and progress(0.5 * f)):
        if e4 is not None:
            e4_rows.append(e4)
        if inner_vee is not None:
            inner_rows.append(inner_vee)

    # VEE with the point outermost: (q, e) compatible, inner edge in their hull (a triangle)
    def point_rows(n_q):
        q = Qg[n_q]
        p = G.point_pos[q]
        see = sees[n_q]
        if G.point_convex[q] >= 0:
            see = see & (G.edge_convex[E] != G.point_convex[q])
        es = np.flatnonzero(see)
        if len(es) < 2:
            return None
        # inner edge i, outer edge j
        i, j = _may_meet_triangles(ea[es] - p, eb[es] - p, ea[es] - eb[es],
                                   C.take(es, 0).take(es, 1), 2 * G.eps, slack)
        i, j = es[i], es[j]
        pq_ = np.repeat(p[None], len(i), 0)
        # the hull of a point and a segment is a triangle (_meets_hull)
        keep = _segment_meets_triangle(pq_, ea.take(j, 0), eb.take(j, 0), ea.take(i, 0),
                                       eb.take(i, 0), 2.0 * G.eps)
        i, j, pq_ = i[keep], j[keep], pq_[keep]
        keep = _edge_direction_ok(G, E[i], pq_, pq_, ea.take(j, 0), eb.take(j, 0))
        i, j = i[keep], j[keep]
        return np.stack([np.full(len(i), q), E[i], E[j]], 1) if len(i) else None

    if len(Qg) and nE:
        for rows_ in map_items(point_rows, list(range(len(Qg))),
                               done=lambda f: progress and progress(0.5 + 0.5 * f)):
            if rows_ is not None:
                vee_rows.append(rows_)
                vee_out.append(np.full(len(rows_), 2))    # outer: point and the edge in slot 2
    vee_rows += inner_rows
    vee_out += [np.full(len(x), 12) for x in inner_rows]    # outer: the two edges
    e4 = np.concatenate(e4_rows) if e4_rows else np.zeros((0, 4), np.int64)
    vee = np.concatenate(vee_rows) if vee_rows else np.zeros((0, 3), np.int64)
    vout = np.concatenate(vee_out) if vee_out else np.zeros(0, np.int64)
    vv = np.array(np.triu_indices(len(Qg), 1)).T
    vv = Qg[vv] if len(vv) else np.zeros((0, 2), np.int64)
    if len(vv):
        c0, c1 = G.point_convex[vv[:, 0]], G.point_convex[vv[:, 1]]
        vv = vv[(c0 < 0) | (c0 != c1)]
    return e4, vee, vv, vout


# ---------------------------------------------------------------------------- solving
def _cross3(x, y):
    return (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])


def _dot3(x, y):
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


def _sub3(x, y):
    return (x[0] - y[0], x[1] - y[1], x[2] - y[2])


# bound on the relative error of the prefilter's chains of products (each a few roundings of
# 1.1e-16 of the magnitudes it carries), with a margin of about a hundred
_PRODUCT_ERROR = 1e-13
# a discriminant down to this fraction below zero (of the terms it is the difference of) may
# still be solved as a double root by lines_through_four_batch
_DOUBLE_ROOT_BAND = 1e-6


def _e4_may_meet(G, e4, tol):
    """(N,) bool, conservative: quadruple e4 (N,4) of feature edges (a, b, c, d) may have a
    transversal line that passes within ``tol`` of all four segments. False only where no
    transversal does, beyond the rounding, so the quadruples it drops are ones
    :func:`_solve_e4` would solve for lines that the meet test then rejects (with tol = 2ε, a
    root this trusts moves the line by at most ε/2, which leaves ε/2 for the solver's own
    error, far below it away from a double root).

    The lines through a(s) = a0 + s (a1 - a0) and d(t) = d0 + t (d1 - d0) that meet the line of
    b satisfy a bilinear equation α + β s + γ t + δ s t = 0 (the triple product of d(t) - a(s),
    a(s) - b0 and b1 - b0); with c's, eliminating t leaves a quadratic in s. Each of its real
    roots gives one transversal, through a(s) and d(t). It misses a segment when the segment's
    ends are on one side of it (for a and d: s or t outside [0, 1]) and both farther than tol.
    A quadruple is kept, to be solved as before, wherever this is in doubt: a discriminant
    within the rounding of zero (a double root, or a degenerate quadruple) or a little below
    it (``_DOUBLE_ROOT_BAND``: a complex pair the solver may take for a double root), or a
    root whose error bound (from magnitude bounds of every coefficient, the coordinates'
    own rounding included) moves the line by more than tol / 4 over the four segments'
    extent."""
    AT, DT = G.edge_a.T, (G.edge_b - G.edge_a).T
    P0 = [tuple(AT[c].take(e4[:, k]) for c in range(3)) for k in range(4)]
    Ev = [tuple(DT[c].take(e4[:, k]) for c in range(3)) for k in range(4)]
    Ln = [np.sqrt(_dot3(e, e)) for e in Ev]
    a0, ea, d0, ed = P0[0], Ev[0], P0[3], Ev[3]
    w = _sub3(d0, a0)
    nw = np.sqrt(_dot3(w, w))
    ext = np.maximum(nw + Ln[3], Ln[0])          # every segment end lies within ext of a0
    # the differences of coordinates (w, p, the edge vectors) carry an absolute error of a few
    # ulps of the coordinates, however short they are: the magnitude bounds take their norms
    # plus kappa, which that error stays below U times (so a small detail far from the origin,
    # whose differences lose digits, is bounded as such)
    X = max(float(np.abs(G.edge_a).max(initial=0.0)), float(np.abs(G.edge_b).max(initial=0.0)))
    kappa = 8 * np.finfo(float).eps * X / _PRODUCT_ERROR
    mw, mL = nw + kappa, [x + kappa for x in Ln]
    co, mag = [], []
    for k in (1, 2):
        p, ek = _sub3(a0, P0[k]), Ev[k]
        npk = np.sqrt(_dot3(p, p))
        ext = np.maximum(ext, npk + Ln[k])
        mp = npk + kappa
        pxk, axk = _cross3(p, ek), _cross3(ea, ek)
        co.append((_dot3(w, pxk), _dot3(w, axk) - _dot3(ea, pxk), _dot3(ed, pxk), _dot3(ed, axk)))
        mag.append((mw * mp * mL[k], (mw + mp) * mL[0] * mL[k], mL[3] * mp * mL[k], mL[3] * mL[0] * mL[k]))
    (ab, bb, gb, db), (ac, bc, gc, dc) = co              # α, β, γ, δ of b and of c
    (mab, mbb, mgb, mdb), (mac, mbc, mgc, mdc) = mag     # and bounds on their magnitudes
    A2 = bc * db - bb * dc
    A1 = ac * db + bc * gb - ab * dc - bb * gc
    A0 = ac * gb - ab * gc
    M2 = mbc * mdb + mbb * mdc
    M1 = mac * mdb + mbc * mgb + mab * mdc + mbb * mgc
    M0 = mac * mgb + mab * mgc
    U = _PRODUCT_ERROR
    disc = A1 * A1 - 4 * A2 * A0
    dm = U * (M1 * M1 + 4 * M2 * M0)
    real = disc > dm                                     # two separate real roots
    # in doubt: within the rounding of zero, or a complex pair so near the real line that the
    # solver takes it for a double root (it accepts a discriminant down to -1e-10 of its own
    # terms, in its own basis of the pencil; here that came to -1.9e-8 at most on near-tangent
    # quadruples, and the band kept is 50 times wider)
    keep = ~real & (disc >= -np.maximum(dm, _DOUBLE_ROOT_BAND * (A1 * A1 + 4 * np.abs(A2 * A0))))
    sq = np.sqrt(np.maximum(disc, 0.0))
    r = -0.5 * (A1 + np.copysign(sq, A1))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for s in (r / A2, A0 / r):
            den_b, den_c = gb + db * s, gc + dc * s
            useb = np.abs(den_b) >= np.abs(den_c)
            den = np.where(useb, den_b, den_c)
            t = -np.where(useb, ab + bb * s, ac + bc * s) / den
            sa = np.abs(s)
            ds = U * (M2 * s * s + M1 * sa + M0) / sq                      # the root's error
            mnum = np.where(useb, mab + mbb * sa, mac + mbc * sa)
            mden = np.where(useb, mgb + mdb * sa, mgc + mdc * sa)
            slope = np.where(useb, np.abs(bb) + np.abs(t * db), np.abs(bc) + np.abs(t * dc))
            dt = (U * (mnum + np.abs(t) * mden) + ds * slope) / np.abs(den)
            P = tuple(a0[c] + s * ea[c] for c in range(3))
            v = tuple(d0[c] + t * ed[c] - P[c] for c in range(3))
            vn = np.sqrt(_dot3(v, v))
            err = (Ln[0] * ds + Ln[3] * dt) * (1.0 + (ext + sa * Ln[0]) / vn)
            sure = real & (err <= 0.25 * tol)                # (False where err is nan)
            keep |= real & ~sure
            v = tuple(x / np.where(sure, vn, 1.0) for x in v)
            ok = sure
            for k in range(4):
                q0 = _sub3(P0[k], P)
                q1 = tuple(q0[c] + Ev[k][c] for c in range(3))
                c0, c1 = _cross3(v, q0), _cross3(v, q1)           # |v × q| is q's distance
                near = np.minimum(_dot3(c0, c0), _dot3(c1, c1)) <= tol * tol
                if k == 0:
                    across = (s >= 0) & (s <= 1)
                elif k == 3:
                    across = (t >= 0) & (t <= 1)
                else:                       # the ends on either side of the line, in their plane
                    across = _dot3(c0, c1) <= 0
                ok = ok & (across | near)
            keep |= ok
    return keep


def _solve_e4(G, e4):
    L = plucker(G.edge_a[e4], G.edge_b[e4])                   # (N,4,6)
    X, ok, deg = lines_through_four_batch(L)
    rows, slot = np.nonzero(ok)
    Xs = X[rows, slot]
    d, m = Xs[:, :3], Xs[:, 3:]
    o = _cross(d, m)
    return rows, o, d, int(deg.sum())


def _solve_vee(G, vee):
    q = G.point_pos[vee[:, 0]]
    a1, b1 = G.edge_a[vee[:, 1]], G.edge_b[vee[:, 1]]
    a2, b2 = G.edge_a[vee[:, 2]], G.edge_b[vee[:, 2]]
    m = _cross(a1 - q, b1 - q)
    den = (m * (b2 - a2)).sum(1)
    mn = np.linalg.norm(m, axis=1) * np.linalg.norm(b2 - a2, axis=1)
    ok = (np.abs(den) > 1e-12 * np.maximum(mn, 1e-300)) & (np.linalg.norm(m, axis=1) > 0)
    s = np.where(ok, (m * (q - a2)).sum(1) / np.where(ok, den, 1.0), 0.0)
    x = a2 + s[:, None] * (b2 - a2)
    d = x - q
    ok &= np.linalg.norm(d, axis=1) > 0
    rows = np.flatnonzero(ok)
    return rows, q[rows], _unit(d[rows])


# ---------------------------------------------------------------------------- the skeleton
@dataclass
class VisibilitySkeleton:
    """The visibility skeleton of a scene (§4): its 0-cells and 1-cells, as arrays.

    ``kind`` (N,) index into KINDS; ``generators`` list of (N,) int arrays in the joint id space
    (feature edge e, or ``n_feature_edges + point``), ordered along the line; ``line_point``,
    ``line_dir`` (N,3); ``segment`` (N,2,3); ``blockers`` (N,2) faces, -1 for none;
    ``degenerate`` (N,) bool (a CORNER 0-cell's up blocker may be ``OWN`` = -4, the vertex's own
    solid). ``feature_edge_halfedges`` and ``point_vertices`` map generators
    back to the mesh (``VisibilitySkeleton.cells_of_edge`` / ``cells_of_vertex``);
    ``feature_edge_ends`` (E,2,3) and ``point_pos`` (Q,3) are their positions.

    1-cells (C of them): ``one_kind`` 0 = VE, 1 = EEE; ``one_support`` (C,3) joint ids (VE:
    point, edge, -1); ``one_s`` (C,2) the family parameter at the two ends, along the VE edge or
    the first EEE edge; ``one_ends`` (C,2) the 0-cells there; ``one_orientation`` (C,2) the EEE
    signs sgn(de2/de1), sgn(de3/de1); ``one_blockers`` (C,2) the faces behind and beyond
    (constant along each 1-cell). :meth:`ve_half_cell` gives a VE cell as the paper's half-cell.

    ``one_kind`` 2 = VE_V: the VE cells of the vertices' V-cells that are not grazing VE 1-cells
    (segments ending on v or on e, the self-occlusion case, ...; :meth:`add_vertex_cells`). For
    them ``one_vertex`` is the mesh vertex, ``one_edge`` the V-cell piece's label (a mesh
    half-edge, or HORIZON / INTERSECTION of core.polyhedron), ``one_points`` (C,3,3) the vertex
    and the piece's start and end on its down blocker, ``one_piece`` its index in the vertex's
    ``vertex_polyhedron(scene, v, include_lights=False).halfcells`` and ``one_sub`` which part of
    it (a piece is cut where the piece across its edge has a corner), ``one_reason`` the index
    into ``core.vertex_one_cells.REASONS``; ``one_support`` is (v's point or -1, e's feature edge
    or -1, -1), ``one_s`` (0, 1): s runs along the piece from its start to its end (the lines
    from v through its points), ``one_blockers`` (up, down) with ``OWN`` = -4 for v's own solid,
    ``one_opp_blockers`` / ``one_opp_edge`` the blockers and label of its opposite half-cell
    (the same segments bounding the V-cell across e; -1 where no V-cell of v has it).
    These columns are -1 (NaN) on the other 1-cells. ``cell_vertices`` lists the mesh vertices
    whose VE_V cells have been added (one of each set of duplicates merged into one point)."""

    kind: np.ndarray
    generators: list
    line_point: np.ndarray
    line_dir: np.ndarray
    segment: np.ndarray
    blockers: np.ndarray
    degenerate: np.ndarray
    n_feature_edges: int
    feature_edge_halfedges: list
    point_vertices: list
    epsilon: float
    report: dict = field(default_factory=dict)
    _generators: object = field(default=None, repr=False, compare=False)
    one_kind: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    one_support: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int64))
    one_s: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    one_ends: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    one_orientation: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    one_blockers: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    feature_edge_ends: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    point_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    one_vertex: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    one_edge: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    one_piece: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    one_sub: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    one_reason: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    one_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    one_opp_blockers: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    one_opp_edge: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    cell_vertices: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    # ---------------------------------------------------------------- counts and lookups
    @property
    def n_zero_cells(self) -> int:
        return len(self.kind)

    def counts(self) -> dict:
        """Number of cells by kind: 0-cells E4, VEE, VV (and how many of them are degenerate),
        the boundary 0-cells FACE, END, CROSS and NEAR, the BLOCK cuts of 1-cells, the CORNER
        0-cells of the vertices' V-cells, and the 1-cells VE, EEE and VE_V."""
        out = {k: int((self.kind == i).sum()) for i, k in enumerate(KINDS)}
        out["degenerate"] = int(self.degenerate.sum())
        out["VE"] = int((self.one_kind == 0).sum())
        out["EEE"] = int((self.one_kind == 1).sum())
        out["VE_V"] = int((self.one_kind == 2).sum())
        return out

    @property
    def n_one_cells(self) -> int:
        return len(self.one_kind)

    def one_cells_of(self, i: int) -> np.ndarray:
        """The 1-cells that end at 0-cell i."""
        return np.flatnonzero((self.one_ends == i).any(1))

    def one_cell_lines(self, c, s):
        """Lines (points (M,3), unit directions (M,3)) of 1-cell c at family parameters s (M,):
        s runs along the cell's edge (VE: its edge; EEE: its first edge), within one_s[c]; for
        VE_V along its piece (0 at the start, 1 at the end), the lines from its vertex through
        the piece's points."""
        from .one_cells import family_lines
        s = np.atleast_1d(np.asarray(s, float))
        if self.one_kind[c] == 2:
            from .vertex_one_cells import vertex_cell_lines
            return vertex_cell_lines(self, int(c), s)
        sup = np.repeat(self.one_support[c][None], len(s), 0)
        o, u, _ = family_lines(self._geometry(), int(self.one_kind[c]), sup, s)
        return o, u

    def _geometry(self):
        """The generators' positions, as far as the 1-cell families need them."""
        if self._generators is not None:
            return self._generators
        if len(self.feature_edge_ends) != self.n_feature_edges:
            raise VisibilityError("this skeleton was saved without its generators' positions "
                                  "(format 1): build it again")
        from types import SimpleNamespace
        return SimpleNamespace(n_edges=self.n_feature_edges, n_points=len(self.point_pos),
                               edge_a=self.feature_edge_ends[:, 0], edge_b=self.feature_edge_ends[:, 1],
                               point_pos=self.point_pos)

    def ve_half_cell(self, scene, c: int, opp: bool = False):
        """VE 1-cell c as the paper's half-cell (§4.1, eq. 2): ``(upface, v, e, downface, start,
        end)`` with e the mesh half-edge of the cell's edge whose face (``e.left``, the
        downface) faces v, start/end where the cell begins and ends on e, in e's direction, and
        upface the blocker behind v. ``opp=True`` makes its opposite on the fly (eq. 3): e.opp
        (-1 on an open mesh's border), the blocker beyond e as downface, start and end swapped.
        Returns a :class:`core.polyhedron.VEHalfCell` whose ``id`` is c. ``scene`` is the scene
        the skeleton was built from. The VE cells that graze no (point, edge) pair (the
        self-occlusion case ``down = v``, non-silhouette edges) are VE_V cells, once
        :meth:`add_vertex_cells` has run; for them ``opp=True`` gives the piece of the same
        segments across e (:class:`VisibilityError` where no V-cell of the vertex has one). A cell on the
        crease inside a non-planar face (an edge of its triangles, not of the mesh) has no
        half-cell: :class:`VisibilityError`."""
        from .polyhedron import VEHalfCell
        if 0 <= c < self.n_one_cells and self.one_kind[c] == 2:
            # a VE_V cell is its vertex's half-cell as it was found; its opposite is the piece
            # of the same segments on the V-cell across e (eq. 3: e.opp, the other down blocker,
            # start and end swapped)
            v, a, b = (np.array(x) for x in self.one_points[c])
            up, down = (int(x) for x in self.one_blockers[c])
            e = int(self.one_edge[c])
            m = scene.mesh

            def turns_with(edge, x, y):
                # V_P's rule: the piece turns around v the same way as its edge (not a mesh
                # edge: True)
                if not 0 <= edge < len(m):
                    return True
                me = np.cross(scene.vertices[m.start[edge]] - v, scene.vertices[m.end[edge]] - v)
                return bool(me @ np.cross(x - v, y - v) >= 0)

            fwd = turns_with(e, a, b)
            if opp:
                ou, od = (int(x) for x in self.one_opp_blockers[c])
                if ou == od == -1:
                    raise VisibilityError(f"VE_V cell {c} has no opposite half-cell: no V-cell of its vertex "
                                          "is bounded by its segments across its edge")
                eo = int(self.one_opp_edge[c])
                return VEHalfCell(upface=ou, v=v, e=eo, downface=od, start=b.copy(), end=a.copy(),
                                  forward=turns_with(eo, b, a), id=int(c))
            return VEHalfCell(upface=up, v=v, e=e, downface=down, start=a.copy(), end=b.copy(), forward=fwd,
                              id=int(c))
        if not 0 <= c < self.n_one_cells or self.one_kind[c] != 0:
            raise VisibilityError(f"1-cell {c} is not a VE cell")
        geo = self._geometry()
        E = self.n_feature_edges
        q, e = int(self.one_support[c, 0]) - E, int(self.one_support[c, 1])
        v = np.asarray(geo.point_pos[q], float)
        a, b = geo.edge_a[e], geo.edge_b[e]
        s0, s1 = self.one_s[c]
        xm = a + 0.5 * (s0 + s1) * (b - a)
        mesh = scene.mesh
        hs = np.asarray(self.feature_edge_halfedges[e], np.int64)
        if not len(hs):
            raise VisibilityError(f"VE cell {c} is on feature edge {e}, the crease between two triangles "
                                  "of a non-planar face, which is no edge of the mesh: it has no half-cell")
        st, en = scene.vertices[mesh.start[hs]], scene.vertices[mesh.end[hs]]
        # the half-edges whose segment holds the cell's middle contact, and of those the one
        # whose face has v in front of it
        d = en - st
        tt = ((xm - st) * d).sum(1) / (d * d).sum(1)
        near = np.abs(tt - np.clip(tt, 0, 1)) * np.linalg.norm(d, axis=1) <= 10 * self.epsilon
        hs, st, en = hs[near], st[near], en[near]
        f = mesh.left[hs]
        front = (scene.face_normals[f] * v).sum(1) - scene.face_offsets[f]
        k = int(np.argmax(front))
        h = int(hs[k])
        fwd = bool(((en[k] - st[k]) * (b - a)).sum() > 0)
        p0, p1 = a + s0 * (b - a), a + s1 * (b - a)
        start, end = (p0, p1) if fwd else (p1, p0)
        up, down = (int(x) for x in self.one_blockers[c])
        if not opp:
            return VEHalfCell(upface=up, v=v, e=h, downface=int(mesh.left[h]), start=start.copy(),
                              end=end.copy(), forward=True, id=int(c))
        return VEHalfCell(upface=up, v=v, e=int(mesh.opp[h]), downface=down, start=end.copy(),
                          end=start.copy(), forward=True, id=int(c))

    def zero_cell(self, i: int) -> ZeroCell:
        g = self.generators[i]
        E = self.n_feature_edges
        return ZeroCell(int(i), KINDS[int(self.kind[i])], tuple(int(x) for x in g if x < E),
                        tuple(int(x) - E for x in g if x >= E),
                        (self.line_point[i].copy(), self.line_dir[i].copy()),
                        self.segment[i].copy(), tuple(int(b) for b in self.blockers[i]),
                        bool(self.degenerate[i]))

    @property
    def zero_cells(self) -> list:
        return [self.zero_cell(i) for i in range(self.n_zero_cells)]

    def _gen_index(self):
        if getattr(self, "_gi", None) is None:
            rows = np.repeat(np.arange(len(self.generators)), [len(g) for g in self.generators])
            gens = np.concatenate(self.generators) if self.generators else np.zeros(0, np.int64)
            self._gi = (gens, rows)
        return self._gi

    def cells_with_generator(self, g: int) -> np.ndarray:
        gens, rows = self._gen_index()
        return np.unique(rows[gens == g])

    def cells_of_vertex(self, v: int) -> np.ndarray:
        """0-cells grazing mesh vertex v (or the point it was merged into)."""
        for q, vs in enumerate(self.point_vertices):
            if v in vs:
                return self.cells_with_generator(self.n_feature_edges + q)
        return np.zeros(0, np.int64)

    def cells_of_edge(self, h: int) -> np.ndarray:
        """0-cells grazing the feature edge that holds mesh half-edge h."""
        for e, hs in enumerate(self.feature_edge_halfedges):
            if h in hs:
                return self.cells_with_generator(e)
        return np.zeros(0, np.int64)

    def vcells_of_vertex(self, scene, v: int):
        """The V-cells of mesh vertex v of ``scene`` (the scene this skeleton was built from),
        as :func:`core.vertex_polyhedron`, linked to the 0-cells: ``vp.corner_zero_cell`` (H,)
        gives, for each VE half-cell, the 0-cell its start corner lies on (seen from v), -1 for
        a corner that is none of them (a corner of a face, a crossing with a blocker's edge,
        v's horizon). ``vp.zero_cells`` lists the 0-cells through v, each found as a corner."""
        from .vertex_cells import vertex_polyhedron

        p = np.asarray(scene.vertices[v], float)
        vp = vertex_polyhedron(scene, p)
        cells = self.cells_of_vertex(v)
        H = len(vp.halfcells)
        vp.corner_zero_cell = np.full(H, -1, np.int64)
        vp.zero_cells = cells
        if not H or not len(cells):
            return vp
        c = np.array([h.start - p for h in vp.halfcells])
        c /= np.linalg.norm(c, axis=1)[:, None]
        for i in cells:
            u = self.line_dir[i]
            ends = (self.segment[i] - p) @ u
            # v is inside the segment; its other generators lie on one side or on both
            for side in (1.0, -1.0):
                if side * ends[1 if side > 0 else 0] <= 0:
                    continue
                hit = c @ (side * u) > 1 - 1e-12
                vp.corner_zero_cell[hit & (vp.corner_zero_cell < 0)] = i
        return vp

    def one_cells_of_vertex(self, v: int) -> np.ndarray:
        """1-cells through mesh vertex v: the VE cells grazing its point and, once
        :meth:`add_vertex_cells` has run for v, its VE_V cells."""
        E = self.n_feature_edges
        q = next((q for q, vs in enumerate(self.point_vertices) if v in vs), None)
        m = (self.one_kind == 0) & (self.one_support[:, 0] == E + q) if q is not None \
            else np.zeros(self.n_one_cells, bool)
        if len(self.one_vertex) == self.n_one_cells:
            # a vertex's cells are stored once for all the mesh vertices merged into its point
            same = self.point_vertices[q] if q is not None else [v]
            m |= (self.one_kind == 2) & np.isin(self.one_vertex, same)
        return np.flatnonzero(m)

    def add_vertex_cells(self, scene, vertices=None, progress=None, cancel=None) -> dict:
        """Add the VE_V 1-cells and CORNER 0-cells of the V-cells of ``vertices`` (default: all;
        :func:`core.vertex_one_cells.add_vertex_cells`). Returns its report."""
        from .vertex_one_cells import add_vertex_cells
        return add_vertex_cells(self, scene, vertices, progress, cancel)

    def linked_vcells(self, scene, v: int):
        """The V-cells of mesh vertex v (``vertex_polyhedron(scene, p, include_lights=False)``)
        with the 1-cells of this skeleton that make up each half-cell, ``vp.one_cells`` (a list
        of int arrays, from the half-cell's start to its end), and the 0-cells at its start and
        end, ``vp.corner_cells`` (H,2) (-1 where none is found): after :meth:`add_vertex_cells`
        for v, the V-cells as loops through the skeleton's graph (not on a loaded skeleton). A
        half-cell of a loop dropped as thin, in no V-cell, has no new 1-cell (an empty array
        where no skeleton 1-cell holds it)."""
        from .vertex_one_cells import linked_vcells
        return linked_vcells(self, scene, v)

    def cells_of_faces(self, f1: int, f2: int) -> np.ndarray:
        """0-cells whose maximal free segment runs between faces f1 and f2 (either order)."""
        b = self.blockers
        return np.flatnonzero(((b[:, 0] == f1) & (b[:, 1] == f2)) | ((b[:, 0] == f2) & (b[:, 1] == f1)))

    # ---------------------------------------------------------------- persistence
    def save(self, path) -> Path:
        """Write the skeleton to ``path`` (.npz, no pickles) so that it is computed once."""
        path = Path(path)
        lens = np.array([len(g) for g in self.generators], np.int64)
        flat = np.concatenate(self.generators) if len(lens) else np.zeros(0, np.int64)
        hl = np.array([len(h) for h in self.feature_edge_halfedges], np.int64)
        hf = np.concatenate(self.feature_edge_halfedges) if len(hl) else np.zeros(0, np.int64)
        pl = np.array([len(p) for p in self.point_vertices], np.int64)
        pf = np.concatenate(self.point_vertices) if len(pl) else np.zeros(0, np.int64)
        with open(path, "wb") as fh:
            np.savez_compressed(
                fh, format=np.array([3 if self._vertex_arrays() else 2]), kind=self.kind, gen_len=lens, gen_flat=flat,
                line_point=self.line_point, line_dir=self.line_dir, segment=self.segment,
                blockers=self.blockers, degenerate=self.degenerate,
                n_feature_edges=np.array([self.n_feature_edges]), he_len=hl, he_flat=hf,
                pv_len=pl, pv_flat=pf, epsilon=np.array([self.epsilon]),
                one_kind=self.one_kind, one_support=self.one_support, one_s=self.one_s,
                one_ends=self.one_ends, one_orientation=self.one_orientation,
                one_blockers=self.one_blockers,
                feature_edge_ends=self.feature_edge_ends, point_pos=self.point_pos,
                report=np.array([json.dumps(self.report)]), **self._vertex_arrays())
        return path

    def _vertex_arrays(self) -> dict:
        """The VE_V columns, when they cover every 1-cell (saved only then)."""
        if len(self.one_vertex) != self.n_one_cells or not len(self.cell_vertices):
            return {}
        return {k: getattr(self, k) for k in VERTEX_COLUMNS + ("cell_vertices",)}

    @classmethod
    def load(cls, path) -> "VisibilitySkeleton":
        try:
            z = np.load(Path(path), allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise VisibilityError(f"'{path}' is not a saved visibility skeleton ({exc})") from None
        if "format" not in z or int(z["format"][0]) not in (1, 2, 3):
            raise VisibilityError(f"'{path}' is not a saved visibility skeleton (format 1, 2 or 3)")
        extra = {k: z[k] for k in ("feature_edge_ends", "point_pos", "cell_vertices") + VERTEX_COLUMNS
                 if k in z}
        split = lambda n, f: np.split(f, np.cumsum(n)[:-1]) if len(n) else []
        return cls(kind=z["kind"], generators=split(z["gen_len"], z["gen_flat"]),
                   line_point=z["line_point"], line_dir=z["line_dir"], segment=z["segment"],
                   blockers=z["blockers"], degenerate=z["degenerate"],
                   n_feature_edges=int(z["n_feature_edges"][0]),
                   feature_edge_halfedges=split(z["he_len"], z["he_flat"]),
                   point_vertices=split(z["pv_len"], z["pv_flat"]), epsilon=float(z["epsilon"][0]),
                   report=json.loads(str(z["report"][0])), one_kind=z["one_kind"],
                   one_support=z["one_support"], one_s=z["one_s"], one_ends=z["one_ends"],
                   one_orientation=z["one_orientation"], one_blockers=z["one_blockers"], **extra)


def _attach_joint_ids(G: Generators, eps: float) -> None:
    seg_a = np.concatenate([G.edge_a, G.point_pos])
    seg_b = np.concatenate([G.edge_b, G.point_pos])

    def gen_seg(g):
        g = np.asarray(g)
        return seg_a[g], seg_b[g]

    G.gen_seg = gen_seg
    G.eps = eps


def _touch_blocks(G, eps, per=32):
    """Features (edges, then points, as joint ids) grouped by a grid over their middles, about
    ``per`` to a group, each group with a bounding sphere of its features' spheres (middle,
    half-length + 2ε), as :func:`_touches_rows` uses them, about the middle ``ref`` of the
    features' box: (ref, group centers (K,3), their squared norms, radii², radii, per group
    (its edges, (6,n) their lines (m, d) about ref and |d|; its points, (4,n) their positions
    with a row of ones and their squared norms − (2ε)²), and R, a bound on the norm of every
    middle, center and edge end). The centers, their norms and the groups' arrays are
    float32: they only propose candidates, within a slack (see :func:`_touches_rows`).
    Cached on G (``G._touch_blocks``; :func:`_move` clears it)."""
    key = (eps, per)
    cached = getattr(G, "_touch_blocks", None)
    if cached is not None and cached[0] == key:
        return cached[1]
    X = np.concatenate([0.5 * (G.edge_a + G.edge_b), G.point_pos])
    rad = np.concatenate([0.5 * G.edge_len, np.zeros(G.n_points)]) + 2 * eps
    ref = 0.5 * (X.min(0) + X.max(0)) if len(X) else np.zeros(3)
    X = X - ref
    lo, hi = X.min(0, initial=0.0), X.max(0, initial=0.0)
    n = max(1, int(round((len(X) / per) ** (1 / 3))))
    cell = np.minimum(((X - lo) / np.maximum(hi - lo, 1e-300) * n).astype(np.int64), n - 1)
    cid = (cell[:, 0] * n + cell[:, 1]) * n + cell[:, 2]
    order = np.argsort(cid, kind="stable")
    uc, first = np.unique(cid[order], return_index=True)
    ptr = np.concatenate([first, [len(order)]])
    K = len(uc)
    grp = np.repeat(np.arange(K), np.diff(ptr))
    cmin = np.full((K, 3), np.inf)
    cmax = np.full((K, 3), -np.inf)
    np.minimum.at(cmin, grp, X[order] - rad[order, None])
    np.maximum.at(cmax, grp, X[order] + rad[order, None])
    center = 0.5 * (cmin + cmax)
    r = np.zeros(K)
    np.maximum.at(r, grp, np.linalg.norm(X[order] - center[grp], axis=1) + rad[order])
    XX = _dot(X, X)
    # each edge as a line, (m, d) about ref: a line (u, o) passes within ε of it only where
    # |u·m + (o × u)·d| <= ε |d|
    D = G.edge_b - G.edge_a
    Mo = _cross(G.edge_a - ref, D)
    DN = _norm(D)
    f32 = np.float32
    blocks = []
    for k in range(K):
        fj = order[ptr[k]:ptr[k + 1]]
        fe, fp = fj[fj < G.n_edges], fj[fj >= G.n_edges]
        blocks.append((fe, np.ascontiguousarray(np.concatenate([Mo[fe].T, D[fe].T]), f32), DN[fe].astype(f32),
                       fp, np.ascontiguousarray(np.concatenate([X[fp].T, np.ones((1, len(fp)))]), f32),
                       (XX[fp] - rad[fp] ** 2).astype(f32)))
    CC = _dot(center, center)
    R = float(np.sqrt(max(CC.max(initial=0.0), XX.max(initial=0.0)))) + float(r.max(initial=0.0))
    out = (ref, np.ascontiguousarray(center, f32), CC.astype(f32), r * r, r, blocks, R)
    G._touch_blocks = (key, out)
    return out


def _touches(G, o, u, eps, chunk=_TOUCH_PAIRS, t_range=None):
    """Every feature within ε of each line (edges inside their span, points anywhere), or,
    with t_range (lo (M,), hi (M,)), those whose closest point on the line lies in [lo, hi]:
    flat arrays (line, joint id, t along the line, grazed), sorted by line, then t. The lines
    are split among threads (core.workers); see :func:`_touches_rows`."""
    def part(sl):
        tr = None if t_range is None else (t_range[0][sl], t_range[1][sl])
        L, J, T, Gz = _touches_rows(G, o[sl], u[sl], eps, chunk, tr)
        return L + sl.start, J, T, Gz

    parts = map_rows(part, len(o), min_rows=4096)
    return join_columns(parts)


def _touches_rows(G, o, u, eps, chunk=_TOUCH_PAIRS, t_range=None):
    """:func:`_touches` on one thread's lines. Candidates come in dense blocks: the lines that
    pass a group's bounding sphere (:func:`_touch_blocks`, within the range), against that
    group's features; the exact test runs on those.

    The group spheres and a point's own sphere (radius 2ε) are tested by the distance of
    their centers to the line, expanded about the features' middle, not the origin, so that a
    scene far from the origin loses no digits to them. These squared distances are formed in
    float32, from terms of at most (R_o + R)² (R_o the largest |o - ref| of a block of lines),
    so their error stays below some 35 float32 ulps of that; a slack of 1e-5 (R_o + R)², over
    four times as much, is added to every squared radius (and its root to every range).

    An edge is tested by the side product of the two lines instead: a line within ε of the
    edge is within ε of its line, so |u·m + (o × u)·d| = dist |u × d| <= ε |d|. Its terms are at
    most (R_o + R) |d|, and in float32 its error stays below 10 ulps of that; a slack of
    4e-6 (R_o + R) |d|, over six times as much, is added.

    So no feature within ε is left out: the float64 exact test decides alone. The candidates
    keep the order of one pass over the groups, edges and then points, row by row."""
    E = G.n_edges
    L, J, T = [], [], []
    ref, center, CC, cr2, cr, blocks, R = _touch_blocks(G, eps)
    K = len(center)
    f32 = np.float32
    step = max(1, chunk // max(K, 1))
    for s in range(0, len(o), step):
        oo, uu = o[s:s + step], u[s:s + step]
        oc = oo - ref
        ou = _dot(oc, uu)
        oo2 = _dot(oc, oc)
        slack = 1e-5 * (np.sqrt(oo2.max(initial=0.0)) + R) ** 2
        oc32, ou32 = oc.astype(f32), ou.astype(f32)
        wu = center @ uu.astype(f32).T                                   # (K, m), a row a group
        wu -= ou32[None]
        ww = center @ oc32.T
        ww *= -2
        ww += CC[:, None]
        ww += oo2.astype(f32)[None]
        ww -= wu * wu
        hit = ww <= (cr2 + slack).astype(f32)[:, None]                  # the line meets the sphere
        if t_range is not None:
            rr = (cr + np.sqrt(slack)).astype(f32)[:, None]
            hit &= wu + rr >= t_range[0][s:s + step].astype(f32)[None]
            hit &= wu - rr <= t_range[1][s:s + step].astype(f32)[None]
        # per line: (u, o × u) against the edges' (m, d); (u, -o·u) gives (x - o)·u and
        # (-2 o, o·o) gives |x - o|² - x·x, both against the points' (x, 1)
        lm = np.concatenate([uu, _cross(oc, uu)], 1).astype(f32)
        lu = np.concatenate([uu, -ou[:, None]], 1).astype(f32)
        lo2 = np.concatenate([-2 * oc, oo2[:, None]], 1).astype(f32)
        slack32 = f32(slack)
        side_tol = f32(eps + 4e-6 * (np.sqrt(oo2.max(initial=0.0)) + R))
        IE, JE, IP, JP = [], [], [], []
        for k in np.flatnonzero(hit.any(1)):
            li = np.flatnonzero(hit[k])
            fe, PT, dn, fp, XT, cst = blocks[k]
            if len(fe):
                c = lm[li] @ PT                             # the side products
                np.abs(c, out=c)
                ii, jj = np.nonzero(c <= side_tol * dn)
                IE.append(li[ii]), JE.append(fe[jj])
            if len(fp):
                a = lu[li] @ XT
                b = lo2[li] @ XT
                a *= a
                b -= a
                b += cst                                    # squared distance - (2ε)²
                ii, jj = np.nonzero(b <= slack32)
                IP.append(li[ii]), JP.append(fp[jj])
        if IE:
            ie, je = np.concatenate(IE), np.concatenate(JE)
            t, sp, dist = _line_edge_closest(G, oo[ie], uu[ie], je)
            lenm = G.edge_len[je]
            ok = (sp * lenm > eps) & ((1 - sp) * lenm > eps) & (dist <= eps)
            L.append(ie[ok] + s), J.append(je[ok]), T.append(t[ok])
        if IP:
            ip, jp = np.concatenate(IP), np.concatenate(JP) - E
            w = G.point_pos[jp] - oo[ip]
            tp = _dot(w, uu[ip])
            dp = _norm(w - tp[:, None] * uu[ip])
            ok = dp <= eps
            L.append(ip[ok] + s), J.append(jp[ok] + E), T.append(tp[ok])
    if not L:
        z = np.zeros(0, np.int64)
        return z, z, np.zeros(0), np.zeros(0, bool)
    L, J, T = np.concatenate(L), np.concatenate(J), np.concatenate(T)
    if t_range is not None:
        inr = (T >= t_range[0][L]) & (T <= t_range[1][L])
        L, J, T = L[inr], J[inr], T[inr]
    graze = np.zeros(len(L), bool)
    ise = J < E
    if ise.any():
        graze[ise] = G.edge_tangent(J[ise], u[L[ise]])
    if (~ise).any():
        graze[~ise] = G.point_tangent(J[~ise] - E, u[L[~ise]])
    order = np.lexsort((T, L))
    return L[order], J[order], T[order], graze[order]


def _pick_blockers(G, gid, walk_dir, scene):
    """The face of each non-grazed feature gid (M,) (joint ids) that a segment walking along
    walk_dir (M,3) runs into: of the feature's faces the one most against the walk (front face
    first, the first listed on a tie), -1 for a feature without faces. The features' faces
    are a CSR over joint ids, cached on G (``G._joint_faces``)."""
    jf = getattr(G, "_joint_faces", None)
    if jf is None:
        lists = list(G.edge_faces) + list(G.point_faces)
        n = np.array([len(x) for x in lists], np.int64)
        flat = np.concatenate(lists).astype(np.int64) if n.sum() else np.zeros(0, np.int64)
        jf = G._joint_faces = (np.concatenate([[0], np.cumsum(n)]), flat)
    ptr, flat = jf
    out = np.full(len(gid), -1, np.int64)
    q, k = expand_ranges(ptr[gid], ptr[gid + 1])
    if len(q):
        f = flat[k]
        nd = _dot(scene.face_normals[f], walk_dir[q])
        order = np.lexsort((k, nd, q))
        first = order[np.concatenate([[True], q[order][1:] != q[order][:-1]])]
        out[q[first]] = f[first]
    return out


def _far(scene, o):
    """A line parameter beyond every vertex from every line's point o (a scene far from the
    origin included): where a line that leaves the scene is cut."""
    return 4.0 * scene.size + 2.0 * (_norm(o).max(initial=0.0) + _norm(scene.vertices).max(initial=0.0))


def _crossings_out(faces, scene, o, u, t_lo, t_hi, eps, step, far=None):
    """The first confirmed face crossing beyond each end of the spans [t_lo, t_hi]: t (N,2)
    (``far``, default :func:`_far`, where the line leaves the scene) and its face (N,2), -1
    for none."""
    N = len(o)
    if far is None:
        far = _far(scene, o)
    t = np.zeros((N, 2))
    face = np.full((N, 2), -1, np.int64)
    for side, sgn in ((0, -1.0), (1, 1.0)):
        t0 = t_lo if side == 0 else t_hi
        tc, pc, _ = faces.first_crossing(o, u, t0, sgn * np.full(N, np.inf), eps, step)
        t[:, side] = np.where(np.isfinite(tc), tc, sgn * far)
        face[:, side] = np.where(pc >= 0, scene.piece_face[np.maximum(pc, 0)], -1)
    return t, face


def maximal_segments(G, faces, scene, o, u, t_lo, t_hi, touches, eps, step, crossings=None):
    """Extend the free spans [t_lo, t_hi] of lines (o, u) both ways to the first face crossing
    or feature they do not graze (its blocker; -1 and a far end when the line leaves the
    scene). touches: :func:`_touches` of the lines at least between the crossings, or None to
    compute them there; crossings: :func:`_crossings_out`, or None. Returns ends (N,2) along u,
    blockers (N,2). The lines are split among threads (core.workers)."""
    far = _far(scene, o)

    def part(sl):
        cr = None if crossings is None else (crossings[0][sl], crossings[1][sl])
        tc = None
        if touches is not None:                   # sorted by line: each part's lines are a run
            a, b = np.searchsorted(touches[0], [sl.start, sl.stop])
            tc = (touches[0][a:b] - sl.start, *(x[a:b] for x in touches[1:]))
        return _maximal_segments_rows(G, faces, scene, o[sl], u[sl], t_lo[sl], t_hi[sl], tc, eps, step,
                                      cr, far)

    parts = map_rows(part, len(o), min_rows=2048)
    return join_columns(parts)


def _first_ungrazed(touches, t0, t_stop, sgn, step):
    """The first feature each line touches without grazing it, farther than ``step`` beyond
    t0 along sgn and before t_stop: flat (line, joint id, t), one per line that has one.
    touches: :func:`_touches` of the lines (line, joint id, t, grazed)."""
    L, J, T, Gz = touches
    beyond = ((T - t0[L]) * sgn > step) & ((t_stop[L] - T) * sgn > 0) & ~Gz
    li, ti, ji = L[beyond], T[beyond], J[beyond]
    order = np.lexsort((ti * sgn, li))
    li, ti, ji = li[order], ti[order], ji[order]
    first = np.concatenate([[True], li[1:] != li[:-1]]) if len(li) else np.zeros(0, bool)
    return li[first], ji[first], ti[first]


def _maximal_segments_rows(G, faces, scene, o, u, t_lo, t_hi, touches, eps, step, crossings, far):
    if crossings is None:
        crossings = _crossings_out(faces, scene, o, u, t_lo, t_hi, eps, step, far)
    tcs, bfaces = crossings
    if touches is None:
        touches = _touches(G, o, u, eps, t_range=(tcs[:, 0] - step, tcs[:, 1] + step))
    L, J, T, Gz = touches
    N = len(o)
    ends = np.zeros((N, 2))
    blockers = np.full((N, 2), -1, np.int64)
    for side, sgn in ((0, -1.0), (1, 1.0)):
        t0 = t_lo if side == 0 else t_hi
        tcross, bface = tcs[:, side], bfaces[:, side]
        # the nearest non-grazed feature beyond t0 (before the crossing) ends the segment first
        tend = tcross.copy()
        fend = np.full(N, -1, np.int64)
        li, ji, ti = _first_ungrazed(touches, t0, tcross, sgn, step)
        tend[li] = ti
        fend[li] = ji
        ends[:, side] = tend
        blk = bface.copy()
        i = np.flatnonzero(fend >= 0)
        blk[i] = _pick_blockers(G, fend[i], sgn * u[i], scene)
        blockers[:, side] = blk
    return ends, blockers


def _solve_and_graze(G, name, cand, outer_in, eps, method):
    """Lines of one chunk of candidate sets, kept where they meet and graze every generator
    (and, for the pruned sets, where the assumed outer pair is the actual one; their E4
    quadruples are culled by :func:`_e4_may_meet` before solving). Returns
    ((S (N,4) joint ids, -1 padded; o; u; t (N,4) along the line; valid (N,4)) or None, counts
    for the report)."""
    E = G.n_edges
    counts = {"non_isolated_quadruples": 0, "rejected_meet_or_graze": 0, "culled_before_solving": 0}
    if name == "E4":
        if method == "pruned":                 # (the reference solves every quadruple)
            pre = np.flatnonzero(_e4_may_meet(G, cand, 2.0 * eps))
            counts["culled_before_solving"] = len(cand) - len(pre)
            cand = cand[pre]
        rows, o, d, ndeg = _solve_e4(G, cand)
        counts["non_isolated_quadruples"] = ndeg
        S = cand[rows]
        u = _unit(d)
        outer = np.full(len(rows), -1)
    elif name == "VEE":
        rows, o, u = _solve_vee(G, cand)
        S = cand[rows].copy()
        S[:, 0] += E
        S = np.concatenate([S, np.full((len(rows), 1), -1)], 1)
        outer = outer_in[rows] if outer_in is not None else np.full(len(rows), -1)
    else:
        p0, p1 = G.point_pos[cand[:, 0]], G.point_pos[cand[:, 1]]
        dv = p1 - p0
        okv = np.linalg.norm(dv, axis=1) > eps
        S = np.concatenate([cand[okv] + E, np.full((okv.sum(), 2), -1)], 1)
        o, u = p0[okv], _unit(dv[okv])
        outer = np.full(okv.sum(), -1)
    if not len(S):
        return None, counts
    S = S.astype(np.int64)
    # canonical point: closest to the origin
    o = o - (o * u).sum(1)[:, None] * u
    valid = S >= 0
    tparam = np.zeros(S.shape)
    ok = np.ones(len(S), bool)
    for k in range(4):                     # the line meets every generator (tested on the
        g = S[:, k]                        # lines that met the ones before)
        m = valid[:, k] & ok
        ise = m & (g < E)
        isp = m & (g >= E)
        if ise.any():
            i = np.flatnonzero(ise)
            t, sp, dist = _line_edge_closest(G, o[i], u[i], g[i])
            L = G.edge_len[g[i]]
            ok[i] &= (dist <= eps) & (sp * L > eps) & ((1 - sp) * L > eps)
            tparam[i, k] = t
        if isp.any():
            i = np.flatnonzero(isp)
            w = G.point_pos[g[i] - E] - o[i]
            t = (w * u[i]).sum(1)
            ok[i] &= np.linalg.norm(w - t[:, None] * u[i], axis=1) <= eps
            tparam[i, k] = t
    for k in range(4):                     # and grazes each (tested where it meets them all)
        g = S[:, k]
        m = valid[:, k] & ok
        i = np.flatnonzero(m & (g < E))
        if len(i):
            ok[i] &= G.edge_tangent(g[i], u[i])
        i = np.flatnonzero(m & (g >= E))
        if len(i):
            ok[i] &= G.point_tangent(g[i] - E, u[i])
    counts["rejected_meet_or_graze"] = int((~ok).sum())
    if method == "pruned":
        # the outermost pair assumed by the pruned candidates must be the actual one
        kmax = np.argmax(np.where(valid, tparam, -np.inf), 1)
        kmin = np.argmin(np.where(valid, tparam, np.inf), 1)
        pair = np.sort(np.stack([kmin, kmax], 1), 1)
        if name == "E4":
            ok &= (pair[:, 0] == 0) & (pair[:, 1] == 3)
        elif name == "VEE":
            ok &= (outer != 2) | ((pair[:, 0] == 0) & (pair[:, 1] == 2))
            ok &= (outer != 12) | ((pair[:, 0] == 1) & (pair[:, 1] == 2))
    keep = np.flatnonzero(ok)
    return (S[keep], o[keep], u[keep], tparam[keep], valid[keep]), counts


def build_skeleton(scene, epsilon=None, method="pruned", progress=None, cancel=None,
                   one_cells=True, vertex_cells=False) -> VisibilitySkeleton:
    """The 0-cells (E4, VEE, VV) of ``scene``'s visibility skeleton.

    epsilon: ε (scene units) of the thickened generators; default ``scene.epsilon``.
    method: "pruned" (default, culls candidates) or "reference" (every generator set; for tests
    on small scenes). one_cells: also walk the 1-cells (VE, EEE) between the 0-cells and add the
    boundary 0-cells they end on (core.one_cells). vertex_cells: also add every vertex's VE_V
    cells (:meth:`VisibilitySkeleton.add_vertex_cells`; needs one_cells). progress(fraction) is
    called along the way; cancel() -> True stops with :class:`core.Cancelled`."""
    if method not in ("pruned", "reference"):
        raise ValueError("method must be 'pruned' or 'reference'")
    if vertex_cells:
        if not one_cells:
            raise ValueError("vertex_cells needs one_cells: its cells are linked to the VE 1-cells")
        part = (lambda f: progress(0.5 * f)) if progress else None
        sk = build_skeleton(scene, epsilon, method, part, cancel, True, False)
        sk.add_vertex_cells(scene, progress=(lambda f: progress(0.5 + 0.5 * f)) if progress else None,
                            cancel=cancel)
        sk.report["seconds"] = round(sk.report["seconds"] + sk.report["vertex_cells"]["seconds"], 3)
        return sk
    t_start = time.perf_counter()
    eps = float(epsilon if epsilon is not None else scene.epsilon)
    if not eps > 0:
        raise VisibilityError("epsilon must be positive")
    centered = _centered(scene)
    if centered is not None:
        # far from the origin, embree's float32 cannot place hits within ε: build about the
        # scene's center and move the cells back
        work, c = centered
        sk = build_skeleton(work, eps, method, progress, cancel, one_cells)
        _move(sk, c)
        return sk
    split = scene.split_nonplanar()
    if split is not None:
        # a non-planar face is two or more planes: build on its triangles, whose creases are
        # edges that lines graze, and report the faces they come from
        work, origin = split
        work.face_origin = origin
        sk = build_skeleton(work, eps, method, progress, cancel, one_cells)
        _faces_back(sk, scene, work, origin)
        return sk
    report = {}

    def tick(f):
        if progress:
            progress(min(max(f, 0.0), 1.0))
        if cancel and cancel():
            raise Cancelled("skeleton construction cancelled")

    G = build_generators(scene, eps)
    _attach_joint_ids(G, eps)
    Eg = np.flatnonzero(G.edge_generator)
    Qg = np.flatnonzero(G.point_generator)
    report["feature_edges"] = int(G.n_edges)
    report["generator_edges"] = int(len(Eg))
    report["points"] = int(G.n_points)
    report["generator_vertices"] = int(len(Qg))
    report["nonplanar_faces_split"] = report["crease_edges"] = 0     # (set by _faces_back)
    tick(0.02)
    if method == "reference":
        e4, vee, vv, vout = _candidates_reference(G, Eg, Qg)
    else:
        e4, vee, vv, vout = _candidates_pruned(G, Eg, Qg, progress=lambda f: tick(0.02 + 0.3 * f))
    report["candidates"] = {"E4": int(len(e4)), "VEE": int(len(vee)), "VV": int(len(vv))}
    tick(0.35)
    E = G.n_edges
    # ---------------- solve, meet, graze: in chunks, so memory stays bounded and cancel is heard
    report["non_isolated_quadruples"] = 0
    report["rejected_meet_or_graze"] = 0
    report["culled_before_solving"] = 0
    jobs = [(name, c0, cand, out) for name, cand, out in (("E4", e4, None), ("VEE", vee, vout), ("VV", vv, None))
            for c0 in range(0, len(cand), _ROWS)]

    def solve(job):
        name, c0, cand, out = job
        outs = out[c0:c0 + _ROWS] if out is not None else None
        return _solve_and_graze(G, name, cand[c0:c0 + _ROWS], outs, eps, method)

    parts = []
    for part, counts in map_items(solve, jobs, done=lambda f: tick(0.35 + 0.15 * f)):
        if part is not None:
            parts.append(part)
        for k_, v_ in counts.items():
            report[k_] += v_
    if parts:
        S, o, u, tparam, valid = (np.concatenate([p_[k] for p_ in parts]) for k in range(5))
    else:
        S, o, u = np.zeros((0, 4), np.int64), np.zeros((0, 3)), np.zeros((0, 3))
        tparam, valid = np.zeros((0, 4)), np.zeros((0, 4), bool)
    t_lo = np.where(valid, tparam, np.inf).min(1)
    t_hi = np.where(valid, tparam, -np.inf).max(1)
    tick(0.5)
    # ---------------- freedom between the outer tangency points (embree proposes, float64 decides)
    faces = _Faces(scene)
    step = 10.0 * eps
    free = faces.free_between(o, u, t_lo, t_hi, eps, step)
    report["rejected_crossing"] = int((~free).sum())
    keep = np.flatnonzero(free)
    S, o, u, t_lo, t_hi = S[keep], o[keep], u[keep], t_lo[keep], t_hi[keep]
    tick(0.7)
    # ---------------- features on each line up to the crossings beyond its ends; non-grazed
    # ones between the ends block it
    crossings = _crossings_out(faces, scene, o, u, t_lo, t_hi, eps, step)
    L, J, T, Gz = _touches(G, o, u, eps, t_range=(crossings[0][:, 0] - step, crossings[0][:, 1] + step))
    inside = (T > t_lo[L] + step) & (T < t_hi[L] - step)
    blocked = np.zeros(len(S), bool)
    np.logical_or.at(blocked, L[inside & ~Gz], True)
    report["rejected_feature"] = int(blocked.sum())
    near = [(S[blocked], o[blocked], u[blocked])]
    keep = np.flatnonzero(~blocked)
    remap = np.full(len(S), -1)
    remap[keep] = np.arange(len(keep))
    S, o, u, t_lo, t_hi = S[keep], o[keep], u[keep], t_lo[keep], t_hi[keep]
    crossings = (crossings[0][keep], crossings[1][keep])
    m = remap[L] >= 0
    L, J, T, Gz = remap[L[m]], J[m], T[m], Gz[m]
    tick(0.8)
    # ---------------- extend both ways to the blockers, collecting every grazed generator
    N = len(S)
    ends, blockers = maximal_segments(G, faces, scene, o, u, t_lo, t_hi, (L, J, T, Gz), eps, step,
                                      crossings=crossings)
    tick(0.9)
    # a seed that ends up at an end of the segment (a face met right at it) is no tangency
    inner = (ends[:, 0] < t_lo - 0.5 * step) & (ends[:, 1] > t_hi + 0.5 * step)
    report["rejected_end_contact"] = int((~inner).sum())
    near.append((S[~inner], o[~inner], u[~inner]))
    # ---------------- the 0-cells: every grazed generator on the final segment
    on = Gz & (T > ends[L, 0] + 0.5 * step) & (T < ends[L, 1] - 0.5 * step) & inner[L]
    Lg, Jg = L[on], J[on]                                     # sorted by line, then t
    # each generator once per line, in order along it
    first = np.ones(len(Lg), bool)
    if len(Lg):
        by = np.lexsort((np.arange(len(Lg)), Jg, Lg))
        dup = np.concatenate([[False], (Lg[by][1:] == Lg[by][:-1]) & (Jg[by][1:] == Jg[by][:-1])])
        first[by[dup]] = False
    Lg, Jg = Lg[first], Jg[first]
    cnt = np.bincount(Lg, minlength=N)
    has = np.flatnonzero(cnt > 0)
    # lines with the same generator set are one 0-cell when they are the same line (an E4's
    # two transversals share their four edges but are two cells)
    width = int(cnt.max(initial=0))
    pos = np.arange(len(Lg)) - (np.cumsum(cnt) - cnt)[Lg]
    setm = np.full((N, max(width, 1)), -1, np.int64)
    setm[Lg, pos] = Jg
    setm = np.sort(setm, 1)
    _, grp, gsize = unique_rows(setm[has], return_inverse=True, return_counts=True)
    grp = grp.ravel()
    keep = gsize[grp] == 1
    for g_ in np.flatnonzero(gsize > 1):
        seen = []
        for i in has[grp == g_]:
            if not any(abs(abs(u[i] @ u[j]) - 1.0) < 1e-9 and np.linalg.norm(o[i] - o[j]) <= 2 * eps for j in seen):
                seen.append(i)
        keep[np.isin(has, seen)] = True
    cells = has[keep]
    # a line fixed by fewer generators than a 0-cell needs (edges + 2 x points < 4) is none
    # (its seed's generators were not all found on it); counted, not kept
    npt_all = np.bincount(Lg, weights=(Jg >= E), minlength=N).astype(np.int64)
    fixed = (cnt - npt_all) + 2 * npt_all >= 4
    report["rejected_underdetermined"] = int((~fixed[cells]).sum())
    cells = cells[fixed[cells]]
    starts = np.cumsum(cnt) - cnt
    gl = _rows_of(Jg.astype(np.int64), starts[cells], cnt[cells])
    npnt = np.bincount(Lg, weights=(Jg >= E), minlength=N).astype(np.int64)[cells]
    kinds = np.minimum(npnt, 2)
    degen = (cnt[cells] - npnt) + 2 * npnt > 4
    seg = np.stack([o[cells] + ends[cells, 0, None] * u[cells], o[cells] + ends[cells, 1, None] * u[cells]], 1) \
        if len(cells) else np.zeros((0, 2, 3))
    sk = VisibilitySkeleton(
        kind=kinds, generators=gl, line_point=o[cells] if len(cells) else np.zeros((0, 3)),
        line_dir=u[cells] if len(cells) else np.zeros((0, 3)), segment=seg,
        blockers=blockers[cells] if len(cells) else np.zeros((0, 2), np.int64), degenerate=degen,
        n_feature_edges=E, feature_edge_halfedges=G.edge_halfedges, point_vertices=G.point_vertices,
        feature_edge_ends=np.stack([G.edge_a, G.edge_b], 1), point_pos=G.point_pos.copy(),
        epsilon=eps, report=report)
    sk._generators = G
    sk._near = tuple(np.concatenate(x) for x in zip(*near))      # the NEAR breakpoints' lines
    report["seconds_0_cells"] = round(time.perf_counter() - t_start, 3)
    if one_cells:
        tick(0.9)
        _add_one_cells(sk, G, faces, scene, eps, step, lambda f: tick(0.9 + 0.1 * f))
    sk._near = None
    report["seconds"] = round(time.perf_counter() - t_start, 3)
    tick(1.0)
    return sk


def _centered(scene):
    """(the scene moved so that its bounding box is centered on the origin, the offset) when
    the scene lies farther from the origin than its own size; None otherwise (or when the
    moved scene would not keep the same faces)."""
    used = np.unique(np.concatenate(scene.faces)) if len(scene.faces) else np.zeros(0, np.int64)
    if not len(used):
        return None
    V = scene.vertices[used]
    c = 0.5 * (V.min(0) + V.max(0))
    if np.linalg.norm(c) <= scene.size:
        return None
    from .lights import AreaLight
    from .scene import Scene
    lights = [AreaLight(l.corners - c, l.radiance, l.color, l.name) for l in scene.lights]
    work = Scene.from_polygons(scene.vertices - c, scene.faces, lights, face_object=scene.face_object,
                               object_names=scene.object_names, epsilon=scene.epsilon)
    if work.n_faces != scene.n_faces or not np.isclose(work.size, scene.size, rtol=1e-9):
        return None
    return work, c


def _faces_back(sk, scene, work, origin):
    """A skeleton built on ``work`` (``scene`` with its non-planar faces split into their
    triangles, ``origin`` the face of scene each came from) made a skeleton of scene: the
    blockers become scene faces, and the feature edges' half-edges scene half-edges (a crease
    inside a split face has none)."""
    for name in ("blockers", "one_blockers"):
        b = getattr(sk, name)
        setattr(sk, name, np.where(b >= 0, origin[np.maximum(b, 0)], -1))
    m, N = scene.mesh, len(scene.vertices)
    code = m.start * N + m.end
    order = np.argsort(code, kind="stable")
    sorted_code = code[order]
    # every scene half-edge on the vertex pair of each of the feature edges' half-edges (two
    # faces may share a pair), as (feature edge, scene half-edge) rows made unique
    n = np.array([len(h) for h in sk.feature_edge_halfedges], np.int64)
    hs = np.concatenate(sk.feature_edge_halfedges).astype(np.int64) if len(n) else np.zeros(0, np.int64)
    c = work.mesh.start[hs] * N + work.mesh.end[hs]
    q, at = expand_ranges(np.searchsorted(sorted_code, c), np.searchsorted(sorted_code, c, "right"))
    row = np.repeat(np.arange(len(n)), n)[q]
    pairs = unique_rows(np.stack([row, order[at]], 1)) if len(row) else np.zeros((0, 2), np.int64)
    per = np.bincount(pairs[:, 0], minlength=len(n))
    sk.feature_edge_halfedges = np.split(pairs[:, 1], np.cumsum(per)[:-1]) if len(n) else []
    creases = int((per == 0).sum())
    sk.report["nonplanar_faces_split"] = int((np.bincount(origin, minlength=scene.n_faces) > 1).sum())
    sk.report["crease_edges"] = int(creases)


def _move(sk, c):
    """Translate a skeleton built about the origin by c (its lines, segments, generators)."""
    p = sk.line_point + c
    sk.line_point = p - _dot(p, sk.line_dir)[:, None] * sk.line_dir
    sk.segment = sk.segment + c
    sk.feature_edge_ends = sk.feature_edge_ends + c
    sk.point_pos = sk.point_pos + c
    G = sk._generators
    if G is not None:
        G.edge_a, G.edge_b, G.point_pos = G.edge_a + c, G.edge_b + c, G.point_pos + c
        G._touch_blocks = None
        _attach_joint_ids(G, G.eps)
    sk.report["moved_by"] = [float(x) for x in c]


def _rows_of(flat, starts, counts):
    """[flat[s:s + c] for each start s and count c]: slices of one array (a list is what the
    0-cells' generators are), made from plain ints."""
    return [flat[a:b] for a, b in zip(starts.tolist(), (starts + counts).tolist())]


def _support_span(G, sup, o, u):
    """(t_lo, t_hi): the outer contacts of lines (o,u) with their support generators (M,k)."""
    E = G.n_edges
    t = np.full(sup.shape, np.nan)
    for k in range(sup.shape[1]):
        g = sup[:, k]
        ise, isp = (g >= 0) & (g < E), g >= E
        if ise.any():
            t[ise, k] = _line_edge_closest(G, o[ise], u[ise], g[ise])[0]
        if isp.any():
            t[isp, k] = ((G.point_pos[g[isp] - E] - o[isp]) * u[isp]).sum(1)
    return np.nanmin(t, 1), np.nanmax(t, 1)


def _cell_lines(G, kinds, sup, s):
    """Lines (o, u) of 1-cells of ``kinds`` (VE 0, EEE 1) with support ``sup`` (M,3) at family
    parameters s, and the support with the VE padding slot -1 (for 0-cells on those lines and
    for :func:`_support_span`)."""
    from .one_cells import EEE, VE, family_lines

    o, u = np.zeros((len(s), 3)), np.zeros((len(s), 3))
    for kind in (VE, EEE):
        m = kinds == kind
        if m.any():
            o[m], u[m], _ = family_lines(G, kind, sup[m], s[m])
    return o, u, np.where((kinds == VE)[:, None] & (np.arange(3)[None] == 2), -1, sup)


def _add_one_cells(sk, G, faces, scene, eps, step, progress):
    """Walk the families between the 0-cells (core.one_cells), append the boundary 0-cells
    where 1-cells end without a grazing 0-cell, and store the 1-cells."""
    from .one_cells import build_one_cells

    one, new = build_one_cells(G, sk, scene, eps, progress=progress)
    sk.report["boundary_cells_joined"] = 0
    if len(new["kind"]):
        n0 = sk.n_zero_cells
        _append_zero_cells(sk, G, faces, scene, [KINDS.index(n) for n in new["kind"]],
                           new["point"], new["dir"], new["support"], eps, step)
        one["ends"] = _join_boundary_cells(sk, n0, one["ends"], scene, eps)
    sk.one_kind, sk.one_support, sk.one_s = one["kind"], one["support"], one["s"]
    sk.one_ends, sk.one_orientation = one["ends"], one["orientation"]
    # the blockers at each cell's middle: from its validity test where the cell is one
    # interval, whose middle line that is; computed here for the others
    sk.one_blockers = one["blockers"].copy()
    rest = np.flatnonzero((sk.one_blockers == -2).any(1))
    if len(rest):
        o, u, sup = _cell_lines(G, one["kind"][rest], one["support"][rest], one["s"][rest].mean(1))
        lo, hi = _support_span(G, sup, o, u)
        _, sk.one_blockers[rest] = maximal_segments(G, faces, scene, o, u, lo, hi, None, eps, step)
    _split_at_blockers(sk, G, faces, scene, eps, step)


def _append_zero_cells(sk, G, faces, scene, kinds, o, u, sup, eps, step):
    """Append 0-cells of ``kinds`` on lines (o, u) with support ``sup`` (M,3) joint ids (-1
    padded): their maximal free segments and blockers, from the support's outer contacts."""
    o = o - (o * u).sum(1)[:, None] * u
    lo, hi = _support_span(G, sup, o, u)
    ends, blk = maximal_segments(G, faces, scene, o, u, lo, hi, None, eps, step)
    sk.kind = np.concatenate([sk.kind, np.asarray(kinds, np.int64)]).astype(np.int64)
    has = sup >= 0
    nh = has.sum(1)
    sk.generators = sk.generators + _rows_of(sup[has].astype(np.int64), np.cumsum(nh) - nh, nh)
    sk.line_point = np.concatenate([sk.line_point, o])
    sk.line_dir = np.concatenate([sk.line_dir, u])
    sk.segment = np.concatenate([sk.segment, np.stack([o + ends[:, :1] * u, o + ends[:, 1:] * u], 1)])
    sk.blockers = np.concatenate([sk.blockers, blk])
    sk.degenerate = np.concatenate([sk.degenerate, np.zeros(len(o), bool)])
    sk._gi = None


def _join_boundary_cells(sk, n0, ends, scene, eps):
    """The boundary 0-cells from ``n0`` on that are one maximal free segment become one 0-cell,
    the first of them; returns ``ends`` (the 1-cells' end 0-cells) renumbered. Several families
    end on one line: an EEE family of (a, b, c) and of (a, b', c), b and b' two edges of one
    face, both turn into that face's plane on the line through the points where a and c pierce
    it (Durand's FEE 0-cell), each found as its family's FACE limit. Their lines are one to the
    rounding (within 1e-9 of the scene's size and in direction); their segments, computed from
    each family's own contacts, share more than 4 ε (where they do not, as across a sheet, they
    are two segments of one line and stay two). The first keeps its generators, segment and
    blockers: where the line runs along a face, the ε-thickened scene can end it differently
    seen from each family's contacts."""
    N = sk.n_zero_cells
    if N - n0 < 2:
        return ends
    tol = 1e-9
    d = sk.line_dir[n0:]
    cd = d * np.where(d @ _SIDE < 0, -1.0, 1.0)[:, None]
    order = np.argsort(cd[:, 0], kind="stable")
    hi = np.searchsorted(cd[order, 0], cd[order, 0] + tol, "right")
    a, b = expand_ranges(np.arange(len(order)) + 1, hi)
    i, j = order[a], order[b]
    w = sk.line_point[n0 + i] - sk.line_point[n0 + j]
    off = w - _dot(w, d[j])[:, None] * d[j]
    m = (np.abs(cd[i] - cd[j]).max(1) <= tol) & (_norm(off) <= tol * scene.size)
    i, j = i[m], j[m]
    ti = np.sort(np.einsum("mkd,md->mk", sk.segment[n0 + i], d[i]), 1)
    tj = np.sort(np.einsum("mkd,md->mk", sk.segment[n0 + j], d[i]), 1)
    m = np.minimum(ti[:, 1], tj[:, 1]) - np.maximum(ti[:, 0], tj[:, 0]) > 4 * eps
    # components numbered by their first row: the first of each stays, as 0-cell n0 + its label
    lab = union_labels(N - n0, i[m], j[m])
    keep = np.zeros(N - n0, bool)
    keep[np.unique(lab, return_index=True)[1]] = True
    if keep.all():
        return ends
    # the kept 0-cell's generators are all of its group's (the line touches each family's),
    # ordered along it
    G = sk._generators
    first = n0 + np.flatnonzero(keep)[lab]                       # each row's kept row
    joined = np.flatnonzero(first != n0 + np.arange(N - n0))
    if G is not None and len(joined):
        grp = np.unique(first[joined])
        member = np.concatenate([grp, n0 + joined])
        owner = np.concatenate([grp, first[joined]])
        gl = [sk.generators[r] for r in member.tolist()]
        cnt = np.array([len(g) for g in gl], np.int64)
        gen = np.concatenate(gl).astype(np.int64) if cnt.sum() else np.zeros(0, np.int64)
        own = np.repeat(owner, cnt)
        pair = np.unique(np.stack([own, gen], 1), axis=0)
        o, u = sk.line_point[pair[:, 0]], sk.line_dir[pair[:, 0]]
        t = np.zeros(len(pair))
        E = G.n_edges
        ise = pair[:, 1] < E
        if ise.any():
            t[ise] = _line_edge_closest(G, o[ise], u[ise], pair[ise, 1])[0]
        t[~ise] = _dot(G.point_pos[pair[~ise, 1] - E] - o[~ise], u[~ise])
        order = np.lexsort((t, pair[:, 0]))
        pair = pair[order]
        cut = np.flatnonzero(np.diff(pair[:, 0])) + 1
        for r, g in zip(pair[np.r_[0, cut], 0].tolist(), np.split(pair[:, 1], cut)):
            sk.generators[r] = g
    rows = np.concatenate([np.ones(n0, bool), keep])
    sk.kind, sk.line_point, sk.line_dir = sk.kind[rows], sk.line_point[rows], sk.line_dir[rows]
    sk.segment, sk.blockers, sk.degenerate = sk.segment[rows], sk.blockers[rows], sk.degenerate[rows]
    sk.generators = [g for g, k in zip(sk.generators, rows.tolist()) if k]
    sk._gi = None
    sk.report["boundary_cells_joined"] = int((~keep).sum())
    return np.where(ends >= n0, n0 + lab[np.maximum(ends - n0, 0)], ends)


def _split_at_blockers(sk, G, faces, scene, eps, step):
    """Cut the VE and EEE 1-cells where a blocker changes (core.one_cells.blocker_splits), so
    that each 1-cell lies between one pair of faces (paper §4.1): the cuts become BLOCK 0-cells
    (the segment's end where it leaves its blocker face) and the pieces take their blockers
    from their middle segments."""
    from .one_cells import EEE, VE, blocker_splits

    found = [blocker_splits(G, sk, scene, faces, eps, step, kind) for kind in (VE, EEE)]
    sc = np.concatenate([f[0] for f in found])
    ss = np.concatenate([f[1] for f in found])
    order = np.lexsort((ss, sc))
    sc, ss = sc[order], ss[order]
    sk.report["blocker_changes"] = int(len(sc))
    sk.report["blocker_walks_stopped"] = int(sum(f[2] for f in found))
    if not len(sc):
        return
    C, n0 = sk.n_one_cells, sk.n_zero_cells
    # the new 0-cells, in (cell, s) order
    o, u, sup = _cell_lines(G, sk.one_kind[sc], sk.one_support[sc], ss)
    _append_zero_cells(sk, G, faces, scene, np.full(len(sc), KINDS.index("BLOCK")), o, u, sup, eps, step)
    # the pieces of each 1-cell: its cuts in order, numbered from base[c]
    nsplit = np.bincount(sc, minlength=C)
    base = np.cumsum(nsplit) - nsplit
    row, j = expand_ranges(np.zeros(C, np.int64), nsplit + 1)     # piece j of cell row
    first, last = j == 0, j == nsplit[row]
    gi = base[row] + j                                   # index of the cut after each piece
    s_lo = np.where(first, sk.one_s[row, 0], ss[np.maximum(gi - 1, 0)])
    s_hi = np.where(last, sk.one_s[row, 1], ss[np.minimum(gi, len(ss) - 1)])
    e_lo = np.where(first, sk.one_ends[row, 0], n0 + gi - 1)
    e_hi = np.where(last, sk.one_ends[row, 1], n0 + gi)
    blockers = sk.one_blockers[row].copy()
    cut = np.flatnonzero(nsplit[row] > 0)
    if len(cut):
        o, u, sup_c = _cell_lines(G, sk.one_kind[row[cut]], sk.one_support[row[cut]], 0.5 * (s_lo[cut] + s_hi[cut]))
        lo, hi = _support_span(G, sup_c, o, u)
        _, blockers[cut] = maximal_segments(G, faces, scene, o, u, lo, hi, None, eps, step)
    sk.one_kind, sk.one_support = sk.one_kind[row], sk.one_support[row]
    sk.one_orientation = sk.one_orientation[row]
    sk.one_s = np.stack([s_lo, s_hi], 1)
    sk.one_ends = np.stack([e_lo, e_hi], 1).astype(np.int64)
    sk.one_blockers = blockers

