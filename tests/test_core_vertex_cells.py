"""V-cells of scene vertices: over every direction that leaves the vertex freely, the face a
V-cell claims is the face embree hits first; directions into a closed solid are the vertex's
own; every chain closes; and every 0-cell of the skeleton through the vertex is a corner of
its V-cell boundaries (two independent constructions meeting)."""
import dataclasses

import numpy as np
import pytest

import core
from core.skeleton import build_skeleton
from core.vertex_cells import OWN, vertex_polyhedron
from oracles import (box, cornell_box, line_crosses_surface, embree_faces, embree_faces_through, first_hits_past,
                     first_into_triangle, grid, merge)
from scenes import box_on_floor, wavy_sheets
from test_core_skeleton import boxes_in_room, l_block, triangles


def directions(n, seed):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1)[:, None]


def l_block_scene():
    V, F, _ = l_block()
    return core.Scene.from_polygons(*merge((V, F), box((1.6, 1.6, 1.6), (0.4, 0.4, 0.4)),
                                           grid(-2, 4, -2, 4, -0.01, 1)))


CASES = {
    # name: (scene, vertex, expected fraction of directions entering a solid)
    "box top corner": (box_on_floor, [0.5, 0.5, 1.0], 1 / 8),
    "box corner standing on the floor": (box_on_floor, [0.5, 0.5, 0.0], 1 / 8),
    "box edge midpoint": (box_on_floor, [0.5, 0.0, 1.0], 1 / 4),
    "open floor corner": (box_on_floor, [-3.0, -3.0, 0.0], 0.0),
    "L-block saddle, top": (l_block_scene, [1.0, 1.0, 1.0], 3 / 8),
    "L-block saddle, bottom": (l_block_scene, [1.0, 1.0, 0.0], 3 / 8),
    "Cornell room corner": (lambda: core.Scene.from_polygons(*cornell_box(4)[:2]), [0.0, 0.55, 0.0], 0.0),
}


@pytest.mark.parametrize("name", list(CASES))
def test_vertex_vcells_agree_with_ray_casting(name):
    make, p, solid = CASES[name]
    scene, p = make(), np.array(p, float)
    vp = vertex_polyhedron(scene, p)
    assert not vp.open_chains
    d = directions(100_000, 1)
    free = vp.is_free(d)
    # the solid fraction of the sphere, against its exact value (binomial error ~1e-3)
    assert abs((~free).mean() - solid) < 5e-3
    ours = vp.face_at(d)
    assert np.all(ours[~free] == OWN)
    ref = embree_faces(scene, p, d[free], vp.own_faces)
    assert np.mean(ours[free] == ref) >= 0.9999, name


def test_every_vertex_of_random_scenes():
    """All vertices of three scenes, 20,000 directions each: no open chain, agreement with
    embree on at least 99.99 % of the free directions."""
    for scene in (boxes_in_room(2), l_block_scene(), triangles(8, 2)):
        d = directions(20_000, 3)
        for v in np.unique(np.concatenate(scene.faces)):
            p = scene.vertices[v]
            vp = vertex_polyhedron(scene, p)
            assert not vp.open_chains
            free = vp.is_free(d)
            ref = embree_faces(scene, p, d[free], vp.own_faces)
            assert np.mean(vp.face_at(d[free]) == ref) >= 0.9999


def test_zero_cells_through_a_vertex_are_corners_of_its_vcells():
    """Each VV and VEE 0-cell through vertex v, seen from v, is a corner of a V-cell boundary of
    v (the corner of a grazed vertex's silhouette, where two grazed edges' projections cross, or
    where the up blocker of a grazing line changes): two independent constructions, the
    skeleton's enumeration and V_P's shafts, meet at every one of them."""
    for scene in (boxes_in_room(2), triangles(10, 10), l_block_scene()):
        sk = build_skeleton(scene)
        linked = 0
        for v in np.unique(np.concatenate(scene.faces)):
            cells = sk.cells_of_vertex(v)
            if not len(cells):
                continue
            vp = sk.vcells_of_vertex(scene, v)
            found = set(vp.corner_zero_cell[vp.corner_zero_cell >= 0].tolist())
            assert found == set(cells.tolist()), (v, set(cells.tolist()) - found)
            linked += len(found)
        assert linked > 20


def test_cornell_box_every_vertex_chain_closes():
    """On the aligned Cornell box (sheets meeting along lines, blocks standing on the floor)
    every VE half-cell chain of every vertex closes into loops."""
    scene = core.Scene.from_polygons(*cornell_box(4)[:2])
    d = directions(5_000, 4)
    for v in np.unique(np.concatenate(scene.faces)):
        p = scene.vertices[v]
        vp = vertex_polyhedron(scene, p)
        assert not vp.open_chains, v
        if not vp.vcells:
            # a floor vertex under a block sees only below the floor: nothing
            free = vp.is_free(d)
            assert (embree_faces(scene, p, d[free], vp.own_faces) < 0).all()


@pytest.mark.parametrize("name", ["box top corner", "box corner standing on the floor", "L-block saddle, top"])
def test_agrees_with_visibility_polyhedron_where_both_are_defined(name):
    """visibility_polyhedron at a vertex sees the hemisphere of one of its faces; over the free
    directions of that hemisphere both constructions name the same face."""
    make, p, _ = CASES[name]
    scene, p = make(), np.array(p, float)
    new = vertex_polyhedron(scene, p)
    old = core.visibility_polyhedron(scene, p)
    d = directions(50_000, 5)
    both = (d @ old.normal > 1e-6) & new.is_free(d)
    assert both.mean() > 0.2
    assert np.mean(new.face_at(d[both]) == old.face_at(d[both])) >= 0.9999


