"""Occluders of a target polygon as seen from a point, projected into the target's plane.

For a query (P, T) the only scene points that can hide part of T from P lie in the pyramid
with apex P over T (the *shaft*). Each candidate piece is culled by bounding boxes and by its
plane, clipped to the pyramid in 3-D (planes through P and each edge of T, and T's plane),
then centrally projected from P onto T's plane. The result is a convex polygon inside T: the
part of T that the piece hides. Faces whose plane contains P hide nothing (they are seen
edge-on), which is what makes corners of aligned scenes well defined.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clip import clip_halfspace, polygon_area_2d


@dataclass
class OccluderPool:
    """Convex polygons that may occlude: (P,V,3) padded, with planes and owning ids."""

    verts: np.ndarray
    nv: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    face: np.ndarray       # id reported for the piece (scene face, or n_faces + light index)
    edge: np.ndarray       # (P,V) half-edge id of each piece edge (-1 none)

    def __post_init__(self):
        valid = np.arange(self.verts.shape[1])[None, :] < self.nv[:, None]
        big = np.where(valid[..., None], self.verts, np.nan)
        self.lo = np.nanmin(big, axis=1)
        self.hi = np.nanmax(big, axis=1)

    @classmethod
    def from_scene(cls, scene) -> "OccluderPool":
        """The scene's convex pieces, one occluder each (V_P and reference paths)."""
        return cls(scene.piece_verts, scene.piece_nv, scene.piece_normals, scene.piece_offsets,
                   scene.piece_face, scene.piece_edge)


@dataclass
class ProjectedOccluders:
    poly: np.ndarray    # (N,V,2) CCW in the target frame
    nv: np.ndarray      # (N,)
    query: np.ndarray   # (N,) sorted
    src: np.ndarray     # (N,) pool index
    flipped: np.ndarray  # (N,) True where the vertex order was reversed to make it CCW
    labels: np.ndarray  # (N,V) per edge: pool edge label, CLIP_SHAFT or CLIP_TARGET_PLANE


    @classmethod
    def empty(cls) -> "ProjectedOccluders":
        return cls(np.zeros((0, 3, 2)), np.zeros(0, np.int64), np.zeros(0, np.int64),
                   np.zeros(0, np.int64), np.zeros(0, bool), np.zeros((0, 3), np.int64))

    def take(self, rows) -> "ProjectedOccluders":
        """The given rows (an index array or a boolean mask), in that order."""
        return ProjectedOccluders(self.poly[rows], self.nv[rows], self.query[rows], self.src[rows],
                                  self.flipped[rows], self.labels[rows])


#: edge labels of clipped occluders: along the shaft's side (lies on the target's boundary)
#: and along the target's plane (the occluder passes through the target: an intersection)
CLIP_SHAFT = -4
CLIP_TARGET_PLANE = -3


def reverse_rows(v, nv, rows, labels=None):
    """Reverse the vertex order of the given rows in place (edge labels follow their edge)."""
    V = v.shape[1]
    idx = np.arange(V)[None, :]
    n = nv[rows][:, None]
    ridx = np.where(idx < n, n - 1 - idx, idx)
    v[rows] = np.take_along_axis(v[rows], ridx[:, :, None], axis=1)
    if labels is not None:
        # new edge i runs w_i -> w_{i+1} = v_{n-1-i} -> v_{n-2-i}: old edge n-2-i, reversed
        lidx = np.where(idx < n, (n - 2 - idx) % np.maximum(n, 1), idx)
        labels[rows] = np.take_along_axis(labels[rows], lidx, axis=1)


