"""Exact direct light against a jittered Monte Carlo estimator with embree shadow rays.

Tolerances come from the estimator's own error: per point, |exact − MC| must be below
6 standard errors (measured from 32 independent replicates, so Student's t with 31 degrees of
freedom: a false alarm has probability ~1e-6 per point) plus 5 × the estimator's resolution
(the smallest light fraction it can see; a penumbra sliver thinner than that is missed by every
sample). Over all points the pooled z-score of the differences must stay within 4, and the same
statistic must flag the exact result scaled by 1.01: a 1 % error cannot pass.
"""
import numpy as np
import pytest

import core
from oracles import monte_carlo_direct
from scenes import cornell_scene, corners, random_tilted, shadow_hole_scene, surface_samples

SCENES = {
    "cornell": cornell_scene,
    "tilted-0": lambda: random_tilted(0),
    "tilted-1": lambda: random_tilted(1),
    "tilted-2": lambda: random_tilted(2),
    "fig4a-hole": shadow_hole_scene,
}


def receivers(scene, n_surface, seed):
    p, n, _ = surface_samples(scene, n_surface, seed)
    pc, nc = corners(scene)
    return np.concatenate([p, pc]), np.concatenate([n, nc])


@pytest.mark.parametrize("name", SCENES)
def test_exact_light_agrees_with_monte_carlo(name):
    scene = SCENES[name]()
    P, N = receivers(scene, 2000, seed=11)
    exact = core.direct_light(scene, P, N)
    mc, se, res = monte_carlo_direct(scene, P, N, samples=64, replicates=32, seed=7)
    bound = 6 * se + 5 * res
    bad = np.abs(exact - mc) > bound
    assert not bad.any(), (f"{bad.sum()} of {len(P)} points off: exact {exact[bad][:5]}, "
                           f"MC {mc[bad][:5]} ± {se[bad][:5]}")
    sigma = np.sqrt((se ** 2).sum())
    pooled = (exact - mc).sum() / sigma
    assert abs(pooled) < 4, pooled
    assert (1.01 * exact - mc).sum() / sigma > 4, "the check could not see a 1 % error"
    assert len(P) > 2000 and exact.max() > 0


def test_points_a_hair_off_the_corners_agree_with_monte_carlo():
    """Cycles samples a color-attribute corner 1e-4 (object units) inside its triangle: points
    just beside box-floor contacts and beside the light's plane are the hard case."""
    scene = cornell_scene(12)
    P, N = corners(scene)
    f = np.repeat(np.arange(scene.n_faces), [len(x) for x in scene.faces])
    centre = np.array([scene.vertices[x].mean(0) for x in scene.faces])[f]
    P = P + 1e-4 * (centre - P) / np.linalg.norm(centre - P, axis=1, keepdims=True)
    exact = core.direct_light(scene, P, N)
    assert exact.min() >= 0
    mc, se, res = monte_carlo_direct(scene, P, N, samples=64, replicates=32, seed=5, offset=1e-7)
    assert np.all(np.abs(exact - mc) <= 6 * se + 5 * res)
    assert abs((exact - mc).sum() / np.sqrt((se ** 2).sum())) < 4


def test_horizon_through_a_light_corner():
    """A horizon through a light corner (to rounding) leaves a near-duplicate vertex; the
    rounding-noise edge it makes must not cut the shaft (it once hid half an occluder)."""
    rng = np.random.default_rng(4)
    L = core.AreaLight([[-0.5, -0.5, 1], [-0.5, 0.5, 1], [0.5, 0.5, 1], [0.5, -0.5, 1]], 1.0)
    V = np.array([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0],
                  [-0.3, -0.3, 0.5], [0.3, -0.3, 0.5], [0.3, 0.3, 0.5], [-0.3, 0.3, 0.5]], float)
    scene = core.Scene.from_polygons(V, [[0, 1, 2, 3], [4, 5, 6, 7]], [L])
    P = np.c_[rng.uniform(-0.4, 0.4, (400, 2)), np.zeros(400)]
    corner = L.corners[rng.integers(0, 4, 400)]
    N = np.cross(corner - P, rng.normal(size=(400, 3)))
    N *= np.sign(N[:, 2:3])
    exact = core.direct_light(scene, P, N)
    mc, se, res = monte_carlo_direct(scene, P, N, samples=64, replicates=32, seed=9)
    assert np.all(np.abs(exact - mc) <= 6 * se + 5 * res)


