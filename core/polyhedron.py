"""The visibility polyhedron V_P of a point (paper §5.1, §6.1): all V-cells at P.

A V-cell (upface, P, downface, {∂i}) is the family of maximal free segments through P between
two blockers. For a point on a surface the up blocker is its own face (every direction below
the horizon enters it at once), so V_P is the set of visible regions of the other faces, each
bounded by closed loops of VE half-cells.

Construction follows Fig. 5. core.shaft and core.region give, for every face, the oriented
boundary pieces of its visible part; each piece is a VE half-cell (upface, P, e, downface,
start, end) where e is the scene edge that P sees the boundary along (the face's own edge, or
the occluding edge). FormLoops chains them end to start per blocker pair; winding (sum of turning
angles) separates outer loops from holes; a plane ray (Jordan curve theorem) puts each hole in
its outer loop. Degenerate 0-cells where several chains meet are resolved by a bijection
(§5.2): each incoming half-cell is followed by the first outgoing one clockwise from where it
came, ties by stable id.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .clip import clip_halfspace, polygon_area_2d
from .generators import expand_ranges, overlapping_boxes
from .lambert import edge_terms
from .polygons import plane_frame, plane_frames
from .region import coincidence_tolerance, extent, narrow_thin, thin_loop, thin_polygons, union_boundary
from .shaft import CLIP_SHAFT, OccluderPool, ProjectedOccluders, project_occluders, reverse_rows

#: special values of VEHalfCell.e (scene half-edges are >= 0; light edges follow them)
DIAGONAL = -1          # seam between convex pieces of one face (a boundary where the one across is hidden)
HORIZON = -2           # the plane of P's own face: the up blocker's own boundary
INTERSECTION = -3      # an occluder passing through the blocker face

#: the label a crease of a face seen folded gets in the occluder pool while the pieces are
#: made (a diagonal that is a boundary, not a seam, behind P as in front); DIAGONAL after
CREASE = -6

#: the label a seam piece (a side of a target along its face's convex split) gets from
#: :func:`_pieces`, until :func:`_open_seams` keeps what of it no piece across the seam covers
SEAM_SIDE = -7

#: a VEHalfCell.upface value (not an e label): the up blocker of a vertex's segments that
#: start at it, its own solid behind it (core.vertex_cells)
OWN = -4


@dataclass
class VEHalfCell:
    """Segments through P grazing edge e, ending on ``downface`` (paper eq. 1).

    start, end: (3,) where the boundary piece begins and ends on the down blocker, oriented so
    that the V-cell is on the left seen from P (outer loops counter-clockwise). ``e`` is a
    scene half-edge index (>= 0), a light edge (>= len(scene.mesh)), or HORIZON/INTERSECTION.
    ``forward`` tells whether start->end runs along e's own direction.
    """

    upface: int
    v: np.ndarray
    e: int
    downface: int
    start: np.ndarray
    end: np.ndarray
    forward: bool
    id: int


@dataclass
class VCell:
    """(upface, v, downface, {∂i}): ``boundaries[0]`` is the outer loop, the rest are holes."""

    upface: int
    v: np.ndarray
    downface: int
    boundaries: list = field(default_factory=list)
    #: key of the 2-D frame its loops are in (``VisibilityPolyhedron.frames``): downface, or
    #: one piece of it where a non-planar face is seen too widely for one frame
    frame: int = -1


def _point_in_loops(pt2, loops2):
    """Crossing-number parity of a 2-D point against a set of closed 2-D loops."""
    inside = False
    for L in loops2:
        a, b = L, np.roll(L, -1, axis=0)
        cond = (a[:, 1] > pt2[1]) != (b[:, 1] > pt2[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x = a[:, 0] + (pt2[1] - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        inside ^= bool(np.count_nonzero(cond & (x > pt2[0])) % 2)
    return inside


def own_faces(scene, point, tol=None):
    """Faces whose closed polygon contains ``point`` (within ε): (k,) face indices, by the
    convex pieces (a point is in a convex piece when it is in its plane and on the inner side
    of every edge, within ε)."""
    return np.unique(scene.piece_face[own_pieces(scene, point, tol)])


def own_pieces(scene, point, tol=None):
    """The convex pieces (rows of ``scene.piece_*``) whose closed polygon contains ``point``
    within ε, in increasing order."""
    eps = scene.epsilon if tol is None else tol
    n, V, nv = scene.piece_normals, scene.piece_verts, scene.piece_nv
    cand = np.flatnonzero(np.abs(n @ point - scene.piece_offsets) <= eps)
    if len(cand) == 0:
        return np.zeros(0, np.int64)
    A = V[cand]
    nxt = (np.arange(V.shape[1])[None, :] + 1) % nv[cand][:, None]
    B = np.take_along_axis(A, nxt[:, :, None], axis=1)
    e = B - A
    inward = np.cross(n[cand][:, None, :], e)                 # points into a CCW piece
    L = np.linalg.norm(e, axis=-1)
    dist = ((point - A) * inward).sum(-1) / np.where(L > 0, L, 1.0)
    valid = np.arange(V.shape[1])[None, :] < nv[cand][:, None]
    inside = np.all(np.where(valid & (L > 0), dist >= -eps, True), axis=1)
    return cand[inside]


def targets_and_pool(scene, include_lights=True):
    """Convex target/occluder polygons: the scene's pieces, then the lights (as faces F + l).

    Returns (verts (T,K,3), nv, face id, normals, offsets, edge labels (T,K)) and the pool."""
    F, H = scene.n_faces, len(scene.mesh)
    verts, nv, face = scene.piece_verts, scene.piece_nv, scene.piece_face
    normals, offsets, labels = scene.piece_normals, scene.piece_offsets, scene.piece_edge
    if include_lights and scene.lights:
        K = max(verts.shape[1], max(len(l.corners) for l in scene.lights))
        lv = np.zeros((len(scene.lights), K, 3))
        ll = np.full((len(scene.lights), K), -1, np.int64)
        base = H
        for i, l in enumerate(scene.lights):
            lv[i, : len(l.corners)] = l.corners
            ll[i, : len(l.corners)] = base + np.arange(len(l.corners))
            base += len(l.corners)
        verts = np.concatenate([np.pad(verts, ((0, 0), (0, K - verts.shape[1]), (0, 0))), lv])
        labels = np.concatenate([np.pad(labels, ((0, 0), (0, K - labels.shape[1])), constant_values=-1), ll])
        nv = np.concatenate([nv, [len(l.corners) for l in scene.lights]])
        face = np.concatenate([face, F + np.arange(len(scene.lights))])
        ln = np.array([l.normal for l in scene.lights])
        normals = np.concatenate([normals, ln])
        offsets = np.concatenate([offsets, [l.normal @ l.center for l in scene.lights]])
    pool = OccluderPool(verts, nv, normals, offsets, face, labels)
    return verts, nv, face, normals, offsets, labels, pool


class VisibilityPolyhedron:
    """V_P: the V-cells at a point. See the module docstring.

    Attributes: point (3,), normal (3,) or None, upface (own face, or -1 in free space),
    vcells (list of VCell, each once), oriented_cells (a free point's cells from both ends),
    halfcells (all VE half-cells), open_chains (ids of the half-cells in chains that did not
    close, left out of the cells: none at the 320 vertices of 40 interpenetrating random
    boxes nor at Suzanne's every 20th vertex; a chain that would close into a
    loop narrower than ε is dropped as such loops are, and so is one that copies pieces
    already there; one of two pieces or more whose end and start lie on one scene edge seen
    from P is closed along it where rays just inside, every 8 gaps along it, see its faces),
    frames {face: (origin, u, v, n)}.
    """

    def __init__(self, scene, point, normal=None, include_lights=True):
        self.scene = scene
        self.include_lights = include_lights
        self.point = P = np.asarray(point, np.float64).reshape(3)
        own = own_faces(scene, P)
        if normal is None and len(own):
            normal = scene.face_normals[own[0]]
        self.normal = None if normal is None else np.asarray(normal, float) / np.linalg.norm(normal)
        if len(own) and self.normal is not None:
            own = own[np.argsort(-np.abs(scene.face_normals[own] @ self.normal), kind="stable")]
        self.upface = int(own[0]) if len(own) else -1
        self.own_faces = own
        self._build(include_lights)

    # ------------------------------------------------------------------ construction
    def _build(self, include_lights):
        clips = [] if self.normal is None else [(self.normal, HORIZON)]
        down, up, lab, a3, b3, group = self._visible_pieces(include_lights, clips, free_back=self.normal is None,
                                                            up_value=self.upface)
        self._finish(down, up, lab, a3, b3, group)

    def _visible_pieces(self, include_lights, clips, free_back, up_value, drop_rows=(), frames=None, regions=()):
        """The VE half-cells' pieces (down face, up face, label, start, end in 3-D) of the
        directions inside the cone {d : n_i·d >= 0} given by ``clips`` [(n_i, label_i)].

        free_back: both blockers of each segment (a point in free space); otherwise every piece
        gets ``up_value``. drop_rows: rows of :func:`targets_and_pool` neither seen nor
        occluding (the pieces through P, and the rest of their faces where a face is planar; the
        other pieces of a non-planar face keep all of their diagonals, since a diagonal through
        P's own piece is where P's own surface folds). ``frames`` {key: (O, U, W, n)} are
        reused (made and stored when None, with ``_split_faces``): a face's, or where a
        non-planar face has no :func:`loop_frame`, one per piece (key :func:`group_base` + row).
        ``regions`` [(m (c,3), labels (c,))]: convex cones {d : m_j·d >= 0} of directions left
        out (their sides get the labels). Returns (down, up, label, start, end, group): group is
        the frame key each piece's loops are formed in."""
        scene, P = self.scene, self.point
        verts, nv, face, normals, offsets, labels, pool = targets_and_pool(scene, include_lights)
        # non-planar faces (lights are planar): their triangles lie in planes of their own
        self._folded = np.concatenate([scene.nonplanar_faces(), np.zeros(int(face.max(initial=-1)) + 1 - scene.n_faces, bool)])
        folded = self._folded[face]
        base = group_base(scene)
        if frames is None:
            self._split_faces = np.zeros(base, bool)
        pool_row = np.arange(len(nv))
        src = np.arange(len(nv))
        dropped = np.zeros(len(nv), bool)
        dropped[np.asarray(drop_rows, np.int64)] = True
        if dropped.any():
            k = ~dropped
            pool = OccluderPool(pool.verts[k], pool.nv[k], pool.normals[k], pool.offsets[k],
                                pool.face[k], pool.edge[k])
            pool_row = np.where(k, np.cumsum(k) - 1, -1)
        self.n_faces = scene.n_faces
        self._pool = pool
        eps = scene.epsilon
        # every face seen from P, oriented so that P is on its positive side (CCW seen from P)
        h = normals @ P - offsets
        keep = (np.abs(h) > eps) & ~dropped
        partial = np.zeros(len(self._folded), bool)
        partial[face[dropped]] = True
        verts, nv, face, normals, labels = verts[keep].copy(), nv[keep], face[keep], normals[keep].copy(), labels[keep].copy()
        pool_row, folded, src = pool_row[keep], folded[keep], src[keep]
        back = np.flatnonzero(h[keep] < 0)
        # a face whose pieces P sees from both sides is folded over its crease, seen from P:
        # the crease bounds what is seen of it there, and is kept
        sides = np.zeros((len(self._folded), 2), bool)
        sides[face, (h[keep] < 0).astype(np.int64)] = True
        self._crease_face = self._folded & (sides.all(1) | partial)
        crease = self._crease_face[face]
        reverse_rows(verts, nv, back, labels)
        normals[back] *= -1
        for cn, clabel in clips:
            n = np.broadcast_to(cn, (len(nv), 3))
            verts, nv, labels = clip_halfspace(verts, nv, n, -(n * P).sum(1), labels, clabel)
        alive = nv >= 3
        T = _Targets(verts[alive], nv[alive], face[alive], normals[alive], labels[alive], pool_row[alive], folded[alive],
                     crease[alive], src[alive])
        if frames is None:
            # one 2-D frame per blocker face so that the pieces of a face share coordinates
            frames, self._split_faces = face_frames(P, T.verts, T.nv, T.face, T.normals, np.ones(len(T.nv), bool),
                                                    T.src, self._folded, base)
            self.frames = frames
        # the pieces of a face split for its loops are bounded by its diagonals too
        T.crease = T.crease | self._split_faces[T.face]
        if not len(T.nv):
            z = np.zeros(0, np.int64)
            return z, z, z, np.zeros((0, 3)), np.zeros((0, 3)), z
        T.frame(frames)
        # a target clipped to a sliver narrower than ε across (a face seen edge-on at the
        # horizon) has no directions of its own; a wedge wider than ε somewhere has
        # (ttol: each target's coincidence tolerance, as the union takes it)
        ttol = coincidence_tolerance(extent(T.T2(), T.nv), eps)
        thin = narrow_thin(T.T2(), T.nv, ttol)
        # a target wholly inside a region left out has no directions here either
        thin |= _inside_cones(P, T.verts, T.nv, regions)
        if thin.any():
            k = ~thin
            T, ttol = T.take(k), ttol[k]
            T.frame(frames)
        if not len(T.nv):
            z = np.zeros(0, np.int64)
            return z, z, z, np.zeros((0, 3)), np.zeros((0, 3)), z
        ex_face, ex_row = T.exclude()
        front = project_occluders(T.points(P), T.verts, T.nv, T.normals, T.O, T.U, T.W, pool,
                                  exclude_face=ex_face, exclude_row=ex_row, eps=eps)
        # an occluder's side that a shaft clip put along the target's boundary is named by
        # that edge of the target
        front.labels = _resolve_clip_labels(front, T.T2(), T.nv, T.labels)
        left_out = _cone_occluders(P, T.T2(), T.nv, T.labels, T.O, T.U, T.W, regions)
        # where a piece of another face coincides with a target, one of the two is seen
        # (tie_rank): the one that wins hides the other
        Q = np.arange(len(T.nv))
        front = _merge_occluders([front, self._coincident(T, Q, T.T2(), T.nv, T.labels)])
        if not free_back:
            # a point on a surface: its own face is the up blocker of every direction
            pieces = _pieces(T, T.T2(), T.nv, T.labels, [front, left_out], Q, eps)
            up = np.full(len(pieces[0]), up_value, np.int64)
        else:
            pieces, up = self._free_point_pieces(T, front, pool, left_out, regions, ttol)
        q, lab, a2, b2 = pieces
        a3 = T.O[q] + a2[:, :1] * T.U[q] + a2[:, 1:] * T.W[q]
        b3 = T.O[q] + b2[:, :1] * T.U[q] + b2[:, 1:] * T.W[q]
        group = np.where(self._split_faces[T.face[q]], base + T.src[q], T.face[q])
        up = np.asarray(up, np.int64)
        keep, s, sa, sb = _open_seams(group, up, lab, a3, b3, ttol[q])
        r = np.concatenate([np.flatnonzero(keep), s])
        lab = np.concatenate([lab[keep], np.full(len(s), DIAGONAL, np.int64)])
        a3 = np.concatenate([a3[keep], sa])
        b3 = np.concatenate([b3[keep], sb])
        return T.face[q][r], up[r], lab, a3, b3, group[r]

    def _finish(self, down, up, lab, a3, b3, group):
        """Half-cells from the pieces, then the V-cells (FormLoops per blocker pair, in the
        frame of each piece's ``group``)."""
        P = self.point
        fwd = self._forward(lab, a3, b3)
        self.halfcells = [VEHalfCell(int(up[i]), P, int(lab[i]), int(down[i]), a3[i], b3[i], bool(fwd[i]), i)
                          for i in range(len(down))]
        a2 = np.zeros((len(down), 2))
        b2 = np.zeros((len(down), 2))
        group = np.asarray(group, np.int64)
        for g in np.unique(group):
            m = group == g
            a2[m], b2[m] = self._in_frame(int(g), a3[m]), self._in_frame(int(g), b3[m])
        self._form_vcells(np.asarray(down), np.asarray(up), a2, b2, group, a3, b3)

    def _is_folded(self, f):
        """Whether face f's pieces lie in several planes, so that its frame is not their own."""
        folded = getattr(self, "_folded", None)
        return folded is not None and f < len(folded) and bool(folded[f])

    def _in_frame(self, f, X):
        """2-D coordinates of points X (M,3) of face f in its frame. A face whose pieces lie in
        several planes is seen through its frame's plane (:func:`loop_frame`): X is carried
        there from P (so that the loops in the frame are the directions from P, as ``cell_at``
        tests them)."""
        O, U, W, n = self.frames[f]
        if self._is_folded(f):
            den = (X - self.point) @ n
            t = ((O - self.point) @ n) / np.where(np.abs(den) > 0, den, 1.0)
            X = self.point + (X - self.point) * t[:, None]
        return np.stack([(X - O) @ U, (X - O) @ W], 1)

    def _coincident(self, T, b_of, C2, Cnv, Clabels, rows=None, edge=None, behind=False):
        """Occluders of queries (regions C2 (Q,K,2) of targets ``b_of`` (Q,), in their frames,
        sides labelled ``Clabels``) made of the pool pieces that coincide with a piece and win
        the tie (:func:`tie_rank`) against the query's target piece (T.row), or against pool
        rows ``rows`` (Q,) behind P (``behind``: the winners are carried through P onto the
        target's plane, their sides labelled by ``edge`` (the reflected pool's labels))."""
        pool, P, eps = self._pool, self.point, self.scene.epsilon
        if getattr(self, "_coincident_of", (None,))[0] is not pool:
            self._coincident_of = (pool,) + coincident_pieces(pool, eps)
        _, ca, cr = self._coincident_of
        rows = T.row[b_of] if rows is None else rows
        u, inv = np.unique(rows, return_inverse=True)
        # the pieces that coincide with each u and win the tie
        i, k = expand_ranges(np.searchsorted(ca, u, "left"), np.searchsorted(ca, u, "right"))
        rank = tie_rank(P, pool, self.scene.n_faces)
        r = cr[k]
        win = rank[r] < rank[u[i]]
        i, r = i[win], r[win]
        if len(i) == 0:
            return ProjectedOccluders.empty()
        # every query whose piece is u[i]
        order = np.argsort(inv, kind="stable")
        su = inv[order]
        k, pos = expand_ranges(np.searchsorted(su, i, "left"), np.searchsorted(su, i, "right"))
        q, r = order[pos], r[k]
        b = b_of[q]
        lab = (pool.edge if edge is None else edge)[r]
        co = _coincident_occluders(P, pool.verts[r], pool.nv[r], lab, r, q, (T.O[b], T.U[b], T.W[b], T.normals[b]),
                                   C2[q], Cnv[q], eps, (pool.normals[rows[q]], pool.offsets[rows[q]]) if behind else None)
        co.labels = _resolve_clip_labels(co, C2, Cnv, Clabels)
        return co

    def _free_point_pieces(self, T, front, pool, left_out, regions, ttol):
        """V-cells of a point in free space: the segments through P have a blocker at each end.

        For every pair of faces (A behind, B in front) the directions d with B first along d
        and A first along -d form T_B ∩ anti(T_A) minus the occluders in front (between P and
        B) and behind (between P and A), all in B's plane; anti() is the central projection
        through P. Directions whose back ray leaves the scene get up blocker -1. ``left_out``:
        the occluders of ``regions`` (:func:`_cone_occluders`) on the targets; the regions are
        left out of every pair region too. ``ttol``: each target's coincidence tolerance."""
        scene, P, eps = self.scene, self.point, self.scene.epsilon
        Q = len(T.nv)
        # point reflection through P turns the back cone into the front cone
        # (the crease of a face P sees folded, or through its own piece, bounds the directions
        # behind P that see it too: CREASE keeps it apart from the seams of convex splits)
        # and the seams of the faces behind are seams there too (SEAM_SIDE, for _open_seams)
        diag = pool.edge == DIAGONAL
        crease = self._crease_face[pool.face][:, None]
        redge = np.where(diag & crease, CREASE, np.where(diag, SEAM_SIDE, pool.edge))
        rpool = OccluderPool(2 * P - pool.verts, pool.nv, pool.normals, 2 * (pool.normals @ P) - pool.offsets,
                             pool.face, redge)
        # anti(T_A) ∩ T_B: project the reflected pieces onto a far copy of T_B (behind all of
        # the scene), then scale back: planes parallel to B map by a homothety about P
        hB = (T.normals * (P - T.O)).sum(1)
        lo, hi = rpool.lo.min(0), rpool.hi.max(0)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        depth = ((P[None, :, None] - corners.T[None]) * T.normals[:, :, None]).sum(1).max(1)
        lam = np.maximum(1.0, (depth + 0.01 * scene.size) / hB) * 2.0
        far = P + lam[:, None, None] * (T.verts - P)
        anti = project_occluders(T.points(P), far, T.nv, T.normals, P + lam[:, None] * (T.O - P), T.U, T.W,
                                 rpool, eps=eps)
        anti.poly = anti.poly / lam[anti.query][:, None, None]
        anti.labels = _resolve_clip_labels(anti, T.T2(), T.nv, T.labels)
        # a pair region narrower than ε across is an edge-on touch between two faces' cones,
        # no cell (region.narrow_thin: a wedge thin only on average is one)
        keep = ~narrow_thin(anti.poly, anti.nv, ttol[anti.query])
        anti = anti.take(keep)
        # and so is one wholly inside a region left out (the union would leave specks of it)
        q = anti.query
        X = T.O[q][:, None, :] + anti.poly[..., :1] * T.U[q][:, None, :] + anti.poly[..., 1:] * T.W[q][:, None, :]
        anti = anti.take(~_inside_cones(P, X, anti.nv, regions))
        # queries: one per (B piece, A piece) pair, plus one per B for "nothing behind"
        n_pair = len(anti.query)
        C2 = anti.poly
        Cnv = anti.nv
        C3 = T.O[anti.query][:, None, :] + C2[..., :1] * T.U[anti.query][:, None, :] + C2[..., 1:] * T.W[anti.query][:, None, :]
        b_of = anti.query
        a_face = pool.face[anti.src]
        ex_face, ex_row = T.exclude(b_of)
        fr = project_occluders(np.broadcast_to(P, (n_pair, 3)), C3, Cnv, T.normals[b_of], T.O[b_of], T.U[b_of],
                               T.W[b_of], pool, exclude_face=ex_face, exclude_row=ex_row, eps=eps)
        bk = _back_occluders(P, C3, Cnv, anti.src, rpool, T, b_of, eps, self._folded)
        for o in (fr, bk):
            o.labels = _resolve_clip_labels(o, C2, Cnv, anti.labels)
        # the pieces that coincide with B, and with A behind, and win the tie hide them too
        fr = _merge_occluders([fr, self._coincident(T, b_of, C2, Cnv, anti.labels),
                               self._coincident(T, b_of, C2, Cnv, anti.labels, rows=anti.src, edge=redge,
                                                behind=True)])
        cut = _cone_occluders(P, C2, Cnv, anti.labels, T.O[b_of], T.U[b_of], T.W[b_of], regions)
        pairs = _pieces(T, C2, Cnv, anti.labels, [fr, bk, cut], b_of, eps)
        up_pairs = a_face[pairs[0]]
        # nothing behind: T_B minus the front occluders and minus every anti(T_A)
        esc = _pieces(T, T.T2(), T.nv, T.labels, [front, anti, left_out], np.arange(Q), eps)
        up_esc = np.full(len(esc[0]), -1, np.int64)
        q = np.concatenate([b_of[pairs[0]], esc[0]])
        lab = np.concatenate([pairs[1], esc[1]])
        a2 = np.concatenate([pairs[2], esc[2]])
        b2 = np.concatenate([pairs[3], esc[3]])
        return (q, lab, a2, b2), np.concatenate([up_pairs, up_esc])

    def _forward(self, lab, a3, b3):
        """Whether each piece turns around P the same way as its edge e (start -> end)."""
        scene, P = self.scene, self.point
        H = len(scene.mesh)
        fwd = np.ones(len(lab), bool)
        ends = np.full((len(lab), 2, 3), np.nan)
        m = (lab >= 0) & (lab < H)
        ends[m, 0] = scene.vertices[scene.mesh.start[lab[m]]]
        ends[m, 1] = scene.vertices[scene.mesh.end[lab[m]]]
        base = H
        for l in scene.lights:
            k = len(l.corners)
            ml = (lab >= base) & (lab < base + k)
            i = lab[ml] - base
            ends[ml, 0] = l.corners[i]
            ends[ml, 1] = l.corners[(i + 1) % k]
            base += k
        have = ~np.isnan(ends[:, 0, 0])
        me = np.cross(ends[have, 0] - P, ends[have, 1] - P)
        mp = np.cross(a3[have] - P, b3[have] - P)
        fwd[have] = (me * mp).sum(1) >= 0
        return fwd

    def _closing_piece(self, upf, f, end, start, gap, g=None):
        """The VE half-cell from an open chain's ``end`` to its ``start`` (3-D, on face f)
        along a scene edge that both lie on seen from P, or None: each within 2 ``gap`` of
        the line where the plane through P and the edge meets f's plane and inside the edge's
        angle at P (by 2 ``gap``), with the edge no farther from P than the face there. Of
        several such edges the nearest to both (then the lowest half-edge). Two gaps as in
        FormLoops: an occluder the union leaves out as thin is up to twice the gap wide. ``g``:
        the key of the loop's frame (f's own by default)."""
        scene, P = self.scene, self.point
        if np.linalg.norm(start - end) <= gap:
            return None
        n = self.frames[f if g is None else g][3]
        mesh = scene.mesh
        A, B = scene.vertices[mesh.start] - P, scene.vertices[mesh.end] - P
        m = np.cross(A, B)
        mn = np.linalg.norm(m, axis=1)
        sin = np.linalg.norm(np.cross(m, n), axis=1)
        la, lb = np.linalg.norm(A, axis=1), np.linalg.norm(B, axis=1)
        ok = (mn > 0) & (sin > 1e-9 * np.maximum(mn, 1e-300)) & (la > 0) & (lb > 0)
        worst = np.zeros(len(A))
        for G in (end - P, start - P):
            dist = np.abs(m @ G) / np.where(ok, sin, 1.0)
            # inside the edge's angle at P: G's distances from the lines P + A, P + B (in
            # the plane through P and the edge, positive inside) at least -gap
            den = np.where(ok, mn, 1.0)
            wa = (np.cross(A, G) * m).sum(1) / (den * np.where(ok, la, 1.0))
            wb = (np.cross(G, B) * m).sum(1) / (den * np.where(ok, lb, 1.0))
            ok &= (dist <= 2 * gap) & (wa >= -2 * gap) & (wb >= -2 * gap)
            # the edge is in front of the face along P -> G: the ray meets its line at λ <= 1
            w = np.cross(A - B, G)
            with np.errstate(divide="ignore", invalid="ignore"):
                lam = (np.cross(A, B - A) * w).sum(1) / (w * w).sum(1)
            ok &= np.isfinite(lam) & (lam > 0) & (lam <= 1 + gap / np.linalg.norm(G))
            worst = np.maximum(worst, dist)
        cand = np.flatnonzero(ok)
        if not len(cand):
            return None
        h = int(cand[np.lexsort((cand, worst[cand]))[0]])
        fwd = bool(self._forward(np.array([h]), end[None], start[None])[0])
        return VEHalfCell(upf, P, h, f, end.copy(), start.copy(), fwd, len(self.halfcells))

    def _closure_seen(self, upf, f, starts2, hc, gap, g=None):
        """Whether a closing piece hc of the chain with piece starts ``starts2`` (2-D, on face
        f) looks like a boundary of the pair's cell (a check by rays, not a proof): closed by
        it the loop is not thin, and from P, along the directions just on its left (the
        region's side: inside an outer loop, outside a hole; by half the loop's mean width, at
        most 2 gaps) at every 8 gaps along it (3 at least), embree meets face f first, and
        behind P what the pair's up blocker says (v's own solid for ``OWN``; on a surface
        point, its own face, not cast). The step stays clear of embree's float32 noise at
        the piece (at vertex 301 of 40 boxes rays 0.1 to 0.5 ε inside still hit the sliver
        the union left out; 1 ε is clean). ``g``: the key of the loop's frame (f's own by
        default)."""
        g = f if g is None else g
        n = self.frames[g][3]
        loop = np.concatenate([starts2, self._in_frame(g, hc.start[None])])
        # (thin on average, not thin_loop: the rays step half the mean width in, which in a
        # wedge thin only on average would fall within embree's noise at the piece)
        if thin_polygons(loop[None], np.array([len(loop)]), np.array([gap]))[0]:
            return False
        per = np.linalg.norm(np.roll(loop, -1, 0) - loop, axis=1).sum()
        step = min(2.0 * gap, _area(loop) / per)              # half the mean width 2A/L
        t = hc.end - hc.start
        L = np.linalg.norm(t)
        left = np.cross(n, t / L)
        k = max(3, int(np.ceil(L / (8.0 * gap))))
        x = hc.start + ((np.arange(k) + 0.5) / k)[:, None] * t + step * left
        d = x - self.point
        d /= np.linalg.norm(d, axis=1)[:, None]
        if not self._leaves_freely(d).all():
            return False
        if not np.all(self._seen(d) == f):
            return False
        if self.normal is not None:
            return True
        if upf == OWN:
            return bool(self._ends_at_point(d).all())
        return bool(np.all(self._seen(-d) == upf)) and not self._ends_at_point(d).any()

    def _ends_at_point(self, d):
        """(M,) bool: the segments through P along directions d end at P behind it (P is
        their up blocker, ``OWN``): -d enters a solid of P's own."""
        return ~self._leaves_freely(-d)

    def _leaves_freely(self, d):
        """(M,) bool: directions d leave P without entering a solid of its own (always, for
        a point that is no vertex: its own face is below its horizon, not in a cell)."""
        return np.ones(len(d), bool)

    def _seen(self, d):
        """Face the scene's ray oracle meets first from P along directions d (lights as faces
        n_faces + l when the cells include them; -1 for none). The rays start a little off P,
        so P's own faces, planes through P, are met only by a ray along one of them (and
        then the check that asks fails, which keeps the chain open)."""
        return self.scene.first_face(self.point + 1e-7 * self.scene.size * d, d, self.include_lights)

    def _form_vcells(self, down, up, a2, b2, group=None, a3=None, b3=None):
        """FormLoops per (up blocker, frame key ``group``: the down face's by default), on the
        pieces' ends in their frames (a2, b2) and in space (a3, b3)."""
        group = down if group is None else group
        self.oriented_cells, self.open_chains = [], []
        pairs = np.unique(np.stack([up, group], 1), axis=0) if len(down) else np.zeros((0, 2), np.int64)
        for upf, g in pairs:
            idx = np.flatnonzero((group == g) & (up == upf))
            f = int(down[idx[0]])
            ext = float(np.ptp(np.concatenate([a2[idx], b2[idx]]), axis=0).max())
            gap = float(coincidence_tolerance(ext, self.scene.epsilon))
            three = {}
            if a3 is not None and self._is_folded(int(g)):
                # a face seen folded is carried to its frame's plane from P, which stretches
                # it: the union's tolerance holds in the face's own planes, so ends are close
                # there too where they are within twice it in space
                ext3 = float(np.ptp(np.concatenate([a3[idx], b3[idx]]), axis=0).max())
                three = dict(a3=a3[idx], b3=b3[idx], gap3=float(coincidence_tolerance(ext3, self.scene.epsilon)))
            loops, open_ = _form_loops(a2[idx], b2[idx], gap=gap, **three)
            in_loops = np.array([i for l in loops for i in l], np.int64)
            open_ = [c for c in open_ if not _closes_thin(a2[idx[c]], b2[idx[c]], gap)
                     and not _copies_other_pieces(a2[idx], b2[idx], c, in_loops, gap)]
            # a chain of two pieces or more whose end and start lie on one scene edge seen from
            # P is closed along it (the union took each of two near-coincident copies of that
            # boundary inside the other's polygon, and kept neither), where the loop is not thin
            # and rays from P just inside the new piece see the pair's faces; a chain missing
            # more than that piece, or a lone piece on its own edge, stays open
            still = []
            for c in open_:
                first, last = self.halfcells[int(idx[c[0]])], self.halfcells[int(idx[c[-1]])]
                hc = self._closing_piece(int(upf), f, last.end, first.start, gap, int(g)) if len(c) >= 2 else None
                if hc is None or not self._closure_seen(int(upf), f, a2[idx[c]], hc, gap, int(g)):
                    still.append(c)
                    continue
                self.halfcells.append(hc)
                a2 = np.concatenate([a2, self._in_frame(int(g), hc.start[None])])
                b2 = np.concatenate([b2, self._in_frame(int(g), hc.end[None])])
                idx = np.append(idx, hc.id)
                loops.append(list(c) + [len(idx) - 1])
            open_ = still
            self.open_chains.extend(int(idx[i]) for c in open_ for i in c)
            # a loop thin on average (region.thin_polygons: twice its area over its perimeter
            # within the gap) and, if convex, narrower than the gap across (region.thin_loop)
            # is taken to bound no direction measurably: the sides of a thin occluder left
            # out, or a piece shorter than the gap closed on itself. It is neither a cell nor
            # a hole. A wedge thin only on average bounds the directions inside it, as the
            # union keeps an occluder of that shape.
            loops = [l for l in loops if not thin_loop(a2[idx[l]], gap)]
            if not loops:
                continue
            L2 = [a2[idx[l]] for l in loops]
            wind = np.array([_winding(x) for x in L2])
            area = np.array([_area(x) for x in L2])
            outers = [k for k in range(len(loops)) if wind[k] > 0]
            holes = [k for k in range(len(loops)) if wind[k] <= 0]
            cells = {k: [k] for k in outers}
            for hk in holes:
                # Jordan test: the hole belongs to the smallest outer loop around one of its points
                pt2 = L2[hk][0]
                owners = [k for k in outers if _point_in_loops(pt2, [L2[k]])]
                if owners:
                    cells[min(owners, key=lambda k: area[k])].append(hk)
                else:
                    self.open_chains.extend(int(idx[i]) for i in loops[hk])
            for k, members in cells.items():
                self.oriented_cells.append(VCell(int(upf), self.point, f,
                                                 [[self.halfcells[int(idx[i])] for i in loops[m]] for m in members],
                                                 int(g)))
        # a free point's cell (A, P, B) is also traced from the other side as (B, P, A)
        self.vcells = [c for c in self.oriented_cells
                       if self.normal is not None or c.upface < 0 or c.upface < c.downface]

    # ------------------------------------------------------------------ queries
    def face_at(self, directions) -> np.ndarray:
        """Face first seen from P along each direction (K,3): (K,) index, -1 for nothing.

        Lights count as faces n_faces + l. Directions below a surface point's horizon see
        its own face."""
        d = np.asarray(directions, float).reshape(-1, 3)
        cell = self.cell_at(d)
        down = np.array([c.downface for c in self.oriented_cells] + [-1])
        out = down[cell]
        if self.normal is not None:
            out = np.where(d @ self.normal < 0, self.upface, out)
        return out

    def cell_at(self, directions, chunk=20000) -> np.ndarray:
        """Index into ``oriented_cells`` of the V-cell holding each direction (-1: none).

        ``oriented_cells`` lists every V-cell of a free point twice, once per direction of its
        segments (down blocker ahead, up blocker behind); ``vcells`` lists each once."""
        d = np.asarray(directions, float).reshape(-1, 3)
        out = np.full(len(d), -1, np.int64)
        for s0, inside, t in self._holding(d, chunk):
            tt = np.where(inside, t, np.inf)
            k = np.argmin(tt, axis=1)
            out[s0:s0 + len(k)] = np.where(np.isfinite(tt[np.arange(len(k)), k]), k, -1)
        return out

    def cells_holding(self, directions, chunk=20000) -> np.ndarray:
        """How many of ``oriented_cells`` hold each direction (M,). The cells part the sphere
        of directions, so it should be 1 wherever something is seen (0 where nothing is, below
        a surface point's horizon, or where the direction enters P's own solid)."""
        d = np.asarray(directions, float).reshape(-1, 3)
        out = np.zeros(len(d), np.int64)
        for s0, inside, t in self._holding(d, chunk):
            out[s0:s0 + len(inside)] = inside.sum(1)
        return out

    def _holding(self, d, chunk):
        """(start, inside (k,C), t (k,C)) for each chunk of directions d: whether each cell's
        loops hold the direction, and where it meets the cell's frame plane."""
        cells = self.oriented_cells
        if not cells:
            return
        # flatten every loop edge of every cell, in the cell's 2-D frame
        ea, eb, ecell, cn, coff, cO, cU, cW = [], [], [], [], [], [], [], []
        for c, cell in enumerate(cells):
            key = cell.downface if cell.frame < 0 else cell.frame
            O, U, W, n = self.frames[key]
            for loop in cell.boundaries:
                s2 = self._in_frame(key, np.array([hc.start for hc in loop]))
                ea.append(s2)
                eb.append(np.roll(s2, -1, 0))
                ecell.append(np.full(len(s2), c))
            cn.append(n); coff.append(n @ O); cO.append(O); cU.append(U); cW.append(W)
        ea, eb, ecell = np.concatenate(ea), np.concatenate(eb), np.concatenate(ecell)
        cn, coff, cO, cU, cW = map(np.array, (cn, coff, cO, cU, cW))
        P = self.point
        for s0 in range(0, len(d), chunk):
            dd = d[s0:s0 + chunk]
            den = dd @ cn.T                                  # (k, C)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (coff - cn @ P)[None, :] / den
            t = np.where(np.isfinite(t) & (t > 0), t, np.inf)
            X = P[None, None, :] + np.where(np.isfinite(t), t, 0.0)[..., None] * dd[:, None, :]
            x2u = ((X - cO[None]) * cU[None]).sum(-1)
            x2v = ((X - cO[None]) * cW[None]).sum(-1)
            px, py = x2u[:, ecell], x2v[:, ecell]            # (k, E)
            cond = (ea[None, :, 1] > py) != (eb[None, :, 1] > py)
            with np.errstate(divide="ignore", invalid="ignore"):
                xc = ea[None, :, 0] + (py - ea[None, :, 1]) * (eb[None, :, 0] - ea[None, :, 0]) / (eb[None, :, 1] - ea[None, :, 1])
            counts = _segment_sum(cond & (xc > px), ecell, len(cells))
            yield s0, (counts % 2 == 1) & np.isfinite(t), t

    def boundary_polylines(self) -> list:
        """Every boundary loop of every V-cell as a closed (n,3) polyline on its down blocker
        (for a free point, on both of its blockers)."""
        return [np.array([hc.start for hc in loop]) for cell in self.oriented_cells for loop in cell.boundaries]

    def light_factor(self, light_index: int, normal=None) -> float:
        """E/(π L) at P from the V-cells whose down blocker is the given light (§6.1).

        Lights emit from one side: seen from behind, the light blocks but gives nothing."""
        n = self.normal if normal is None else np.asarray(normal, float)
        light = self.scene.lights[light_index]
        if (self.point - light.center) @ light.normal <= 0:
            return 0.0
        f = self.n_faces + light_index
        g = 0.0
        for cell in self.oriented_cells:
            if cell.downface != f:
                continue
            for loop in cell.boundaries:
                a = np.array([hc.start for hc in loop]) - self.point
                b = np.array([hc.end for hc in loop]) - self.point
                g += edge_terms(a, b, np.broadcast_to(n, a.shape)).sum()
        return -g / (2.0 * np.pi)


def face_frames(P, verts, nv, face, normals, seen, src, folded, base):
    """The 2-D frames of the faces of rows (verts, nv, face, unit normals towards P) seen from
    P, and which faces have their loops formed piece by piece: ({key: (O, U, W, n)}, split
    (base,) bool). A planar face's frame is on its first row; a non-planar face's comes from its
    rows marked ``seen`` (:func:`folded_face_frames`, piece keys base + ``src``). ``folded``
    (base,): the non-planar faces."""
    split = np.zeros(base, bool)
    uf, r0 = np.unique(face, return_index=True)
    u, w = plane_frames(normals[r0])
    valid = (np.arange(verts.shape[1])[None, :] < nv[r0][:, None])[..., None]
    O = np.where(valid, verts[r0], 0.0).sum(1) / nv[r0][:, None]
    frames = {int(f): (O[i], u[i], w[i], normals[r0[i]]) for i, f in enumerate(uf)}
    order = np.argsort(face, kind="stable")
    lo = np.searchsorted(face[order], uf)
    hi = np.searchsorted(face[order], uf, "right")
    for i in np.flatnonzero(folded[uf]):
        rows = order[lo[i]:hi[i]]
        rows = rows[seen[rows]]
        lf, pieces = folded_face_frames(P, verts[rows], nv[rows], normals[rows], base + src[rows])
        if lf is not None:
            frames[int(uf[i])] = lf
        else:
            split[uf[i]] = True
            frames.update(pieces)
    return frames, split


def folded_face_frames(P, verts, nv, normals, keys):
    """The loop frames of a non-planar face whose pieces P sees are verts (k,V,3) (unit normals
    towards P, frame keys ``keys``): (its :func:`loop_frame`, {}), or (None, {key: the piece's
    own frame}) where its loops are formed piece by piece. The face's own entry in ``frames``
    is then only where its pieces' 2-D coordinates come from, which each piece overrides."""
    lf = loop_frame(P, verts, nv)
    if lf is not None:
        return lf, {}
    return None, {int(k): piece_frame(V[:n], m) for V, n, m, k in zip(verts, nv, normals, keys)}


def group_base(scene):
    """The first frame key of the pieces of faces whose loops are formed piece by piece (key
    base + row of :func:`targets_and_pool`): past every face and light id, with or without the
    lights among the targets."""
    return scene.n_faces + len(scene.lights)


def piece_frame(V, n):
    """The 2-D frame (O, U, W, n) of one convex piece V (k,3) with unit normal n."""
    u, w = plane_frame(n)
    return (V.mean(0), u, w, n)


def loop_frame(P, verts, nv):
    """The frame (O, U, W, n) in which a non-planar face's loops are formed, seen from P: the
    plane across the mean direction c from P to its pieces' corners verts (k,V,3), at their
    mean depth along c, with n = -c towards P. Every corner lies ahead of P along c, so the
    central projection through P onto this plane keeps the loops' turning; a single piece's plane
    may not (where P sees the face folded, some pieces on either side of another's plane). None where
    the corners do not lie within 85° of one direction (a face close to P, folded round it):
    its loops are then formed piece by piece."""
    valid = np.arange(verts.shape[1])[None, :] < np.asarray(nv)[:, None]
    X = verts[valid] - P
    X = X / np.linalg.norm(X, axis=1)[:, None]
    c = X.sum(0)
    if np.linalg.norm(c) == 0:
        return None
    c /= np.linalg.norm(c)
    if (X @ c).min() <= np.cos(np.radians(85.0)):
        return None
    depth = float(((verts[valid] - P) @ c).mean())
    n = -c
    u, w = plane_frame(n)
    return (P + depth * c, u, w, n)


class _Targets:
    """Oriented convex target polygons seen from P, with their faces' 2-D frames; ``row`` each
    one's row in the occluder pool, ``folded`` whether its face's pieces lie in several planes
    (so that they can hide each other), ``crease`` whether P sees them from both sides (the
    face folds over its crease, seen from P, and the crease bounds what is seen of it)."""

    def __init__(self, verts, nv, face, normals, labels, row, folded, crease, src):
        self.verts, self.nv, self.face, self.normals, self.labels = verts, nv, face, normals, labels
        self.row, self.folded, self.crease, self.src = row, folded, crease, src

    def take(self, k):
        return _Targets(self.verts[k], self.nv[k], self.face[k], self.normals[k], self.labels[k], self.row[k],
                        self.folded[k], self.crease[k], self.src[k])

    def exclude(self, rows=None):
        """(exclude_face, exclude_row) for project_occluders: a target's own face, or, where its
        face is not planar, only its own piece."""
        r = np.arange(len(self.nv)) if rows is None else rows
        return np.where(self.folded[r], -2, self.face[r]), self.row[r]

    def frame(self, frames):
        self.O = np.array([frames[int(f)][0] for f in self.face]).reshape(-1, 3)
        self.U = np.array([frames[int(f)][1] for f in self.face]).reshape(-1, 3)
        self.W = np.array([frames[int(f)][2] for f in self.face]).reshape(-1, 3)
        # a piece of a non-planar face lies in a plane of its own: its frame is on that plane
        own = np.flatnonzero(self.folded)
        if len(own):
            valid = (np.arange(self.verts.shape[1])[None, :] < self.nv[own, None])[..., None]
            self.O[own] = np.where(valid, self.verts[own], 0.0).sum(1) / self.nv[own, None]
            self.U[own], self.W[own] = plane_frames(self.normals[own])

    def points(self, P):
        return np.broadcast_to(P, (len(self.nv), 3))

    def T2(self):
        return _to_frame(self.verts, self.O, self.U, self.W)


def _inside_cones(P, X, nv, cones):
    """(N,) bool: every corner of each padded 3-D polygon X (N,V,3) is in one and the same
    convex cone of directions from P of ``cones`` (on its boundary counts as in): the polygon
    is inside the cone."""
    out = np.zeros(len(nv), bool)
    valid = np.arange(X.shape[1])[None, :] < nv[:, None]
    D = X - P
    L = np.linalg.norm(D, axis=-1)
    for m, _ in cones:
        s = (D @ np.asarray(m).T) >= -1e-12 * L[..., None]          # (N,V,c)
        out |= np.all(s.all(-1) | ~valid, axis=1) & (nv >= 3)
    return out


def _cone_occluders(P, C2, Cnv, Clabels, O, U, W, cones):
    """ProjectedOccluders: each query polygon C2 (2-D in the frame O, U, W, CCW) clipped to
    each convex cone of directions from P in ``cones`` [(m (c,3), labels (c,))], {d : m·d >= 0}:
    the part of the query those directions meet, as an occluder of it (its sides along the
    cone's planes get the cone's labels, the rest keep the query's)."""
    Q = len(Cnv)
    parts = []
    for m, labs in cones:
        poly, nv, lab = C2, Cnv, Clabels
        for mj, lj in zip(m, labs):
            # m·(O + x U + y W - P) >= 0 in the query's frame
            n2 = np.stack([U @ mj, W @ mj], 1)
            poly, nv, lab = clip_halfspace(poly, nv, n2, (O - P) @ mj, lab, int(lj))
        k = np.flatnonzero(nv >= 3)
        if len(k):
            poly, nv, lab = poly[k].copy(), nv[k], lab[k].copy()
            # counter-clockwise in the frame, as the union takes occluders
            flip = polygon_area_2d(poly, nv) < 0
            reverse_rows(poly, nv, np.flatnonzero(flip), lab)
            parts.append(ProjectedOccluders(poly, nv, k, np.full(len(k), -1, np.int64), flip, lab))
    return _merge_occluders(parts) if Q else ProjectedOccluders.empty()


def _merge_occluders(parts):
    """Concatenate several ProjectedOccluders (same queries) into one, sorted by query."""
    parts = [p for p in parts if len(p.query)]
    if not parts:
        return ProjectedOccluders.empty()
    V = max(p.poly.shape[1] for p in parts)
    poly = np.concatenate([np.pad(p.poly, ((0, 0), (0, V - p.poly.shape[1]), (0, 0))) for p in parts])
    lab = np.concatenate([np.pad(p.labels, ((0, 0), (0, V - p.labels.shape[1])), constant_values=-1) for p in parts])
    q = np.concatenate([p.query for p in parts])
    o = np.argsort(q, kind="stable")
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])[o]
    return ProjectedOccluders(poly[o], cat("nv"), q[o], cat("src"), cat("flipped"), lab[o])


