"""Tangency at vertices of convex solids: the cone test (face normals only) agrees with the
general star test (projected sectors and the nearest-feature solid test) it stands in for;
the star test taken by sector count is the star test on every sector slot; the loops'
single-vector cross product and the rows' cross product are numpy's; unique_rows is numpy's
unique along rows; expand_ranges lists every index of every range; the convex pieces' inside
tests are the distances to their sides computed from scratch."""
import numpy as np
import pytest
import trimesh

import core
from core.generators import _cross, _cross1, _unit, build_generators
from oracles import merge
from test_core_skeleton import SCENES, l_block


def test_convex_vertex_tangency_equals_the_general_star_test():
    checked = 0
    for name in ("boxes-5", "boxes-in-room", "mixed-30"):
        G = build_generators(SCENES[name]())
        q = np.flatnonzero(G.point_convex >= 0)
        assert len(q)
        rng = np.random.default_rng(0)
        qq = np.repeat(q, 4000)
        d = _unit(rng.normal(size=(len(qq), 3)))
        # and directions close to the faces' planes and to the cone's edges
        n = G.sec_n[qq, rng.integers(0, 3, len(qq))]
        near = rng.uniform(size=len(qq)) < 0.5
        d[near] = _unit(d[near] - (d[near] * n[near]).sum(1)[:, None] * n[near]
                        + rng.normal(scale=1e-3, size=(near.sum(), 3)))
        fast = G._tangent_convex(qq, d)
        ref = G._tangent_star(qq, d)
        assert np.array_equal(fast, ref), (name, int((fast != ref).sum()))
        assert 0.05 < fast.mean() < 0.95
        checked += len(qq)
    assert checked > 100_000


def test_single_vector_cross_product_is_numpys_bit_for_bit():
    """The per-edge and per-point loops use _cross1 in place of np.cross: the same bits, over
    coordinates from 1e-8 to 1e8."""
    rng = np.random.default_rng(1)
    a = rng.normal(size=(20_000, 3)) * 10.0 ** rng.uniform(-8, 8, (20_000, 1))
    b = rng.normal(size=(20_000, 3))
    ref = np.cross(a, b)
    assert all(np.array_equal(_cross1(x, y), r) for x, y, r in zip(a, b, ref))


def test_cross_product_of_rows_is_numpys_bit_for_bit():
    """_cross stands in for np.cross on (…,3) arrays: the same bits and dtype, over
    coordinates from 1e-8 to 1e8, broadcast rows against one vector and (P,1,3) against
    (P,K,3), float32 and integers."""
    rng = np.random.default_rng(2)
    a = rng.normal(size=(20_000, 3)) * 10.0 ** rng.uniform(-8, 8, (20_000, 1))
    b = rng.normal(size=(20_000, 3))
    cases = [(a, b), (a, b[0]), (b[0], a), (a[:500, None, :], b[:4000].reshape(500, 8, 3)),
             (a.astype(np.float32), b.astype(np.float32)), (a.astype(np.float32), b),
             (a.astype(np.float32), b[0]), (b[0].astype(np.float32), a),
             (rng.integers(-9, 9, (100, 3)), rng.integers(-9, 9, (100, 3))),
             (rng.integers(-9, 9, (100, 3)), b[0])]
    for x, y in cases:
        got, ref = _cross(x, y), np.cross(x, y)
        assert got.dtype == ref.dtype and got.shape == ref.shape and np.array_equal(got, ref)
    with pytest.raises(ValueError, match="3"):
        _cross(a[:, :2], b[:, :2])


def test_star_test_by_sector_count_is_the_star_test_on_every_slot():
    """Non-convex closed stars of 3 to 6 sectors (a bumpy icosphere, an L-prism): taking the
    rows by their point's sector count gives the bits of the test over every padded sector
    slot, and so does the solid test on a point's own sectors."""
    rng = np.random.default_rng(5)
    ico = trimesh.creation.icosphere(subdivisions=1)
    V = ico.vertices * rng.uniform(0.7, 1.3, (len(ico.vertices), 1)) + [4.0, 0, 0]
    Vl, Fl, _ = l_block()
    G = build_generators(core.Scene.from_polygons(*merge((V, ico.faces.tolist()), (Vl, Fl)), lights=[]))
    q = np.flatnonzero(G.point_convex < 0)
    counts = G.sec_valid[q].sum(1)
    assert len(np.unique(counts)) >= 3 and G.sec_valid.shape[1] > counts.min()
    qq = np.repeat(q, 2000)
    d = _unit(rng.normal(size=(len(qq), 3)))
    n = G.sec_n[qq, 0]
    near = rng.uniform(size=len(qq)) < 0.3                 # close to a face plane
    d[near] = _unit(d[near] - (d[near] * n[near]).sum(1)[:, None] * n[near]
                    + rng.normal(scale=1e-3, size=(near.sum(), 3)))
    K = G.sec_valid.shape[1]
    fast = G._tangent_star(qq, d)
    assert np.array_equal(fast, G._tangent_star_k(qq, d, K))
    for s in (d, -d):
        assert np.array_equal(G._enters_solid(qq, s, K), G._enters_solid(qq, s))
    # where the sectors alone keep the line, the solid test decides: both outcomes occur
    assert 0.02 < fast.mean() < 0.98


