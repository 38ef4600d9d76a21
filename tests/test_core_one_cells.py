"""The skeleton's 1-cells (VE, EEE): a graph whose every 1-cell ends on two 0-cells that list it
back, whose lines are free and grazing (checked by embree and exact inside tests), and whose
EEE orientation is constant along each cell."""
import numpy as np
import pytest

from core.generators import build_generators
from core.one_cells import EEE, VE, _cubic_roots_between, contact_params, family_lines
from core.errors import VisibilityError
from core.skeleton import KINDS, _line_segment_closest
from test_core_skeleton import SCENES, inside_boxes

NAMES = ["triangles-10", "boxes-5", "l-block", "boxes-in-room", "cornell"]


@pytest.fixture(scope="module")
def built():
    from core.skeleton import build_skeleton
    out = {}
    for name in NAMES:
        scene = SCENES[name]()
        out[name] = (scene, build_skeleton(scene), build_generators(scene))
    return out


@pytest.mark.parametrize("name", NAMES)
def test_every_one_cell_ends_on_two_zero_cells_that_list_it_back(built, name):
    scene, sk, G = built[name]
    assert sk.n_one_cells > 0
    assert np.all((sk.one_ends >= 0) & (sk.one_ends < sk.n_zero_cells))
    for c in range(sk.n_one_cells):
        for i in sk.one_ends[c]:
            assert c in sk.one_cells_of(i)
    # and the 0-cell's line is the family's line at that end of the cell
    for c in range(sk.n_one_cells):
        o, u = sk.one_cell_lines(c, sk.one_s[c])
        for k, i in enumerate(sk.one_ends[c]):
            assert abs(abs(u[k] @ sk.line_dir[i]) - 1) < 1e-9
            w = o[k] - sk.line_point[i]
            assert np.linalg.norm(w - (w @ sk.line_dir[i]) * sk.line_dir[i]) < 1e-7 * scene.size


@pytest.mark.parametrize("name", NAMES)
def test_every_grazing_zero_cell_has_its_one_cells(built, name):
    """Each non-degenerate E4 has an EEE 1-cell for each of its four edge triples; every VEE
    and VV has at least one 1-cell."""
    _, sk, _ = built[name]
    for i in np.flatnonzero((sk.kind < 3) & ~sk.degenerate):
        cells = sk.one_cells_of(i)
        assert len(cells), (i, KINDS[sk.kind[i]])
        if sk.kind[i] == 0:
            g = sorted(int(x) for x in sk.generators[i])
            triples = {tuple(sorted(sk.one_support[c])) for c in cells if sk.one_kind[c] == EEE}
            for k in range(4):
                assert tuple(g[:k] + g[k + 1:]) in triples


def cell_samples(sk, G, n_per=3, seed=0):
    """Lines at random parameters inside every 1-cell, with the contacts of their support."""
    rng = np.random.default_rng(seed)
    E = G.n_edges
    out = []
    for c in range(sk.n_one_cells):
        s0, s1 = sk.one_s[c]
        ss = s0 + (s1 - s0) * rng.uniform(0.05, 0.95, n_per)
        o, u = sk.one_cell_lines(c, ss)
        sup = sk.one_support[c][: 2 if sk.one_kind[c] == VE else 3]
        for k in range(n_per):
            ts, ds = [], []
            for g in sup:
                if g < E:
                    t, s, d = _line_segment_closest(o[k], u[k], G.edge_a[g], G.edge_b[g])
                    assert 0 < s < 1
                else:
                    w = G.point_pos[g - E] - o[k]
                    t = w @ u[k]
                    d = np.linalg.norm(w - t * u[k])
                ts.append(float(t))
                ds.append(float(d))
            out.append((c, o[k], u[k], sorted(ts), max(ds)))
    return out


@pytest.mark.parametrize("name", NAMES)
def test_lines_inside_one_cells_are_free_and_touch_their_support(built, name):
    scene, sk, G = built[name]
    h = 1e-4 * scene.size
    O, D, TM = [], [], []
    for c, o, u, ts, dmax in cell_samples(sk, G):
        assert dmax < 1e-9 * scene.size
        for a, b in zip(ts[:-1], ts[1:]):
            if b - a > 2 * h:
                O.append(o + (a + h) * u), D.append(u), TM.append(b - a - 2 * h)
    oracle = scene.ray_oracle()
    tri, t = oracle.first_hit(np.array(O), np.array(D))
    assert not np.any((tri >= 0) & (t < np.array(TM)))


def test_lines_inside_one_cells_do_not_enter_the_boxes(built):
    scene, sk, G = built["boxes-5"]
    pts = [o + (t + e * scene.size) * u for _, o, u, ts, _ in cell_samples(sk, G) for t in ts
           for e in (-1e-3, 1e-3)]
    assert len(pts) > 1000
    assert not inside_boxes(scene, np.array(pts), 5).any()