def test_ve_half_cells_of_the_skeleton_bound_the_vcells_of_their_vertex():
    """Each VE 1-cell (v, e) of the skeleton, as a half-cell and its opposite, is a boundary
    piece of v's V-cells built by shafts: just to either side of its middle line, seen from v,
    one side shows e's face (ve's downface), the other the blocker beyond e (ve.opp's), and
    behind v both show the up face."""
    for scene in (boxes_in_room(2), l_block_scene()):
        sk = build_skeleton(scene)
        E = sk.n_feature_edges
        ve_cells = np.flatnonzero(sk.one_kind == 0)
        checked = 0
        for q in np.unique(sk.one_support[ve_cells, 0] - E):
            verts = sk.point_vertices[q]
            if not len(verts):
                continue
            vp = vertex_polyhedron(scene, scene.vertices[verts[0]])
            cells = ve_cells[sk.one_support[ve_cells, 0] == E + q]
            U, W, want_side, want_up = [], [], [], []
            for c in cells:
                ve, op = sk.ve_half_cell(scene, c), sk.ve_half_cell(scene, c, opp=True)
                _, u = sk.one_cell_lines(c, [sk.one_s[c].mean()])
                a, b = sk.feature_edge_ends[sk.one_support[c, 1]]
                w = np.cross(b - a, u[0])
                U.append(u[0]), W.append(w / np.linalg.norm(w))
                want_side.append(sorted([ve.downface, op.downface])), want_up.append(ve.upface)
            U, W = np.array(U), 1e-4 * np.array(W)
            side = np.sort(np.stack([vp.face_at(U + W), vp.face_at(U - W)], 1), 1)
            back = np.stack([vp.face_at(-U + W), vp.face_at(-U - W)], 1)
            assert (side == np.array(want_side)).all(), q
            assert (back == np.array(want_up)[:, None]).all(), q
            checked += len(cells)
        assert checked > 50, checked


def test_form_loops_joins_a_corner_split_within_the_coincidence_tolerance():
    """A corner that the union's ε rules put twice (once on each of the two pieces that meet
    there) is joined when each copy lies within the gap of the other piece's line: a small
    offset, and a larger one along two pieces that meet at a shallow angle. It is also joined
    when one copy lies on the other's line with the start ahead of the end along it (a vertex
    pulled onto a line that crosses a third boundary line at a shallow angle, which covers the
    short piece between them). An end and a start within two gaps of each other are joined
    whatever their lines (the sides of a thin occluder the union left out: up to twice the
    gap wide at its widest). An end that overshoots the other line by more, or a copy off
    both lines farther than that, stays open, as does everything without a gap."""
    from core.polyhedron import _form_loops
    g = 1e-3
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)

    def square(moved_end):
        a = sq.copy()
        b = np.roll(sq, -1, 0)
        b[0] = moved_end                      # piece 0 ends near (1, 0), where piece 1 starts
        return a, b

    a, b = square([1 - 0.5 * g, 0.0])
    assert _form_loops(a, b)[1] and not _form_loops(a, b, gap=g)[1]
    a, b = square([1 + 0.3 * g, 0.4 * g])     # off both lines by less than the gap
    assert not _form_loops(a, b, gap=g)[1]
    a, b = square([1 - 4.5 * g, 0.0])         # 4.5 gaps short along piece 0, piece 1 ahead on it
    assert _form_loops(a, b)[1] and not _form_loops(a, b, gap=g)[1]
    a, b = square([1 + 3 * g, 0.0])           # overshoots piece 1's line by 3 gaps
    assert _form_loops(a, b, gap=g)[1]
    a, b = square([1 - 2 * g, 2 * g])         # 2 gaps off both lines, 2.8 gaps apart
    assert _form_loops(a, b, gap=g)[1]
    # the two sides of a sliver (a thin triangle left out), parallel and 1.65 gaps apart at
    # the tip: joined; 2.2 gaps apart they stay open
    for w, closed in ((1.65, True), (2.2, False)):
        a = np.array([[0.0, 0.0], [1.0, w * g]])
        b = np.array([[1.0, 0.0], [0.0, 0.0]])
        assert _form_loops(a, b)[1]
        assert (not _form_loops(a, b, gap=g)[1]) == closed, w
    # a shallow corner: piece 0 runs into X at 5 degrees to piece 1 and overshoots it by 8
    # gaps along itself, which leaves its end within the gap of piece 1's line
    d0 = np.array([np.cos(np.radians(5.0)), np.sin(np.radians(5.0))])
    X, R, Y = np.zeros(2), np.array([1.0, 0.0]), -d0
    a = np.array([Y, X, R])
    b = np.array([X + 8 * g * d0, R, Y])
    assert 0.5 * g < (X + 8 * g * d0)[1] <= g
    assert _form_loops(a, b)[1] and not _form_loops(a, b, gap=g)[1]


