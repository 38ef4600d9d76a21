"""Plücker coordinates and the lines through four lines (paper §4; Teller and Hohmeyer 1999).

A line through points p and q has Plücker coordinates (d, m) = (q − p, p × q). Two lines meet
(or are parallel) exactly when their permuted inner product d1·m2 + m1·d2 vanishes. The lines
meeting four given lines are the (d, m) orthogonal, in that product, to all four: the null
space of a 4×6 system, a pencil a·F + b·G in general position; intersected with the Plücker
quadric d·m = 0 it gives zero, one or two real lines. These are the E4 candidates of the
visibility skeleton's 0-cells (the segment, tangency and freedom tests come on top).
"""
from __future__ import annotations

import numpy as np

from .generators import _cross


def plucker(p, q):
    """Plücker coordinates (…,6) = (d, m) of the lines through points p and q (…,3)."""
    p = np.asarray(p, float)
    q = np.asarray(q, float)
    return np.concatenate([q - p, _cross(p, q)], axis=-1)


def side(a, b):
    """Permuted inner product of Plücker lines (…,6): zero iff the lines meet or are parallel."""
    return (a[..., :3] * b[..., 3:]).sum(-1) + (a[..., 3:] * b[..., :3]).sum(-1)


def line_point_direction(L):
    """(point closest to the origin, unit direction) of Plücker lines (…,6)."""
    d, m = L[..., :3], L[..., 3:]
    dd = (d * d).sum(-1, keepdims=True)
    return _cross(d, m) / dd, d / np.sqrt(dd)


def lines_through_four(lines, rel_tol=1e-10):
    """The real lines meeting the four Plücker lines (4,6): a list of 0, 1 or 2 lines (6,).

    Returns None when the four lines do not fix finitely many transversals (the null space
    of the system has more than two dimensions, e.g. all four lines through one point); the
    caller treats those degenerate quadruples separately (§5.2)."""
    L = np.asarray(lines, float).reshape(4, 6)
    A = np.concatenate([L[:, 3:], L[:, :3]], axis=1)     # row_i · (d, m) = side(L_i, (d, m))
    scale = np.abs(A).max()
    _, s, Vt = np.linalg.svd(A / scale)
    rank = int((s > rel_tol * s[0]).sum())
    if rank < 4:
        return None
    F, G = Vt[4], Vt[5]
    # (aF + bG) on the quadric d·m = 0: a²·FF + ab·(FG + GF) + b²·GG = 0
    q = lambda X, Y: float(X[:3] @ Y[3:])
    c2, c1, c0 = q(F, F), q(F, G) + q(G, F), q(G, G)
    out = []
    if abs(c2) <= rel_tol * max(abs(c1), abs(c0), 1e-300):
        # a = 0 is a root (G itself), the other from the linear equation in a/b
        out.append(G)
        if abs(c1) > rel_tol * max(abs(c0), 1e-300):
            out.append(-c0 / c1 * F + G)
    else:
        disc = c1 * c1 - 4 * c2 * c0
        if disc < -rel_tol * (c1 * c1 + abs(4 * c2 * c0)):
            return []
        disc = max(disc, 0.0)
        # numerically stable roots of c2 t² + c1 t + c0 = 0, t = a/b
        r = -0.5 * (c1 + np.copysign(np.sqrt(disc), c1))
        roots = [r / c2] + ([c0 / r] if r != 0 else [])
        if disc == 0.0:
            roots = roots[:1]
        out.extend(t * F + G for t in roots)
    res = []
    for X in out:
        n = np.linalg.norm(X[:3])
        if n > rel_tol * np.linalg.norm(X):
            res.append(X / n)
    return res


def meet_parameter(line, p, q):
    """Parameter t along segment p->q (…,3) of its closest point to a Plücker ``line`` (6,);
    where the two meet, the meeting point is p + t (q − p)."""
    o, u = line_point_direction(np.asarray(line, float))
    p, q = np.asarray(p, float), np.asarray(q, float)
    e = q - p
    w = p - o
    # minimise |p + t e - o - s u|^2 over t and s (|u| = 1)
    a, b = (e * e).sum(-1), (e * u).sum(-1)
    dd, ee = (e * w).sum(-1), (u * w).sum(-1)
    den = a - b * b
    ok = np.abs(den) > 1e-300
    return np.where(ok, (b * ee - dd) / np.where(ok, den, 1.0), 0.0)


