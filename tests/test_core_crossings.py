"""Freedom between two points of a line does not depend on the line's orientation: the walk
that confirms embree's face hits in float64 runs from both ends."""
import numpy as np
import pytest

from core.skeleton import _Faces
from test_core_skeleton import SCENES


@pytest.mark.parametrize("name", ["boxes-5", "cornell"])
def test_free_between_is_the_same_for_either_orientation(name):
    """Walked one way only, 182 of these 19,781 Cornell lines (through pairs of vertices: along
    walls, through corners) came out differently for the two orientations."""
    scene = SCENES[name]()
    faces = _Faces(scene)
    eps, step = scene.epsilon, 10 * scene.epsilon
    rng = np.random.default_rng(3)
    V = scene.vertices
    # lines through pairs of vertices (grazing and crossing the boxes near their edges)
    i, j = rng.integers(0, len(V), (2, 20000))
    keep = np.linalg.norm(V[i] - V[j], axis=1) > 1e-9
    o, u = V[i[keep]], V[j[keep]] - V[i[keep]]
    L = np.linalg.norm(u, axis=1)
    u = u / L[:, None]
    t0, t1 = np.zeros(len(o)), L
    a = faces.free_between(o, u, t0, t1, eps, step)
    b = faces.free_between(o + L[:, None] * u, -u, np.zeros(len(o)), L, eps, step)
    assert np.array_equal(a, b)
    assert 0.05 < a.mean() < 0.95


@pytest.mark.parametrize("name", ["two boxes", "boxes-5", "l-block", "cornell"])
def test_the_skeleton_does_not_depend_on_where_the_scene_is(name):
    """The same scene 1e4-3e4 units from the origin (a georeferenced model) gives the same
    cells, moved: before the build was centered, embree's float32 could not place hits within
    ε there and two boxes lost 30 of their 36 VV cells (a crash on others)."""
    import core
    from oracles import box, merge
    if name == "two boxes":
        scene = core.Scene.from_polygons(*merge(box((0, 0, 0.5), (1, 1, 1)),
                                                box((1.5, 0.4, 1.6), (0.6, 0.5, 0.4), 0.5)))
    else:
        scene = SCENES[name]()
    shift = np.array([1e4, -3e4, 2e4])
    moved = core.Scene.from_polygons(scene.vertices + shift, scene.faces)
    a, b = core.build_skeleton(scene), core.build_skeleton(moved)
    assert a.counts() == b.counts()
    key = lambda sk: sorted((int(k), tuple(sorted(g.tolist()))) for k, g in zip(sk.kind, sk.generators))
    assert key(a) == key(b)
    grazing = a.kind < 3
    ia = {(int(k), tuple(sorted(g.tolist()))): i for i, (k, g) in enumerate(zip(a.kind, a.generators)) if k < 3}
    for i, (k, g) in enumerate(zip(b.kind, b.generators)):
        if k < 3 and not b.degenerate[i]:
            j = ia[(int(k), tuple(sorted(g.tolist())))]
            ends_b = np.sort((b.segment[i] - shift) @ a.line_dir[j])
            ends_a = np.sort(a.segment[j] @ a.line_dir[j])
            far = np.abs(ends_a) > 3 * scene.size           # segments leaving the scene end anywhere
            assert np.allclose(ends_a[~far], ends_b[~far], atol=1e-6 * scene.size)
    assert grazing.sum() > 10
    # the generators handed back were moved with the cells: the feature touches of the moved
    # skeleton's own lines, from its generators, are those of freshly built ones (a cache of
    # the build's centered positions must not survive the move)
    from core.generators import build_generators
    from core.skeleton import _touches
    G = b._generators
    fresh = build_generators(moved, G.eps)
    got = _touches(G, b.line_point, b.line_dir, G.eps)
    ref = _touches(fresh, b.line_point, b.line_dir, G.eps)
    # (lines, features, positions; not the grazing flags, which come from the points' sector
    # normals: built 3e4 out they are good to about 1e-6, and a Cornell line that lies in a
    # face plane through a vertex is 1.5e-17 off it by the centered build's normals, 1.19e-6
    # by fresh ones, against the 1e-6 tolerance of "in a face plane")
    assert all(np.array_equal(x, y) for x, y in zip(got[:3], ref[:3])) and len(got[0]) > 0
