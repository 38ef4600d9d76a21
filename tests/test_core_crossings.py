"""Freedom between two points of a line does not depend on the line's orientation: the walk
that confirms embree's face hits in float64 runs from both ends."""
import numpy as np
import pytest

from core.skeleton import _Faces
from test_core_skeleton import SCENES


@pytest.mark.parametrize("name", ["boxes-5", "cornell"])
def test_free_between_is_the_same_for_either_orientation(name):
    """Walked one way only, 182 of these 19,781 Cornell lines (through pairs of vertices: along
    walls, through corners) came out differently for the two orientations."""
    scene = SCENES[name]()
    faces = _Faces(scene)
    eps, step = scene.epsilon, 10 * scene.epsilon
    rng = np.random.default_rng(3)
    V = scene.vertices
    # lines through pairs of vertices (grazing and crossing the boxes near their edges)
    i, j = rng.integers(0, len(V), (2, 20000))
    keep = np.linalg.norm(V[i] - V[j], axis=1) > 1e-9
    o, u = V[i[keep]], V[j[keep]] - V[i[keep]]
    L = np.linalg.norm(u, axis=1)
    u = u / L[:, None]
    t0, t1 = np.zeros(len(o)), L
    a = faces.free_between(o, u, t0, t1, eps, step)
    b = faces.free_between(o + L[:, None] * u, -u, np.zeros(len(o)), L, eps, step)
    assert np.array_equal(a, b)
    assert 0.05 < a.mean() < 0.95