@pytest.mark.parametrize("name", NAMES)
def test_eee_orientation_is_constant_along_each_cell(built, name):
    """sgn(de_i/de_1), from forward differences at the middle of the cell, holds between any
    two lines of the cell (0 where the contact on e_i does not move: the family turns about a
    point of e_i)."""
    _, sk, G = built[name]
    rng = np.random.default_rng(1)
    cells = np.flatnonzero(sk.one_kind == EEE)
    assert name == "cornell" or len(cells) > 10
    for c in cells:
        s0, s1 = sk.one_s[c]
        a, b = np.sort(s0 + (s1 - s0) * rng.uniform(0.02, 0.98, 2))
        sup = np.repeat(sk.one_support[c][None], 2, 0)
        o, u, _ = family_lines(G, EEE, sup, np.array([a, b]))
        t = contact_params(G, sup, o, u, EEE)
        d = t[1] - t[0]
        assert abs(d[0]) > 1e-10
        for k in (1, 2):
            assert (np.sign(d[k] / d[0]) if abs(d[k]) > 1e-10 else 0) == sk.one_orientation[c, k - 1]


def test_boundary_zero_cells_say_why_a_one_cell_ends(built):
    """Cornell: the blocks stand on the floor, so families along their vertical edges run into
    the floor at bottom vertices that are not generators (END), and lines turn into the
    blocks' face planes (FACE); nothing interpenetrates (no CROSS)."""
    _, sk, _ = built["cornell"]
    c = sk.counts()
    assert c["END"] > 0 and c["FACE"] > 0 and c["CROSS"] == 0
    # interpenetrating random boxes do give CROSS cells: a contact sliding through a face
    _, sk, _ = built["boxes-5"]
    assert sk.counts()["CROSS"] > 0


@pytest.mark.parametrize("name", NAMES)
def test_families_ending_on_one_line_end_on_one_boundary_zero_cell(built, name):
    """Two families that end on one line (EEE (a, b, c) and (a, b', c), b and b' edges of one
    face, both turning into its plane on the line through a and c's piercing points) end on
    one boundary 0-cell: no two FACE, END, CROSS or NEAR 0-cells lie on one line (1e-9 of the
    scene's size) sharing more than 4 ε of their segments, over every pair; where some were
    joined, the 0-cell is the end of 1-cells of more than one family."""
    scene, sk, _ = built[name]
    boundary = np.flatnonzero(np.isin(sk.kind, [KINDS.index(k) for k in ("FACE", "END", "CROSS", "NEAR")]))
    d, p = sk.line_dir[boundary], sk.line_point[boundary]
    for a in range(len(boundary)):
        same = np.abs(np.abs(d[a + 1:] @ d[a]) - 1) <= 1e-12
        w = p[a + 1:] - p[a]
        off = np.linalg.norm(w - (w @ d[a])[:, None] * d[a], axis=1)
        for b in np.flatnonzero(same & (off <= 1e-9 * scene.size)) + a + 1:
            ta = np.sort((sk.segment[boundary[a]] - p[a]) @ d[a])
            tb = np.sort((sk.segment[boundary[b]] - p[a]) @ d[a])
            assert min(ta[1], tb[1]) - max(ta[0], tb[0]) <= 4 * scene.epsilon, (boundary[a], boundary[b])
    joined = sk.report["boundary_cells_joined"]
    shared = [z for z in boundary if len({tuple(sk.one_support[c]) for c in sk.one_cells_of(z)}) > 1]
    assert joined > 0 and len(shared) > 0
    # its generators are those of every family ending there, each once
    for z in shared:
        g = sk.generators[z].tolist()
        for c in sk.one_cells_of(z):
            assert set(sk.one_support[c][sk.one_support[c] >= 0].tolist()) <= set(g)
        assert len(set(g)) == len(g)


def kind_samples(sk, G, kind, n_per, seed):
    """Lines at random parameters inside every 1-cell of ``kind``: (cell, s, o, u)."""
    rng = np.random.default_rng(seed)
    c = np.repeat(np.flatnonzero(sk.one_kind == kind), n_per)
    s0, s1 = sk.one_s[c, 0], sk.one_s[c, 1]
    s = s0 + (s1 - s0) * rng.uniform(0.02, 0.98, len(c))
    o, u, ok = family_lines(G, kind, sk.one_support[c], s)
    assert ok.all()
    return c, s, o, u


def ve_samples(sk, G, n_per=5, seed=2):
    """Lines at random parameters inside every VE 1-cell: (cell, q, u, contact point on e)."""
    c, s, o, u = kind_samples(sk, G, VE, n_per, seed)
    e = sk.one_support[c, 1]
    x = G.edge_a[e] + s[:, None] * (G.edge_b[e] - G.edge_a[e])
    return c, o, u, x


@pytest.mark.parametrize("name", NAMES)
def test_ve_cells_run_between_one_pair_of_blockers(built, name):
    """Embree rays along lines inside every VE 1-cell (5 per cell): beyond the edge and behind
    the vertex, the face first hit is the cell's down and up blocker, on every ray. Without
    the cuts at blocker changes (BLOCK 0-cells) this fails on four of the five scenes."""
    scene, sk, G = built[name]
    c, q, u, x = ve_samples(sk, G)
    oracle = scene.ray_oracle()
    h = 1e-4 * scene.size          # rays start off the edge and the vertex (embree is float32)
    for side, org, d in ((1, x + h * u, u), (0, q - h * u, -u)):
        tri, _ = oracle.first_hit(org, d)
        face = np.where(tri >= 0, oracle.tri_face[np.maximum(tri, 0)], -1)
        rec = sk.one_blockers[c, side]
        assert np.array_equal(face, rec), (name, side, int((face != rec).sum()), len(rec))


