"""The skeleton's 1-cells (paper §4.1–4.2; Durand et al. 1997): one-parameter families of
maximal free segments grazing a vertex and an edge (VE) or three edges (EEE), between 0-cells.

Every 0-cell lies on a few families, one per generator it can let go of: an E4 on the four
EEE families of three of its edges; a VEE (v, e1, e2) on VE(v, e1), VE(v, e2) and EEE(e1, e2,
e) for the edges e at v (the line leaves v along e); a VV (v, w) on VE(v, e) for the edges e at
w and VE(w, e) for those at v. A family is parameterized by the contact point on one edge: s
along e for VE, s along e1 for EEE (the line through e1(s) meeting the lines of e2 and e3).

Along a family the segment stays free and grazing until a 0-cell (another generator grazed) or
until the family stops being valid for a reason that no E4/VEE/VV describes: a contact running
off the end of its edge at a vertex that is not a generator (a block standing on the floor), or
the line turning into the plane of a face of one of its generators. Those are solved for in
closed form and, where a 1-cell ends on one, kept as a *boundary* 0-cell (kind "FACE", "END",
or "CROSS" where a contact passes through a face of an interpenetrating object), so that
every 1-cell has a 0-cell at each end: the skeleton is a graph. Families that end on one line
(two EEE families turning into one face's plane there, Durand's FEE) end on one boundary 0-cell
(``core.skeleton._join_boundary_cells``). A line that meets and grazes
the generators of an E4, VEE or VV but was rejected as a 0-cell because a feature it does not
graze lies within ε of its span, or a face meets it at a contact, is still where its
families' validity can change: it is a breakpoint too, and a 1-cell ending there gets a
boundary 0-cell of kind "NEAR".

Validity is constant between consecutive breakpoints (they are every place where it can
change), so one line in the middle of each interval decides it. A 1-cell (VE or EEE) is
further cut where an end of its segments leaves its blocker face, across an edge of it or onto
a face that meets it (:func:`blocker_splits`; a "BLOCK" 0-cell), so that each 1-cell lies
between one pair of faces, as the paper's VE half-cells do (§4.1). For VE the exit is where
the plane through v and a boundary line meets e (linear in s); for EEE it is a root of a cubic
in s (the family's line meeting a fourth line, :func:`_eee_face_exits`).

EEE orientation (§4.2): ``orientation`` holds sgn(de2/de1) and sgn(de3/de1) by forward
differences of the contact parameters at the middle of the cell.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from .generators import (_cross, _dot, _norm, _piece_sides, _unit, expand_ranges, overlapping_boxes, points_in_pieces,
                         polygon_boxes, unique_rows)
from .skeleton import (_Faces, _cell_lines, coincident_csr, _crossings_out, _far, _line_edge_closest, _line_segment_closest,
                       _first_ungrazed, _maximal_segments_rows, _pick_blockers, _ROWS, _support_span, _touches,
                       maximal_segments)
from .workers import join_columns, map_blocks, map_dealt, map_items, map_rows, n_threads

VE, EEE = 0, 1          # one_kind values, as VisibilitySkeleton.counts() names them


def _ve_lines(G, q, e, s):
    x = G.edge_a[e] + s[:, None] * (G.edge_b[e] - G.edge_a[e])
    return G.point_pos[q].copy(), _unit(x - G.point_pos[q])


def _eee_lines(G, e1, e2, e3, s):
    x = G.edge_a[e1] + s[:, None] * (G.edge_b[e1] - G.edge_a[e1])
    n2 = _cross(G.edge_a[e2] - x, G.edge_b[e2] - G.edge_a[e2])
    n3 = _cross(G.edge_a[e3] - x, G.edge_b[e3] - G.edge_a[e3])
    u = _cross(n2, n3)
    ok = np.linalg.norm(u, axis=1) > 1e-12 * np.linalg.norm(n2, axis=1) * np.linalg.norm(n3, axis=1)
    return x, _unit(u), ok


def family_lines(G, kind, sup, s):
    """Lines (o, u, ok) of families ``sup`` (M,3) joint ids at parameters s (M,)."""
    E = G.n_edges
    if kind == VE:
        o, u = _ve_lines(G, sup[:, 0] - E, sup[:, 1], s)
        return o, u, np.ones(len(s), bool)
    return _eee_lines(G, sup[:, 0], sup[:, 1], sup[:, 2], s)


def contact_params(G, sup, o, u, kind):
    """(M,3) parameter of each support edge's contact (along the edge, 0..1); points: 0.5."""
    E = G.n_edges
    out = np.full(sup.shape, 0.5)
    for k in range(3):
        g = sup[:, k]
        m = (g >= 0) & (g < E)
        if m.any():
            _, sp, _ = _line_edge_closest(G, o[m], u[m], g[m])
            out[m, k] = sp
    return out


def valid_lines(G, faces, sup, o, u, eps, step):
    """(valid (M,) bool, blockers (M,2)): the lines meet their support inside (edges by more
    than ε from their ends), graze it, and between the outer contacts cross no face and touch
    no feature they do not graze; and the blockers of the valid lines' maximal free segments
    (-1 elsewhere), as :func:`core.skeleton.maximal_segments` gives them. The features are
    touched up to the first crossings beyond the contacts: one query for both."""
    scene = faces.scene
    E = G.n_edges
    M = len(o)
    ok = np.ones(M, bool)
    t = np.full(sup.shape, np.nan)
    for k in range(sup.shape[1]):          # each generator tested on the lines that passed
        g = sup[:, k]                      # the ones before, tangency where the line meets it
        ise = (g >= 0) & (g < E) & ok
        isp = (g >= E) & ok
        if ise.any():
            i = np.flatnonzero(ise)
            tt, sp, dist = _line_edge_closest(G, o[i], u[i], g[i])
            L = G.edge_len[g[i]]
            good = (dist <= eps) & (sp * L > eps) & ((1 - sp) * L > eps)
            good[good] = G.edge_tangent(g[i[good]], u[i[good]])
            ok[i] &= good
            t[i, k] = tt
        if isp.any():
            i = np.flatnonzero(isp)
            w = G.point_pos[g[i] - E] - o[i]
            tt = (w * u[i]).sum(1)
            good = np.linalg.norm(w - tt[:, None] * u[i], axis=1) <= eps
            good[good] = G.point_tangent(g[i[good]] - E, u[i[good]])
            ok[i] &= good
            t[i, k] = tt
    idx = np.flatnonzero(ok)
    lo, hi = np.full(M, np.nan), np.full(M, np.nan)
    lo[idx], hi[idx] = np.nanmin(t[idx], 1), np.nanmax(t[idx], 1)
    if len(idx):
        ok[idx] &= faces.free_between(o[idx], u[idx], lo[idx], hi[idx], eps, step)
    idx = np.flatnonzero(ok)
    blockers = np.full((M, 2), -1, np.int64)
    if len(idx):
        crossings = _crossings_out(faces, scene, o[idx], u[idx], lo[idx], hi[idx], eps, step)
        L, J, T, Gz = _touches(G, o[idx], u[idx], eps,
                               t_range=(crossings[0][:, 0] - step, crossings[0][:, 1] + step))
        inside = (T > lo[idx][L] + step) & (T < hi[idx][L] - step) & ~Gz
        bad = np.zeros(len(idx), bool)
        np.logical_or.at(bad, L[inside], True)
        ok[idx[bad]] = False
        if (~bad).any():
            keep = np.flatnonzero(~bad)
            remap = np.full(len(idx), -1)
            remap[keep] = np.arange(len(keep))
            m = remap[L] >= 0
            i = idx[keep]
            _, blockers[i] = _maximal_segments_rows(
                G, faces, scene, o[i], u[i], lo[i], hi[i], (remap[L[m]], J[m], T[m], Gz[m]), eps, step,
                (crossings[0][keep], crossings[1][keep]), _far(scene, o[i]))
    return ok, blockers


def _csr(keys, n):
    """Row pointers (n+1,) of ``keys`` (sorted, in 0..n-1)."""
    return np.searchsorted(keys, np.arange(n + 1))


def _expand(ptr, rows):
    """For each query row r, every index in ptr[r]..ptr[r+1]: (query position, index)."""
    return expand_ranges(ptr[rows], ptr[rows + 1])


