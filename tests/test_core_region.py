"""core.region: the visible boundary of a target minus its occluders."""
import numpy as np

from core.region import narrow_polygons, thin_polygons, union_boundary
from core.shaft import ProjectedOccluders


def test_a_thin_occluder_left_out_does_not_shift_the_rows_of_the_others():
    """union_boundary leaves out occluders thinner than the tolerance; the rows it reports for
    the pieces on the others are still rows of the occluders it was given (their labels are
    looked up there). It once reported rows of the filtered list, so every occluder after a
    thin one lent its pieces the next one's labels."""
    T2 = np.array([[[0.0, 0], [4, 0], [4, 4], [0, 4]]])
    thin = [[1.0, 1], [3, 1], [3, 1 + 1e-12], [1, 1 + 1e-12]]
    square = [[1.0, 2], [3, 2], [3, 3], [1, 3]]
    occ = ProjectedOccluders(np.array([thin, square]), np.array([4, 4]), np.array([0, 0]), np.array([-1, -1]),
                             np.zeros(2, bool), np.array([[10, 11, 12, 13], [20, 21, 22, 23]]))
    bp, on_target, row = union_boundary(T2, np.array([4]), occ, np.array([1e-9]))
    assert on_target.sum() == 4
    assert np.all(row[~on_target] == 1)
    labels = occ.labels[row[~on_target], bp.slot[~on_target]]
    assert sorted(labels.tolist()) == [20, 21, 22, 23]
    # every occluder thin: the target whole (a light whose only occluder is seen edge-on)
    bp, on_target, row = union_boundary(T2, np.array([4]), occ.take([0]), np.array([1e-9]))
    assert on_target.all() and len(bp.query) == 4 and np.all(row == 0)


def _one_occluder(poly, nv, labels):
    k = len(poly)
    return ProjectedOccluders(np.array([poly]), np.array([nv]), np.array([0]), np.array([-1]),
                              np.zeros(1, bool), np.array([labels + [-1] * (k - len(labels))]))


def test_a_wedge_thin_on_average_but_wider_than_the_tolerance_is_kept():
    """An occluder is left out where it is narrower than the tolerance across (a line seen
    edge-on, a sliver of rounding noise), not where it is only thin on average: a wedge 20 long
    and 1.2 across is 0.6 wide by twice its area over its perimeter, yet hides 1.2 of a target
    (a thin V-cell's whole width, at 10 random boxes' vertex 20). narrow_polygons measures the
    least width over the directions across its sides."""
    wedge = [[0.0, 0], [20, 0], [20, 1.2], [20, 1.2]]
    sliver = [[0.0, 0], [20, 0], [20, 0.5], [20, 0.5]]
    square = [[0.0, 0], [3, 0], [3, 3], [0, 3]]
    tiny = [[0.0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]]
    poly, nv = np.array([wedge, sliver, square, tiny]), np.array([3, 3, 4, 4])
    tol = np.ones(4)
    assert thin_polygons(poly, nv, tol).tolist() == [True, True, False, True]
    assert narrow_polygons(poly, nv, tol).tolist() == [False, True, False, True]
    # in the union the wedge's sides bound what the target shows; the sliver hides nothing
    T2 = np.array([[[-5.0, -5], [25, -5], [25, 5], [-5, 5]]])
    for occ_poly, n_occ in ((wedge, 3), (sliver, 0)):
        bp, on_target, _ = union_boundary(T2, np.array([4]), _one_occluder(occ_poly, 3, [10, 11, 12]), np.array([1.0]))
        assert (~on_target).sum() == n_occ and on_target.sum() == 4


def _closes(bp, tol):
    """Every piece's end is some piece's start within ``tol``, and the area the pieces bound is
    the same about two origins (as it is for closed loops only)."""
    gaps = np.array([np.linalg.norm(bp.a - e, axis=1).min() for e in bp.b])
    areas = [0.5 * np.cross(bp.a - o, bp.b - o).sum() for o in ((0.0, 0.0), (1e3, -5e2))]
    return gaps.max() <= tol, areas


