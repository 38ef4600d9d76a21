"""The VE cells of every vertex's V-cells that are not grazing VE 1-cells (segments ending on
the vertex or on the edge, the self-occlusion case, piercing lines; paper §4.1) as 1-cells of
the skeleton: each V-cell loop of each vertex runs through the skeleton's graph, its grazing
pieces are the skeleton's own VE cells, and the new cells' segments are confirmed by rays."""
import functools

import numpy as np
import pytest

from core.errors import Cancelled, VisibilityError
from core.generators import points_in_pieces
from core.polyhedron import OWN
from core.skeleton import KINDS, VisibilitySkeleton, build_skeleton
from core.vertex_one_cells import REASONS, VE_V
from scenes import cornell_scene, random_tilted
from oracles import vcell_loop_corners, vertex_cell_rays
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


def test_every_vcell_loop_runs_through_the_skeleton_graph(built):
    """At every vertex, consecutive pieces of each V-cell loop meet at one 0-cell of the
    skeleton (the end of the one's 1-cells is the start of the next's), or are pieces of one
    skeleton 1-cell; each 1-cell there lists that 0-cell as its end, and the 0-cell's line runs
    from the vertex through the corner."""
    name, scene, sk, _, report = built
    linked, total, inside, corners = vcell_loop_corners(scene, sk, vertices=np.unique(scene.mesh.start))
    assert linked == total and total > (1000 if name != "box on the floor" else 100)
    for P, x, z, ca, cb in corners:
        assert z in sk.one_ends[ca] and z in sk.one_ends[cb]
        d = (x - P) / np.linalg.norm(x - P)
        off = (P - sk.line_point[z]) - ((P - sk.line_point[z]) @ sk.line_dir[z]) * sk.line_dir[z]
        assert np.linalg.norm(off) <= 10 * scene.epsilon
        assert abs(d @ sk.line_dir[z]) >= np.cos(4 * scene.epsilon / np.linalg.norm(x - P)) - 1e-12
    # every new 1-cell's end 0-cells are lines from its vertex through its piece's ends
    cells = np.flatnonzero(sk.one_kind == VE_V)
    v, a, b = sk.one_points[cells, 0], sk.one_points[cells, 1], sk.one_points[cells, 2]
    for k, x in ((0, a), (1, b)):
        z = sk.one_ends[cells, k]
        d = (x - v) / np.linalg.norm(x - v, axis=1)[:, None]
        r = np.linalg.norm(x - v, axis=1)
        off = (v - sk.line_point[z]) - ((v - sk.line_point[z]) * sk.line_dir[z]).sum(1)[:, None] * sk.line_dir[z]
        assert np.linalg.norm(off, axis=1).max() <= 10 * scene.epsilon
        assert (np.abs((d * sk.line_dir[z]).sum(1)) >= np.cos(4 * scene.epsilon / r) - 1e-12).all()