def test_expand_ranges_lists_every_index_of_every_range_in_order():
    """expand_ranges(lo, hi) is the flat (range, index) list of a loop over the ranges, empty
    ranges and no ranges at all included."""
    from core.generators import expand_ranges

    rng = np.random.default_rng(3)
    for n in (0, 1, 7, 50):
        lo = rng.integers(-5, 20, size=n)
        hi = lo + rng.integers(0, 4, size=n)             # some empty
        q, idx = expand_ranges(lo, hi)
        ref = [(i, k) for i in range(n) for k in range(lo[i], hi[i])]
        assert [(int(a), int(b)) for a, b in zip(q, idx)] == ref


def test_unique_rows_is_numpys_unique_along_rows():
    """unique_rows gives np.unique(axis=0)'s rows, inverse and counts (negative values, one
    column, duplicates), and falls back to it where a row's mixed-radix number would overflow."""
    from core.generators import unique_rows

    rng = np.random.default_rng(7)
    for _ in range(100):
        a = rng.integers(-6, 7, size=(int(rng.integers(1, 80)), int(rng.integers(1, 5))))
        u0, i0, c0 = np.unique(a, axis=0, return_inverse=True, return_counts=True)
        u1, i1, c1 = unique_rows(a, return_inverse=True, return_counts=True)
        assert np.array_equal(u0, u1) and np.array_equal(i0.ravel(), i1) and np.array_equal(c0, c1)
        assert np.array_equal(unique_rows(a), u0)
    wide = np.array([[0, 2 ** 40, 5], [2 ** 40, 0, 5], [0, 2 ** 40, 5]])   # spans multiply past int64
    u, c = unique_rows(wide, return_counts=True)
    assert np.array_equal(u, [[0, 2 ** 40, 5], [2 ** 40, 0, 5]]) and np.array_equal(c, [2, 1])


def test_inside_tests_of_pieces_are_the_signed_distances_to_their_sides():
    """``inside_face_strictly`` and ``points_in_pieces`` (which take each side's inward normal
    from a table cached on the scene) against the distances computed from scratch, with the
    cross product of each side and the point: points within and beyond tol of every side
    (mesh edges and diagonals between pieces of an L-shaped face), near corners and off the
    plane. Nothing lies within 1e-9 of a threshold, so rounding cannot decide."""
    from core.generators import inside_face_strictly, points_in_pieces
    from oracles import cornell_box
    # an L-shaped face (convex pieces with a diagonal between them), tilted, and a quad
    L = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0]], float)
    R = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    bent = core.Scene.from_polygons(np.concatenate([L @ R.T, [[0, 0, 1], [1, 0, 1], [1, 1, 2], [0, 1, 2]]]),
                                    [list(range(6)), [6, 7, 8, 9]])
    for scene in (bent, SCENES["l-block"](), core.Scene.from_polygons(*cornell_box(3)[:2])):
        rng = np.random.default_rng(7)
        tol = 1e-3 * scene.size
        P = len(scene.piece_face)
        pc = rng.integers(0, P, 40_000)
        pv, nv, n = scene.piece_verts[pc], scene.piece_nv[pc], scene.piece_normals[pc]
        k = rng.integers(0, 1 << 20, len(pc)) % nv
        a = pv[np.arange(len(pc)), k]
        b = pv[np.arange(len(pc)), (k + 1) % nv]
        # along a side, pushed in or out of it by a few tol, a little off the plane
        t = rng.uniform(-0.1, 1.1, len(pc))
        out = np.cross(b - a, n)
        out /= np.linalg.norm(out, axis=1)[:, None]
        push = rng.choice([-3.0, -1.5, -0.5, 0.5, 1.5, 3.0], len(pc)) * tol
        lift = rng.choice([0.0, 0.5, 2.0], len(pc)) * tol
        x = a + t[:, None] * (b - a) + push[:, None] * out + lift[:, None] * n
        strict = np.abs((x * n).sum(1) - scene.piece_offsets[pc]) <= tol
        closed = strict.copy()
        margin = np.full(len(pc), np.inf)
        for j in range(pv.shape[1]):
            active = j < nv
            aj = pv[:, j]
            bj = pv[np.arange(len(pc)), (j + 1) % np.maximum(nv, 1)]
            with np.errstate(invalid="ignore", divide="ignore"):     # padding: a side of length 0
                side = (np.cross(bj - aj, x - aj) * n).sum(1) / np.linalg.norm(bj - aj, axis=1)
            need = np.where(scene.piece_edge[pc, j] >= 0, tol, -tol)
            corner = np.linalg.norm(x - aj, axis=1)
            strict &= ~active | ((side > need) & (corner > tol))
            closed &= ~active | (side >= -tol)
            m = np.minimum.reduce([np.abs(side - tol), np.abs(side + tol), np.abs(corner - tol)])
            margin = np.minimum(margin, np.where(active, m, np.inf))
        if scene is bent:
            assert (scene.piece_edge < 0).any()          # pieces that share a diagonal
        sure = margin > 1e-9 * scene.size
        assert sure.mean() > 0.99
        assert 0.05 < strict[sure].mean() < 0.95 and 0.05 < closed[sure].mean() < 0.95
        assert np.array_equal(inside_face_strictly(scene, x, pc, tol)[sure], strict[sure])
        assert np.array_equal(points_in_pieces(scene, x, pc, tol)[sure], closed[sure])