def _star(G):
    """Generator edges at each point, as CSR: (ptr (Q+1,), edges)."""
    e = np.flatnonzero(G.edge_generator)
    q = G.edge_p[e].ravel()
    e = np.repeat(e, 2)
    order = np.lexsort((e, q))
    return _csr(q[order], G.n_points), e[order]


def _flat_generators(generators):
    """Generators of every 0-cell (a list of arrays) flattened: (cell, joint id), in cell order."""
    n = np.array([len(g) for g in generators], np.int64)
    g = np.concatenate(generators).astype(np.int64) if len(n) else np.zeros(0, np.int64)
    return np.repeat(np.arange(len(n)), n), g


def _codes(G, kind, sup):
    """One int64 per family (kind (M,), support (M,3) joint ids, EEE sorted, VE padded -1)."""
    J = G.n_edges + G.n_points
    E = G.n_edges
    ve = sup[:, 0] * J + sup[:, 1]
    eee = J * J + (sup[:, 0] * E + sup[:, 1]) * E + sup[:, 2]
    return np.where(kind == VE, ve, eee)


def _body(G, g):
    E = G.n_edges
    return np.where(g >= E, G.point_convex[np.clip(g - E, 0, None)], G.edge_convex[np.clip(g, 0, E - 1)])


def _families_of_cells(G, sk, star):
    """The families (kind (F,), support (F,3)) through the non-degenerate 0-cells, unique and
    sorted (kind, then support). Two generators of one convex solid graze a common line only
    in one of its face planes, so a family of two such generators is never formed."""
    E = G.n_edges
    sptr, sedge = star
    cell, g = _flat_generators(sk.generators)
    keep = ~sk.degenerate[cell]
    cell, g = cell[keep], g[keep]
    n_pts = np.bincount(cell, weights=(g >= E), minlength=sk.n_zero_cells).astype(np.int64)
    rows = []

    def same_body(x, y):
        b = _body(G, x)
        return (b >= 0) & (b == _body(G, y))

    n_gen = np.bincount(cell, minlength=sk.n_zero_cells)
    # E4: the four triples
    c4 = np.flatnonzero((n_pts == 0) & (n_gen == 4))
    if len(c4):
        ed = np.sort(g[np.isin(cell, c4)].reshape(-1, 4), 1)
        for k in range(4):
            t = np.delete(ed, k, axis=1)
            rows.append(np.column_stack([np.full(len(t), EEE), t]))
    # VEE (q, e1, e2): VE (q, e) for e1, e2; EEE (e1, e2, e) for the generator edges e at q
    c1 = np.flatnonzero((n_pts == 1) & (n_gen == 3))
    if len(c1):
        sel = np.isin(cell, c1)
        cc, gg = cell[sel], g[sel]
        order = np.lexsort((gg >= E, cc))                      # per cell: edges, then the point
        gg = gg[order].reshape(-1, 3)
        e1, e2, q = gg[:, 0], gg[:, 1], gg[:, 2]
        for e in (e1, e2):
            ok = ~same_body(q, e)
            rows.append(np.column_stack([np.full(ok.sum(), VE), q[ok], e[ok], np.full(ok.sum(), -1)]))
        r, k = _expand(sptr, q - E)
        e = sedge[k]
        ok = (e != e1[r]) & (e != e2[r]) & ~same_body(e, e1[r]) & ~same_body(e, e2[r])
        t = np.sort(np.column_stack([e1[r[ok]], e2[r[ok]], e[ok]]), 1)
        rows.append(np.column_stack([np.full(len(t), EEE), t]))
    # VV (q, r): VE (q, e) for the edges e at r, and VE (r, e) for those at q
    c2 = np.flatnonzero((n_pts == 2) & (n_gen == 2))
    if len(c2):
        gg = np.sort(g[np.isin(cell, c2)].reshape(-1, 2), 1)
        for a, b in ((gg[:, 0], gg[:, 1]), (gg[:, 1], gg[:, 0])):
            r, k = _expand(sptr, b - E)
            e = sedge[k]
            ok = ~same_body(a[r], e)
            rows.append(np.column_stack([np.full(ok.sum(), VE), a[r[ok]], e[ok], np.full(ok.sum(), -1)]))
    if not rows:
        return np.zeros(0, np.int64), np.zeros((0, 3), np.int64)
    fam = unique_rows(np.concatenate(rows).astype(np.int64))
    return fam[:, 0].copy(), fam[:, 1:].copy()


def _cells_on_families(G, cell, g, n_cells, star, fam_code):
    """(family, cell) pairs: the cells (lines with generators: flat (cell, joint id) pairs in
    cell order, n_cells of them) lying on each family. A VE (q, e) holds the cells through q
    that imply e, an EEE the cells that imply its three edges; a cell implies its edges and the
    generator edges at its points."""
    E = G.n_edges
    sptr, sedge = star
    if not len(fam_code):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    isp = g >= E
    r, k = _expand(sptr, g[isp] - E)
    ic = np.concatenate([cell[~isp], cell[isp][r]])
    ie = np.concatenate([g[~isp], sedge[k]])
    code = np.unique(ic * E + ie)
    ic, ie = code // E, code % E                               # implied edges, sorted per cell
    iptr = _csr(ic, n_cells)
    order = np.argsort(fam_code)
    sorted_codes = fam_code[order]

    def lookup(codes):
        pos = np.clip(np.searchsorted(sorted_codes, codes), 0, max(len(sorted_codes) - 1, 0))
        hit = (sorted_codes[pos] == codes) if len(sorted_codes) else np.zeros(len(codes), bool)
        return order[pos], hit

    F, C = [], []
    # VE: each point of a cell with each edge it implies
    pc, pq = cell[isp], g[isp]
    r, k = _expand(iptr, pc)
    f, hit = lookup(_codes(G, np.full(len(r), VE), np.column_stack([pq[r], ie[k], np.full(len(r), -1)])))
    F.append(f[hit]), C.append(pc[r][hit])
    # EEE: every triple of implied edges (cells implying at most 12 edges)
    n = np.diff(iptr)
    for m in range(3, 13):
        cs = np.flatnonzero(n == m)
        if not len(cs):
            continue
        ed = ie[iptr[cs][:, None] + np.arange(m)[None]]         # (c, m), ascending
        tri = np.array(list(combinations(range(m), 3)))
        t = ed[:, tri].reshape(-1, 3)
        f, hit = lookup(_codes(G, np.full(len(t), EEE), t))
        F.append(f[hit]), C.append(np.repeat(cs, len(tri))[hit])
    return np.concatenate(F), np.concatenate(C)


def _pierce_points(G, scene, eps):
    """Where each generator edge passes through a face (objects that interpenetrate), as CSR
    over feature edges: (ptr (E+1,), points (k,3)). A contact sliding over such a point changes
    what blocks the span."""
    from .generators import inside_face_strictly
    Eg = np.flatnonzero(G.edge_generator)
    empty = (np.zeros(G.n_edges + 1, np.int64), np.zeros((0, 3)))
    if not len(Eg):
        return empty
    a, b = G.edge_a[Eg], G.edge_b[Eg]
    N, off = scene.piece_normals, scene.piece_offsets
    da = a @ N.T - off[None]
    db = b @ N.T - off[None]
    i, j = np.nonzero(((da > eps) & (db < -eps)) | ((da < -eps) & (db > eps)))
    if not len(i):
        return empty
    t = da[i, j] / (da[i, j] - db[i, j])
    x = a[i] + t[:, None] * (b[i] - a[i])
    ok = inside_face_strictly(scene, x, j, eps)
    e, x = Eg[i[ok]], x[ok]
    order = np.argsort(e, kind="stable")
    return _csr(e[order], G.n_edges), x[order]


# why a breakpoint is where it is, as a code that is also its rank when two coincide (FACE
# wins over CROSS over END, and a 0-cell's breakpoint, reason "", ranks last), and the kind of
# the boundary 0-cell a 1-cell ending there gets (a 0-cell's: END)
_REASON = {"FACE": 0, "CROSS": 1, "END": 2, "NEAR": 3, "": 4}
_REASON_NAME = np.array(["FACE", "CROSS", "END", "NEAR", "END"])


