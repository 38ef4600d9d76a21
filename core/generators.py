"""Generators of the visibility skeleton: the scene's feature edges and feature vertices, and
when a line is tangent to them (paper §4; Durand et al. 1997; ε-robust after Duguet and
Drettakis 2002).

A 0-cell is a line through four generators (E4: four edges; VEE: a vertex and two edges; VV:
two vertices) that *grazes* each of them: near each tangency point the line does not enter the
solid and does not cross the surface. Blender scenes are neither closed nor in general
position, so the generators are not the raw mesh edges:

- vertices closer than ε are one *point*; edges with the same two points are one edge (the
  Cornell box's floor and walls are separate sheets whose borders coincide);
- collinear edges that meet at a point where nothing else happens (a subdivided wall's border)
  are one *feature edge*; the in-between vertices are not generators;
- faces that merely touch a feature (a box standing on the floor) are part of its star.

Around a feature edge the faces are half-planes ("rays" in the plane across the edge), each with
its normal. A line through the edge grazes it when every ray lies strictly on one side of the
line and the empty side is not solid (the back of the two faces that bound it, when they belong
to a closed mesh). This one rule makes convex silhouette edges generators, boundary edges of
open meshes generators from both sides, the edges of an open surface generators from the side
where they are ridges (behind it is free space too: a head open at the eyes), and flat edges
and the concave edges of closed meshes never generators (a room's corners seen from inside end
segments instead). Around a point the faces are angular sectors; a line through it grazes it
when the sectors, projected along the line, leave a gap, the line lies in no sector's plane and,
for a closed star, the line does not cross the surface there (nearest-feature pseudonormal
test): on a closed mesh neither direction goes behind the star, on an open one both or neither.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .halfedge import union_labels
from .workers import join_columns, map_blocks

TWO_PI = 2.0 * np.pi


def _dot(a, b):
    """Dot products over the last axis (broadcasting): einsum, several times faster than
    (a * b).sum(-1) on (M,3) rows."""
    return np.einsum("...j,...j->...", a, b)


def _norm(v):
    return np.sqrt(_dot(v, v))


def _unit(v):
    n = _norm(v)[..., None]
    return v / np.where(n > 0, n, 1.0)


def _cross(a, b):
    """np.cross over the last axis of (…,3) arrays (broadcasting): the same products and
    differences, so the same bits, without np.cross's axis moves and temporaries (about four
    times faster on 25,000 rows)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape[-1:] != (3,) or b.shape[-1:] != (3,):
        raise ValueError(f"_cross takes (…,3) arrays, not {a.shape} and {b.shape}")
    dt = np.result_type(a, b)          # (np.cross promotes both first, whatever their shapes)
    a, b = a.astype(dt, copy=False), b.astype(dt, copy=False)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dt)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def _cross1(a, b):
    """np.cross of two 3-vectors without its per-call overhead (the same products and
    differences, so the same result), for the per-edge and per-point loops."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def expand_ranges(lo, hi):
    """Every index in each range lo[i]..hi[i] (exclusive), flat: (range position i (n,),
    index (n,)), in range order. A CSR expansion: rows r of pointers ptr are
    ``expand_ranges(ptr[r], ptr[r + 1])``."""
    lo, hi = np.asarray(lo, np.int64), np.asarray(hi, np.int64)
    cnt = hi - lo
    q = np.repeat(np.arange(len(lo)), cnt)
    return q, np.repeat(lo - (np.cumsum(cnt) - cnt), cnt) + np.arange(len(q))


def unique_rows(a, return_inverse=False, return_counts=False):
    """``np.unique(a, axis=0, ...)`` of an integer array (N,k): the same sorted rows, inverse
    and counts, found by sorting one int64 per row (each row read as a mixed-radix number of
    its columns' spans), many times faster than numpy's sort of row records. Falls back to
    ``np.unique(axis=0)`` when those numbers would not fit in int64."""
    a = np.asarray(a)
    if a.ndim != 2 or not len(a) or not a.shape[1] or not np.issubdtype(a.dtype, np.integer):
        return np.unique(a, axis=0, return_inverse=return_inverse, return_counts=return_counts)
    a = a.astype(np.int64, copy=False)
    lo = a.min(0)
    span = (a.max(0) - lo + 1).tolist()
    total = 1
    for x in span:
        total *= int(x)
    if total >= 1 << 62:
        return np.unique(a, axis=0, return_inverse=return_inverse, return_counts=return_counts)
    code = np.zeros(len(a), np.int64)
    for k, x in enumerate(span):
        code *= x
        code += a[:, k] - lo[k]
    _, first, inv, cnt = np.unique(code, return_index=True, return_inverse=True, return_counts=True)
    out = (a[first],)
    if return_inverse:
        out += (inv.ravel(),)
    if return_counts:
        out += (cnt,)
    return out if len(out) > 1 else out[0]


def _perp(u):
    """A unit vector perpendicular to each u (…,3)."""
    a = np.where(np.abs(u[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    return _unit(_cross(u, a))


def polygon_boxes(verts, nv):
    """Bounding boxes (lo (N,3), hi (N,3)) of padded polygons ``verts`` (N,V,3) with ``nv`` corners."""
    real = (np.arange(verts.shape[1])[None, :] < nv[:, None])[..., None]
    return np.where(real, verts, np.inf).min(1), np.where(real, verts, -np.inf).max(1)


def overlapping_boxes(alo, ahi, blo, bhi, pad=0.0, per_box=64, budget=2_000_000):
    """Every pair (i, j) of a box of A (alo, ahi (NA,3)) grown by ``pad`` and a box of B (blo,
    bhi (NB,3)) that meet (closed: blo[j] <= ahi[i] + pad and bhi[j] >= alo[i] - pad on every
    axis), sorted by i, then j. The boxes are binned in a grid of cells the size of the median
    box (of those that are not points): those that span at most ``per_box`` cells meet the
    others of each cell they reach,
    the larger ones are tested against every box of the other set. A subdivided room's tiles
    (or the points on them) then meet their neighbours only, not every tile of the walls square
    to one axis. The pairs are formed in blocks of about ``budget``."""
    z = np.zeros(0, np.int64)
    # (empty boxes, lo > hi, as of a polygon without corners, meet nothing)
    ra = np.flatnonzero(np.all(alo <= ahi, axis=1))
    rb = np.flatnonzero(np.all(blo <= bhi, axis=1))
    if len(ra) < len(alo) or len(rb) < len(blo):
        i, j = overlapping_boxes(alo[ra], ahi[ra], blo[rb], bhi[rb], pad, per_box, budget)
        return ra[i], rb[j]
    NA, NB = len(alo), len(blo)
    if not NA or not NB:
        return z, z
    # the median of the boxes that are not points (points in pieces: A's are all points; the
    # sizes before the pad, which would make points boxes), and a cell no smaller than the
    # scene's rounding
    ext = np.concatenate([(ahi - alo).max(1), (bhi - blo).max(1)])
    alo, ahi = alo - pad, ahi + pad
    every = np.concatenate([alo, ahi, blo, bhi])
    origin = every.min(0)
    floor = 1e-9 * float(np.ptp(every, axis=0).max())
    wide = ext[ext > floor]
    h = max(float(np.median(wide)) if len(wide) else 0.0, floor, 1e-300)

    def cells(lo, hi):
        c0 = np.floor((lo - origin) / h).astype(np.int64)
        n = np.floor((hi - origin) / h).astype(np.int64) - c0 + 1
        many = n.astype(float).prod(1) > per_box          # (in float: a floor in cells of a pebble)
        small = np.flatnonzero(~many)
        p, k = expand_ranges(np.zeros(len(small), np.int64), n[small].prod(1))
        p = small[p]
        nn = n[p]
        key = c0[p] + np.stack([k % nn[:, 0], (k // nn[:, 0]) % nn[:, 1], k // (nn[:, 0] * nn[:, 1])], 1)
        return p, key, np.flatnonzero(many)

    pa, ka, abig = cells(alo, ahi)
    pb, kb, bbig = cells(blo, bhi)
    span = np.maximum(ka.max(0, initial=0), kb.max(0, initial=0)) + 1
    cid = lambda k: (k[:, 0] * span[1] + k[:, 1]) * span[2] + k[:, 2]
    ca, cb = cid(ka), cid(kb)
    ob = np.argsort(cb, kind="stable")
    cb, pb = cb[ob], pb[ob]
    s, e = np.searchsorted(cb, ca, "left"), np.searchsorted(cb, ca, "right")

    def meet(i, j):
        return np.all((blo[j] <= ahi[i]) & (bhi[j] >= alo[i]), axis=1)

    keys = []
    cum = np.cumsum(e - s)
    s0 = 0
    while s0 < len(ca):
        s1 = min(max(int(np.searchsorted(cum, (cum[s0 - 1] if s0 else 0) + budget, side="right")), s0 + 1), len(ca))
        r, k = expand_ranges(s[s0:s1], e[s0:s1])
        i, j = pa[s0 + r], pb[k]
        ok = meet(i, j)
        keys.append(i[ok] * NB + j[ok])
        s0 = s1
    out = [np.unique(np.concatenate(keys)) if keys else z]
    # the large boxes of either set against every box of the other (a large A and a large B
    # once: from A's side)
    small_a = np.ones(NA, bool)
    small_a[abig] = False
    for big, n_other, from_a in ((abig, NB, True), (bbig, NA, False)):
        step = max(1, budget // max(n_other, 1))
        for b0 in range(0, len(big), step):
            q = big[b0:b0 + step]
            if from_a:
                ok = np.all((blo[None] <= ahi[q][:, None]) & (bhi[None] >= alo[q][:, None]), axis=2)
                x, y = np.nonzero(ok)
                out.append(q[x] * NB + y)
            else:
                ok = np.all((blo[q][:, None] <= ahi[None]) & (bhi[q][:, None] >= alo[None]), axis=2)
                ok &= small_a[None]
                x, y = np.nonzero(ok)
                out.append(y * NB + q[x])
    key = np.unique(np.concatenate(out))
    return key // NB, key % NB


def _piece_sides(scene):
    """Per convex piece and corner k, the side from corner k to k+1 as (corner (P,V,3), its
    inward unit normal in the piece's plane (P,V,3), n × (b − a) / |b − a|): (x − a)·normal is
    the signed distance of x from that side's line, inside positive. Zero past a piece's
    corners. Cached on the scene."""
    cached = getattr(scene, "_piece_side_table", None)
    if cached is not None and cached[0] is scene.piece_verts:
        return cached[1]
    pv, nv = scene.piece_verts, scene.piece_nv
    V = pv.shape[1]
    nxt = (np.arange(V)[None, :] + 1) % np.maximum(nv, 1)[:, None]
    d = np.take_along_axis(pv, nxt[:, :, None], axis=1) - pv
    m = _cross(scene.piece_normals[:, None, :], d) / np.maximum(_norm(d), 1e-300)[..., None]
    m[np.arange(V)[None, :] >= nv[:, None]] = 0.0
    out = (pv, np.ascontiguousarray(m))
    scene._piece_side_table = (scene.piece_verts, out)
    return out


def points_in_pieces(scene, x, pieces, tol):
    """(M,) bool: x (M,3) inside convex piece ``pieces`` (M,), within ``tol`` of its sides,
    and in its plane within ``tol``. Mesh edges and diagonals between pieces are treated alike
    here (see :func:`inside_face_strictly`)."""
    corner, normal = _piece_sides(scene)
    nv = scene.piece_nv[pieces]
    ok = np.abs(_dot(scene.piece_normals[pieces], x) - scene.piece_offsets[pieces]) <= tol
    for k in range(corner.shape[1]):
        active = k < nv
        ok &= ~active | (_dot(x - corner[pieces, k], normal[pieces, k]) >= -tol)
    return ok


def inside_face_strictly(scene, x, pieces, tol):
    """(M,) bool: x inside convex piece, farther than ``tol`` from every *mesh* edge of the piece
    (diagonals between pieces of one face do not count as edges) and from its corners (always
    vertices of the face), within ``tol`` of its plane."""
    corner, normal = _piece_sides(scene)
    nv = scene.piece_nv[pieces]
    pe = scene.piece_edge[pieces]
    ok = np.abs(_dot(scene.piece_normals[pieces], x) - scene.piece_offsets[pieces]) <= tol
    for k in range(corner.shape[1]):
        active = k < nv
        w = x - corner[pieces, k]
        need = np.where(pe[:, k] >= 0, tol, -tol)
        ok &= ~active | (_dot(w, normal[pieces, k]) > need)
        # every piece corner is a vertex of the face: near it is not inside
        ok &= ~active | (_norm(w) > tol)
    return ok


def _in_plane_pairs(scene, x, tol):
    """Pairs (i, piece), sorted, with point x[i] in the closed convex piece (within tol): the
    piece's box first (:func:`overlapping_boxes`; a flat subdivided wall puts every point of
    it in the plane of every piece), then its plane, then its sides."""
    lo, hi = polygon_boxes(scene.piece_verts, scene.piece_nv)
    I, J = overlapping_boxes(x, x, lo - tol, hi + tol)

    def block(r0, b):
        i, j = I[r0:r0 + b], J[r0:r0 + b]
        on = np.abs(np.einsum("md,md->m", x[i], scene.piece_normals[j]) - scene.piece_offsets[j]) <= tol
        i, j = i[on], j[on]
        keep = points_in_pieces(scene, x[i], j, tol) if len(i) else np.zeros(0, bool)
        return i[keep], j[keep]

    z = np.zeros(0, np.int64)
    return join_columns(map_blocks(block, len(I), 1_000_000), (z, z))


@dataclass
class Generators:
    """Feature edges and points of a scene, with what tangency needs.

    Edges (E): ``edge_p`` (E,2) point ids, ``edge_a``/``edge_b`` (E,3) ends, ``edge_u`` unit
    direction, ``edge_len``; ``edge_halfedges`` list of mesh half-edge arrays; ``edge_faces``
    list of face arrays (incident and touching); ``edge_x``/``edge_y`` the cross-section frame,
    ``edge_gap0``/``edge_gap`` the largest empty angular sector, ``edge_generator`` whether a
    line can graze the edge at all. Points (Q): ``point_pos`` (Q,3), ``point_vertices`` list of
    mesh vertex ids, sectors ``sec_a``/``sec_b``/``sec_n`` (Q,K,3) with ``sec_valid`` (Q,K),
    ``point_closed``, ``point_generator``; ``vertex_point`` (N,) point of each mesh vertex (-1
    for a vertex that lies inside a feature edge or is unused)."""

    edge_p: np.ndarray
    edge_a: np.ndarray
    edge_b: np.ndarray
    edge_u: np.ndarray
    edge_len: np.ndarray
    edge_halfedges: list
    edge_faces: list
    edge_x: np.ndarray
    edge_y: np.ndarray
    edge_gap0: np.ndarray
    edge_gap: np.ndarray
    edge_generator: np.ndarray
    point_pos: np.ndarray
    point_vertices: list
    point_faces: list
    sec_a: np.ndarray
    sec_b: np.ndarray
    sec_n: np.ndarray
    sec_valid: np.ndarray
    ray_dir: np.ndarray          # (Q,R,3) unique star rays of each point
    ray_pn: np.ndarray           # (Q,R,3) their pseudonormals
    ray_valid: np.ndarray
    point_pn: np.ndarray         # (Q,3) angle-weighted vertex pseudonormal
    point_closed: np.ndarray
    point_solid: np.ndarray      # (Q,) closed star of a closed component: a solid behind it
    point_generator: np.ndarray
    vertex_point: np.ndarray
    edge_convex: np.ndarray      # (E,) convex closed component of the edge, -1 for none
    point_convex: np.ndarray     # (Q,)
    tau: float

    @property
    def n_edges(self) -> int:
        return len(self.edge_a)

    @property
    def n_points(self) -> int:
        return len(self.point_pos)

    # ------------------------------------------------------------------ tangency
    def edge_tangent(self, e, d):
        """(M,) bool: the lines of direction d (M,3) through feature edges e (M,) graze them."""
        d = _unit(d)
        th = np.arctan2(_dot(d, self.edge_y[e]), _dot(d, self.edge_x[e]))
        phi = np.mod(th - self.edge_gap0[e], np.pi)
        along = np.abs(_dot(d, self.edge_u[e])) < 1.0 - self.tau
        return (self.edge_generator[e] & along & (phi > self.tau)
                & (phi < self.edge_gap[e] - np.pi - self.tau))

    def point_tangent(self, q, d):
        """(M,) bool: the lines of direction d (M,3) through points q (M,) graze them. A vertex
        of a convex solid takes :meth:`_tangent_convex`, any other point :meth:`_tangent_star`."""
        q = np.asarray(q, np.int64)
        d = _unit(d)
        out = np.zeros(len(q), bool)
        conv = self.point_convex[q] >= 0
        if conv.any():
            out[conv] = self._tangent_convex(q[conv], d[conv])
        if (~conv).any():
            out[~conv] = self._tangent_star(q[~conv], d[~conv])
        return out

    def _tangent_convex(self, q, d):
        """A vertex of a convex solid: the solid's tangent cone there is {x: n·x <= 0} over the
        faces' outward normals, so the line grazes when it lies in no face plane and neither
        direction is strictly inside the cone. The normals' orientation is read once per point
        from the general test (:meth:`_enters_solid` on the cone's central direction)."""
        n, valid = self.sec_n[q], self.sec_valid[q]
        nd = _dot(n, d[:, None]) * self._convex_sign()[q][:, None]
        ok = self.point_generator[q] & ~np.any(valid & (np.abs(nd) <= self.tau), axis=1)
        ok &= ~np.all(~valid | (nd < 0), axis=1) & ~np.all(~valid | (nd > 0), axis=1)
        return ok

    def _convex_sign(self):
        """(Q,) +1 where the sector normals of a convex point face out of its solid, -1 where in."""
        if getattr(self, "_csign", None) is None:
            sign = np.ones(self.n_points)
            q = np.flatnonzero(self.point_convex >= 0)
            if len(q):
                c = -(np.where(self.sec_valid[q][..., None], self.sec_n[q], 0.0)).sum(1)
                sign[q] = np.where(self._enters_solid(q, _unit(c)), 1.0, -1.0)
            self._csign = sign
        return self._csign

    def _tangent_star(self, q, d):
        """Any point: no face plane through the line, the projected sectors leave a gap, and
        (closed star) the line does not cross the surface there: neither direction behind the
        star of a closed mesh, both or neither behind an open one's (nearest-feature test).
        Rows are taken by their point's number of sectors, so each works on its own sectors
        only (the sectors are packed first; the padding never counts)."""
        if getattr(self, "_sec_count", None) is None:
            self._sec_count = self.sec_valid.sum(1)
        kq = self._sec_count[q]
        out = np.zeros(len(q), bool)
        for k in np.unique(kq):
            r = np.flatnonzero(kq == k)
            out[r] = self._tangent_star_k(q[r], d[r], max(int(k), 1))
        return out

    def _tangent_star_k(self, q, d, k):
        """:meth:`_tangent_star` for points with at most k sectors."""
        tau = self.tau
        a, b, n, valid = self.sec_a[q, :k], self.sec_b[q, :k], self.sec_n[q, :k], self.sec_valid[q, :k]
        nd = (n * d[:, None]).sum(2)
        ok = self.point_generator[q] & ~np.any(valid & (np.abs(nd) <= tau), axis=1)
        # projected sectors must leave a gap (otherwise the line pierces the surface here)
        x = _perp(d)
        y = _cross(d, x)
        ang = lambda v: np.arctan2((v * y[:, None]).sum(2), (v * x[:, None]).sum(2))
        ta, tb = ang(a), ang(b)
        alpha = np.mod(tb - ta, TWO_PI)
        start = np.where(nd > 0, ta, tb)
        span = np.where(nd > 0, alpha, TWO_PI - alpha)
        span = np.where(valid, span, -1.0)
        ends = start + span + tau                                   # probe just past each end
        rel = np.mod(ends[:, :, None] - start[:, None, :], TWO_PI)  # (M,K,K)
        covered = np.any(rel < span[:, None, :], axis=2)
        gap = np.any(valid & ~covered, axis=1)
        ok &= gap
        # the solid test only where the line is still a candidate
        m = np.flatnonzero(ok & self.point_closed[q])
        if len(m):
            fwd, back = self._enters_solid(q[m], d[m], k), self._enters_solid(q[m], -d[m], k)
            # behind a closed solid's star neither way may go; behind an open surface's star
            # (free space there too) both ways or neither: the line does not cross the surface
            ok[m] = np.where(self.point_solid[q[m]], ~(fwd | back), fwd == back)
        return ok

    def _enters_solid(self, q, d, k=None):
        """(M,) bool: p + d is behind the star of closed point q (nearest-feature test); k:
        the points have at most k sectors (None: any number)."""
        s = slice(None) if k is None else slice(0, k)
        a, b, n, valid = self.sec_a[q, s], self.sec_b[q, s], self.sec_n[q, s], self.sec_valid[q, s]
        nd = (n * d[:, None]).sum(2)
        dp = d[:, None] - nd[..., None] * n
        # dp within the sector (ccw from a to b around n)?
        inside = ((_cross(a, dp) * n).sum(2) >= 0) & ((_cross(dp, b) * n).sum(2) >= 0)
        convex = (_cross(a, b) * n).sum(2) >= 0
        inside = np.where(convex, inside, ((_cross(a, dp) * n).sum(2) >= 0) | ((_cross(dp, b) * n).sum(2) >= 0))
        dist_s = np.where(valid & inside, np.abs(nd), np.inf)
        r, rpn, rv = self.ray_dir[q], self.ray_pn[q], self.ray_valid[q]
        dr = (r * d[:, None]).sum(2)
        dist_r = np.where(rv & (dr > 0), np.sqrt(np.maximum(1 - dr * dr, 0)), np.inf)
        ks = np.argmin(dist_s, axis=1)
        kr = np.argmin(dist_r, axis=1)
        rows = np.arange(len(q))
        ds, drr = dist_s[rows, ks], dist_r[rows, kr]
        sign_s = nd[rows, ks]
        sign_r = (rpn[rows, kr] * d).sum(1)
        sign_v = (self.point_pn[q] * d).sum(1)
        best = np.where(ds <= drr, np.where(ds <= 1.0, sign_s, sign_v), np.where(drr <= 1.0, sign_r, sign_v))
        return best < 0


def build_generators(scene, epsilon=None) -> Generators:
    """Feature edges and points of ``scene`` (a :class:`core.Scene`), ε-merged."""
    eps = float(epsilon if epsilon is not None else scene.epsilon)
    tau = max(eps / scene.size, 1e-12)
    V, mesh = scene.vertices, scene.mesh
    used = np.unique(mesh.start)
    key = np.round(V[used] / (2.0 * eps)).astype(np.int64)
    _, pid_used, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()
    vpoint = np.full(len(V), -1, np.int64)
    vpoint[used] = inv
    P = V[used][pid_used]                               # point positions (first vertex)
    Q0 = len(P)

    # ---------------------------------------------------------------- raw undirected edges
    h0, h1 = vpoint[mesh.start], vpoint[mesh.end]
    H = np.flatnonzero(h0 != h1)
    lo, hi = np.minimum(h0[H], h1[H]), np.maximum(h0[H], h1[H])
    ek = lo * Q0 + hi
    uniq, raw_of = np.unique(ek, return_inverse=True)
    R = len(uniq)
    rlo, rhi = uniq // Q0, uniq % Q0
    rU = _unit(P[rhi] - P[rlo])
    hu = _unit(P[h1[H]] - P[h0[H]])
    hn = scene.face_normals[mesh.left[H]]
    hw = _unit(_cross(hn, hu))                        # into the face
    # contact faces: a face whose closure holds the edge but that is not incident to it
    mid = 0.5 * (P[rlo] + P[rhi])
    ci, cp = _in_plane_pairs(scene, mid, eps)
    cf = scene.piece_face[cp]
    inc = {(int(r), int(f)) for r, f in zip(raw_of, mesh.left[H])}
    ends_in = (np.abs((scene.piece_normals[cp] * P[rlo[ci]]).sum(1) - scene.piece_offsets[cp]) <= eps) & \
              (np.abs((scene.piece_normals[cp] * P[rhi[ci]]).sum(1) - scene.piece_offsets[cp]) <= eps)
    keep = ends_in & np.array([(int(r), int(f)) not in inc for r, f in zip(ci, cf)], bool)
    ci, cp, cf = ci[keep], cp[keep], cf[keep]
    c_rays = []                                         # (raw, w, n, face)
    if len(ci):
        wc = _unit(_cross(scene.piece_normals[cp], rU[ci]))
        step = 10.0 * eps
        for sgn in (1.0, -1.0):
            ins = points_in_pieces(scene, mid[ci] + sgn * step * wc, cp, eps)
            for r, w, f in zip(ci[ins], sgn * wc[ins], cf[ins]):
                c_rays.append((int(r), w, scene.face_normals[f], int(f)))
    # rays of each raw edge: (w, n) per incident face, then per contact face (deduplicated)
    raw_rays = [[] for _ in range(R)]
    raw_faces = [set() for _ in range(R)]
    raw_half = [[] for _ in range(R)]
    for i, r in enumerate(raw_of):
        raw_rays[r].append((hw[i], hn[i]))
        raw_faces[r].add(int(mesh.left[H[i]]))
        raw_half[r].append(int(H[i]))
    incident = [set(fs) for fs in raw_faces]
    for r, w, n, f in c_rays:
        if f not in incident[r]:
            # one contact face may hold the edge on both sides; a convex piece per side
            dup = any(np.allclose(w, w2, atol=1e-9) and np.allclose(n, n2, atol=1e-9) for w2, n2 in raw_rays[r])
            if not dup:
                raw_rays[r].append((w, n))
        raw_faces[r].add(f)

    def signature(r):
        return tuple(sorted((tuple(np.round(w, 6)), tuple(np.round(n, 6))) for w, n in raw_rays[r]))

    def flat(r):
        rr = raw_rays[r]
        return (len(rr) == 2 and np.dot(rr[0][0], rr[1][0]) < -1 + 1e-9
                and np.dot(rr[0][1], rr[1][1]) > 1 - 1e-9)

    raw_flat = np.array([flat(r) for r in range(R)], bool)
    # ---------------------------------------------------------------- merge collinear chains
    inc_raw = [[] for _ in range(Q0)]
    for r in range(R):
        inc_raw[rlo[r]].append(r)
        inc_raw[rhi[r]].append(r)
    chain_interior = np.zeros(Q0, bool)
    merge = []                                          # pairs of raw edges one chain

    for q in range(Q0):
        nonflat = [r for r in inc_raw[q] if not raw_flat[r]]
        if len(nonflat) != 2:
            continue
        r1, r2 = nonflat
        d1 = P[rhi[r1] if rlo[r1] == q else rlo[r1]] - P[q]
        d2 = P[rhi[r2] if rlo[r2] == q else rlo[r2]] - P[q]
        if _unit(d1) @ _unit(d2) > -1 + 1e-10 or signature(r1) != signature(r2):
            continue
        sig_n = [n for _, n in raw_rays[r1]]
        sig_w = [w for w, _ in raw_rays[r1]]
        ok = True
        for r in inc_raw[q]:
            if r in nonflat:
                continue
            dr = _unit(P[rhi[r] if rlo[r] == q else rlo[r]] - P[q])
            n_r = raw_rays[r][0][1]
            if not any(abs(n_r @ n) > 1 - 1e-9 and dr @ w > 0 for n, w in zip(sig_n, sig_w)):
                ok = False
                break
        if ok:
            chain_interior[q] = True
            merge.append((r1, r2))
    mr = np.array(merge, np.int64).reshape(-1, 2)
    feat_of_raw = union_labels(R, mr[:, 0], mr[:, 1])
    E = int(feat_of_raw.max()) + 1 if R else 0
    # ends of each feature: its raw-edge points that are not chain interiors
    edge_p = np.full((E, 2), -1, np.int64)
    members = [[] for _ in range(E)]
    for r in range(R):
        members[feat_of_raw[r]].append(r)
    edge_halfedges, edge_faces = [], []
    rays_w, rays_n = [], []
    for f, rs in enumerate(members):
        pts = [q for r in rs for q in (rlo[r], rhi[r]) if not chain_interior[q]]
        pts = sorted(set(pts))
        if len(pts) != 2:       # a closed collinear loop cannot happen; keep the raw ends
            pts = [rlo[rs[0]], rhi[rs[0]]]
        edge_p[f] = pts
        edge_halfedges.append(np.array(sorted(h for r in rs for h in raw_half[r]), np.int64))
        edge_faces.append(np.array(sorted(set().union(*[raw_faces[r] for r in rs])), np.int64))
        rays_w.append(np.array([w for w, _ in raw_rays[rs[0]]]))
        rays_n.append(np.array([n for _, n in raw_rays[rs[0]]]))
    ea, eb = P[edge_p[:, 0]], P[edge_p[:, 1]]
    eu = _unit(eb - ea)
    elen = np.linalg.norm(eb - ea, axis=1)
    ex = np.zeros((E, 3))
    ey = np.zeros((E, 3))
    g0 = np.zeros(E)
    gap = np.zeros(E)
    egen = np.zeros(E, bool)
    # connected components of faces (through shared mesh edges), closed or open: only a closed
    # one has a solid behind its faces; both sides of an open one (a sheet, a head open at the
    # eyes and the neck) are free space
    fcomp, closed_comp = mesh.components(scene.n_faces)

    def all_closed(face_lists):
        """(n,) bool: each list of faces is not empty and lies on closed components only."""
        n = np.array([len(fs) for fs in face_lists], np.int64)
        flat = np.concatenate(face_lists).astype(np.int64) if n.sum() else np.zeros(0, np.int64)
        bad = np.bincount(np.repeat(np.arange(len(n)), n), weights=~closed_comp[fcomp[flat]], minlength=len(n))
        return (n > 0) & (bad == 0)

    edge_solid = all_closed(edge_faces)
    for f in range(E):
        w, n, u = rays_w[f], rays_n[f], eu[f]
        w = _unit(w - np.outer(w @ u, u))
        x = w[0]
        y = _cross1(u, x)
        th = np.mod(np.arctan2(w @ y, w @ x), TWO_PI)
        order = np.argsort(th)
        ths = th[order]
        gaps = np.diff(np.concatenate([ths, ths[:1] + TWO_PI]))
        k = int(np.argmax(gaps))
        ia, ib = order[k], order[(k + 1) % len(order)]
        # the empty sector runs ccw from ray ia to ray ib; solid when both faces turn their
        # backs to it and a closed solid lies there (behind an open surface is free space,
        # where the edge is a ridge seen from behind)
        sa = n[ia] @ _cross1(u, w[ia])
        sb = n[ib] @ _cross1(u, w[ib])
        solid = (sa < 0) and (sb > 0) and edge_solid[f] if len(order) > 1 else False
        ex[f], ey[f], g0[f], gap[f] = x, y, ths[k], gaps[k]
        egen[f] = (gaps[k] > np.pi + tau) and not solid

    # ---------------------------------------------------------------- points and their stars
    prev = np.empty(len(mesh), np.int64)
    prev[mesh.next] = np.arange(len(mesh))
    keepq = np.flatnonzero(~chain_interior)
    newid = np.full(Q0, -1, np.int64)
    newid[keepq] = np.arange(len(keepq))
    Q = len(keepq)
    sectors = [[] for _ in range(Q)]                   # (a, b, n, face, ray ids)
    for h in range(len(mesh)):
        q = newid[h0[h]] if h0[h] >= 0 else -1
        if q < 0:
            continue
        pa, pb = h1[h], h0[prev[h]]
        if pa == h0[h] or pb == h0[h]:
            continue
        p = P[h0[h]]
        a, b = _unit(P[pa] - p), _unit(P[pb] - p)
        f = int(mesh.left[h])
        sectors[q].append((a, b, scene.face_normals[f], f, int(pa), int(pb)))
    pierced = np.zeros(Q, bool)
    contact = np.zeros(Q, bool)
    qi, qp = _in_plane_pairs(scene, P[keepq], eps)
    for i, pc in zip(qi, qp):
        f = int(scene.piece_face[pc])
        if any(s[3] == f for s in sectors[i]):
            continue
        x = P[keepq[i]]
        strict = inside_face_strictly(scene, x[None], np.array([pc]), eps)[0]
        if strict:
            pierced[i] = True
            continue
        # on an edge of the face (not at one of its corners): a half-plane sector
        hs = mesh.face_edges(f)
        for h in hs:
            s0, s1 = V[mesh.start[h]], V[mesh.end[h]]
            u = _unit(s1 - s0)
            off = x - s0
            t = off @ u
            if np.linalg.norm(off - t * u) <= eps and eps < t < np.linalg.norm(s1 - s0) - eps:
                sectors[i].append((u, -u, scene.face_normals[f], f, -1 - 2 * int(h), -2 - 2 * int(h)))
                contact[i] = True
    K = max([len(s) for s in sectors] + [1])
    sa = np.zeros((Q, K, 3))
    sb = np.zeros((Q, K, 3))
    sn = np.zeros((Q, K, 3))
    sv = np.zeros((Q, K), bool)
    rd = np.zeros((Q, 2 * K, 3))
    rpn = np.zeros((Q, 2 * K, 3))
    rv = np.zeros((Q, 2 * K), bool)
    ppn = np.zeros((Q, 3))
    closed = np.zeros(Q, bool)
    qgen = np.zeros(Q, bool)
    point_faces = []
    # points at the end of a generator edge (edge_p holds ids in keepq's numbering, -1 none)
    gen_end = np.zeros(int(max(edge_p.max(initial=-1), keepq.max(initial=-1))) + 2, bool)
    gen_end[edge_p[egen].ravel()] = True
    gen_end[-1] = False
    for i, ss in enumerate(sectors):
        point_faces.append(np.array(sorted({s[3] for s in ss}), np.int64))
        if not ss:
            continue
        for k, (a, b, n, f, ra, rb) in enumerate(ss):
            sa[i, k], sb[i, k], sn[i, k], sv[i, k] = a, b, n, True
            ang = np.arctan2(_cross1(a, b) @ n, a @ b) % TWO_PI
            ppn[i] += ang * n
        ids = {}
        count_a, count_b = {}, {}
        for a, b, n, f, ra, rb in ss:
            for rid, dvec in ((ra, a), (rb, b)):
                if rid not in ids:
                    ids[rid] = len(ids)
                    rd[i, ids[rid]] = dvec
                    rv[i, ids[rid]] = True
                rpn[i, ids[rid]] += n
            count_a[ra] = count_a.get(ra, 0) + 1
            count_b[rb] = count_b.get(rb, 0) + 1
        closed[i] = (not contact[i]) and all(count_a.get(r, 0) == 1 and count_b.get(r, 0) == 1 for r in ids)
        # a full disk of sectors in one plane means every line through the point crosses it
        normals = np.array([s[2] for s in ss])
        angs = np.array([np.arctan2(_cross1(s[0], s[1]) @ s[2], s[0] @ s[1]) % TWO_PI for s in ss])
        full = False
        for n in normals:
            same = np.abs(normals @ n) > 1 - 1e-9
            if angs[same].sum() >= TWO_PI - 1e-6:
                full = True
                break
        incident_gen = bool(gen_end[keepq[i]])
        qgen[i] = not pierced[i] and not full and (incident_gen or not closed[i])
    rpn = _unit(rpn)
    ppn = _unit(ppn)
    psolid = closed & all_closed(point_faces)
    # connected components of faces (through shared mesh edges); a closed component whose
    # edges are all convex generators is a convex polyhedron: a line that is not in one of its
    # face planes grazes it at most once, so two of its generators never share a 0-cell
    ecomp = np.array([fcomp[mesh.left[hs[0]]] for hs in edge_halfedges], np.int64)
    convex_comp = closed_comp.copy()
    np.logical_and.at(convex_comp, ecomp, egen & np.array([len(hs) == 2 for hs in edge_halfedges]))
    # faces touched by another component (a box on the floor) make it not simply convex
    for f_, faces_ in enumerate(edge_faces):
        if len(np.unique(fcomp[faces_])) > 1:
            convex_comp[fcomp[faces_]] = False
    edge_convex = np.where(convex_comp[ecomp], ecomp, -1)
    point_convex = np.full(Q, -1, np.int64)
    for i, pf in enumerate(point_faces):
        cs = np.unique(fcomp[pf]) if len(pf) else []
        if len(cs) == 1 and convex_comp[cs[0]]:
            point_convex[i] = cs[0]
    vpoint_out = np.where(vpoint >= 0, newid[np.maximum(vpoint, 0)], -1)
    pverts = [[] for _ in range(Q)]
    for v in np.flatnonzero(vpoint_out >= 0):
        pverts[vpoint_out[v]].append(int(v))
    return Generators(
        edge_p=newid[edge_p], edge_a=ea, edge_b=eb, edge_u=eu, edge_len=elen,
        edge_halfedges=edge_halfedges, edge_faces=edge_faces, edge_x=ex, edge_y=ey,
        edge_gap0=g0, edge_gap=gap, edge_generator=egen, edge_convex=edge_convex,
        point_convex=point_convex,
        point_pos=P[keepq], point_vertices=[np.array(p, np.int64) for p in pverts],
        point_faces=point_faces, sec_a=sa, sec_b=sb, sec_n=sn, sec_valid=sv,
        ray_dir=rd, ray_pn=rpn, ray_valid=rv, point_pn=ppn, point_closed=closed,
        point_solid=psolid,
        point_generator=qgen, vertex_point=vpoint_out, tau=tau)