def _candidate_pairs(qlo, qhi, pool, pair_budget, points, targets, tvalid, eps, block=64):
    """(query, piece) pairs whose bounding boxes overlap, in batches of about pair_budget.

    Two levels: queries sorted along a coarse grid are grouped in blocks; a block's box, and
    the planes of the pieces against all of the block's points and target corners, select
    the pieces worth testing one by one (a loop per block, not per point)."""
    Q = len(qlo)
    if Q == 0 or len(pool.nv) == 0:
        return
    c = 0.5 * (qlo + qhi)
    span = np.maximum(np.ptp(c, axis=0), 1e-300)
    cell = np.floor((c - c.min(0)) / span * 15.999).astype(np.int64)
    order = np.lexsort((cell[:, 2], cell[:, 1], cell[:, 0]))
    acc_q, acc_p, n_acc = [], [], 0
    for b0 in range(0, Q, block):
        qs = order[b0:b0 + block]
        blo, bhi = qlo[qs].min(0), qhi[qs].max(0)
        cand = np.flatnonzero(np.all(pool.hi >= blo, axis=1) & np.all(pool.lo <= bhi, axis=1))
        if len(cand) == 0:
            continue
        # a piece whose plane has every point and target corner of the block on one side
        # (or on it) comes between none of them
        X = np.concatenate([points[qs], targets[qs][tvalid[qs]]])
        sX = X @ pool.normals[cand].T - pool.offsets[cand]
        split = ~(np.all(sX >= -eps, axis=0) | np.all(sX <= eps, axis=0))
        cand = cand[split]
        if len(cand) == 0:
            continue
        ov = np.all(qlo[qs, None, :] <= pool.hi[cand][None], axis=2) & \
            np.all(qhi[qs, None, :] >= pool.lo[cand][None], axis=2)
        a, b = np.nonzero(ov)
        acc_q.append(qs[a]); acc_p.append(cand[b]); n_acc += len(a)
        if n_acc >= pair_budget:
            yield np.concatenate(acc_q), np.concatenate(acc_p)
            acc_q, acc_p, n_acc = [], [], 0
    if acc_q:
        yield np.concatenate(acc_q), np.concatenate(acc_p)


