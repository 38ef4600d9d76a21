"""The VE 1-cells of the vertices' V-cells that the skeleton's families leave out (paper §4.1,
§5.1), linked into the skeleton's graph.

The skeleton's VE 1-cells (:mod:`core.one_cells`) are segments that graze a generator point
and a feature edge. The V-cells of a vertex v (:func:`core.vertex_polyhedron`) are also bounded
by VE cells whose segments do not graze both; the paper names them in §4.1:

- ``NON_SILHOUETTE``: e is not a silhouette edge seen from v (no line from v grazes it: v
  sees both of its faces, as a flat edge between two floor tiles or a convex edge seen from
  inside another solid, or a face it rests on): the segments end on e, on either of the faces
  around it (the paper's ``down = e``);
- ``OWN``: v's own solid lies behind it, or v lies inside an open sheet of its own faces, so
  the segments start at v (v is the up blocker of both ``ve`` and ``ve.opp``);
- ``SELF_OCCLUSION``: v lies in the plane of a face of e (v and e share a face, the paper's
  ``down = v``; or a face of e lies in a plane through v), so the segments run along that plane;
- ``HORIZON``: the segments run in the plane of one of v's own faces (its boundary, v's
  horizon), where no edge but the plane bounds the family;
- ``INTERSECTION``: the boundary is the line where a face passes through the down blocker
  (interpenetrating objects), which no edge is;
- ``NO_GENERATOR``: v is no generator point of the skeleton (a vertex that no line grazes, or
  one inside a collinear chain of edges), so its grazing cells are no skeleton families;
- ``UNMATCHED``: a grazing piece at a generator point that no skeleton VE cell holds (the two
  constructions disagree, or the family is one the skeleton leaves out as not isolated, as on
  the aligned walls of the Cornell box; counted in the report);
- ``UNLABELLED``: a piece whose scene edge the shaft clipping could not name.

One family of segments bounds several V-cells of v (the half-cell ``ve`` and ``ve.opp`` across
e, eq. 2 and 3; and, where v is free behind, each V-cell traced from both sides): its pieces
become one 1-cell of kind ``VE_V`` (``one_kind`` 2) with v, its label e, its blockers (up,
down; ``OWN`` = -4 for v) and the ends of its first piece on the down blocker, the piece across
e stored as its opposite. A grazing piece that skeleton VE cells hold is those cells, not a new
one. A piece that bounds no V-cell and is in no open chain (a loop V_P drops as thin, by
region.thin_loop, or a chain it drops as closing thin or as a copy of other pieces) is no new cell
(``thin_pieces`` in the report counts them, those that skeleton cells hold too). The ends of
a new cell are 0-cells: where the piece meets a skeleton 1-cell at one of that cell's ends,
its 0-cell; else a skeleton 0-cell through v in that direction; else a new 0-cell of kind
``CORNER`` on the line from v through the corner (one per line through v), so that
every V-cell loop at v runs through 0-cells, as Fig. 5 links them. Where a new piece meets a
grazing piece inside one of its skeleton cells, that cell is cut there (by a CORNER on its line).
A line through two vertices (of one face; a box's corner seen from the floor) is a corner of
both: the corners of different vertices that are one maximal free segment, or a corner and a
skeleton 0-cell that is (an END 0-cell through another family's edge end), are one 0-cell, whose
segment reaches as far as either vertex sees the line free; so the graph links the vertices.
"""
from __future__ import annotations

import json

import numpy as np

from .errors import Cancelled, VisibilityError
from .generators import expand_ranges
from .halfedge import union_labels
from .polyhedron import DIAGONAL, HORIZON, INTERSECTION, OWN

#: why a V-cell boundary piece is a 1-cell of its own (VisibilitySkeleton.one_reason)
REASONS = ("NON_SILHOUETTE", "OWN", "SELF_OCCLUSION", "HORIZON", "INTERSECTION", "NO_GENERATOR", "UNMATCHED",
           "UNLABELLED")
VE_V = 2                # one_kind of these cells
#: the VisibilitySkeleton columns of VE_V cells (-1 / NaN on the other 1-cells)
VERTEX_COLUMNS = ("one_vertex", "one_edge", "one_piece", "one_sub", "one_reason", "one_points", "one_opp_blockers",
                  "one_opp_edge")
# angle, in ε over the distance from v, within which two directions from v are one corner
# (the V-cells' pieces meet within the coincidence gap, ε or 1e-9 of the blocker's extent)
_CORNER_GAPS = 4.0


def _index(sk, scene):
    """Lookups shared by every vertex: mesh vertex -> point, mesh half-edge -> feature edge,
    the VE 1-cells by (point, feature edge), the 0-cells by point."""
    E = sk.n_feature_edges
    used = np.unique(scene.mesh.start)
    point_of = {int(v): q for q, vs in enumerate(sk.point_vertices) for v in vs}
    fedge_of = {int(h): e for e, hs in enumerate(sk.feature_edge_halfedges) for h in hs}
    # the creases inside non-planar faces (feature edges of the triangles the skeleton is built
    # on, on no mesh half-edge), by the face they cross
    folded = scene.nonplanar_faces()
    crease_of = {}
    creases = np.flatnonzero(np.array([len(hs) == 0 for hs in sk.feature_edge_halfedges], bool))
    if len(creases) and folded.any():
        faces_at = {}
        for f in np.flatnonzero(folded):
            for u in scene.faces[f]:
                faces_at.setdefault(int(u), set()).add(int(f))
        # each crease end is a vertex of its face: the nearest one
        ends = sk.feature_edge_ends[creases].reshape(-1, 3)
        cand = np.array(sorted(faces_at))
        X = scene.vertices[cand]
        k = np.concatenate([np.argmin(((ends[i:i + 256, None, :] - X[None]) ** 2).sum(-1), axis=1)
                            for i in range(0, len(ends), 256)])
        near = cand[k].reshape(-1, 2)
        at = (np.linalg.norm(X[k] - ends, axis=1) <= scene.epsilon).reshape(-1, 2).all(1)
        for e, (a, b), ok in zip(creases.tolist(), near.tolist(), at.tolist()):
            for f in faces_at[a] & faces_at[b] if ok else ():
                # a diagonal of f: its ends are not neighbours round the face
                loop = list(scene.faces[f])
                i, j = loop.index(a), loop.index(b)
                if (i - j) % len(loop) not in (1, len(loop) - 1):
                    crease_of.setdefault(f, []).append(e)
    pairs = [(e, f) for f, es in crease_of.items() for e in es]
    creases = (np.array([p[0] for p in pairs], np.int64), np.array([p[1] for p in pairs], np.int64))
    ve = np.flatnonzero(sk.one_kind == 0)
    key = sk.one_support[ve, 0] * (E + 1) + sk.one_support[ve, 1]
    order = np.argsort(key, kind="stable")
    gens, rows = sk._gen_index()
    first_at = {}
    for u in used[::-1].tolist():
        first_at[_place(scene, u)] = u
    # the convex piece each mesh half-edge is a side of
    r, k = np.nonzero(scene.piece_edge >= 0)
    piece_of = dict(zip(scene.piece_edge[r, k].tolist(), r.tolist()))
    return dict(E=E, point_of=point_of, fedge_of=fedge_of, crease_of=crease_of, creases=creases, folded=folded,
                piece_of=piece_of,
                ve=ve[order], ve_key=key[order], used=used, first_at=first_at,
                gens=gens, rows=rows)