def eee_samples(sk, G, n_per=5, seed=3):
    """Lines at random parameters inside every EEE 1-cell: (cell, o, u, t of the first and the
    last contact along u)."""
    c, _, o, u = kind_samples(sk, G, EEE, n_per, seed)
    t = np.stack([_line_segment_closest(o, u, G.edge_a[e], G.edge_b[e])[0] for e in sk.one_support[c].T], 1)
    return c, o, u, t.min(1), t.max(1)


@pytest.mark.parametrize("name", NAMES)
def test_eee_cells_run_between_one_pair_of_blockers(built, name):
    """Embree rays along lines inside every EEE 1-cell (5 per cell): before the first contact
    and beyond the last, the face first hit is the cell's blocker on that side, on every ray.
    Without the cuts at blocker changes (BLOCK 0-cells on EEE cells) this fails on three of the
    five scenes."""
    scene, sk, G = built[name]
    c, o, u, t0, t1 = eee_samples(sk, G)
    oracle = scene.ray_oracle()
    h = 1e-4 * scene.size
    for side, org, d in ((1, o + (t1 + h)[:, None] * u, u), (0, o + (t0 - h)[:, None] * u, -u)):
        tri, _ = oracle.first_hit(org, d)
        face = np.where(tri >= 0, oracle.tri_face[np.maximum(tri, 0)], -1)
        rec = sk.one_blockers[c, side]
        assert np.array_equal(face, rec), (name, side, int((face != rec).sum()), len(rec))


@pytest.mark.parametrize("name", ["boxes-in-room", "cornell"])
def test_block_zero_cells_cut_where_the_blocker_changes(built, name):
    """Every BLOCK 0-cell ends two 1-cells of one family (VE or EEE) that meet there, with a
    different blocker pair on each side; the subdivided walls of a room give such cuts on both
    kinds."""
    _, sk, _ = built[name]
    block = np.flatnonzero(sk.kind == KINDS.index("BLOCK"))
    assert len(block) > 0
    kinds = set()
    for i in block:
        cells = sk.one_cells_of(i)
        assert len(cells) == 2 and sk.one_kind[cells[0]] == sk.one_kind[cells[1]]
        kinds.add(int(sk.one_kind[cells[0]]))
        assert (sk.one_support[cells[0]] == sk.one_support[cells[1]]).all()
        assert (sk.one_blockers[cells[0]] != sk.one_blockers[cells[1]]).any()
    assert kinds == {VE, EEE}


def test_ve_half_cells_and_their_opposites(built, tmp_path):
    """(upface, v, e, downface, start, end) and ve.opp (§4.1, eqs. 2-3) from the stored VE
    1-cells: e's face (the downface) faces v, start->end runs along e over the cell, the
    opposite swaps them onto e.opp and takes the blocker beyond e; the same after save/load."""
    from core.skeleton import VisibilitySkeleton
    scene, sk, G = built["boxes-5"]
    mesh = scene.mesh
    back = VisibilitySkeleton.load(sk.save(tmp_path / "s.npz"))
    for c in np.flatnonzero(sk.one_kind == VE)[::7]:
        ve, op = sk.ve_half_cell(scene, c), sk.ve_half_cell(scene, c, opp=True)
        assert np.allclose(ve.v, G.point_pos[sk.one_support[c, 0] - G.n_edges])
        assert ve.downface == mesh.left[ve.e]
        f = ve.downface
        assert scene.face_normals[f] @ ve.v - scene.face_offsets[f] > 0
        a, b = scene.vertices[mesh.start[ve.e]], scene.vertices[mesh.end[ve.e]]
        assert (ve.end - ve.start) @ (b - a) > 0
        assert op.e == mesh.opp[ve.e] and op.upface == ve.upface == sk.one_blockers[c, 0]
        assert op.downface == sk.one_blockers[c, 1]
        assert np.allclose(op.start, ve.end) and np.allclose(op.end, ve.start)
        # start and end are the cell's ends on e
        e = sk.one_support[c, 1]
        ends = G.edge_a[e] + sk.one_s[c][:, None] * (G.edge_b[e] - G.edge_a[e])
        assert np.allclose(sorted([tuple(ve.start), tuple(ve.end)]), sorted(map(tuple, ends)))
        lb = back.ve_half_cell(scene, c)
        assert lb.e == ve.e and np.allclose(lb.start, ve.start) and lb.upface == ve.upface
    with pytest.raises(VisibilityError, match="not a VE cell"):
        sk.ve_half_cell(scene, int(np.flatnonzero(sk.one_kind == EEE)[0]))