def _pieces(T, C2, Cnv, Clabels, occluder_parts, target_of, epsilon):
    """Visible boundary pieces of targets C (2-D, in the frame of target row target_of[q]).

    Returns (query, label, a2, b2). The sides of targets along the seams of a face's convex
    split (not the crease of a face P sees folded, nor the diagonals of a face whose loops are
    formed piece by piece: ``T.crease``) are labelled ``SEAM_SIDE``, for :func:`_open_seams`,
    and so are those of a pair region along the seams of the face behind (labelled so in the
    reflected pool); an occluder's side along a seam (the face behind, as an occluder of the
    directions that see nothing behind) is ``DIAGONAL``."""
    occ = _merge_occluders(occluder_parts)
    ext = extent(C2, Cnv)
    bp, pt, ps = union_boundary(C2, Cnv, occ, coincidence_tolerance(ext, epsilon))
    lab = np.full(len(ps), DIAGONAL, np.int64)
    lab[pt] = Clabels[ps[pt], bp.slot[pt]]
    lab[~pt] = occ.labels[ps[~pt], bp.slot[~pt]]
    lab[pt & (lab == DIAGONAL) & ~T.crease[target_of[bp.query]]] = SEAM_SIDE
    lab[~pt & (lab == SEAM_SIDE)] = DIAGONAL
    lab = np.where(lab == CREASE, DIAGONAL, lab)
    return bp.query, lab, bp.a, bp.b


