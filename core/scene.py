"""The scene the core works on: polygons with a half-edge mesh, lights and a ray oracle.

Faces stay polygons (n-gons kept). For the visibility computations every face is also split
into *convex pieces*: a planar convex face is its own single piece; a non-convex or non-planar
face is triangulated. Pieces are what gets clipped and projected; faces are what is reported.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import SceneError
from .halfedge import HalfEdgeMesh
from .lights import AreaLight
from .polygons import ear_clip, is_convex_2d, newell, plane_frame
from .rays import RayOracle

#: default ε relative to the scene size (bounding-box diagonal); Blender stores float32
#: coordinates, so coplanarity in a Blender scene only holds to about 1e-7 of its size.
DEFAULT_RELATIVE_EPSILON = 1e-6


@dataclass
class Scene:
    vertices: np.ndarray              # (N,3) world space
    faces: list                       # F int arrays (vertex indices, counter-clockwise = normal side)
    lights: list                      # AreaLight
    face_normals: np.ndarray          # (F,3) unit
    face_offsets: np.ndarray          # (F,) n.x = offset on the face plane
    face_area: np.ndarray             # (F,)
    face_object: np.ndarray           # (F,) index into object_names
    object_names: list
    mesh: HalfEdgeMesh
    piece_verts: np.ndarray           # (P,V,3) convex pieces, padded
    piece_nv: np.ndarray              # (P,)
    piece_face: np.ndarray            # (P,) owning face
    piece_normals: np.ndarray         # (P,3)
    piece_offsets: np.ndarray         # (P,)
    piece_edge: np.ndarray            # (P,V) half-edge index of each piece edge, -1 for a diagonal
    size: float
    epsilon: float
    report: list = field(default_factory=list)
    input_face_index: np.ndarray | None = None   # (F,) index of each kept face in the caller's list
    _rays: RayOracle | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_polygons(cls, vertices, faces, lights=(), *, face_object=None, object_names=None,
                      epsilon=None) -> "Scene":
        """Build a scene from world-space ``vertices (N,3)``, ``faces`` (sequences of vertex
        indices, counter-clockwise around the face normal) and :class:`AreaLight` s.

        face_object (F,) and object_names name the Blender object of each face in messages.
        epsilon: absolute ε; default ``DEFAULT_RELATIVE_EPSILON`` × scene size.
        Raises :class:`SceneError` for NaN/inf coordinates or when no usable face is left.
        """
        V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        faces_in = [np.asarray(f, dtype=np.int64).ravel() for f in faces]
        F_in = len(faces_in)
        fo = np.zeros(F_in, np.int64) if face_object is None else np.asarray(face_object, np.int64)
        names = list(object_names) if object_names is not None else ["<scene>"]
        report: list[str] = []

        def obj_name(f):
            k = int(fo[f]) if f < len(fo) else 0
            return names[k] if 0 <= k < len(names) else f"object #{k}"

        for f, idx in enumerate(faces_in):
            if len(idx) and (idx.min() < 0 or idx.max() >= len(V)):
                raise SceneError(f"Object '{obj_name(f)}': face {f} has a vertex index out of range")
        bad_v = ~np.all(np.isfinite(V), axis=1)
        if bad_v.any():
            bad_objs = sorted({obj_name(f) for f, idx in enumerate(faces_in) if bad_v[idx].any()})
            if bad_objs:
                raise SceneError("Object " + ", ".join(f"'{n}'" for n in bad_objs)
                                 + ": vertex coordinates are NaN or infinite")
            report.append(f"{int(bad_v.sum())} unused vertices with NaN coordinates ignored")

        used = np.unique(np.concatenate(faces_in)) if faces_in else np.zeros(0, np.int64)
        pts = [V[used]] + [l.corners for l in lights]
        allp = np.concatenate(pts) if sum(len(p) for p in pts) else np.zeros((1, 3))
        size = float(np.linalg.norm(allp.max(0) - allp.min(0))) or 1.0
        eps = float(epsilon) if epsilon is not None else DEFAULT_RELATIVE_EPSILON * size

        kept, normals, offsets, areas, dropped = [], [], [], [], 0
        kept_src = []
        for f, idx in enumerate(faces_in):
            # collapse repeated consecutive indices (duplicate vertices inside a face)
            if len(idx) > 1:
                idx = idx[np.concatenate([[True], idx[1:] != idx[:-1]])]
                if len(idx) > 1 and idx[0] == idx[-1]:
                    idx = idx[:-1]
            if len(idx) < 3:
                dropped += 1
                continue
            nn = newell(V[idx])
            a2 = float(np.linalg.norm(nn))
            if a2 <= (eps * eps):
                dropped += 1
                continue
            n = nn / a2
            kept.append(idx)
            kept_src.append(f)
            normals.append(n)
            offsets.append(float(n @ V[idx].mean(0)))
            areas.append(0.5 * a2)
        if dropped:
            report.append(f"{dropped} degenerate faces (zero area or fewer than 3 distinct vertices) skipped")
        if not kept:
            raise SceneError("The scene has no usable faces (no mesh, or every face is degenerate)")
        kept_src = np.array(kept_src, np.int64)
        mesh = HalfEdgeMesh(kept, len(V))
        report.extend(mesh.report())
        uniq, counts = np.unique(np.round(V[used] / max(eps, 1e-300)), axis=0, return_counts=True)
        if (counts > 1).any():
            report.append(f"{int((counts > 1).sum())} positions hold more than one vertex (duplicates): handled")

        pieces, pface, pedge = [], [], []
        nonplanar = 0
        for f, idx in enumerate(kept):
            P3 = V[idx]
            n = normals[f]
            he = np.arange(mesh.face_start[f], mesh.face_start[f + 1])
            dev = np.abs(P3 @ n - offsets[f]).max()
            u, w = plane_frame(n)
            P2 = np.stack([P3 @ u, P3 @ w], axis=1)
            if dev <= eps and is_convex_2d(P2, eps * np.linalg.norm(P2.max(0) - P2.min(0))):
                pieces.append(P3)
                pface.append(f)
                pedge.append(he)
                continue
            if dev > eps:
                nonplanar += 1
            for (i, j, k) in ear_clip(P2):
                pieces.append(P3[[i, j, k]])
                pface.append(f)
                K = len(idx)
                pedge.append(np.array([he[i] if j == (i + 1) % K else -1,
                                       he[j] if k == (j + 1) % K else -1,
                                       he[k] if i == (k + 1) % K else -1]))
        if nonplanar:
            report.append(f"{nonplanar} non-planar faces split into triangles")
        Vmax = max(len(p) for p in pieces)
        pv = np.zeros((len(pieces), Vmax, 3))
        pe = np.full((len(pieces), Vmax), -1, np.int64)
        pnv = np.array([len(p) for p in pieces], np.int64)
        for i, p in enumerate(pieces):
            pv[i, : len(p)] = p
            pe[i, : len(p)] = pedge[i]
        pn = np.zeros((len(pieces), 3))
        for i, p in enumerate(pieces):
            nn = newell(p)
            pn[i] = nn / np.linalg.norm(nn)
        pc = np.array([p.mean(0) for p in pieces])
        return cls(
            vertices=V, faces=kept, lights=list(lights),
            face_normals=np.array(normals), face_offsets=np.array(offsets), face_area=np.array(areas),
            face_object=fo[kept_src] if len(fo) == F_in else np.zeros(len(kept), np.int64),
            object_names=names, mesh=mesh,
            piece_verts=pv, piece_nv=pnv, piece_face=np.array(pface, np.int64),
            piece_normals=pn, piece_offsets=(pn * pc).sum(1), piece_edge=pe,
            size=size, epsilon=eps, report=report, input_face_index=kept_src)

    # ------------------------------------------------------------------ derived data
    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def triangles(self, include_lights: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Fan triangulation of the convex pieces: (T,3,3) corners and (T,) owning face.

        With ``include_lights`` the light polygons follow as faces n_faces + l (lights do not
        cast shadows in Cycles, so the shadow computations leave them out)."""
        tris, owner = [], []
        if include_lights:
            for i, l in enumerate(self.lights):
                c = l.corners
                tris.append(np.stack([np.repeat(c[:1], len(c) - 2, 0), c[1:-1], c[2:]], 1))
                owner.append(np.full(len(c) - 2, self.n_faces + i))
        for k in range(1, self.piece_verts.shape[1] - 1):
            ok = self.piece_nv > k + 1
            t = np.stack([self.piece_verts[ok, 0], self.piece_verts[ok, k], self.piece_verts[ok, k + 1]], 1)
            tris.append(t)
            owner.append(self.piece_face[ok])
        return np.concatenate(tris), np.concatenate(owner)

    @property
    def rays(self) -> RayOracle:
        """Ray oracle over the scene's faces (embree, or numpy when embree cannot load)."""
        if self._rays is None:
            tris, owner = self.triangles()
            self._rays = RayOracle(tris)
            self._rays.tri_face = owner
        return self._rays

    def ray_oracle(self, backend: str | None = None, include_lights: bool = False) -> RayOracle:
        tris, owner = self.triangles(include_lights)
        r = RayOracle(tris, backend=backend)
        r.tri_face = owner
        return r

    def first_face(self, origins, directions, include_lights: bool = False) -> np.ndarray:
        """Face first hit along each ray (-1 for none), by the ray oracle; lights are faces
        n_faces + l when ``include_lights``."""
        oracle = self.ray_oracle(include_lights=True) if include_lights else self.rays
        tri, _ = oracle.first_hit(origins, directions)
        return np.where(tri >= 0, oracle.tri_face[np.maximum(tri, 0)], -1)
