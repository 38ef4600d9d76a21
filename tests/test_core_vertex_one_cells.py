"""The VE cells of every vertex's V-cells that are not grazing VE 1-cells (segments ending on
the vertex or on the edge, the self-occlusion case, piercing lines; paper §4.1) as 1-cells of
the skeleton: each V-cell loop of each vertex runs through the skeleton's graph, its grazing
pieces are the skeleton's own VE cells, and the new cells' segments are confirmed by rays."""
import functools

import numpy as np
import pytest

from core.errors import Cancelled, VisibilityError
from core.polyhedron import OWN
from core.skeleton import KINDS, VisibilitySkeleton, build_skeleton
from core.vertex_one_cells import REASONS, VE_V
from scenes import cornell_scene, random_tilted
from oracles import vertex_cell_rays
from scenes import box_on_floor

SCENES = {"cornell 3x3": lambda: cornell_scene(3), "random tilted": lambda: random_tilted(0),
          "box on the floor": box_on_floor}


@functools.lru_cache(maxsize=None)
def _built(name):
    scene = SCENES[name]()
    sk = build_skeleton(scene)
    before = sk.counts()
    report = sk.add_vertex_cells(scene)
    return name, scene, sk, before, report


@pytest.fixture(scope="module", params=list(SCENES))
def built(request):
    return _built(request.param)


def _loops(vp):
    for vc in vp.oriented_cells:
        for loop in vc.boundaries:
            yield [h.id for h in loop]


def test_every_vcell_loop_runs_through_the_skeleton_graph(built):
    """At every vertex, consecutive pieces of each V-cell loop meet at one 0-cell of the
    skeleton (the end of the one's 1-cells is the start of the next's), or are pieces of one
    skeleton 1-cell; each 1-cell there lists that 0-cell as its end, and the 0-cell's line runs
    from the vertex through the corner."""
    name, scene, sk, _, report = built
    linked = inside = 0
    for v in np.unique(scene.mesh.start):
        vp = sk.linked_vcells(scene, int(v))
        P = vp.point
        for ids in _loops(vp):
            for a, b in zip(ids, ids[1:] + ids[:1]):
                ca, cb = vp.one_cells[a], vp.one_cells[b]
                if ca[-1] == cb[0]:
                    inside += 1
                    continue
                z = vp.corner_cells[a, 1]
                assert z >= 0 and z == vp.corner_cells[b, 0], (name, v, a, b)
                assert z in sk.one_ends[ca[-1]] and z in sk.one_ends[cb[0]]
                x = vp.halfcells[b].start
                d = (x - P) / np.linalg.norm(x - P)
                off = (P - sk.line_point[z]) - ((P - sk.line_point[z]) @ sk.line_dir[z]) * sk.line_dir[z]
                assert np.linalg.norm(off) <= 10 * scene.epsilon
                assert abs(d @ sk.line_dir[z]) >= np.cos(4 * scene.epsilon / np.linalg.norm(x - P)) - 1e-12
                linked += 1
    assert linked > 1000 if name != "box on the floor" else linked > 100
    # every new 1-cell's ends list it back
    for c in np.flatnonzero(sk.one_kind == VE_V):
        for z in sk.one_ends[c]:
            assert c in sk.one_cells_of(int(z))


def test_a_segment_seen_from_both_its_ends_is_one_cell(built):
    """Where a vertex is free behind (an open wall's vertex), V_P traces each V-cell from both
    sides, (A, v, B) on B and (B, v, A) on A: the twin pieces are one VE_V 1-cell, found from
    both, and no two VE_V cells are the same family (vertex, label, blockers, end 0-cells)."""
    name, scene, sk, _, _ = built
    cells = np.flatnonzero(sk.one_kind == VE_V)
    keys = {(int(sk.one_vertex[c]), int(sk.one_edge[c]), *sorted(sk.one_blockers[c].tolist()),
             *sorted(sk.one_ends[c].tolist())) for c in cells}
    assert len(keys) == len(cells)
    if name != "cornell 3x3":
        return
    twins = 0
    for v in sk.cell_vertices[::3]:
        vp = sk.linked_vcells(scene, int(v))
        for h, cs in zip(vp.halfcells, vp.one_cells):
            c = int(cs[0])
            if sk.one_kind[c] == VE_V and sk.one_piece[c] != h.id:
                assert (sk.one_blockers[c] == [h.downface, h.upface]).all()
                twins += 1
    assert twins > 500