def test_one_family_of_segments_is_one_cell(built):
    """The same lines bound several V-cells of a vertex: the half-cell ve and its opposite
    ve.opp across e (a flat edge between two tiles: the segments end on it, on either tile),
    and, where the vertex is free behind (an open wall's vertex), each V-cell traced from both
    sides, (A, v, B) on B and (B, v, A) on A. They are one VE_V 1-cell, found from each piece;
    ``ve_half_cell(opp=True)`` is the piece across e; no two VE_V cells are one family (vertex,
    edge, end 0-cells)."""
    name, scene, sk, _, _ = built
    m = scene.mesh
    cells = np.flatnonzero(sk.one_kind == VE_V)
    und = lambda e: min(e, int(m.opp[e])) if 0 <= e < len(m) and m.opp[e] >= 0 else e
    keys = {(int(sk.one_vertex[c]), und(int(sk.one_edge[c])), *sorted(sk.one_ends[c].tolist())) for c in cells}
    assert len(keys) == len(cells)
    mirrored = across = 0
    seen = {}                                  # cell -> blockers of the pieces it makes up
    for v in sk.cell_vertices[::3]:
        vp = sk.linked_vcells(scene, int(v))
        for h, cs in zip(vp.halfcells, vp.one_cells):
            for c in cs:
                if sk.one_kind[c] == VE_V:
                    seen.setdefault(int(c), set()).add((h.upface, h.downface))
            if not len(cs):                    # a piece of a thin loop: no cell
                continue
            c = int(cs[0])
            if sk.one_kind[c] != VE_V or sk.one_piece[c] == h.id:
                continue
            up, down = sk.one_blockers[c]
            assert und(int(h.e)) == und(int(sk.one_edge[c]))
            if (h.upface, h.downface) == (down, up):
                mirrored += 1
            elif (h.upface == up) != (h.downface == down):
                # across e: on the tile beyond a flat edge (the same up), or with e behind v
                # and the segments ending on either of its faces (the same down)
                assert (sk.one_opp_blockers[c] != -1).any()
                across += 1
            else:
                # across e and traced from the other side: a blocker of the one is one of the other
                assert {h.upface, h.downface} & {up, down}
    # a stored opposite is the blockers of a piece that makes up the cell
    for c, pairs in seen.items():
        if (sk.one_opp_blockers[c] != -1).any():
            assert tuple(sk.one_opp_blockers[c].tolist()) in pairs
    # and one family is not two cells that overlap: cells of one vertex along one edge cover
    # disjoint stretches of it
    overlaps = 0
    for v in np.unique(sk.one_vertex[cells]):
        mine = cells[(sk.one_vertex[cells] == v) & (sk.one_edge[cells] >= 0)]
        P = scene.vertices[v]
        by = {}
        for c in mine:
            e = und(int(sk.one_edge[c]))
            A, B = scene.vertices[m.start[e]], scene.vertices[m.end[e]]
            s = [_closest_s(P, x, A, B) for x in sk.one_points[c, 1:]]
            n = np.cross(A - P, B - P)
            off = np.abs((sk.one_points[c, 1:] - P) @ (n / np.linalg.norm(n)))
            if all(-1e-6 <= t <= 1 + 1e-6 for t in s) and off.max() <= 10 * scene.epsilon:   # lines through e
                by.setdefault(e, []).append(sorted(s))
        for e, iv in by.items():
            iv.sort()
            overlaps += sum(b[0] < a[1] - 1e-6 for a, b in zip(iv, iv[1:]))
    assert overlaps == 0, overlaps
    has = cells[(sk.one_opp_blockers[cells] != -1).any(1)]
    for c in has[:50]:
        ve, op = sk.ve_half_cell(scene, int(c)), sk.ve_half_cell(scene, int(c), opp=True)
        assert (op.upface == ve.upface) != (op.downface == ve.downface)
        assert [op.upface, op.downface] == sk.one_opp_blockers[c].tolist()
        assert np.allclose(op.start, ve.end) and np.allclose(op.end, ve.start)
    lone = cells[(sk.one_opp_blockers[cells] == -1).all(1)]
    if len(lone):
        with pytest.raises(VisibilityError, match="no opposite"):
            sk.ve_half_cell(scene, int(lone[0]), opp=True)
    if name == "cornell 3x3":
        assert mirrored > 200 and across > 200, (mirrored, across)
    if name == "box on the floor":
        assert across > 20


def _closest_s(P, x, A, B):
    """Parameter along A->B of where the line from P through x passes closest to A->B's line."""
    u, w, r = x - P, B - A, P - A
    den = (u @ u) * (w @ w) - (u @ w) ** 2
    return ((u @ u) * (r @ w) - (u @ w) * (r @ u)) / den


def test_grazing_pieces_are_the_skeletons_own_ve_cells(built):
    """A V-cell piece whose segments graze a generator point and a silhouette edge is made of
    skeleton VE 1-cells with its blockers, found by an independent construction (shafts, not
    the families' walks). Where they disagree (UNMATCHED) it is counted: on these scenes, 62
    pieces on the Cornell box, whose aligned walls have families of lines the skeleton leaves
    out as not isolated (202 before the lines through a vertex where two walls meet ended
    there where they cross the walls); none on the tilted scene (2 at its vertex 71 before the
    union's labels were mended: the labels of the occluder after a thin one)."""
    name, scene, sk, _, report = built
    unmatched = report["unmatched_pieces"]
    want = {"random tilted": (4000, 0), "box on the floor": (100, 0), "cornell 3x3": (500, 62)}[name]
    assert report["in_skeleton"] > want[0] and unmatched == want[1]
    # each matched piece's cells hold its blockers: checked again here from linked_vcells
    for v in sk.cell_vertices[::4]:
        vp = sk.linked_vcells(scene, int(v))
        for h, cs in zip(vp.halfcells, vp.one_cells):
            if len(cs) and sk.one_kind[cs[0]] == 0:
                m = scene.mesh
                own = {int(m.left[h.e])} | ({int(m.left[m.opp[h.e]])} if m.opp[h.e] >= 0 else set())
                for c in cs:
                    assert ({h.upface, h.downface} - own) <= set(sk.one_blockers[c].tolist())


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
    the corner (OWN), the floor's flat edges end segments (NON_SILHOUETTE, down blocker a tile across the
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
    end = cells[reason == "NON_SILHOUETTE"]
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
    # the floor under a resting edge: a blocker of the cell or of its opposite half-cell that is
    # no face of e
    rests = [bool((set(sk.one_blockers[c].tolist()) | set(sk.one_opp_blockers[c].tolist()))
                  - set(faces[k].tolist()) - {-1, OWN}) for k, c in enumerate(end)]
    assert sum(rests) > 4