def test_form_loops_joins_ends_close_in_space_on_a_face_seen_folded():
    """A face seen folded is carried to its frame's plane from the point, which stretches it:
    at Suzanne's vertex 280 a wedge of face 9 (seen behind the vertex's own face 245) ended
    2.64 gaps apart across its tip in the frame, 0.93 ε apart on the face itself, and its
    chain stayed open. With the ends in space given, ends within two gaps there are joined;
    2.5 gaps apart there, or without them, they stay open."""
    from core.polyhedron import _form_loops
    g = 1e-3
    tip = np.array([0.0, 2.64 * g])              # where the last piece ends, across from the start
    a = np.array([[0.0, 0.0], [-1.0, 0.5], [-1.0, 0.52]])
    b = np.array([[-1.0, 0.5], [-1.0, 0.52], tip])
    assert _form_loops(a, b, gap=g)[1]
    lift = lambda p, k: np.concatenate([p / k, np.zeros((len(p), 1))], 1)    # the face, k times smaller
    for k, closed in ((2.84, True), (2.64 / 2.5, False)):
        loops, open_ = _form_loops(a, b, gap=g, a3=lift(a, k), b3=lift(b, k), gap3=g)
        assert (not open_) == closed and (loops == [[0, 1, 2]]) == closed, k


def test_form_loops_gives_each_open_chain_whole_and_the_loops_as_before():
    """An open chain whose pieces come in any order is one chain, from its first piece to its
    last (it came out in two parts before), next to a loop found as before (from the piece of
    it that comes first in the input)."""
    from core.polyhedron import _form_loops
    pts = np.array([[0, 0], [1, 0], [2, 0], [3, 0]], float)        # open: 0 -> 1 -> 2 -> 3
    sq = 10 + np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)    # a loop
    a = np.concatenate([pts[:3], sq])
    b = np.concatenate([pts[1:], np.roll(sq, -1, 0)])
    order = np.array([5, 2, 0, 6, 4, 1, 3])                        # scrambled
    loops, open_ = _form_loops(a[order], b[order])
    assert [order[c].tolist() for c in open_] == [[0, 1, 2]]
    assert [order[c].tolist() for c in loops] == [[5, 6, 3, 4]]


def test_an_open_chain_is_dropped_only_where_it_closes_into_a_thin_loop():
    """A sliver's two remaining sides (out along a line, back 0.98 gaps off it, 14 gaps long,
    as at vertex 97 of 40 boxes) close into a thin loop; the same 1.4 gaps wide does not, nor
    does a chain whose end is more than 100 gaps from its start (a long straight boundary
    broken in two), nor a lone piece."""
    from core.polyhedron import _closes_thin
    g = 1e-3
    A, B, C = np.array([0.0, 0.0]), np.array([14 * g, 0.0]), np.array([4.2 * g, 0.98 * g])
    assert _closes_thin(np.array([C, A]), np.array([A, B]), g)
    C2 = np.array([4.2 * g, 3.0 * g])                     # a triangle 1.4 gaps wide on average
    assert not _closes_thin(np.array([C2, A]), np.array([A, B]), g)
    X, Y, Z = np.zeros(2), np.array([60 * g, 0.0]), np.array([150 * g, 0.0])
    assert not _closes_thin(np.array([X, Y]), np.array([Y, Z]), g)
    assert not _closes_thin(np.array([A]), np.array([B]), g)


def test_a_loop_is_thin_where_it_is_narrow_across_or_a_bent_sliver():
    """region.thin_loop: a wedge 20 long and 1.2 across is thin on average (0.6 by twice its
    area over its perimeter) but bounds what lies inside it; one 0.5 across, a bent sliver
    of that width (not convex) and a speck are thin."""
    from core.region import thin_loop
    wedge = np.array([[0.0, 0], [20, 0], [20, 1.2]])
    sliver = np.array([[0.0, 0], [20, 0], [20, 0.5]])
    bent = np.array([[0.0, 0], [10, 0], [20, 10], [19.7, 10.3], [9.8, 0.4], [0, 0.4]])
    speck = np.array([[0.0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]])
    assert not thin_loop(wedge, 1.0)
    assert thin_loop(sliver, 1.0) and thin_loop(bent, 1.0) and thin_loop(speck, 1.0)
    assert not thin_loop(np.array([[0.0, 0], [3, 0], [3, 3], [0, 3]]), 1.0)


def test_a_wedge_thin_on_average_is_a_vcell():
    """At 20 random boxes, vertex 112 sees face 44 with face 73 behind it only in a wedge of
    directions 230 ε long and 1.0 to 1.5 ε across, thinner than ε on average. FormLoops
    dropped that loop as thin, and V_P named no face there. It is now a V-cell: on 2,000
    directions inside it V_P names face 44, a float64 ray meets 44 first on every one, and
    behind P meets 73 on all but 3 (at the wedge's tip, within 0.001 of a corner by their
    barycentric weights, where face 19 is met)."""
    from scenes import random_boxes
    from oracles import brute_first_hit

    scene = random_boxes(20)
    P = scene.vertices[112]
    vp = vertex_polyhedron(scene, P, include_lights=False)
    cells = [c for c in vp.oriented_cells if c.downface == 44 and c.upface == 73]
    assert len(cells) == 1 and len(cells[0].boundaries) == 1
    corners = np.array([h.start for h in cells[0].boundaries[0]])
    assert len(corners) == 3
    w = np.random.default_rng(0).dirichlet([1, 1, 1], 2000)
    d = w @ corners - P
    d /= np.linalg.norm(d, axis=1)[:, None]
    O, tiny = np.repeat(P[None], len(d), 0), np.full(len(d), 1e-9 * scene.size)
    assert (vp.face_at(d) == 44).all()
    assert (brute_first_hit(scene, O, d, tiny)[0] == 44).all()
    behind = brute_first_hit(scene, O, -d, tiny)[0]
    assert (behind != 73).sum() == 3 and (w[behind != 73].min(1) < 1e-3).all()