def _null_space_qr(A, sure_ratio=1e-4):
    """Orthonormal bases (F, G) (N,6) of the null spaces of the 4x6 systems A (N,4,6), from a
    Householder QR of A^T with column pivoting, and ``sure`` (N,): where the last pivot is
    above ``sure_ratio`` times the first. There the rank is 4 beyond doubt (a pivoted R's last
    diagonal bounds the smallest singular value from below, to within a factor 0.18 in 4
    columns) and the basis is as accurate as the SVD's; elsewhere the caller decides."""
    N = len(A)
    B = np.ascontiguousarray(np.transpose(A, (0, 2, 1)))          # (N,6,4): a column per line
    reflect = []
    diag = np.zeros((N, 4))
    for k in range(4):
        rest = B[:, k:, k:]
        p = k + np.argmax(np.einsum("nij,nij->nj", rest, rest), 1)
        sw = np.flatnonzero(p != k)
        if len(sw):
            ck, cp = B[sw, :, k].copy(), B[sw, :, p[sw]].copy()
            B[sw, :, k], B[sw, :, p[sw]] = cp, ck
        x = B[:, k:, k]
        alpha = -np.where(x[:, 0] >= 0, 1.0, -1.0) * np.sqrt(np.einsum("ni,ni->n", x, x))
        v = x.copy()
        v[:, 0] -= alpha
        vn = np.sqrt(np.einsum("ni,ni->n", v, v))
        v /= np.where(vn > 0, vn, 1.0)[:, None]
        B[:, k:, k:] -= 2.0 * v[:, :, None] * np.einsum("ni,nij->nj", v, B[:, k:, k:])[:, None, :]
        reflect.append(v)
        diag[:, k] = np.abs(alpha)
    basis = []
    for j in (4, 5):                 # Q e_j = H_0 H_1 H_2 H_3 e_j
        y = np.zeros((N, 6))
        y[:, j] = 1.0
        for k in (3, 2, 1, 0):
            v = reflect[k]
            y[:, k:] -= 2.0 * np.einsum("ni,ni->n", v, y[:, k:])[:, None] * v
        basis.append(y)
    return basis[0], basis[1], diag[:, 3] > sure_ratio * diag[:, 0]


def lines_through_four_batch(lines, rel_tol=1e-10):
    """Vectorized :func:`lines_through_four` over quadruples (N,4,6).

    Returns (X (N,2,6) unit-direction Plücker lines, ok (N,2) bool, degenerate (N,) bool): slot
    k of row i holds a transversal when ok[i, k]; degenerate rows (null space of dimension > 2)
    have no transversal listed and are reported, as the single-quadruple version returns None."""
    L = np.asarray(lines, float).reshape(-1, 4, 6)
    N = len(L)
    X = np.zeros((N, 2, 6))
    ok = np.zeros((N, 2), bool)
    if N == 0:
        return X, ok, np.zeros(0, bool)
    A = np.concatenate([L[..., 3:], L[..., :3]], axis=2)
    A = A / np.abs(A).reshape(N, -1).max(1)[:, None, None]
    # the null space of a 4x6 system: pivoted QR where it is certainly of rank 4, else the
    # last two rows of the full SVD's Vt
    F, G, sure = _null_space_qr(A)
    degenerate = np.zeros(N, bool)
    doubt = np.flatnonzero(~sure)
    if len(doubt):
        _, s, Vt = np.linalg.svd(A[doubt], full_matrices=True)
        degenerate[doubt] = (s[:, :4] > rel_tol * s[:, :1]).sum(1) < 4
        F[doubt], G[doubt] = Vt[:, 4], Vt[:, 5]
    q = lambda P, Q: (P[:, :3] * Q[:, 3:]).sum(1)
    c2, c1, c0 = q(F, F), q(F, G) + q(G, F), q(G, G)
    lin = np.abs(c2) <= rel_tol * np.maximum(np.maximum(np.abs(c1), np.abs(c0)), 1e-300)
    disc = c1 * c1 - 4 * c2 * c0
    real = disc >= -rel_tol * (c1 * c1 + np.abs(4 * c2 * c0))
    disc = np.maximum(disc, 0.0)
    r = -0.5 * (c1 + np.copysign(np.sqrt(disc), c1))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t1 = r / c2
        t2 = np.where(r != 0, c0 / r, np.nan)
        tl = -c0 / c1
    # quadratic case: two roots (one when the discriminant vanishes)
    quad = ~lin & real
    with np.errstate(invalid="ignore", over="ignore"):
        X[:, 0] = t1[:, None] * F + G
        X[:, 1] = t2[:, None] * F + G
    X[~np.isfinite(X)] = 0.0
    ok[:, 0] = quad & np.isfinite(t1)
    ok[:, 1] = quad & np.isfinite(t2) & (disc > 0)
    # linear case: G itself, and the root of the linear equation
    X[lin, 0] = G[lin]
    ok[lin, 0] = True
    lin2 = lin & (np.abs(c1) > rel_tol * np.maximum(np.abs(c0), 1e-300))
    X[lin2, 1] = (tl[lin2, None] * F[lin2] + G[lin2])
    ok[lin2, 1] = True
    n = np.linalg.norm(X[..., :3], axis=2)
    ok &= n > rel_tol * np.linalg.norm(X, axis=2)
    ok &= ~degenerate[:, None]
    X = X / np.where(ok, n, 1.0)[..., None]
    return X, ok, degenerate