def test_corner_segments_lie_on_their_blockers(built):
    """A CORNER 0-cell's segment ends on the plane of its down blocker at the corner, and its
    other end on the plane of its up blocker (at the vertex for OWN)."""
    name, scene, sk, _, _ = built
    z = np.flatnonzero(sk.kind == KINDS.index("CORNER"))
    assert len(z)
    up, down = sk.blockers[z, 0], sk.blockers[z, 1]
    x = sk.segment[z[down >= 0], 1]
    dist = np.abs((scene.face_normals[down[down >= 0]] * x).sum(1) - scene.face_offsets[down[down >= 0]])
    assert dist.max() <= 10 * scene.epsilon
    # a corner's down end lies in its down face (in one of its convex pieces, within 10 ε)
    corner_only = (down >= 0) & np.array([not len(sk.generators[i]) for i in z])
    xs, fs = sk.segment[z[corner_only], 1], down[corner_only]
    inside = np.zeros(len(xs), bool)
    for p in range(len(scene.piece_face)):
        m = scene.piece_face[p] == fs
        if m.any():
            inside[m] |= points_in_pieces(scene, xs[m], np.full(m.sum(), p), 10 * scene.epsilon)
    assert inside.all(), int((~inside).sum())
    has = up >= 0
    y = sk.segment[z[has], 0]
    dist = np.abs((scene.face_normals[up[has]] * y).sum(1) - scene.face_offsets[up[has]])
    assert dist.max() <= 10 * scene.epsilon
    # OWN: the segment ends at the vertex of one of the cells that end there
    for i, j in zip(*np.nonzero(sk.blockers[z] == OWN)):
        c = sk.one_cells_of(int(z[i]))
        c = c[sk.one_kind[c] == VE_V]
        assert np.isclose(sk.one_points[c, 0], sk.segment[z[i], j]).all(1).any()


def _vertices_of_corner(sk, z):
    ve = np.flatnonzero(sk.one_kind == VE_V)
    return np.unique(sk.one_vertex[ve[(sk.one_ends[ve] == z).any(1)]])


def _corners_on_one_segment(scene, sk):
    """Assert that no CORNER 0-cell lies on another 0-cell's line (within 4 ε of each of its
    vertices, parallel within ε over the scene's size) sharing more than 4 ε of its segment,
    over every pair; returns how many CORNERs the cells of more than one vertex end on."""
    eps, gap = scene.epsilon, 4 * scene.epsilon
    shared = 0
    for z in np.flatnonzero(sk.kind == KINDS.index("CORNER")):
        vs = _vertices_of_corner(sk, z)
        shared += len(vs) > 1
        d = sk.line_dir[z]
        for y in np.flatnonzero(np.abs(sk.line_dir @ d) >= np.cos(eps / scene.size)):
            for P in scene.vertices[vs]:
                w = P - sk.line_point[y]
                tz, ty = np.sort((sk.segment[z] - P) @ d), np.sort((sk.segment[y] - P) @ d)
                assert (y == z or np.linalg.norm(w - (w @ sk.line_dir[y]) * sk.line_dir[y]) > gap
                        or min(tz[1], ty[1]) - max(tz[0], ty[0]) <= gap), (z, y)
    return shared


def test_one_line_through_the_corners_of_two_vertices_is_one_0cell(built):
    """A line through two vertices (of one face, or a box's corner seen from the floor) is a
    corner of both vertices' V-cells: one 0-cell, which the cells of both end on. No CORNER
    0-cell is left on another 0-cell's line (within 4 ε of each of its vertices, parallel
    within ε over the scene's size) sharing more than 4 ε of its segment, over every pair."""
    name, scene, sk, _, report = built
    shared = _corners_on_one_segment(scene, sk)
    want = {"box on the floor": (47, 12), "cornell 3x3": (1179, 30), "random tilted": (1307, 0)}[name]
    assert (report["corners_joined"], report["corners_on_skeleton_lines"]) == want
    assert shared > want[0] // 4