def test_an_open_chain_that_copies_other_pieces_is_dropped():
    """A piece lying along the end of a loop's piece of the pair, the same way, within the gap
    (as at vertex 290 of 40 boxes: the last 1,158 ε of a piece put once more, along a second
    edge in the same plane through the vertex) is a copy; run the other way, 1.5 gaps off it,
    or half past its end, it is not, nor is a chain only one piece of which is a copy, nor a
    copy of a piece that is in no loop."""
    from core.polyhedron import _copies_other_pieces
    g = 1e-3
    a = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    b = np.roll(a, -1, 0)                                   # a loop, pieces 0..3

    def with_piece(p0, p1):
        return np.concatenate([a, [p0]]), np.concatenate([b, [p1]])

    aa, bb = with_piece([0.4, 0.0], [1.0, 0.0])
    assert _copies_other_pieces(aa, bb, [4], [0, 1, 2, 3], g)
    aa, bb = with_piece([0.4, 0.3 * g], [1.0, -0.2 * g])     # within the gap of piece 0
    assert _copies_other_pieces(aa, bb, [4], [0, 1, 2, 3], g)
    aa, bb = with_piece([1.0, 0.0], [0.4, 0.0])             # the other way
    assert not _copies_other_pieces(aa, bb, [4], [0, 1, 2, 3], g)
    aa, bb = with_piece([0.4, 1.5 * g], [1.0, 1.5 * g])     # off it by more than the gap
    assert not _copies_other_pieces(aa, bb, [4], [0, 1, 2, 3], g)
    aa, bb = with_piece([0.8, 0.0], [1.5, 0.0])             # half of it past piece 0's end
    assert not _copies_other_pieces(aa, bb, [4], [0, 1, 2, 3], g)
    aa, bb = np.concatenate([a, [[0.4, 0.0], [1.0, 0.0]]]), np.concatenate([b, [[1.0, 0.0], [1.0, -0.5]]])
    assert not _copies_other_pieces(aa, bb, [4, 5], [0, 1, 2, 3], g)      # its second is new
    aa, bb = with_piece([0.4, 0.0], [1.0, 0.0])
    assert not _copies_other_pieces(aa, bb, [4], [1, 2, 3], g)   # piece 0 is in no loop


def test_a_piece_put_twice_leaves_no_chain_open():
    """Vertex 290 of 40 interpenetrating random boxes: seen from it, two edges lie in one plane
    through it, and the last 1,158 ε of one piece came out once more along the other; that copy
    is dropped, every chain closes and the faces agree with embree."""
    from scenes import random_boxes
    closes_and_agrees_with_embree(random_boxes(40), 290, min_free=0.1)


def test_a_chain_along_where_an_occluder_pierces_a_face_closes():
    """Vertex 28 of 40 interpenetrating random boxes: a chain on a face runs out along an edge
    and back along the line where an occluder pierces the face, 1.16 ε apart, and that line
    stopped 1,112 ε short of the chain's start, which lies on it, so the chain stayed open
    (three pieces). The union's snapping onto the target's sides (an edge's end on a side's
    line only within ε of the side itself) closes it; it agrees with embree."""
    from scenes import random_boxes
    closes_and_agrees_with_embree(random_boxes(40), 28, min_free=0.1)


@pytest.fixture(scope="module")
def vertex_301():
    """Vertex 301 of 40 interpenetrating random boxes and its V-cells (read only)."""
    from scenes import random_boxes
    scene = random_boxes(40)
    return scene, vertex_polyhedron(scene, scene.vertices[301])


def _rim_108(scene):
    """Both half-edges of every edge of face 108 (the face vertex 301 sees edge-on)."""
    m = scene.mesh
    rim = np.flatnonzero(m.left == 108)
    return {int(h) for h in np.concatenate([rim, m.opp[rim]])}


def test_a_chain_whose_ends_lie_on_one_edge_is_closed_along_it(vertex_301):
    """Vertex 301 of 40 interpenetrating random boxes lies 9 ε off the plane of a box face
    (108), which it sees edge-on: the face is a sliver the union leaves out, and its two long
    sides (edges of the neighbouring faces 111 and 113) are within 1.5 ε of each other along
    10,000 ε, each inside the other's polygon by the coincidence rules, so the union kept
    neither. The chain of face 11 (nothing behind) was left open there, its end and start on
    those edges seen from the vertex. It is closed along the nearest of them (the piece added
    last): no chain is open and the faces agree with embree on 100,000 directions. (The loop's
    other piece on the rim, 24,000 ε of edge 452, was labelled CLIP_SHAFT while the union gave
    an occluder after a thin one the next one's labels.)"""
    scene, vp = vertex_301
    p = scene.vertices[301]
    assert not vp.open_chains
    rim = _rim_108(scene)
    closing = vp.halfcells[-1]
    assert closing.downface == 11 and closing.upface == -1 and closing.e in rim
    assert np.linalg.norm(closing.end - closing.start) > 9_000 * scene.epsilon
    on_rim = [h for h in vp.halfcells if h.downface == 11 and h.upface == -1 and h.e in rim]
    assert [h.e for h in on_rim] == [452, closing.e]
    d = directions(100_000, 3)
    free = vp.is_free(d)
    ref = embree_faces(scene, p, d[free], vp.own_faces)
    assert np.mean(vp.face_at(d[free]) == ref) >= 0.9999