def _place(scene, v):
    """A key equal for mesh vertices within about ε of each other (the generators' merge)."""
    return tuple(np.round(scene.vertices[v] / (2.0 * scene.epsilon)).astype(np.int64).tolist())


def _edge_param(P, x, a, b):
    """Parameter s along a->b of the point where the line from P through x comes closest to
    the line of a, b (NaN where the two lines are parallel). The scalar form of
    skeleton._line_segment_closest: called per piece, it is what keeps this loop cheap (through
    the array helper the vertex-cell tests took 60 s, not 37 s)."""
    u, w = x - P, b - a
    uu, ww, uw = u @ u, w @ w, u @ w
    den = uu * ww - uw * uw
    if den <= 1e-24 * uu * ww:
        return np.nan
    r = P - a
    return float((uu * (r @ w) - uw * (r @ u)) / den)


def _classify(sk, scene, ix, q, vp):
    """Per half-cell of vp: (reason index, or -1 for a piece made of skeleton cells; those
    cells in order from the piece's start to its end; feature edge or -1; s along the mesh
    edge at start and end, for ordering)."""
    from .skeleton import _edge_wedge_ok

    mesh, eps = scene.mesh, scene.epsilon
    P = vp.point
    G = sk._generators
    none = np.zeros(0, np.int64)
    out = []
    for h in vp.halfcells:
        lab, chain = int(h.e), none
        fe = ix["fedge_of"].get(lab, -1) if 0 <= lab < len(mesh) else -1
        crease = _crease_at(sk, scene, ix, h) if lab == DIAGONAL and h.upface != OWN else None
        s = (0.0, 1.0)
        grazed = None                     # (edge ends, v's heights over its faces' planes, faces)
        if h.upface == OWN:
            r = "OWN"
        elif crease is not None:
            # the crease of a non-planar face seen folded: a feature edge of the skeleton's
            # triangles, between two of this face's (its side planes are theirs)
            fe, f, planes = crease
            grazed = (G.edge_a[fe], G.edge_b[fe]), [float(n @ P - o) for n, o in planes], (f, f)
        elif lab == HORIZON:
            r = "HORIZON"
        elif lab == INTERSECTION:
            r = "INTERSECTION"
        elif not 0 <= lab < len(mesh):
            r = "UNLABELLED"
        else:
            f1, op = int(mesh.left[lab]), int(mesh.opp[lab])
            f2 = int(mesh.left[op]) if op >= 0 else -1
            heights = [_side(scene, ix, P, lab)] + ([_side(scene, ix, P, op)] if f2 >= 0 else [])
            grazed = (scene.vertices[mesh.start[lab]], scene.vertices[mesh.end[lab]]), heights, (f1, f2)
        if grazed is not None:
            (a, b), heights, faces = grazed
            s0, s1 = _edge_param(P, h.start, a, b), _edge_param(P, h.end, a, b)
            if np.isfinite(s0) and np.isfinite(s1):
                s = (s0, s1)
            if any(abs(x) <= eps for x in heights):
                r = "SELF_OCCLUSION"
            elif fe < 0 or not _edge_wedge_ok(G, np.array([fe]), P[None])[0]:
                # a flat edge, or a feature edge that no line from v grazes: v sees into the
                # faces around it (both of its faces, or a face it rests on), so the segments
                # end on it
                r = "NON_SILHOUETTE"
            elif q < 0 or not G.point_generator[q]:
                r = "NO_GENERATOR"
            else:
                chain = _grazing_chain(sk, ix, q, fe, G, P, h, faces, eps)
                r = None if len(chain) else "UNMATCHED"
        out.append((-1 if r is None else REASONS.index(r), chain, fe, s))
    return out


def _side(scene, ix, P, he):
    """P's height over the plane of half-edge he's face (of the triangle holding he, where the
    face is not planar)."""
    f = int(scene.mesh.left[he])
    if ix["folded"][f] and he in ix["piece_of"]:
        r = ix["piece_of"][he]
        return float(scene.piece_normals[r] @ P - scene.piece_offsets[r])
    return float(scene.face_normals[f] @ P - scene.face_offsets[f])


def _crease_at(sk, scene, ix, h):
    """(feature edge, face, [(normal, offset)] of the triangles on its two sides) of the crease
    of a non-planar face that piece h (labelled DIAGONAL) is bounded by, or None: the crease of its
    down face that it lies along (the face seen folded), else the crease of another face (an
    occluder's triangle whose neighbour across the crease hides nothing there) that lies in
    the plane through P and the piece, nearer to P, with the piece's directions inside its
    angle at P (within 4 ε)."""
    eps = scene.epsilon
    P = h.v

    def planes_of(f, a, b):
        out = []
        for r in np.flatnonzero(scene.piece_face == f):
            V = scene.piece_verts[r, : scene.piece_nv[r]]
            if all(np.linalg.norm(V - x, axis=1).min() <= eps for x in (a, b)):
                out.append((scene.piece_normals[r], scene.piece_offsets[r]))
        return out

    f = int(h.downface)
    for e in ix["crease_of"].get(f, []) if 0 <= f < scene.n_faces else []:
        a, b = sk.feature_edge_ends[e]
        t = b - a
        L = float(np.linalg.norm(t))
        if L == 0:
            continue
        t = t / L
        dist = [np.linalg.norm((x - a) - ((x - a) @ t) * t) for x in (h.start, h.end)]
        if max(dist) <= 4 * eps:
            return e, f, planes_of(f, a, b)
    ids, owner = ix["creases"]
    if not len(ids):
        return None
    A, B = sk.feature_edge_ends[ids, 0] - P, sk.feature_edge_ends[ids, 1] - P
    nA, nB = np.linalg.norm(A, axis=1), np.linalg.norm(B, axis=1)
    m = np.cross(h.start - P, h.end - P)
    mn = float(np.linalg.norm(m))
    if mn == 0:
        return None
    m = m / mn
    ok = (np.abs(A @ m) <= 4 * eps) & (np.abs(B @ m) <= 4 * eps)
    # each of the piece's ends seen between the crease's ends, and the crease in front of it
    cA = np.cross(A, B)
    ncA = np.linalg.norm(cA, axis=1)
    for X in (h.start - P, h.end - P):
        r = float(np.linalg.norm(X))
        # (A × X)·cA is |A| r |cA| sin of X's angle past A: at least -4ε/r of an angle
        sa = (np.cross(A, X) * cA).sum(1)
        sb = (np.cross(X, B) * cA).sum(1)
        ok &= (sa >= -4 * eps * nA * ncA) & (sb >= -4 * eps * nB * ncA)
        # the crease's line meets the ray P + λ X at λ <= 1
        w = np.cross(A - B, X)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (np.cross(A, B - A) * w).sum(1) / (w * w).sum(1)
        ok &= np.isfinite(lam) & (lam > 0) & (lam <= 1 + 4 * eps / max(r, 1e-300))
    k = np.flatnonzero(ok)
    if not len(k):
        return None
    i = int(k[np.argmin(np.minimum(nA[k], nB[k]))])
    e = int(ids[i])
    return e, int(owner[i]), planes_of(int(owner[i]), *sk.feature_edge_ends[e])