def test_a_shared_corner_holds_each_vertex_segment():
    """Each vertex sees a corner's line from one side: its pieces end there, and its segment
    runs as far as it sees the line free. Built one vertex at a time, every vertex's corner
    lies on the line of the 0-cell its cell ends on in the whole build, inside its segment
    (within 4 ε), and each end of a CORNER shared by two vertices is one of theirs."""
    _, scene, sk, _, _ = _built("box on the floor")
    gap = 4 * scene.epsilon
    corner = KINDS.index("CORNER")
    row = {(int(sk.one_vertex[c]), int(sk.one_piece[c]), int(sk.one_sub[c])): c
           for c in np.flatnonzero(sk.one_kind == VE_V)}
    ends_of = {}
    for v in sk.cell_vertices:
        one = build_skeleton(scene)
        one.add_vertex_cells(scene, [int(v)])
        for c in np.flatnonzero(one.one_kind == VE_V):
            cw = row[(int(v), int(one.one_piece[c]), int(one.one_sub[c]))]
            for z, zw in zip(one.one_ends[c], sk.one_ends[cw]):
                if one.kind[z] != corner:
                    assert z == zw
                    continue
                d, o = sk.line_dir[zw], sk.line_point[zw]
                seg = one.segment[z]
                off = (seg - o) - ((seg - o) @ d)[:, None] * d
                t, tw = np.sort((seg - o) @ d), np.sort((sk.segment[zw] - o) @ d)
                assert np.linalg.norm(off, axis=1).max() <= gap
                assert tw[0] - gap <= t[0] and t[1] <= tw[1] + gap
                ends_of.setdefault(int(zw), []).extend(seg)
    joined = [z for z in ends_of if sk.kind[z] == corner and len(_vertices_of_corner(sk, z)) > 1]
    assert len(joined) > 40
    for z in joined:
        for x in sk.segment[z]:
            assert min(np.linalg.norm(x - y) for y in ends_of[z]) <= gap


def test_grazing_cells_cut_where_the_face_of_their_edge_changes(built):
    """A floor's open border is one feature edge across several tiles: its VE cells run on past
    the tiles' corners, where the V-cells' pieces change face. They are cut there (their first
    piece keeps its id, the others are appended), and the cells' counts change only so."""
    name, scene, sk, before, report = built
    after = sk.counts()
    fresh = build_skeleton(scene)
    C = fresh.n_one_cells
    cut = 0
    for c in np.flatnonzero(fresh.one_kind == 0):
        same = np.flatnonzero((sk.one_support == fresh.one_support[c]).all(1) & (sk.one_kind == 0))
        lo, hi = sorted(fresh.one_s[c])
        mine = same[(same == c) | ((same >= C) & (sk.one_s[same].min(1) >= lo - 1e-12)
                                   & (sk.one_s[same].max(1) <= hi + 1e-12))]
        assert sk.one_s[c, 0] == fresh.one_s[c, 0] and sk.one_ends[c, 0] == fresh.one_ends[c, 0]
        assert (sk.one_blockers[mine] == fresh.one_blockers[c]).all()
        # the pieces run from the cell's start to its end, each starting where one ends
        order = mine[np.argsort(np.abs(sk.one_s[mine, 0] - fresh.one_s[c, 0]))]
        assert sk.one_s[order[-1], 1] == fresh.one_s[c, 1] and sk.one_ends[order[-1], 1] == fresh.one_ends[c, 1]
        for p, n in zip(order[:-1], order[1:]):
            assert sk.one_s[p, 1] == sk.one_s[n, 0] and sk.one_ends[p, 1] == sk.one_ends[n, 0]
            z = sk.one_ends[p, 1]
            if p >= C or n >= C:
                # a cut: a CORNER 0-cell on the cell's line, grazing its point and edge
                assert KINDS[sk.kind[z]] == "CORNER"
                assert sorted(sk.generators[z].tolist()) == sorted(fresh.one_support[c, :2].tolist())
                assert (sk.blockers[z] == fresh.one_blockers[c]).all()
        cut += len(mine) > 1
    assert cut == report["cells_cut"]
    assert after["EEE"] == before["EEE"] and after["VE_V"] == report["cells_new"]
    assert after["CORNER"] == report["corners_new"]
    if name in ("random tilted", "cornell 3x3"):
        assert report["cells_cut"] > 10


