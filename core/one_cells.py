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
closed form and, where a 1-cell ends on one, kept as a *boundary* 0-cell (kind "FACE" or
"END"), so that every 1-cell has a 0-cell at each end: the skeleton is a graph. 1-cells are
split at 0-cells only, not where a blocker behind the segment changes; ``blockers`` are those of
the cell's middle segment.

EEE orientation (§4.2): ``orientation`` holds sgn(de2/de1) and sgn(de3/de1) by forward
differences of the contact parameters at the middle of the cell.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from .generators import _unit
from .skeleton import _Faces, _line_segment_closest, _touches

VE, EEE = 0, 1          # one_kind values, as VisibilitySkeleton.counts() names them


def _ve_lines(G, q, e, s):
    x = G.edge_a[e] + s[:, None] * (G.edge_b[e] - G.edge_a[e])
    return G.point_pos[q].copy(), _unit(x - G.point_pos[q])


def _eee_lines(G, e1, e2, e3, s):
    x = G.edge_a[e1] + s[:, None] * (G.edge_b[e1] - G.edge_a[e1])
    n2 = np.cross(G.edge_a[e2] - x, G.edge_b[e2] - G.edge_a[e2])
    n3 = np.cross(G.edge_a[e3] - x, G.edge_b[e3] - G.edge_a[e3])
    u = np.cross(n2, n3)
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
            _, sp, _ = _line_segment_closest(o[m], u[m], G.edge_a[g[m]], G.edge_b[g[m]])
            out[m, k] = sp
    return out


def valid_lines(G, faces, sup, o, u, eps, step):
    """(M,) bool: the lines meet their support inside (edges by more than ε from their ends),
    graze it, and between the outer contacts cross no face and touch no feature they do not
    graze."""
    E = G.n_edges
    M = len(o)
    ok = np.ones(M, bool)
    t = np.full(sup.shape, np.nan)
    for k in range(sup.shape[1]):
        g = sup[:, k]
        ise = (g >= 0) & (g < E)
        isp = g >= E
        if ise.any():
            i = np.flatnonzero(ise)
            tt, sp, dist = _line_segment_closest(o[i], u[i], G.edge_a[g[i]], G.edge_b[g[i]])
            L = G.edge_len[g[i]]
            ok[i] &= (dist <= eps) & (sp * L > eps) & ((1 - sp) * L > eps) & G.edge_tangent(g[i], u[i])
            t[i, k] = tt
        if isp.any():
            i = np.flatnonzero(isp)
            w = G.point_pos[g[i] - E] - o[i]
            tt = (w * u[i]).sum(1)
            ok[i] &= (np.linalg.norm(w - tt[:, None] * u[i], axis=1) <= eps) & G.point_tangent(g[i] - E, u[i])
            t[i, k] = tt
    lo, hi = np.nanmin(t, 1), np.nanmax(t, 1)
    idx = np.flatnonzero(ok)
    if len(idx):
        tc, _, unres = faces.first_crossing(o[idx], u[idx], lo[idx], hi[idx], eps, step)
        ok[idx] &= ~np.isfinite(tc) & ~unres
    idx = np.flatnonzero(ok)
    if len(idx):
        L, J, T, Gz = _touches(G, o[idx], u[idx], eps)
        inside = (T > lo[idx][L] + step) & (T < hi[idx][L] - step) & ~Gz
        bad = np.zeros(len(idx), bool)
        np.logical_or.at(bad, L[inside], True)
        ok[idx[bad]] = False
    return ok


def _star_edges(G):
    """Generator edges ending at each point: dict point -> array of feature edges."""
    out = {}
    for e in np.flatnonzero(G.edge_generator):
        for q in G.edge_p[e]:
            out.setdefault(int(q), []).append(int(e))
    return {q: np.array(v, np.int64) for q, v in out.items()}