def _grazing_chain(sk, ix, q, fe, G, P, h, faces_of_e, eps):
    """The skeleton VE cells (point q, feature edge fe) that make up the grazing piece h, in
    order from its start to its end: their s-intervals cover the piece's contacts with fe
    without a gap and their blockers are the piece's. A piece along e on e's own face (the
    half-cell ``ve``, whose downface is e.left) is one V-cell's side only: the blocker beyond e
    may change along it, and it is then several skeleton cells; a blocker of the piece that is
    a face of e is that side, not a blocker of the grazing line. Empty for none."""
    none = np.zeros(0, np.int64)
    if fe < 0:
        return none
    a, b = G.edge_a[fe], G.edge_b[fe]
    sa, sb = _edge_param(P, h.start, a, b), _edge_param(P, h.end, a, b)
    if not (np.isfinite(sa) and np.isfinite(sb)):
        return none
    E = ix["E"]
    k = (E + q) * (E + 1) + fe
    cand = ix["ve"][np.searchsorted(ix["ve_key"], k):np.searchsorted(ix["ve_key"], k, "right")]
    if not len(cand):
        return none
    tol = _CORNER_GAPS * eps / max(float(np.linalg.norm(b - a)), 1e-300)
    lo, hi = sk.one_s[cand].min(1), sk.one_s[cand].max(1)
    smin, smax = min(sa, sb), max(sa, sb)
    over = np.minimum(hi, smax) - np.maximum(lo, smin) > min(tol, 0.5 * (smax - smin))
    U = {int(h.upface), int(h.downface)}
    own = U & (set(faces_of_e) - {-1})
    ok = np.array([(own and (U - own) <= set(bl.tolist())) or (not own and U == set(bl.tolist()))
                   for bl in sk.one_blockers[cand]], bool)
    sel = np.flatnonzero(over & ok)
    if not len(sel):
        return none
    sel = sel[np.argsort(lo[sel], kind="stable")]
    l, r = lo[sel], hi[sel]
    if l[0] > smin + tol or r[-1] < smax - tol or np.any(l[1:] > r[:-1] + tol):
        return none
    chain = cand[sel]
    return chain if sa <= sb else chain[::-1]


def _undirected(mesh, e):
    """The lower of half-edge e and its opposite (e itself for a boundary edge or a label
    that is no half-edge); e an int or an integer array."""
    e = np.asarray(e, np.int64)
    ok = (e >= 0) & (e < len(mesh))
    o = np.where(ok, mesh.opp[np.where(ok, e, 0)], -1)
    out = np.where(ok & (o >= 0), np.minimum(e, o), e)
    return int(out) if out.ndim == 0 else out


def _cos_tol(eps, r):
    """Cosine of the angle at distance r from v within which two directions are one corner."""
    return np.cos(np.minimum(_CORNER_GAPS * eps / np.maximum(r, 1e-300), 0.5))


def _corner_dirs(P, X):
    d = X - P
    r = np.linalg.norm(d, axis=1)
    return d / np.maximum(r, 1e-300)[:, None], r


_NONE = -(1 << 40)          # a piece's corner on no 0-cell (inside a skeleton cell)
_SIDE = np.array([0.48, 0.6, 0.64])         # a fixed generic unit vector (sides of directions)


