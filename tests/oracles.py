"""Independent oracles for the exact results: Monte Carlo with embree shadow rays, scenes.

The Monte Carlo estimator shares nothing with core.direct but the scene's triangles: it samples
each light by jittered strata, casts one embree shadow ray per sample and averages
cos(θ_receiver)·cos(θ_light)/(π r²)·area. Its error is measured from independent replicates,
so a test tolerance can be derived from it rather than chosen.
"""
from __future__ import annotations

import numpy as np

from core.rays import RayOracle


def _sample_polygon(corners, shape, rng):
    """Jittered-stratified points on a convex polygon, independent per row.

    shape = (M, n): n samples for each of M receivers, stratified over the polygon's area
    (fan triangles) with a fresh jitter per receiver, so that errors of different receivers
    are independent. Returns (M,n,3) points and the polygon's area."""
    c = np.asarray(corners, float)
    tri = np.stack([np.repeat(c[:1], len(c) - 2, 0), c[1:-1], c[2:]], 1)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    M, n = shape
    u = (np.arange(n)[None, :] + rng.random(shape)) / n
    cum = np.cumsum(area) / area.sum()
    k = np.minimum(np.searchsorted(cum, u, side="right"), len(tri) - 1)
    lo = np.concatenate([[0.0], cum[:-1]])[k]
    w = (u - lo) / (cum[k] - lo)
    r2 = rng.random(shape)
    s = np.sqrt(w)
    b1, b2 = s * (1 - r2), s * r2
    t = tri[k]
    return t[..., 0, :] + b1[..., None] * (t[..., 1, :] - t[..., 0, :]) + b2[..., None] * (t[..., 2, :] - t[..., 0, :]), area.sum()


def monte_carlo_direct(scene, points, normals, samples=512, replicates=8, seed=1, offset=1e-6):
    """E/π by shadow rays: returns (mean (M,), standard error (M,), resolution (M,)).

    ``samples`` jittered light samples per replicate per point and light; replicates are
    independent, so their spread estimates the estimator's own error. ``resolution`` is the
    largest single-sample contribution divided by the total sample count: the smallest light
    fraction the estimator can see (a sliver below it may be missed by every sample, with a
    standard error of 0).
    """
    rng = np.random.default_rng(seed)
    tris, _ = scene.triangles()
    oracle = RayOracle(tris)
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    M = len(points)
    reps = np.zeros((replicates, M))
    resolution = np.zeros(M)
    step = max(1, 400_000 // samples)
    for light in scene.lights:
        for r in range(replicates):
            for s0 in range(0, M, step):
                P = points[s0:s0 + step]
                N = normals[s0:s0 + len(P)]
                Y, area = _sample_polygon(light.corners, (len(P), samples), rng)
                d = Y - P[:, None, :]
                r2 = (d * d).sum(-1)
                w = d / np.sqrt(r2)[..., None]
                cr = np.clip((w * N[:, None, :]).sum(-1), 0, None)
                cl = np.clip(-(w @ light.normal), 0, None)
                o = np.broadcast_to((P + offset * scene.size * N)[:, None, :], Y.shape)
                occ = oracle.occluded(o.reshape(-1, 3), Y.reshape(-1, 3), shrink=1e-6)
                occ = occ.reshape(len(P), samples)
                x = light.radiance * area * cr * cl / (np.pi * r2)
                reps[r, s0:s0 + len(P)] += np.where(occ, 0.0, x).mean(1)
                resolution[s0:s0 + len(P)] = np.maximum(resolution[s0:s0 + len(P)], x.max(1))
    mean = reps.mean(0)
    sem = reps.std(0, ddof=1) / np.sqrt(replicates)
    return mean, sem, resolution * len(scene.lights) / (samples * replicates)


def _pieces(scene):
    """The scene's convex pieces (a planar convex face is one piece; others are split) as
    (corners (P,K,3) padded with the last corner, next corners, counts, owning face)."""
    V, nv = scene.piece_verts, scene.piece_nv
    k, last = np.arange(V.shape[1])[None, :], nv[:, None] - 1
    idx = np.minimum(k, last)
    nxt = np.where(k < last, k + 1, np.where(k == last, 0, last))     # padding: zero-length edges
    A = np.take_along_axis(V, idx[..., None], axis=1)
    B = np.take_along_axis(V, nxt[..., None], axis=1)
    return A, B, nv, scene.piece_face


def embree_faces(scene, p, d, own):
    """Face embree hits first from p along d, the faces through p left out."""
    tris, owner = scene.triangles()
    keep = ~np.isin(owner, own)
    oracle = RayOracle(tris[keep])
    tri, _ = oracle.first_hit(p + 1e-7 * scene.size * d, d)
    return np.where(tri >= 0, owner[keep][np.maximum(tri, 0)], -1)


def _through(scene, p):
    """(triangles (T,3,3), owner faces (T,), unit normals (T,3), (T,) bool: the triangle passes
    through p, within 1e-9 of the scene's size: in its plane and inside it or on its boundary)."""
    tris, owner = scene.triangles()
    tol = 1e-9 * scene.size
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1)[:, None]
    on = np.abs(((p - a) * n).sum(1)) <= tol
    # inside the triangle within tol: on the inner side of each edge's line in its plane
    for x, y in ((a, b), (b, c), (c, a)):
        e = y - x
        w = np.cross(n, e) / np.linalg.norm(e, axis=1)[:, None]
        on &= ((p - x) * w).sum(1) >= -tol
    return tris, owner, n, on


