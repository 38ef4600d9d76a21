"""Ray oracle: first hits and shadow tests over the scene's triangles.

Embree (through embreex) when it loads, a pure-numpy Möller–Trumbore otherwise. Embree works
in float32, so its hits are good to ~1e-6 of the scene size: it is an oracle for tests and a
helper for culling, never the source of an exact answer.
"""
from __future__ import annotations

import os

import numpy as np

try:  # embreex is bundled as a wheel; the numpy path keeps the core usable without it
    from embreex import rtcore_scene as _rtcs
    from embreex.mesh_construction import TriangleMesh as _TriangleMesh
except Exception:  # pragma: no cover - exercised by forcing the numpy backend in tests
    _rtcs = None


def embree_available() -> bool:
    return _rtcs is not None and not os.environ.get("VISIBILITY_SKELETON_NO_EMBREE")


class RayOracle:
    """First-hit queries against triangles (T,3,3).

    ``first_hit(origins, directions) -> (tri, t)``: index of the first triangle hit (-1 for a
    miss) and the distance in units of |direction|. ``backend`` is "embree" or "numpy".
    """

    def __init__(self, triangles: np.ndarray, backend: str | None = None):
        self.triangles = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
        if backend is None:
            backend = "embree" if embree_available() else "numpy"
        if backend == "embree" and _rtcs is None:
            raise RuntimeError("embreex is not importable; use backend='numpy'")
        self.backend = backend
        self._scene = None
        if backend == "embree" and len(self.triangles):
            self._scene = _rtcs.EmbreeScene()
            _TriangleMesh(self._scene, self.triangles.astype(np.float32))

    def first_hit(self, origins: np.ndarray, directions: np.ndarray, chunk: int = 200_000):
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        tri = np.full(len(o), -1, dtype=np.int64)
        t = np.full(len(o), np.inf)
        if len(self.triangles) == 0 or len(o) == 0:
            return tri, t
        if self.backend == "embree":
            for s in range(0, len(o), chunk):
                r = self._scene.run(o[s:s + chunk].astype(np.float32), d[s:s + chunk].astype(np.float32), output=1)
                hit = r["geomID"] >= 0
                tri[s:s + chunk] = np.where(hit, r["primID"], -1)
                t[s:s + chunk] = np.where(hit, r["tfar"], np.inf)
            return tri, t
        return self._numpy_first_hit(o, d)

    def _numpy_first_hit(self, o, d, budget: int = 4_000_000):
        T = len(self.triangles)
        v0 = self.triangles[:, 0]
        e1 = self.triangles[:, 1] - v0
        e2 = self.triangles[:, 2] - v0
        tri = np.full(len(o), -1, dtype=np.int64)
        tbest = np.full(len(o), np.inf)
        step = max(1, budget // max(T, 1))
        for s in range(0, len(o), step):
            oo, dd = o[s:s + step, None, :], d[s:s + step, None, :]
            p = np.cross(dd, e2[None])
            det = (e1[None] * p).sum(-1)
            ok = np.abs(det) > 1e-300
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            tv = oo - v0[None]
            u = (tv * p).sum(-1) * inv
            q = np.cross(tv, e1[None])
            v = (dd * q).sum(-1) * inv
            tt = (e2[None] * q).sum(-1) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (tt > 0)
            tt = np.where(hit, tt, np.inf)
            k = np.argmin(tt, axis=1)
            best = tt[np.arange(len(k)), k]
            tri[s:s + step] = np.where(np.isfinite(best), k, -1)
            tbest[s:s + step] = best
        return tri, tbest

    def occluded(self, origins: np.ndarray, targets: np.ndarray, shrink: float = 1e-6) -> np.ndarray:
        """True where the open segment origin->target (shortened by ``shrink`` at both ends,
        relative to its length) meets a triangle."""
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(targets, dtype=np.float64) - o
        start = o + shrink * d
        tri, t = self.first_hit(start, d * (1.0 - 2.0 * shrink))
        return (tri >= 0) & (t < 1.0)