def test_a_closing_piece_needs_both_ends_on_the_edge(vertex_301):
    """The closing piece of vertex 301's chain is there only while the chain's end and start
    both lie within 2 gaps of one scene edge seen from the vertex, inside its angle and not
    behind the face: moved 3 gaps off it, or past the edges' reach, there is none. Rays just
    inside it see the chain's face and nothing behind; another up blocker, v's own solid, or
    the piece run the other way fail that."""
    scene, vp = vertex_301
    m, rim = scene.mesh, _rim_108(scene)
    h = vp.halfcells[-1]
    assert h.downface == 11 and h.upface == -1 and h.e in rim
    eps, P, n = scene.epsilon, scene.vertices[301], scene.face_normals[11]
    end, start = h.start, h.end                       # the chain's end and start
    assert vp._closing_piece(-1, 11, end, start, eps) is not None
    side = np.cross(n, start - end)
    side /= np.linalg.norm(side)
    assert vp._closing_piece(-1, 11, end, start + 3 * eps * side, eps) is None
    assert vp._closing_piece(-1, 11, end + 3 * eps * side, start, eps) is None
    # where the edges along that line end, seen from the vertex on face 11: past the farthest
    # end of any of them the start is on none
    u = (start - end) / np.linalg.norm(start - end)

    def on_face(x):                                   # x seen from P, on face 11's plane
        return P + (scene.face_offsets[11] - n @ P) / (n @ (x - P)) * (x - P)

    ends = [on_face(scene.vertices[v]) for k in rim for v in (m.start[k], m.end[k])]
    reach = max((x - end) @ u for x in ends)
    assert vp._closing_piece(-1, 11, end, end + (reach + 10 * eps) * u, eps) is None
    assert vp._closing_piece(-1, 11, end, 0.5 * (end + start), eps) is not None
    # the check by rays: just inside the closing piece the vertex sees face 11 with nothing
    # behind; run the other way (inside on the box's side) it sees the box
    loop = next(lp for c in vp.oriented_cells for lp in c.boundaries if any(x is h for x in lp))
    assert loop[-1] is h and h is vp.halfcells[-1]      # the piece added last, closing its loop
    O, U, W, _ = vp.frames[11]
    two_d = lambda pts: np.array([[(x - O) @ U, (x - O) @ W] for x in pts])
    chain = loop[:-1]
    starts2 = two_d([x.start for x in chain])
    assert vp._closure_seen(-1, 11, starts2, h, eps)
    # behind the vertex nothing is hit there: another up blocker fails, v's own solid too
    assert not vp._closure_seen(113, 11, starts2, h, eps)
    assert not vp._closure_seen(OWN, 11, starts2, h, eps)
    # the chain run the other way, closed by the piece reversed: inside is the box's side
    back = dataclasses.replace(h, start=h.end, end=h.start)
    assert not vp._closure_seen(-1, 11, two_d([x.end for x in chain[::-1]]), back, eps)


def test_every_vertex_of_20_interpenetrating_boxes_closes():
    """All 160 vertices of 20 interpenetrating random boxes leave no chain open (the README's
    count; at 40 boxes all 320 do, which a scan measures, not this test: it takes three
    minutes). A guard: the rules of FormLoops closed these before this
    test was written."""
    from scenes import random_boxes
    scene = random_boxes(20)
    verts = np.unique(np.concatenate(scene.faces))
    assert len(verts) == 160
    open_at = [int(v) for v in verts if vertex_polyhedron(scene, scene.vertices[v]).open_chains]
    assert open_at == []


def test_a_lone_piece_on_its_own_edge_stays_open():
    """A chain of one piece has its end and start on its own edge: it is no closed loop (a
    zero-area pair with its reverse) and stays open, as a missing boundary should."""
    from scenes import random_boxes
    scene = random_boxes(40)
    vp = vertex_polyhedron(scene, scene.vertices[301])
    h = next(x for x in vp.halfcells if x.e == 46)
    assert vp._closing_piece(h.upface, h.downface, h.end, h.start, scene.epsilon) is not None
    lone = dataclasses.replace(h, id=0)
    vp.halfcells = [lone]
    O, U, W, _ = vp.frames[h.downface]
    a2 = np.array([[(h.start - O) @ U, (h.start - O) @ W]])
    b2 = np.array([[(h.end - O) @ U, (h.end - O) @ W]])
    vp._form_vcells(np.array([h.downface]), np.array([h.upface]), a2, b2)
    assert vp.open_chains == [0] and not vp.oriented_cells


@pytest.mark.parametrize("v", [26, 70, 105, 143, 156, 158])
def test_vertices_of_interpenetrating_boxes_close_and_agree_with_ray_casting(v):
    """Vertices of interpenetrating random boxes where occluders pierce the blocker faces. At
    26 the shafts clipped a polygon with a near-duplicate vertex (an IndexError, see
    test_core_polyhedron's clip test); the others had chains left open by a corner the
    coincidence rules put twice (1.1 to 4.6 ε apart), and at one of them a quarter of the
    free directions named no face. At 105 a box corner seen from the vertex lies 0.84 ε off
    another box's edge, which crosses the corner's face edge at 11° 4.5 ε away: the union pulls
    the corner onto that edge and covers the 4.5 ε piece of the face edge between, so the
    chain's end and start are 4.5 ε apart, one on the other's line. Every chain closes now, and
    the faces agree with embree."""
    from scenes import random_boxes
    closes_and_agrees_with_embree(random_boxes(20), v)


def closes_and_agrees_with_embree(scene, v, min_free=0.0):
    """Vertex v's V-cells leave no chain open, and on 20,000 directions (more than min_free of
    them free) the face each names is embree's first hit on all but 1e-4 of them."""
    p = scene.vertices[v]
    vp = vertex_polyhedron(scene, p)
    assert not vp.open_chains
    d = directions(20_000, 3)
    free = vp.is_free(d)
    assert free.mean() > min_free
    ref = embree_faces(scene, p, d[free], vp.own_faces)
    assert np.mean(vp.face_at(d[free]) == ref) >= 0.9999