def _open_seams(group, up, lab, a3, b3, tol):
    """The pieces (frame key of their loops, up face, label, start, end in 3-D; ``tol`` (N,)
    each one's coincidence tolerance) with their ``SEAM_SIDE`` pieces resolved: a seam piece
    is no boundary where a seam piece of the same frame key and up face runs back along it
    (the piece across the seam is seen there too), and the rest of it, where longer than its
    tolerance, is one (the piece across is hidden, as where another face's triangle coincides
    with it: Suzanne's faces 142 and 143 share one). Returns (keep (N,) bool: the pieces that
    are no seam pieces; src (K,): for each part of a seam piece kept, the piece it is part
    of; its start (K,3) and end (K,3)): the caller labels those parts ``DIAGONAL``. A part
    that runs to an end of its piece keeps that end bit for bit."""
    seam = np.flatnonzero(lab == SEAM_SIDE)
    keep = lab != SEAM_SIDE
    src, na, nb = [], [], []
    if len(seam):
        _, grp = np.unique(np.stack([group[seam], up[seam]], 1), axis=0, return_inverse=True)
        grp = grp.reshape(-1)
        for g in np.unique(grp):
            s = seam[grp == g]
            A, B = a3[s], b3[s]
            t = B - A
            L = np.linalg.norm(t, axis=1)
            u = t / np.where(L > 0, L, 1.0)[:, None]
            for k, i in enumerate(s):
                # the other seam pieces within tol of i's line, running back along it
                back = (np.linalg.norm(np.cross(A - A[k], u[k]), axis=1) <= tol[i]) & \
                       (np.linalg.norm(np.cross(B - A[k], u[k]), axis=1) <= tol[i]) & (t @ u[k] < 0)
                back[k] = False
                ta, tb = (A[back] - A[k]) @ u[k], (B[back] - A[k]) @ u[k]
                # what of [0, L] the union of their spans [tb, ta] leaves, longer than tol
                x = 0.0
                for lo, hi in sorted(zip(tb, ta)) + [(L[k], L[k])]:
                    if min(lo, L[k]) - x > tol[i]:
                        src.append(i)
                        na.append(A[k] + x * u[k] if x > 0 else A[k])
                        nb.append(A[k] + lo * u[k] if lo < L[k] else B[k])
                    x = max(x, hi)
                    if x >= L[k]:
                        break
    return keep, np.array(src, np.int64), np.reshape(na, (-1, 3)), np.reshape(nb, (-1, 3))