def _families_of_cells(G, sk):
    """The families (kind, support) through each non-degenerate 0-cell, deduplicated."""
    E = G.n_edges
    star = _star_edges(G)
    fams = {}

    def body(g):
        return G.point_convex[g - E] if g >= E else G.edge_convex[g]

    def same_body(g, h):
        # two generators of one convex solid graze a common line only in one of its face planes
        b = body(g)
        return b >= 0 and b == body(h)

    for i, g in enumerate(sk.generators):
        if sk.degenerate[i]:
            continue
        edges = [int(x) for x in g if x < E]
        pts = [int(x) - E for x in g if x >= E]
        if len(pts) == 0:
            for k in range(4):
                fams.setdefault((EEE, tuple(sorted(edges[:k] + edges[k + 1:]))), set()).add(i)
        elif len(pts) == 1:
            q = pts[0]
            for e in edges:
                if not same_body(E + q, e):
                    fams.setdefault((VE, (E + q, e)), set()).add(i)
            for e in star.get(q, []):
                if e not in edges and not same_body(e, edges[0]) and not same_body(e, edges[1]):
                    fams.setdefault((EEE, tuple(sorted(edges + [int(e)]))), set()).add(i)
        else:
            q, r = pts[:2]
            for a, b in ((q, r), (r, q)):
                for e in star.get(b, []):
                    if not same_body(E + a, int(e)):
                        fams.setdefault((VE, (E + a, int(e))), set()).add(i)
    return fams


def _pierce_points(G, scene, eps):
    """Where each generator edge passes through a face (objects that interpenetrate): dict
    edge -> list of points. A contact sliding over such a point changes what blocks the span."""
    from .generators import inside_face_strictly
    Eg = np.flatnonzero(G.edge_generator)
    out = {}
    if not len(Eg):
        return out
    a, b = G.edge_a[Eg], G.edge_b[Eg]
    N, off = scene.piece_normals, scene.piece_offsets
    da = a @ N.T - off[None]
    db = b @ N.T - off[None]
    i, j = np.nonzero(((da > eps) & (db < -eps)) | ((da < -eps) & (db > eps)))
    if not len(i):
        return out
    t = da[i, j] / (da[i, j] - db[i, j])
    x = a[i] + t[:, None] * (b[i] - a[i])
    ok = inside_face_strictly(scene, x, j, eps)
    for e, p in zip(Eg[i[ok]], x[ok]):
        out.setdefault(int(e), []).append(p)
    return out