def _lexsort_by_family(last, mid, fam, F):
    """``np.lexsort((last, mid, fam))`` for family ids fam in [0, F): the rows of contiguous
    ranges of families are sorted on the threads, each range on its own (lexsort is stable, so
    the order is the same)."""
    k = n_threads()
    if k <= 1 or len(fam) < (1 << 20):
        return np.lexsort((last, mid, fam))
    part = np.searchsorted(np.linspace(0, F, k + 1)[1:-1], fam, side="right")
    rows = [np.flatnonzero(part == p_) for p_ in range(k)]
    return np.concatenate(map_items(lambda i: i[np.lexsort((last[i], mid[i], fam[i]))], rows))


def build_one_cells(G, sk, scene, eps, progress=None):
    """1-cells of the skeleton ``sk`` (its 0-cells, with generators ``G``). Returns a dict of
    arrays (see :class:`core.skeleton.VisibilitySkeleton` ``one_*``; ``blockers`` at each
    cell's middle where that is an interval's middle line, -2 where not known) and the boundary 0-cells
    to append, as a dict of arrays: ``kind`` (names), ``point``, ``dir``, ``support`` (N,3)."""
    E = G.n_edges
    faces = _Faces(scene)
    step = 10.0 * eps
    star = _star(G)
    fam_kind, fam_sup = _families_of_cells(G, sk, star)
    F = len(fam_kind)
    if not F:                                   # no 0-cell lets go of a generator
        z = np.zeros(0, np.int64)
        return ({"kind": z, "support": np.zeros((0, 3), np.int64), "s": np.zeros((0, 2)),
                 "ends": np.zeros((0, 2), np.int64), "orientation": np.zeros((0, 2), np.int64),
                 "blockers": np.zeros((0, 2), np.int64)},
                {"kind": np.zeros(0, "<U5"), "point": np.zeros((0, 3)), "dir": np.zeros((0, 3)),
                 "support": np.zeros((0, 3), np.int64)})
    pptr, ppts = _pierce_points(G, scene, eps)
    # the edge that carries each family's parameter: VE its edge, EEE its first edge
    pe = np.where(fam_kind == VE, fam_sup[:, 1], fam_sup[:, 0])
    pa, pb = G.edge_a[pe], G.edge_b[pe]
    BF, BS, BZ, BR = [], [], [], []          # breakpoints: family, s, 0-cell (-1), reason code

    def add(bf_, bs_, bz_, br_, f, s_, z, reason):
        """Append breakpoints (families f, parameters s_, 0-cell z or -1, reason) to the lists
        bf_, bs_, bz_, br_, dropping those whose parameter is not finite."""
        f = np.asarray(f, np.int64)
        s_ = np.asarray(s_, float)
        keep = np.isfinite(s_)
        bf_.append(f[keep]), bs_.append(s_[keep])
        bz_.append(np.broadcast_to(np.asarray(z, np.int64), f.shape)[keep])
        br_.append(np.full(keep.sum(), _REASON[reason], np.int8))

    codes = _codes(G, fam_kind, fam_sup)
    on_f, on_c = _cells_on_families(G, *_flat_generators(sk.generators), sk.n_zero_cells, star, codes)
    if len(on_f):
        _, sp, _ = _line_segment_closest(sk.line_point[on_c], sk.line_dir[on_c], pa[on_f], pb[on_f])
        add(BF, BS, BZ, BR, on_f, sp, on_c, "")
    near = getattr(sk, "_near", None)
    if near is not None and len(near[0]):
        Sn, no, nu = near                                  # generators (M,4), -1 padded; lines
        r, k = np.nonzero(Sn >= 0)
        near_f, near_c = _cells_on_families(G, r, Sn[r, k], len(Sn), star, codes)
        if len(near_f):
            _, sp, _ = _line_segment_closest(no[near_c], nu[near_c], pa[near_f], pb[near_f])
            add(BF, BS, BZ, BR, near_f, sp, -1, "NEAR")
    add(BF, BS, BZ, BR, np.arange(F), np.zeros(F), -1, "END")
    add(BF, BS, BZ, BR, np.arange(F), np.ones(F), -1, "END")
    # contacts passing through a face (interpenetrating objects), on the parameter edge
    r, k = _expand(pptr, pe)
    if len(r):
        d = pb[r] - pa[r]
        add(BF, BS, BZ, BR, r, ((ppts[k] - pa[r]) * d).sum(1) / (d * d).sum(1), -1, "CROSS")
    ve = np.flatnonzero(fam_kind == VE)
    if len(ve):
        # VE: the line through v turning into the plane of one of v's faces
        q = fam_sup[ve, 0] - E
        n = G.sec_n[q]                                            # (m,K,3)
        val = G.sec_valid[q]
        p = G.point_pos[q]
        den = np.einsum("mkj,mj->mk", n, pb[ve] - pa[ve])
        num = np.einsum("mkj,mj->mk", n, p - pa[ve])
        with np.errstate(divide="ignore", invalid="ignore"):
            s_ = np.where(val & (np.abs(den) > 1e-15), num / den, np.nan)
        r, k = np.nonzero((s_ > 0) & (s_ < 1))
        add(BF, BS, BZ, BR, ve[r], s_[r, k], -1, "FACE")
    ee_all = np.flatnonzero(fam_kind == EEE)
    n_ef = np.array([len(x) for x in G.edge_faces], np.int64)
    fptr = np.concatenate([[0], np.cumsum(n_ef)])
    fidx = np.concatenate(G.edge_faces).astype(np.int64) if len(n_ef) else np.zeros(0, np.int64)

    def eee_breaks(sl):
        """The closed-form breakpoints of the EEE families ee_all[sl], as lists (family, s,
        0-cell, reason) like BF, BS, BZ, BR."""
        ee = ee_all[sl]
        e1, e2, e3 = fam_sup[ee, 0], fam_sup[ee, 1], fam_sup[ee, 2]
        a, b = pa[ee], pb[ee]
        out = ([], [], [], [])

        def meet_e1_through(x, ej, rows):
            """s on e1 of the line through point x (M,3) meeting the line of edge ej."""
            m = _cross(G.edge_a[ej] - x, G.edge_b[ej] - x)
            den = (m * (b[rows] - a[rows])).sum(1)
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(np.abs(den) > 1e-15, (m * (x - a[rows])).sum(1) / den, np.nan)

        rows = np.arange(len(ee))
        # the contact on e2 or e3 reaching an end of its edge (or a face it passes through)
        for ek, ej in ((e2, e3), (e3, e2)):
            for x in (G.edge_a[ek], G.edge_b[ek]):
                s_ = meet_e1_through(x, ej, rows)
                ok = (s_ > 0) & (s_ < 1)
                add(*out, ee[ok], s_[ok], -1, "END")
            r, k = _expand(pptr, ek)
            if len(r):
                s_ = meet_e1_through(ppts[k], ej[r], r)
                ok = (s_ > 0) & (s_ < 1)
                add(*out, ee[r[ok]], s_[ok], -1, "CROSS")
        # the line turning into a face plane of e1, e2 or e3: through the points where that
        # plane meets the other two support lines
        for ek, o1, o2 in ((e1, e2, e3), (e2, e1, e3), (e3, e1, e2)):
            R, k = _expand(fptr, ek)
            if not len(R):
                continue
            FC = fidx[k]
            n, off = scene.face_normals[FC], scene.face_offsets[FC]
            pts = []
            for eo in (o1[R], o2[R]):
                d = G.edge_b[eo] - G.edge_a[eo]
                den = (n * d).sum(1)
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = np.where(np.abs(den) > 1e-15, (off - (n * G.edge_a[eo]).sum(1)) / den, np.nan)
                pts.append(G.edge_a[eo] + t[:, None] * d)
            ok = np.isfinite(pts[0]).all(1) & np.isfinite(pts[1]).all(1)
            ok &= np.linalg.norm(pts[1] - pts[0], axis=1) > eps
            if not ok.any():
                continue
            R, p0, p1 = R[ok], pts[0][ok], pts[1][ok]
            _, sp, _ = _line_segment_closest(p0, _unit(p1 - p0), a[R], b[R])
            good = (sp > 0) & (sp < 1)
            add(*out, ee[R[good]], sp[good], -1, "FACE")
        return out

    for part in map_rows(eee_breaks, len(ee_all), min_rows=16384):
        for acc, got in zip((BF, BS, BZ, BR), part):
            acc.extend(got)
    if progress:
        progress(0.3)
    bf, bs, bz = np.concatenate(BF), np.concatenate(BS), np.concatenate(BZ)
    breason = np.concatenate(BR)
    order = _lexsort_by_family(bz < 0, bs, bf, F)
    bf, bs, bz, breason = bf[order], bs[order], bz[order], breason[order]
    # merge breakpoints closer than the tolerance: a 0-cell wins over a closed-form limit, and
    # of two limits that coincide (an edge piercing a face of another generator's solid is
    # also where the line turns into that face's plane) FACE wins over CROSS over END, so the
    # name does not depend on rounding
    tol_s = 1e-9
    new_run = np.concatenate([[True], (bf[1:] != bf[:-1]) | (bs[1:] - bs[:-1] > tol_s)])
    run = np.cumsum(new_run) - 1
    pick = np.lexsort((np.arange(len(run)), breason, bz < 0, run))     # the code is the rank
    first = np.concatenate([[True], run[pick][1:] != run[pick][:-1]])
    keep = np.sort(pick[first])
    bf, bs, bz, breason = bf[keep], bs[keep], bz[keep], breason[keep]
    # ---------------- validity of each interval, at its middle (the breakpoints are every
    # place where validity can change, so one line per interval decides it)
    same = bf[1:] == bf[:-1]
    i0 = np.flatnonzero(same)
    fam = bf[i0]
    P = 0.5 * (bs[i0] + bs[i0 + 1])
    valid = np.zeros(len(P), bool)
    # the blockers of each valid interval's middle line: a 1-cell of one interval (nearly all)
    # has that line in its middle, so its blockers come from the same touch query
    mid_blk = np.full((len(P), 2), -1, np.int64)

    def validity(sl):
        """(rows, valid, blockers) of the intervals in slice sl."""
        rows, vals, blks = [], [], []
        for kind in (VE, EEE):
            m = np.flatnonzero(fam_kind[fam[sl]] == kind) + sl.start
            if not len(m):
                continue
            sup = fam_sup[fam[m]]
            o, u, ok = family_lines(G, kind, sup, P[m])
            supp = sup[:, :2] if kind == VE else sup
            v = np.zeros(len(m), bool)
            b = np.full((len(m), 2), -1, np.int64)
            if ok.any():
                v[ok], b[ok] = valid_lines(G, faces, supp[ok], o[ok], u[ok], eps, step)
            rows.append(m), vals.append(v), blks.append(b)
        return rows, vals, blks

    chunk = 50_000
    for rows, vals, blks in map_items(validity, [slice(c0, c0 + chunk) for c0 in range(0, len(P), chunk)],
                                      done=lambda f: progress and progress(0.3 + 0.5 * f)):
        for m, v, b in zip(rows, vals, blks):
            valid[m] = v
            mid_blk[m] = b
    if progress:
        progress(0.8)
    # ---------------- runs of valid intervals, joined across breakpoints that are not 0-cells
    cont = np.zeros(len(i0), bool)
    cont[1:] = valid[1:] & valid[:-1] & (fam[1:] == fam[:-1]) & (i0[1:] == i0[:-1] + 1) & (bz[i0[1:]] < 0)
    # across a FACE limit (the line in the plane of a face of a generator, valid on both sides:
    # an open surface's border seen from either side, or a vertex's face plane outside its
    # solid) the segment's end can jump: where that face runs on past the contact, the line
    # just to one side of its plane crosses the face beyond it. The two sides are joined only
    # where the lines a little way to either side (2 % of the shorter interval, so that a
    # crossing near the face's rim is still confirmed) have the same blockers, or blockers in
    # one plane (the tiles of a subdivided wall: the end only moves on)
    fj = np.flatnonzero(cont & (breason[i0] == _REASON["FACE"]))
    if len(fj):
        sb = bs[i0[fj]]
        h = 0.02 * np.minimum(sb - bs[i0[fj - 1]], bs[i0[fj] + 1] - sb)
        k = np.concatenate([fj - 1, fj])
        o_, u_, sup_ = _cell_lines(G, fam_kind[fam[k]], fam_sup[fam[k]], np.concatenate([sb - h, sb + h]))
        lo_, hi_ = _support_span(G, sup_, o_, u_)
        _, blk = maximal_segments(G, faces, scene, o_, u_, lo_, hi_, None, eps, step)
        b0, b1 = blk[:len(fj)], blk[len(fj):]
        n0, n1 = scene.face_normals[np.maximum(b0, 0)], scene.face_normals[np.maximum(b1, 0)]
        d0, d1 = scene.face_offsets[np.maximum(b0, 0)], scene.face_offsets[np.maximum(b1, 0)]
        coplanar = (b0 >= 0) & (b1 >= 0) & (_dot(n0, n1) > 1 - 1e-9) & (np.abs(d0 - d1) <= eps)
        same = ((b0 == b1) | coplanar).all(1)
        cont[fj[~same]] = False
    first = np.flatnonzero(valid & ~cont)
    last = np.flatnonzero(valid & ~np.concatenate([cont[1:], [False]]))
    cf, b0, b1 = fam[first], i0[first], i0[last] + 1
    C = len(cf)
    # ends that are not 0-cells become boundary 0-cells (one per breakpoint)
    bp = np.stack([b0, b1], 1)
    need = bz[bp] < 0
    nb = np.unique(bp[need])
    ends = np.where(need, sk.n_zero_cells + np.searchsorted(nb, bp), bz[bp])
    nf, ns = bf[nb], bs[nb]
    bo, bu = np.zeros((len(nb), 3)), np.zeros((len(nb), 3))
    for kind in (VE, EEE):
        m = fam_kind[nf] == kind
        if m.any():
            bo[m], bu[m], _ = family_lines(G, kind, fam_sup[nf[m]], ns[m])
    new_cells = {"kind": _REASON_NAME[breason[nb]], "point": bo, "dir": bu,
                 "support": fam_sup[nf]}
    one = {
        "kind": fam_kind[cf],
        "support": fam_sup[cf].reshape(C, 3),
        "s": np.stack([bs[b0], bs[b1]], 1).reshape(C, 2),
        "ends": ends.reshape(C, 2).astype(np.int64),
        # the blockers at the middle, where it is an interval's middle line (-2: not known)
        "blockers": np.where((first == last)[:, None], mid_blk[first], -2).reshape(C, 2),
    }
    # orientation of the EEE cells (VE cells have none: 0), by a forward difference at the middle
    orient = np.zeros((C, 2), np.int64)
    m = np.flatnonzero(one["kind"] == EEE)
    if len(m):
        sup_m, s_m = one["support"][m], one["s"][m]

        def part(sl):
            sup, s_ = sup_m[sl], s_m[sl]
            smid = s_.mean(1)
            h = 1e-3 * np.maximum(s_[:, 1] - s_[:, 0], 1e-12)
            o0, u0, _ = family_lines(G, EEE, sup, smid)
            o1, u1, _ = family_lines(G, EEE, sup, smid + h)
            d = contact_params(G, sup, o1, u1, EEE) - contact_params(G, sup, o0, u0, EEE)
            # a contact that does not move (the family turns about a point of that edge) has
            # no orientation: 0
            return (np.where(np.abs(d[:, 1:]) > 1e-10, np.sign(d[:, 1:] * d[:, :1]), 0).astype(np.int64),)

        orient[m] = join_columns(map_rows(part, len(m), min_rows=16384))[0]
    one["orientation"] = orient
    return one, new_cells


