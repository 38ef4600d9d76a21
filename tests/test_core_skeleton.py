"""The skeleton's 0-cells (E4, VEE, VV): each line meets and grazes its generators, its free
segment and blockers are what embree sees, the pruned construction finds exactly what the plain
enumeration of every generator set finds, and degenerate lines are one cell."""
import numpy as np
import pytest

import core
from core.generators import build_generators
from core.skeleton import KINDS, VisibilitySkeleton, _line_segment_closest, build_skeleton
from oracles import box, cornell_box, merge


# ---------------------------------------------------------------------------- scenes
def triangles(n, seed):
    """n random triangles (open sheets: every edge is a boundary edge) in general position."""
    rng = np.random.default_rng(seed)
    V, F = [], []
    for _ in range(n):
        c = rng.uniform(-1, 1, 3)
        V.extend(c + rng.normal(scale=0.35, size=(3, 3)))
        F.append([len(V) - 3, len(V) - 2, len(V) - 1])
    return core.Scene.from_polygons(np.array(V), F)


def tilted_boxes(n, seed, spread=None):
    """n closed boxes, randomly rotated in 3-D, at constant density."""
    rng = np.random.default_rng(seed)
    spread = spread or 1.2 * n ** (1 / 3)
    parts = []
    for _ in range(n):
        V, F = box(rng.uniform(0, spread, 3), rng.uniform(0.3, 1.0, 3), 0.0)
        A = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        c = V.mean(0)
        parts.append(((V - c) @ A.T + c, F))
    return core.Scene.from_polygons(*merge(*parts))


def mixed(seed):
    """Boxes, open quads and triangles together: closed and open generators, 30 polygons."""
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(3):
        V, F = box(rng.uniform(0, 2, 3), rng.uniform(0.3, 0.8, 3), rng.uniform(0, np.pi))
        parts.append((V, F))
    for _ in range(6):
        c = rng.uniform(0, 2, 3)
        a, b = rng.normal(size=3), rng.normal(size=3)
        a, b = 0.4 * a / np.linalg.norm(a), 0.4 * b / np.linalg.norm(b)
        parts.append((np.array([c, c + a, c + a + b, c + b]), [[0, 1, 2, 3]]))
    for _ in range(6):
        parts.append((rng.uniform(0, 2, 3) + rng.normal(scale=0.3, size=(3, 3)), [[0, 1, 2]]))
    return core.Scene.from_polygons(*merge(*parts))


def boxes_in_room(seed):
    """Tilted boxes inside a closed room (a box whose faces point inward): every free segment
    ends on a face at both ends."""
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(4):
        V, F = box(rng.uniform(0.8, 2.2, 3), rng.uniform(0.3, 0.7, 3), 0.0)
        A = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        c = V.mean(0)
        parts.append(((V - c) @ A.T + c, F))
    V, F = box((1.5, 1.5, 1.5), (3.0, 3.0, 3.0))
    parts.append((V, [f[::-1] for f in F]))
    return core.Scene.from_polygons(*merge(*parts))


def l_block():
    """A closed L-shaped prism (hexagonal caps with a reflex corner): one concave edge and two
    saddle vertices. Returns (V, F) and an exact inside test."""
    P = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    n = len(P)
    V = np.concatenate([np.c_[P, np.zeros(n)], np.c_[P, np.ones(n)]])
    F = [list(range(n))[::-1], list(range(n, 2 * n))]
    F += [[i, (i + 1) % n, n + (i + 1) % n, n + i] for i in range(n)]

    def inside(x):
        inz = (x[:, 2] > 0) & (x[:, 2] < 1)
        a = (x[:, 0] > 0) & (x[:, 0] < 2) & (x[:, 1] > 0) & (x[:, 1] < 1)
        b = (x[:, 0] > 0) & (x[:, 0] < 1) & (x[:, 1] > 0) & (x[:, 1] < 2)
        return inz & (a | b)
    return V, F, inside


def l_block_and_friends(seed):
    rng = np.random.default_rng(seed)
    V, F, _ = l_block()
    parts = [(V, F)]
    for _ in range(2):
        Vb, Fb = box(rng.uniform(-0.5, 2.5, 3) + [0, 0, 1.2], rng.uniform(0.3, 0.7, 3), rng.uniform(0, np.pi))
        parts.append((Vb, Fb))
    for _ in range(3):
        parts.append((rng.uniform(-0.5, 2.5, 3) + rng.normal(scale=0.4, size=(3, 3)), [[0, 1, 2]]))
    return core.Scene.from_polygons(*merge(*parts))


def cornell(n=4):
    V, F, _ = cornell_box(n)
    return core.Scene.from_polygons(V, F)


SCENES = {
    "triangles-10": lambda: triangles(10, 10),
    "triangles-12": lambda: triangles(12, 3),
    "boxes-5": lambda: tilted_boxes(5, 5),
    "mixed-30": lambda: mixed(7),
    "boxes-in-room": lambda: boxes_in_room(2),
    "l-block": lambda: l_block_and_friends(3),
    "cornell": lambda: cornell(4),
}


@pytest.fixture(scope="module")
def built():
    out = {}
    for name, make in SCENES.items():
        scene = make()
        out[name] = (scene, build_skeleton(scene), build_generators(scene))
    return out


def generator_params(G, sk, i):
    """(t along the line, distance to the line) of every generator of 0-cell i."""
    o, u = sk.line_point[i], sk.line_dir[i]
    E = G.n_edges
    out = []
    for g in sk.generators[i]:
        if g < E:
            t, s, d = _line_segment_closest(o, u, G.edge_a[g], G.edge_b[g])
            out.append((float(t), float(d), float(s)))
        else:
            w = G.point_pos[g - E] - o
            t = float(w @ u)
            out.append((t, float(np.linalg.norm(w - t * u)), 0.5))
    return out