def test_save_and_load_keep_the_vertex_cells(built, tmp_path):
    _, scene, sk, _, _ = built
    back = VisibilitySkeleton.load(sk.save(tmp_path / "sk.npz"))
    for a in ("kind", "segment", "one_kind", "one_ends", "one_s", "one_blockers", "one_vertex", "one_edge",
              "one_piece", "one_reason", "one_points", "one_opp_blockers", "one_opp_edge", "cell_vertices"):
        np.testing.assert_array_equal(getattr(back, a), getattr(sk, a), err_msg=a)
    assert back.report["vertex_cells"] == sk.report["vertex_cells"]
    assert [g.tolist() for g in back.generators] == [g.tolist() for g in sk.generators]
    with pytest.raises(VisibilityError, match="loaded from a file"):
        back.linked_vcells(scene, int(sk.cell_vertices[0]))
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
    """Adding a vertex twice changes nothing; adding the vertices in two calls, split anywhere,
    gives the counts of one call, and corners of the second call on a line of the first's are
    one 0-cell with it (the first call's 0-cell, whose id cells already end on)."""
    scene = box_on_floor()
    vs = np.unique(scene.mesh.start)
    whole = build_skeleton(scene, vertex_cells=True)
    for split in (5, 12, 22):
        sk = build_skeleton(scene)
        sk.add_vertex_cells(scene, vs[:split])
        n = sk.counts()
        sk.add_vertex_cells(scene, vs[:split])
        assert sk.counts() == n
        sk.add_vertex_cells(scene, vs[split:])
        assert sk.counts() == whole.counts(), split
        _corners_on_one_segment(scene, sk)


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
    with pytest.raises(VisibilityError, match="add_vertex_cells first"):
        sk.linked_vcells(scene, 0)
    assert sk.counts() == n and sk.n_one_cells == n["VE"] + n["EEE"]
    assert len(sk.one_vertex) == 0 and len(sk.cell_vertices) == 0 and "vertex_cells" not in sk.report
    no_one = build_skeleton(scene, one_cells=False)
    with pytest.raises(VisibilityError, match="without its 1-cells"):
        no_one.add_vertex_cells(scene)


def test_a_cell_as_a_half_cell_is_its_vertex_piece():
    """``ve_half_cell`` of a VE_V cell is the V_P half-cell it was made from: its blockers, its
    label, its ends and which way it turns about the vertex against its edge (``forward``)."""
    from core.vertex_cells import vertex_polyhedron
    _, scene, sk, _, _ = _built("box on the floor")
    n = 0
    for v in sk.cell_vertices:
        vp = vertex_polyhedron(scene, scene.vertices[v], include_lights=False)
        for c in np.flatnonzero((sk.one_kind == VE_V) & (sk.one_vertex == v) & (sk.one_sub == 0)):
            h, ve = vp.halfcells[sk.one_piece[c]], sk.ve_half_cell(scene, int(c))
            assert (ve.upface, ve.downface, ve.e, ve.forward) == (h.upface, h.downface, h.e, h.forward)
            assert np.allclose(ve.start, h.start) and np.allclose(ve.v, h.v)
            n += 1
    assert n > 200


def test_a_skeleton_saved_before_adding_takes_none_after_loading(tmp_path):
    scene = box_on_floor()
    back = VisibilitySkeleton.load(build_skeleton(scene).save(tmp_path / "plain.npz"))
    n = back.counts()
    with pytest.raises(VisibilityError, match="loaded from a file"):
        back.add_vertex_cells(scene)
    assert back.counts() == n and len(back.one_vertex) == 0


def test_a_vertex_inside_an_open_sheet_is_the_up_blocker_of_its_segments():
    """A floor vertex inside the Cornell box's open floor (four tiles around it): every line
    through it that is not in the floor crosses the floor there, so its segments end at it on
    both sides (§4.1: the vertex serves as the up member), though nothing is solid."""
    from core.vertex_cells import vertex_polyhedron
    _, scene, sk, _, _ = _built("cornell 3x3")
    V = scene.vertices
    inner = np.flatnonzero((V[:, 2] == 0) & (V[:, 0] > 0.1) & (V[:, 0] < 0.45) & (V[:, 1] > 0.1) & (V[:, 1] < 0.45))
    vps = [vertex_polyhedron(scene, V[v], include_lights=False) for v in inner]
    vp = max(vps, key=lambda p: len(p.halfcells))           # one not under a block
    assert all(p.inside_sheet for p in vps) and len(vp.halfcells) > 20
    assert all(h.upface == OWN for h in vp.halfcells)
    assert vp.is_free(np.array([[0, 0, -1.0], [0, 0, 1.0]])).all()
    edge = int(np.flatnonzero(np.all(np.isclose(scene.vertices, [0.55 / 3, 0.0, 0.0]), 1))[0])
    assert not vertex_polyhedron(scene, scene.vertices[edge], include_lights=False).inside_sheet