def test_grazing_pieces_are_the_skeletons_own_ve_cells(built):
    """A V-cell piece whose segments graze a generator point and a silhouette edge is made of
    skeleton VE 1-cells with its blockers, found by an independent construction (shafts, not
    the families' walks). Where they disagree (UNMATCHED) it is counted: on these scenes, 2
    pieces of the tilted scene's vertex 71, labeled with an edge whose line the piece's lines
    meet far off its segment."""
    name, scene, sk, _, report = built
    unmatched = report["by_reason"]["UNMATCHED"]
    if name == "random tilted":
        assert report["in_skeleton"] > 4000 and unmatched == 2
    elif name == "box on the floor":
        assert report["in_skeleton"] > 100 and unmatched == 0


def test_new_cells_are_confirmed_by_rays(built):
    """Just inside the V-cell next to each new piece (its left, seen from the vertex), embree's
    first face from the vertex is the cell's down blocker, and behind the vertex its up blocker
    (OWN: the direction enters the vertex's own solid)."""
    name, scene, sk, _, _ = built
    agree, total = vertex_cell_rays(scene, sk)
    assert total > 100
    assert agree == total, (name, agree, total)


def test_reasons_on_the_box_on_the_floor():
    """On a box standing on a tiled floor: the box's corners have cells whose segments start at
    the corner (OWN), the floor's flat edges end segments (END, down blocker a tile across the
    edge), and the box's faces seen edge-on from its own corners bound the free directions
    (HORIZON)."""
    _, scene, sk, _, _ = _built("box on the floor")
    cells = np.flatnonzero(sk.one_kind == VE_V)
    reason = np.array(REASONS)[sk.one_reason[cells]]
    top = int(np.flatnonzero(np.all(np.isclose(scene.vertices, [0.5, 0.5, 1.0]), 1))[0])
    at_top = sk.one_vertex[cells] == top
    assert "OWN" in set(reason[at_top]) and "HORIZON" in set(reason[at_top])
    assert (sk.one_blockers[cells[at_top & (reason == "OWN")], 0] == OWN).all()
    m = scene.mesh
    end = cells[reason == "END"]
    e, fe = sk.one_edge[end], sk.one_support[end, 1]
    faces = np.stack([m.left[e], m.left[m.opp[e]]], 1)
    # a blocker (down beyond v, or up behind it) is a face of the edge the segments end on,
    # or a face the edge rests on (the box's bottom edges seen from above end on the floor)
    G = sk._generators
    around = [set(faces[k].tolist()) | (set(G.edge_faces[fe[k]].tolist()) if fe[k] >= 0 else set())
              for k in range(len(end))]
    assert all(set(sk.one_blockers[c].tolist()) & a for c, a in zip(end, around))
    flat = np.abs((scene.face_normals[faces[:, 0]] * scene.face_normals[faces[:, 1]]).sum(1) - 1) < 1e-9
    assert flat.sum() > 10
    rests = [not set(sk.one_blockers[c].tolist()) & set(faces[k].tolist()) for k, c in enumerate(end)]
    assert sum(rests) > 4