def build_one_cells(G, sk, scene, eps, progress=None):
    """1-cells of the skeleton ``sk`` (its 0-cells, with generators ``G``). Returns a dict of
    arrays (see :class:`core.skeleton.VisibilitySkeleton` ``one_*``) and the boundary 0-cells
    to append: (kind name, line point, line dir, reason) per new cell."""
    E = G.n_edges
    faces = _Faces(scene)
    step = 10.0 * eps
    star = _star_edges(G)
    implied = []
    for g in sk.generators:
        s = {int(x) for x in g if x < E}
        for x in g:
            if x >= E:
                s |= set(star.get(int(x) - E, np.zeros(0, np.int64)).tolist())
        implied.append(s)
    fams = _families_of_cells(G, sk)
    pierce = _pierce_points(G, scene, eps)
    keys = sorted(fams)
    F = len(keys)
    fam_sup = np.full((F, 3), -1, np.int64)
    fam_kind = np.zeros(F, np.int64)
    for f, (kind, sup) in enumerate(keys):
        fam_kind[f] = kind
        fam_sup[f, :len(sup)] = sup
    fam_index = {k: f for f, k in enumerate(keys)}
    # the edge that carries each family's parameter: VE its edge, EEE its first edge
    pe = np.where(fam_kind == VE, fam_sup[:, 1], fam_sup[:, 0])
    pa, pb = G.edge_a[pe], G.edge_b[pe]
    BF, BS, BZ, BR = [], [], [], []          # breakpoints: family, s, 0-cell (-1), reason

    def add(f, s_, z, reason):
        f = np.asarray(f, np.int64)
        s_ = np.asarray(s_, float)
        keep = np.isfinite(s_)
        BF.append(f[keep]), BS.append(s_[keep])
        BZ.append(np.broadcast_to(np.asarray(z, np.int64), f.shape)[keep]), BR.append(np.full(keep.sum(), reason))

    # 0-cells on each family: VE (q, e) holds the cells through q that imply e; EEE holds the
    # cells that imply its three edges
    on_f, on_c = [], []
    for i, imp in enumerate(implied):
        g = sk.generators[i]
        pts = [int(x) for x in g if x >= E]
        for q in pts:
            for e in imp:
                f = fam_index.get((VE, (q, e)))
                if f is not None:
                    on_f.append(f), on_c.append(i)
        imp_sorted = sorted(imp)
        if len(imp_sorted) <= 12:
            for t3 in combinations(imp_sorted, 3):
                f = fam_index.get((EEE, t3))
                if f is not None:
                    on_f.append(f), on_c.append(i)
    on_f, on_c = np.array(on_f, np.int64), np.array(on_c, np.int64)
    if len(on_f):
        _, sp, _ = _line_segment_closest(sk.line_point[on_c], sk.line_dir[on_c], pa[on_f], pb[on_f])
        add(on_f, sp, on_c, "")
    add(np.arange(F), np.zeros(F), -1, "END")
    add(np.arange(F), np.ones(F), -1, "END")
    # contacts passing through a face (interpenetrating objects), on the parameter edge
    for f in range(F):
        for x in pierce.get(int(pe[f]), []):
            d = pb[f] - pa[f]
            add([f], [(x - pa[f]) @ d / (d @ d)], -1, "CROSS")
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
        add(ve[r], s_[r, k], -1, "FACE")
    ee = np.flatnonzero(fam_kind == EEE)
    if len(ee):
        e1, e2, e3 = fam_sup[ee, 0], fam_sup[ee, 1], fam_sup[ee, 2]
        a, b = pa[ee], pb[ee]

        def meet_e1_through(x, ej, rows):
            """s on e1 of the line through point x (M,3) meeting the line of edge ej."""
            m = np.cross(G.edge_a[ej] - x, G.edge_b[ej] - x)
            den = (m * (b[rows] - a[rows])).sum(1)
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(np.abs(den) > 1e-15, (m * (x - a[rows])).sum(1) / den, np.nan)

        rows = np.arange(len(ee))
        # the contact on e2 or e3 reaching an end of its edge (or a face it passes through)
        for ek, ej in ((e2, e3), (e3, e2)):
            for x in (G.edge_a[ek], G.edge_b[ek]):
                s_ = meet_e1_through(x, ej, rows)
                ok = (s_ > 0) & (s_ < 1)
                add(ee[ok], s_[ok], -1, "END")
            for r in rows:
                for x in pierce.get(int(ek[r]), []):
                    s_ = meet_e1_through(x[None], ej[r:r + 1], np.array([r]))
                    if 0 < s_[0] < 1:
                        add([ee[r]], s_, -1, "CROSS")
        # the line turning into a face plane of e1, e2 or e3: through the points where that
        # plane meets the other two support lines
        for k, (ek, o1, o2) in enumerate(((e1, e2, e3), (e2, e1, e3), (e3, e1, e2))):
            R, FC = [], []
            for r in rows:
                for fc in G.edge_faces[ek[r]]:
                    R.append(r), FC.append(fc)
            if not R:
                continue
            R, FC = np.array(R), np.array(FC)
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
            add(ee[R[good]], sp[good], -1, "FACE")
    if progress:
        progress(0.3)
    bf, bs, bz = np.concatenate(BF), np.concatenate(BS), np.concatenate(BZ)
    breason = np.concatenate(BR)
    order = np.lexsort((bz < 0, bs, bf))
    bf, bs, bz, breason = bf[order], bs[order], bz[order], breason[order]
    # merge breakpoints closer than the tolerance (a 0-cell wins over a closed-form limit)
    tol_s = 1e-9
    new_run = np.concatenate([[True], (bf[1:] != bf[:-1]) | (bs[1:] - bs[:-1] > tol_s)])
    run = np.cumsum(new_run) - 1
    pick = np.lexsort((np.arange(len(run)), bz < 0, run))
    first = np.concatenate([[True], run[pick][1:] != run[pick][:-1]])
    keep = np.sort(pick[first])
    bf, bs, bz, breason = bf[keep], bs[keep], bz[keep], list(breason[keep])
    # ---------------- validity of each interval: just after its start, middle, before its end
    same = bf[1:] == bf[:-1]
    i0 = np.flatnonzero(same)
    s_a, s_b = bs[i0], bs[i0 + 1]
    fam = bf[i0]
    width = s_b - s_a
    probes = np.stack([s_a + 1e-6 * width, 0.5 * (s_a + s_b), s_b - 1e-6 * width], 1)   # (I,3)
    P = probes.ravel()
    PF = np.repeat(fam, 3)
    valid = np.zeros(len(P), bool)
    chunk = 100_000
    for c0 in range(0, len(P), chunk):
        sl = slice(c0, c0 + chunk)
        for kind in (VE, EEE):
            m = np.flatnonzero(fam_kind[PF[sl]] == kind) + c0
            if not len(m):
                continue
            sup = fam_sup[PF[m]]
            o, u, ok = family_lines(G, kind, sup, P[m])
            supp = sup[:, :2] if kind == VE else sup
            v = np.zeros(len(m), bool)
            if ok.any():
                v[ok] = valid_lines(G, faces, supp[ok], o[ok], u[ok], eps, step)
            valid[m] = v
        if progress:
            progress(0.3 + 0.5 * min(c0 + chunk, len(P)) / max(len(P), 1))
    valid = valid.reshape(-1, 3)
    if progress:
        progress(0.8)
    # ---------------- runs of valid intervals between 0-cells
    cells = []       # (family, s0, s1, start bp index, end bp index)
    boundary = {}    # bp index -> new 0-cell slot
    unexplained = 0
    cur = None
    for k, bi in enumerate(i0):
        full = valid[k].all()
        part = valid[k].any() and not full
        if part:
            unexplained += 1
        if valid[k, 1]:
            if cur is None or cur[0] != fam[k]:
                cur = [fam[k], bi, bi + 1]
            else:
                cur[2] = bi + 1
        # a run ends at a 0-cell, at an invalid interval, or at the family's last breakpoint
        nxt_same = k + 1 < len(i0) and i0[k + 1] == bi + 1 and fam[k + 1] == fam[k]
        end_here = cur is not None and cur[2] == bi + 1 and (
            bz[bi + 1] >= 0 or not nxt_same or not valid[k + 1, 1])
        if end_here:
            cells.append(tuple(cur))
            cur = None
    # ends that are not 0-cells become boundary 0-cells
    new_cells = []
    ends = np.zeros((len(cells), 2), np.int64)
    for c, (f, b0, b1) in enumerate(cells):
        for side, bi in ((0, b0), (1, b1)):
            if bz[bi] >= 0:
                ends[c, side] = bz[bi]
                continue
            if bi not in boundary:
                kind = fam_kind[f]
                sup = fam_sup[f][None]
                o, u, _ = family_lines(G, kind, sup, np.array([bs[bi]]))
                boundary[bi] = sk.n_zero_cells + len(new_cells)
                supp = sup[0, :2] if kind == VE else sup[0]
                new_cells.append((breason[bi] or "END", o[0], u[0], supp))
            ends[c, side] = boundary[bi]
    C = len(cells)
    one = {
        "kind": np.array([fam_kind[f] for f, _, _ in cells], np.int64),
        "support": np.array([fam_sup[f] for f, _, _ in cells], np.int64).reshape(C, 3),
        "s": np.array([[bs[b0], bs[b1]] for _, b0, b1 in cells]).reshape(C, 2),
        "ends": ends,
        "unexplained": unexplained,
    }
    # orientation of EEE cells and blockers of the middle segment
    orient = np.zeros((C, 2), np.int64)
    if C:
        smid = one["s"].mean(1)
        h = 1e-3 * np.maximum(one["s"][:, 1] - one["s"][:, 0], 1e-12)
        for kind in (VE, EEE):
            m = one["kind"] == kind
            if not m.any() or kind == VE:
                continue
            sup = one["support"][m]
            o0, u0, _ = family_lines(G, kind, sup, smid[m])
            o1, u1, _ = family_lines(G, kind, sup, smid[m] + h[m])
            c0 = contact_params(G, sup, o0, u0, kind)
            c1 = contact_params(G, sup, o1, u1, kind)
            d = c1 - c0
            # a contact that does not move (the family turns about a point of that edge) has
            # no orientation: 0
            orient[m] = np.where(np.abs(d[:, 1:]) > 1e-10, np.sign(d[:, 1:] * d[:, :1]), 0).astype(np.int64)
    one["orientation"] = orient
    return one, new_cells