# ---------------------------------------------------------------------------- meeting and grazing
@pytest.mark.parametrize("name", list(SCENES))
def test_every_line_meets_its_generators(built, name):
    scene, sk, G = built[name]
    assert sk.n_zero_cells > 0
    for i in np.flatnonzero(sk.kind < 3):
        p = generator_params(G, sk, i)
        dist = np.array([d for _, d, _ in p])
        # a 0-cell is solved from generators it needs; extra ones of a degenerate cell are
        # within the ε of the thickened generators
        limit = scene.epsilon if sk.degenerate[i] else 1e-9 * scene.size
        assert dist.max() <= limit, (name, i, dist.max())
        s = np.array([s for _, _, s in p])
        assert np.all((s > 0) & (s < 1)), "an edge is met inside, not at its end vertex"
        gens = sk.generators[i]
        npts = int((gens >= G.n_edges).sum())
        assert KINDS[sk.kind[i]] == ("E4", "VEE", "VV")[min(npts, 2)]
        assert (len(gens) + npts > 4) == sk.degenerate[i]
        assert len(gens) + npts >= 4


def inside_boxes(scene, x, n_boxes):
    """Strictly inside one of the convex boxes (six faces each, in order): behind all six
    planes by more than ε."""
    d = x @ scene.face_normals.T - scene.face_offsets[None]          # (M, 6n)
    return (d.reshape(len(x), n_boxes, 6) < -scene.epsilon).all(2).any(1)


def test_closed_room_blocks_every_segment_at_both_ends(built):
    _, sk, _ = built["boxes-in-room"]
    assert sk.n_zero_cells > 50 and (sk.blockers >= 0).all()


def test_lines_do_not_enter_the_boxes_they_graze(built):
    """Independent grazing check on closed convex boxes: points on the line just before and
    after each tangency point are outside every box (plane tests)."""
    scene, sk, G = built["boxes-5"]
    pts = []
    for i in range(sk.n_zero_cells):
        o, u = sk.line_point[i], sk.line_dir[i]
        if sk.kind[i] >= 3:
            continue
        for t, _, _ in generator_params(G, sk, i):
            for h in (-1e-3, 1e-3):
                pts.append(o + (t + h * scene.size) * u)
    pts = np.array(pts)
    assert len(pts) > 100
    assert not inside_boxes(scene, pts, 5).any()


# ---------------------------------------------------------------------------- embree confirmation
@pytest.mark.parametrize("name", list(SCENES))
def test_free_segments_and_blockers_match_embree(built, name):
    scene, sk, G = built[name]
    h = 1e-4 * scene.size
    origins, dirs, tmax, expect_face, expect_t = [], [], [], [], []
    for i in np.flatnonzero(sk.kind < 3):
        o, u = sk.line_point[i], sk.line_dir[i]
        ts = sorted(t for t, _, _ in generator_params(G, sk, i))
        t0 = float((sk.segment[i, 0] - o) @ u)
        t1 = float((sk.segment[i, 1] - o) @ u)
        assert t0 < ts[0] and ts[-1] < t1
        # between consecutive tangency points: free
        for a, b in zip(ts[:-1], ts[1:]):
            if b - a > 2 * h:
                origins.append(o + (a + h) * u), dirs.append(u), tmax.append(b - a - 2 * h)
                expect_face.append(-2), expect_t.append(np.inf)
        # beyond the outer ones: the blocker, at the segment's end
        origins.append(o + (ts[-1] + h) * u), dirs.append(u), tmax.append(np.inf)
        expect_face.append(sk.blockers[i, 1]), expect_t.append(t1 - ts[-1] - h)
        origins.append(o + (ts[0] - h) * u), dirs.append(-u), tmax.append(np.inf)
        expect_face.append(sk.blockers[i, 0]), expect_t.append(ts[0] - h - t0)
    oracle = scene.ray_oracle()
    tri, t = oracle.first_hit(np.array(origins), np.array(dirs))
    face = np.where(tri >= 0, oracle.tri_face[np.maximum(tri, 0)], -1)
    tmax, ef, et = np.array(tmax), np.array(expect_face), np.array(expect_t)
    free = ef == -2
    assert np.all(~((tri >= 0) & (t < tmax))[free]), "a free span is blocked"
    ends = ~free
    assert np.array_equal(face[ends], ef[ends]), name
    fin = ends & (ef >= 0)
    assert np.all(np.abs(t[fin] - et[fin]) <= 1e-5 * scene.size + 1e-6 * et[fin])


# ---------------------------------------------------------------------------- pruned = reference
def cell_set(sk):
    return {(tuple(sorted(int(x) for x in g)), tuple(np.round(np.abs(sk.line_dir[i]), 6)))
            for i, g in enumerate(sk.generators) if sk.kind[i] < 3}


@pytest.mark.parametrize("name", list(SCENES))
def test_pruned_construction_finds_what_the_reference_enumeration_finds(built, name):
    scene, sk, _ = built[name]
    ref = build_skeleton(scene, method="reference", one_cells=False)
    assert all(ref.counts()[k] == sk.counts()[k] for k in ("E4", "VEE", "VV", "degenerate"))
    assert cell_set(ref) == cell_set(sk)
    assert ref.report["candidates"]["E4"] >= sk.report["candidates"]["E4"]


# ---------------------------------------------------------------------------- degenerate lines
def test_a_line_through_five_edges_is_one_degenerate_cell():
    """Five triangles each with an edge crossing one line L (Fig. 6's situation, with edges):
    every four of them fix L, and the skeleton holds L once, with all five generators."""
    rng = np.random.default_rng(4)
    o, u = np.zeros(3), np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1.0, 0.2, 0.1])
    V, F = [], []
    for k, t in enumerate(np.linspace(-1, 1, 5)):
        p = o + t * u
        a = np.cross(u, rng.normal(size=3))
        a /= np.linalg.norm(a)
        side = np.cross(u, a)
        side = side + 0.3 * u
        # edge (p - 0.2a, p + 0.2a) crosses L at p; the triangle lies off L
        V.extend([p - 0.2 * a, p + 0.2 * a, p + 0.3 * side])
        F.append([3 * k, 3 * k + 1, 3 * k + 2])
    scene = core.Scene.from_polygons(np.array(V), F)
    sk = build_skeleton(scene)
    crossing = [i for i in range(sk.n_zero_cells) if abs(abs(sk.line_dir[i] @ u) - 1) < 1e-9
                and np.linalg.norm(np.cross(sk.line_point[i] - o, u)) < 1e-9]
    assert len(crossing) == 1
    i = crossing[0]
    assert sk.kind[i] == 0 and sk.degenerate[i] and len(sk.generators[i]) == 5
    assert sk.blockers[i].tolist() == [-1, -1]
    ref = build_skeleton(scene, method="reference", one_cells=False)
    assert cell_set(ref) == cell_set(sk)


