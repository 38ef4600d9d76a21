"""V_P against ray casting: the face a V-cell claims along a direction is embree's first hit."""
import numpy as np
import pytest

from core.polyhedron import visibility_polyhedron
from scenes import cornell_scene, random_tilted, shadow_hole_scene, surface_samples, wavy_sheets

ANGULAR_EPS = 1e-5   # radians: embree is float32, so its hits near an edge are this uncertain


def arc_distance(d, a, b):
    """Angular distance from unit directions d (K,3) to the great-circle arcs a->b (E,3)."""
    n = np.cross(a, b)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    off = d @ n.T                                    # sine of the distance to each circle
    proj = d[:, None, :] - off[..., None] * n[None]
    inside = (np.einsum("kei,ei->ke", np.cross(a[None], proj), n) >= 0) & \
             (np.einsum("kei,ei->ke", np.cross(proj, b[None]), n) >= 0)
    an = a / np.linalg.norm(a, axis=1, keepdims=True)
    bn = b / np.linalg.norm(b, axis=1, keepdims=True)
    to_ends = np.minimum(np.arccos(np.clip(d @ an.T, -1, 1)), np.arccos(np.clip(d @ bn.T, -1, 1)))
    return np.where(inside, np.arcsin(np.clip(np.abs(off), 0, 1)), to_ends).min(axis=1)


def query_points():
    cases = []
    s = cornell_scene()
    for name, p in (("cornell-floor", [0.1, 0.1, 0.0]), ("cornell-floor", [0.275, 0.275, 0.0]),
                    ("cornell-wall", [0.0, 0.3, 0.2]), ("cornell-free", [0.2, 0.3, 0.3]),
                    ("cornell-floor", [0.45, 0.1, 0.0])):
        cases.append((name, s, np.array(p), None))
    for seed in range(3):
        s = random_tilted(seed)
        P, N, _ = surface_samples(s, 2, seed)
        cases += [(f"tilted-{seed}", s, P[i], N[i]) for i in range(2)]
        cases.append((f"tilted-{seed}-free", s, np.array([0.05, 0.1, 0.6]), None))
    s = shadow_hole_scene()
    cases += [("fig4a", s, np.array([0.0, 0.0, 0.0]), None), ("fig4a-free", s, np.array([0.0, 0.0, 0.9]), None)]
    return cases


CASES = query_points()