def test_cubic_roots_between_finds_every_root_row_by_row():
    """The EEE exits' cubic solver: on 20,000 random cubics with roots in (-1, 2), every root in
    (0, 1) is found within 1e-10 and nothing else is listed; a row solved alone gives the same
    bits as in the batch (a walk's result must not depend on the rows beside it)."""
    rng = np.random.default_rng(4)
    n = 20_000
    r = rng.uniform(-1, 2, (n, 3))
    k = rng.normal(size=n)
    c = np.stack([-k * r.prod(1), k * (r[:, 0] * r[:, 1] + r[:, 0] * r[:, 2] + r[:, 1] * r[:, 2]),
                  -k * r.sum(1), k], 1)
    lo, hi = np.zeros(n), np.ones(n)
    rows, s = _cubic_roots_between(c, lo, hi)
    inside = (r > 0) & (r < 1)
    assert np.array_equal(np.bincount(rows, minlength=n), inside.sum(1))
    err = np.abs(s[:, None] - r[rows]).min(1)
    assert err.max() < 1e-10
    for i in range(0, n, 997):
        ri, si = _cubic_roots_between(c[i:i + 1], lo[i:i + 1], hi[i:i + 1])
        assert np.array_equal(si, s[rows == i])
    # a polynomial that vanishes identically, and one with no root inside, list none
    rows, _ = _cubic_roots_between(np.array([[0.0, 0, 0, 0], [1.0, 0, 1, 0]]), np.zeros(2), np.ones(2))
    assert len(rows) == 0
    # one more knot inside (the two ways from a cell's middle, in one pass): the roots on each
    # side are those of that side alone, bit for bit; one outside changes nothing
    mid = rng.uniform(-0.2, 1.2, n)
    rows, s = _cubic_roots_between(c, lo, hi, split=mid)
    inner = (mid > 0) & (mid < 1)
    by = np.lexsort((s, rows))
    rows, s = rows[by], s[by]
    parts = []
    for a_, b_ in ((lo, np.where(inner, mid, hi)), (np.where(inner, mid, hi), hi)):
        ro, so = _cubic_roots_between(c, a_, b_)
        keep = (a_ < b_)[ro]
        parts.append((ro[keep], so[keep]))
    ro, so = (np.concatenate(x) for x in zip(*parts))
    by = np.lexsort((so, ro))
    assert np.array_equal(rows, ro[by]) and np.array_equal(s, so[by])


@pytest.fixture(scope="module")
def interpenetrating():
    """20 random boxes at the benchmark's density (bench_skeleton.random_boxes(20)): boxes
    pierce each other, so edges end inside faces and faces cross at their contacts."""
    from core.skeleton import build_skeleton
    from scenes import random_boxes
    scene = random_boxes(20)
    return scene, build_skeleton(scene), build_generators(scene)


@pytest.mark.parametrize("kind", [VE, EEE])
def test_face_exits_both_ways_in_one_pass_are_each_way_alone(interpenetrating, kind):
    """The blocker walks find the first face exit both ways from each cell's middle in one pass
    (s_to a pair of limits): from the middle of every VE and EEE cell of 20 interpenetrating
    boxes to both ends of its family, at both ends of the line, the pair is bit for bit the two
    passes of one limit each."""
    from core.one_cells import _face_contacts, _face_exits_of, _walk_polygons
    scene, sk, G = interpenetrating
    loops = _walk_polygons(scene)
    contacts = _face_contacts(scene, 10 * scene.epsilon, loops)
    first_piece = np.full(scene.n_faces, -1, np.int64)
    first_piece[scene.piece_face[::-1]] = np.arange(len(scene.piece_face))[::-1]
    cells = np.flatnonzero(sk.one_kind == kind)
    mid = sk.one_s[cells].mean(1)
    s0, s1 = np.zeros(len(cells)), np.ones(len(cells))
    found = 0
    for side in (0, 1):
        r = np.flatnonzero(sk.one_blockers[cells, side] >= 0)
        args = (kind, G, scene, loops, contacts, sk.one_support[cells[r]],
                first_piece[sk.one_blockers[cells[r], side]], side, mid[r])
        both = _face_exits_of(*args, (s0[r], s1[r]), scene.epsilon)
        for k, lim in enumerate((s0[r], s1[r])):
            alone = _face_exits_of(*args, lim, scene.epsilon)
            assert np.array_equal(both[k], alone, equal_nan=True)
            found += int(np.isfinite(alone).sum())
    assert found > 100, found


def skeleton_rays(sk, G):
    """The rays of :func:`brute_force_disagreements`: from the outer contacts of every 0-cell
    and of lines inside every 1-cell, and along the spans between contacts. Returns origins,
    directions, the blocker each must meet first (-2: a span, free), the span's length (inf
    for a blocker ray) and the kind (0: 0-cells, 1: 1-cells' blockers, 2: 1-cells' spans)."""
    from test_core_skeleton import generator_params
    O, D, want, span = [], [], [], []
    for i in np.flatnonzero(sk.kind < 3):
        o, u = sk.line_point[i], sk.line_dir[i]
        ts = sorted(t for t, _, _ in generator_params(G, sk, i))
        O += [o + ts[-1] * u, o + ts[0] * u]
        D += [u, -u]
        want += [sk.blockers[i, 1], sk.blockers[i, 0]]
        span += [np.inf, np.inf]
        for a, b in zip(ts[:-1], ts[1:]):
            O.append(o + a * u), D.append(u), want.append(-2), span.append(b - a)
    c, q, u, x = ve_samples(sk, G)
    rays = [(1, x, u, c), (0, q, -u, c)]
    c, o, u, t0, t1 = eee_samples(sk, G)
    rays += [(1, o + t1[:, None] * u, u, c), (0, o + t0[:, None] * u, -u, c)]
    n0 = len(O)
    for side, org, d, c in rays:
        O += list(org)
        D += list(d)
        want += list(sk.one_blockers[c, side])
        span += [np.inf] * len(c)
    n1 = len(O)
    for _, o, u, ts, _ in cell_samples(sk, G):
        for a, b in zip(ts[:-1], ts[1:]):
            O.append(o + a * u), D.append(u), want.append(-2), span.append(b - a)
    O, D, want, span = np.array(O), np.array(D), np.array(want), np.array(span)
    return O, D, want, span, np.repeat([0, 1, 2], [n0, n1 - n0, len(O) - n1])