def project_occluders(points, targets, tnv, tnormal, origin, u, v, pool: OccluderPool,
                      exclude_face=None, eps=1e-9, pair_budget=400_000, exclude_row=None) -> ProjectedOccluders:
    """Project every pool piece that can hide part of target q from point q.

    points (Q,3); targets (Q,K,3) convex, CCW seen from the point; tnv (Q,); tnormal (Q,3) unit
    normal of the target with the point on its positive side; origin, u, v (Q,3) the target's
    2-D frame. exclude_face (Q,) pool ``face`` id to skip per query (the target's own face);
    exclude_row (Q,) a pool row to skip per query (the target's own piece, where the pieces of
    its face are not in one plane and so can hide each other).
    """
    Q, K, _ = targets.shape
    kidx = np.arange(K)
    tvalid = kidx[None, :] < tnv[:, None]
    big = np.where(tvalid[..., None], targets, np.nan)
    qlo = np.minimum(np.nanmin(big, axis=1), points) - eps
    qhi = np.maximum(np.nanmax(big, axis=1), points) + eps
    out_poly, out_nv, out_q, out_src, out_flip, out_lab = [], [], [], [], [], []
    # memory per pair grows with the vertices a clipped piece can reach (V + K)
    budget = max(2_000, min(pair_budget, 8_000_000 // (pool.verts.shape[1] + K)))
    for qi, pj in _candidate_pairs(qlo, qhi, pool, budget, points, targets, tvalid, eps):
        if exclude_face is not None or exclude_row is not None:
            k = np.ones(len(qi), bool)
            if exclude_face is not None:
                k &= pool.face[pj] != exclude_face[qi]
            if exclude_row is not None:
                k &= pj != exclude_row[qi]
            qi, pj = qi[k], pj[k]
        # plane tests: a piece whose plane holds P is seen edge-on; one whose plane leaves P
        # and the whole target on one side cannot come between them
        sP = (pool.normals[pj] * points[qi]).sum(1) - pool.offsets[pj]
        sT = np.einsum("nkd,nd->nk", targets[qi], pool.normals[pj]) - pool.offsets[pj][:, None]
        tv = tvalid[qi]
        above = np.where(tv, sT >= -eps, True).all(1) & (sP >= -eps)
        below = np.where(tv, sT <= eps, True).all(1) & (sP <= eps)
        k = (np.abs(sP) > eps) & ~above & ~below
        qi, pj = qi[k], pj[k]
        if len(qi) == 0:
            continue
        verts, nv, lab = pool.verts[pj], pool.nv[pj], pool.edge[pj]
        P = points[qi]
        T = targets[qi]
        cen = np.nansum(np.where(tv[k][..., None], T, 0.0), axis=1) / tnv[qi][:, None]
        # the shaft's side planes, one per target edge, oriented inwards
        nxt = (np.arange(K)[None, :] + 1) % np.maximum(tnv[qi], 1)[:, None]
        A = T
        B = np.take_along_axis(T, nxt[:, :, None], axis=1)
        c = np.cross(A - P[:, None], B - P[:, None])                     # (n,K,3)
        c *= np.sign((c * (cen - P)[:, None]).sum(-1))[..., None]
        # an edge of (nearly) zero length, a clipping by-product, spans no plane with P:
        # its rounding-noise normal would cut the shaft at random
        scale = np.linalg.norm(A - P[:, None], axis=-1) * np.linalg.norm(B - P[:, None], axis=-1)
        use = (np.arange(K)[None, :] < tnv[qi][:, None]) & (np.linalg.norm(c, axis=-1) > 1e-9 * scale)
        d = -(c * P[:, None]).sum(-1)
        # only planes that cut a piece need clipping; a piece wholly outside one is culled
        s = np.einsum("nkd,nvd->nkv", c, verts) + d[..., None]
        vvalid = np.arange(verts.shape[1])[None, None, :] < nv[:, None, None]
        outside = use & np.all(np.where(vvalid, s < 0, True), axis=2)
        cuts = use & np.any(vvalid & (s < 0), axis=2)
        alive = ~outside.any(1)
        order = np.argsort(~cuts, axis=1, kind="stable")
        m = int(cuts[alive].sum(1).max()) if alive.any() else 0
        # room for one more vertex per cut; each step clips only the rows its plane cuts
        verts = np.pad(verts, ((0, 0), (0, m), (0, 0)))
        lab = np.pad(lab, ((0, 0), (0, m)), constant_values=-1)
        width = verts.shape[1] - m
        for j in range(m):
            e = order[:, j]
            rows = np.flatnonzero(np.take_along_axis(cuts, e[:, None], axis=1)[:, 0] & alive)
            er = e[rows]
            n = c[rows, er]
            v2, nv2, l2 = clip_halfspace(verts[rows, :width], nv[rows], n, d[rows, er],
                                         lab[rows, :width], CLIP_SHAFT)
            width += 1
            verts[rows, :width], nv[rows], lab[rows, :width] = v2, nv2, l2
        verts, lab = verts[:, :width], lab[:, :width]
        nv = np.where(alive, nv, 0)
        tn = tnormal[qi]
        verts, nv, lab = clip_halfspace(verts, nv, tn, -(tn * T[:, 0]).sum(1), lab, CLIP_TARGET_PLANE)
        alive = nv >= 3
        verts, nv, qi, pj, P, T, tn = verts[alive], nv[alive], qi[alive], pj[alive], P[alive], T[alive], tn[alive]
        lab = lab[alive]
        if len(qi) == 0:
            continue
        hP = (tn * (P - T[:, 0])).sum(1)
        hx = np.einsum("nvd,nd->nv", verts, tn) - (tn * T[:, 0]).sum(1)[:, None]
        den = hP[:, None] - hx
        scale = np.where(den > 0, hP[:, None] / np.where(den > 0, den, 1.0), 0.0)
        xp = P[:, None, :] + (verts - P[:, None, :]) * scale[..., None]
        O = origin[qi][:, None, :]
        p2 = np.stack([((xp - O) * u[qi][:, None, :]).sum(-1), ((xp - O) * v[qi][:, None, :]).sum(-1)], -1)
        area = polygon_area_2d(p2, nv)
        flip = area < 0
        reverse_rows(p2, nv, np.flatnonzero(flip), lab)
        keep = np.abs(area) > (eps * eps)
        out_poly.append(p2[keep]); out_nv.append(nv[keep]); out_q.append(qi[keep])
        out_src.append(pj[keep]); out_flip.append(flip[keep]); out_lab.append(lab[keep])
    if not out_poly:
        return ProjectedOccluders.empty()
    Vm = max(p.shape[1] for p in out_poly)
    poly = np.concatenate([np.pad(p, ((0, 0), (0, Vm - p.shape[1]), (0, 0))) for p in out_poly])
    labs = np.concatenate([np.pad(l, ((0, 0), (0, Vm - l.shape[1])), constant_values=-1) for l in out_lab])
    order = np.argsort(np.concatenate(out_q), kind="stable")
    return ProjectedOccluders(poly[order], np.concatenate(out_nv)[order], np.concatenate(out_q)[order],
                              np.concatenate(out_src)[order], np.concatenate(out_flip)[order], labs[order])