def tie_rank(P, pool, n_faces):
    """Which of two pool pieces that coincide (in one plane, overlapping) is seen from P: the
    lower rank. Lights seen from their lit side first (a light flush with a surface is seen:
    it emits there), then the pieces P sees from their front, then those it sees from behind
    (a light's back among them); among equals the lower face id (M,)."""
    return seen_rank(pool.normals @ P - pool.offsets > 0, pool.face >= n_faces, pool.face,
                     int(pool.face.max(initial=0)) + 1)


def seen_rank(front, light, face, n_ids):
    """The rank :func:`tie_rank` gives each piece (M,) seen from its front or not, a light or
    not, of face id ``face`` (< ``n_ids``): lights seen from the front, then faces seen from
    the front, then the rest, the lower face id first among equals (the skeleton's walks rank
    the pieces that coincide by it too)."""
    cls = np.where(front, np.where(light, 0, 1), 2)
    return cls * n_ids + face


def _to_frame(X, O, u, w):
    """2-D coordinates (M,V,2) of points X (M,V,3) in the frames (O, u, w) (M,3 each)."""
    d = X - O[:, None]
    return np.stack([(d * u[:, None]).sum(-1), (d * w[:, None]).sum(-1)], -1)


def _carry(X, P, n, h):
    """Points X (M,V,3) carried through P (central projection) onto the planes
    {Y : (Y - P)·n = h} (n (M,3), h (M,)): where the line from P through each point meets it."""
    den = ((X - P) * n[:, None]).sum(-1)
    t = h[:, None] / np.where(np.abs(den) > 0, den, 1.0)
    return P + (X - P) * t[..., None]