# ---------------------------------------------------------------------------- VE cells by blocker
def _face_loops(scene):
    """Every face's vertex loop, padded: positions (F,K,3) and counts (F,)."""
    nv = np.array([len(f) for f in scene.faces], np.int64)
    K = int(nv.max(initial=3))
    flat = np.concatenate(scene.faces).astype(np.int64)
    start = np.cumsum(nv) - nv
    idx = np.repeat(flat[start][:, None], K, 1)          # padding repeats the first corner
    row = np.repeat(np.arange(len(nv)), nv)
    idx[row, np.arange(len(flat)) - start[row]] = flat
    return scene.vertices[idx], nv


def _walk_polygons(scene):
    """The polygons an end of a segment is walked on, one per convex piece (indexed like the
    pieces): a face that is one piece keeps its own loop and plane; each piece of a face split
    into several has its own. In a build those are non-convex planar faces (build_skeleton
    splits non-planar ones into faces first); on a scene with a non-planar face an end
    crossing the crease between two of its pieces leaves one plane for the other. Returns
    (loops (P,K,3), counts (P,), normals (P,3), offsets (P,))."""
    FL, fnv = _face_loops(scene)
    pf = scene.piece_face
    single = np.bincount(pf, minlength=scene.n_faces)[pf] == 1
    K = max(FL.shape[1], scene.piece_verts.shape[1])
    loops = np.zeros((len(pf), K, 3))
    nv = np.where(single, fnv[pf], scene.piece_nv)
    loops[single, :FL.shape[1]] = FL[pf[single]]
    sp = np.flatnonzero(~single)
    loops[sp, :scene.piece_verts.shape[1]] = scene.piece_verts[sp]
    # padding repeats the first corner, as in the face loops
    pad = np.arange(K)[None, :] >= nv[:, None]
    loops = np.where(pad[..., None], loops[:, :1], loops)
    normals = np.where(single[:, None], scene.face_normals[pf], scene.piece_normals)
    offsets = np.where(single, scene.face_offsets[pf], scene.piece_offsets)
    return loops, nv, normals, offsets