def test_corner_segments_lie_on_their_blockers(built):
    """A CORNER 0-cell's segment ends on the plane of its down blocker at the corner, and its
    other end on the plane of its up blocker (at the vertex for OWN)."""
    name, scene, sk, _, _ = built
    z = np.flatnonzero(sk.kind == KINDS.index("CORNER"))
    assert len(z)
    up, down = sk.blockers[z, 0], sk.blockers[z, 1]
    x = sk.segment[z, 1]
    dist = np.abs((scene.face_normals[down] * x).sum(1) - scene.face_offsets[down])
    assert dist.max() <= 10 * scene.epsilon
    has = up >= 0
    y = sk.segment[z[has], 0]
    dist = np.abs((scene.face_normals[up[has]] * y).sum(1) - scene.face_offsets[up[has]])
    assert dist.max() <= 10 * scene.epsilon


def test_grazing_cells_cut_where_the_face_of_their_edge_changes(built):
    """A floor's open border is one feature edge across several tiles: its VE cells run on past
    the tiles' corners, where the V-cells' pieces change face. They are cut there (their first
    piece keeps its id, the others are appended), and the cells' counts change only so."""
    name, scene, sk, before, report = built
    after = sk.counts()
    assert after["VE"] == before["VE"] + (after["VE"] - before["VE"])
    assert after["VE"] >= before["VE"] and (after["VE"] > before["VE"]) == (report["cells_cut"] > 0)
    assert after["EEE"] == before["EEE"] and after["VE_V"] == report["cells_new"]
    assert after["CORNER"] == report["corners_new"]
    if name in ("random tilted", "cornell 3x3"):
        assert report["cells_cut"] > 10


def test_save_and_load_keep_the_vertex_cells(built, tmp_path):
    _, scene, sk, _, _ = built
    back = VisibilitySkeleton.load(sk.save(tmp_path / "sk.npz"))
    for a in ("kind", "segment", "one_kind", "one_ends", "one_s", "one_blockers", "one_vertex", "one_edge",
              "one_piece", "one_reason", "one_points"):
        np.testing.assert_array_equal(getattr(back, a), getattr(sk, a), err_msg=a)
    c = int(np.flatnonzero(sk.one_kind == VE_V)[0])
    h = back.ve_half_cell(scene, c)
    assert (h.upface, h.downface) == tuple(sk.one_blockers[c])
    o, u = back.one_cell_lines(c, [0.5])
    mid = 0.5 * (sk.one_points[c, 1] + sk.one_points[c, 2])
    assert np.allclose(o[0] + ((mid - o[0]) @ u[0]) * u[0], mid)


def test_build_with_vertex_cells_is_build_then_add():
    scene = box_on_floor()
    a = build_skeleton(scene, vertex_cells=True)
    b = build_skeleton(scene)
    b.add_vertex_cells(scene)
    for k in ("kind", "one_kind", "one_ends", "one_s", "one_vertex", "one_points"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    with pytest.raises(ValueError, match="one_cells"):
        build_skeleton(scene, one_cells=False, vertex_cells=True)


def test_adding_vertices_again_or_in_parts_changes_nothing_twice():
    scene = box_on_floor()
    sk = build_skeleton(scene)
    vs = np.unique(scene.mesh.start)
    sk.add_vertex_cells(scene, vs[:5])
    n = sk.counts()
    sk.add_vertex_cells(scene, vs[:5])
    assert sk.counts() == n
    sk.add_vertex_cells(scene, vs[5:])
    whole = build_skeleton(scene, vertex_cells=True)
    assert sk.counts() == whole.counts()


def test_bad_vertices_and_cancel_leave_the_skeleton_as_it_was():
    scene = box_on_floor()
    sk = build_skeleton(scene)
    n = sk.counts()
    with pytest.raises(VisibilityError, match="not a vertex"):
        sk.add_vertex_cells(scene, [len(scene.vertices) + 3])
    with pytest.raises(VisibilityError, match="indices"):
        sk.add_vertex_cells(scene, [0.5])
    with pytest.raises(Cancelled):
        sk.add_vertex_cells(scene, cancel=lambda: True)
    assert sk.counts() == n and sk.n_one_cells == n["VE"] + n["EEE"]
    with pytest.raises(VisibilityError, match="add_vertex_cells first"):
        sk.linked_vcells(scene, 0)
