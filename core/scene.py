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
from .polygons import ear_clip, plane_frame, plane_frames
from .rays import RayOracle

#: default ε relative to the scene size (bounding-box diagonal); Blender stores float32
#: coordinates, so coplanarity in a Blender scene only holds to about 1e-7 of its size.
DEFAULT_RELATIVE_EPSILON = 1e-6


def _newell_rows(P, nv):
    """Newell normals of padded polygons (n,V,3) with counts (n,): (n,3), length 2 × area."""
    V = P.shape[1]
    idx = np.arange(V)
    nxt = (idx[None, :] + 1) % np.maximum(nv, 1)[:, None]
    Q = np.take_along_axis(P, nxt[:, :, None], axis=1)
    c = np.cross(P, Q)
    return np.where((idx[None, :] < nv[:, None])[..., None], c, 0.0).sum(1)


def _face_planes(V, faces_in, eps):
    """Faces kept (consecutive repeated indices collapsed; fewer than 3 left, or zero area:
    dropped), with unit normals, plane offsets and areas, vectorized by face size."""
    F = len(faces_in)
    sizes = np.array([len(f) for f in faces_in], np.int64)
    cleaned = list(faces_in)
    repeats = []
    for k in np.unique(sizes[sizes > 1]):
        rows = np.flatnonzero(sizes == k)
        I = np.stack([faces_in[f] for f in rows])
        repeats.append(rows[np.any(I == np.roll(I, -1, axis=1), axis=1)])
    for f in np.concatenate(repeats) if repeats else []:   # rare: a face that repeats a vertex
        idx = faces_in[f]
        idx = idx[np.concatenate([[True], idx[1:] != idx[:-1]])]
        if len(idx) > 1 and idx[0] == idx[-1]:
            idx = idx[:-1]
        cleaned[f] = idx
        sizes[f] = len(idx)
    normal = np.zeros((F, 3))
    area2 = np.zeros(F)
    offset = np.zeros(F)
    for k in np.unique(sizes[sizes >= 3]):
        rows = np.flatnonzero(sizes == k)
        I = np.stack([cleaned[f] for f in rows])
        P = V[I]
        nn = _newell_rows(P, np.full(len(rows), k))
        a2 = np.linalg.norm(nn, axis=1)
        normal[rows] = nn / np.where(a2 > 0, a2, 1.0)[:, None]
        area2[rows] = a2
        offset[rows] = (normal[rows] * P.mean(1)).sum(1)
    good = (sizes >= 3) & (area2 > eps * eps)
    src = np.flatnonzero(good)
    return ([cleaned[f] for f in src], normal[src], offset[src], 0.5 * area2[src], src,
            int(F - len(src)))