def _face_contacts(scene, tol, walk):
    """Convex pieces of other faces that meet each walk polygon (:func:`_walk_polygons`; touch
    it or pass through it), as CSR over pieces: (ptr (P+1,), pieces). Where the end of a
    segment running on a face reaches such a piece, the piece may take over as the blocker (a
    block standing on the floor, two boxes that interpenetrate)."""
    P, nv, wn, wo = walk
    wface = scene.piece_face
    real = np.arange(P.shape[1])[None] < nv[:, None]
    flo, fhi = polygon_boxes(P, nv)
    pv, pnv = scene.piece_verts, scene.piece_nv
    preal = np.arange(pv.shape[1])[None] < pnv[:, None]
    plo, phi = polygon_boxes(pv, pnv)
    # the boxes that meet, within tol (a subdivided room's tiles meet their neighbours only)
    F, Pc = overlapping_boxes(flo - tol, fhi + tol, plo, phi)

    def block(r0, b):
        f, p = F[r0:r0 + b], Pc[r0:r0 + b]
        keep = scene.piece_face[p] != wface[f]
        f, p = f[keep], p[keep]
        # the piece's corners reach the polygon's plane from both sides (or touch it), and the
        # polygon's corners reach the piece's plane: the two meet
        dp = np.einsum("mkj,mj->mk", pv[p], wn[f]) - wo[f][:, None]
        dp = np.where(preal[p], dp, np.nan)
        df = np.einsum("mkj,mj->mk", P[f], scene.piece_normals[p]) - scene.piece_offsets[p][:, None]
        df = np.where(real[f], df, np.nan)
        meet = ((np.nanmin(dp, 1) <= tol) & (np.nanmax(dp, 1) >= -tol)
                & (np.nanmin(df, 1) <= tol) & (np.nanmax(df, 1) >= -tol))
        # coplanar pieces take over only across the face's own boundary (handled there)
        meet &= np.abs((wn[f] * scene.piece_normals[p]).sum(1)) < 1 - 1e-12
        return f[meet], p[meet]

    z = np.zeros(0, np.int64)
    f, p = join_columns(map_blocks(block, len(F), 1_000_000), (z, z))
    order = np.lexsort((p, f))
    return _csr(f[order], len(P)), p[order]


class _NearestExits:
    """:class:`_NearestExit` towards each of several limits from one s_from (the two ways
    from a cell's middle): offered parameters go to each; ``out`` is the tuple of theirs,
    ``at_start`` as each part's (they share s_from)."""

    def __init__(self, s_from, s_tos):
        self.parts = [_NearestExit(s_from, t) for t in s_tos]

    def between(self, rows, s):
        """Where s may be offered: strictly between the row's s_from and one of its limits, or
        at s_from (within the margin)."""
        ok = self.parts[0].between(rows, s)
        for p_ in self.parts[1:]:
            ok |= p_.between(rows, s)
        return ok

    def offer(self, rows, s, ok):
        for p_ in self.parts:
            p_.offer(rows, s, ok)

    @property
    def out(self):
        return tuple(p_.out for p_ in self.parts)

    @property
    def at_start(self):
        return self.parts[0].at_start


def _nearest(s_from, s_to):
    """A :class:`_NearestExits` when s_to is a tuple of limits, else a :class:`_NearestExit`."""
    return _NearestExits(s_from, s_to) if isinstance(s_to, tuple) else _NearestExit(s_from, s_to)


_AT = 1e-9                        # an exit this close (in s) to where a walk starts is at it


class _NearestExit:
    """Per row, the nearest offered parameter strictly between s_from and s_to (NaN for none),
    as the face exits collect them; ``at_start``, an offered one within ``_AT`` of s_from (NaN
    for none): the end is on the face's rim there (a cell's middle line through an edge)."""

    def __init__(self, s_from, s_to):
        self.s_from, self.s_to = s_from, s_to
        self.dirn = np.sign(s_to - s_from)
        self.best = np.full(len(s_from), np.inf)
        self.out = np.full(len(s_from), np.nan)
        self.at_start = np.full(len(s_from), np.nan)

    def _strictly(self, rows, s):
        dirn = self.dirn[rows]
        return ((s - self.s_from[rows]) * dirn > _AT) & ((self.s_to[rows] - s) * dirn > _AT)

    def between(self, rows, s):
        """Where s may be offered: strictly between the row's s_from and s_to, or within
        ``_AT`` of s_from (NaN is neither)."""
        return self._strictly(rows, s) | (np.abs(s - self.s_from[rows]) <= _AT)

    def offer(self, rows, s, ok):
        at = ok & (np.abs(s - self.s_from[rows]) <= _AT)
        self.at_start[rows[at]] = s[at]
        ok = ok & self._strictly(rows, s)
        rows, s = rows[ok], s[ok]
        d = (s - self.s_from[rows]) * self.dirn[rows]
        np.minimum.at(self.best, rows, d)
        win = d <= self.best[rows]
        self.out[rows[win]] = s[win]


def _face_sides(loops, face, scene):
    """The boundary edges of each row's walk polygon (a piece index), and the sides of the
    pieces of other faces that coincide with it (:func:`core.skeleton.coincident_csr`): where
    the end enters or leaves one, the face seen there may change (the one met from its front
    is seen). (row, start corner, end corner) flat."""
    P, nv = loops[:2]
    K = P.shape[1]
    rows = np.repeat(np.arange(len(face)), K)
    k = np.tile(np.arange(K), len(face))
    real = k < nv[face[rows]]
    rows, k = rows[real], k[real]
    out = [(rows, P[face[rows], k], P[face[rows], (k + 1) % nv[face[rows]]])]
    ptr, other = coincident_csr(scene)
    if len(other):
        r, j = expand_ranges(ptr[face], ptr[face + 1])
        if len(r):
            g = other[j]
            pv, pnv = scene.piece_verts, scene.piece_nv
            Kp = pv.shape[1]
            r, k = np.repeat(r, Kp), np.tile(np.arange(Kp), len(g))
            g = np.repeat(g, Kp)
            real = k < pnv[g]
            r, k, g = r[real], k[real], g[real]
            out.append((r, pv[g, k], pv[g, (k + 1) % pnv[g]]))
    return tuple(np.concatenate(x) for x in zip(*out))