# ---------------------------------------------------------------------------- what Blender scenes hold
def test_cornell_generators_follow_the_scene_not_its_subdivision():
    """Subdividing the walls changes no generator: collinear border edges merge, boxes
    standing on the floor do not graze it, and the room's corners, where two wall sheets meet,
    graze only lines outside the room (the walls are open sheets: free space behind them, where
    the corner is a ridge), never from inside. So the grazing cells stay; only the 1-cells are
    cut more often, where the segments' ends cross the edges between the finer wall tiles
    (their blockers are faces), and the 1-cells lie on as many VE and EEE families at both
    subdivisions."""
    a, b = build_generators(cornell(4)), build_generators(cornell(12))
    assert a.edge_generator.sum() == b.edge_generator.sum() == 28
    scene = cornell(4)
    comp, closed = scene.mesh.components(scene.n_faces)
    room = [e for e in np.flatnonzero(a.edge_generator)       # two wall sheets meet there
            if len(np.unique(comp[a.edge_faces[e]])) == 2 and not closed[comp[a.edge_faces[e]]].any()]
    assert len(room) == 8
    c = 0.5 * (scene.vertices.min(0) + scene.vertices.max(0))
    e = np.array(room)
    m = 0.5 * (a.edge_a[e] + a.edge_b[e])
    inward = c - m
    inward -= (inward * a.edge_u[e]).sum(1)[:, None] * a.edge_u[e]
    outside = np.cross(a.edge_u[e], inward)          # touches the room at its corner only
    assert a.edge_tangent(e, outside).all()
    assert not a.edge_tangent(e, inward).any()
    assert not a.edge_tangent(e, inward + 0.3 * outside).any()
    assert a.point_generator.sum() == b.point_generator.sum() == 16      # 4 room corners: from outside
    ska, skb = build_skeleton(cornell(4)), build_skeleton(cornell(12))
    ka, kb = ska.counts(), skb.counts()
    for k in ("E4", "VEE", "VV", "FACE", "END", "CROSS"):
        assert ka[k] == kb[k], k
    assert ka["VV"] > 0
    assert kb["BLOCK"] > ka["BLOCK"] > 0
    # the families the 1-cells lie on, each counted once: as many VE and EEE at both
    fams = [{(int(k), *map(int, s)) for k, s in zip(sk.one_kind, sk.one_support)} for sk in (ska, skb)]
    for kind in (0, 1):
        assert sum(f[0] == kind for f in fams[0]) == sum(f[0] == kind for f in fams[1]) > 0


def test_convex_box_edges_graze_exactly_where_their_faces_disagree():
    V, F = box((0, 0, 0), (1, 1, 1))
    scene = core.Scene.from_polygons(V, F)
    G = build_generators(scene)
    assert G.edge_generator.all() and G.point_generator.all()
    d = np.random.default_rng(0).normal(size=(5000, 3))
    for e in range(G.n_edges):
        n = scene.face_normals[G.edge_faces[e]]
        expect = (d @ n[0]) * (d @ n[1]) < 0
        assert np.array_equal(G.edge_tangent(np.full(len(d), e), d), expect)
    for q in range(G.n_points):
        n = scene.face_normals[G.point_faces[q]]
        nd = d @ n.T
        expect = (nd.max(1) > 0) & (nd.min(1) < 0)
        assert np.array_equal(G.point_tangent(np.full(len(d), q), d), expect)


