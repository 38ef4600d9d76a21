"""Lines through four lines (the E4 candidates): every transversal found meets all four, and a
line built to meet four lines is among the transversals."""
import numpy as np

from core.plucker import lines_through_four, meet_parameter, plucker, side


def random_transversal_case(rng):
    """A hidden line L and four random lines each through a random point of L."""
    o, d = rng.normal(size=3), rng.normal(size=3)
    L = plucker(o, o + d)
    lines, segs = [], []
    for _ in range(4):
        x = o + rng.normal() * d
        u = rng.normal(size=3)
        a, b = rng.uniform(-1.5, -0.2), rng.uniform(0.2, 1.5)
        p, q = x + a * u, x + b * u
        lines.append(plucker(p, q))
        segs.append((p, q, -a / (b - a)))
    return L, np.array(lines), segs


def same_line(A, B):
    A, B = A / np.linalg.norm(A), B / np.linalg.norm(B)
    return min(np.linalg.norm(A - B), np.linalg.norm(A + B)) < 1e-8


def test_the_hidden_line_is_found_and_every_solution_meets_all_four():
    rng = np.random.default_rng(0)
    found = 0
    for _ in range(500):
        L, lines, segs = random_transversal_case(rng)
        sols = lines_through_four(lines)
        assert sols is not None and 1 <= len(sols) <= 2
        for X in sols:
            assert np.abs(side(X[None], lines)).max() < 1e-9 * np.abs(lines).max()
            assert abs(X[:3] @ X[3:]) < 1e-9                     # on the Plücker quadric
        found += any(same_line(X, L) for X in sols)
        # the hidden line meets each segment where it was built to
        X = next(X for X in sols if same_line(X, L))
        for p, q, t in segs:
            assert abs(meet_parameter(X, p, q) - t) < 1e-7
    assert found == 500


def test_four_lines_through_one_point_are_degenerate():
    rng = np.random.default_rng(1)
    c = rng.normal(size=3)
    lines = np.array([plucker(c, c + rng.normal(size=3)) for _ in range(4)])
    assert lines_through_four(lines) is None


def test_four_lines_of_one_ruling_have_no_finite_count_but_skew_lines_can_have_none():
    # four lines of a hyperboloid's ruling: infinitely many transversals (the other ruling)
    t = np.linspace(0, 2 * np.pi, 4, endpoint=False)
    p = np.stack([np.cos(t), np.sin(t), -np.ones(4)], 1)
    q = np.stack([np.cos(t + 1), np.sin(t + 1), np.ones(4)], 1)
    assert lines_through_four(plucker(p, q)) is None
    # counts over random skew quadruples: 0 or 2 real transversals (1 only when tangent)
    rng = np.random.default_rng(2)
    counts = [len(lines_through_four(plucker(rng.normal(size=(4, 3)), rng.normal(size=(4, 3))))) for _ in range(300)]
    assert set(counts) <= {0, 2} and 0 in counts and 2 in counts