@pytest.mark.parametrize("case", range(len(CASES)), ids=[c[0] for c in CASES])
def test_face_at_agrees_with_embree_first_hit(case):
    name, scene, P, N = CASES[case]
    vp = visibility_polyhedron(scene, P, N)
    rng = np.random.default_rng(case)
    d = rng.normal(size=(100_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    origin = P
    if vp.normal is not None:                 # a surface point looks into its hemisphere
        d[d @ vp.normal < 0] *= -1
        origin = P + 1e-6 * scene.size * vp.normal
    claimed = vp.face_at(d)
    hit = scene.first_face(np.broadcast_to(origin, d.shape), d, include_lights=True)
    agree = claimed == hit
    assert agree.mean() >= 0.9999, (name, agree.mean())
    if not agree.all():
        starts = np.array([hc.start for hc in vp.halfcells]) - P
        ends = np.array([hc.end for hc in vp.halfcells]) - P
        dist = arc_distance(d[~agree], starts, ends)
        assert dist.max() <= ANGULAR_EPS, (name, dist.max())


@pytest.mark.parametrize("case", range(len(CASES)), ids=[c[0] for c in CASES])
def test_every_boundary_chain_closes_into_loops(case):
    name, scene, P, N = CASES[case]
    vp = visibility_polyhedron(scene, P, N)
    assert vp.open_chains == []
    assert len(vp.vcells) > 0
    used = sum(len(loop) for c in vp.oriented_cells for loop in c.boundaries)
    assert used == len(vp.halfcells)          # every VE half-cell is in exactly one loop
    for cell in vp.oriented_cells:
        for k, loop in enumerate(cell.boundaries):
            for a, b in zip(loop, loop[1:] + loop[:1]):
                assert np.allclose(a.end, b.start, atol=1e-7 * scene.size)   # FormLoops: end -> start
            assert all(hc.downface == cell.downface and hc.upface == cell.upface for hc in loop)


def test_fig4a_hole_is_an_inner_loop_of_the_larger_triangles_vcell():
    scene = shadow_hole_scene()
    big, small = scene.n_faces - 2, scene.n_faces - 1
    # from just under the light, the small triangle hides the middle of the larger one
    vp = visibility_polyhedron(scene, np.array([0.0, 0.0, 0.95]))
    light = scene.n_faces
    on_big = [c for c in vp.oriented_cells if c.downface == big]
    assert len(on_big) == 1 and len(on_big[0].boundaries) == 2, "outer loop and one hole"
    assert on_big[0].upface == light            # the segments end on the light behind P
    outer, hole = on_big[0].boundaries
    assert len(outer) == 3 and len(hole) == 3
    # the hole is traced clockwise (ve.opp-like, §5.1) and sits inside the outer loop
    from core.polyhedron import _winding
    O, U, W, _ = vp.frames[big]
    to2 = lambda loop: np.array([[(hc.start - O) @ U, (hc.start - O) @ W] for hc in loop])
    assert _winding(to2(outer)) == 1 and _winding(to2(hole)) == -1
    # the hole's edges are the small triangle's edges seen from P; the small triangle's own
    # V-cell is a simple triangle
    assert {hc.e for hc in hole} <= set(np.flatnonzero(scene.mesh.left == small))
    on_small = [c for c in vp.oriented_cells if c.downface == small]
    assert len(on_small) == 1 and len(on_small[0].boundaries) == 1


def test_surface_point_takes_its_face_as_up_blocker():
    scene = cornell_scene()
    vp = visibility_polyhedron(scene, np.array([0.3, 0.05, 0.0]))
    assert vp.upface >= 0 and scene.face_normals[vp.upface] @ [0, 0, 1] == pytest.approx(1)
    assert all(c.upface == vp.upface for c in vp.vcells)
    below = vp.face_at(np.array([[0.1, 0.2, -1.0]]))
    assert below[0] == vp.upface


FREE = [i for i, c in enumerate(CASES) if c[0].endswith("free")]


@pytest.mark.parametrize("case", FREE, ids=[CASES[i][0] for i in FREE])
def test_free_point_vcells_have_the_face_behind_as_up_blocker(case):
    """In free space a segment through P has a blocker at each end: the V-cell holding d is
    (face first hit along -d, P, face first hit along d)."""
    name, scene, P, _ = CASES[case]
    vp = visibility_polyhedron(scene, P)
    assert vp.upface == -1
    rng = np.random.default_rng(100 + case)
    d = rng.normal(size=(100_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    cell = vp.cell_at(d)
    up = np.array([c.upface for c in vp.oriented_cells] + [-1])[cell]
    down = np.array([c.downface for c in vp.oriented_cells] + [-1])[cell]
    O = np.broadcast_to(P, d.shape)
    ahead = scene.first_face(O, d, include_lights=True)
    behind = scene.first_face(O, -d, include_lights=True)
    # cells are stored by the blocker ahead; where nothing is ahead (an open scene), the
    # segment's cell is the one holding -d, with nothing behind it
    none_ahead = cell < 0
    back_cell = vp.cell_at(-d[none_ahead])
    up[none_ahead] = np.array([c.downface for c in vp.oriented_cells] + [-1])[back_cell]
    assert np.all(np.array([c.upface for c in vp.oriented_cells] + [-1])[back_cell][back_cell >= 0] == -1)
    agree = (up == behind) & (down == ahead)
    assert agree.mean() >= 0.9999, (name, agree.mean())
    # every cell (A, P, B) between two faces is traced from both ends, and listed once
    pairs = {(c.upface, c.downface) for c in vp.oriented_cells}
    assert all((b, a) in pairs for a, b in pairs if a >= 0 and b >= 0)
    assert len(vp.vcells) == sum(1 for c in vp.oriented_cells if c.upface < 0 or c.upface < c.downface)


def test_a_hair_of_motion_does_not_change_v_p_in_a_degenerate_configuration():
    """From P = (-0.2, -0.1, 0.3) the light's anti-projection through P touches a floor edge
    exactly. Moving P by 1e-9 (float32 rounding of the 3D cursor) must not create or drop
    cells: features below ε are merged (it once dropped a whole V-cell)."""
    import core
    from oracles import box, grid, merge
    V, F = merge(grid(-1, 1, -1, 1, 0.0, 2), box((0.3, 0.2, 0.6), (0.5, 0.5, 0.5)))
    light = core.AreaLight([[-0.5, -0.5, 1.5], [-0.5, 0.5, 1.5], [0.5, 0.5, 1.5], [0.5, -0.5, 1.5]], 1.0)
    scene = core.Scene.from_polygons(V, F, [light])
    P = np.array([-0.2, -0.1, 0.3])
    shape = lambda vp: sorted((c.upface, c.downface, len(c.boundaries)) for c in vp.oriented_cells)
    ref = shape(visibility_polyhedron(scene, P))
    rng = np.random.default_rng(0)
    for _ in range(4):
        moved = visibility_polyhedron(scene, P + rng.normal(size=3) * 3e-9)
        assert shape(moved) == ref
        assert moved.open_chains == []
    assert np.array(P, np.float32).astype(float) @ [1, 1, 1] != P @ [1, 1, 1]  # float32 moves it
    assert shape(visibility_polyhedron(scene, np.array(P, np.float32).astype(float))) == ref


def test_clip_at_a_near_duplicate_vertex_stays_in_its_slots():
    """A clipped polygon can carry two vertices a rounding apart (a by-product of an earlier
    clip; this one came from a random-box vertex's shafts). Signs of noise at them counted one
    crossing too many, and the result had more vertices than its V+1 slots (an IndexError in
    the next clip). Vertices within rounding of the plane are on it: the polygon, wholly on the
    kept side, comes back whole."""
    from core.clip import clip_halfspace
    V = np.array([[3.771774445354673, -0.13441580755819163, 0.05524624376001383],
                  [3.0793509142396687, 0.49697153901280955, 0.01825390253046999],
                  [3.1939640331488732, 0.5916782382331893, -0.510617975639196],
                  [3.886387564263878, -0.03970910833781205, -0.4736256344096521],
                  [3.7717744453546733, -0.13441580755819194, 0.05524624376001319]])
    n = np.array([-0.5513175006325111, -0.5003686701813037, -0.2090799075677221])
    out, nv = clip_halfspace(V[None], np.array([5]), n[None], np.array([2.023738680822083]))
    assert nv[0] <= 6
    def area(P):
        return 0.5 * np.linalg.norm(sum(np.cross(P[i], P[(i + 1) % len(P)]) for i in range(len(P))))
    assert abs(area(out[0, :nv[0]]) - area(V)) <= 1e-12 * area(V)
    # and a plane through the middle still cuts it: two crossings, one side kept
    c = V.mean(0)
    m = np.cross(V[1] - V[0], V[2] - V[0])
    w = np.cross(m, V[2] - V[1])
    out, nv = clip_halfspace(V[None], np.array([5]), w[None], np.array([-w @ c]))
    assert 3 <= nv[0] <= 6
    assert 0.2 * area(V) < area(out[0, :nv[0]]) < 0.8 * area(V)



@pytest.mark.parametrize("offset", [[0, -2.0, 0], [0.3, -1.2, 0.5], [1.5, 0.2, -0.4], [-0.2, 0.9, 0.3],
                                    [0, 0, 0], [0.01, 0, 0]])
def test_a_non_planar_mesh_seen_from_outside(offset):
    """Suzanne (454 of its 500 quads not flat) from points in front of, beside and above it,
    at the head's center (on its mirror plane, where 35 of its vertices and the edges between
    them lie) and 0.01 off that plane: a face's triangles lie in planes of their own (each is
    seen in its own plane, a V-cell loop of the face is formed through the frame's plane as
    seen from P), can hide each other, and where P sees a face from both sides, folded over
    its crease, the crease bounds what is seen of it. With the triangles seen in their first
    one's plane and never hiding each other, 238 to 289 chains stayed open at the first three
    points and 0.5 % to 1.6 % of the directions found no cell (99.46 %, 98.36 %, 99.06 %
    agreement). A face folded round P so widely that no one plane shows its loops has them
    formed piece by piece, and a shaft clip from a corner on the shaft's plane labels the new
    side as the shaft's: then 99.985 % or more agreed and up to 4 chains stayed open at the
    first four points, 8 and 10 at the last two. The seam between a face's triangles, where
    the triangle across it is hidden (Suzanne's faces 142 and 143 share one), closes the rest:
    no chain is open, and 1 of the 600,000 directions disagrees (at the last point)."""
    from scenes import suzanne

    scene = suzanne()
    P = 0.5 * (scene.vertices.min(0) + scene.vertices.max(0)) + np.array(offset)
    vp = visibility_polyhedron(scene, P)
    rng = np.random.default_rng(7)
    d = rng.normal(size=(100_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    agree = vp.face_at(d) == scene.first_face(np.broadcast_to(P, d.shape), d, include_lights=True)
    assert (~agree).sum() <= 1 and not vp.open_chains, ((~agree).sum(), len(vp.open_chains))


@pytest.mark.parametrize("seed,amp", [(0, 0.15), (3, 0.3)])
def test_free_points_between_folded_sheets(seed, amp):
    """Eight points between two open sheets of non-planar quads, on 100,000 directions: no
    chain open and every direction's face is embree's. At the larger folds, faces close to a
    point are folded round it (16 of them over the eight points) and have their loops formed
    piece by piece. Before, at amplitude 0.3, 78.9 % to 98.5 % agreed, with 7 to 65 chains
    open."""
    scene = wavy_sheets(seed, amp=amp)
    rng = np.random.default_rng(seed + 100)
    d = np.random.default_rng(7).normal(size=(100_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    for k in range(8):
        P = np.array([rng.uniform(0.05, 0.95), rng.uniform(0.05, 0.95), rng.uniform(0.3, 0.7)])
        vp = visibility_polyhedron(scene, P)
        assert not vp.open_chains, k
        agree = vp.face_at(d) == scene.first_face(np.broadcast_to(P, d.shape), d, include_lights=True)
        assert agree.mean() >= 0.9999, (k, agree.mean())


def test_a_clip_from_a_corner_on_the_plane_runs_along_the_plane():
    """A polygon whose corner lies on the clipping plane and whose next edge leaves the kept
    side: the new side, from that corner to where the polygon comes back, lies on the plane
    and carries the plane's label, not the edge's that left (at vertex 3 of Suzanne the back
    face's corner lies on the shaft plane of the face in front: the pair region's side along
    the front face's edge was labelled as the back face's diagonal, a seam, and dropped)."""
    from core.clip import clip_halfspace
    V = np.array([[[0.0, 1.0], [1.0, 0.0], [2.0, 1.0], [1.0, 3.0]]])
    out, nv, lab = clip_halfspace(V, np.array([4]), np.array([[0.0, 1.0]]), np.array([-1.0]),
                                  np.array([[10, 11, 12, 13]]), -7)
    assert nv[0] == 3
    np.testing.assert_allclose(out[0, :3], [[0, 1], [2, 1], [1, 3]])
    assert lab[0, :3].tolist() == [-7, 12, 13]
    # a corner on the plane whose edge stays inside keeps that edge's label
    out, nv, lab = clip_halfspace(V, np.array([4]), np.array([[0.0, -1.0]]), np.array([1.0]),
                                  np.array([[10, 11, 12, 13]]), -7)
    assert nv[0] == 3 and lab[0, :3].tolist() == [10, 11, -7]


def test_seam_pieces_are_a_boundary_only_where_nothing_runs_back_along_them():
    """_open_seams: a seam piece (a side of a face's piece along its convex split) is dropped
    where a seam piece of the same frame key and up face runs back along it, within the
    tolerance of its line, and the rest of it, longer than the tolerance, is kept (the
    caller labels it DIAGONAL)."""
    from core.polyhedron import SEAM_SIDE, _open_seams
    tol = 1e-3

    def run(rows, group=None, up=None):
        a3 = np.array([[a, y, 0.0] for a, b, y in rows])
        b3 = np.array([[b, y, 0.0] for a, b, y in rows])
        n = len(rows)
        group = np.full(n, 7) if group is None else np.asarray(group)
        up = np.full(n, 3) if up is None else np.asarray(up)
        keep, src, sa, sb = _open_seams(group, up, np.full(n, SEAM_SIDE), a3, b3, np.full(n, tol))
        assert not keep.any()
        return sorted((int(i), round(p[0], 9), round(q[0], 9)) for i, p, q in zip(src, sa, sb))

    # two copies of one seam, run both ways: nothing is kept
    assert run([(0, 1, 0), (1, 0, 0)]) == []
    # covered on [0.2, 0.5] and [0.6, 0.9999]: the rest of [0, 1] but the stub 1e-4 long
    assert run([(0, 1, 1), (0.5, 0.2, 1), (0.9999, 0.6, 1)]) == [(0, 0.0, 0.2), (0, 0.5, 0.6)]
    # two covers with a gap narrower than the tolerance between them leave nothing
    assert run([(0, 1, 1), (0.5, 0, 1), (1, 0.5005, 1)]) == []
    # a piece running the same way is no cover (each is kept whole)
    assert run([(0, 1, 0), (0.2, 0.8, 0)]) == [(0, 0.0, 1.0), (1, 0.2, 0.8)]
    # a reversed piece half the tolerance off the line covers; one twice the tolerance off does not
    assert run([(0, 1, 0), (1, 0, 0.5 * tol)]) == []
    assert run([(0, 1, 0), (1, 0, 2 * tol)]) == [(0, 0.0, 1.0), (1, 1.0, 0.0)]
    # another frame key or another up face is no cover either
    assert run([(0, 1, 0), (1, 0, 0)], group=[7, 8]) == [(0, 0.0, 1.0), (1, 1.0, 0.0)]
    assert run([(0, 1, 0), (1, 0, 0)], up=[3, 4]) == [(0, 0.0, 1.0), (1, 1.0, 0.0)]
    # a piece kept whole keeps its ends bit for bit; other labels are kept as they are
    a3, b3 = np.array([[0.1, 0.3, 0.7], [0, 0, 0]]), np.array([[0.9, 0.35, 0.2], [1, 0, 0]])
    keep, src, sa, sb = _open_seams(np.array([7, 7]), np.array([3, 3]), np.array([SEAM_SIDE, 12]), a3, b3,
                                    np.full(2, tol))
    assert keep.tolist() == [False, True] and src.tolist() == [0]
    assert np.array_equal(sa, a3[:1]) and np.array_equal(sb, b3[:1])


def test_a_triangle_two_faces_share_bounds_the_other_triangles():
    """Two non-planar quads that share one of their triangles, in opposite orientations (as
    Suzanne's faces 142 and 143 share a triangle on its mirror plane), seen from free points
    around them. Where the shared triangle of one hides the other's, the one's other triangle
    is bounded by the seam between its two triangles, which was taken as a seam inside a
    face's region and dropped: 2 chains stayed open at each of these 5 points (and from beside
    them 755 of 100,000 directions disagreed with embree). Now none is open and every
    direction agrees with embree, except those into the shared triangle, where the two faces
    lie at the same depth and V_P names the one seen from its front, not always embree's
    (test_of_two_faces_that_coincide_the_one_seen_from_its_front_is_seen). From above, where
    both of a quad's triangles are seen, its cell is one loop of its four edges: the seam
    between them bounds nothing."""
    import core
    from oracles import first_into_triangle
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.3], [0, 1, 0], [1, 1, -0.3]], float)
    scene = core.Scene.from_polygons(V, [[0, 1, 2, 3], [0, 3, 4, 1]])
    d = np.random.default_rng(7).normal(size=(100_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    for P in ([0.3, 0.3, 2], [0.3, 0.3, -2], [0.8, 0.6, 1], [0.2, 0.7, -1.5], [2, 0.3, 0.05]):
        P = np.array(P, float)
        vp = visibility_polyhedron(scene, P)
        assert not vp.open_chains, P
        got = vp.face_at(d)
        ref = scene.first_face(np.broadcast_to(P, d.shape), d, include_lights=True)
        shared = first_into_triangle(scene, P, d, V[[0, 1, 3]], [0, 1])
        assert np.all(got[~shared] == ref[~shared]), P
        assert np.all(got[shared] == (0 if P[2] > 0 else 1)), P      # the copy seen from its front
        if P[2] == 2:
            cells = [c for c in vp.oriented_cells if c.downface == 0]
            assert len(cells) == 1 and len(cells[0].boundaries) == 1
            assert sorted(h.e for h in cells[0].boundaries[0]) == [0, 1, 2, 3]


def test_of_two_faces_that_coincide_the_one_seen_from_its_front_is_seen():
    """Where pieces of two faces coincide (in one plane, overlapping), the shaft's plane tests
    let neither hide the other (each is seen edge-on from the other's plane), and both faces'
    cells held the directions into them. The one P sees from its front is seen now (of two
    seen alike, the lower face id; a light seen from its lit side before any face): the two quads that share a
    triangle in opposite orientations, from free points on both sides (and between two cards,
    so that it is seen behind P too), name it ahead of P and behind it; a card facing down
    on a floor and a light flush with the floor name the floor and the light (they named the
    card and the floor before); and every direction lies in one cell, where 13 % to 36 % of
    those seen lay in two before at the points that see the triangle (and from under it every
    direction behind P into it named the other face), and 21 % of those to the floor."""
    import core
    from oracles import first_into_triangle
    # and a card above them and one below, so that from between them the triangle is seen
    # behind P too, from both sides
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.3], [0, 1, 0], [1, 1, -0.3],
                  [-1, -1, 1], [2, -1, 1], [2, 2, 1], [-1, 2, 1],
                  [-1, -1, -1], [-1, 2, -1], [2, 2, -1], [2, -1, -1]], float)
    scene = core.Scene.from_polygons(V, [[0, 1, 2, 3], [0, 3, 4, 1], [5, 6, 7, 8], [9, 10, 11, 12]])
    d = np.random.default_rng(7).normal(size=(100_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n_seen = []
    for P in ([0.8, 0.6, 0.7], [0.2, 0.7, -0.6], [2, 0.3, 0.05], [0.3, 0.2, 0.5], [0.3, 0.2, -0.5]):
        P = np.array(P, float)
        vp = visibility_polyhedron(scene, P)
        front = 0 if P[2] > 0 else 1           # the shared triangle lies in z = 0, face 0's copy facing up
        seen = scene.first_face(np.broadcast_to(P, d.shape), d, include_lights=True) >= 0
        ahead = first_into_triangle(scene, P, d, V[[0, 1, 3]], [0, 1])
        # behind P, along the segments of the directions that see something ahead
        behind = first_into_triangle(scene, P, -d, V[[0, 1, 3]], [0, 1]) & seen
        assert np.all(vp.face_at(d[ahead]) == front), P
        cells = vp.cell_at(d[behind])
        assert np.all(cells >= 0) and np.all([vp.oriented_cells[c].upface == front for c in cells]), P
        n_seen.append((int(ahead.sum()), int(behind.sum())))
        assert np.all(vp.cells_holding(d[seen]) == 1), P
    assert np.all(np.sum(n_seen, 0) > 1000), n_seen
    # a card facing down on a floor (face 0, so that it is the first cell found), and a light
    # flush with the floor
    card = [[-1, -1, 0], [-1, 0, 0], [0, 0, 0], [0, -1, 0]]
    floor = [[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]]
    light = core.AreaLight.from_power([[0.2, 0.2, 0], [1, 0.2, 0], [1, 1, 0], [0.2, 1, 0]], watts=10)
    assert light.normal[2] > 0
    scene = core.Scene.from_polygons(np.array(card + floor, float), [[0, 1, 2, 3], [4, 5, 6, 7]], [light])
    assert scene.face_normals[0][2] < 0 < scene.face_normals[1][2]
    P = np.array([0.1, 0.1, 1.0])
    vp = visibility_polyhedron(scene, P)
    down = d[d[:, 2] < 0]
    x = P + down * (-P[2] / down[:, 2])[:, None]
    on_card = (x[:, 0] > -0.99) & (x[:, 0] < -0.01) & (x[:, 1] > -0.99) & (x[:, 1] < -0.01)
    on_light = (x[:, 0] > 0.21) & (x[:, 0] < 0.99) & (x[:, 1] > 0.21) & (x[:, 1] < 0.99)
    on_floor = (np.abs(x[:, :2]) < 1.99).all(1)
    got = vp.face_at(down)
    assert np.all(got[on_card] == 1) and np.all(got[on_light] == scene.n_faces)
    assert np.all(vp.cells_holding(down[on_floor]) == 1)
    # pieces side by side in one plane (a tilted square's two triangles) meet along a line:
    # they are no pair; the card and the floor, and the light and the floor, are
    from core.polyhedron import coincident_pieces, targets_and_pool
    tilt = core.Scene.from_polygons(np.array([[0, 0, 0], [1, 0, 0.5], [1, 1, 0.7], [0, 1, 0.2]], float),
                                    [[0, 1, 2], [0, 2, 3]])
    assert len(coincident_pieces(targets_and_pool(tilt)[-1], tilt.epsilon)[0]) == 0
    pool = targets_and_pool(scene)[-1]
    a, r = coincident_pieces(pool, scene.epsilon)
    assert sorted(zip(pool.face[a].tolist(), pool.face[r].tolist())) == [(0, 1), (1, 0), (1, 2), (2, 1)]


def test_box_pairs_holds_every_pair_of_boxes_that_overlap():
    """The candidates of :func:`core.polyhedron.coincident_pieces` (a grid of cells the size
    of the median box; the large boxes against all): every pair of boxes that overlap within
    eps is there, once, on random boxes of sizes 1e-4 to 10 (a floor among pebbles), on a
    subdivided room's wall tiles, and where all boxes are one point."""
    from core.polyhedron import _box_pairs
    rng = np.random.default_rng(5)
    eps = 1e-6
    lo = rng.uniform(-5, 5, (600, 3))
    size = 10 ** rng.uniform(-4, 1, (600, 3))
    size[:20, 2] = 0                                   # flat ones
    cases = [(lo, lo + size)]
    # two walls of 30 x 30 tiles square to x, meeting a floor of tiles along an edge
    g = np.stack(np.meshgrid(np.arange(30), np.arange(30), indexing="ij"), -1).reshape(-1, 2) / 30
    wall = lambda x: (np.c_[np.full(900, x), g], np.c_[np.full(900, x), g + 1 / 30])
    floor = (np.c_[g[:, :1], np.zeros(900), g[:, 1:]], np.c_[g[:, :1] + 1 / 30, np.zeros(900), g[:, 1:] + 1 / 30])
    cases.append(tuple(np.concatenate(z) for z in zip(wall(0.0), wall(1.0), floor)))
    cases.append((np.zeros((5, 3)), np.zeros((5, 3))))
    for lo, hi in cases:
        i, j = _box_pairs(lo, hi, eps)
        assert np.all(i < j)
        got = i * len(lo) + j
        assert len(np.unique(got)) == len(got)
        ov = np.all((np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None])) >= -eps, axis=2)
        a, b = np.nonzero(np.triu(ov, 1))
        assert np.isin(a * len(lo) + b, got).all()
        assert len(got) < 0.2 * len(lo) ** 2 or len(lo) < 10


def test_a_seam_of_the_face_behind_parts_no_two_cells():
    """Seen from a free point (Suzanne's center) and from its vertex 140, no two cells of one
    pair of faces (and frame) are parted by DIAGONAL boundaries that run back along each
    other: the seam of the face behind P, seen along the pair's directions, is dropped where
    both of that face's pieces are behind. It was dropped only where the face in front is not
    seen folded, and 14 such boundaries parted cells at the center, 90 at vertex 140."""
    from core.polyhedron import DIAGONAL
    from core.vertex_cells import vertex_polyhedron
    from scenes import suzanne
    scene = suzanne()
    c = 0.5 * (scene.vertices.min(0) + scene.vertices.max(0))
    tol = scene.epsilon
    for vp in (visibility_polyhedron(scene, c), vertex_polyhedron(scene, scene.vertices[140], include_lights=False)):
        rows = [((cl.upface, cl.downface, cl.frame), k, h.start, h.end)
                for k, cl in enumerate(vp.oriented_cells) for b in cl.boundaries for h in b if h.e == DIAGONAL]
        assert rows
        parted = 0
        for i, (key, k, a, b) in enumerate(rows):
            L = np.linalg.norm(b - a)
            t = (b - a) / L
            for key2, k2, a2, b2 in rows[i + 1:]:
                if key2 != key or k2 == k or (b2 - a2) @ t >= 0:
                    continue
                if max(np.linalg.norm(np.cross(a2 - a, t)), np.linalg.norm(np.cross(b2 - a, t))) <= tol:
                    lo, hi = sorted([(a2 - a) @ t, (b2 - a) @ t])
                    parted += min(hi, L) - max(lo, 0.0) > tol
        assert parted == 0