def _vertex_cells(sk, scene, ix, v):
    """The new 1-cells and CORNER 0-cells of mesh vertex v, and the link of each of its V_P
    half-cells to 1-cells and two 0-cells. New cells and corners of this vertex are numbered
    locally: a 0-cell ``-1 - k`` is its k-th corner; ``cell`` is -1 - k for its k-th new cell."""
    from .vertex_cells import vertex_polyhedron

    P = np.asarray(scene.vertices[v], float)
    q = ix["point_of"].get(int(v), -1)
    vp = vertex_polyhedron(scene, P, include_lights=False)
    H = len(vp.halfcells)
    cls = _classify(sk, scene, ix, q, vp)
    G = sk._generators
    start = np.array([h.start for h in vp.halfcells]).reshape(-1, 3)
    end = np.array([h.end for h in vp.halfcells]).reshape(-1, 3)
    ds, rs = _corner_dirs(P, start)
    de, re_ = _corner_dirs(P, end)
    eps = scene.epsilon
    cos_of = lambda r: _cos_tol(eps, r)
    # the skeleton's 0-cells through v, each as the direction from v along which its segment
    # reaches past v (both ways when v is inside it)
    zc = np.unique(ix["rows"][ix["gens"] == ix["E"] + q]) if q >= 0 else np.zeros(0, np.int64)
    zdir, zid = [], []
    for i in zc:
        u = sk.line_dir[i]
        t = (sk.segment[i] - P) @ u
        if t.max() > eps:
            zdir.append(u), zid.append(i)
        if t.min() < -eps:
            zdir.append(-u), zid.append(i)
    zdir = np.array(zdir).reshape(-1, 3)
    zid = np.array(zid, np.int64)
    chains = [c for _, c, _, _ in cls]

    def chain_end(i, d, r):
        """The 0-cell at an end of piece i's skeleton cells in direction d, or _NONE."""
        best, at = -1.0, _NONE
        for c in {int(chains[i][0]), int(chains[i][-1])}:
            _, u = sk.one_cell_lines(c, sk.one_s[c])
            a = np.abs(u @ d)
            k = int(np.argmax(a))
            if a[k] > best:
                best, at = a[k], int(sk.one_ends[c, k])
        return at if best >= cos_of(r) else _NONE

    prev_of = np.full(H, -1, np.int64)
    next_of = np.full(H, -1, np.int64)
    bounds = np.zeros(H, bool)          # the piece bounds a V-cell, or is in an open chain
    bounds[np.asarray(vp.open_chains, np.int64)] = True
    for vc in vp.oriented_cells:
        for loop in vc.boundaries:
            ids = [h.id for h in loop]
            bounds[ids] = True
            for a_, b_ in zip(ids, ids[1:] + ids[:1]):
                next_of[a_], prev_of[b_] = b_, a_
    # a piece of a loop FormLoops drops as thin (region.thin_loop: narrower than the gap on
    # average and, if convex, across; the sides of an occluder left out as thin, or a piece
    # shorter than the gap closed on itself), or of
    # a chain it drops, bounds no V-cell: it is no family of lines of v, and no cell is made of it
    new = np.array([i for i in range(H) if not len(chains[i]) and bounds[i]], np.int64)
    z0 = np.full(H, _NONE, np.int64)
    z1 = np.full(H, _NONE, np.int64)
    # the corners of the new pieces: (piece, end) rows, directions and distances from v
    D = np.concatenate([ds[new], de[new]])
    R = np.concatenate([rs[new], re_[new]])
    nb = np.concatenate([prev_of[new], next_of[new]])
    cos = _cos_tol(eps, R)
    z = np.full(len(D), _NONE, np.int64)
    # first the end of the neighbouring piece's skeleton cells there, then a skeleton 0-cell
    # through v in that direction
    for k in np.flatnonzero(nb >= 0):
        if len(chains[nb[k]]):
            z[k] = chain_end(int(nb[k]), D[k], R[k])
    rest = np.flatnonzero(z == _NONE)
    if len(zdir) and len(rest):
        cz = D[rest] @ zdir.T
        best = cz.argmax(1)
        hit = cz[np.arange(len(rest)), best] >= cos[rest]
        z[rest[hit]] = zid[best[hit]]
    # the others are this vertex's CORNER 0-cells, one per line through v: corners within the
    # tolerance of each other, or of the other's opposite (a segment through v has a piece at
    # both of its ends, seen from v), are one; swept in order of one coordinate of the
    # direction turned to one side of a fixed plane (both ways for those near that plane)
    rest = np.flatnonzero(z == _NONE)
    if len(rest):
        Dr = D[rest]
        side = Dr @ _SIDE
        Cr = Dr * np.where(side < 0, -1.0, 1.0)[:, None]
        # a pair within the tolerance can sit on both sides of the plane only that near to it
        both = np.flatnonzero(np.abs(side) < min(1.0, float(np.arccos(cos[rest].min())) + 1e-6))
        idx = np.concatenate([np.arange(len(rest)), both])
        Cx = np.concatenate([Cr, -Cr[both]])
        order = np.argsort(Cx[:, 0], kind="stable")
        xs = Cx[order, 0]
        cr = cos[rest][idx[order]]
        hi = np.searchsorted(xs, xs + np.arccos(cr), "right")
        pa, pb = expand_ranges(np.arange(len(order)) + 1, hi)
        near = np.abs((Cx[order[pb]] * Cx[order[pa]]).sum(1)) >= cr[pa]
        local = union_labels(len(rest), idx[order[pa[near]]], idx[order[pb[near]]])
        z[rest] = -1 - local
        n_corners = int(local.max()) + 1
    else:
        n_corners = 0
    n_new = len(new)
    z0[new], z1[new] = z[:n_new], z[n_new:]
    new = new.tolist()
    for i in range(H):
        if len(chains[i]):
            z0[i], z1[i] = chain_end(i, ds[i], rs[i]), chain_end(i, de[i], re_[i])
    # a new piece can meet a grazing piece inside one of its skeleton cells: a feature edge
    # merged from collinear mesh edges (an open floor's border) runs on past the mesh vertex
    # where its face e.left changes, and so does its VE cell. The cell is cut there, at the
    # new piece's corner, which becomes its 0-cell.
    cuts = {}                           # (skeleton cell, 0-cell) -> s
    for i in new:
        for nb, z, at_end in ((prev_of[i], z0[i], True), (next_of[i], z1[i], False)):
            zz = z1 if at_end else z0
            if nb < 0 or not len(chains[nb]) or zz[nb] != _NONE:
                continue
            c = int(chains[nb][-1] if at_end else chains[nb][0])
            fe = int(sk.one_support[c, 1])
            x = vp.halfcells[nb].end if at_end else vp.halfcells[nb].start
            s = _edge_param(P, x, G.edge_a[fe], G.edge_b[fe])
            if np.isfinite(s) and sk.one_s[c].min() < s < sk.one_s[c].max():
                cuts[(c, int(z))] = s
                zz[nb] = z
    cuts, n_corners = _merge_cuts(sk, G, cuts, n_corners, z0, z1, eps)
    # one family of segments bounds several V-cells of v: the half-cell ve on e's face and its
    # opposite ve.opp on the face beyond, or across e where the segments end on it (§4.1, eq. 2
    # and 3); and where v is free behind, V_P traces each V-cell from both sides, (A, v, B) on B
    # and (B, v, A) on A. The V-cells on the sides can end their pieces at different corners
    # (a tile's corner on one side only): the pieces along one mesh edge are first cut at every
    # corner of the others that lies inside them, as the skeleton cuts a 1-cell where a blocker
    # changes. Then (sub-)pieces with the same edge (either half-edge) and the same two 0-cells
    # are those lines: one 1-cell, the first of them. Its opposite is the first of the others
    # across e: one blocker the same, the other not.
    mesh = scene.mesh
    subs = {i: [(start[i], end[i], int(z0[i]), int(z1[i]))] for i in new}
    by_edge = {}
    for i in new:
        e = _undirected(mesh, vp.halfcells[i].e)
        if e < 0:
            continue
        # only pieces whose lines do run through e (a piece the shafts labelled with an edge its
        # lines miss is left whole)
        A, B = scene.vertices[mesh.start[e]], scene.vertices[mesh.end[e]]
        n = np.cross(A - P, B - P)
        n /= max(float(np.linalg.norm(n)), 1e-300)
        sa, sb = _edge_param(P, start[i], A, B), _edge_param(P, end[i], A, B)
        tol = _CORNER_GAPS * eps / max(float(np.linalg.norm(B - A)), 1e-300)
        if (abs(n @ (start[i] - P)) <= 10 * eps and abs(n @ (end[i] - P)) <= 10 * eps
                and -tol <= min(sa, sb) and max(sa, sb) <= 1 + tol):
            by_edge.setdefault(e, []).append(i)
    for e, group in by_edge.items():
        if len(group) < 2:
            continue
        A, B = scene.vertices[mesh.start[e]], scene.vertices[mesh.end[e]]
        tol = _CORNER_GAPS * eps / max(float(np.linalg.norm(B - A)), 1e-300)
        sa = {i: _edge_param(P, start[i], A, B) for i in group}
        sb = {i: _edge_param(P, end[i], A, B) for i in group}
        marks = sorted({(sa[i], int(z0[i])) for i in group} | {(sb[i], int(z1[i])) for i in group})
        if not all(np.isfinite(m[0]) for m in marks):
            continue
        for i in group:
            lo, hi = min(sa[i], sb[i]), max(sa[i], sb[i])
            inner = []
            for m, z in marks:
                if lo + tol < m < hi - tol and not (inner and m - inner[-1][0] <= tol):
                    inner.append((m, z))
            if not inner:
                continue
            if sa[i] > sb[i]:
                inner = inner[::-1]
            pts = [start[i]]
            for m, _ in inner:
                t = _edge_param(P, A + m * (B - A), start[i], end[i])
                pts.append(start[i] + t * (end[i] - start[i]))
            pts.append(end[i])
            zs = [int(z0[i])] + [z for _, z in inner] + [int(z1[i])]
            subs[i] = [(pts[k], pts[k + 1], zs[k], zs[k + 1]) for k in range(len(zs) - 1)]
    twin = {}                           # (piece, sub-piece) -> the (piece, sub-piece) it is
    opp_of = {}
    first = {}
    for i in new:
        h = vp.halfcells[i]
        for k, (_, _, za, zb) in enumerate(subs[i]):
            if za == zb:
                continue
            key = (_undirected(mesh, h.e), min(za, zb), max(za, zb))
            j = first.setdefault(key, (i, k))
            if j != (i, k):
                twin[(i, k)] = j
                g = vp.halfcells[j[0]]
                if j not in opp_of and (h.upface == g.upface) != (h.downface == g.downface):
                    opp_of[j] = (i, k)
    reps = [(i, k) for i in new for k in range(len(subs[i])) if (i, k) not in twin]
    rows = dict(piece=np.array([i for i, _ in reps], np.int64),
                sub=np.array([k for _, k in reps], np.int64),
                reason=np.array([cls[i][0] for i, _ in reps], np.int64),
                fedge=np.array([cls[i][2] for i, _ in reps], np.int64),
                s=np.array([cls[i][3] for i, _ in reps], float).reshape(-1, 2))
    return dict(v=int(v), q=q, vp=vp, rows=rows, n_corners=n_corners, chains=chains, z0=z0, z1=z1,
                cuts=cuts, subs=subs, twin=twin, opp=opp_of,
                unmatched=int(sum(c[0] == REASONS.index("UNMATCHED") and b for c, b in zip(cls, bounds))),
                thin=int(H - bounds.sum()))


