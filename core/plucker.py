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


def plucker(p, q):
    """Plücker coordinates (…,6) = (d, m) of the lines through points p and q (…,3)."""
    p = np.asarray(p, float)
    q = np.asarray(q, float)
    return np.concatenate([q - p, np.cross(p, q)], axis=-1)


def side(a, b):
    """Permuted inner product of Plücker lines (…,6): zero iff the lines meet or are parallel."""
    return (a[..., :3] * b[..., 3:]).sum(-1) + (a[..., 3:] * b[..., :3]).sum(-1)


def line_point_direction(L):
    """(point closest to the origin, unit direction) of Plücker lines (…,6)."""
    d, m = L[..., :3], L[..., 3:]
    dd = (d * d).sum(-1, keepdims=True)
    return np.cross(d, m) / dd, d / np.sqrt(dd)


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
