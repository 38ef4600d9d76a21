"""Lambert's formula for the projected solid angle of polygons (paper §6.1, Sillion–Puech).

For a receiver at P with unit normal n and a boundary edge from A to B (world points, a = A-P,
b = B-P), the edge term is

    g(a, b) = gamma * n . (a x b) / |a x b|,   gamma = angle(a, b).

A region bounded counter-clockwise as seen from P (from the lit side of a light) has

    E / (pi L) = -1/(2 pi) * sum over its boundary edges of g,

which is the unoccluded form factor from a point; holes and unions add up edge by edge.
"""
from __future__ import annotations

import numpy as np


def edge_terms(a: np.ndarray, b: np.ndarray, n: np.ndarray) -> np.ndarray:
    """g(a, b) for arrays (...,3) of edge ends relative to P, and normals n (...,3)."""
    c = np.cross(a, b)
    s = np.linalg.norm(c, axis=-1)
    d = (a * b).sum(axis=-1)
    gamma = np.arctan2(s, d)
    # gamma / s -> 1 / (a.b) when the edge is seen end-on from P (s -> 0, d > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(s > 1e-300, gamma / np.where(s > 1e-300, s, 1.0),
                         np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 0.0))
    return ratio * (n * c).sum(axis=-1)


def polygon_factor(points: np.ndarray, normals: np.ndarray, verts: np.ndarray, nv: np.ndarray) -> np.ndarray:
    """Unoccluded E/(pi L) of padded polygons, CCW seen from the points.

    points, normals: (M,3); verts: (M,V,3) padded; nv: (M,) vertex counts (< 3 gives 0).
    The polygons must lie above each point's horizon (clip them first).
    """
    M, V, _ = verts.shape
    idx = np.arange(V)
    nxt = (idx[None, :] + 1) % np.maximum(nv, 1)[:, None]
    a = verts - points[:, None, :]
    b = np.take_along_axis(verts, nxt[:, :, None], axis=1) - points[:, None, :]
    g = edge_terms(a, b, np.broadcast_to(normals[:, None, :], a.shape))
    g = np.where(idx[None, :] < nv[:, None], g, 0.0)
    return np.where(nv >= 3, -g.sum(axis=1) / (2.0 * np.pi), 0.0)