def _representative(sk, ix, scene, v):
    """The mesh vertex whose cells stand for v's: the first vertex on faces of v's point (of
    the vertices at v's place within ε, for one that is no point: inside a chain of edges)."""
    q = ix["point_of"].get(int(v), -1)
    if q < 0:
        return ix["first_at"].get(_place(scene, v), int(v))
    vs = np.asarray(sk.point_vertices[q], np.int64)
    vs = vs[np.isin(vs, ix["used"])]
    return int(vs.min()) if len(vs) else int(v)


def _merge_cuts(sk, G, cuts, n_corners, z0, z1, eps):
    """Cuts of one skeleton cell within the corner tolerance of each other are one 0-cell:
    the corners of new pieces there (found apart, their directions just over the tolerance
    apart) become the first of them, and the corners no piece uses any more are dropped.
    Returns the cuts {(cell, 0-cell): s} and the number of corners left, with z0 and z1
    renumbered."""
    alias = {}
    by_cell = {}
    for (c, z), s in cuts.items():
        by_cell.setdefault(c, []).append((s, z))
    out = {}
    for c, pts in by_cell.items():
        fe = int(sk.one_support[c, 1])
        tol = _CORNER_GAPS * eps / max(float(np.linalg.norm(G.edge_b[fe] - G.edge_a[fe])), 1e-300)
        pts.sort()
        kept = []
        for s, z in pts:
            if kept and s - kept[-1][0] <= tol:
                s0, z_ = kept[-1]
                if z != z_ and z < 0:
                    alias[z] = z_
                    continue
                if z != z_ and z_ < 0:
                    alias[z_] = z
                    kept[-1] = (s0, z)
                    continue
                if z == z_:
                    continue
            kept.append((s, z))
        for s, z in kept:
            out[(c, z)] = s
    if not alias:
        return out, n_corners

    def find(z):
        seen = set()
        while z in alias and z not in seen:     # (two aliases of one pair would loop)
            seen.add(z)
            z = alias[z]
        return z

    for zz in (z0, z1):
        zz[:] = [find(int(z)) if z < 0 and z != _NONE else z for z in zz]
    out = {(c, find(z)): s for (c, z), s in out.items()}
    used = sorted({int(z) for zz in (z0, z1) for z in zz if z < 0 and z != _NONE}, reverse=True)
    renum = {z: -1 - k for k, z in enumerate(used)}
    for zz in (z0, z1):
        zz[:] = [renum.get(int(z), z) for z in zz]
    out = {(c, renum.get(z, z)): s for (c, z), s in out.items()}
    return out, len(used)


def _shared_lines(sk, scene, z_vert, z_line, z_dir, z_seg, z_blk, z_gen):
    """One 0-cell for each maximal free segment that new corners of different vertices, or a
    new corner and a 0-cell already in ``sk``, both are: a corner's line from its vertex v
    through the corner is another 0-cell's line where that line passes within the corner gap
    of v, parallel to it within ε over the scene's size, and their segments share more than
    the gap. (A line through two vertices of one face, or through v and the end of a skeleton
    family's edge: the corners of both vertices, and the END 0-cell, are one line.)

    Returns (target, keep, widened, joined, on_skeleton): ``target`` (K,) the 0-cell id each
    new corner becomes (new corners numbered from ``sk.n_zero_cells`` in order, before the
    dropped ones are taken out), ``keep`` (K,) whether it stays a row, ``widened`` {0-cell:
    (segment, blockers, generators or None)} for the rows already in ``sk`` that change, and the
    counts of new corners that became another corner and a skeleton 0-cell. A group's 0-cell is
    a 0-cell already in ``sk`` if it holds one, else a new one: of those, its skeleton 0-cell
    (the lowest id), else a corner on a grazing cell's line (it carries generators), else its
    first corner. A plain corner (no generators) becomes the grazing cell's line where its
    group holds one, else its segment the union of its group's plain corners' segments, each
    end with its blocker (the corner of one vertex is where its pieces end, seen from one side:
    the line through both vertices reaches as far as either sees it free); a skeleton 0-cell
    or a grazing cell's line keeps its segment."""
    from .skeleton import KINDS

    K = len(z_vert)
    n0 = sk.n_zero_cells
    target = n0 + np.arange(K)
    if not K:
        return target, np.ones(0, bool), {}, 0, 0
    eps = scene.epsilon
    gap = _CORNER_GAPS * eps
    cos_par = np.cos(eps / max(float(scene.size), 1e-300))
    z_vert = np.asarray(z_vert, np.int64)
    Lp = np.concatenate([sk.line_point, np.asarray(z_line, float).reshape(-1, 3)])
    Ld = np.concatenate([sk.line_dir, np.asarray(z_dir, float).reshape(-1, 3)])
    Ls = np.concatenate([sk.segment, np.asarray(z_seg, float).reshape(-1, 2, 3)])
    owner = np.concatenate([np.full(n0, -1, np.int64), z_vert])
    # which 0-cell a group keeps: a skeleton 0-cell (0), a corner with generators (1), a plain one (2)
    corner = np.concatenate([sk.kind == KINDS.index("CORNER"), np.ones(K, bool)])
    rank = np.zeros(n0 + K, np.int64)
    rank[corner] = [1 if len(g) else 2 for g in
                    [sk.generators[i] for i in np.flatnonzero(corner[:n0]).tolist()] + list(z_gen)]
    pairs = []
    for v in np.unique(z_vert).tolist():
        P = np.asarray(scene.vertices[v], float)
        w = P - Lp
        off = w - np.einsum("ij,ij->i", w, Ld)[:, None] * Ld
        near = np.flatnonzero((np.einsum("ij,ij->i", off, off) <= gap * gap) & (owner != v))
        if not len(near):
            continue
        mine = n0 + np.flatnonzero(z_vert == v)
        a, b = np.nonzero(np.abs(Ld[mine] @ Ld[near].T) >= cos_par)
        k, t = mine[a], near[b]
        tk = np.sort(np.einsum("mjd,md->mj", Ls[k] - P, Ld[k]), 1)
        tt = np.sort(np.einsum("mjd,md->mj", Ls[t] - P, Ld[k]), 1)
        shared = np.minimum(tk[:, 1], tt[:, 1]) - np.maximum(tk[:, 0], tt[:, 0]) > gap
        pairs.append((k[shared], t[shared]))
    a, b = (np.concatenate(x) for x in zip(*pairs)) if pairs else (np.zeros(0, np.int64),) * 2
    lab = union_labels(n0 + K, a, b)
    groups = {}
    for i in np.unique(np.concatenate([a, b])).tolist():
        groups.setdefault(int(lab[i]), []).append(i)
    keep = np.ones(K, bool)
    widened = {}
    joined = on_skeleton = 0
    blk = lambda i, j: int(z_blk[i - n0][j] if i >= n0 else sk.blockers[i, j])
    for members in groups.values():
        # a 0-cell already in sk keeps its id (cells end on it): the group becomes it
        t = min([i for i in members if i < n0] or members, key=lambda i: (rank[i], i))
        for i in members:
            if i >= n0 and i != t:
                target[i - n0] = t
                keep[i - n0] = False
                joined += int(rank[t] > 0)
                on_skeleton += int(rank[t] == 0)
        if rank[t] != 2:
            continue
        graze = [i for i in members if i >= n0 and rank[i] == 1]
        if graze:
            # a plain corner from an earlier call, on the line of a grazing cell cut now: it
            # becomes that line, as it would have had the vertices been added at once
            g = graze[0]
            widened[t] = (Ls[g].copy(), np.array([blk(g, 0), blk(g, 1)], np.int64), z_gen[g - n0])
            continue
        # the union of the plain corners' segments along t's line (a corner's segment runs along
        # its direction: from behind its vertex to the corner), each end with its blocker; t's
        # own end where another is within the gap of it
        d = Ld[t]
        ends = [(float(Ls[i][j] @ d), i, j) for i in members if rank[i] == 2 and (i >= n0 or i == t)
                for j in (0, 1)]
        seg, bl = [Ls[t][0].copy(), Ls[t][1].copy()], [blk(t, 0), blk(t, 1)]
        lo, hi = min(ends), max(ends)
        if lo[0] < float(Ls[t][0] @ d) - gap:
            seg[0], bl[0] = Ls[lo[1]][lo[2]].copy(), blk(lo[1], lo[2])
        if hi[0] > float(Ls[t][1] @ d) + gap:
            seg[1], bl[1] = Ls[hi[1]][hi[2]].copy(), blk(hi[1], hi[2])
        if t >= n0:
            z_seg[t - n0], z_blk[t - n0] = seg, bl
        elif not (np.array_equal(seg, Ls[t]) and bl == sk.blockers[t].tolist()):
            widened[t] = (np.array(seg), np.array(bl, np.int64), None)
    return target, keep, widened, joined, on_skeleton