@pytest.mark.parametrize("v", [18, 20, 23, 97])
def test_thin_occluders_left_out_leave_no_chain_open(v):
    """Vertices of 40 interpenetrating random boxes next to an occluder the union leaves out as
    thin (narrower than its tolerance). At 20 a box face seen 0.005° from edge-on is a sliver
    1.65 ε wide at its tip: the pieces along its two neighbours' edges end 1.65 ε apart, each
    that far off the other's line. At 18 and 23 all that is left of one is a piece 1.2 and
    1.3 ε long, closed on itself. The first is joined (within two gaps), and a loop narrower
    than the gap is neither a cell nor a hole. At 97 the sky between a box's edge and the
    horizon is a sliver 14 ε long and under 1 ε wide, whose two long sides the union took as
    one: its other two pieces, closed by their own end back to their start, are such a loop.
    Every chain closes and the faces agree with embree."""
    from scenes import random_boxes
    closes_and_agrees_with_embree(random_boxes(40), v, min_free=0.1)


def up_blockers(scene, vp, p, d):
    """(up blocker of the V-cell holding each direction, the rays' up blocker) over the
    free directions d that see a face (the vertex's cells hold those): ``OWN`` where the line
    crosses v's surface at v (:func:`oracles.line_crosses_surface`) and so ends there, else
    embree's first hit along -d."""
    cell = vp.cell_at(d)
    has = (cell >= 0) & vp.is_free(d)
    got = np.array([c.upface for c in vp.oriented_cells] + [-99])[cell[has]]
    ref = np.where(line_crosses_surface(scene, p, d[has]), OWN, first_hits_past(scene, p, -d[has])[0])
    return got, ref


def test_lines_through_the_edges_and_corners_of_a_room_end_there_where_they_cross_its_walls():
    """The Cornell box's room is open sheets of planar faces: at a vertex where two walls meet
    (or three, at a corner) the walls close into a bent fan round it, and a line from inside the
    room to behind the walls crosses them there and ends at the vertex (``OWN``), while one that
    stays on one side grazes them and runs on to the face behind. At every vertex with no solid
    of its own (walls, their edges and corners, the open front's rim), on 100,000 directions,
    each cell's up blocker is the rays' and each face embree's: 50 points (the walls are separate
    sheets that share their corners), 20 of them on the room's edges and corners. Before, every
    line through those 20 ran on behind the vertex, and not one of their cells had the rays' up
    blocker (from inside the room a line through a concave edge of the walls always crosses
    them)."""
    from scenes import cornell_scene

    scene = cornell_scene(3)
    d = directions(100_000, 5)
    bent = seen = 0
    for p in np.unique(scene.vertices[np.unique(scene.mesh.start)].round(9), axis=0):
        vp = vertex_polyhedron(scene, p, include_lights=False)
        if vp.solid_stars:
            continue
        seen += 1
        free = vp.is_free(d)
        assert np.mean(vp.face_at(d[free]) == embree_faces_through(scene, p, d[free])) >= 0.9999, tuple(p)
        got, ref = up_blockers(scene, vp, p, d)
        assert np.all(got == ref), (tuple(p), np.mean(got == ref))
        bent += vp.sheet is not None
    assert (seen, bent) == (50, 20)


@pytest.mark.parametrize("seed,amp,piecewise", [(0, 0.15, False), (3, 0.3, True)])
def test_every_vertex_of_folded_sheets(seed, amp, piecewise):
    """Every vertex of two open sheets of non-planar quads, on 100,000 directions: no chain
    open, and the face each direction sees is embree's first hit, only the triangles through
    the vertex left out (a quad's other triangle is seen from it where the quad folds; at the
    larger folds a few faces are folded round a vertex so widely that their loops are formed
    piece by piece: 7 cells over the 32 vertices). With the vertex's faces left out whole, its
    cones cut by the faces' planes and each face's loops formed in one plane, all 64 vertices
    fell short of 99.99 % (63.5 % at worst) and 59 left chains open.

    Every cell's up blocker is the rays' too (:func:`up_blockers`): at the 8 vertices inside a
    sheet the lines that cross it (3 % to 85 % of the directions that see a face) end at the
    vertex (``OWN``), the others graze it and run on behind. Before, every line through such a
    vertex ran on behind it, and 14.8 % to 96.6 % of those directions had the rays' up
    blocker."""
    scene = wavy_sheets(seed, amp=amp)
    d = directions(100_000, 7)
    by_piece = inside = 0
    for v in range(len(scene.vertices)):
        p = scene.vertices[v]
        vp = vertex_polyhedron(scene, p, include_lights=False)
        assert not vp.open_chains, v
        assert np.mean(vp.face_at(d) == embree_faces_through(scene, p, d)) >= 0.9999, v
        by_piece += sum(c.frame >= scene.n_faces for c in vp.oriented_cells)
        got, ref = up_blockers(scene, vp, p, d)
        assert np.all(got == ref), (v, np.mean(got == ref))
        if vp.sheet is not None:
            inside += 1
            assert 0 < np.mean(ref == OWN) < 1, v
    assert (by_piece > 0) == piecewise
    assert inside == 8


