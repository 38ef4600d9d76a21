"""Lambert's formula and the light polygons against closed forms and quadrature."""
import math

import numpy as np
import pytest

import core
from core.lights import light_from_blender


def rect_corner_factor(a, b, c):
    """Closed form: form factor from a point to an a×b rectangle in a parallel plane at
    distance c, the point facing it and lying under one of its corners."""
    X, Y = a / c, b / c
    return (X / math.sqrt(1 + X * X) * math.atan(Y / math.sqrt(1 + X * X))
            + Y / math.sqrt(1 + Y * Y) * math.atan(X / math.sqrt(1 + Y * Y))) / (2 * math.pi)


def ceiling_light(x0, x1, y0, y1, z, radiance=1.0):
    # counter-clockwise seen from below (the lit side)
    return core.AreaLight([[x0, y0, z], [x0, y1, z], [x1, y1, z], [x1, y0, z]], radiance)


def floor_scene(lights, extra=()):
    V = np.array([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], float)
    Vs, Fs = [V], [[0, 1, 2, 3]]
    off = 4
    for poly in extra:
        Vs.append(np.asarray(poly, float))
        Fs.append(list(range(off, off + len(poly))))
        off += len(poly)
    return core.Scene.from_polygons(np.concatenate(Vs), Fs, lights)


def quadrature(light, P, n, k=1500):
    """Midpoint rule over a rectangular light, no occlusion: E/π for radiance 1."""
    c = light.corners
    e1, e2 = c[1] - c[0], c[3] - c[0]
    s = (np.arange(k) + 0.5) / k
    Y = c[0] + s[:, None, None] * e1 + s[None, :, None] * e2
    d = Y - P
    r2 = (d * d).sum(-1)
    w = d / np.sqrt(r2)[..., None]
    cr = np.clip(w @ n, 0, None)
    cl = np.clip(-(w @ light.normal), 0, None)
    return float((cr * cl / r2).sum() * light.area / k**2 / math.pi)


def test_unoccluded_square_on_axis_matches_closed_form():
    L = ceiling_light(-0.5, 0.5, -0.5, 0.5, 1.0, radiance=3.0)
    s = floor_scene([L])
    E = core.direct_light(s, [[0, 0, 0]], [[0, 0, 1]])
    assert E[0] == pytest.approx(3.0 * 4 * rect_corner_factor(0.5, 0.5, 1.0), rel=1e-12)


def test_point_under_a_corner_matches_closed_form():
    L = ceiling_light(0.0, 0.7, 0.0, 0.3, 0.4)
    s = floor_scene([L])
    E = core.direct_light(s, [[0, 0, 0]], [[0, 0, 1]])
    assert E[0] == pytest.approx(rect_corner_factor(0.7, 0.3, 0.4), rel=1e-12)


def test_full_umbra_gives_zero():
    L = ceiling_light(-0.5, 0.5, -0.5, 0.5, 1.0)
    blocker = [[-2, -2, 0.5], [2, -2, 0.5], [2, 2, 0.5], [-2, 2, 0.5]]
    s = floor_scene([L], [blocker])
    assert core.direct_light(s, [[0, 0, 0], [0.3, -0.2, 0]], [[0, 0, 1]] * 2).tolist() == [0.0, 0.0]


def test_occluder_edge_through_the_axis_leaves_exactly_half():
    L = ceiling_light(-0.5, 0.5, -0.5, 0.5, 1.0)
    # a sheet over x < 0 at height 0.5: its edge x = 0 projects onto the light's centre line
    blocker = [[-3, -3, 0.5], [0, -3, 0.5], [0, 3, 0.5], [-3, 3, 0.5]]
    s = floor_scene([L], [blocker])
    E = core.direct_light(s, [[0, 0, 0]], [[0, 0, 1]])
    # from (0,0,0) the blocker edge x=0 projects onto x=0 of the light: half the light is seen
    assert E[0] == pytest.approx(2 * rect_corner_factor(0.5, 0.5, 1.0), rel=1e-12)


def test_light_behind_the_horizon_gives_zero():
    L = ceiling_light(-0.5, 0.5, -0.5, 0.5, 1.0)
    s = floor_scene([L])
    # a receiver facing down, and a point above the (one-sided) light
    E = core.direct_light(s, [[0, 0, 0], [0, 0, 2]], [[0, 0, -1], [0, 0, 1]])
    assert E.tolist() == [0.0, 0.0]


@pytest.mark.parametrize("normal", [[1, 0, 0], [1, 0, 1], [0.3, -1, 0.2]])
def test_light_partly_below_the_horizon_matches_quadrature(normal):
    L = ceiling_light(-0.5, 0.5, -0.4, 0.6, 1.0)
    s = floor_scene([L])
    n = np.array(normal, float) / np.linalg.norm(normal)
    P = np.array([0.1, 0.0, 0.2])
    E = core.direct_light(s, [P], [n])[0]
    # the midpoint rule's own error here is at most 3e-7 (and 4x smaller at 3000², as k^-2)
    assert E == pytest.approx(quadrature(L, P, n), rel=1e-6)