def test_saddle_and_concave_generators_of_a_non_convex_solid():
    """On the L-shaped prism, a line through a vertex or an edge grazes it exactly when the
    points just before and after it on the line are both outside the solid (exact test), for
    convex, saddle and concave features alike; the concave edge is no generator."""
    V, F, inside = l_block()
    scene = core.Scene.from_polygons(V, F)
    G = build_generators(scene)
    assert G.edge_generator.sum() == G.n_edges - 1 and G.point_generator.all()
    d = np.random.default_rng(0).normal(size=(20000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    h = 1e-4
    for q in range(G.n_points):
        p = G.point_pos[q]
        outside = ~inside(p + h * d) & ~inside(p - h * d)
        assert np.array_equal(G.point_tangent(np.full(len(d), q), d), outside), q
    saddles = [q for q in range(G.n_points) if np.allclose(G.point_pos[q][:2], [1, 1])]
    assert len(saddles) == 2
    for e in range(G.n_edges):
        m = 0.5 * (G.edge_a[e] + G.edge_b[e])
        outside = ~inside(m + h * d) & ~inside(m - h * d)
        assert np.array_equal(G.edge_tangent(np.full(len(d), e), d), outside), e


def test_open_sheet_borders_graze_from_both_sides():
    scene = core.Scene.from_polygons(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), [[0, 1, 2, 3]])
    G = build_generators(scene)
    assert G.edge_generator.all() and G.point_generator.all()
    d = np.array([[0, 0.3, 1.0], [0, 0.3, -1.0], [0, -0.3, 1.0]])
    assert G.edge_tangent(np.zeros(3, int), d).all()
    assert not G.edge_tangent(np.zeros(1, int), np.array([[0, 1.0, 0]])).any()   # in its plane


def test_an_open_surface_grazes_from_behind_where_a_closed_one_is_solid():
    """A valley of two quads (open: behind it is free space) and the same valley closed into a
    prism. The crease is concave seen from above in both; seen from below it is a ridge, which
    lines under the open valley graze (a float64 ray from the crease along such a line hits
    nothing) and which the prism's solid hides. On a valley of four quads, bent at its middle
    so that the crease's middle vertex is a point with a closed star of the open sheet, a line
    that stays under the sheet both ways grazes that vertex, and one that crosses the sheet
    there does not."""
    from oracles import brute_first_hit
    V = np.array([[0, 0, 1], [0, 1, 1], [1, 0, 0], [1, 1, 0], [2, 0, 1], [2, 1, 1.0]])
    valley = core.Scene.from_polygons(V, [[0, 2, 3, 1], [2, 4, 5, 3]])
    prism = core.Scene.from_polygons(V, [[0, 2, 3, 1], [2, 4, 5, 3], [0, 1, 5, 4], [0, 4, 2], [1, 3, 5]])
    below = _unit(np.array([[1.0, 0.3, 0.0]]))          # under the crease: both sheets above
    for scene, open_ in ((valley, True), (prism, False)):
        G = build_generators(scene)
        e = np.flatnonzero(np.isclose(G.edge_a[:, 0], 1) & np.isclose(G.edge_b[:, 0], 1))
        assert len(e) == 1
        assert bool(G.edge_generator[e[0]]) == open_
        assert bool(G.edge_tangent(e, below)[0]) == open_
        assert not G.edge_tangent(e, np.array([[0, 0.3, 1.0]])).any()     # through the sheets
    for sgn in (1.0, -1.0):
        face, _ = brute_first_hit(valley, np.array([[1.0, 0.5, 0.0]]), sgn * below, np.array([1e-9]))
        assert face[0] == -1
    V = np.array([[x, y, abs(x - 1.0) * (1.5 if y == 2 else 1.0)] for y in (0, 1, 2) for x in (0, 1, 2)])
    bent = core.Scene.from_polygons(V, [[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 7, 6], [4, 5, 8, 7]])
    G = build_generators(bent)
    q = np.flatnonzero(np.linalg.norm(G.point_pos - [1, 1, 0], axis=1) < 1e-12)
    assert len(q) == 1 and G.point_closed[q[0]] and not G.point_solid[q[0]]
    assert G.point_tangent(q, _unit(np.array([[1.0, 0.3, -0.2]])))[0]
    assert not G.point_tangent(q, np.array([[0.0, 0.0, 1.0]]))[0]


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ---------------------------------------------------------------------------- use and reuse
def test_lookups_agree_with_the_cells(built):
    scene, sk, G = built["mixed-30"]
    E = sk.n_feature_edges
    for v in range(0, len(scene.vertices), 5):
        cells = sk.cells_of_vertex(v)
        q = G.vertex_point[v]
        want = [i for i, g in enumerate(sk.generators) if q >= 0 and (E + q) in g]
        assert sorted(cells.tolist()) == want
    for h in range(0, len(scene.mesh), 7):
        cells = sk.cells_of_edge(h)
        es = [e for e, hs in enumerate(sk.feature_edge_halfedges) if h in hs]
        want = [i for i, g in enumerate(sk.generators) if es and es[0] in g]
        assert sorted(cells.tolist()) == want
    i = int(np.flatnonzero((sk.blockers >= 0).all(1))[0])
    f1, f2 = sk.blockers[i]
    assert i in sk.cells_of_faces(f2, f1)


def test_save_and_load_give_the_same_skeleton(built, tmp_path):
    _, sk, _ = built["cornell"]
    path = sk.save(tmp_path / "cornell.npz")
    back = VisibilitySkeleton.load(path)
    assert back.counts() == sk.counts()
    assert back.n_one_cells == sk.n_one_cells > 0
    for a in ("kind", "line_point", "line_dir", "segment", "blockers", "degenerate", "one_kind",
              "one_support", "one_s", "one_ends", "one_orientation", "one_blockers"):
        assert np.array_equal(getattr(back, a), getattr(sk, a))
    assert all(np.array_equal(a, b) for a, b in zip(back.generators, sk.generators))
    assert back.report == sk.report
    (tmp_path / "junk.npz").write_bytes(b"not a skeleton")
    with pytest.raises(core.VisibilityError, match="not a saved visibility skeleton"):
        VisibilitySkeleton.load(tmp_path / "junk.npz")


def test_bad_arguments_progress_and_cancel():
    scene = triangles(6, 1)
    with pytest.raises(core.VisibilityError, match="epsilon"):
        build_skeleton(scene, epsilon=0.0)
    with pytest.raises(ValueError, match="method"):
        build_skeleton(scene, method="fast")
    seen = []
    build_skeleton(scene, progress=seen.append)
    assert seen[-1] == 1.0 and seen == sorted(seen)
    with pytest.raises(core.Cancelled):
        build_skeleton(scene, cancel=lambda: True)


# ---------------------------------------------------------------------------- dense culls
def rowwise_candidates(G, E, Qg):
    """The pruned candidate sets (E4 rows a,b,c,d; VEE rows q,e1,e2 with the outer-pair code)
    from the row-wise tests alone, applied to every (pair, generator) row: no dense culls."""
    from core.skeleton import _edge_compat, _edge_direction_ok, _edge_outside_cone, _edge_wedge_ok, _meets_hull
    C = _edge_compat(G, E)
    off = G.n_edges

    def box_ok(ga, gb, gm):
        a0, a1 = G.gen_seg(ga)
        b0, b1 = G.gen_seg(gb)
        m0, m1 = G.gen_seg(gm)
        lo = np.minimum(np.minimum(a0, a1), np.minimum(b0, b1)) - 2 * G.eps
        hi = np.maximum(np.maximum(a0, a1), np.maximum(b0, b1)) + 2 * G.eps
        return np.all((np.maximum(m0, m1) >= lo) & (np.minimum(m0, m1) <= hi), axis=1)

    ia, id_ = np.nonzero(np.triu(C, 1))
    k, m = np.nonzero(C[ia] & C[id_])
    a, d, m = E[ia[k]], E[id_[k]], E[m]
    ok = box_ok(a, d, m) & _meets_hull(G, a, d, m)
    ok &= _edge_direction_ok(G, m, G.edge_a[a], G.edge_b[a], G.edge_a[d], G.edge_b[d])
    inner = {}
    for kk, mm in zip(k[ok], m[ok]):
        inner.setdefault(kk, []).append(mm)
    pos = {e: i for i, e in enumerate(E)}
    e4 = {(E[ia[kk]], b, c, E[id_[kk]]) for kk, ms in inner.items() for b in ms for c in ms
          if b < c and C[pos[b], pos[c]]}
    vee = set()
    nE, nQ = len(E), len(Qg)
    q, i, j = (x.ravel() for x in np.meshgrid(Qg, np.arange(nE), np.arange(nE), indexing="ij"))
    x = G.point_pos[q]
    pc = G.point_convex[q]
    ok = C[i, j] & _edge_wedge_ok(G, E[i], x) & _edge_wedge_ok(G, E[j], x)
    ok &= _edge_outside_cone(G, q, E[i]) & _edge_outside_cone(G, q, E[j])
    ok &= (pc < 0) | ((G.edge_convex[E[i]] != pc) & (G.edge_convex[E[j]] != pc))
    ok &= _meets_hull(G, off + q, E[j], E[i])
    ok &= _edge_direction_ok(G, E[i], x, x, G.edge_a[E[j]], G.edge_b[E[j]])
    vee |= {(qq, E[ii], E[jj], 2) for qq, ii, jj in zip(q[ok], i[ok], j[ok])}
    k, n = (x.ravel() for x in np.meshgrid(np.arange(len(ia)), np.arange(nQ), indexing="ij"))
    a, d, q = E[ia[k]], E[id_[k]], Qg[n]
    x = G.point_pos[q]
    pc = G.point_convex[q]
    ok = box_ok(a, d, off + q) & _edge_wedge_ok(G, a, x) & _edge_wedge_ok(G, d, x)
    ok &= _edge_outside_cone(G, q, a) & _edge_outside_cone(G, q, d)
    ok &= (pc < 0) | ((G.edge_convex[a] != pc) & (G.edge_convex[d] != pc))
    ok &= _meets_hull(G, a, d, off + q)
    vee |= {(qq, aa, dd, 12) for qq, aa, dd in zip(q[ok], a[ok], d[ok])}
    return e4, vee


@pytest.mark.parametrize("name", list(SCENES))
def test_dense_culls_of_the_pruned_candidates_drop_nothing_the_tests_keep(name):
    """The pruned candidates cull dense blocks (boxes, face planes, triangle planes) before the
    row-wise tangent-wedge and hull tests: they give exactly the sets of the tests alone."""
    from core.skeleton import _attach_joint_ids, _candidates_pruned
    scene = SCENES[name]()
    G = build_generators(scene, scene.epsilon)
    _attach_joint_ids(G, scene.epsilon)
    E, Qg = np.flatnonzero(G.edge_generator), np.flatnonzero(G.point_generator)
    e4, vee, vv, vout = _candidates_pruned(G, E, Qg)
    ref_e4, ref_vee = rowwise_candidates(G, E, Qg)
    got_e4 = {tuple(int(x) for x in r) for r in e4}
    got_vee = {(*(int(x) for x in r), int(o)) for r, o in zip(vee, vout)}
    assert len(got_e4) == len(e4) and len(got_vee) == len(vee)
    assert got_e4 == {tuple(int(x) for x in r) for r in ref_e4}
    assert got_vee == {tuple(int(x) for x in r) for r in ref_vee}
    assert len(e4) + len(vee) > 0


# ---------------------------------------------------------------------------- bit sets and culls
def _segments(seg_a, seg_b, eps):
    """A stand-in for the generators' joint-id segments (G.gen_seg, G.eps)."""
    from types import SimpleNamespace
    return SimpleNamespace(gen_seg=lambda g: (seg_a[np.asarray(g)], seg_b[np.asarray(g)]), eps=eps)


def test_box_bit_sets_are_the_dense_box_test():
    """The rank-table bit sets of the boxes hold exactly the boxes a dense comparison keeps, ties
    included, and their set bits come in np.nonzero's order."""
    from core.skeleton import _BoxSets, _set_bits
    rng = np.random.default_rng(3)
    seg_a = rng.integers(0, 8, (300, 3)) / 4.0                  # a coarse grid: boxes touch
    seg_b = seg_a + rng.integers(-2, 3, (300, 3)) / 4.0
    seg_b[250:] = seg_a[250:]                                   # points
    G = _segments(seg_a, seg_b, 0.125)
    gm, ga, gb = np.arange(13, 300), rng.integers(0, 300, 500), rng.integers(0, 300, 500)
    sets = _BoxSets(G, gm).overlap(ga, gb)
    lo = np.minimum(np.minimum(seg_a[ga], seg_b[ga]), np.minimum(seg_a[gb], seg_b[gb])) - 0.25
    hi = np.maximum(np.maximum(seg_a[ga], seg_b[ga]), np.maximum(seg_a[gb], seg_b[gb])) + 0.25
    mlo, mhi = np.minimum(seg_a[gm], seg_b[gm]), np.maximum(seg_a[gm], seg_b[gm])
    dense = np.all((mhi[None] >= lo[:, None]) & (mlo[None] <= hi[:, None]), axis=2)
    assert np.any(mhi[None] == lo[:, None]) and np.any(mlo[None] == hi[:, None])
    bits = np.unpackbits(sets, axis=1)
    assert np.array_equal(bits[:, :len(gm)], dense) and not bits[:, len(gm):].any()
    r, c = _set_bits(sets)
    rr, cc = np.nonzero(dense)
    assert np.array_equal(r, rr) and np.array_equal(c, cc)


def test_triangle_culls_keep_every_pair_the_triangle_test_keeps():
    """The dense plane test and the side tests of the (segment, triangle) pairs around a point
    keep every pair the triangle test keeps, among them segments within about ε of the
    triangles' planes, through the point, collinear with it and sharing ends."""
    from core.skeleton import _may_meet_triangles, _segment_meets_triangle
    rng = np.random.default_rng(5)
    eps, p = 1e-3, np.array([0.3, -0.2, 0.1])
    ea = p + rng.normal(size=(120, 3))
    eb = ea + rng.normal(scale=0.6, size=(120, 3))
    # ends near two planes through p, by multiples of ε off them
    for rows in (slice(20, 50), slice(50, 80)):
        nrm = rng.normal(size=3)
        nrm /= np.linalg.norm(nrm)
        for x in (ea, eb):
            x[rows] -= ((x[rows] - p) @ nrm)[:, None] * nrm
            x[rows] += rng.choice([-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5], 30)[:, None] * eps * nrm
    eb[80:90] = ea[81:91]                                      # chains of shared ends
    ea[90:95] = p                                              # through p
    eb[95:100] = p + 0.7 * (ea[95:100] - p)                    # collinear with p
    m = len(ea)
    C = rng.random((m, m)) < 0.9
    i, j = _may_meet_triangles(ea - p, eb - p, ea - eb, C, eps, 1e-10 * np.abs(ea).max())
    I, J = np.nonzero(C)
    ref = _segment_meets_triangle(np.repeat(p[None], len(I), 0), ea[J], eb[J], ea[I], eb[I], eps)
    assert np.all(np.diff(i * m + j) > 0) and C[i, j].all()
    assert set(zip(I[ref].tolist(), J[ref].tolist())) <= set(zip(i.tolist(), j.tolist()))
    assert ref.sum() < len(i) < 0.5 * len(I)


def test_cone_cull_drops_only_edges_no_grazing_line_through_the_vertex_meets():
    """A convex vertex's edge cull (an edge wholly inside the vertex's solid cone or the
    opposite one): along every culled (vertex, edge) pair, lines through points within ε of the
    vertex and within ε of the edge (800 per pair) graze the vertex nowhere; on tilted boxes,
    the mixed scene, boxes in a room and the L-block it drops a good share of the pairs."""
    from core.skeleton import _attach_joint_ids, _edge_outside_cone
    rng = np.random.default_rng(11)
    for name in ("boxes-5", "mixed-30", "boxes-in-room", "l-block"):
        scene = SCENES[name]()
        G = build_generators(scene, scene.epsilon)
        _attach_joint_ids(G, scene.epsilon)
        q = np.repeat(np.flatnonzero(G.point_convex >= 0), G.n_edges)
        e = np.tile(np.arange(G.n_edges), len(q) // max(G.n_edges, 1))
        out = _edge_outside_cone(G, q, e)
        culled = np.flatnonzero(~out)
        assert 0.1 < len(culled) / len(q) < 0.9, (name, len(culled) / len(q))
        eps = scene.epsilon
        pick = rng.choice(culled, min(len(culled), 300), replace=False)
        k = 800
        qq, ee = np.repeat(q[pick], k), np.repeat(e[pick], k)
        s_ = rng.uniform(0, 1, len(qq))
        x = G.edge_a[ee] + s_[:, None] * (G.edge_b[ee] - G.edge_a[ee])
        jitter = lambda: rng.normal(size=(len(qq), 3)) * (0.5 * eps / np.sqrt(3))
        d = x + jitter() - (G.point_pos[qq] + jitter())
        d /= np.linalg.norm(d, axis=1)[:, None]
        assert not G.point_tangent(qq, d).any(), name


def _e4_lines_meet(G, e4, eps):
    """(N,) bool: a transversal of quadruple e4 that :func:`core.skeleton._solve_e4` solves for
    meets all four segments, by the test :func:`core.skeleton._solve_and_graze` applies first
    (within ε, more than ε inside each segment)."""
    from core.skeleton import _line_edge_closest, _solve_e4
    rows, o, d, _ = _solve_e4(G, e4)
    u = d / np.linalg.norm(d, axis=1)[:, None]
    o = o - (o * u).sum(1)[:, None] * u
    ok = np.ones(len(rows), bool)
    for k in range(4):
        t, sp, dist = _line_edge_closest(G, o, u, e4[rows, k])
        L = G.edge_len[e4[rows, k]]
        ok &= (dist <= eps) & (sp * L > eps) & ((1 - sp) * L > eps)
    out = np.zeros(len(e4), bool)
    out[rows[ok]] = True
    return out


@pytest.mark.parametrize("name", list(SCENES))
def test_e4_cull_before_solving_keeps_every_quadruple_whose_line_meets_its_segments(name):
    """_e4_may_meet (the closed-form transversals of a quadruple, through a(s) and d(t))
    drops a quadruple only where none of the lines the solver finds meets all four segments:
    over the pruned candidates and 40,000 quadruples of any four generator edges. On aligned
    scenes most quadruples hold parallel edges (a root at infinity, or a double one): in doubt,
    they are kept and solved."""
    from core.skeleton import _attach_joint_ids, _candidates_pruned, _e4_may_meet
    scene = SCENES[name]()
    eps = scene.epsilon
    G = build_generators(scene, eps)
    _attach_joint_ids(G, eps)
    E, Qg = np.flatnonzero(G.edge_generator), np.flatnonzero(G.point_generator)
    rng = np.random.default_rng(3)
    anyq = E[np.argsort(rng.random((40_000, len(E))), 1)[:, :4]]     # four distinct edges
    n_meet = 0
    for q in (_candidates_pruned(G, E, Qg)[0], anyq):
        meet = _e4_lines_meet(G, q, eps)
        assert not (meet & ~_e4_may_meet(G, q, 2 * eps)).any()
        n_meet += meet.sum()
    assert n_meet > 20


def test_e4_cull_before_solving_drops_nearly_every_quadruple_that_has_no_line():
    """In general position (tilted boxes) the cull is nearly exact: of the pruned candidates
    whose lines all miss a segment, it keeps under 1 % (0.41 %), and none that has one."""
    from core.skeleton import _attach_joint_ids, _candidates_pruned, _e4_may_meet
    scene = tilted_boxes(20, 5)
    G = build_generators(scene, scene.epsilon)
    _attach_joint_ids(G, scene.epsilon)
    q = _candidates_pruned(G, np.flatnonzero(G.edge_generator), np.flatnonzero(G.point_generator))[0]
    meet, keep = _e4_lines_meet(G, q, scene.epsilon), _e4_may_meet(G, q, 2 * scene.epsilon)
    assert meet.sum() > 1000 and not (meet & ~keep).any()
    assert (keep & ~meet).sum() < 0.01 * (~meet).sum()


def _near_tangent_quadruples(rng, n_scenes):
    """Quadruples close to tangency, where the solver's roots are least accurate: three
    rulings b, c, d of the hyperboloid x² + y² − z² = 1 and a segment a of a line tangent to
    it at (1, 0, 0), pushed off by δ from 1e-14 to 1e-8 (either way: two real transversals
    close together, or a complex pair the solver may take for a double root), all 24 orders,
    scaled by 1e-2 to 1e3 and moved as far as 100 sizes from the origin. Yields (G, eps)."""
    from types import SimpleNamespace

    def ruling(th):
        p, d = np.array([np.cos(th), np.sin(th), 0.0]), np.array([-np.sin(th), np.cos(th), 1.0])
        # where it meets the other family's ruling through (1, 0, 0)
        x = np.linalg.lstsq(np.stack([[0.0, -1.0, 1.0], -d], 1), p - [1.0, 0, 0], rcond=None)[0]
        return p + x[1] * d, d / np.linalg.norm(d)

    made = 0
    while made < n_scenes:
        segs = []
        for th in rng.uniform(0.3, 2 * np.pi - 0.3, 3):
            x, d = ruling(th)
            segs.append((x - rng.uniform(0.05, 1) * d, x + rng.uniform(0.05, 1) * d))
        ang = rng.uniform(-0.8, 0.8)
        if abs(abs(np.sin(ang)) - abs(np.cos(ang))) < 0.05:     # (not along a ruling)
            continue
        da = np.array([0.0, np.cos(ang), np.sin(ang)])
        scale = 10 ** rng.uniform(-2, 3)
        off = rng.normal(size=3) * 10 ** rng.uniform(-1, 2) * scale
        made += 1
        for delta in 10.0 ** np.arange(-14, -7.9, 0.5):
            for sg in (1, -1):
                a0 = np.array([1 + sg * delta, 0, 0]) - rng.uniform(0.05, 1) * da
                A = np.array([a0] + [x[0] for x in segs]) * scale + off
                B = np.array([a0 + rng.uniform(1, 2) * da] + [x[1] for x in segs]) * scale + off
                yield SimpleNamespace(edge_a=A, edge_b=B, edge_len=np.linalg.norm(B - A, axis=1)), 3e-6 * scale


def test_e4_cull_before_solving_keeps_the_quadruples_near_tangency():
    """Near tangency (_near_tangent_quadruples) the solver's lines pass the meet test on
    some of the quadruples, in both of its cases (two close roots, and a complex pair taken
    for a double root): the cull keeps every one of them."""
    from itertools import permutations
    from core.skeleton import _e4_may_meet
    q = np.array(list(permutations(range(4))))
    n_meet = 0
    for G, eps in _near_tangent_quadruples(np.random.default_rng(0), 40):
        meet = _e4_lines_meet(G, q, eps)
        assert not (meet & ~_e4_may_meet(G, q, 2 * eps)).any()
        n_meet += meet.sum()
    assert n_meet > 1000


def test_e4_cull_before_solving_at_the_ends_of_the_segments():
    """Four short segments on a common transversal (the other transversal misses them), one
    of them moved along itself so that the transversal crosses it f ε inside its end (f > 0)
    or passes |f| ε from its end (f < 0): the cull keeps every quadruple whose line the meet
    test keeps (f > 1), keeps the near misses within 2ε (its margin for the solvers'
    rounding) and drops those farther out."""
    from types import SimpleNamespace
    from core.skeleton import _e4_may_meet
    rng = np.random.default_rng(8)
    eps = 1e-4
    f = np.array([-4.0, -2.5, -1.9, -1.0, -0.5, 0.5, 0.99, 1.01, 1.5, 3.0, 10.0])
    A, B, F = [], [], []
    while len(F) < 60 * 4 * len(f):
        x0, v = rng.normal(size=3), rng.normal(size=3)
        v /= np.linalg.norm(v)
        w = rng.normal(size=(4, 3))
        w /= np.linalg.norm(w, axis=1)[:, None]
        sin = np.linalg.norm(np.cross(w, v), axis=1)
        if sin.min() < 0.3:
            continue
        x = x0 + np.array([0.0, 0.7, 1.3, 2.0])[:, None] * v
        for k in range(4):
            for fk in f:
                a, b = x - 0.04 * w, x + 0.06 * w       # short: the other transversal
                # inside: f ε along the segment; outside: the end |f| ε from the line
                a[k] = x[k] - fk * eps * (1.0 if fk > 0 else 1.0 / sin[k]) * w[k]
                b[k] = a[k] + 0.1 * w[k]
                A.append(a), B.append(b), F.append(fk)
    A, B, F = np.concatenate(A), np.concatenate(B), np.array(F)
    G = SimpleNamespace(edge_a=A, edge_b=B, edge_len=np.linalg.norm(B - A, axis=1))
    q = np.arange(len(A)).reshape(-1, 4)
    keep, meet = _e4_may_meet(G, q, 2 * eps), _e4_lines_meet(G, q, eps)
    assert meet[F > 1].all() and not meet[F < 1].any()
    assert keep[F > -2].all() and not keep[F < -2].any()


def test_face_culls_keep_every_row_the_hull_test_keeps():
    """Segments and points by about 2ε beyond a face of a pair's tetrahedron, and members of
    flat hulls, are culled only where the hull test rejects them."""
    from core.skeleton import _meets_hull, _tetra_planes, _within_faces
    rng = np.random.default_rng(7)
    eps = 1e-3
    A = rng.normal(size=(40, 3))
    B = A + rng.normal(scale=0.8, size=(40, 3))
    B[30:] = A[30:] + 0.6 * (B[20:30] - A[20:30])              # parallel to their partners
    ga, gb = np.r_[0:10, 20:30], np.r_[10:20, 30:40]           # pairs: 10 solid, 10 flat
    N, _, solid = _tetra_planes(_segments(A, B, eps), ga, gb)
    assert solid[:10].all() and not solid[10:].any()
    # on each face, pairs of points 2ε ± a little beyond it
    tet = np.stack([A[ga], B[ga], A[gb], B[gb]], 1)
    near = []
    for k in range(4):
        w = rng.dirichlet(np.ones(3), (len(ga), 2))
        x = np.einsum("bsv,bvc->bsc", w, tet[:, [v for v in range(4) if v != k]])
        off = rng.choice([1.9, 1.99, 2.0, 2.01, 2.1, 3.0], (len(ga), 2)) * eps
        near.append(x + off[:, :, None] * N[:, k, None])
    near = np.concatenate(near)
    pts = np.r_[near[:, 0], rng.normal(size=(100, 3))]
    seg_a, seg_b = np.r_[A, near[:, 0], pts], np.r_[B, near[:, 1], pts]
    G = _segments(seg_a, seg_b, eps)
    planes = _tetra_planes(G, ga, gb)
    for gm, segments in ((40 + np.arange(len(near)), True), (40 + len(near) + np.arange(len(pts)), False)):
        rows, col = (x.ravel() for x in np.meshgrid(np.arange(len(ga)), np.arange(len(gm)), indexing="ij"))
        keep = np.flatnonzero(_meets_hull(G, ga[rows], gb[rows], gm[col], planes=planes, rows=rows))
        x0, x1 = seg_a[gm[col]].T.copy(), seg_b[gm[col]].T.copy()
        pos = _within_faces(planes, rows, x0, x1 if segments else None, 2 * eps + 1e-10 * np.abs(seg_a).max())
        assert np.all(np.diff(pos) > 0) and set(keep.tolist()) <= set(pos.tolist())
        assert len(pos) < len(rows) and np.isin(np.flatnonzero(~solid[rows]), pos).all()


def test_pick_blockers_takes_the_face_most_against_the_walk():
    """The blocker a segment gets at a non-grazed feature (edges and points alike) is, of the
    feature's faces, the one whose normal is most against the walk, the first listed on a tie
    (walks along a face normal tie the faces square to it): against a loop over the features."""
    from core.skeleton import _pick_blockers

    scene = boxes_in_room(2)
    G = build_generators(scene)
    E = G.n_edges
    rng = np.random.default_rng(5)
    gid = rng.integers(0, E + G.n_points, size=400)
    d = rng.normal(size=(400, 3))
    d[:50] = scene.face_normals[G.edge_faces[0][0]]     # exact ties between parallel faces
    ref = []
    for g, w in zip(gid, d):
        fs = np.asarray(G.edge_faces[g] if g < E else G.point_faces[g - E], np.int64)
        nd = (scene.face_normals[fs] * w).sum(1)
        ref.append(int(fs[np.argmin(nd)]) if len(fs) else -1)
    assert np.array_equal(_pick_blockers(G, gid, d, scene), ref)
    assert np.array_equal(_pick_blockers(G, gid[:0], d[:0], scene), np.zeros(0))


@pytest.mark.parametrize("name", ["cornell", "boxes-5", "mixed-30"])
def test_feature_touches_are_every_feature_within_eps(name):
    """The features _touches finds (culled by group spheres, then each edge's side product
    with the line and each vertex's sphere) are
    exactly those the exact test keeps over every (line, feature) pair: lines through pairs of
    vertices (along the Cornell box's edges), through points on edges within 1.5 ε, and nearly
    parallel to an edge (1e-12 to 1e-3 rad) within 1.5 ε of it; with and without a range along
    the line, and with the lines' points far along them."""
    from core.skeleton import _attach_joint_ids, _touches

    scene = SCENES[name]()
    eps = scene.epsilon
    G = build_generators(scene, eps)
    _attach_joint_ids(G, eps)
    E, V = G.n_edges, scene.vertices
    rng = np.random.default_rng(11)
    i, j = rng.integers(0, len(V), (2, 1500))
    far = np.linalg.norm(V[i] - V[j], axis=1) > 1e-9 * scene.size     # (walls share positions)
    i, j = i[far], j[far]
    o1, u1 = V[i], V[j] - V[i]
    e = rng.integers(0, E, 1500)
    x = G.edge_a[e] + rng.uniform(0.1, 0.9, (1500, 1)) * (G.edge_b[e] - G.edge_a[e])
    w = (G.edge_b[e] - G.edge_a[e]) / G.edge_len[e][:, None]
    side = np.cross(w, rng.normal(size=(1500, 3)))
    side /= np.linalg.norm(side, axis=1)[:, None]
    x_off = x + rng.uniform(0, 1.5, (1500, 1)) * eps * side
    u2 = rng.normal(size=(1500, 3))
    ang = 10.0 ** rng.uniform(-12, -3, (1500, 1))
    u3 = w + ang * np.cross(w, side)
    o = np.concatenate([o1, x_off, x_off])
    u = np.concatenate([u1, u2, u3])
    u /= np.linalg.norm(u, axis=1)[:, None]
    o = o - (o * u).sum(1)[:, None] * u

    def exact(o):
        """(line, feature, t) of the exact test over every (line, feature) pair."""
        li, fi = np.divmod(np.arange(len(o) * E), E)
        t, sp, dist = _line_segment_closest(o[li], u[li], G.edge_a[fi], G.edge_b[fi])
        L = G.edge_len[fi]
        ok = (sp * L > eps) & ((1 - sp) * L > eps) & (dist <= eps)
        ref = [(li[ok], fi[ok], t[ok])]
        lp, qp = np.divmod(np.arange(len(o) * G.n_points), G.n_points)
        wq = G.point_pos[qp] - o[lp]
        tq = (wq * u[lp]).sum(1)
        ok = np.linalg.norm(wq - tq[:, None] * u[lp], axis=1) <= eps
        ref.append((lp[ok], qp[ok] + E, tq[ok]))
        return (np.concatenate(x) for x in zip(*ref))

    RL, RJ, RT = exact(o)
    lo = rng.uniform(-1, 0, len(o)) * scene.size
    hi = lo + rng.uniform(0, 2, len(o)) * scene.size
    for rng_ in (None, (lo, hi)):
        got = _touches(G, o, u, eps, t_range=rng_)
        keep = np.ones(len(RL), bool) if rng_ is None else (RT >= lo[RL]) & (RT <= hi[RL])
        assert set(zip(got[0].tolist(), got[1].tolist())) == set(zip(RL[keep].tolist(), RJ[keep].tolist()))
    assert len(got[0]) > 500
    # the lines given by a point 3e4 scene sizes along them (a skeleton's own lines, whose
    # points are the closest to the origin, when the scene lies far from it): the candidates'
    # squared distances then cancel terms of (3e4 size)², and a float64 filter with no slack
    # for that lost a fifth of such touches on the moved Cornell box
    o_far = o + 3e4 * scene.size * u
    FL, FJ, _ = exact(o_far)
    got = _touches(G, o_far, u, eps)
    assert set(zip(got[0].tolist(), got[1].tolist())) == set(zip(FL.tolist(), FJ.tolist()))
    assert len(FL) > 0.5 * len(RL)