@pytest.mark.parametrize("v", [10, 30])
def test_loops_formed_piece_by_piece_in_a_lit_scene(v):
    """Vertices of folded sheets where a face's loops are formed piece by piece, with two
    lights in the scene and the cells built without them (as VE_V cells are): the pieces' frame
    keys are past every face and light either way (they were past the faces only when the
    lights were left out: a lookup failed, or with one light took a neighbour's frame)."""
    scene = wavy_sheets(3, amp=0.3, lights=2)
    p = scene.vertices[v]
    vp = vertex_polyhedron(scene, p, include_lights=False)
    assert any(c.frame >= scene.n_faces for c in vp.oriented_cells)
    assert not vp.open_chains
    d = directions(100_000, 7)
    assert np.mean(vp.face_at(d) == embree_faces_through(scene, p, d)) >= 0.9999


@pytest.mark.parametrize("v", [3, 77])
def test_vertices_of_suzanne(v):
    """Suzanne's vertices (454 of its 500 quads not flat, open at the eyes). At vertex 3 a quad
    of the eye is 0.03 from the vertex and folded round it (no single plane shows its loops,
    so they are formed piece by piece), and a shaft plane of its neighbour runs through a
    corner of the back face. Measured on 100,000 directions: all agree with embree and no
    chain is open at either (at vertex 77, 99.981 % and 4 open before a seam between a face's
    triangles was taken as a boundary where the triangle across it is hidden). Before,
    53.8 % to 99.6 % (vertex 3: 82 %, 131 chains open; 99.994 % and 2 open before the lines
    crossing its sheet ended there). Both lie inside an open sheet of the head: the lines that cross it
    end at the vertex, and every cell's up blocker is the rays' (before, none ended there)."""
    from scenes import suzanne

    scene = suzanne()
    p = scene.vertices[v]
    vp = vertex_polyhedron(scene, p, include_lights=False)
    d = directions(100_000, 7)
    agree = np.mean(vp.face_at(d) == embree_faces_through(scene, p, d))
    assert agree == 1.0 and not vp.open_chains, (agree, len(vp.open_chains))
    # v is inside an open sheet: the lines crossing it end at v, the others run on behind
    assert vp.sheet is not None
    got, ref = up_blockers(scene, vp, p, d)
    assert np.all(got == ref), np.mean(got == ref)


def test_a_wedge_on_a_face_seen_folded_closes():
    """Suzanne's vertex 280 sees face 9 (folded by 1,827 ε) behind its own face 245 in a wedge
    6,300 ε long whose sides end 0.93 ε apart on the face, 2.64 gaps apart in the frame the
    face is carried to: its chain of three pieces stayed open. Joined where the ends are
    close in space, no chain is open and 99.999 % of 100,000 directions agree with embree
    (99.998 % before)."""
    from scenes import suzanne
    scene = suzanne()
    p = scene.vertices[280]
    vp = vertex_polyhedron(scene, p, include_lights=False)
    assert not vp.open_chains
    assert any(c.downface == 9 and c.upface == 245 for c in vp.oriented_cells)
    d = directions(100_000, 3)
    assert (vp.face_at(d) != embree_faces_through(scene, p, d)).sum() <= 1


@pytest.mark.parametrize("v", [160, 460, 459])
def test_a_triangle_two_faces_share_bounds_their_other_triangles(v):
    """Suzanne's faces 142 and 143 hold one triangle (70, 137, 138) in opposite orientations,
    a fin on the head's mirror plane. Where one face's copy of it hides the other's, the
    other's second triangle is bounded by the seam between its two triangles, which was
    dropped as a seam inside the face's region: at vertex 160 a chain of 2 pieces stayed open
    and 21 of 100,000 directions disagreed with embree, at vertex 460 7 pieces and 1,383.
    Now no chain is open at either (at 460 one more, elsewhere, stayed open until a target
    side was covered alongside an occluder side taken as on it: 3 pieces on face 497 with
    face 241 behind; test_core_region), and the directions that disagree are only those into
    the shared triangle, where the two faces lie at the same depth and V_P names the one seen
    from its front, embree perhaps the other: 4 of the directions from vertex 460 (x < 0) go
    into it and name face 142, 4 from its mirror image 459 (x > 0) and name face 143 (none
    from vertex 160)."""
    from scenes import suzanne
    scene = suzanne()
    p = scene.vertices[v]
    vp = vertex_polyhedron(scene, p, include_lights=False)
    assert not vp.open_chains
    d = directions(100_000, 7)
    got, ref = vp.face_at(d), embree_faces_through(scene, p, d)
    shared = first_into_triangle(scene, p, d, scene.vertices[[70, 137, 138]], [142, 143])
    assert np.all(got[~shared] == ref[~shared]), (got[~shared] != ref[~shared]).sum()
    # the face whose copy of it P sees from its front (the triangle lies in x = 0, face 142's
    # copy facing -x)
    assert np.all(got[shared] == (142 if p[0] < 0 else 143))
    assert (shared.sum() > 0) == (v != 160)


def test_a_side_along_an_edge_and_a_target_side_at_one_corner_leave_no_chain_open():
    """Suzanne's vertex 40: an occluder's side, another's longer edge at 0.2° to it and the
    target's side meet at one corner, and no two of them are one line both ways round. Taking
    every such pair as one line both ways round opened a chain there; moving the side's ends
    onto the edge's line (region.snap_occluders) leaves every chain closed."""
    from scenes import suzanne
    scene = suzanne()
    assert not vertex_polyhedron(scene, scene.vertices[40], include_lights=False).open_chains


def into_solid_by_rays(scene, p, d, solid_faces):
    """(M,) bool: embree's first hit from p along d (the triangles through p left out) is one
    of ``solid_faces`` seen from behind, from inside that closed mesh."""
    face, n = first_hits_past(scene, p, d)
    return (face >= 0) & ((n * d).sum(1) > 0) & np.isin(face, solid_faces)