def brute_force_disagreements(scene, sk, G):
    """Rays from the outer contacts of every 0-cell and of lines inside every 1-cell (5 per
    cell), and along the spans between the contacts of each 0-cell and of lines inside every
    1-cell (3 per cell), cast by float64 brute force (:func:`oracles.brute_first_hit`): (rays
    cast per kind: 0-cells, 1-cells' blockers, 1-cells' spans; disagreeing rays; which of
    those ε explains; the kind of each). A disagreement is explained where the ray passes within 2 ε of an edge before
    the exact hit (the ε-thickened model touches that edge, and ends the segment there or
    lets it pass a face's rim, where the exact geometry does not), or where a face is crossed
    within 2 steps of the contact (the exact hit, or the recorded blocker, which the caster
    starting a step out does not see: the construction resolves the crossings at a contact,
    its CROSS 0-cells, to within a step); a span's far contact likewise (a line within ε of
    that edge at a shallow angle to its face crosses the face a few ε before it: on Suzanne
    3 to 16 ε before, along one EEE cell)."""
    from oracles import brute_first_hit, face_crossing, nearest_edge_distance
    eps = scene.epsilon
    # a line passes within ε of its contacts, not through them: a face of a contact's own
    # generator can be crossed a little before or after it. Within 10 ε (the construction's
    # step) a crossing is the contact itself
    tiny = 10 * eps
    O, D, want, span, kind = skeleton_rays(sk, G)
    face, t = brute_first_hit(scene, O, D, np.full(len(O), tiny))
    free = want == -2
    bad = np.flatnonzero(np.where(free, t < span - tiny, face != want))
    # (the edges of the contact itself left out: at a shallow angle they stay near the ray)
    near = nearest_edge_distance(scene, O[bad], D[bad], np.full(len(bad), tiny),
                                 np.minimum(t[bad], span[bad]) + tiny, skip_within=2 * eps)
    t_rec, inside_rec = face_crossing(scene, want[bad], O[bad], D[bad])
    close = (t[bad] <= 2 * tiny) | ((t_rec > 0) & (t_rec <= 2 * tiny) & (inside_rec >= -2 * eps))
    with np.errstate(invalid="ignore"):                  # (a blocker ray's span is inf)
        close |= free[bad] & (span[bad] - t[bad] <= 2 * tiny)
    return np.bincount(kind, minlength=3), bad, (near <= 2 * eps) | close, kind[bad]


def test_blockers_agree_with_brute_force_float64_ray_casting(interpenetrating):
    """Where embree's float32 cannot decide (lines nearly in a face's plane, faces crossing a
    few 1e-4 from a contact: the embree tests above mis-hit there on these scenes), a float64
    ray caster over every face can: the first face hit each way from the contacts is the
    recorded blocker, and a 0-cell's spans are free, except where ε explains the difference
    (:func:`brute_force_disagreements`); so are the 1-cells' spans between their contacts.
    Every disagreement must be explained (at 120 polygons 13 rays of 311,338 differ; at 240,
    103 of 980,911 blockers)."""
    n, bad, explained, _ = brute_force_disagreements(*interpenetrating)
    print(f"rays disagreeing with float64 ray casting: {len(bad)} of {n.sum()} {n}")
    assert n[0] > 20_000 and n[1] > 200_000 and n[2] > 50_000
    assert len(bad) <= 1e-3 * n.sum()
    assert explained.all()


def test_non_planar_suzanne_against_brute_force_ray_casting():
    """Suzanne: most of its quads are not flat, and its head is open at the eyes. Every 0-cell
    ray and every span between the contacts of lines inside 1-cells agrees with float64 ray
    casting (or ε explains it), and all but 6 of 507,020 of the 1-cells' blocker rays (on 4
    EEE cells). This bounds the blockers at 2e-5. Where faces 142 and 143 share a triangle,
    the caster and the walks both take the face met from its front (2 0-cell rays and 94
    blocker rays disagreed while the walks took embree's first hit). There were 30 of 506,800 (on 16 cells)
    while the walks left out an exit at a cell's middle (the mirror-symmetric head puts
    middle lines through edges) and their probes went through the surface where it is
    crossed on an edge. With the creases inside its quads no generators they were 0.43 % off,
    and 0.75 % of the spans were blocked; before that 1.0 % while the back of an open surface
    counted as solid, and 0.68 % while the blocker walks followed a split face's mean plane
    instead of its pieces."""
    from core.skeleton import build_skeleton
    from scenes import suzanne
    scene = suzanne()
    sk = build_skeleton(scene)
    n, bad, explained, kind = brute_force_disagreements(scene, sk, sk._generators)
    un = np.bincount(kind[~explained], minlength=3)
    print(f"unexplained per kind (0-cells, 1-cell blockers, 1-cell spans): {un} of {n}")
    assert sk.report["nonplanar_faces_split"] == 454 and sk.report["crease_edges"] > 400
    assert n[0] > 30_000 and n[1] > 450_000 and n[2] > 180_000
    assert un[0] == 0 and un[2] == 0
    assert un[1] <= 2e-5 * n[1]