def test_vertex_cells_of_folded_sheets_use_the_creases():
    """VE_V cells on two open sheets of non-planar quads (the skeleton is built on their
    triangles, whose creases are feature edges). A V-cell piece along a crease (of its down
    face, seen folded, or of an occluder's triangle) is matched to that crease's feature edge,
    and one whose vertex lies in the plane of the triangle holding its edge is SELF_OCCLUSION:
    on the previous code 211 of the 2,223 pieces were UNLABELLED (crease pieces had no edge)
    and 7 in 8 of them were not matched to skeleton cells; now 16 are, 692 pieces are the
    skeleton's own VE cells (596 before), every VE_V cell's rays agree with embree and all but 3
    of 2,209 loop corners run through one 0-cell. (The rays take the face embree meets behind
    the vertex for the up blocker, as V_P does: a line crossing the sheet at the vertex, which
    should end there, is not told apart; see the README's "Not yet".)"""
    from scenes import wavy_sheets
    scene = wavy_sheets(0, amp=0.15)
    sk = build_skeleton(scene)
    rep = sk.add_vertex_cells(scene)
    assert rep["by_reason"]["UNLABELLED"] <= 0.01 * rep["half_cells"]
    assert rep["in_skeleton"] >= 650
    agree, rays = vertex_cell_rays(scene, sk)
    assert agree == rays > 0
    linked, total, _, _ = vcell_loop_corners(scene, sk)
    assert linked >= 0.998 * total


def test_pieces_of_thin_loops_are_no_cells():
    """At Suzanne's vertex 280, five pieces lie on loops that V_P drops as thin (5 to 96 ε
    long: two of face 15 behind face 227 that close on each other, a loop of two corners, and
    three of face 245 behind face 15, a triangle narrower than ε across in V_P's frame). They bound no V-cell, so no VE_V cell is made of the four that no skeleton cell
    holds (at 10 random boxes four such pieces were three cells, and the rays beside them saw
    another up blocker than theirs); every other new piece is a cell. (At 20 random boxes,
    vertex 112's three such pieces were a wedge wider than ε across, which is now a V-cell:
    test_a_wedge_thin_on_average_is_a_vcell.)"""
    from scenes import suzanne

    scene = suzanne()
    sk = build_skeleton(scene)
    rep = sk.add_vertex_cells(scene, vertices=[280])
    assert rep["thin_pieces"] == 5
    vp = sk.linked_vcells(scene, 280)
    bounds = {h.id for c in vp.oriented_cells for lp in c.boundaries for h in lp} | set(vp.open_chains)
    mine = np.flatnonzero((sk.one_kind == VE_V) & (sk.one_vertex == 280))
    made = set(sk.one_piece[mine].tolist())
    assert made and made <= bounds
    thin = [h.id for h in vp.halfcells if h.id not in bounds]
    assert len(thin) == 5
    assert sorted((vp.halfcells[i].downface, vp.halfcells[i].upface) for i in thin) == [(15, 227)] * 2 + [(245, 15)] * 3
    # (one is a piece of the skeleton's own cells, which are cells in their own right)
    assert sum(not len(vp.one_cells[i]) for i in thin) == 4
    # every piece that bounds a V-cell is made of skeleton cells or is a new cell
    assert all(len(vp.one_cells[i]) for i in bounds)


def test_a_wedge_of_an_occluder_in_a_thin_cell_is_kept():
    """At 10 random boxes, vertex 20 sees face 51 behind it only in a sliver of directions
    (a V-cell about 2.6 ε wide), and box faces 30 and 34 hide its tip: a wedge of 5.8 ε² in the
    pair region's frame, thinner than ε on average (twice the area over the perimeter) but 1.2 ε
    across. The union left such occluders out as thin, and the rays 0.3 to 0.94 ε inside the
    cell saw face 30 behind, not 51. It now keeps a wedge wider than ε across
    (:func:`core.region.narrow_polygons`): every ray of the vertex's cells agrees."""
    from scenes import random_boxes

    scene = random_boxes(10)
    sk = build_skeleton(scene)
    sk.add_vertex_cells(scene, vertices=[20])
    agree, total = vertex_cell_rays(scene, sk, vertices=[20])
    assert agree == total > 20