def coincident_pieces(pool, eps, budget=1_000_000):
    """(a, r) sorted by a, then r: every ordered pair of pool pieces of different faces that
    coincide, each corner of one within eps of the other's plane and the two overlapping wider
    than eps (:func:`core.region.narrow_thin`; pieces side by side, which meet along a line,
    are no pair). Neither hides the other by the shaft's plane tests (a piece in the target's
    plane is seen edge-on from it); :func:`tie_rank` says which is seen. The candidates are
    the pairs of boxes that overlap (:func:`_box_pairs`), tested in blocks of ``budget``."""
    V = pool.verts.shape[1]
    valid = np.arange(V)[None, :] < pool.nv[:, None]
    out_a, out_r = [], []
    I, J = _box_pairs(pool.lo, pool.hi, eps, pool.face)
    for s0 in range(0, len(I), budget):
        i, j = I[s0:s0 + budget], J[s0:s0 + budget]
        # boxes that overlap, by more than eps along two axes at least (pieces side by side
        # in an axis-aligned plane, a subdivided wall, touch along one axis only)
        span = np.minimum(pool.hi[i], pool.hi[j]) - np.maximum(pool.lo[i], pool.lo[j])
        ov = np.all(span >= -eps, axis=1) & ((span > eps).sum(1) >= 2)
        i, j = i[ov], j[ov]
        ai, r = np.concatenate([i, j]), np.concatenate([j, i])
        # r's corners against a's plane, and a's against r's
        dr = np.einsum("nkd,nd->nk", pool.verts[r], pool.normals[ai]) - pool.offsets[ai][:, None]
        da = np.einsum("nkd,nd->nk", pool.verts[ai], pool.normals[r]) - pool.offsets[r][:, None]
        on = np.where(valid[r], np.abs(dr) <= eps, True).all(1) & np.where(valid[ai], np.abs(da) <= eps, True).all(1)
        out_a.append(ai[on])
        out_r.append(r[on])
    a = np.concatenate(out_a) if out_a else np.zeros(0, np.int64)
    r = np.concatenate(out_r) if out_r else np.zeros(0, np.int64)
    if len(a):
        # the part of r inside a, in a's plane (a is CCW about its normal, and so in its frame)
        u, w = plane_frames(pool.normals[a])
        O = pool.verts[a, 0]
        A2, R2, rnv = _to_frame(pool.verts[a], O, u, w), _to_frame(pool.verts[r], O, u, w), pool.nv[r]
        reverse_rows(R2, rnv, np.flatnonzero(polygon_area_2d(R2, rnv) < 0))
        X2, xnv = _clip_to(R2, rnv, None, A2, pool.nv[a])
        k = ~narrow_thin(X2, xnv, eps)
        a, r = a[k], r[k]
    o = np.lexsort((r, a))
    return a[o], r[o]


