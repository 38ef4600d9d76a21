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

from .clip import clip_halfspace
from .lambert import edge_terms
from .polygons import plane_frame
from .region import visible_boundary
from .shaft import OccluderPool, project_occluders, reverse_rows

#: special values of VEHalfCell.e (scene half-edges are >= 0; light edges follow them)
DIAGONAL = -1          # seam between convex pieces of one face (never a boundary)
HORIZON = -2           # the plane of P's own face: the up blocker's own boundary
INTERSECTION = -3      # an occluder passing through the blocker face
REGION_TOLERANCE = 1e-9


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
    """Faces whose closed polygon contains ``point`` (within ε): (k,) face indices."""
    eps = scene.epsilon if tol is None else tol
    d = scene.face_normals @ point - scene.face_offsets
    cand = np.flatnonzero(np.abs(d) <= eps)
    out = []
    for f in cand:
        u, v = plane_frame(scene.face_normals[f])
        P3 = scene.vertices[scene.faces[f]]
        poly = np.stack([P3 @ u, P3 @ v], 1)
        p = np.array([point @ u, point @ v])
        if _point_in_loops(p, [poly]):
            out.append(int(f))
            continue
        a, b = poly, np.roll(poly, -1, 0)
        ab = b - a
        t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-300), 0, 1)
        if np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)) <= eps:
            out.append(int(f))
    return np.array(out, np.int64)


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


def union_boundary(T2, tnv, occ, tol):
    """visible_boundary over targets (rank -1) and their projected occluders (ranks 0..).

    T2 (Q,K,2) target polygons in their 2-D frames; occ: ProjectedOccluders with queries
    0..Q-1. Returns the BoundaryPieces and, per polygon row, (is_target, source row)."""
    Q = len(T2)
    Vm = max(T2.shape[1], occ.poly.shape[1])
    T2p = np.pad(T2, ((0, 0), (0, Vm - T2.shape[1]), (0, 0)))
    O2 = np.pad(occ.poly, ((0, 0), (0, Vm - occ.poly.shape[1]), (0, 0)))
    oq = occ.query
    if len(oq):
        first = np.concatenate([[True], oq[1:] != oq[:-1]])
        start = np.flatnonzero(first)
        rank_occ = np.arange(len(oq)) - np.repeat(start, np.diff(np.append(start, len(oq))))
    else:
        rank_occ = np.zeros(0, np.int64)
    polys = np.concatenate([T2p, O2])
    pnv = np.concatenate([tnv, occ.nv])
    pq = np.concatenate([np.arange(Q), oq])
    prank = np.concatenate([np.full(Q, -1), rank_occ])
    src = np.concatenate([np.arange(Q), np.arange(len(oq))])
    is_t = np.concatenate([np.ones(Q, bool), np.zeros(len(oq), bool)])
    order = np.argsort(pq, kind="stable")
    bp = visible_boundary(polys[order], pnv[order], pq[order], prank[order], tol)
    return bp, is_t[order], src[order]