def test_batched_path_equals_per_point_visibility_polyhedron():
    from core.polyhedron import visibility_polyhedron
    for make in SCENES.values():
        scene = make()
        P, N, _ = surface_samples(scene, 25, seed=3)
        batched = core.direct_light(scene, P, N) / scene.lights[0].radiance
        per_point = [visibility_polyhedron(scene, p, n).light_factor(0) for p, n in zip(P, N)]
        np.testing.assert_allclose(per_point, batched, rtol=1e-9, atol=1e-13)


def test_progress_is_reported_and_can_cancel():
    scene = cornell_scene()
    P, N = corners(scene)
    seen = []
    core.direct_light(scene, P, N, progress=lambda f: seen.append(f) or True, chunk=200)
    assert seen == sorted(seen) and seen[-1] == pytest.approx(1.0) and len(seen) > 3
    with pytest.raises(core.Cancelled):
        core.direct_light(scene, P, N, progress=lambda f: False, chunk=200)


def test_numpy_ray_fallback_matches_embree():
    from core.rays import RayOracle, embree_available
    scene = random_tilted(4)
    tris, _ = scene.triangles()
    rng = np.random.default_rng(0)
    o = rng.uniform(-1, 1, (20000, 3)) * [1, 1, 0.6] + [0, 0, 0.6]
    d = rng.normal(size=(20000, 3))
    tn, t_np = RayOracle(tris, backend="numpy").first_hit(o, d)
    assert (tn >= 0).mean() > 0.2        # the rays do hit things
    if not embree_available():
        pytest.skip("embree not importable here: the numpy path is the only one")
    te, t_em = RayOracle(tris, backend="embree").first_hit(o, d)
    agree = te == tn
    assert agree.mean() > 0.999
    # where they differ the two hits are at the same distance (a shared edge, float32)
    both = ~agree & (te >= 0) & (tn >= 0)
    assert np.allclose(t_np[both], t_em[both], rtol=1e-4)


def test_environment_switch_forces_the_numpy_backend(monkeypatch):
    monkeypatch.setenv("VISIBILITY_SKELETON_NO_EMBREE", "1")
    scene = shadow_hole_scene()
    assert scene.rays.backend == "numpy"
    # the Monte Carlo oracle still runs on it and agrees with the exact answer
    P, N, _ = surface_samples(scene, 200, seed=2)
    exact = core.direct_light(scene, P, N)
    mc, se, res = monte_carlo_direct(scene, P, N, samples=64, replicates=16, seed=3)
    assert np.all(np.abs(exact - mc) <= 6 * se + 5 * res)


def test_merging_coplanar_occluders_changes_nothing_but_the_count():
    """The bake merges coplanar convex components (a subdivided box side) into one polygon;
    the light must be the same as with every face on its own, and an L-shaped (non-convex)
    union must stay unmerged."""
    from core.direct import light_factor
    from core.occluders import merged_pool
    from core.shaft import OccluderPool
    scene = cornell_scene(8)
    assert len(merged_pool(scene).nv) == 17            # 5 walls + 2 boxes × 6 sides
    P, N, _ = surface_samples(scene, 1500, seed=21)
    light = scene.lights[0]
    merged = light_factor(scene, light, P, N)
    single = light_factor(scene, light, P, N, pool=OccluderPool.from_scene(scene))
    np.testing.assert_allclose(merged, single, rtol=1e-9, atol=1e-12)
    # an L of three unit squares stays three pieces
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0], [0, 2, 0], [1, 2, 0]], float)
    L = core.Scene.from_polygons(V, [[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 7, 6]], [])
    assert len(merged_pool(L).nv) == 3
