"""Tangency at vertices of convex solids: the cone test (face normals only) agrees with the
general star test (projected sectors and the nearest-feature solid test) it stands in for;
the loops' single-vector cross product is numpy's."""
import numpy as np

from core.generators import _cross1, _unit, build_generators
from test_core_skeleton import SCENES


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