def test_overlapping_boxes_are_every_pair_that_meets():
    """:func:`core.generators.overlapping_boxes` (a grid of cells the size of the median box
    that is not a point; the large boxes against every box) gives exactly the pairs of boxes
    that meet, grown by pad, as the dense test over every pair does, in its order: on random
    boxes of sizes 1e-4 to 10 with flat ones, points and empty ones among them, half of them
    on a lattice of quarters (sides that touch exactly, on cells' boundaries), with pads 0,
    1e-6 and 0.3; on the corners of a subdivided floor against its tiles grown by a
    tolerance (A all points, as the generators ask); on boxes that are all one point; and
    with an empty set. Each in blocks of 1, 7 and 2 million pairs, with every box small,
    every box large and the default."""
    from core.generators import overlapping_boxes

    def dense(alo, ahi, blo, bhi, pad):
        # (an empty box, lo > hi, meets nothing)
        ok = np.all((blo[None] <= ahi[:, None] + pad) & (bhi[None] >= alo[:, None] - pad), axis=2)
        ok &= np.all(alo <= ahi, axis=1)[:, None] & np.all(blo <= bhi, axis=1)[None]
        return np.nonzero(ok)

    rng = np.random.default_rng(1)
    cases = []
    for trial in range(12):
        na, nb = rng.integers(1, 300, 2)
        alo, blo = rng.uniform(-5, 5, (na, 3)), rng.uniform(-5, 5, (nb, 3))
        asz, bsz = 10 ** rng.uniform(-4, 1, (na, 3)), 10 ** rng.uniform(-4, 1, (nb, 3))
        if trial % 2:
            alo, blo, asz, bsz = (np.round(v * 4) / 4 for v in (alo, blo, asz, bsz))
        asz[rng.random(na) < 0.3] = 0
        bsz[rng.random(nb) < 0.1, 2] = 0
        bsz[rng.random(nb) < 0.05] = -1                         # empty
        cases.append((alo, alo + asz, blo, blo + bsz, [0.0, 1e-6, 0.3][trial % 3]))
    g = np.stack(np.meshgrid(np.arange(31), np.arange(31), indexing="ij"), -1).reshape(-1, 2) / 30
    x = np.c_[g, np.zeros(len(g))]
    t = np.stack(np.meshgrid(np.arange(30), np.arange(30), indexing="ij"), -1).reshape(-1, 2) / 30
    tlo, thi = np.c_[t, np.zeros(len(t))] - 1e-9, np.c_[t + 1 / 30, np.zeros(len(t))] + 1e-9
    cases.append((x, x, tlo, thi, 0.0))
    p = np.ones((5, 3))
    cases += [(p, p, p, p, 0.0), (p[:0], p[:0], p, p, 0.0)]
    found = 0
    for alo, ahi, blo, bhi, pad in cases:
        di, dj = dense(alo, ahi, blo, bhi, pad)
        for budget in (1, 7, 2_000_000):
            for per_box in (0, 10 ** 9, 64):
                i, j = overlapping_boxes(alo, ahi, blo, bhi, pad, per_box=per_box, budget=budget)
                assert np.array_equal(i, di) and np.array_equal(j, dj), (budget, per_box)
        found += len(i)
    assert found > 3_000
    # the tiles' corners meet 1 to 4 tiles each, not every tile, through the grid
    i, j = overlapping_boxes(x, x, tlo, thi, per_box=8, budget=1000)
    assert len(i) == 29 * 29 * 4 + 4 * 29 * 2 + 4