def test_where_two_faces_coincide_the_blocker_is_the_one_met_from_its_front():
    """Two non-planar quads that share one of their triangles in opposite orientations (as
    Suzanne's faces 142 and 143 do), with three boxes above and three below: a line that
    crosses the shared triangle meets both faces at one depth. Its blocker there is the one
    it meets from its front (face 0's copy faces up, face 1's down), as V_P's rule has it,
    not whichever the ray caster meets first: the walks took embree's, which named face 0 on
    550 of the 907 blocker rays from below (and cut 23 more 1-cells where it changed its
    mind). Every blocker ray of the 0-cells and 1-cells agrees with float64 ray casting under
    the same rule (:func:`oracles.brute_first_hit`), or ε explains it; so does every ray
    where the pieces only partly overlap (a patch inside a floor), whose sides inside the
    other face are where the face seen changes along a 1-cell."""
    import core
    from core.skeleton import build_skeleton
    from oracles import box, merge, ray_triangle_t
    quads = (np.array([[0, 0, 0], [4, 0, 0], [4, 4, 1.2], [0, 4, 0], [4, 4, -1.2]], float), [[0, 1, 2, 3], [0, 3, 4, 1]])
    V, F = merge(quads, box((1.2, 1.0, 1.0), (0.6, 0.5, 0.4), 0.3), box((0.6, 2.0, 1.8), (0.4, 0.4, 0.3), 0.7),
                 box((2.2, 0.6, 2.4), (0.5, 0.3, 0.3), 1.1), box((1.0, 1.6, -0.9), (0.5, 0.7, 0.4), -0.4),
                 box((2.0, 0.8, -1.7), (0.4, 0.5, 0.3), 0.5), box((0.7, 0.7, -2.3), (0.3, 0.4, 0.3), 0.9))
    scene = core.Scene.from_polygons(V, F)
    sk = build_skeleton(scene)
    n, bad, explained, kind = brute_force_disagreements(scene, sk, sk._generators)
    assert n[0] > 1000 and n[1] > 5000, n
    assert explained.all(), (len(bad), np.bincount(kind[~explained], minlength=3))
    # the blocker rays that end on a quad and cross the shared triangle (0, 1, 3), in z = 0,
    # 1e-3 inside it (not at a contact on its rim: 10 ε on, as the rays are cast): from above
    # they name face 0, whose copy faces up, from below face 1
    O, D, want, _, kind = skeleton_rays(sk, sk._generators)
    t = ray_triangle_t(O, D, V[[0, 1, 3]])
    x = O + np.where(np.isfinite(t), t, 0)[:, None] * D
    into = np.isin(want, [0, 1]) & (t > 10 * scene.epsilon) & (np.minimum(x[:, :2].min(1), 4 - x[:, :2].sum(1)) > 1e-3)
    down = D[:, 2] < 0
    assert np.all(want[into & down] == 0) and np.all(want[into & ~down] == 1)
    assert (into & down).sum() > 200 and (into & ~down).sum() > 200, ((into & down).sum(), (into & ~down).sum())
    # a patch facing down inside a floor facing up, over five boxes: the patch's sides lie
    # inside the floor, no edge of it, so an end running on the floor from below enters the
    # patch (which it meets from its front) where the floor has no exit; the patch's sides are
    # exits too. Without them 34 blocker rays into the patch from below named the floor
    floor = (np.array([[0, 0, 0], [4, 0, 0], [4, 4, 0], [0, 4, 0]], float), [[0, 1, 2, 3]])
    patch = (np.array([[0.7, 0.9, 0], [3.1, 0.9, 0], [3.1, 3.3, 0], [0.7, 3.3, 0]], float), [[0, 3, 2, 1]])
    V, F = merge(floor, patch, box((1.0, 1.2, -1.0), (0.5, 0.4, 0.4), 0.3), box((2.8, 2.6, -1.6), (0.4, 0.5, 0.3), 0.6),
                 box((2.9, 1.0, -0.8), (0.3, 0.3, 0.3), 1.0), box((1.6, 2.8, -0.5), (0.3, 0.4, 0.2), 0.2),
                 box((2.0, 2.0, -2.2), (0.6, 0.4, 0.3), 0.9))
    scene = core.Scene.from_polygons(V, F)
    sk = build_skeleton(scene)
    n, bad, explained, kind = brute_force_disagreements(scene, sk, sk._generators)
    assert n[1] > 10_000 and explained.all(), (len(bad), np.bincount(kind[~explained], minlength=3))
    O, D, want, _, kind = skeleton_rays(sk, sk._generators)
    t = -O[:, 2] / np.where(D[:, 2] != 0, D[:, 2], np.nan)
    x = O + np.where(np.isfinite(t), t, 0)[:, None] * D
    inside = (t > 10 * scene.epsilon) & np.all((x[:, :2] > [0.701, 0.901]) & (x[:, :2] < [3.099, 3.299]), 1)
    up = (kind == 1) & inside & (D[:, 2] > 0) & np.isin(want, [0, 1])
    assert up.sum() > 500 and np.all(want[up] == 1), (up.sum(), np.bincount(want[up]))


