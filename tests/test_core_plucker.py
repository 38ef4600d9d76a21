"""Lines through four lines (the E4 candidates): every transversal found meets all four, and a
line built to meet four lines is among the transversals."""
import numpy as np

from core.plucker import _null_space_qr, lines_through_four, lines_through_four_batch, meet_parameter, plucker, side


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


def test_the_pivoted_qr_null_space_is_the_svds_and_doubts_every_rank_deficient_system():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4000, 4, 6))
    # a quarter of rank 3 (a row a combination of two others, up to 1e-13), a quarter
    # ill-conditioned (a row within 1e-6 of such a combination)
    w = rng.normal(size=(4000, 2))
    comb = w[:, :1] * A[:, 0] + w[:, 1:] * A[:, 1]
    A[:1000, 3] = comb[:1000] + 1e-13 * rng.normal(size=(1000, 6))
    A[1000:2000, 3] = comb[1000:2000] + 1e-6 * rng.normal(size=(1000, 6))
    F, G, sure = _null_space_qr(A.copy())
    assert not sure[:1000].any()
    assert sure[2000:].all()
    _, s, Vt = np.linalg.svd(A, full_matrices=True)
    # wherever it is sure, the SVD agrees the rank is 4, and the bases span one plane
    assert (s[sure, 3] > 1e-10 * s[sure, 0]).all()
    B = np.stack([F, G], 1)[sure]
    assert np.abs(np.einsum("nij,naj->nia", A[sure], B)).max() < 1e-13
    assert np.abs(np.einsum("naj,nbj->nab", B, B) - np.eye(2)).max() < 1e-14
    overlap = np.einsum("naj,nbj->nab", B, Vt[sure, 4:])
    assert np.abs(np.abs(np.linalg.det(overlap)) - 1).max() < 1e-9


def test_the_batch_finds_the_transversals_one_quadruple_at_a_time_finds():
    rng = np.random.default_rng(4)
    quads = [random_transversal_case(rng)[1] for _ in range(300)]
    quads += [plucker(rng.normal(size=(4, 3)), rng.normal(size=(4, 3))) for _ in range(300)]
    c = rng.normal(size=3)
    quads.append(np.array([plucker(c, c + rng.normal(size=3)) for _ in range(4)]))   # degenerate
    X, ok, degenerate = lines_through_four_batch(np.array(quads))
    for q, x, k, d in zip(quads, X, ok, degenerate):
        one = lines_through_four(q)
        assert d == (one is None)
        if one is None:
            continue
        got = list(x[k])
        assert len(got) == len(one)
        assert all(any(same_line(a, b) for b in got) for a in one)
    assert degenerate[-1] and not degenerate[:-1].any()
