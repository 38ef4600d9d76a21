"""Core-only timings (no Blender): exact direct light and V_P on numpy scenes.

    python benchmarks/bench_core.py

Prints a Markdown table: scene, faces, receivers, seconds for direct_light at every corner,
microseconds per corner, and V_P build time at a few points with the cell counts.
"""
from __future__ import annotations

import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import core  # noqa: E402
from core.polyhedron import visibility_polyhedron  # noqa: E402
from scenes import cornell_scene, corners, random_tilted  # noqa: E402


def timed(f, *a, **k):
    t = time.perf_counter()
    r = f(*a, **k)
    return r, time.perf_counter() - t


def main():
    rows = []
    for name, scene in [("Cornell box 8×8", cornell_scene(8)), ("Cornell box 24×24", cornell_scene(24)),
                        ("Cornell box 40×40", cornell_scene(40)), ("random tilted", random_tilted(0, 30, 40))]:
        P, N = corners(scene)
        E, t = timed(core.direct_light, scene, P, N)
        rows.append((name, scene.n_faces, len(P), t, 1e6 * t / len(P)))
    print("| scene | faces | corners | direct_light s | µs / corner |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.2f} | {r[4]:.0f} |")
    print()
    print("| scene | point | V-cells | VE half-cells | build s |")
    print("|---|---|---:|---:|---:|")
    s = cornell_scene(8)
    for label, p in [("floor (surface)", [0.275, 0.275, 0.0]), ("wall (surface)", [0.0, 0.3, 0.2]),
                     ("free space", [0.2, 0.3, 0.3])]:
        vp, t = timed(visibility_polyhedron, s, np.array(p))
        print(f"| Cornell box 8×8 | {label} | {len(vp.vcells)} | {len(vp.halfcells)} | {t:.2f} |")


if __name__ == "__main__":
    main()