def _tent(split=False):
    """A quad folded along its diagonal 1-3 into a ridge (not planar), over a floor, between two
    boxes; ``split``: the quad given as its two triangles instead (the faces the skeleton of the
    quad is built on, in the same order)."""
    import core
    from oracles import box, merge
    V = np.array([[0, 0, 0], [2, 0, 0.6], [2, 2, 0], [0, 2, 0.6]], float)
    tent = (V, [[3, 0, 1], [1, 2, 3]] if split else [[0, 1, 2, 3]])
    floor = (np.array([[-3, -3, -0.5], [5, -3, -0.5], [5, 5, -0.5], [-3, 5, -0.5]], float), [[0, 1, 2, 3]])
    parts = [tent, floor, box((2.6, 0.4, 0.2), (0.5, 1.1, 0.9)), box((-1.2, 0.7, 0.5), (0.6, 0.5, 0.4))]
    return core.Scene.from_polygons(*merge(*parts), lights=[])


def test_a_non_planar_quad_is_built_on_its_triangles_and_its_crease_is_grazed(tmp_path):
    """A quad that is not flat is two planes: the skeleton is built on its triangles, so the
    ridge between them is a feature edge that lines graze, and the blockers name the quad.
    Its grazing 0-cells are those of the same scene given as two triangles, with the triangles'
    blockers named by their quad. Against float64
    ray casting every ray agrees. Before, with the crease no generator, 3 blocker rays and 1
    span of this test were off; with the crease a generator but 1-cells joined across every
    FACE limit, 6 blocker rays (an EEE line turning into the plane of the border's triangle
    runs across it and over the ridge: the end jumps from the other triangle to nothing)."""
    from core.skeleton import build_skeleton
    scene, flat = _tent(), _tent(split=True)
    assert scene.n_faces == 14 and flat.n_faces == 15
    sk, ref = build_skeleton(scene), build_skeleton(flat)
    assert sk.report["nonplanar_faces_split"] == 1 and sk.report["crease_edges"] == 1
    # the crease: the feature edge with no half-edge of the scene's mesh, from vertex 1 to 3
    crease = [e for e, hs in enumerate(sk.feature_edge_halfedges) if not len(hs)]
    assert len(crease) == 1
    ends = {tuple(x) for x in sk.feature_edge_ends[crease[0]]}
    assert ends == {(2.0, 0.0, 0.6), (0.0, 2.0, 0.6)}
    grazing = [i for i, g in enumerate(sk.generators) if crease[0] in g and sk.kind[i] < 3]
    assert len(grazing) >= 5
    # the same grazing 0-cells as the two-triangle scene, blockers named by the quad
    name = np.array([0, 0] + list(range(1, 14)))
    grz = np.flatnonzero(sk.kind < 3)
    assert np.array_equal(grz, np.flatnonzero(ref.kind < 3))
    assert all(np.array_equal(a, b) for a, b in zip([sk.generators[i] for i in grz], [ref.generators[i] for i in grz]))
    np.testing.assert_array_equal(sk.line_dir[grz], ref.line_dir[grz])
    np.testing.assert_array_equal(sk.blockers[grz], np.where(ref.blockers[grz] >= 0, name[ref.blockers[grz]], -1))
    assert sk.blockers.max() < scene.n_faces and sk.one_blockers.max() < scene.n_faces
    # the other half-edges are the scene's: the quad's border is half-edges of face 0
    m = scene.mesh
    border = [e for e, hs in enumerate(sk.feature_edge_halfedges) if len(hs) and 0 in m.left[hs]]
    assert len(border) == 4
    ve = np.flatnonzero(sk.one_kind == VE)
    on_crease = ve[sk.one_support[ve, 1] == crease[0]]
    assert len(on_crease)
    with pytest.raises(VisibilityError, match="crease"):
        sk.ve_half_cell(scene, int(on_crease[0]))
    other = ve[np.isin(sk.one_support[ve, 1], border)]
    h = sk.ve_half_cell(scene, int(other[0]))
    assert m.left[h.e] == 0 and h.downface == 0
    # saved and loaded, the crease keeps no half-edge and the kinds their names
    from core.skeleton import VisibilitySkeleton
    back = VisibilitySkeleton.load(sk.save(tmp_path / "tent.npz"))
    assert [list(x) for x in back.feature_edge_halfedges] == [list(x) for x in sk.feature_edge_halfedges]
    assert back.counts() == sk.counts()
    with pytest.raises(VisibilityError, match="crease"):
        back.ve_half_cell(scene, int(on_crease[0]))
    n, bad, explained, kind = brute_force_disagreements(scene, sk, sk._generators)
    un = np.bincount(kind[~explained], minlength=3)
    print(f"unexplained per kind (0-cells, 1-cell blockers, 1-cell spans): {un} of {n}")
    assert n[0] > 500 and n[1] > 4000 and n[2] > 1500
    assert not un.any()


def test_a_walk_that_starts_on_its_face_rim_still_cuts():
    """At 240 random-box polygons one EEE cell's middle line ends within ε of the edge between
    two faces of a box: the middle's face (139) is where the end is on the s0 side of that
    edge, not past it. Walked from the middle towards s1, face 139 had no exit ahead (its exit
    was 3e-7 behind), so the cell kept 139 over two later blocker changes (to 141, then 128).
    Along the family the pieces' back blockers now follow a float64 brute-force ray caster."""
    from core.skeleton import _cell_lines, _support_span, build_skeleton
    from oracles import brute_first_hit
    from scenes import random_boxes
    scene = random_boxes(40)
    sk = build_skeleton(scene)
    G = sk._generators
    cells = np.flatnonzero((sk.one_kind == EEE) & (np.sort(sk.one_support, 1) == [165, 186, 222]).all(1))
    cells = cells[np.argsort(sk.one_s[cells, 0])]
    assert len(cells) >= 3                     # cut at least twice
    s = np.concatenate([np.linspace(a, b, 12)[1:-1] for a, b in sk.one_s[cells]])
    owner = np.repeat(cells, 10)
    o, u, sup = _cell_lines(G, np.full(len(s), EEE), sk.one_support[owner], s)
    lo, _ = _support_span(G, sup, o, u)
    face, _ = brute_first_hit(scene, o + lo[:, None] * u, -u, np.full(len(s), 10 * scene.epsilon))
    assert {139, 141, 128} <= set(face.tolist())
    assert np.array_equal(face, sk.one_blockers[owner, 0])


