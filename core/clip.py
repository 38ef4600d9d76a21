"""Vectorized Sutherland–Hodgman clipping of many convex polygons at once.

Polygons are padded arrays ``verts (N,V,D)`` with vertex counts ``nv (N,)``; each row is
clipped by its own half-space ``{x : n.x + d >= 0}``. Clipping a convex polygon by one plane
adds at most one vertex, so the output has V+1 slots.
"""
from __future__ import annotations

import numpy as np


def clip_halfspace(verts: np.ndarray, nv: np.ndarray, n: np.ndarray, d: np.ndarray,
                   labels: np.ndarray | None = None, plane_label: int = -1):
    """Keep the part of each polygon where ``n . x + d >= 0``.

    verts (N,V,D), nv (N,), n (N,D), d (N,). Returns (verts (N,V+1,D), nv (N,)); rows that
    vanish get nv = 0. With ``labels`` (N,V) — a label per edge, edge k running from vertex
    k to k+1 — returns (verts, nv, labels (N,V+1)): kept parts of an edge keep its label and
    the new edge along the plane gets ``plane_label``.
    """
    N, V, D = verts.shape
    if N == 0:
        empty = (np.zeros((0, V + 1, D)), np.zeros(0, dtype=np.int64))
        return empty if labels is None else empty + (np.zeros((0, V + 1), dtype=np.int64),)
    idx = np.arange(V)
    valid = idx[None, :] < nv[:, None]
    s = np.einsum("nvd,nd->nv", verts, n) + d[:, None]
    # a vertex within rounding of the plane is on it: signs of noise there would count one
    # crossing too many at a near-duplicate vertex (a by-product of earlier clips) and give
    # more vertices than the V+1 slots hold
    scale = np.linalg.norm(n, axis=1) * np.abs(np.where(valid[..., None], verts, 0.0)).max((1, 2)) + np.abs(d)
    s = np.where(np.abs(s) <= 64 * np.finfo(float).eps * scale[:, None], 0.0, s)
    nxt = (idx[None, :] + 1) % np.maximum(nv, 1)[:, None]
    s_next = np.take_along_axis(s, nxt, axis=1)
    v_next = np.take_along_axis(verts, nxt[:, :, None], axis=1)
    keep_cur = valid & (s >= 0)
    # strict sign change only: a vertex exactly on the plane is kept once, never duplicated
    crossing = valid & (((s > 0) & (s_next < 0)) | ((s < 0) & (s_next > 0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crossing, s / np.where(crossing, s - s_next, 1.0), 0.0)
    x_cross = verts + t[:, :, None] * (v_next - verts)
    cand = np.stack([verts, x_cross], axis=2).reshape(N, 2 * V, D)
    mask = np.stack([keep_cur, crossing], axis=2).reshape(N, 2 * V)
    # stable compaction of the kept candidates to the front of each row
    order = np.argsort(~mask, axis=1, kind="stable")[:, : V + 1]
    out = np.take_along_axis(cand, order[:, :, None], axis=1)
    nv_out = mask.sum(axis=1)
    nv_out = np.where(nv_out >= 3, nv_out, 0)
    if labels is None:
        return out, nv_out
    # the edge leaving a kept vertex continues its edge, except where the vertex is on the
    # plane and its edge leaves the half-space: the polygon then runs along the plane to where
    # it comes back in; the edge leaving a crossing point runs along the plane when the
    # polygon was leaving the half-space there
    lab_kept = np.where((s == 0) & (s_next < 0), plane_label, labels)
    lab_cross = np.where(s >= 0, plane_label, labels)
    cand_lab = np.stack([lab_kept, lab_cross], axis=2).reshape(N, 2 * V)
    return out, nv_out, np.take_along_axis(cand_lab, order, axis=1)


def polygon_area_2d(verts: np.ndarray, nv: np.ndarray) -> np.ndarray:
    """Signed areas of padded 2-D polygons (N,V,2)."""
    N, V, _ = verts.shape
    idx = np.arange(V)
    nxt = (idx[None, :] + 1) % np.maximum(nv, 1)[:, None]
    b = np.take_along_axis(verts, nxt[:, :, None], axis=1)
    cr = verts[..., 0] * b[..., 1] - verts[..., 1] * b[..., 0]
    cr = np.where(idx[None, :] < nv[:, None], cr, 0.0)
    return 0.5 * cr.sum(axis=1)
