"""core.region: the visible boundary of a target minus its occluders."""
import numpy as np

from core.region import union_boundary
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