def _box_pairs(lo, hi, eps, face=None):
    """(i, j), i < j: every pair of boxes (lo, hi (N,3)) that overlap within 2 eps (a margin
    over the caller's own test within eps), each once; with ``face`` (N,), only those of
    different faces (:func:`core.generators.overlapping_boxes`)."""
    i, j = overlapping_boxes(lo, hi, lo, hi, 2 * eps)
    keep = i < j
    if face is not None:
        keep &= face[i] != face[j]
    return i[keep], j[keep]


def _clip_to(poly, nv, lab, C2, Cnv):
    """Convex 2-D polygons (M,V,2) clipped to convex CCW polygons C2 (M,K,2) (Cnv (M,)) row by
    row; the new sides are labelled CLIP_SHAFT (along C's sides). A side of (nearly) zero
    length, a clipping by-product, has a direction of rounding noise and is left out."""
    K = C2.shape[1]
    size = extent(C2, Cnv)
    for k in range(K):
        a = C2[:, k]
        b = C2[np.arange(len(Cnv)), (k + 1) % np.maximum(Cnv, 1)]
        m = np.stack([-(b - a)[:, 1], (b - a)[:, 0]], -1)
        use = (k < Cnv) & (np.linalg.norm(b - a, axis=1) > 1e-9 * size)
        m = np.where(use[:, None], m, 0.0)
        d = np.where(use, -(m * a).sum(1), 1.0)
        if lab is None:
            poly, nv = clip_halfspace(poly, nv, m, d)
        else:
            poly, nv, lab = clip_halfspace(poly, nv, m, d, lab, CLIP_SHAFT)
    return (poly, nv) if lab is None else (poly, nv, lab)