class VisibilityPolyhedron:
    """V_P: the V-cells at a point. See the module docstring.

    Attributes: point (3,), normal (3,) or None, upface (own face or -1), vcells (list of
    VCell), halfcells (all VE half-cells), open_chains (half-cells that did not close; empty
    unless the input is broken), frames {face: (origin, u, v, n)}.
    """

    def __init__(self, scene, point, normal=None, include_lights=True):
        self.scene = scene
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
        scene, P = self.scene, self.point
        verts, nv, face, normals, offsets, labels, pool = targets_and_pool(scene, include_lights)
        self.n_faces = scene.n_faces
        eps = scene.epsilon
        h = normals @ P - offsets
        keep = np.abs(h) > eps
        verts, nv, face, normals, labels = verts[keep].copy(), nv[keep], face[keep], normals[keep].copy(), labels[keep].copy()
        h = h[keep]
        back = np.flatnonzero(h < 0)
        reverse_rows(verts, nv, back, labels)
        normals[back] *= -1
        forward_dir = np.ones(len(nv), bool)
        forward_dir[back] = False
        if self.normal is not None:
            n = np.broadcast_to(self.normal, (len(nv), 3))
            verts, nv, labels = clip_halfspace(verts, nv, n, -(n * P).sum(1), labels, HORIZON)
        alive = nv >= 3
        verts, nv, face, normals, labels = verts[alive], nv[alive], face[alive], normals[alive], labels[alive]
        forward_dir = forward_dir[alive]
        # one 2-D frame per blocker face so that the pieces of a face share coordinates
        frames = {}
        for f in np.unique(face):
            rows = np.flatnonzero(face == f)
            n = normals[rows[0]]
            u, v = plane_frame(n)
            r0 = rows[0]
            frames[int(f)] = (verts[r0, : nv[r0]].mean(0), u, v, n)
        self.frames = frames
        Q = len(nv)
        O = np.array([frames[int(f)][0] for f in face]).reshape(-1, 3)
        U = np.array([frames[int(f)][1] for f in face]).reshape(-1, 3)
        W = np.array([frames[int(f)][2] for f in face]).reshape(-1, 3)
        occ = project_occluders(np.broadcast_to(P, (Q, 3)), verts, nv, normals, O, U, W, pool,
                                exclude_face=face, eps=eps)
        T2 = np.stack([((verts - O[:, None]) * U[:, None]).sum(-1), ((verts - O[:, None]) * W[:, None]).sum(-1)], -1)
        ext = np.array([np.ptp(T2[i, : nv[i]], axis=0).max() for i in range(Q)]) if Q else np.zeros(0)
        bp, is_t, src = union_boundary(T2, nv, occ, REGION_TOLERANCE * np.maximum(ext, 1e-300))
        pt, ps = is_t[bp.poly], src[bp.poly]
        lab = np.full(len(ps), DIAGONAL, np.int64)
        lab[pt] = labels[ps[pt], bp.slot[pt]]
        lab[~pt] = occ.labels[ps[~pt], bp.slot[~pt]]
        # diagonals inside a face are seams of the convex split, not boundaries
        keep = ~(pt & (lab == DIAGONAL))
        q = bp.query[keep]
        lab = lab[keep]
        a2, b2 = bp.a[keep], bp.b[keep]
        fwd = np.ones(len(ps), bool)
        fwd[pt] = forward_dir[bp.query[pt]]
        fwd[~pt] = ~occ.flipped[ps[~pt]]
        fwd = (fwd ^ bp.reversed)[keep]
        a3 = O[q] + a2[:, :1] * U[q] + a2[:, 1:] * W[q]
        b3 = O[q] + b2[:, :1] * U[q] + b2[:, 1:] * W[q]
        down = face[q]
        self.halfcells = [VEHalfCell(self.upface, P, int(lab[i]), int(down[i]), a3[i], b3[i], bool(fwd[i]), i)
                          for i in range(len(q))]
        self._form_vcells(np.asarray(down), a2, b2)

    def _form_vcells(self, down, a2, b2):
        self.vcells, self.open_chains = [], []
        for f in np.unique(down):
            idx = np.flatnonzero(down == f)
            loops, open_ = _form_loops(a2[idx], b2[idx])
            self.open_chains.extend(int(idx[i]) for c in open_ for i in c)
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
                self.vcells.append(VCell(self.upface, self.point, int(f),
                                         [[self.halfcells[int(idx[i])] for i in loops[m]] for m in members]))

    # ------------------------------------------------------------------ queries
    def face_at(self, directions, chunk=20000) -> np.ndarray:
        """Face first seen from P along each direction (K,3): (K,) index, -1 for nothing.

        Lights count as faces n_faces + l. Directions below a surface point's horizon see
        its own face."""
        d = np.asarray(directions, float).reshape(-1, 3)
        out = np.full(len(d), -1, np.int64)
        if not self.vcells:
            if self.normal is not None:
                out[d @ self.normal < 0] = self.upface
            return out
        # flatten every loop edge of every cell, in the cell's 2-D frame
        ea, eb, ecell, cn, coff, cO, cU, cW, cface = [], [], [], [], [], [], [], [], []
        for c, cell in enumerate(self.vcells):
            O, U, W, n = self.frames[cell.downface]
            for loop in cell.boundaries:
                s = np.array([hc.start for hc in loop])
                s2 = np.stack([(s - O) @ U, (s - O) @ W], 1)
                ea.append(s2)
                eb.append(np.roll(s2, -1, 0))
                ecell.append(np.full(len(s2), c))
            cn.append(n); coff.append(n @ O); cO.append(O); cU.append(U); cW.append(W); cface.append(cell.downface)
        ea, eb, ecell = np.concatenate(ea), np.concatenate(eb), np.concatenate(ecell)
        cn, coff, cO, cU, cW = map(np.array, (cn, coff, cO, cU, cW))
        cface = np.array(cface)
        P = self.point
        for s0 in range(0, len(d), chunk):
            dd = d[s0:s0 + chunk]
            den = dd @ cn.T                                  # (k, C)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (coff - cn @ P)[None, :] / den
            t = np.where(np.isfinite(t) & (t > 0), t, np.inf)
            X = P[None, None, :] + t[..., None] * dd[:, None, :]
            X = np.where(np.isfinite(X), X, 0.0)
            x2u = ((X - cO[None]) * cU[None]).sum(-1)
            x2v = ((X - cO[None]) * cW[None]).sum(-1)
            px, py = x2u[:, ecell], x2v[:, ecell]            # (k, E)
            cond = (ea[None, :, 1] > py) != (eb[None, :, 1] > py)
            with np.errstate(divide="ignore", invalid="ignore"):
                xc = ea[None, :, 0] + (py - ea[None, :, 1]) * (eb[None, :, 0] - ea[None, :, 0]) / (eb[None, :, 1] - ea[None, :, 1])
            cross = cond & (xc > px)
            counts = _segment_sum(cross, ecell, len(self.vcells))
            inside = (counts % 2 == 1) & np.isfinite(t)
            tt = np.where(inside, t, np.inf)
            k = np.argmin(tt, axis=1)
            hit = np.isfinite(tt[np.arange(len(k)), k])
            res = np.where(hit, cface[k], -1)
            if self.normal is not None:
                res = np.where(dd @ self.normal < 0, self.upface, res)
            out[s0:s0 + chunk] = res
        return out

    def boundary_polylines(self) -> list:
        """Every boundary loop of every V-cell as a closed (n,3) polyline on its blocker."""
        return [np.array([hc.start for hc in loop]) for cell in self.vcells for loop in cell.boundaries]

    def light_factor(self, light_index: int, normal=None) -> float:
        """E/(π L) at P from the V-cells whose down blocker is the given light (§6.1).

        Lights emit from one side: seen from behind, the light blocks but gives nothing."""
        n = self.normal if normal is None else np.asarray(normal, float)
        light = self.scene.lights[light_index]
        if (self.point - light.center) @ light.normal <= 0:
            return 0.0
        f = self.n_faces + light_index
        g = 0.0
        for cell in self.vcells:
            if cell.downface != f:
                continue
            for loop in cell.boundaries:
                a = np.array([hc.start for hc in loop]) - self.point
                b = np.array([hc.end for hc in loop]) - self.point
                g += edge_terms(a, b, np.broadcast_to(n, a.shape)).sum()
        return -g / (2.0 * np.pi)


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


def _form_loops(a, b):
    """FormLoops: chain pieces (a_i -> b_i) by matching each end to a start.

    Returns (loops, open_chains) as lists of index lists. Where several pieces start at the
    point where one ends (a degenerate 0-cell), the next one is the first clockwise from the
    reverse of the incoming direction, which keeps the region on the left; ties fall back to
    the lowest index, so the map from incoming to outgoing pieces is a bijection (§5.2)."""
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
    seen = np.zeros(n, bool)
    loops, open_ = [], []
    for s in range(n):
        if seen[s]:
            continue
        chain, i = [], s
        while i >= 0 and not seen[i]:
            seen[i] = True
            chain.append(i)
            i = nxt[i]
        if i == s:
            loops.append(chain)
        else:
            open_.append(chain)
    return loops, open_


def visibility_polyhedron(scene, point, normal=None, include_lights=True) -> VisibilityPolyhedron:
    """V_P of ``point`` (3,): its V-cells and ``face_at``. A point on a face (within ε) takes
    that face as its up blocker and clips everything to its horizon (``normal`` overrides the
    face normal); a point in free space sees in all directions."""
    return VisibilityPolyhedron(scene, point, normal, include_lights)