def _contact_planes(scene, loops, contacts, face):
    """The pieces of other faces that meet each row's walk polygon ``face`` (a piece index;
    :func:`_face_contacts`), flat: (row, piece, the polygon's normal and offset, the piece's
    normal and offset)."""
    cptr, cpieces = contacts
    rows, kk = _expand(cptr, face)
    g = cpieces[kk]
    return (rows, g, loops[2][face[rows]], loops[3][face[rows]],
            scene.piece_normals[g], scene.piece_offsets[g])


def _eee_contact_t(G, o, u, sup):
    """(M,3) t along EEE lines (o on e1, direction u) of their contacts with e1, e2, e3."""
    return np.stack([np.zeros(len(o))] + [_line_edge_closest(G, o, u, e)[0]
                                          for e in (sup[:, 1], sup[:, 2])], 1)


def _face_exits(G, scene, loops, contacts, q, e, face, side, s_from, s_to, eps, rim=False):
    """For VE families (point q, edge e) and the walk polygon ``face`` (a piece index, in
    ``loops`` from :func:`_walk_polygons`) at the ``side`` end (0: behind q, 1: beyond e), the
    nearest s strictly between s_from and s_to where the end of the line through q and e(s),
    running on the polygon's plane, may change face (NaN for none): it reaches the polygon's
    boundary (the ray meets the line of a boundary edge at a point of that edge), or a piece
    of another face that meets this one (the end on the polygon's plane reaches the piece's
    plane at a point of the piece). s_to may be a tuple of limits (both ways from s_from):
    then the result is the tuple of each one's nearest exit, found in one pass. rim: one more
    column, an exit within ``_AT`` of s_from (NaN for none), which the nearest exits leave
    out (the end is on the face's rim at s_from)."""
    v = G.point_pos[q]
    a, b = G.edge_a[e], G.edge_b[e]
    nearest = _nearest(s_from, s_to)

    def end_on_face(rows, s):
        """Where the line through q and e(s) meets the face's plane: (lam, point)."""
        w = a[rows] + s[:, None] * (b[rows] - a[rows]) - v[rows]
        fn, fo = loops[2][face[rows]], loops[3][face[rows]]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (fo - (fn * v[rows]).sum(1)) / (w * fn).sum(1)
        return lam, v[rows] + lam[:, None] * w

    def on_side(lam):
        return (lam < 0) if side == 0 else (lam > 1)

    # the face's boundary edges
    rows, p0, p1 = _face_sides(loops, face, scene)
    n = _cross(p0 - v[rows], p1 - v[rows])               # plane through q and the edge
    den = (n * (b[rows] - a[rows])).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(np.abs(den) > 1e-300, (n * (v[rows] - a[rows])).sum(1) / den, np.nan)
        lam, y = end_on_face(rows, s)
        d = p1 - p0
        tau = ((y - p0) * d).sum(1) / (d * d).sum(1)
    nearest.offer(rows, s, np.isfinite(s) & on_side(lam) & (tau >= -1e-9) & (tau <= 1 + 1e-9))
    # pieces of other faces that meet this one
    rows, g, fn, fo, gn, go = _contact_planes(scene, loops, contacts, face)
    if len(rows):
        vv = v[rows]
        w0, dd = a[rows] - vv, b[rows] - a[rows]
        cF, cg = fo - (fn * vv).sum(1), go - (gn * vv).sum(1)
        num = cg * (fn * w0).sum(1) - cF * (gn * w0).sum(1)
        den = cF * (gn * dd).sum(1) - cg * (fn * dd).sum(1)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(np.abs(den) > 1e-300, num / den, np.nan)
            lam, y = end_on_face(rows, s)
        ok = np.isfinite(s) & on_side(lam) & np.isfinite(y).all(1) & nearest.between(rows, s)
        ok[ok] = points_in_pieces(scene, y[ok], g[ok], 10 * eps)
        nearest.offer(rows, s, ok)
    return _exits_out(nearest, rim)


def _exits_out(nearest, rim):
    """The face exits' result: ``nearest.out``, and with ``rim`` its ``at_start`` after it
    (one more column)."""
    if not rim:
        return nearest.out
    out = nearest.out
    return (*out, nearest.at_start) if isinstance(out, tuple) else (out, nearest.at_start)


def _cubic_roots_between(c, lo, hi, split=None, iters=64):
    """Real roots of c[:,0] + c[:,1] s + c[:,2] s² + c[:,3] s³ strictly inside (lo, hi): (row,
    s) flat arrays. The critical points cut (lo, hi) into monotonic pieces; a piece whose ends
    differ in sign holds one root, found by the Illinois method (regula falsi that halves the
    weight of an end kept twice), which keeps the bracket and stops when it is a few ulps wide.
    A polynomial that vanishes identically has none listed. split (per row, optional) is one
    more knot: the roots on either side of it are those of (lo, split) and (split, hi) each
    (a root at split itself is in neither)."""
    # critical points: roots of 3 c3 s² + 2 c2 s + c1 inside (lo, hi)
    A, B, C = 3 * c[:, 3], 2 * c[:, 2], c[:, 1]
    disc = B * B - 4 * A * C
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        q = -0.5 * (B + np.copysign(sq, B))
        r1 = np.where(A != 0, q / A, np.where(B != 0, -C / B, np.nan))
        r2 = np.where(q != 0, C / q, np.nan)
    r1 = np.where(disc >= 0, r1, np.nan)
    r2 = np.where((disc >= 0) & (A != 0), r2, np.nan)
    inner = np.stack([r1, r2], 1)
    inner = np.where((inner > lo[:, None]) & (inner < hi[:, None]), inner, np.nan)
    cols = [lo, inner, hi]
    if split is not None:
        cols.insert(2, np.where((split > lo) & (split < hi), split, np.nan))
    knots = np.sort(np.column_stack(cols), 1)                        # NaN last
    rows, roots = [], []
    live = np.abs(c).max(1) > 0
    for k in range(knots.shape[1] - 1):
        a, b = knots[:, k], knots[:, k + 1]
        r = np.flatnonzero(np.isfinite(a) & np.isfinite(b) & live)
        if not len(r):
            continue
        cr = c[r]
        f = lambda s_: ((cr[:, 3] * s_ + cr[:, 2]) * s_ + cr[:, 1]) * s_ + cr[:, 0]
        a, b = a[r], b[r]
        fa, fb = f(a), f(b)
        m = np.sign(fa) * np.sign(fb) < 0
        r, cr, a, b, fa, fb = r[m], cr[m], a[m], b[m], fa[m], fb[m]
        side = np.zeros(len(r), np.int8)
        root = np.full(len(r), np.nan)
        # each row stops on its own (batch-independent); the rows still going are kept
        # compact, since most stop within a few steps
        at = np.arange(len(r))
        for _ in range(iters):                # (f reads cr, kept compact with the rest)
            x = (a * fb - b * fa) / (fb - fa)
            x = np.where((x > a) & (x < b), x, 0.5 * (a + b))
            fx = f(x)
            left = np.sign(fx) == np.sign(fa)                     # the root is in (x, b)
            a, fa = np.where(left, x, a), np.where(left, fx, fa)
            b, fb = np.where(left, b, x), np.where(left, fb, fx)
            # Illinois: halve the weight of the end that stayed twice in a row
            fb = np.where(left & (side == 1), 0.5 * fb, fb)
            fa = np.where(~left & (side == -1), 0.5 * fa, fa)
            side = np.where(left, 1, -1).astype(np.int8)
            hit = fx == 0
            root[at[hit]] = x[hit]
            conv = ~hit & ((b - a) <= 4e-16 * np.maximum(np.abs(a), np.abs(b)) + 1e-300)
            root[at[conv]] = 0.5 * (a[conv] + b[conv])
            go = ~(hit | conv)
            if not go.all():
                at, cr, a, b, fa, fb, side = at[go], cr[go], a[go], b[go], fa[go], fb[go], side[go]
            if not len(at):
                break
        root[at] = 0.5 * (a + b)
        rows.append(r), roots.append(root)
    if not rows:
        return np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(rows), np.concatenate(roots)