def test_a_wedge_along_a_side_of_the_target_bounds_what_is_seen():
    """A wedge as thin as that along a side of the target: a light's edge seen past an
    occluder's nearly parallel edge, which meets it at a blunt tip 0.03 below it and leaves it
    1.35 below at the other end (the Cornell box's bake, where the tip's side, shorter than the
    tolerance, has no half-plane). The occluder's far side then crosses the target's side's
    line only where the two meet, and the target's far end lies 0.85 off that line, within the
    tolerance: taken as on it, the whole side was inside the wedge, the region's boundary did
    not close and the irradiance at a bake point came out -0.60 where it is 0.0356. With the
    tip moved onto the target's side, the side leaves the wedge at the tip and the region
    closes."""
    T2 = np.array([[[0.0, 0], [1000, 0], [1000, 100], [0, 100]]])
    wedge = [[1000.0, 100], [400, 100], [400, 99.97], [1000, 98.65]]
    one = np.array([1.0])
    assert thin_polygons(np.array([wedge]), np.array([4]), one)[0]
    assert not narrow_polygons(np.array([wedge]), np.array([4]), one)[0]
    bp, on_target, _ = union_boundary(T2, np.array([4]), _one_occluder(wedge, 4, [-4, 10, 11, -4]), one)
    top = on_target & (np.abs(bp.a[:, 1] - 100) < 1e-9) & (np.abs(bp.b[:, 1] - 100) < 1e-9)
    assert np.allclose(bp.a[top], [[400, 100]]) and np.allclose(bp.b[top], [[0, 100]])
    closed, areas = _closes(bp, 1.0)
    assert closed and np.allclose(areas, 1000 * 100 - 600 * 1.35 / 2)
    # the same with the wedge's side on the target's (its own side on the line, a shaft clip)
    along = [[5.0, 0], [25, 0], [25, 1.2], [25, 1.2]]
    inside = [[5.0, 5], [25, 5], [25, 6.2], [25, 6.2]]       # and the same wedge inside it
    T2 = np.array([[[0.0, 0], [30, 0], [30, 10], [0, 10]]])
    for occ_poly, n_occ in ((along, 2), (inside, 3)):
        bp, on_target, _ = union_boundary(T2, np.array([4]), _one_occluder(occ_poly, 3, [10, 11, 12]), one)
        closed, areas = _closes(bp, 1.0)
        assert (~on_target).sum() == n_occ and closed and np.allclose(areas, 300 - 12)


def test_an_occluder_side_near_a_target_side_closes_the_region():
    """An occluder's side within the tolerance of a target side at both its ends (0.9 and 0.1
    above it), at a small angle: the target side's ends are not within it of the side's line.
    The side was dropped as on the target's boundary while the target's side crossed the
    side's line where the side does not end (27.5, beyond its end at 25), so the target side
    stayed whole and the region's boundary had a hole 4.9 wide. With the occluder's corners
    moved onto the target's side the two are one line both ways round."""
    T2 = np.array([[[0.0, 0], [30, 0], [30, 10], [0, 10]]])
    Y = [[5.0, 0.9], [25, 0.1], [25, 5], [5, 5]]
    bp, on_target, _ = union_boundary(T2, np.array([4]), _one_occluder(Y, 4, [1, 2, 3, 4]), np.array([1.0]))
    closed, areas = _closes(bp, 1.0)
    assert closed and np.allclose(areas, 300 - 20 * 5)