def test_the_cells_rays_are_cast_in_float64():
    """The VE_V rays graze the edges of their pieces, where embree's float32 is not exact: at
    20 random boxes, vertex 133 sees box face 86 from 97 ε above its plane 1.1 away, and 20 ε
    inside its edge embree met the box's next face 89 on 21 of 99 rays. Float64 ray casting
    meets 86, as V_P says, and the oracle agrees on every cell of that vertex."""
    from scenes import random_boxes
    from oracles import brute_first_hit, _piece_normals_at

    scene = random_boxes(20)
    sk = build_skeleton(scene)
    sk.add_vertex_cells(scene, vertices=[133])
    P = scene.vertices[133]
    mine = np.flatnonzero((sk.one_kind == VE_V) & (sk.one_vertex == 133) & (sk.one_blockers[:, 1] == 86))
    assert len(mine)
    a, b = sk.one_points[mine, 1], sk.one_points[mine, 2]
    s = np.linspace(0.01, 0.99, 99)
    x = (a[:, None] + s[None, :, None] * (b - a)[:, None]).reshape(-1, 3)
    ab = np.repeat(b - a, len(s), 0)
    n = _piece_normals_at(scene, np.full(len(x), 86), x, P)
    n *= np.sign(((P - x) * n).sum(1))[:, None]
    left = np.cross(n, ab)
    left /= np.linalg.norm(left, axis=1)[:, None]
    d = x + 20 * scene.epsilon * left - P
    d /= np.linalg.norm(d, axis=1)[:, None]
    vp = sk.linked_vcells(scene, 133)
    assert (vp.face_at(d) == 86).all()
    assert (brute_first_hit(scene, np.repeat(P[None], len(d), 0), d, np.full(len(d), 1e-9 * scene.size))[0] == 86).all()
    # (embree 4 met face 89 on 21 of these 99 rays 20 ε in: float32 rounding, not asserted)
    agree, total = vertex_cell_rays(scene, sk, vertices=[133])
    assert agree == total > 20