@pytest.mark.parametrize("seed", [0, 2])
def test_every_vertex_of_a_closed_mesh_of_folded_quads(seed):
    """Every corner of a closed cube of non-planar quads over a floor, on 100,000 directions:
    the directions the vertex's star of triangles calls solid are those whose first hit is the
    cube seen from inside (all but 1e-5), no chain is open, and every free direction's face is
    embree's."""
    from scenes import noisy_cube_on_floor
    scene = noisy_cube_on_floor(seed)
    cube = np.arange(24)
    d = directions(100_000, 7)
    for v in np.unique(np.concatenate([scene.faces[f] for f in cube])):
        p = scene.vertices[v]
        vp = vertex_polyhedron(scene, p, include_lights=False)
        free = vp.is_free(d)
        assert np.mean(into_solid_by_rays(scene, p, d, cube) == ~free) >= 1 - 1e-5, v
        assert not vp.open_chains, v
        assert np.mean(vp.face_at(d[free]) == embree_faces_through(scene, p, d[free])) >= 0.9999, v


def _fan(heights):
    """A scene of one closed fan of triangles round the origin, its rim at the given heights
    (a saddle when they alternate), over a floor far below."""
    k = len(heights)
    V = [[0.0, 0, 0]] + [[np.cos(2 * np.pi * i / k), np.sin(2 * np.pi * i / k), h] for i, h in enumerate(heights)]
    F = [[0, 1 + i, 1 + (i + 1) % k] for i in range(k)]
    G = np.array([[-3, -3, -2], [3, -3, -2], [3, 3, -2], [-3, 3, -2]], float)
    return core.Scene.from_polygons(np.concatenate([np.array(V), G]), F + [[k + 1, k + 2, k + 3, k + 4]])


@pytest.mark.parametrize("heights", [[0.3, -0.3, 0.3, -0.3], [0.4, -0.2, 0.5, -0.6, 0.1, -0.3], [0.9, 0.8, 0.9, 0.7, 0.8]])
def test_the_lunes_part_crossing_lines_from_grazing_ones_as_the_rays_do(heights):
    """At the apex of a fan (a saddle, a monkey saddle, a cone) the lunes' test, the
    nearest-feature test of the closed fan and the projection oracle agree on 100,000
    directions; every direction lies in a cone of its own kind (lunes and arrangement cells)
    and in none of the other kind, off the cones' boundaries."""
    from core.vertex_cells import crosses_fans, fan_cones, in_crossing, lune_cones
    from oracles import line_crosses_surface

    scene = _fan(heights)
    vp = vertex_polyhedron(scene, np.zeros(3), include_lights=False)
    assert vp.sheet is not None and len(vp.sheet) == 1 and vp.lunes is not None
    d = directions(100_000, 11)
    ref = line_crosses_surface(scene, np.zeros(3), d)
    assert 0.01 < ref.mean() < 0.99
    assert np.all(in_crossing(vp.lunes, d) == ref)
    assert np.all(crosses_fans(vp.sheet, d) == ref)
    for cones in ({c: lune_cones(vp.lunes, c) for c in (True, False)}, fan_cones(vp.sheet)):
        inside = {c: np.zeros(len(d), bool) for c in cones}
        near = np.zeros(len(d), bool)
        for c, cs in cones.items():
            for m, _ in cs:
                s = d @ m.T
                inside[c] |= (s > 0).all(1)
                near |= (np.abs(s) < 1e-9).any(1)
        assert np.all(inside[True][~near] == ref[~near]) and np.all(inside[False][~near] == ~ref[~near])
    got, want = up_blockers(scene, vp, np.zeros(3), d)
    assert np.all(got == want) and not vp.open_chains


def test_lines_through_a_point_where_two_sheets_touch():
    """Two open cones touching at their apex (two closed fans round one point): a line that
    crosses either ends there. The cells of the arrangement of both fans' planes part them;
    on 100,000 directions every cell's up blocker and face is the rays'."""
    from core.vertex_cells import crosses_fans
    from oracles import line_crosses_surface

    def cone(h, k, tilt):
        V = [[0.0, 0, 0]] + [[np.cos(2 * np.pi * i / k), np.sin(2 * np.pi * i / k), h + tilt * np.cos(2 * np.pi * i / k)]
                             for i in range(k)]
        return np.array(V), [[0, 1 + i, 1 + (i + 1) % k] for i in range(k)]

    (Va, Fa), (Vb, Fb) = cone(0.5, 6, 0.0), cone(-0.4, 5, 0.1)
    G = np.array([[-3, -3, -2], [3, -3, -2], [3, 3, -2], [-3, 3, -2]], float)
    V = np.concatenate([Va, Vb, G])
    F = Fa + [[len(Va) + i for i in f] for f in Fb] + [[len(Va) + len(Vb) + i for i in range(4)]]
    scene = core.Scene.from_polygons(V, F)
    p = np.zeros(3)
    vp = vertex_polyhedron(scene, p, include_lights=False)
    assert vp.sheet is not None and len(vp.sheet) == 2 and vp.lunes is None
    d = directions(100_000, 1)
    assert np.all(crosses_fans(vp.sheet, d) == line_crosses_surface(scene, p, d))
    got, want = up_blockers(scene, vp, p, d)
    assert np.all(got == want) and not vp.open_chains
    assert np.mean(vp.face_at(d) == embree_faces_through(scene, p, d)) >= 0.9999