def _need_generators(sk):
    if sk._generators is None:
        raise VisibilityError("this skeleton was loaded from a file, which keeps no tangent wedges of its "
                              "edges: the vertex cells cannot be added or linked to V-cells here; build it "
                              "again (its stored vertex cells are kept and can be read)")


def _at_epsilon(scene, eps):
    """``scene`` with the skeleton's ε (the V-cells' tolerances must be the skeleton's)."""
    if np.isclose(scene.epsilon, eps, rtol=1e-12, atol=0):
        return scene
    from .scene import Scene
    work = Scene.from_polygons(scene.vertices, scene.faces, scene.lights, face_object=scene.face_object,
                               object_names=scene.object_names, epsilon=eps)
    if work.n_faces != scene.n_faces:
        raise VisibilityError("the scene changed its faces when given the skeleton's epsilon")
    return work


def _vertices(scene, vertices):
    used = np.unique(scene.mesh.start)
    if vertices is None:
        return used
    v = np.asarray(vertices)
    if v.ndim != 1 or (len(v) and not np.issubdtype(v.dtype, np.integer)):
        raise VisibilityError("vertices must be a list of mesh vertex indices")
    bad = v[~np.isin(v, used)]
    if len(bad):
        raise VisibilityError(f"vertex {int(bad[0])} is not a vertex of any face of the scene "
                              f"({len(scene.vertices)} vertices, {len(used)} of them on faces)")
    return np.unique(v).astype(np.int64)


def _up_end(scene, P, d, up, far):
    """The up end of the segment from P against direction d, on face ``up`` (P for OWN,
    ``far`` away for nothing)."""
    if up == OWN:
        return P.copy()
    if up >= 0:
        n, off = scene.face_normals[up], scene.face_offsets[up]
        den = float(n @ d)
        if abs(den) > 1e-12:
            t = float(n @ P - off) / den
            if t >= -scene.epsilon:             # (a plane through P itself: t rounds either way)
                return P - max(t, 0.0) * d
    return P - far * d