def test_several_lights_add_up():
    L1 = ceiling_light(-0.5, 0.5, -0.5, 0.5, 1.0, 2.0)
    L2 = ceiling_light(0.2, 0.9, 0.1, 0.4, 0.8, 5.0)
    P, n = [[0.1, 0.2, 0]], [[0, 0, 1]]
    both = core.direct_light(floor_scene([L1, L2]), P, n)
    one = core.direct_light(floor_scene([L1]), P, n) + core.direct_light(floor_scene([L2]), P, n)
    assert both[0] == pytest.approx(one[0], rel=1e-14)


def test_rgb_uses_each_lights_color():
    L1 = ceiling_light(-0.5, 0.5, -0.5, 0.5, 1.0, 2.0)
    L1.color = np.array([1.0, 0.5, 0.0])
    s = floor_scene([L1])
    e = core.direct_light(s, [[0, 0, 0]], [[0, 0, 1]])
    rgb = core.direct_light(s, [[0, 0, 0]], [[0, 0, 1]], rgb=True)
    assert rgb[0] == pytest.approx([e[0], 0.5 * e[0], 0.0])


def test_from_power_follows_blender_units():
    L = core.AreaLight.from_power([[0, 0, 1], [0, 2, 1], [3, 2, 1], [3, 0, 1]], 60.0)
    assert L.area == pytest.approx(6.0)
    assert L.radiance == pytest.approx(60.0 / (math.pi * 6.0))


def test_blender_light_transform_scale_and_side():
    M = np.diag([2.0, 1.0, 1.0, 1.0])
    M[:3, 3] = [0, 0, 3]
    L = light_from_blender(M, "RECTANGLE", 1.0, 0.5, 100.0, name="Area")
    assert L.area == pytest.approx(1.0)                 # (2·1) × (1·0.5)
    assert L.normal == pytest.approx([0, 0, -1])        # lit side is local −Z
    assert L.radiance == pytest.approx(100.0 / math.pi)
    # a mirroring transform keeps the lit side on the transformed −Z
    Mm = np.diag([-1.0, 1.0, 1.0, 1.0])
    assert light_from_blender(Mm, "SQUARE", 1.0, 1.0, 1.0).normal == pytest.approx([0, 0, -1])
    # normalize off: L = P / π
    assert light_from_blender(M, "SQUARE", 1.0, 1.0, 10.0, normalize=False).radiance == pytest.approx(10 / math.pi)


@pytest.mark.parametrize("shape,sx,sy", [("DISK", 0.8, 0.8), ("ELLIPSE", 1.0, 0.4)])
def test_disk_and_ellipse_become_equal_area_polygons(shape, sx, sy):
    L = light_from_blender(np.eye(4), shape, sx, sy, 1.0, segments=24)
    assert len(L.corners) == 24
    assert L.area == pytest.approx(math.pi * sx * sy / 4, rel=1e-12)


def test_spread_below_180_is_refused_with_the_lights_name():
    with pytest.raises(core.UnsupportedLight, match="'Softbox'.*spread 90.0°"):
        light_from_blender(np.eye(4), "SQUARE", 1.0, 1.0, 1.0, spread=math.pi / 2, name="Softbox")


def disk_factor(r, h, a):
    """Closed form: form factor from a point to a parallel disk of radius r at height h whose
    axis passes at horizontal distance a."""
    s = h * h + a * a
    return 0.5 * (1 - (s - r * r) / math.sqrt((s + r * r) ** 2 - 4 * a * a * r * r))


def test_disk_polygon_converges_to_the_disk():
    """The equal-area regular polygon that stands in for a DISK light: its error against the
    exact disk falls like segments^-4 on axis and is ~1e-6 at the default 32 segments."""
    M = np.eye(4)
    M[2, 3] = 0.5
    errors = []
    for n in (16, 32, 64):
        L = light_from_blender(M, "DISK", 0.4, 0.4, 1.0, segments=n)
        s = floor_scene([L])
        got = core.direct_light(s, [[0, 0, 0], [0.3, 0.1, 0]], [[0, 0, 1]] * 2) / L.radiance
        want = [disk_factor(0.2, 0.5, 0.0), disk_factor(0.2, 0.5, math.hypot(0.3, 0.1))]
        errors.append(np.abs(got / want - 1))
    assert errors[1].max() < 2e-6
    assert np.all(errors[0] / errors[1] > 12) and np.all(errors[1] / errors[2] > 12)