def test_a_target_side_is_covered_alongside_an_occluder_side_dropped_as_on_it():
    """A thin target triangle (sides 830 and 59 long at a small angle, and the long side back)
    and an occluder cut from it by a line within the tolerance of the first side at both its
    ends (0.94 and 0.28 off it): the occluder's corners lie on the target's other two sides,
    each nearer its own side's line, whose crossings with the first side's are far off, so none
    is moved onto the first side. That occluder side was dropped as on the target's boundary,
    but the first side's start lies 1.17 off its line: the half-planes left the side wholly
    uncovered, and the region's boundary had a hole 611 long where the dropped side was
    (Suzanne's vertex 460: a chain of 3 pieces stayed open). The side is covered alongside
    the dropped one now: what is left is a sliver from the start to the occluder's corner."""
    R0, R1, R2 = np.array([0.0, 0]), np.array([830.0, 0]), np.array([889.0, 3.8])
    O0 = R1 + 4.3 * (R2 - R1) / np.linalg.norm(R2 - R1)
    O2 = 218.7 / np.linalg.norm(R2) * R2
    assert 0.9 < O2[1] < 1 and 0.2 < O0[1] < 0.3
    T2 = np.array([[R0, R1, R2]])
    bp, on_target, _ = union_boundary(T2, np.array([3]), _one_occluder([O0, R2, O2], 3, [10, 11, 12]), np.array([1.0]))
    closed, _ = _closes(bp, 1.0)
    assert closed
    first = on_target & (bp.slot == 0)
    assert first.sum() == 1 and np.allclose(bp.a[first], [R0]) and np.allclose(bp.b[first], [[O2[0], 0]], atol=0.01)


def test_the_cut_tip_of_a_thin_target_is_kept():
    """The tip of a thin target, cut off by an occluder's short edge (its other sides are clips
    on the target's sides): that is the wedge of 10 random boxes' vertex 20."""
    one = np.array([1.0])
    tip = np.array([[[0.0, 0], [40, -1.5], [40, 1.5], [40, 1.5]]])
    cut = [[0.0, 0], [20, -0.75], [20, 0.75], [20, 0.75]]
    assert thin_polygons(np.array([cut]), np.array([3]), one)[0]
    assert not narrow_polygons(np.array([cut]), np.array([3]), one)[0]
    bp, on_target, _ = union_boundary(tip, np.array([3]), _one_occluder(cut, 3, [-4, 10, -4]), one)
    # the tip is hidden: the target's sides start at the cut, which closes the region
    assert (~on_target).sum() == 1 and on_target.sum() == 3
    assert np.allclose(bp.a[~on_target], [[20, 0.75]]) and np.allclose(bp.b[~on_target], [[20, -0.75]])
    assert (bp.a[on_target][:, 0] >= 20 - 1e-12).all()


def test_a_corner_near_two_target_sides_moves_onto_their_corner():
    """snap_to_target: an occluder corner within the tolerance of two sides' lines moves onto
    their crossing (the target's corner), also where one side is split by a corner on it; where
    that crossing is farther than twice the tolerance (a thin target's two long sides, a sharp
    corner), onto the nearest line only; near one line, onto it; a corner near no side stays."""
    from core.region import snap_to_target
    one = np.array([1.0])
    tri = np.array([[[5.0, 5], [5, 6], [6, 5]]])
    # (target, occluder corner, where it goes, within what: the split corner 1e-7 or 1e-6 off
    # the side, as float32 rounding leaves it, puts the nearer half's line twice that off the
    # corner at x = 10; else exact)
    cases = [
        (np.array([[[0.0, 0], [10, 0], [10, 10], [0, 10]]]), [0.9, 0.9], [0.0, 0.0], 1e-12),
        (np.array([[[0.0, 0], [5, 0], [10, 0], [10, 10], [0, 10]]]), [9.6, 0.3], [10.0, 0.0], 1e-12),
        (np.array([[[0.0, 0], [5, 1e-7], [10, 0], [10, 10], [0, 10]]]), [9.6, 0.3], [10.0, 0.0], 2.5e-7),
        (np.array([[[0.0, 0], [5, -1e-6], [10, 0], [10, 10], [0, 10]]]), [9.6, 0.3], [10.0, 0.0], 2.5e-6),
        (np.array([[[0.0, 0], [100, 0], [100, 1.5], [0, 1.4]]]), [50.0, 0.7], [50.0, 0.0], 1e-12),
        (np.array([[[0.0, 0], [40, 0], [0, 10]]]), [30.0, 1.0], [30.0, 0.0], 1e-12),
    ]
    for T2, p, want, atol in cases:
        poly = np.concatenate([np.array([[p]]), tri[:, :2]], axis=1)
        out = snap_to_target(poly, np.array([3]), T2, np.array([T2.shape[1]]), one)
        assert np.allclose(out[0, 0], want, rtol=0, atol=atol), (T2, p, out[0, 0])
        assert np.array_equal(out[0, 1:], poly[0, 1:])
    # the sharp corner (40, 0) of that triangle is 3 from (37, 0.5): the nearest line's foot,
    # which lies within the tolerance of the other line still
    T2 = cases[-1][0]
    out = snap_to_target(np.array([[[37.0, 0.5], [30, 2], [30, 3]]]), np.array([3]), T2, np.array([3]), one)
    x = out[0, 0]
    assert abs(x[0] + 4 * x[1] - 40) < 1e-12 and 0 < x[1] <= 1.0


