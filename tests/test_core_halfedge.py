"""Half-edge invariants (§3) on closed, open and non-manifold meshes, and scene validation."""
import numpy as np
import pytest

import core
from core.halfedge import HalfEdgeMesh
from oracles import box, grid, merge


def check_invariants(mesh, faces):
    H = len(mesh)
    for f, idx in enumerate(faces):
        es = list(mesh.face_edges(f))
        assert len(es) == len(idx)
        # e.next walks the face's loop and comes back
        e = mesh[es[0]]
        for _ in range(len(idx)):
            assert e.left == f
            assert e.next.start == e.end
            e = e.next
        assert e.index == es[0]
    has = mesh.opp >= 0
    o = mesh.opp[has]
    assert np.all(mesh.opp[o] == np.flatnonzero(has)), "e.opp.opp == e"
    pairs = np.flatnonzero(has & ~mesh.flipped)
    assert np.all(mesh.start[mesh.opp[pairs]] == mesh.end[pairs]), "e.opp runs from e.end to e.start"
    assert H == sum(len(f) for f in faces)


def test_closed_box_is_a_closed_manifold():
    V, F = box((0, 0, 0), (1, 2, 3))
    mesh = HalfEdgeMesh([np.array(f) for f in F], len(V))
    check_invariants(mesh, F)
    assert np.all(mesh.opp >= 0) and not mesh.flipped.any() and not mesh.nonmanifold.any()
    E = len(mesh) // 2
    assert len(V) - E + len(F) == 2          # Euler characteristic of a sphere


def test_open_grid_has_its_border_as_boundary():
    V, F = grid(0, 1, 0, 1, 0.0, 3)
    mesh = HalfEdgeMesh([np.array(f) for f in F], len(V))
    check_invariants(mesh, F)
    assert mesh.boundary.sum() == 12           # 4 sides × 3 edges
    assert (mesh.opp >= 0).sum() == len(mesh) - 12


def test_non_manifold_fan_and_flipped_faces_are_flagged_not_fatal():
    # three triangles on one edge (0,1): a non-manifold "book"
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    F = [[0, 1, 2], [1, 0, 3], [0, 1, 4]]
    mesh = HalfEdgeMesh([np.array(f) for f in F], len(V))
    check_invariants(mesh, F)
    assert mesh.nonmanifold.sum() == 3
    assert any("non-manifold" in r for r in mesh.report())
    # two triangles sharing an edge in the same direction: inconsistent orientation
    F2 = [[0, 1, 2], [0, 1, 3]]
    m2 = HalfEdgeMesh([np.array(f) for f in F2], len(V))
    assert m2.flipped.sum() == 2
    s = core.Scene.from_polygons(V, F, [])
    assert any("non-manifold" in r for r in s.report)


def test_scene_drops_degenerate_faces_and_reports_them():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 2, 0], [3, 3, 0]], float)
    F = [[0, 1, 2], [2, 3, 4], [0, 0, 1], [0, 1]]
    s = core.Scene.from_polygons(V, F, [])
    assert s.n_faces == 1
    assert any("3 degenerate faces" in r for r in s.report)
    assert list(s.input_face_index) == [0]


def test_nan_coordinates_name_the_object():
    V, F = box((0, 0, 0), (1, 1, 1))
    V2, F2 = box((3, 0, 0), (1, 1, 1))
    Vm, Fm = merge((V, F), (V2, F2))
    Vm[9, 1] = np.nan
    fo = np.repeat([0, 1], 6)
    with pytest.raises(core.SceneError, match="'Crate'.*NaN"):
        core.Scene.from_polygons(Vm, Fm, [], face_object=fo, object_names=["Cube", "Crate"])


def test_no_faces_is_an_error():
    with pytest.raises(core.SceneError, match="no usable faces"):
        core.Scene.from_polygons(np.zeros((0, 3)), [], [])


def test_non_convex_and_non_planar_faces_become_convex_pieces():
    # an L-shaped hexagon (non-convex) and a twisted quad (non-planar)
    L = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0]], float)
    Q = np.array([[0, 0, 1], [1, 0, 1], [1, 1, 1.3], [0, 1, 1]], float)
    s = core.Scene.from_polygons(np.concatenate([L, Q]), [list(range(6)), [6, 7, 8, 9]], [])
    assert s.n_faces == 2
    assert (s.piece_face == 0).sum() == 4 and (s.piece_face == 1).sum() == 2
    area0 = sum(0.5 * np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0]))
                for p, f in zip(s.piece_verts, s.piece_face) if f == 0)
    assert area0 == pytest.approx(3.0)
    assert any("non-planar" in r for r in s.report)


def test_union_labels_equal_breadth_first_components():
    from collections import deque

    from core.halfedge import union_labels
    rng = np.random.default_rng(0)
    for _ in range(200):
        n, k = int(rng.integers(1, 60)), int(rng.integers(0, 80))
        a, b = rng.integers(0, n, k), rng.integers(0, n, k)
        adj = [[] for _ in range(n)]
        for x, y in zip(a, b):
            adj[x].append(y), adj[y].append(x)
        comp, c = -np.ones(n, int), 0
        for s in range(n):
            if comp[s] < 0:
                comp[s], todo = c, deque([s])
                while todo:
                    for y in adj[todo.popleft()]:
                        if comp[y] < 0:
                            comp[y] = c
                            todo.append(y)
                c += 1
        assert np.array_equal(union_labels(n, a, b), comp)