def test_of_two_coincident_faces_the_ray_caster_meets_the_one_facing_it_first():
    """Where two faces coincide (Suzanne's quads 142 and 143 at its mirror plane each hold the
    triangle of vertices 70, 137, 138, folded along its diagonal), the float64 ray caster's
    first face is the one the ray meets from its front, then the lower face id: the rule V_P
    and the skeleton follow, so that the oracles ask for one face there, not either. A face
    behind the first, or beside it in its plane (across an edge the ray passes 1.4e-4 from),
    is not first; a face crossed at an angle 0.1 ε before the hit is no tie but nearer, and
    first."""
    from oracles import brute_first_hit
    from scenes import suzanne

    tri = [[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]
    tilted = [[0.0, 0, -0.5], [1, 0, 0.5], [0, 1, -0.5]]             # z = x - 0.5
    scene = _triangles_scene([tri, tri[::-1], [[0.0, 0, -1], [1, 0, -1], [0, 1, -1]], [[1.0, 0, 0], [1, 1, 0], [0, 1, 0]]])
    # (the last shares the edge x + y = 1, in the same plane: the ray passes 1.4e-4 from it)
    o = np.array([[0.4999, 0.4999, 1.0], [0.4999, 0.4999, -0.5]])
    u = np.array([[0.0, 0, -1], [0.0, 0, 1]])
    hit, t = brute_first_hit(scene, o, u, np.zeros(2))
    assert hit.tolist() == [0, 1] and np.allclose(t, [1, 0.5])
    # the copy facing down as face 0: from above the other is met from its front
    scene = _triangles_scene([tri[::-1], tri])
    assert brute_first_hit(scene, o, u, np.zeros(2))[0].tolist() == [1, 0]
    # a face crossed at an angle, 0.1 ε above the first one's hit, is nearer: first
    scene = _triangles_scene([tri, tilted])
    hit, t = brute_first_hit(scene, np.array([[0.5 + 0.1 * scene.epsilon, 0.2, 1.0]]), np.array([[0.0, 0, -1]]), np.zeros(1))
    assert hit[0] == 1 and t[0] < 1
    z = suzanne()
    tris, owner = z.triangles()
    shared = {frozenset(map(tuple, np.round(x, 6))) for x in tris[owner == 142]} & \
             {frozenset(map(tuple, np.round(x, 6))) for x in tris[owner == 143]}
    assert len(shared) == 1


def _triangles_scene(triangles):
    from core.scene import Scene

    V = np.array([p for t in triangles for p in t], float)
    return Scene.from_polygons(V, [[3 * i, 3 * i + 1, 3 * i + 2] for i in range(len(triangles))], lights=[])


def test_the_thin_cells_of_a_suzanne_vertex_agree_with_the_rays():
    """At Suzanne's vertex 180, seven VE_V cells lie in V-cells 0.4 to 2.6 ε wide whose
    up blocker the union got wrong: an occluder hiding a wedge of them, thin on average but
    wider than ε across, was left out, and the rays (0.2 to 1.3 ε inside) saw another face
    behind. With such wedges kept, every ray of the vertex's cells agrees. At vertex 80 a cell
    lies on the triangle that quads 142 and 143 share: the rays meet both there at one depth,
    and V_P and the ray caster both name the one met from its front."""
    from scenes import suzanne

    scene = suzanne()
    sk = build_skeleton(scene)
    sk.add_vertex_cells(scene, vertices=[180, 80])
    for v in (180, 80):
        agree, total = vertex_cell_rays(scene, sk, vertices=[v])
        assert agree == total > 300, v


def test_a_sub_piece_twinned_otherwise_on_a_second_pass_keeps_its_cell():
    """linked_vcells recomputes a vertex's V-cells against the skeleton its corners have joined,
    and corners within the tolerance of each other can then group otherwise: at 20 random
    boxes, vertex 112's piece 224 (face 73 behind face 44, along the wedge that is a V-cell
    now) ends on a corner that was one with piece 182's start (the same line, on the other
    side of the vertex) and is one with piece 228's on the second pass, whose twin is not the
    stored cell. It takes the stored cell whose lines run through its ends (it raised), and the
    two copies of those lines, 224 and 228, end on the same cells the opposite way round."""
    from scenes import random_boxes

    scene = random_boxes(20)
    sk = build_skeleton(scene)
    sk.add_vertex_cells(scene, vertices=[112])
    vp = sk.linked_vcells(scene, 112)
    assert [h.upface for h in (vp.halfcells[224], vp.halfcells[228])] == [44, 44]
    # (their middle sub-pieces, between two corners of one 0-cell, are each a cell of its own)
    a, b = list(vp.one_cells[224]), list(vp.one_cells[228])
    assert len(a) == len(b) == 3 and (a[0], a[-1]) == (b[-1], b[0]) and a[1] != b[1]
    assert vp.corner_cells[224].tolist() == vp.corner_cells[228].tolist()[::-1]
    # each cell's lines run through the piece's sub-pieces in turn: the first through its start
    P = scene.vertices[112]
    for i in (224, 228):
        h = vp.halfcells[i]
        c = vp.one_cells[i][0]
        d = (h.start - P) / np.linalg.norm(h.start - P)
        ends = [(x - P) / np.linalg.norm(x - P) for x in sk.one_points[c, 1:]]
        assert max(abs(float(d @ e)) for e in ends) > 1 - 1e-9


def test_stored_lines_match_a_family_on_either_side_of_the_vertex_only():
    """linked_vcells' fallback: a stored cell whose lines run from v through a and b is the
    sub-piece from a to b, from b to a (flipped), and from -a to -b (the same lines on the
    other side of v), but not from a to -b or from -b to a: those are other lines in the plane."""
    from types import SimpleNamespace
    from core.vertex_one_cells import _stored_lines

    P = np.zeros(3)
    sk = SimpleNamespace(one_points=np.array([[P, [1.0, 0, 0], [0, 1.0, 0]]]))
    rows, eps = np.array([0]), 1e-6
    x, y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    assert _stored_lines(sk, rows, P, x, y, eps) == (0, False)
    assert _stored_lines(sk, rows, P, y, x, eps) == (0, True)
    assert _stored_lines(sk, rows, P, -2 * x, -3 * y, eps) == (0, False)
    assert _stored_lines(sk, rows, P, x, -y, eps) is None
    assert _stored_lines(sk, rows, P, -y, x, eps) is None
    assert _stored_lines(sk, rows[:0], P, x, y, eps) is None