def first_hits_past(scene, p, d):
    """Embree's first hit from p along d with only the triangles through p (within 1e-9 of the
    scene's size) left out: (face (M,), -1 for none; the hit triangle's unit normal (M,3))."""
    tris, owner, n, on = _through(scene, p)
    keep = ~on
    tri, _ = RayOracle(tris[keep]).first_hit(p + 1e-7 * scene.size * d, d)
    t = np.maximum(tri, 0)
    return np.where(tri >= 0, owner[keep][t], -1), n[keep][t]


def embree_faces_through(scene, p, d):
    """Face embree hits first from p along d, only the triangles through p left out: the other
    triangles of a non-planar face through p are seen."""
    return first_hits_past(scene, p, d)[0]


def line_crosses_surface(scene, p, d, chunk=20_000):
    """(M,) bool: the line through p along d crosses the surface at p, by projecting the
    triangles through p along d (what a ray beside the line meets): seen along d each is a
    wedge at p (p its corner), a half-plane (p on its side) or the whole plane (p inside it),
    and a ray parallel to d, an infinitesimal step from p towards any side, meets an odd number
    of those of one sheet (the triangles through p joined by shared vertices other than p). A
    line through a vertex on a sheet's boundary has a side where the rays meet none of it (it
    grazes the sheet at p); inside a sheet every side gets one, or three where the sheet folds
    over itself seen along d, or two where the line grazes a fold. Where separate sheets meet
    at p, a line that crosses any of them crosses the surface."""
    tris, _, _, on = _through(scene, p)
    tol = 1e-9 * scene.size
    T = tris[on]
    # sheets: the triangles through p joined where they share a vertex other than p
    group = np.arange(len(T))
    root = lambda i: i if group[i] == i else root(group[i])
    for i in range(len(T)):
        for j in range(i):
            share = np.linalg.norm(T[i][:, None] - T[j][None], axis=2) <= tol
            share &= (np.linalg.norm(T[i] - p, axis=1) > tol)[:, None]
            if share.any():
                group[root(i)] = root(j)
    roots = np.array([root(i) for i in range(len(T))], np.int64)
    d = np.asarray(d, float).reshape(-1, 3)
    out = np.zeros(len(d), bool)
    for g in np.unique(roots):
        out |= _odd_all_round(T[roots == g], p, d, tol, chunk)
    return out