def _mirrored_floor():
    """A floor of two tiles meeting along x = 0, a small card whose corner q = (0, 0, 3) lies
    in that plane, and a bar across it at z = 1.5 from x = -0.5 to 0.5: the scene is its own
    mirror image in x = 0, so the VE family of q and the bar's long edges has its middle line
    (s = 0.5) in that plane, ending exactly on the seam between the tiles."""
    import core
    from oracles import merge
    floor = (np.array([[-2, -2, 0], [0, -2, 0], [0, 2, 0], [-2, 2, 0], [2, -2, 0], [2, 2, 0]], float),
             [[0, 1, 2, 3], [1, 4, 5, 2]])
    card = (np.array([[0, 0, 3], [-0.3, 0.4, 3.3], [0.3, 0.4, 3.3]], float), [[0, 1, 2]])
    bar = (np.array([[-0.5, -0.05, 1.5], [0.5, -0.05, 1.5], [0.5, 0.05, 1.5], [-0.5, 0.05, 1.5]], float),
           [[0, 1, 2, 3]])
    return core.Scene.from_polygons(*merge(floor, card, bar), lights=[])


def _mirrored_family(G):
    """Point q = (0, 0, 3) of the mirrored floor and the bar's two long edges (from x = -0.5
    to 0.5 at z = 1.5): (q's point index, [edge indices])."""
    q = next(k for k, p in enumerate(G.point_pos) if np.allclose(p, [0, 0, 3]))
    bar = [e for e in range(G.n_edges) if abs(G.edge_a[e][2] - 1.5) < 1e-12 and abs(G.edge_a[e][0]) == 0.5
           and abs(G.edge_a[e][0] + G.edge_b[e][0]) < 1e-12]
    return q, bar


def test_a_cell_whose_middle_line_ends_on_an_edge_is_cut_there():
    """On a mirrored scene the middle line of a VE cell ends exactly on the seam between two
    floor tiles: its recorded blocker is one of them, and the other is the blocker on one
    side of the middle. The walks start past such an exit both ways (it lies at the middle,
    which a walk's exits leave out), so the cell is cut at the seam: the blockers along every
    VE cell agree with float64 ray casting on both sides. Before, two cells kept one tile
    across the seam (10 of 21 rays off each)."""
    from core.skeleton import _cell_lines, _support_span, build_skeleton
    from oracles import brute_first_hit
    scene = _mirrored_floor()
    sk = build_skeleton(scene)
    G = sk._generators
    ve = np.flatnonzero(sk.one_kind == VE)
    # the cells of q and the bar's two long edges are cut at s = 0.5
    q, bar = _mirrored_family(G)
    mine = ve[sk.one_support[ve, 0] == G.n_edges + q]
    on_bar = mine[np.isin(sk.one_support[mine, 1], bar)]
    assert len(on_bar) == 4
    assert np.allclose(sorted(set(np.round(sk.one_s[on_bar].ravel(), 12))), [0.0, 0.5, 1.0])
    s = np.concatenate([np.linspace(a, b, 23)[1:-1] for a, b in sk.one_s[ve]])
    owner = np.repeat(ve, 21)
    o, u, sup = _cell_lines(G, np.full(len(s), VE), sk.one_support[owner], s)
    lo, hi = _support_span(G, sup, o, u)
    tiny = np.full(len(s), 10 * scene.epsilon)
    for side, org, d in ((1, o + hi[:, None] * u, u), (0, o + lo[:, None] * u, -u)):
        face, _ = brute_first_hit(scene, org, d, tiny)
        assert np.array_equal(face, sk.one_blockers[owner, side]), (side, int((face != sk.one_blockers[owner, side]).sum()))


def test_the_face_an_end_is_on_when_the_line_goes_through_an_edge():
    """The line of the mirrored scene's family at s = 0.5 meets the floor on the seam between
    its tiles, within ε of both and confirmed on neither: the walks' probe takes the end
    there, on the edge it goes through without grazing it (one of the two tiles, as
    maximal_segments ends the line), not on what lies behind the floor (-1 before)."""
    from core.one_cells import _end_face_of
    from core.skeleton import _Faces, build_skeleton
    scene = _mirrored_floor()
    sk = build_skeleton(scene)
    G = sk._generators
    q, bar = _mirrored_family(G)
    assert len(bar) == 2
    eps = scene.epsilon
    sup = np.array([[G.n_edges + q, e, -1] for e in bar])
    faces = _Faces(scene)
    for s, want in ((0.5, {0, 1}), (0.25, {0}), (0.75, {1})):
        pc = _end_face_of(VE, G, faces, scene, sup, np.full(len(bar), s), 1, eps, 10 * eps)
        assert (pc >= 0).all() and set(scene.piece_face[pc].tolist()) <= want, (s, pc)