def test_a_short_side_along_another_occluders_edge_closes_the_region():
    """An occluder's side within the tolerance of another occluder's longer edge at both its
    ends (0.9 and 0.1 above it), at a small angle, where the edge's ends are not within the
    tolerance of the side's line (1.1 and 0.1 off its extension). The side was taken as on the
    edge, and the edge as crossing the side's line at 27.5, where the side does not end (25):
    the region's boundary had a hole 4.9 wide, whichever occluder came first. With the side's
    ends moved onto the edge's line the two are one line both ways round."""
    from core.region import snap_occluders
    T2 = np.array([[[-10.0, -10], [40, -10], [40, 20], [-10, 20]]])
    X = [[0.0, -5], [30, -5], [30, 0], [0, 0]]
    Y = [[5.0, 0.9], [25, 0.1], [25, 5], [5, 5]]
    one = np.array([1.0])
    for order in ((X, Y), (Y, X)):
        occ = ProjectedOccluders(np.array(order), np.array([4, 4]), np.array([0, 0]), np.array([-1, -1]),
                                 np.zeros(2, bool), np.arange(8).reshape(2, 4))
        bp, on_target, _ = union_boundary(T2, np.array([4]), occ, one)
        closed, areas = _closes(bp, 1e-9)
        assert closed and np.allclose(areas, 50 * 30 - 30 * 5 - 20 * 5)
        # only the short side's two corners move, onto the edge's line
        out = snap_occluders(occ.poly, occ.nv, occ.query, T2[[0, 0]], np.array([4, 4]), np.ones(2))
        y = 1 if order[0] is X else 0
        assert np.array_equal(out[1 - y], occ.poly[1 - y])
        assert np.allclose(out[y, :2], [[5, 0], [25, 0]], rtol=0, atol=1e-12) and np.array_equal(out[y, 2:], occ.poly[y, 2:])
    # a neighbour that shares the short side's corner (a mesh vertex) moves with it, so the
    # seam between them stays shut
    Z = [[25.0, 0.1], [28, 3], [25, 5], [25, 5]]
    occ = ProjectedOccluders(np.array([X, Y, Z]), np.array([4, 4, 3]), np.zeros(3, int), np.full(3, -1),
                             np.zeros(3, bool), np.arange(12).reshape(3, 4))
    out = snap_occluders(occ.poly, occ.nv, occ.query, T2[[0, 0, 0]], np.array([4, 4, 4]), np.ones(3))
    assert np.allclose(out[2, 0], [25, 0], rtol=0, atol=1e-12) and np.array_equal(out[2, 1:], occ.poly[2, 1:])
    bp, on_target, _ = union_boundary(T2, np.array([4]), occ, one)
    closed, areas = _closes(bp, 1e-9)
    assert closed and np.allclose(areas, 50 * 30 - 30 * 5 - 20 * 5 - 7.5)