def _coincident_occluders(P, X3, xnv, labels, src, query, frame, C2, Cnv, eps, behind=None):
    """ProjectedOccluders of pool pieces (corners X3 (M,V,3), xnv (M,), their sides' labels
    (M,V), pool rows ``src`` (M,)) in the plane of their query's target, whose 2-D frame is
    ``frame`` = (O, U, W, n) (M,3 each), clipped to the query's region (C2 (M,K,2), Cnv (M,),
    one row per piece). ``behind`` = (normals, offsets) (M,3), (M,): the pieces lie in that
    plane behind P (a face behind P that another face coincides with, in a pair region): they
    are clipped there to the region carried through P before they are carried onto the
    target's plane (a whole piece can reach past the plane through P parallel to the
    target's, where the carry through P has no image)."""
    O, U, W, n = frame
    lab = labels.copy()
    nv = xnv
    if behind is not None:
        nA, oA = behind
        C3 = O[:, None] + C2[..., :1] * U[:, None] + C2[..., 1:] * W[:, None]
        CA = _carry(C3, P, nA, oA - nA @ P)
        uA, wA = plane_frames(nA)
        OA = CA[:, 0]
        CA2 = _to_frame(CA, OA, uA, wA)
        reverse_rows(CA2, Cnv, np.flatnonzero(polygon_area_2d(CA2, Cnv) < 0))
        XA2 = _to_frame(X3, OA, uA, wA)
        reverse_rows(XA2, nv, np.flatnonzero(polygon_area_2d(XA2, nv) < 0), lab)
        XA2, nv, lab = _clip_to(XA2, nv, lab, CA2, Cnv)
        X = _carry(OA[:, None] + XA2[..., :1] * uA[:, None] + XA2[..., 1:] * wA[:, None], P, n, ((O - P) * n).sum(1))
    else:
        X = X3
    poly = _to_frame(X, O, U, W)
    flip = polygon_area_2d(poly, nv) < 0
    reverse_rows(poly, nv, np.flatnonzero(flip), lab)
    if behind is None:
        poly, nv, lab = _clip_to(poly, nv, lab, C2, Cnv)
    keep = (nv >= 3) & (polygon_area_2d(poly, nv) > eps * eps)
    o = np.flatnonzero(keep)[np.argsort(query[keep], kind="stable")]
    return ProjectedOccluders(poly[o], nv[o], query[o], src[o], flip[o], lab[o])


def _resolve_clip_labels(occ, T2, tnv, tlabels, rel_tol=1e-7):
    """Edges that a shaft clip put on the target's boundary get the target edge's label."""
    lab = occ.labels.copy()
    r, k = np.nonzero(lab == CLIP_SHAFT)
    if len(r) == 0:
        return lab
    a = occ.poly[r, k]
    b = occ.poly[r, (k + 1) % np.maximum(occ.nv[r], 1)]
    t = occ.query[r]
    TA = T2[t]
    TB = np.take_along_axis(T2[t], ((np.arange(T2.shape[1])[None, :] + 1) % tnv[t][:, None])[..., None], axis=1)
    d = TB - TA
    L = np.linalg.norm(d, axis=-1)
    m = np.stack([-d[..., 1], d[..., 0]], -1) / np.where(L > 0, L, 1.0)[..., None]
    da = np.abs(((a[:, None] - TA) * m).sum(-1))
    db = np.abs(((b[:, None] - TA) * m).sum(-1))
    scale = np.nanmax(np.abs(T2[t]), axis=(1, 2))[:, None]
    ok = (da <= rel_tol * scale) & (db <= rel_tol * scale) & (np.arange(T2.shape[1])[None, :] < tnv[t][:, None]) & (L > 0)
    best = np.argmin(np.where(ok, da + db, np.inf), axis=1)
    lab[r, k] = np.where(ok.any(1), tlabels[t, best], CLIP_SHAFT)
    return lab


def _back_occluders(P, C3, Cnv, a_src, rpool, T, b_of, eps, folded=None):
    """Occluders between P and A (behind P) of each pair query, projected into B's frame.

    C3: the pair's region on B's plane; a_src: the reflected A piece (row of rpool) of the pair.
    The region is carried onto the reflected A plane, occluders are found there with the
    reflected pool, then carried back onto B's plane through P."""
    nA, oA = rpool.normals[a_src].copy(), rpool.offsets[a_src].copy()
    s = nA @ P - oA
    nA[s < 0] *= -1
    oA[s < 0] *= -1
    # central projection of C3 onto the reflected A plane
    CA = _carry(C3, P, nA, oA - nA @ P)
    u, w = plane_frames(nA)
    OA = CA[:, 0]
    fold = np.zeros(len(a_src), bool) if folded is None else folded[rpool.face[a_src]]
    occ = project_occluders(np.broadcast_to(P, (len(nA), 3)), CA, Cnv, nA, OA, u, w, rpool,
                            exclude_face=np.where(fold, -2, rpool.face[a_src]), exclude_row=a_src, eps=eps)
    if len(occ.query) == 0:
        return occ
    q = occ.query
    X = OA[q][:, None] + occ.poly[..., :1] * u[q][:, None] + occ.poly[..., 1:] * w[q][:, None]
    nB, OB = T.normals[b_of[q]], T.O[b_of[q]]
    poly = _to_frame(_carry(X, P, nB, ((OB - P) * nB).sum(1)), OB, T.U[b_of[q]], T.W[b_of[q]])
    area = polygon_area_2d(poly, occ.nv)
    lab = occ.labels.copy()
    flip = area < 0
    reverse_rows(poly, occ.nv, np.flatnonzero(flip), lab)
    return ProjectedOccluders(poly, occ.nv, q, occ.src, occ.flipped ^ flip, lab)


