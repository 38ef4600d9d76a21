"""Half-edge mesh of the scene (paper §3): ``e.start``, ``e.end``, ``e.opp``, ``e.next``, ``e.left``.

Storage is a set of parallel integer arrays, one entry per half-edge; :class:`HalfEdge` is a
light view with the paper's attribute names. Blender scenes are rarely closed manifolds, so the
structure tolerates them: a boundary half-edge has ``opp == -1``, an undirected edge shared by
more than two faces is *non-manifold* (``opp == -1`` on all of its half-edges) and two faces
that traverse a shared edge in the same direction are *flipped* (paired, and flagged).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HalfEdge:
    """One directed edge of face ``left``, from vertex ``start`` to vertex ``end``."""

    mesh: "HalfEdgeMesh"
    index: int

    @property
    def start(self) -> int:
        return int(self.mesh.start[self.index])

    @property
    def end(self) -> int:
        return int(self.mesh.end[self.index])

    @property
    def left(self) -> int:
        return int(self.mesh.left[self.index])

    @property
    def next(self) -> "HalfEdge":
        return HalfEdge(self.mesh, int(self.mesh.next[self.index]))

    @property
    def opp(self) -> "HalfEdge | None":
        o = int(self.mesh.opp[self.index])
        return None if o < 0 else HalfEdge(self.mesh, o)


class HalfEdgeMesh:
    """Half-edges of a polygon soup that shares vertex indices.

    Arrays (H = number of half-edges): ``start``, ``end``, ``left`` (face), ``next``, ``opp``
    (-1: boundary or non-manifold), ``flipped`` (bool), ``nonmanifold`` (bool); ``face_start``
    (F+1,) so that the half-edges of face f are ``face_start[f]:face_start[f+1]`` in order.
    """

    def __init__(self, faces: list[np.ndarray], n_vertices: int):
        sizes = np.array([len(f) for f in faces], dtype=np.int64)
        self.face_start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        H = int(self.face_start[-1])
        self.start = (np.concatenate(faces).astype(np.int64) if faces else np.zeros(0, np.int64))
        self.left = np.repeat(np.arange(len(faces), dtype=np.int64), sizes)
        local = np.arange(H, dtype=np.int64) - self.face_start[self.left]
        nxt_local = (local + 1) % sizes[self.left]
        self.next = self.face_start[self.left] + nxt_local
        self.end = self.start[self.next]
        self.n_vertices = int(n_vertices)
        self.opp = np.full(H, -1, dtype=np.int64)
        self.flipped = np.zeros(H, dtype=bool)
        self.nonmanifold = np.zeros(H, dtype=bool)
        if H:
            self._pair()

    def _pair(self) -> None:
        lo = np.minimum(self.start, self.end)
        hi = np.maximum(self.start, self.end)
        key = lo * self.n_vertices + hi
        order = np.argsort(key, kind="stable")
        ks = key[order]
        first = np.concatenate([[True], ks[1:] != ks[:-1]])
        group = np.cumsum(first) - 1
        counts = np.bincount(group)
        mult = counts[group]
        # exactly two half-edges on one undirected edge: a manifold pair
        two = np.flatnonzero(first & (counts[group] == 2))
        a, b = order[two], order[two + 1]
        self.opp[a], self.opp[b] = b, a
        same_dir = self.start[a] == self.start[b]
        self.flipped[a[same_dir]] = True
        self.flipped[b[same_dir]] = True
        self.nonmanifold[order[mult > 2]] = True

    def __len__(self) -> int:
        return len(self.start)

    def __getitem__(self, i: int) -> HalfEdge:
        return HalfEdge(self, int(i))

    def face_edges(self, f: int) -> range:
        return range(int(self.face_start[f]), int(self.face_start[f + 1]))

    @property
    def boundary(self) -> np.ndarray:
        """Half-edges with no opposite that are not non-manifold: the open mesh's border."""
        return (self.opp < 0) & ~self.nonmanifold

    def components(self, n_faces: int) -> tuple[np.ndarray, np.ndarray]:
        """(component of each face (F,), closed (C,) bool): faces joined through paired
        half-edges; a component is closed when none of its half-edges is open or non-manifold."""
        h = np.flatnonzero(self.opp >= 0)
        comp = union_labels(n_faces, self.left[h], self.left[self.opp[h]])
        closed = np.ones(int(comp.max()) + 1 if n_faces else 0, bool)
        closed[np.unique(comp[self.left[self.opp < 0]])] = False
        return comp, closed

    def report(self) -> list[str]:
        """Human-readable notes on open, non-manifold and inconsistently oriented edges."""
        notes = []
        nb = int(self.boundary.sum())
        if nb:
            notes.append(f"{nb} boundary edges (open mesh): handled, both sides occlude")
        nm = int(self.nonmanifold.sum())
        if nm:
            notes.append(f"{nm} half-edges on non-manifold edges (shared by more than two faces): handled")
        nf = int(self.flipped.sum()) // 2
        if nf:
            notes.append(f"{nf} edges between faces of opposite orientation: handled")
        return notes


def union_labels(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected components of n nodes joined by the pairs (a[i], b[i]): labels 0..C-1 (n,),
    numbered by their smallest node. Min-label hooking with pointer jumping, vectorized."""
    lab = np.arange(n)
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    while len(a):
        m = np.minimum(lab[a], lab[b])
        new = lab.copy()
        np.minimum.at(new, lab[a], m)
        np.minimum.at(new, lab[b], m)
        while True:
            jumped = new[new]
            if np.array_equal(jumped, new):
                break
            new = jumped
        if np.array_equal(new, lab):
            break
        lab = new
    return np.unique(lab, return_inverse=True)[1].ravel().astype(np.int64)
