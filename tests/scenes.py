"""Test scenes built in numpy: random tilted occluders over a ground, the Fig. 4a pair."""
from __future__ import annotations

import numpy as np

import core
from oracles import box, cornell_box, grid, merge


def random_tilted(seed, n_occluders=8, ground_n=6):
    """A ground grid, random tilted triangles and quads floating between it and a tilted
    rectangular light, and one random tilted box. Returns a core.Scene."""
    rng = np.random.default_rng(seed)
    parts = [grid(-1, 1, -1, 1, 0.0, ground_n)]
    for _ in range(n_occluders):
        c = rng.uniform([-0.6, -0.6, 0.2], [0.6, 0.6, 0.8])
        k = rng.integers(3, 5)
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        r = rng.uniform(0.08, 0.3)
        local = np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros(k)], 1)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        parts.append((local @ q.T + c, [list(range(k))]))
    V, F = box(rng.uniform([-0.3, -0.3, 0.1], [0.3, 0.3, 0.3]), rng.uniform(0.1, 0.3, 3), rng.uniform(0, 3))
    parts.append((V, F))
    V, F = merge(*parts)
    # light: a tilted rectangle above, facing roughly down
    t = rng.uniform(-0.4, 0.4, 2)
    c, s = np.cos(t[0]), np.sin(t[0])
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    c, s = np.cos(t[1]), np.sin(t[1])
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    w, h = rng.uniform(0.2, 0.6, 2)
    corners = np.array([[-w, -h, 0], [-w, h, 0], [w, h, 0], [w, -h, 0]]) @ (Ry @ Rx).T + [0, 0, 1.2]
    light = core.AreaLight(corners, 5.0)
    if light.normal[2] > 0:
        light = core.AreaLight(corners[::-1], 5.0)
    return core.Scene.from_polygons(V, F, [light])


def cornell_scene(n=8, radiance=10.0):
    V, F, lc = cornell_box(n)
    return core.Scene.from_polygons(V, F, [core.AreaLight(lc, radiance)])


def shadow_hole_scene():
    """Paper Fig. 4a: a small triangle in front of a larger one, seen from the light, over a
    ground: the larger triangle's shadow has the small one's shadow inside it."""
    ground = grid(-1, 1, -1, 1, 0.0, 4)
    big = (np.array([[-0.5, -0.4, 0.4], [0.5, -0.4, 0.4], [0.0, 0.5, 0.4]]), [[0, 1, 2]])
    small = (np.array([[-0.1, -0.08, 0.7], [0.1, -0.08, 0.7], [0.0, 0.1, 0.7]]), [[0, 1, 2]])
    V, F = merge(ground, big, small)
    lc = np.array([[-0.1, -0.1, 1.0], [-0.1, 0.1, 1.0], [0.1, 0.1, 1.0], [0.1, -0.1, 1.0]])
    return core.Scene.from_polygons(V, F, [core.AreaLight(lc, 5.0)])


def box_on_floor():
    """A unit box standing on a 2x2-tiled floor, and a smaller turned box floating beside it."""
    return core.Scene.from_polygons(*merge(box((0, 0, 0.5), (1, 1, 1)), grid(-3, 3, -3, 3, 0, 2),
                                           box((1.5, 0.4, 1.6), (0.6, 0.5, 0.4), 0.5)))


def surface_samples(scene, n, seed):
    """n random points on the scene's faces (area-weighted) with their face normals."""
    rng = np.random.default_rng(seed)
    tris, owner = scene.triangles()
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    k = rng.choice(len(tris), n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    t = tris[k]
    p = t[:, 0] * (1 - s)[:, None] + t[:, 1] * (s * (1 - r2))[:, None] + t[:, 2] * (s * r2)[:, None]
    return p, scene.face_normals[owner[k]], owner[k]


def corners(scene):
    """Every face corner with its face normal, as the CORNER-domain bake sees them."""
    idx = np.concatenate(scene.faces)
    f = np.repeat(np.arange(scene.n_faces), [len(x) for x in scene.faces])
    return scene.vertices[idx], scene.face_normals[f]


def random_boxes(k):
    """The benchmark's random boxes (``benchmarks/bench_skeleton.random_boxes``): k boxes, each
    rotated in 3-D, at constant density, so they interpenetrate."""
    import sys
    from pathlib import Path
    bench = str(Path(__file__).resolve().parents[1] / "benchmarks")
    if bench not in sys.path:
        sys.path.insert(0, bench)
    from bench_skeleton import random_boxes as make
    return make(k)


def suzanne():
    """Blender's Suzanne (``bpy.ops.mesh.primitive_monkey_add``, 500 faces, most of its quads
    not flat; open at the eyes), read from ``tests/data/suzanne.npz`` so that no test needs
    Blender's state."""
    from pathlib import Path
    z = np.load(Path(__file__).resolve().parent / "data" / "suzanne.npz")
    ends = np.cumsum(z["face_sizes"])
    faces = [z["face_vertices"][e - k:e].tolist() for e, k in zip(ends, z["face_sizes"])]
    return core.Scene.from_polygons(z["vertices"], faces, lights=[])


def wavy_sheets(seed, n=3, amp=0.15, lights=0):
    """Two open n×n grids of quads on the unit square, at heights 0 and 1, every corner
    raised by normal noise of ``amp``: nearly every quad is not flat (two triangles folded
    along a diagonal), and each sheet sees the other from both sides. ``lights`` small area
    lights beside them."""
    rng = np.random.default_rng(seed)
    V, F = [], []
    for z0 in (0.0, 1.0):
        base = len(V)
        for i in range(n + 1):
            for j in range(n + 1):
                V.append([i / n, j / n, z0 + amp * rng.normal()])
        for i in range(n):
            for j in range(n):
                a = base + i * (n + 1) + j
                F.append([a, a + n + 1, a + n + 2, a + 1])
    L = [core.AreaLight(np.array([[1.5 + k, 0.2, 0.5], [1.5 + k, 0.4, 0.5], [1.5 + k, 0.4, 0.7], [1.5 + k, 0.2, 0.7]]), 5.0)
         for k in range(lights)]
    return core.Scene.from_polygons(np.array(V), F, L)


def noisy_cube_on_floor(seed, n=2, amp=0.06):
    """A closed unit cube of n×n quads per side, 0.2 above a floor grid, every corner moved by
    normal noise of ``amp``: a closed mesh whose quads are not flat, so that a vertex's solid is
    bounded by the triangles through it, in planes of their own."""
    rng = np.random.default_rng(seed)
    index, V, F = {}, [], []

    def vertex(p):
        key = tuple(np.round(p, 9))
        if key not in index:
            index[key] = len(V)
            V.append(p)
        return index[key]

    for axis in range(3):
        for side in (0, 1):
            for i in range(n):
                for j in range(n):
                    q = []
                    for a, b in ((i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)):
                        p = np.zeros(3)
                        p[axis], p[(axis + 1) % 3], p[(axis + 2) % 3] = side, a / n, b / n
                        q.append(vertex(p))
                    F.append(q[::-1] if side == 0 else q)
    V = np.array(V) + amp * rng.normal(size=(len(V), 3)) + np.array([0.0, 0.0, 0.2])
    return core.Scene.from_polygons(*merge((V, F), grid(-1, 2, -1, 2, 0.0, 1)))