def _segment_sum(mask, seg, nseg):
    """Sum boolean columns of mask (k,E) by the segment id of each column (E,) -> (k,nseg)."""
    order = np.argsort(seg, kind="stable")
    m = mask[:, order].astype(np.int64)
    s = seg[order]
    starts = np.flatnonzero(np.concatenate([[True], s[1:] != s[:-1]]))
    sums = np.add.reduceat(m, starts, axis=1)
    out = np.zeros((mask.shape[0], nseg), np.int64)
    out[:, s[starts]] = sums
    return out


def _area(loop2):
    x, y = loop2[:, 0], loop2[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)))


def _winding(loop2):
    """Sum of turning angles / 2π: +1 for a counter-clockwise loop, -1 for a clockwise one."""
    d = np.roll(loop2, -1, 0) - loop2
    d2 = np.roll(d, -1, 0)
    ang = np.arctan2(d[:, 0] * d2[:, 1] - d[:, 1] * d2[:, 0], (d * d2).sum(1))
    return int(np.round(ang.sum() / (2 * np.pi)))


def _copies_other_pieces(a, b, chain, others, gap):
    """Whether every piece of the open ``chain`` (indices into pieces a_i -> b_i of one
    blocker pair) lies, both ends (so all of it), within ``gap`` of one of the pieces
    ``others`` (those of the pair's closed loops) that runs the same way: a copy of boundary
    that is already there (two edges in one plane through the point, both taken where the
    union should have taken one for both). The region on the left of both would be bounded
    twice along it, which no region is. Two open chains that copy each other stay open."""
    others = np.asarray(others, np.int64)
    if not len(others):
        return False
    pa, pb = a[others], b[others]
    d = pb - pa
    dd = np.maximum((d * d).sum(1), 1e-300)

    def near(x):                                  # (k,) x within gap of each other piece
        t = np.clip(((x - pa) * d).sum(1) / dd, 0.0, 1.0)
        return np.linalg.norm(pa + t[:, None] * d - x, axis=1) <= gap

    for i in chain:
        same_way = (d * (b[i] - a[i])).sum(1) > 0
        if not (near(a[i]) & near(b[i]) & same_way).any():
            return False
    return True


def _closes_thin(a, b, gap):
    """Whether the open chain of pieces a_i -> b_i (in order) is a thin loop left open: two or
    more pieces whose last end lies within the join distance of FormLoops (100 gaps) of the
    first start, and which, closed there, are thin by region.thin_loop.
    Those are the sides of a sliver of which the union kept one for both (its long sides
    within the gap of each other, see :func:`_form_loops`); like a thin loop, such a chain
    bounds no direction measurably. A lone piece, or a chain whose ends lie farther apart, is
    missing pieces: it stays open."""
    if len(a) < 2 or np.linalg.norm(b[-1] - a[0]) > 100 * gap:
        return False
    return thin_loop(np.concatenate([a, b[-1:]]), gap)


def _form_loops(a, b, gap=0.0, a3=None, b3=None, gap3=0.0):
    """FormLoops: chain pieces (a_i -> b_i) by matching each end to a start.

    Returns (loops, open_chains) as lists of index lists, each open chain whole, in order from
    its first piece (the one no end leads to). Where several pieces start at the
    point where one ends (a degenerate 0-cell), the next one is the first clockwise from the
    reverse of the incoming direction, which keeps the region on the left; ties fall back to
    the lowest index, so the map from incoming to outgoing pieces is a bijection (§5.2).

    gap: the coincidence tolerance the pieces were made with (ε in their plane). Within it,
    the union's rules take one of two near-coincident edges for both, or leave out an
    occluder thinner than it, so a corner where two pieces meet can come out twice, once on
    each: each copy within ``gap`` of the other piece's line, and up to gap / sin θ apart
    along the pieces when they meet at an angle θ (an occluder's edge where it pierces the
    blocker face meets the piercing line at a shallow angle). The union also pulls a vertex
    onto a line within ``gap`` of it that crosses a third boundary line at a shallow angle,
    covering the short piece of that third line between them: then only one copy lies on the
    other's line, the start ahead of the end along it. An occluder the union leaves out as
    thin (region.narrow_thin: within ``gap`` across) is up to the gap wide, so the pieces
    along its neighbours' edges can stop that far apart, on any lines.
    An end left without a start is joined to a start left without an end when they lie within
    two gaps of each other, or each lies within ``gap`` of the other's line, or one does with
    the start ahead of the end along that line, and they are at most 100 gaps apart (θ above
    about 0.6°), closest pairs first. Where the frame is not the pieces' own plane (a face
    seen folded, carried to its frame's plane from P, which stretches it), their ends in space
    ``a3``, ``b3`` are given too, and an end and a start within two ``gap3`` of each other
    there are close as well."""
    n = len(a)
    if n == 0:
        return [], []
    scale = max(float(np.ptp(np.concatenate([a, b]), axis=0).max()), 1e-300)
    tol = 1e-7 * scale
    D = np.linalg.norm(b[:, None, :] - a[None, :, :], axis=2)
    cand = D <= tol
    din = b - a
    nxt = np.full(n, -1, np.int64)
    taken = np.zeros(n, bool)
    # resolve unambiguous ends first, then the degenerate ones by angle
    counts = cand.sum(1)
    for i in np.argsort(counts, kind="stable"):
        js = np.flatnonzero(cand[i] & ~taken)
        if len(js) == 0:
            continue
        if len(js) > 1:
            r = -din[i]
            dout = din[js]
            # clockwise angle from r to each outgoing direction, in (0, 2π]
            ang = np.arctan2(r[0] * dout[:, 1] - r[1] * dout[:, 0], (r * dout).sum(1))
            cw = np.mod(-ang, 2 * np.pi)
            cw = np.where(cw <= 1e-12, 2 * np.pi, cw)
            js = js[np.lexsort((js, cw))]
        nxt[i] = js[0]
        taken[js[0]] = True
    if gap > 0:
        ends, starts = np.flatnonzero(nxt < 0), np.flatnonzero(~taken)
        if len(ends) and len(starts):
            Dg = D[np.ix_(ends, starts)]
            di = din / np.maximum(np.linalg.norm(din, axis=1), 1e-300)[:, None]
            w = a[starts][None, :, :] - b[ends][:, None, :]                 # end -> start
            off = lambda d_: np.abs(w[..., 0] * d_[..., 1] - w[..., 1] * d_[..., 0])
            ahead = lambda d_: (w * d_).sum(-1) > 0
            de, ds = di[ends][:, None, :], di[starts][None, :, :]
            on_end = off(de) <= gap                   # the start within the gap of the end's line
            on_start = off(ds) <= gap                 # the end within the gap of the start's line
            # both; or one, with the start ahead of the end along that line (a pulled vertex)
            near = (on_end & on_start) | (on_end & ahead(de)) | (on_start & ahead(ds))
            near |= Dg <= 2 * gap                     # or close (a thin occluder left out)
            if a3 is not None:
                near |= np.linalg.norm(a3[starts][None, :, :] - b3[ends][:, None, :], axis=2) <= 2 * gap3
            Dg = np.where(near & (Dg <= 100 * gap), Dg, np.inf)
            for k in np.argsort(Dg, axis=None, kind="stable"):
                i, j = divmod(int(k), len(starts))
                if not np.isfinite(Dg[i, j]):
                    break
                if nxt[ends[i]] < 0 and not taken[starts[j]]:
                    nxt[ends[i]] = starts[j]
                    taken[starts[j]] = True
    # an open chain whole, from its piece that no end leads to; then the loops (no open chain
    # runs into a loop: each piece is the next of at most one)
    return successor_walks(nxt, np.concatenate([np.flatnonzero(~taken), np.arange(n)]))


def successor_walks(nxt, starts):
    """(cycles, chains): the pieces followed from each of ``starts`` in turn through the
    successor array ``nxt`` (the piece after i, -1 for none) while they are not yet taken; a
    walk back to its start is a cycle, any other a chain (each piece the next of at most one)."""
    seen = np.zeros(len(nxt), bool)
    cycles, chains = [], []
    for s in starts:
        if seen[s]:
            continue
        path, i = [], s
        while i >= 0 and not seen[i]:
            seen[i] = True
            path.append(i)
            i = nxt[i]
        (cycles if i == s else chains).append(path)
    return cycles, chains


def visibility_polyhedron(scene, point, normal=None, include_lights=True) -> VisibilityPolyhedron:
    """V_P of ``point`` (3,): its V-cells and ``face_at``. A point on a face (within ε) takes
    that face as its up blocker and clips everything to its horizon (``normal`` overrides the
    face normal); a point in free space sees in all directions."""
    return VisibilityPolyhedron(scene, point, normal, include_lights)