def add_vertex_cells(sk, scene, vertices=None, progress=None, cancel=None) -> dict:
    """Add to skeleton ``sk`` (built from ``scene``) the VE 1-cells of the V-cells of
    ``vertices`` (mesh vertex ids; default every vertex of a face) that are not its grazing VE
    1-cells, and their CORNER 0-cells (module docstring). Vertices whose cells are in ``sk``
    already are skipped. progress(fraction) is called per block of vertices; cancel() -> True
    stops with :class:`core.Cancelled` and leaves ``sk`` as it was. Returns the report, also
    stored as ``sk.report["vertex_cells"]`` (added up over calls)."""
    import time

    from .skeleton import KINDS, _far
    from .workers import map_items, n_threads

    t0 = time.perf_counter()
    _need_generators(sk)
    if "blocker_changes" not in sk.report:
        raise VisibilityError("this skeleton was built without its 1-cells (one_cells=False): the vertex "
                              "cells are linked to its VE 1-cells, so build it with them")
    scene = _at_epsilon(scene, sk.epsilon)
    todo = _vertices(scene, vertices)
    ix = _index(sk, scene)
    # mesh vertices merged into one point (duplicates within ε) have one V_P: its cells are
    # made once, for the first of them
    done_v = set(sk.cell_vertices.tolist())
    todo = np.unique([_representative(sk, ix, scene, v) for v in todo.tolist()]).astype(np.int64)
    todo = np.array([v for v in todo.tolist() if v not in done_v], np.int64)
    results = []
    block = 2 * n_threads()             # vertices per step: cancel is heard between steps
    for b0 in range(0, len(todo), block):
        if cancel and cancel():
            raise Cancelled("vertex cells cancelled")
        results += map_items(lambda v: _vertex_cells(sk, scene, ix, int(v)), list(todo[b0:b0 + block]))
        if progress:
            progress(min(1.0, (b0 + block) / max(len(todo), 1)))
    if cancel and cancel():
        raise Cancelled("vertex cells cancelled")
    far = _far(scene, scene.vertices)      # (the same for every call: a vertex's segments are its own)
    n0, E = sk.n_zero_cells, ix["E"]
    z_line, z_dir, z_seg, z_blk, z_gen, z_vert = [], [], [], [], [], []
    G = sk._generators
    cols = {k: [] for k in ("kind", "support", "s", "ends", "blockers", "vertex", "edge", "piece", "sub", "points",
                            "reason", "opp_blockers", "opp_edge")}
    rep = dict(vertices=0, half_cells=0, in_skeleton=0, unmatched_pieces=0, thin_pieces=0, corners_new=0,
               corners_on_skeleton=0, open_chain_pieces=0, by_reason={r: 0 for r in REASONS})
    n_new = 0
    all_cuts = []
    for res in results:
        v, q, vp = res["v"], res["q"], res["vp"]
        P = vp.point
        rows = res["rows"]
        k = len(rows["piece"])
        # this vertex's cells in order along their families: by edge label, then s
        lab = np.array([vp.halfcells[i].e for i in rows["piece"]], np.int64)
        order = np.lexsort((rows["s"].min(1) if k else np.zeros(0), lab))
        z_base = n0 + len(z_line)
        glob_zero = lambda z: z if z >= 0 else z_base + (-1 - z)
        # the corners' 0-cells: the line from v through the corner, from the up blocker of the
        # first piece that starts or ends there to the corner on its down blocker
        first = {}
        for j in order:
            i, sub = int(rows["piece"][j]), int(rows["sub"][j])
            h = vp.halfcells[i]
            a, b, za, zb = res["subs"][i][sub]
            for z, x in ((za, a), (zb, b)):
                if z < 0 and z not in first:
                    first[z] = (x, h.upface, h.downface)
        cut_at = {z: (c, s_cut) for (c, z), s_cut in res["cuts"].items() if z < 0}
        for kk in range(res["n_corners"]):
            if -1 - kk in cut_at:
                # where it cuts a grazing cell it is that cell's line at the cut: it grazes v's
                # point and the cell's edge, between the cell's blockers
                c, s_cut = cut_at[-1 - kk]
                fe = int(sk.one_support[c, 1])
                xe = G.edge_a[fe] + s_cut * (G.edge_b[fe] - G.edge_a[fe])
                d = (xe - P) / np.linalg.norm(xe - P)
                b0, b1 = (int(b) for b in sk.one_blockers[c])
                z_line.append(P - (P @ d) * d)
                z_dir.append(d)
                z_seg.append([_up_end(scene, P, d, b0, far), _up_end(scene, xe, -d, b1, far)])
                z_blk.append([b0, b1])
                z_gen.append(sk.one_support[c, :2].astype(np.int64).copy())
                z_vert.append(v)
                continue
            # (a corner merged from both sides of v is one line: its segment is the first piece's)
            x, up, down = first[-1 - kk]
            d = (x - P) / np.linalg.norm(x - P)
            z_line.append(P - (P @ d) * d)
            z_dir.append(d)
            z_seg.append([_up_end(scene, P, d, up, far), x])
            z_blk.append([up, down])
            z_gen.append(np.zeros(0, np.int64))
            z_vert.append(v)
        for j in order:
            i, sub = int(rows["piece"][j]), int(rows["sub"][j])
            h = vp.halfcells[i]
            a, b, za, zb = res["subs"][i][sub]
            cols["kind"].append(VE_V)
            cols["support"].append([E + q if q >= 0 else -1, rows["fedge"][j], -1])
            cols["s"].append([0.0, 1.0])
            cols["ends"].append([glob_zero(za), glob_zero(zb)])
            cols["blockers"].append([h.upface, h.downface])
            cols["vertex"].append(v)
            cols["edge"].append(h.e)
            cols["piece"].append(i)
            cols["sub"].append(sub)
            cols["points"].append([P, a, b])
            cols["reason"].append(rows["reason"][j])
            o = res["opp"].get((i, sub))
            g = None if o is None else vp.halfcells[o[0]]
            cols["opp_blockers"].append([-1, -1] if g is None else [g.upface, g.downface])
            cols["opp_edge"].append(-1 if g is None else g.e)
            rep["by_reason"][REASONS[int(rows["reason"][j])]] += 1
        for (c, z), s_cut in res["cuts"].items():
            all_cuts.append((c, s_cut, glob_zero(z)))
        n_new += k
        rep["vertices"] += 1
        rep["half_cells"] += len(vp.halfcells)
        rep["in_skeleton"] += int(sum(len(c) > 0 for c in res["chains"]))
        rep["unmatched_pieces"] += res["unmatched"]
        rep["thin_pieces"] += res["thin"]
        zs = [z for i, sub in zip(rows["piece"], rows["sub"]) for z in res["subs"][int(i)][int(sub)][2:]]
        rep["corners_on_skeleton"] += sum(z >= 0 for z in zs)
        rep["open_chain_pieces"] += len(vp.open_chains)
    # corners of different vertices on one line, or on a 0-cell already there, are one 0-cell
    target, keep, widened, rep["corners_joined"], rep["corners_on_skeleton_lines"] = _shared_lines(
        sk, scene, z_vert, z_line, z_dir, z_seg, z_blk, z_gen)
    row = n0 + np.cumsum(keep) - 1                     # the new rows' ids, the dropped taken out
    final = np.where(target >= n0, row[np.maximum(target - n0, 0)], target)
    at = lambda z: np.where(z >= n0, final[np.maximum(z - n0, 0)], z)
    cols["ends"] = at(np.array(cols["ends"], np.int64).reshape(-1, 2))
    all_cuts = [(c, s_cut, int(at(z))) for c, s_cut, z in all_cuts]
    z_line, z_dir, z_seg, z_blk, z_gen = ([x for x, k in zip(col, keep) if k]
                                          for col in (z_line, z_dir, z_seg, z_blk, z_gen))
    rep["corners_new"] = int(keep.sum())
    # everything is computed: now change the skeleton
    _vertex_columns(sk)
    for i, (seg, blk, gens) in widened.items():
        sk.segment[i], sk.blockers[i] = seg, blk
        if gens is not None:
            sk.generators[i] = gens
            sk._gi = None
    Z = len(z_line)
    if Z:
        sk.kind = np.concatenate([sk.kind, np.full(Z, KINDS.index("CORNER"), np.int64)])
        sk.generators = sk.generators + z_gen
        sk.line_point = np.concatenate([sk.line_point, np.array(z_line)])
        sk.line_dir = np.concatenate([sk.line_dir, np.array(z_dir)])
        sk.segment = np.concatenate([sk.segment, np.array(z_seg).reshape(-1, 2, 3)])
        sk.blockers = np.concatenate([sk.blockers, np.array(z_blk, np.int64)])
        sk.degenerate = np.concatenate([sk.degenerate, np.zeros(Z, bool)])
        sk._gi = None
    if n_new:
        cat = lambda a, x, dt: np.concatenate([a, np.array(x, dt).reshape((-1,) + a.shape[1:])])
        sk.one_kind = cat(sk.one_kind, cols["kind"], np.int64)
        sk.one_support = cat(sk.one_support, cols["support"], np.int64)
        sk.one_s = cat(sk.one_s, cols["s"], float)
        sk.one_ends = cat(sk.one_ends, cols["ends"], np.int64)
        sk.one_orientation = cat(sk.one_orientation, np.zeros((n_new, 2)), np.int64)
        sk.one_blockers = cat(sk.one_blockers, cols["blockers"], np.int64)
        sk.one_vertex = cat(sk.one_vertex, cols["vertex"], np.int64)
        sk.one_edge = cat(sk.one_edge, cols["edge"], np.int64)
        sk.one_piece = cat(sk.one_piece, cols["piece"], np.int64)
        sk.one_sub = cat(sk.one_sub, cols["sub"], np.int64)
        sk.one_points = cat(sk.one_points, cols["points"], float)
        sk.one_reason = cat(sk.one_reason, cols["reason"], np.int64)
        sk.one_opp_blockers = cat(sk.one_opp_blockers, cols["opp_blockers"], np.int64)
        sk.one_opp_edge = cat(sk.one_opp_edge, cols["opp_edge"], np.int64)
    rep["cells_cut"] = _cut(sk, all_cuts)
    sk.cell_vertices = np.union1d(sk.cell_vertices, todo).astype(np.int64)
    rep["cells_new"] = n_new
    rep["seconds"] = round(time.perf_counter() - t0, 3)
    old = sk.report.get("vertex_cells")
    if old:
        for key, val in rep.items():
            if key == "by_reason":
                for r, n in val.items():
                    old["by_reason"][r] = old["by_reason"].get(r, 0) + n
            else:
                old[key] = round(old.get(key, 0) + val, 3)
        rep = old
    sk.report["vertex_cells"] = rep
    return json.loads(json.dumps(rep))