def _eee_face_exits(G, scene, loops, contacts, sup, face, side, s_from, s_to, eps, rim=False):
    """:func:`_face_exits` for EEE families sup (M,3) edges: the line through e1(s) meeting
    e2 and e3 meets a fourth line (a boundary edge of the face, or the line where the face's
    plane meets the plane of a piece that meets it) where the planes through e1(s) and e2, e3
    and that line share a line: det[n2(s), n3(s), n4(s)] = 0 with n_j(s) = (a_j − e1(s)) × d_j,
    a cubic in s (:func:`_cubic_roots_between`). Kept where that meeting point lies on the
    edge (or in the piece) and beyond the contacts on the ``side`` end. s_to may be a tuple
    of limits, as there; the cubic's roots are bracketed with s_from as one more knot, so each
    way's roots are those of a pass of its own, bit for bit."""
    e1, e2, e3 = sup[:, 0], sup[:, 1], sup[:, 2]
    a1, d1 = G.edge_a[e1], G.edge_b[e1] - G.edge_a[e1]
    nearest = _nearest(s_from, s_to)
    lims = s_to if isinstance(s_to, tuple) else (s_to,)
    lo, hi = s_from, s_from
    for t_ in lims:
        lo, hi = np.minimum(lo, t_), np.maximum(hi, t_)
    split = s_from if len(lims) > 1 else None
    # n2, n3 = c - s m
    cm = []
    for e in (e2, e3):
        d = G.edge_b[e] - G.edge_a[e]
        cm.append((_cross(G.edge_a[e] - a1, d), _cross(d1, d)))

    def meets(rows, p, dl):
        """Every root: (its input position, family row, s, meeting point, its parameter along
        dl, ok)."""
        (c2, m2), (c3, m3) = ((c_[rows], m_[rows]) for c_, m_ in cm)
        cl, ml = _cross(p - a1[rows], dl), _cross(d1[rows], dl)
        # det[c2 - s m2, c3 - s m3, cl - s ml], each term a·(b × c)
        x1, x2, x3, x4 = _cross(c3, cl), _cross(m3, cl), _cross(c3, ml), _cross(m3, ml)
        coef = np.stack([_dot(c2, x1),
                         -(_dot(m2, x1) + _dot(c2, x2) + _dot(c2, x3)),
                         _dot(m2, x2) + _dot(m2, x3) + _dot(c2, x4),
                         -_dot(m2, x4)], 1)
        pos, s_ = _cubic_roots_between(coef, lo[rows], hi[rows], None if split is None else split[rows])
        rows, p, dl = rows[pos], p[pos], dl[pos]
        o, u, ok = _eee_lines(G, e1[rows], e2[rows], e3[rows], s_)
        # the meeting point: closest point of the line (p, dl) to the family's line
        w = p - o
        b_, dd = _dot(u, dl), _dot(dl, dl)
        den = dd - b_ * b_
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = (b_ * _dot(w, u) - _dot(w, dl)) / den
        y = p + tau[:, None] * dl
        ok &= np.isfinite(tau) & (np.abs(den) > 1e-12 * dd)
        ok &= _norm(_cross(y - o, u)) <= 10 * eps           # a root, not an artefact
        # beyond the contacts on this side
        ty = _dot(y - o, u)
        tc = _eee_contact_t(G, o, u, sup[rows])
        ok &= (ty < tc.min(1)) if side == 0 else (ty > tc.max(1))
        return pos, rows, s_, y, tau, ok

    # the face's boundary edges
    rows, p0, p1 = _face_sides(loops, face, scene)
    _, r, s_, _, tau, ok = meets(rows, p0, p1 - p0)
    nearest.offer(r, s_, ok & (tau >= -1e-9) & (tau <= 1 + 1e-9))
    # pieces of other faces that meet this one: the line where the two planes meet
    rows, g, fn, fo, gn, go = _contact_planes(scene, loops, contacts, face)
    if len(rows):
        dl = _cross(fn, gn)
        dd = _dot(dl, dl)
        good = dd > 1e-24
        rows, g, fn, fo, gn, go, dl, dd = (x[good] for x in (rows, g, fn, fo, gn, go, dl, dd))
        # the point of both planes nearest the origin
        p = (_cross(gn, dl) * fo[:, None] + _cross(dl, fn) * go[:, None]) / dd[:, None]
        pos, r, s_, y, _, ok = meets(rows, p, dl)
        ok &= nearest.between(r, s_)
        ok[ok] = points_in_pieces(scene, y[ok], g[pos][ok], 10 * eps)
        nearest.offer(r, s_, ok)
    return _exits_out(nearest, rim)


def _face_exits_of(kind, G, scene, loops, contacts, sup, face, side, s_from, s_to, eps, rim=False):
    """:func:`_face_exits` (VE) or :func:`_eee_face_exits` (EEE) for families sup (M,3)."""
    if kind == VE:
        return _face_exits(G, scene, loops, contacts, sup[:, 0] - G.n_edges, sup[:, 1], face, side,
                           s_from, s_to, eps, rim)
    return _eee_face_exits(G, scene, loops, contacts, sup, face, side, s_from, s_to, eps, rim)


def _end_face_of(kind, G, faces, scene, sup, s, side, eps, step):
    """The piece (``scene.piece_face`` its face) the family's line at s ends on at its
    ``side`` end (-1 for none): the first confirmed crossing beyond its last contact (side 1)
    or before its first (side 0). A VE line runs from its vertex (t = 0) through e."""
    if kind == VE:
        q, e = sup[:, 0] - G.n_edges, sup[:, 1]
        o, u = _ve_lines(G, q, e, s)
        t_hi = ((G.edge_a[e] + s[:, None] * (G.edge_b[e] - G.edge_a[e]) - o) * u).sum(1)
        t_lo = np.zeros(len(o))
    else:
        o, u, _ = _eee_lines(G, sup[:, 0], sup[:, 1], sup[:, 2], s)
        tc = _eee_contact_t(G, o, u, sup)
        t_lo, t_hi = tc.min(1), tc.max(1)
    sgn = 1.0 if side == 1 else -1.0
    t0 = t_hi if side == 1 else t_lo
    tc, pc, _, skip = faces.first_crossing(o, u, t0, np.full(len(o), sgn * np.inf), eps, step, skipped=True)
    # a hit stepped over before the crossing may be an edge the line goes through without
    # grazing it: the end is on that edge (as maximal_segments ends it), its blocker the
    # edge's face most against the line (a symmetric mesh's end can run along such an edge).
    # Only such lines are looked at: a line within ε of an edge it does not graze meets a
    # face within ε of that edge, a hit the walk steps over unconfirmed
    i = np.flatnonzero(np.isfinite(skip))
    if len(i):
        tend = np.where(np.isfinite(tc[i]), tc[i], sgn * _far(scene, o[i]))
        lo_, hi_ = np.minimum(t0[i], tend), np.maximum(t0[i], tend)
        touches = _touches(G, o[i], u[i], eps, t_range=(lo_ - step, hi_ + step))
        r, j, t = _first_ungrazed(touches, t0[i], tend, sgn, step)
        if len(r):
            face = _pick_blockers(G, j, sgn * u[i[r]], scene)
            has = face >= 0
            r, face, t = r[has], face[has], t[has]
            piece = _piece_of_face_at(scene, face, o[i[r]] + t[:, None] * u[i[r]])
            pc[i[r[piece >= 0]]] = piece[piece >= 0]
    return pc


def _piece_of_face_at(scene, face, x):
    """(M,) the convex piece of each ``face`` that point x (M,3), on or near it, lies deepest
    in (the largest of its least distances inside the piece's sides); -1 for a face without
    pieces. The faces' pieces are a table cached on the scene."""
    corner, normal = _piece_sides(scene)
    cached = getattr(scene, "_pieces_by_face", None)
    if cached is None or cached[0] is not scene.piece_face:
        pf = scene.piece_face
        order = np.argsort(pf, kind="stable")
        cached = scene._pieces_by_face = (pf, order, np.searchsorted(pf[order], np.arange(scene.n_faces + 1)))
    _, order, ptr = cached
    row, k = expand_ranges(ptr[face], ptr[face + 1])
    p = order[k]
    d = ((x[row][:, None, :] - corner[p]) * normal[p]).sum(2)
    real = np.arange(corner.shape[1])[None, :] < scene.piece_nv[p][:, None]
    depth = np.where(real, d, np.inf).min(1)
    best = np.lexsort((-depth, row))
    first = best[np.concatenate([[True], row[best][1:] != row[best][:-1]])]
    out = np.full(len(face), -1, np.int64)
    out[row[first]] = p[first]
    return out