def _convex_pieces(V, faces, normals, offsets, mesh, eps):
    """Convex pieces of the faces: a planar convex face is its own piece (vectorized by face
    size); a non-convex or non-planar one is ear-clipped into triangles (a loop over those
    rare faces only). Returns padded piece vertices, counts, owning face, the half-edge of
    each piece edge (-1 for a diagonal) and the number of non-planar faces."""
    sizes = np.array([len(f) for f in faces], np.int64)
    simple = np.zeros(len(faces), bool)
    nonplanar = np.zeros(len(faces), bool)
    for k in np.unique(sizes):
        rows = np.flatnonzero(sizes == k)
        P = V[np.stack([faces[f] for f in rows])]               # (n,k,3)
        n = normals[rows]
        dev = np.abs((P * n[:, None]).sum(-1) - offsets[rows][:, None]).max(1)
        u, w = plane_frames(n)
        P2 = np.stack([(P * u[:, None]).sum(-1), (P * w[:, None]).sum(-1)], -1)
        d = np.roll(P2, -1, axis=1) - P2
        cr = d[..., 0] * np.roll(d[..., 1], -1, axis=1) - d[..., 1] * np.roll(d[..., 0], -1, axis=1)
        ext = (P2.max(1) - P2.min(1)).max(1)
        convex = np.all(cr >= -(eps * ext)[:, None], axis=1)
        simple[rows] = (dev <= eps) & convex
        nonplanar[rows] = dev > eps
    Vmax = int(sizes.max())
    s_rows = np.flatnonzero(simple)
    pv = np.zeros((len(s_rows), Vmax, 3))
    pe = np.full((len(s_rows), Vmax), -1, np.int64)
    for k in np.unique(sizes[s_rows]):
        sel = np.flatnonzero(sizes[s_rows] == k)
        fr = s_rows[sel]
        pv[sel, :k] = V[np.stack([faces[f] for f in fr])]
        pe[sel, :k] = mesh.face_start[fr][:, None] + np.arange(k)[None, :]
    pnv = sizes[s_rows].copy()
    pface = s_rows.copy()
    extra_v, extra_e, extra_f = [], [], []
    for f in np.flatnonzero(~simple):
        idx = faces[f]
        P3 = V[idx]
        u, w = plane_frame(normals[f])
        P2 = np.stack([P3 @ u, P3 @ w], axis=1)
        he = np.arange(mesh.face_start[f], mesh.face_start[f + 1])
        K = len(idx)
        for (i, j, k) in ear_clip(P2):
            extra_v.append(P3[[i, j, k]])
            extra_e.append([he[i] if j == (i + 1) % K else -1, he[j] if k == (j + 1) % K else -1,
                            he[k] if i == (k + 1) % K else -1])
            extra_f.append(f)
    if extra_v:
        ev = np.zeros((len(extra_v), Vmax, 3))
        ev[:, :3] = np.array(extra_v)
        ee = np.full((len(extra_v), Vmax), -1, np.int64)
        ee[:, :3] = np.array(extra_e)
        pv = np.concatenate([pv, ev])
        pe = np.concatenate([pe, ee])
        pnv = np.concatenate([pnv, np.full(len(extra_v), 3)])
        pface = np.concatenate([pface, extra_f])
    return pv, pnv, pface.astype(np.int64), pe, int(nonplanar.sum())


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
    _rays_with_lights: RayOracle | None = None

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

        kept, normals, offsets, areas, kept_src, dropped = _face_planes(V, faces_in, eps)
        if dropped:
            report.append(f"{dropped} degenerate faces (zero area or fewer than 3 distinct vertices) skipped")
        if not kept:
            raise SceneError("The scene has no usable faces (no mesh, or every face is degenerate)")
        mesh = HalfEdgeMesh(kept, len(V))
        report.extend(mesh.report())
        uniq, counts = np.unique(np.round(V[used] / max(eps, 1e-300)), axis=0, return_counts=True)
        if (counts > 1).any():
            report.append(f"{int((counts > 1).sum())} positions hold more than one vertex (duplicates): handled")
        pv, pnv, pface, pe, nonplanar = _convex_pieces(V, kept, normals, offsets, mesh, eps)
        if nonplanar:
            report.append(f"{nonplanar} non-planar faces split into triangles")
        nn = _newell_rows(pv, pnv)
        pn = nn / np.linalg.norm(nn, axis=1, keepdims=True)
        valid = np.arange(pv.shape[1])[None, :] < pnv[:, None]
        pc = np.where(valid[..., None], pv, 0.0).sum(1) / pnv[:, None]
        return cls(
            vertices=V, faces=kept, lights=list(lights),
            face_normals=normals, face_offsets=offsets, face_area=areas,
            face_object=fo[kept_src] if len(fo) == F_in else np.zeros(len(kept), np.int64),
            object_names=names, mesh=mesh,
            piece_verts=pv, piece_nv=pnv, piece_face=pface,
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

    def nonplanar_faces(self) -> np.ndarray:
        """(F,) whether each face is not planar: a corner more than ε off its plane, so that it is
        built on triangles in planes of their own. Computed once (the scene does not change);
        the array is shared, not to be written."""
        cached = getattr(self, "_nonplanar", None)
        if cached is not None:
            return cached
        m = self.mesh
        # each face's largest distance of a corner from its plane, over its half-edges
        hf = m.left
        dev = np.abs((self.vertices[m.start] * self.face_normals[hf]).sum(1) - self.face_offsets[hf])
        far = np.zeros(self.n_faces)
        np.maximum.at(far, hf, dev)
        self._nonplanar = (np.bincount(self.piece_face, minlength=self.n_faces) > 1) & (far > self.epsilon)
        return self._nonplanar

    def split_nonplanar(self):
        """This scene with every non-planar face replaced by its triangle pieces (as faces of
        their own, on the same vertices, ε and lights), and the face of this scene each of its
        faces comes from: (scene, origin (F',)); None when every face is planar. Planar faces,
        convex or not, stay as they are. The crease between two triangles of a split face is
        then an edge of the mesh, where a line can graze it."""
        m = self.mesh
        split = self.nonplanar_faces()
        if not split.any():
            return None
        # the split faces' pieces (triangles), as vertex indices: their corners are copies of
        # the face's vertices, matched exactly against the face's padded loop
        p = np.flatnonzero(split[self.piece_face])
        f = self.piece_face[p]
        size = m.face_start[1:] - m.face_start[:-1]
        K = int(size[f].max())
        slot = np.minimum(np.arange(K)[None], size[f][:, None] - 1)
        loop = m.start[m.face_start[f][:, None] + slot]                      # (n, K) vertex ids
        hit = np.all(self.vertices[loop][:, None, :, :] == self.piece_verts[p, :3][:, :, None, :], axis=3)
        tri = np.take_along_axis(loop, np.argmax(hit, axis=2), axis=1)      # (n, 3)
        # every face in order, a split one as its triangles in piece order (the pieces of
        # split faces come in face order)
        tris = iter(np.split(tri, np.flatnonzero(np.diff(f)) + 1))
        faces, origin = [], []
        for g, idx in enumerate(self.faces):
            t = next(tris).tolist() if split[g] else [list(idx)]
            faces += t
            origin += [g] * len(t)
        origin = np.asarray(origin, np.int64)
        work = Scene.from_polygons(self.vertices, faces, self.lights, face_object=self.face_object[origin],
                                   object_names=self.object_names, epsilon=self.epsilon)
        return work, origin[work.input_face_index]

    @property
    def rays(self) -> RayOracle:
        """Ray oracle over the scene's faces (embree, or numpy when embree cannot load)."""
        if self._rays is None:
            self._rays = self.ray_oracle()
        return self._rays

    def ray_oracle(self, backend: str | None = None, include_lights: bool = False) -> RayOracle:
        """A new ray oracle; ``tri_face`` maps its triangles to faces (lights: n_faces + l)."""
        tris, owner = self.triangles(include_lights)
        r = RayOracle(tris, backend=backend)
        r.tri_face = owner
        return r

    def first_face(self, origins, directions, include_lights: bool = False) -> np.ndarray:
        """Face first hit along each ray (-1 for none), by the ray oracle; lights are faces
        n_faces + l when ``include_lights``."""
        if include_lights:
            if self._rays_with_lights is None:
                self._rays_with_lights = self.ray_oracle(include_lights=True)
            oracle = self._rays_with_lights
        else:
            oracle = self.rays
        tri, _ = oracle.first_hit(origins, directions)
        return np.where(tri >= 0, oracle.tri_face[np.maximum(tri, 0)], -1)
