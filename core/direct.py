"""Exact direct light from polygonal area lights (paper §6.1, "exact penumbrae").

For a receiver point P with normal n, the light's visible region is the part of the light
polygon above P's horizon that no occluder hides: the union of the V-cells of P whose blocker
is the light (§5.1). Its boundary is found for many points at once (core.shaft projects the
occluders in each point's shaft, core.region takes the union), and Lambert's formula
integrates the cosine over it edge by edge. The result is E/π, Cycles' DIFFUSE/DIRECT unit.
"""
from __future__ import annotations

import numpy as np

from .clip import clip_halfspace
from .errors import Cancelled
from .lambert import edge_terms, polygon_factor
from .polygons import plane_frame
from .region import coincidence_tolerance, union_boundary
from .occluders import merged_pool
from .shaft import project_occluders

def horizon_clipped_light(light, points, normals):
    """The light polygon above each point's horizon: (M,K+1,3), counts (M,).

    Rows are empty (count 0) where the point is not on the lit side of the light."""
    M = len(points)
    K = len(light.corners)
    verts = np.broadcast_to(light.corners, (M, K, 3)).copy()
    nv = np.full(M, K, np.int64)
    lit = (points - light.center) @ light.normal > 0
    verts, nv = clip_halfspace(verts, nv, normals, -(normals * points).sum(1))
    return verts, np.where(lit, nv, 0)


def light_factor(scene, light, points, normals, pool=None) -> np.ndarray:
    """E/(π L) at each point for one light: the cosine-weighted visible solid angle over π.

    points, normals (M,3) world space, normals unit. Returns (M,).
    """
    points = np.asarray(points, np.float64)
    normals = np.asarray(normals, np.float64)
    pool = pool if pool is not None else merged_pool(scene)
    Th, nv = horizon_clipped_light(light, points, normals)
    factor = polygon_factor(points, normals, Th, nv)
    act = np.flatnonzero(nv >= 3)
    if len(act) == 0 or len(pool.nv) == 0:
        return factor
    u, v = plane_frame(light.normal)
    O = light.center
    n_t = np.broadcast_to(light.normal, (len(act), 3))
    occ = project_occluders(points[act], Th[act], nv[act], n_t,
                            np.broadcast_to(O, (len(act), 3)), np.broadcast_to(u, (len(act), 3)),
                            np.broadcast_to(v, (len(act), 3)), pool, eps=scene.epsilon)
    if len(occ.query) == 0:
        return factor
    shaded = np.unique(occ.query)               # local indices into act
    remap = np.full(len(act), -1, np.int64)
    remap[shaded] = np.arange(len(shaded))
    occ.query = remap[occ.query]
    T3 = Th[act[shaded]]
    T2 = np.stack([(T3 - O) @ u, (T3 - O) @ v], -1)
    ext = np.ptp(light.corners @ np.stack([u, v], 1), axis=0).max()
    bp, _, _ = union_boundary(T2, nv[act[shaded]], occ,
                              coincidence_tolerance(np.full(len(shaded), ext), scene.epsilon))
    gi = act[shaded][bp.query]
    a3 = O + bp.a[:, :1] * u + bp.a[:, 1:] * v - points[gi]
    b3 = O + bp.b[:, :1] * u + bp.b[:, 1:] * v - points[gi]
    g = edge_terms(a3, b3, normals[gi])
    vis = -np.bincount(bp.query, weights=g, minlength=len(shaded)) / (2.0 * np.pi)
    factor[act[shaded]] = vis
    return factor


def direct_light(scene, points, normals, *, rgb: bool = False, progress=None, chunk: int = 4096):
    """E/π at each point from all of the scene's lights (Cycles DIFFUSE, DIRECT pass).

    points, normals: (M,3) world space (normals need not be unit). Returns (M,), or (M,3)
    with each light's color when ``rgb``. ``progress(fraction) -> bool`` may return False to
    cancel (raises :class:`Cancelled`).
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    normals = np.asarray(normals, np.float64).reshape(-1, 3)
    ln = np.linalg.norm(normals, axis=1)
    normals = normals / np.where(ln > 0, ln, 1.0)[:, None]
    M = len(points)
    out = np.zeros((M, 3) if rgb else M)
    pool = merged_pool(scene)
    lights = list(scene.lights)
    total = max(1, len(lights) * M)
    done = 0
    for light in lights:
        for s in range(0, M, chunk):
            sl = slice(s, min(M, s + chunk))
            f = light_factor(scene, light, points[sl], normals[sl], pool) * light.radiance
            f = np.where(ln[sl] > 0, f, 0.0)
            if rgb:
                out[sl] += f[:, None] * light.color[None, :]
            else:
                out[sl] += f
            done += sl.stop - sl.start
            if progress is not None and progress(done / total) is False:
                raise Cancelled("cancelled")
    return out