_PROBE = 0.5 * (3 - 5 ** 0.5)     # 0.382: where a probe between two parameters goes
_NEAR = 1e-6                      # a first exit this close (in s) to a cell's middle, on one side of
                                  # it, puts the middle's end on its face's rim


def blocker_splits(G, sk, scene, faces, eps, step, kind=VE, max_steps=256):
    """Where the blockers of each 1-cell of ``kind`` (VE or EEE) change: (cell, s) pairs,
    sorted, and the number of walks that stopped before the end of their cell (no face found
    past an exit). Along a 1-cell the segment's ends move continuously (a jump is a 0-cell:
    another generator is grazed), so an end stays on its blocker face until it reaches the
    face's boundary or a piece of another face that meets it (:func:`_face_exits` for VE,
    :func:`_eee_face_exits` for EEE, solved exactly). Each end is walked from the
    cell's middle towards both ends of the cell. The face past an exit is the one the ray
    meets at a probe part of the way on; when that face was entered later than the exit, the
    probe moves closer (so a face crossed in between is not skipped). A cut is kept where the
    face changes. A walk stops where no face is found past an exit; the ones examined (on the
    10-triangle test scene and at 240 random-box polygons, one each) lie within 3e-6 in s of
    the cell's end 0-cell, where the end jumps and the exit's closed form and the 0-cell's
    parameter differ by more than the ``_AT`` margin."""
    cells = np.flatnonzero(sk.one_kind == kind)
    if not len(cells):
        return np.zeros(0, np.int64), np.zeros(0), 0
    # the ends are walked on pieces (a non-convex face's, or a non-planar one's when the
    # scene was not split); a cut is kept where the face changes
    loops = _walk_polygons(scene)
    contacts = _face_contacts(scene, 10 * eps, loops)
    # the face a cut is between: a scene face, or the face it was split from (a non-planar
    # face's triangles are faces of the scene the skeleton is built on; no cut between them)
    origin = getattr(scene, "face_origin", None)
    pface = scene.piece_face
    cut_face = pface if origin is None else origin[pface]
    first_piece = np.full(scene.n_faces, -1, np.int64)
    first_piece[pface[::-1]] = np.arange(len(pface))[::-1]
    single = np.bincount(pface, minlength=scene.n_faces) == 1
    sup_all = sk.one_support[cells]
    s0_all, s1_all = sk.one_s[cells, 0], sk.one_s[cells, 1]
    mid = 0.5 * (s0_all + s1_all)

    def start_pieces(act, side):
        """The piece of the recorded blocker the ``side`` end is on at the cell's middle: a
        face of one piece is its piece; on a split face the piece the ray meets there (the
        face's first piece if the ray meets another face)."""
        face = sk.one_blockers[cells[act], side]
        piece = first_piece[face]
        many = np.flatnonzero(~single[face])
        if len(many):
            pc = _end_face_of(kind, G, faces, scene, sup_all[act[many]], mid[act[many]], side, eps, step)
            ok = (pc >= 0) & (pface[np.maximum(pc, 0)] == face[many])
            piece[many[ok]] = pc[ok]
        return piece

    def past(act, x, face, lim, side):
        """The piece the ``side`` end is on just past exits x (towards lim) of cells cells[act]
        (-1 where none is found): probe part of the way to the end of the cell, then closer
        while the piece found there was entered after x (the golden fraction, so that a probe
        in an aligned scene does not land on the next event)."""
        sup = sup_all[act]
        probe = x + _PROBE * (lim[act] - x)
        nxt = np.full(len(act), -1, np.int64)
        todo = np.arange(len(act))
        for _ in range(30):
            if not len(todo):
                break
            f = _end_face_of(kind, G, faces, scene, sup[todo], probe[todo], side, eps, step)
            back = np.full(len(todo), np.nan)
            hit = f >= 0
            if hit.any():
                back[hit] = _face_exits_of(kind, G, scene, loops, contacts, sup[todo[hit]],
                                           f[hit], side, probe[todo[hit]], x[todo[hit]], eps)
            done = ~np.isfinite(back)
            nxt[todo[done]] = f[done]
            probe[todo[~done]] = x[todo[~done]] + _PROBE * (back[~done] - x[todo[~done]])
            todo = todo[~done]
        return nxt

    def walks(rows):
        """The cuts of cells cells[rows] and the walks that stopped (each cell is walked alone)."""
        out_c, out_s = [], []
        stopped = 0      # walks given up before the end of their cell (no face found past an exit)
        for side in (0, 1):
            base = rows[sk.one_blockers[cells[rows], side] >= 0]
            if not len(base):
                continue
            face0 = start_pieces(base, side)
            # the first exit each way from the middle: where one lies within _NEAR of it, the
            # middle's end is on the rim of its face (within ε: the middle line's face is
            # either one), and the walk the other way starts past that exit instead; where one
            # lies at the middle itself (within _AT: the middle line runs through an edge of
            # its face, as a symmetric mesh's middle lines can), both ways start past it
            # (in blocks of rows whose temporaries fit the caches; each row is on its own)
            first = join_columns([
                _face_exits_of(kind, G, scene, loops, contacts, sup_all[b], face0[r:r + _ROWS], side, mid[b],
                               (s0_all[b], s1_all[b]), eps, rim=True)
                for r in range(0, len(base), _ROWS) for b in [base[r:r + _ROWS]]])
            for k, lim in enumerate((s0_all, s1_all)):
                act, cur, face, x = base, mid[base].copy(), face0.copy(), first[k].copy()
                xr = np.where(np.abs(first[1 - k] - mid[base]) <= _NEAR, first[1 - k], first[2])
                rim = np.flatnonzero(np.isfinite(xr))
                if len(rim):
                    xr = xr[rim]
                    nxt = past(act[rim], xr, face[rim], lim, side)
                    change = (nxt >= 0) & (cut_face[np.maximum(nxt, 0)] != cut_face[face[rim]])
                    out_c.append(cells[act[rim][change]]), out_s.append(xr[change])
                    r = rim[nxt >= 0]
                    cur[r], face[r] = xr[nxt >= 0], nxt[nxt >= 0]
                    x[r] = _face_exits_of(kind, G, scene, loops, contacts, sup_all[act[r]], face[r], side,
                                          cur[r], lim[act[r]], eps)
                for _ in range(max_steps):
                    go = np.isfinite(x)
                    act, cur, face, x = act[go], cur[go], face[go], x[go]
                    if not len(act):
                        break
                    nxt = past(act, x, face, lim, side)
                    # a cut where the face changes (the end may reach another face's piece that
                    # lies behind it, and stay; or cross to the next piece of its own face)
                    change = (nxt >= 0) & (cut_face[np.maximum(nxt, 0)] != cut_face[face])
                    out_c.append(cells[act[change]]), out_s.append(x[change])
                    keep = nxt >= 0
                    stopped += int((~keep).sum())
                    act, cur, face = act[keep], x[keep], nxt[keep]
                    if not len(act) or _ == max_steps - 1:
                        break
                    x = _face_exits_of(kind, G, scene, loops, contacts, sup_all[act], face, side, cur,
                                       lim[act], eps)
                stopped += len(act)
        return out_c, out_s, stopped

    # a part per thread, the cells dealt out in turn: a walk's cost is uneven along the cells
    # (long walks bunch up), and the cuts are sorted below, so any split gives the same result
    parts = map_dealt(walks, len(cells), min_rows=2048)
    out_c = [x for p_ in parts for x in p_[0]]
    out_s = [x for p_ in parts for x in p_[1]]
    stopped = sum(p_[2] for p_ in parts)
    c = np.concatenate(out_c) if out_c else np.zeros(0, np.int64)
    s = np.concatenate(out_s) if out_s else np.zeros(0)
    if not len(c):
        return c, s, stopped
    order = np.lexsort((s, c))
    c, s = c[order], s[order]
    keep = np.concatenate([[True], (c[1:] != c[:-1]) | (s[1:] - s[:-1] > 1e-9)])
    return c[keep], s[keep], stopped