def test_sides_along_each_other_both_ways_round_stay():
    """Two sides that lie along each other both ways round (parallel 0.5 apart, overlapping),
    and a side near an edge's line only beyond the edge's end, are left as they are: the
    coincidence rules already take the first as one line, and the second meets no edge."""
    from core.region import snap_occluders
    T2 = np.array([[[-10.0, -10], [80, -10], [80, 20], [-10, 20]]] * 2)
    X = [[0.0, -5], [30, -5], [30, 0], [0, 0]]
    for Y in ([[20.0, 0.5], [50, 0.5], [50, 5], [20, 5]], [[35.0, 0.5], [50, 0.1], [50, 5], [35, 5]]):
        poly = np.array([X, Y])
        out = snap_occluders(poly, np.array([4, 4]), np.array([0, 0]), T2, np.array([4, 4]), np.ones(2))
        assert np.array_equal(out, poly)


def test_a_copy_of_a_moved_corner_a_rounding_off_moves_with_it():
    """The neighbour's copy of the short side's corner (a mesh vertex two faces share) lies a
    rounding off the side's own: it moves with it, so the seam between them stays shut."""
    from core.region import snap_occluders
    T2 = np.array([[[-10.0, -10], [40, -10], [40, 20], [-10, 20]]])
    X = [[0.0, -5], [30, -5], [30, 0], [0, 0]]
    Y = [[5.0, 0.9], [25, 0.1], [25, 5], [5, 5]]
    Z = [[np.nextafter(25.0, 30), 0.1], [28, 3], [25, 5], [25, 5]]
    occ = ProjectedOccluders(np.array([X, Y, Z]), np.array([4, 4, 3]), np.zeros(3, int), np.full(3, -1),
                             np.zeros(3, bool), np.arange(12).reshape(3, 4))
    out = snap_occluders(occ.poly, occ.nv, occ.query, T2[[0, 0, 0]], np.array([4, 4, 4]), np.ones(3))
    assert np.allclose(out[2, 0], [25, 0], rtol=0, atol=1e-12)
    bp, _, _ = union_boundary(T2, np.array([4]), occ, np.array([1.0]))
    closed, areas = _closes(bp, 1e-9)
    assert closed and np.allclose(areas, 50 * 30 - 30 * 5 - 20 * 5 - 7.5)


def test_a_corner_on_a_target_side_stays_on_it():
    """The target's sides come first: an occluder whose edge lies within the tolerance of the
    target's side moves onto it, and the other occluders' sides are measured against that
    edge as it lies then. A corner 0.6 above the target's side went 0.48 above it, onto the
    line the edge had before it moved. A polygon's own sides (a sliver's two long ones) never
    move each other."""
    from core.region import snap_occluders
    T = np.array([[[-10.0, 0], [40, 0], [40, 20], [-10, 20]]] * 2)
    X = [[-10.0, 0.5333], [40, 0.3667], [40, 5], [-10, 5]]
    Y = [[5.0, 0.6], [25, 1.3], [25, 6], [5, 6]]
    out = snap_occluders(np.array([X, Y]), np.array([4, 4]), np.zeros(2, int), T, np.array([4, 4]), np.ones(2))
    assert np.allclose(out[0, :2], [[-10, 0], [40, 0]], rtol=0, atol=1e-12)
    assert np.allclose(out[1, :2], [[5, 0], [25, 1.3]], rtol=0, atol=1e-12)
    sliver = np.array([[[0.0, 5], [30, 5], [20, 5.5], [10, 5.9]]])
    out = snap_occluders(sliver, np.array([4]), np.zeros(1, int), T[:1], np.array([4]), np.ones(1))
    assert np.array_equal(out, sliver)