def _cut(sk, cuts):
    """Cut skeleton 1-cells at (cell, s, 0-cell) points: the cell keeps its first piece, the
    others are appended (same kind, support and blockers), so no 1-cell id changes. Returns
    the number of cells cut."""
    if not cuts:
        return 0
    by = {}
    for c, s, z in cuts:
        by.setdefault(int(c), []).append((float(s), int(z)))
    rows = []
    for c, pts in by.items():
        s0, s1 = sk.one_s[c]
        e0, e1 = sk.one_ends[c]
        pts.sort(reverse=bool(s0 > s1))
        ss = [s0] + [p[0] for p in pts] + [s1]
        zs = [e0] + [p[1] for p in pts] + [e1]
        sk.one_s[c] = ss[:2]
        sk.one_ends[c] = zs[:2]
        rows += [(c, ss[k], ss[k + 1], zs[k], zs[k + 1]) for k in range(1, len(ss) - 1)]
    src = np.array([r[0] for r in rows], np.int64)
    for name in ("one_kind", "one_support", "one_orientation", "one_blockers") + VERTEX_COLUMNS:
        a = getattr(sk, name)
        setattr(sk, name, np.concatenate([a, a[src]]))
    sk.one_s = np.concatenate([sk.one_s, np.array([[r[1], r[2]] for r in rows])])
    sk.one_ends = np.concatenate([sk.one_ends, np.array([[r[3], r[4]] for r in rows], np.int64)])
    return len(by)


def _vertex_columns(sk):
    """Give ``sk`` the VE_V columns over all its 1-cells (-1 / NaN on the other 1-cells)."""
    C = sk.n_one_cells
    for name in VERTEX_COLUMNS:
        a = getattr(sk, name)
        if len(a) != C:
            b = np.full((C,) + a.shape[1:], np.nan if a.dtype.kind == "f" else -1, a.dtype)
            b[: len(a)] = a[:C]
            setattr(sk, name, b)


def vertex_cell_lines(sk, c, s):
    """Lines (points (M,3), unit directions (M,3)) of VE_V cell c at s (M,) along its piece:
    from its vertex through start + s (end - start)."""
    v, a, b = sk.one_points[c]
    x = a[None] + np.asarray(s, float)[:, None] * (b - a)[None]
    u = x - v[None]
    u /= np.linalg.norm(u, axis=1)[:, None]
    return np.repeat(v[None], len(u), 0), u


def _stored_lines(sk, rows, P, pa, pb, eps):
    """(row, flipped) of the VE_V cell among ``rows`` whose lines are those from P through
    pa and pb, either way round (each end's line within the corner tolerance of the cell's,
    both ends on one side of P or both on the other), the best fitting; None for none."""
    if not len(rows):
        return None
    (d0, d1), (r0, r1) = _corner_dirs(P, np.stack([pa, pb]))
    A, _ = _corner_dirs(P, sk.one_points[rows, 1])
    B, _ = _corner_dirs(P, sk.one_points[rows, 2])
    c0, c1 = _cos_tol(eps, np.array([r0, r1]))
    # a line through v is one whichever way from v (its pieces on both sides are one cell),
    # but both ends turn together: a -> -b is another family in the same plane
    ends = lambda X, Y, sgn: np.minimum(sgn * (X @ d0) - c0, sgn * (Y @ d1) - c1)
    fit = np.stack([np.maximum(ends(A, B, 1), ends(A, B, -1)), np.maximum(ends(B, A, 1), ends(B, A, -1))], 1)
    k, flip = np.unravel_index(int(np.argmax(fit)), fit.shape)
    return (int(rows[k]), bool(flip)) if fit[k, flip] >= 0 else None


def linked_vcells(sk, scene, v):
    """V_P of mesh vertex v (no lights) with ``one_cells`` (a list, per half-cell, of the
    skeleton's 1-cells that make it up, from its start to its end; empty for a piece of a thin
    loop that no skeleton cell holds) and ``corner_cells`` (H,2) the 0-cells at its start and
    end (-1 where the corner lies inside a skeleton cell), from the cells that
    :func:`add_vertex_cells` stored for v (its VE_V cells found by their piece)."""
    _need_generators(sk)
    scene = _at_epsilon(scene, sk.epsilon)
    ix = _index(sk, scene)
    v = _representative(sk, ix, scene, int(_vertices(scene, [v])[0]))
    if v not in set(sk.cell_vertices.tolist()):
        raise VisibilityError(f"vertex {v} has no vertex cells in this skeleton: run add_vertex_cells first")
    res = _vertex_cells(sk, scene, ix, v)
    vp = res["vp"]
    P = np.asarray(vp.point, float)
    mine = np.flatnonzero((sk.one_kind == VE_V) & (sk.one_vertex == v))
    row_of = dict(zip(zip(sk.one_piece[mine].tolist(), sk.one_sub[mine].tolist()), mine.tolist()))
    tw, subs = res["twin"], res["subs"]
    # a sub-piece whose twin is not the one stored: the corners this vertex adds join the
    # skeleton, and corners within the tolerance of each other can then group otherwise, so
    # that a sub-piece is the twin of another copy of its lines. Its cell is the stored one
    # whose lines run through its ends, seen from v (within the corner tolerance)
    found = {}
    for i in subs:
        for k, (pa, pb, _, _) in enumerate(subs[i]):
            if tw.get((i, k), (i, k)) not in row_of:
                same_edge = mine[_undirected(scene.mesh, sk.one_edge[mine]) == _undirected(scene.mesh, vp.halfcells[i].e)]
                found[(i, k)] = _stored_lines(sk, same_edge, P, pa, pb, scene.epsilon)
    lost = [key[0] for key, got in found.items() if got is None]
    if lost:
        raise VisibilityError(f"vertex {v}'s V-cells no longer match the cells stored for it (piece {lost[0]}): "
                              "was the skeleton built from this scene?")
    vp.one_cells = list(res["chains"])
    corners = np.stack([res["z0"], res["z1"]], 1)
    for i in subs:
        # each sub-piece is the stored cell of the sub-piece it is; its ends in this order
        cells, ends = [], []
        for k, (_, _, za, zb) in enumerate(subs[i]):
            r = tw.get((i, k), (i, k))
            if (i, k) in found:
                c, flip = found[(i, k)]
            else:
                c, flip = row_of[r], za != subs[r[0]][r[1]][2]
            a, b = sk.one_ends[c]
            cells.append(c)
            ends.append((b, a) if flip else (a, b))
        vp.one_cells[i] = np.array(cells, np.int64)
        corners[i] = (ends[0][0], ends[-1][1])
    corners[corners == _NONE] = -1
    vp.corner_cells = corners
    return vp
