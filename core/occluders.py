"""Coplanar merging of occluders: a subdivided flat face shadows like the one polygon it is.

A grid of coplanar quads (a subdivided box side, a tessellated wall) would enter every shaft
it crosses as dozens of pieces whose shared edges cancel in the union; merged, it is one
convex polygon. Faces are joined across shared mesh edges when their planes agree (within ε);
a joined component is replaced by its convex hull only where the hull's area equals the
component's area up to a sliver of width ε along its boundary (float32 grids are not quite
straight), so a non-convex union (an L-shaped floor) stays as it was. The merged pool
serves the bake only: V_P keeps the faces, since its cells name them.
"""
from __future__ import annotations

import numpy as np

from .polygons import hull_2d, plane_frame
from .shaft import OccluderPool


def _drop_collinear(h, eps):
    """Remove hull vertices within ε of the line through their neighbours (float32 grids)."""
    changed = True
    while changed and len(h) > 3:
        a, b = np.roll(h, 1, 0), np.roll(h, -1, 0)
        ab = b - a
        dist = np.abs(np.cross(ab, h - a)) / np.maximum(np.linalg.norm(ab, axis=1), 1e-300)
        k = int(np.argmin(dist))
        changed = dist[k] <= eps
        if changed:
            h = np.delete(h, k, axis=0)
    return h


def _components(scene, coplanar):
    """Connected components of faces joined by a shared edge where ``coplanar(f, g)`` holds:
    min-label propagation with pointer jumping, vectorized over the joining edges."""
    mesh = scene.mesh
    h = np.flatnonzero(mesh.opp >= 0)
    f, g = mesh.left[h], mesh.left[mesh.opp[h]]
    ok = (f < g) & coplanar(f, g)
    f, g = f[ok], g[ok]
    label = np.arange(scene.n_faces)
    while True:
        m = np.minimum(label[f], label[g])
        new = label.copy()
        np.minimum.at(new, f, m)
        np.minimum.at(new, g, m)
        new = new[new]                      # pointer jumping
        if np.array_equal(new, label):
            return label
        label = new


def merged_pool(scene) -> OccluderPool:
    """The scene's occluders with coplanar convex components merged (cached on the scene)."""
    cached = getattr(scene, "_merged_pool", None)
    if cached is not None:
        return cached
    n, off, eps = scene.face_normals, scene.face_offsets, scene.epsilon
    pieces_per_face = np.bincount(scene.piece_face, minlength=scene.n_faces)

    piece_of = np.full(scene.n_faces, -1)
    piece_of[scene.piece_face] = np.arange(len(scene.piece_face))
    valid = np.arange(scene.piece_verts.shape[1])[None, :] < scene.piece_nv[:, None]

    def coplanar(f, g):
        """Same orientation, and every vertex of g within ε of f's plane (float32 scenes)."""
        pg = piece_of[g]
        d = np.abs(np.einsum("nvd,nd->nv", scene.piece_verts[pg], n[f]) - off[f][:, None])
        near = np.where(valid[pg], d <= eps, True).all(1)
        return ((n[f] * n[g]).sum(1) > 0.5) & near & (pieces_per_face[f] == 1) & (pieces_per_face[g] == 1)
    comp = _components(scene, coplanar)
    roots, inverse, counts = np.unique(comp, return_inverse=True, return_counts=True)
    mesh = scene.mesh
    across = np.where(mesh.opp >= 0, comp[mesh.left[np.maximum(mesh.opp, 0)]], -1)
    border = across != comp[mesh.left]
    boundary_start, boundary_face = mesh.start[border], mesh.left[border]
    keep_piece = np.ones(len(scene.piece_nv), bool)
    new_polys = []
    for k in np.flatnonzero(counts > 1):
        faces = np.flatnonzero(inverse == k)
        nn = n[faces[0]]
        u, v = plane_frame(nn)
        idx = np.unique(boundary_start[np.isin(boundary_face, faces)])   # the hull of a union is that of its border
        X = scene.vertices[idx]
        hull = _drop_collinear(hull_2d(np.stack([X @ u, X @ v], 1)), eps)
        if len(hull) < 3:
            continue
        x, y = hull[:, 0], hull[:, 1]
        hull_area = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
        area = scene.face_area[faces].sum()
        perimeter = np.linalg.norm(np.roll(hull, -1, 0) - hull, axis=1).sum()
        if abs(hull_area - area) > eps * perimeter:
            continue          # the union is not convex (beyond an ε sliver): keep its faces
        w = off[faces[0]]
        P3 = hull[:, :1] * u + hull[:, 1:] * v + w * nn
        new_polys.append((P3, nn, w))
        keep_piece[np.isin(scene.piece_face, faces)] = False
    verts, nv = scene.piece_verts[keep_piece], scene.piece_nv[keep_piece]
    normals, offsets = scene.piece_normals[keep_piece], scene.piece_offsets[keep_piece]
    face, edge = scene.piece_face[keep_piece], scene.piece_edge[keep_piece]
    if new_polys:
        V = max(verts.shape[1], max(len(p) for p, _, _ in new_polys))
        nvp = np.zeros((len(new_polys), V, 3))
        for i, (p, _, _) in enumerate(new_polys):
            nvp[i, : len(p)] = p
        verts = np.concatenate([np.pad(verts, ((0, 0), (0, V - verts.shape[1]), (0, 0))), nvp])
        edge = np.concatenate([np.pad(edge, ((0, 0), (0, V - edge.shape[1])), constant_values=-1),
                               np.full((len(new_polys), V), -1, np.int64)])
        nv = np.concatenate([nv, [len(p) for p, _, _ in new_polys]])
        normals = np.concatenate([normals, [q for _, q, _ in new_polys]])
        offsets = np.concatenate([offsets, [w for _, _, w in new_polys]])
        face = np.concatenate([face, np.full(len(new_polys), -1)])
    pool = OccluderPool(verts, nv, normals, offsets, face, edge)
    scene._merged_pool = pool
    return pool