def _odd_all_round(T, p, d, tol, chunk):
    """(M,) bool: seen along each d, the triangles T through p cover every side of p an odd
    number of times (:func:`line_crosses_surface`, one sheet)."""
    at = np.linalg.norm(T - p, axis=2) <= tol
    full = 0
    A, B = [], []
    for t, k in zip(T, at):
        if k.any():                                    # a corner: the wedge from A to B
            i = int(np.argmax(k))
            A.append(t[(i + 1) % 3] - p)
            B.append(t[(i + 2) % 3] - p)
            continue
        side = [i for i in range(3) if np.linalg.norm(np.cross(t[(i + 1) % 3] - t[i], p - t[i])) <=
                tol * np.linalg.norm(t[(i + 1) % 3] - t[i])]
        if side:                                       # a side: a half-plane, as two wedges
            i = side[0]
            e, o = t[(i + 1) % 3] - t[i], t[(i + 2) % 3] - p
            mid = o - (o @ e) / (e @ e) * e
            A += [e, mid]
            B += [mid, -e]
        else:                                          # inside: the whole plane
            full += 1
    flip = full % 2
    out = np.full(len(d), flip == 1)
    if not A:
        return out
    A, B = np.array(A), np.array(B)
    for s in range(0, len(d), chunk):
        dd = d[s:s + chunk]
        x = np.cross(dd, np.where(np.abs(dd[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
        x /= np.linalg.norm(x, axis=1)[:, None]
        y = np.cross(dd, x)
        ang = lambda V: np.arctan2(y @ V.T, x @ V.T)                       # (m,T) seen along d
        ta, tb = ang(A), ang(B)
        ends = np.sort(np.concatenate([ta, tb], 1), axis=1)                # (m,2T)
        arc = np.diff(np.concatenate([ends, ends[:, :1] + 2 * np.pi], 1), axis=1)   # between sides
        mid = (ends + arc / 2)[:, :, None]
        # a side θ is inside a wedge where it is within the wedge's angle (< π) from ta to tb
        span = (tb - ta + np.pi) % (2 * np.pi) - np.pi                     # signed, short way
        rel = (mid - ta[:, None, :]) % (2 * np.pi)
        inside = np.where(span[:, None, :] >= 0, rel < span[:, None, :], (rel - 2 * np.pi) > span[:, None, :])
        out[s:s + chunk] = np.all(((inside.sum(2) + flip) % 2 == 1) | (arc < 1e-12), axis=1)
    return out


def vcell_loop_corners(scene, sk, vertices=None):
    """Walk every V-cell loop of ``vertices`` (default: those with vertex cells) through the
    skeleton's graph (``sk.linked_vcells``). Returns (corners where the 0-cell at the end of
    one piece's 1-cells is the one at the start of the next's, corners in all, corners inside
    one skeleton 1-cell, [(vertex point, corner point, 0-cell, 1-cell before, 1-cell after)]
    for the linked corners)."""
    linked = total = inside = 0
    out = []
    for v in (sk.cell_vertices if vertices is None else vertices):
        vp = sk.linked_vcells(scene, int(v))
        for vc in vp.oriented_cells:
            for loop in vc.boundaries:
                ids = [h.id for h in loop]
                for a, b in zip(ids, ids[1:] + ids[:1]):
                    ca, cb = vp.one_cells[a][-1], vp.one_cells[b][0]
                    if ca == cb:
                        inside += 1
                        continue
                    total += 1
                    z = vp.corner_cells[a, 1]
                    if z >= 0 and z == vp.corner_cells[b, 0]:
                        linked += 1
                        out.append((vp.point, vp.halfcells[b].start, int(z), int(ca), int(cb)))
    return linked, total, inside, out


def vertex_cell_rays(scene, sk, seed=3, vertices=None):
    """Rays for the VE_V 1-cells of skeleton sk: from each cell's vertex through a random point
    of its piece (s in 0.2-0.8) moved just inside the V-cell on its left (seen from the vertex:
    20 ε, or a tenth of the piece where it is shorter, or half the distance to the nearest other
    side of the piece's V-cell where that is nearer: a ray farther in than that can leave a thin
    cell on its other side; only the step is taken from the V-cell, the verdict is the ray
    caster's). The rays are cast in float64 (:func:`brute_first_hit`, P's own faces at t = 0
    left out): they graze the edge of the piece, and there embree's float32 is not exact (at 20
    random boxes, a box face seen from 97 ε above its plane 1.1 away: 20 ε inside its edge,
    embree meets the face beyond the edge on 21 of 99 rays). The first face along the ray must
    be the cell's down blocker, and along the reversed ray its up blocker (OWN: the reversed
    direction enters the vertex's own solid, or the line crosses the vertex's surface there,
    :func:`line_crosses_surface`: either way the segment ends at the vertex; a face behind
    only where the line does not cross it). Where two faces coincide, the one met from its
    front is the first (:func:`brute_first_hit`), as V_P has it. ``vertices``: only those
    vertices' cells (default all). Returns (agreeing, total)."""
    from core.polyhedron import OWN
    from core.vertex_cells import vertex_polyhedron
    from core.vertex_one_cells import VE_V

    cells = np.flatnonzero(sk.one_kind == VE_V)
    rng = np.random.default_rng(seed)
    total = agree = 0
    for v in np.unique(sk.one_vertex[cells]):
        if vertices is not None and v not in vertices:
            continue
        mine = cells[sk.one_vertex[cells] == v]
        P = scene.vertices[v]
        vp = vertex_polyhedron(scene, P, include_lights=False)
        s = rng.uniform(0.2, 0.8, len(mine))
        a, b = sk.one_points[mine, 1], sk.one_points[mine, 2]
        x = a + s[:, None] * (b - a)
        down, up = sk.one_blockers[mine, 1], sk.one_blockers[mine, 0]
        n = _piece_normals_at(scene, down, x, P)
        n = n * np.sign(((P - x) * n).sum(1))[:, None]            # toward the vertex
        left = np.cross(n, b - a)
        left /= np.linalg.norm(left, axis=1)[:, None]
        width = np.minimum(20 * scene.epsilon, 0.1 * np.linalg.norm(b - a, axis=1))
        width = np.minimum(width, 0.5 * _to_other_sides(vp, sk.one_piece[mine], x))
        d = x + width[:, None] * left - P
        d /= np.linalg.norm(d, axis=1)[:, None]
        O, tiny = np.repeat(P[None], len(d), 0), np.full(len(d), 1e-9 * scene.size)
        fwd, t_fwd = brute_first_hit(scene, O, d, tiny)
        back, t_back = brute_first_hit(scene, O, -d, tiny)
        fwd_ok = fwd == down
        back_up = back == up
        crosses = line_crosses_surface(scene, P, d)
        back_ok = np.where(up == OWN, ~vp.is_free(-d) | crosses, back_up & vp.is_free(-d) & ~crosses)
        total += len(mine)
        agree += int((fwd_ok & back_ok).sum())
    return agree, total


def _to_other_sides(vp, pieces, x):
    """(M,) the distance from each point x[i] on half-cell ``pieces[i]`` of vp to the nearest
    other piece of the loops of the V-cell that piece bounds (inf for a piece in no cell)."""
    loops = {}
    for c in vp.oriented_cells:
        hs = [h for lp in c.boundaries for h in lp]
        for h in hs:
            loops[h.id] = hs
    out = np.full(len(x), np.inf)
    for i, (k, p) in enumerate(zip(pieces, x)):
        hs = [h for h in loops.get(int(k), []) if h.id != int(k)]
        if not hs:
            continue
        A = np.array([h.start for h in hs])
        D = np.array([h.end for h in hs]) - A
        t = np.clip(((p - A) * D).sum(1) / np.maximum((D * D).sum(1), 1e-300), 0.0, 1.0)
        out[i] = np.linalg.norm(p - A - t[:, None] * D, axis=1).min()
    return out


def _piece_normals_at(scene, faces, x, P):
    """(M,3) the unit normal of the convex piece of faces[i] whose plane passes nearest x[i]
    (a planar face's own normal; one triangle's of a non-planar face), of those within 1e-9 of
    the scene's size the one P is farthest from (on a crease, the triangle P sees, not the
    one through P)."""
    out = scene.face_normals[faces].copy()
    folded = scene.nonplanar_faces()
    for i in np.flatnonzero(folded[faces]):
        rows = np.flatnonzero(scene.piece_face == faces[i])
        dist = np.abs(scene.piece_normals[rows] @ x[i] - scene.piece_offsets[rows])
        near = rows[dist <= dist.min() + 1e-9 * scene.size]
        out[i] = scene.piece_normals[near[np.argmax(np.abs(scene.piece_normals[near] @ P - scene.piece_offsets[near]))]]
    return out


def brute_first_hit(scene, o, u, t_min, chunk=2048):
    """Float64 brute-force ray casting, sharing nothing with core but the scene's convex
    pieces: for each ray (o, u) the first face whose closed piece it crosses at t > t_min
    (M,), against every piece. Returns (face (M,), t (M,)): -1 and inf where nothing is hit.
    A ray through a piece's boundary hits it (within 1e-12 of the scene's size); one along its
    plane does not. Where pieces of two faces lie in one plane (each one's corners within ε of
    the other's plane, either way round) and the ray crosses both within ε of the first hit,
    the one it meets from its front is first, then the lower face id (the rule the core
    follows for faces that coincide); of pieces that cross there at an angle, the nearest."""
    A, B, _, owner = _pieces(scene)
    n, off = scene.piece_normals, scene.piece_offsets
    inward = np.cross(n[:, None, :], B - A)              # in-plane edge normals, into the piece
    L = np.linalg.norm(inward, axis=2, keepdims=True)
    inward = np.where(L > 0, inward / np.where(L > 0, L, 1.0), 0.0)
    base = np.einsum("fkd,fkd->fk", A, inward)
    face, t_hit = np.full(len(o), -1, np.int64), np.full(len(o), np.inf)
    for s in range(0, len(o), chunk):
        oo, uu, tm = o[s:s + chunk], u[s:s + chunk], np.asarray(t_min)[s:s + chunk]
        den = uu @ n.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (off[None] - oo @ n.T) / den
        # a ray within 1e-12 rad of a piece's plane runs along it (or past it): no crossing
        ok = np.isfinite(t) & (t > tm[:, None]) & (np.abs(den) > 1e-12)
        x = oo[:, None, :] + np.where(ok, t, 0.0)[..., None] * uu[:, None, :]
        inside = (np.einsum("mfd,fkd->mfk", x, inward) - base[None]).min(2) >= -1e-12 * scene.size
        t = np.where(ok & inside, t, np.inf)
        j = t.argmin(1)
        rows = np.arange(len(oo))
        tj = t[rows, j]
        # pieces in the first one's plane crossed within ε of it: ties, by the rule
        with np.errstate(invalid="ignore"):
            near = np.abs(t - tj[:, None]) * np.abs(den) <= scene.epsilon
        m = np.flatnonzero(near.sum(1) > 1)
        if len(m):
            # of those, the pieces in the first one's plane: each one's corners within ε of
            # the other's plane (A repeats a piece's last corner as padding)
            r, k = np.nonzero(near[m])
            f = j[m][r]
            dk = np.abs(np.einsum("nkd,nd->nk", A[k], n[f]) - off[f][:, None]).max(1)
            df = np.abs(np.einsum("nkd,nd->nk", A[f], n[k]) - off[k][:, None]).max(1)
            same = (dk <= scene.epsilon) & (df <= scene.epsilon)
            tied = np.zeros(near[m].shape, bool)
            tied[r[same], k[same]] = True
            rank = np.where(den[m] < 0, 0, 1) * (owner.max() + 1) + owner[None]
            j[m] = np.where(tied, rank, np.iinfo(np.int64).max).argmin(1)
            tj = t[rows, j]
        face[s:s + chunk] = np.where(np.isfinite(tj), owner[j], -1)
        t_hit[s:s + chunk] = tj
    return face, t_hit


def ray_triangle_t(p, d, T):
    """Where the rays from p ((3,), or one origin a ray (M,3)) along d (M,3) cross triangle T
    (3,3), by Möller–Trumbore: t (M,), inf where a ray misses it (or runs along its plane)."""
    e1, e2 = T[1] - T[0], T[2] - T[0]
    h = np.cross(d, e2)
    det = h @ e1
    s = p - T[0]
    q = np.cross(s, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v, t = (h * s).sum(-1) / det, (d * q).sum(-1) / det, (q @ e2) / det
    hit = (np.abs(det) > 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return np.where(hit, t, np.inf)


def first_into_triangle(scene, p, d, T, faces):
    """(M,) bool: the first face from p along d is one of ``faces``, met where the ray crosses
    triangle T (3,3) (float64, :func:`brute_first_hit`, within 1e-9 of the scene's size): the
    directions into a triangle that several faces share, where each of them is first."""
    t = ray_triangle_t(p, d, T)
    out = np.zeros(len(d), bool)
    cand = np.flatnonzero(np.isfinite(t))
    if len(cand):
        face, t_hit = brute_first_hit(scene, np.broadcast_to(p, (len(cand), 3)), d[cand],
                                      np.full(len(cand), 1e-9 * scene.size))
        out[cand] = np.isin(face, faces) & (np.abs(t[cand] - t_hit) <= 1e-9 * scene.size)
    return out


def face_crossing(scene, f, o, u):
    """Where rays (o, u) cross faces f (M,): t (M,), and how far inside the face that point
    lies (M,; negative outside: the distance to the nearest edge line of the piece it is
    deepest in; -inf for f = -1 or a ray parallel to every piece of the face)."""
    t = np.full(len(o), np.inf)
    inside = np.full(len(o), -np.inf)
    for i, tp, m in _piece_crossings(scene, f, o, u):
        if m > inside[i]:
            t[i], inside[i] = tp, m
    return t, inside


def _piece_crossings(scene, f, o, u, rays=None):
    """For each ray i (of ``rays``, default those with f[i] >= 0) and each convex piece of face
    f[i] that it is not parallel to: (i, t, how far inside the piece the crossing lies)."""
    A, B, _, owner = _pieces(scene)
    for i in (np.flatnonzero(np.asarray(f) >= 0) if rays is None else rays):
        for p in np.flatnonzero(owner == f[i]):
            n = scene.piece_normals[p]
            den = n @ u[i]
            if den == 0:
                continue
            tp = (scene.piece_offsets[p] - n @ o[i]) / den
            e = B[p] - A[p]
            L = np.linalg.norm(e, axis=1)
            k = L > 0
            inward = np.cross(n, e[k]) / L[k, None]
            yield i, tp, ((o[i] + tp * u[i] - A[p][k]) * inward).sum(1).min()


def nearest_edge_distance(scene, o, u, t0, t1, skip_within=0.0):
    """Distance from each ray piece o + t u, t in [t0, t1] (M,), to the nearest edge of any
    convex piece (float64, brute force over every edge): where it is within a few ε, the
    ε-thickened model counts the edge as touched and an exact ray caster does not. Edges that
    pass within ``skip_within`` of the ray's origin o (the contact it starts from) are left
    out."""
    PA, PB, nv, _ = _pieces(scene)
    real = np.arange(PA.shape[1])[None, :] < nv[:, None]
    A, B = PA[real], PB[real]
    out = np.full(len(o), np.inf)
    far = 4.0 * scene.size + 2.0 * np.abs(o).max(initial=0.0)
    for i in range(len(o)):
        lo, hi = float(t0[i]), float(min(t1[i], far))
        P0, P1 = o[i] + lo * u[i], o[i] + hi * u[i]
        d1, d2, r = P1 - P0, B - A, P0 - A
        a, e, f = d1 @ d1, (d2 * d2).sum(1), r @ d1
        c, b = (d2 * r).sum(1), d2 @ d1
        den = a * e - b * b
        # closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9)
        s = np.clip(np.where(den > 1e-300, (b * c - f * e) / np.where(den > 1e-300, den, 1.0), 0.0), 0, 1)
        t = (b * s + c) / np.maximum(e, 1e-300)
        s = np.where(t < 0, np.clip(-f / a, 0, 1), np.where(t > 1, np.clip((b - f) / a, 0, 1), s))
        t = np.clip(t, 0, 1)
        dist = np.linalg.norm(P0 + s[:, None] * d1 - (A + t[:, None] * d2), axis=1)
        if skip_within > 0:
            w = o[i] - A
            k = np.clip((w * d2).sum(1) / np.maximum(e, 1e-300), 0, 1)
            dist = np.where(np.linalg.norm(w - k[:, None] * d2, axis=1) <= skip_within, np.inf, dist)
        out[i] = dist.min(initial=np.inf)
    return out


def box(center, size, rot_z=0.0):
    """Closed axis-box (8 vertices, 6 outward quads), rotated about Z."""
    cx, cy, cz = center
    sx, sy, sz = np.asarray(size, float) / 2
    V = np.array([[x, y, z] for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)], float)
    c, s = np.cos(rot_z), np.sin(rot_z)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    V = V @ R.T + np.array([cx, cy, cz])
    F = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    return V, F


def grid(x0, x1, y0, y1, z, n, up=True):
    """A z=const grid of n×n quads facing +Z (or −Z)."""
    xs, ys = np.linspace(x0, x1, n + 1), np.linspace(y0, y1, n + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    V = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], 1)
    F = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = i * (n + 1) + j, (i + 1) * (n + 1) + j, (i + 1) * (n + 1) + j + 1, i * (n + 1) + j + 1
            F.append([a, b, c, d] if up else [a, d, c, b])
    return V, F


def merge(*parts):
    """Concatenate (V, F) parts into one vertex array and face list."""
    Vs, Fs, off = [], [], 0
    for V, F in parts:
        Vs.append(np.asarray(V, float))
        Fs.extend([[i + off for i in f] for f in F])
        off += len(V)
    return np.concatenate(Vs), Fs


def cornell_box(n=8):
    """The Cornell box in metres: 0.55 m room, two boxes standing on the floor, a rectangular
    light 1 mm below the ceiling. Walls face inward. Returns (V, F, light corners)."""
    s = 0.55
    floor = grid(0, s, 0, s, 0.0, n, up=True)
    ceil = grid(0, s, 0, s, s, n, up=False)
    # walls as grids rotated into place
    def wall(axis, val, inward):
        V, F = grid(0, s, 0, s, 0.0, n, up=True)
        if axis == "x":     # plane x = val, normal ±x
            V = V[:, [2, 0, 1]] + [val, 0, 0]
        else:               # plane y = val, normal ±y
            V = V[:, [1, 2, 0]] + [0, val, 0]
        nrm = np.cross(V[F[0][1]] - V[F[0][0]], V[F[0][2]] - V[F[0][0]])
        want = {"x": np.array([1.0, 0, 0]), "y": np.array([0, 1.0, 0])}[axis] * inward
        if nrm @ want < 0:
            F = [f[::-1] for f in F]
        return V, F
    back = wall("y", s, -1)
    left = wall("x", 0.0, 1)
    right = wall("x", s, -1)
    short = box((0.185, 0.17, 0.0825), (0.165, 0.165, 0.165), np.radians(-17))
    tall = box((0.368, 0.351, 0.165), (0.165, 0.165, 0.33), np.radians(17))
    V, F = merge(floor, ceil, back, left, right, short, tall)
    h = s - 0.001
    light = np.array([[0.213, 0.227, h], [0.213, 0.332, h], [0.343, 0.332, h], [0.343, 0.227, h]])
    return V, F, light
