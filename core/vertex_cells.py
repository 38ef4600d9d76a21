"""V-cells of a scene vertex (paper §5.1, Fig. 5): every direction leaving the vertex that
does not enter a solid, not one face's hemisphere.

At a vertex v the faces through it (its own faces, and faces it merely touches) cut the sphere
of directions along their planes. Those planes form a central arrangement whose cells are
convex cones; inside one cone the local geometry does not change, so each cone is either
*solid* (it enters a closed mesh: behind the faces, by the nearest-feature pseudonormal test)
or *free*. For a free cone C, V_P restricted to C is V_P of a point with its own faces removed
and every target clipped to C; the segments through v have v itself as up blocker (``OWN``,
the paper's "v serves as the up member") when −C is solid, and the face behind otherwise
(a line grazing v). Cone boundaries between two free cones of the same kind are seams: their
pieces cancel, and FormLoops joins the chains across them; the other cone boundaries are v's
horizon (``HORIZON``).

Inside an open sheet (v's faces close into fans round it, and no solid), a line through v
either crosses the sheet there, and its segments end at v (``OWN``), or grazes it and runs on
behind v. In a planar sheet every line off its plane crosses (``inside_sheet``); in a folded or
bent one (a non-planar mesh, a room's edge or corner) the two kinds are parted by convex cones
(:func:`sheet_lunes`, else :func:`fan_cones`), which are left out of the pieces of the other kind
as occluders are, so they do not cut the targets into thin cones.
"""
from __future__ import annotations

import numpy as np

from .polyhedron import (HORIZON, OWN, VisibilityPolyhedron, face_frames, group_base, own_pieces, successor_walks,
                         targets_and_pool)
#: seam labels: -SEAM - i for the plane of star plane i
SEAM = 100
#: the label of a sheet lune's sides along its meridians (seams: the pieces are dropped)
LUNE = -50
#: the star's planes at most this far from its mean normal, for :func:`sheet_lunes`
SHEET_TILT = np.cos(np.radians(84.0))


def _components(scene):
    """(face component (F,), component closed (C,) bool), cached on the scene: faces joined
    through shared mesh edges; closed when no half-edge of it is open or non-manifold."""
    cached = getattr(scene, "_vertex_cell_components", None)
    if cached is not None:
        return cached
    comp, closed = scene.mesh.components(scene.n_faces)
    scene._vertex_cell_components = (comp, closed)
    return comp, closed


def star_polygons(scene, pieces):
    """The polygons of the star made of the pieces through a point: [(vertices (k,3), unit
    normal, face)], each planar face whole (once), and each piece of a non-planar face through
    the point on its own (a non-planar face is its triangles, in planes of their own)."""
    folded = scene.nonplanar_faces()
    out, seen = [], set()
    for p in np.asarray(pieces)[np.argsort(scene.piece_face[pieces], kind="stable")]:
        f = int(scene.piece_face[p])
        if folded[f]:
            out.append((scene.piece_verts[p, : scene.piece_nv[p]], scene.piece_normals[p], f))
        elif f not in seen:
            seen.add(f)
            out.append((scene.vertices[scene.faces[f]], scene.face_normals[f], f))
    return out


def local_sectors(point, polygons, tol):
    """The angular sector of each polygon (vertices, n, face) at ``point``: (a, b, n, full)
    with a, b unit directions of its boundary (the polygon turns counter-clockwise about n
    from a to b), full where the point is inside it (the sector is the whole plane)."""
    out = []
    for V, n, _ in polygons:
        d = np.linalg.norm(V - point, axis=1)
        k = int(np.argmin(d))
        if d[k] <= tol:
            a = V[(k + 1) % len(V)] - point
            b = V[(k - 1) % len(V)] - point
            out.append((a / np.linalg.norm(a), b / np.linalg.norm(b), n, False))
            continue
        on_edge = None
        for i in range(len(V)):
            e = V[(i + 1) % len(V)] - V[i]
            L = np.linalg.norm(e)
            t = (point - V[i]) @ e / L
            if 0 < t < L and np.linalg.norm(point - V[i] - t * e / L) <= tol:
                on_edge = e / L
                break
        if on_edge is not None:
            out.append((on_edge, -on_edge, n, False))
        else:
            out.append((np.array([1.0, 0, 0]), np.array([1.0, 0, 0]), n, True))
    return out


def fan_cycles(sectors):
    """The closed fans among the sectors (:func:`local_sectors`) round the vertex: lists of
    sector indices, each sector's end ray the start ray of the next, back to the first (v is
    inside each of those sheets, turning one way). Sectors of an open fan (v on that sheet's
    border) are in none. [] where a ray is the start or end of two sectors (the fans are not
    told apart) or one sector is a whole plane."""
    if not len(sectors) or any(full for *_, full in sectors):
        return []
    A = np.array([a for a, *_ in sectors])
    B = np.array([b for _, b, *_ in sectors])
    match = B @ A.T > 1 - 1e-9
    if match.sum(1).max() > 1 or match.sum(0).max() > 1:
        return []
    nxt = np.where(match.any(1), np.argmax(match, axis=1), -1)
    # (each sector has one predecessor at most, so a walk from inside a chain never reaches a
    # cycle: any start order finds the cycles whole)
    return successor_walks(nxt, np.arange(len(A)))[0]


def crosses_fans(fans, d):
    """(M,) bool: the lines along d (M,3) cross one of the closed fans (each a list of sectors)
    at v: d and -d are on its two sides (by the nearest-feature test of :func:`enters_solid`)."""
    d = np.asarray(d, float).reshape(-1, 3)
    out = np.zeros(len(d), bool)
    for f in fans:
        out |= enters_solid(f, d) != enters_solid(f, -d)
    return out


def unique_planes(normals):
    """The planes through v of the unit normals, each once (a normal and its opposite are one)."""
    N = []
    for n in normals:
        if not any(abs(n @ m) > 1 - 1e-9 for m in N):
            N.append(n)
    return np.array(N).reshape(-1, 3)


def fan_cones(fans):
    """{crossing: [(m, labels)]}: the cells of the arrangement of the closed fans' planes,
    convex cones {d : m·d >= 0}, split by whether their lines cross one of the fans at v (any
    closed fans; :func:`sheet_lunes` gives fewer, wider cones where one fan is a height field)."""
    N = unique_planes([n for f in fans for _, _, n, _ in f])
    cells = arrangement_cells(N)
    crossing = crosses_fans(fans, np.array([r for _, r in cells]))
    out = {True: [], False: []}
    for (signs, _), c in zip(cells, crossing):
        out[bool(c)].append((signs[:, None] * N, np.full(len(N), HORIZON)))
    return out


def sheet_lunes(sectors):
    """The lunes of a vertex inside an open, non-planar sheet, or None.

    ``sectors`` (:func:`local_sectors`) of one closed fan round v (:func:`fan_cycles`)
    whose normals all lie within 84° of their mean n̄ (``SHEET_TILT``), turning once about it. On the
    sphere of directions the sheet is a closed curve S of great-circle arcs (one per sector),
    and the line along d crosses the sheet at v (v is its up blocker, ``OWN``) where d and -d
    are on opposite sides of S. Cut the sphere at the azimuths about n̄ of the fan's rays and of
    their opposites: in each lune S is the arc of one sector i and -S that of one sector k, so
    d (in the lune) crosses where sign(n_i·d) == sign(n_k·d) and grazes (the segment runs on
    behind v) where they differ.

    Returns (n̄, x, y, breaks (L,) sorted azimuths in [0, 2π), ni (L,3), nk (L,3)): lune j runs
    from breaks[j] to breaks[j+1] (cyclic)."""
    A = np.array([a for a, *_ in sectors])
    B = np.array([b for _, b, *_ in sectors])
    N = np.array([n for _, _, n, _ in sectors])
    ang = np.arctan2(np.einsum("ij,ij->i", np.cross(A, B), N), np.einsum("ij,ij->i", A, B)) % (2 * np.pi)
    nbar = (ang[:, None] * N).sum(0)
    if np.linalg.norm(nbar) == 0:
        return None
    nbar /= np.linalg.norm(nbar)
    if np.min(N @ nbar) <= SHEET_TILT:
        return None
    x = np.cross(nbar, [1.0, 0, 0] if abs(nbar[0]) < 0.9 else [0, 1.0, 0])
    x /= np.linalg.norm(x)
    y = np.cross(nbar, x)
    az = lambda D: np.arctan2(D @ y, D @ x) % (2 * np.pi)
    pa, pb = az(A), az(B)
    span = (pb - pa) % (2 * np.pi)
    # each sector turns positively about n̄ (less than half a turn), and together once
    if np.any(span <= 0) or np.any(span >= np.pi) or abs(span.sum() - 2 * np.pi) > 1e-6:
        return None
    br = np.sort(np.concatenate([pa, (pa + np.pi) % (2 * np.pi)]))
    br = br[np.concatenate([[True], np.diff(br) > 1e-9])]
    if len(br) > 1 and br[-1] - br[0] > 2 * np.pi - 1e-9:
        br = br[:-1]
    mid = (br + np.diff(np.append(br, br[0] + 2 * np.pi)) / 2) % (2 * np.pi)
    of = lambda phi: np.argmax(((phi[:, None] - pa[None]) % (2 * np.pi)) < span[None], axis=1)
    return nbar, x, y, br, N[of(mid)], N[of((mid + np.pi) % (2 * np.pi))]


def lune_cones(lunes, crossing):
    """The convex cones [(m (4,3), labels (4,))] of the directions of :func:`sheet_lunes` whose
    line crosses the sheet at v (``crossing``), or grazes it there (not crossing): per lune,
    the two meridian planes (label ``LUNE``) and the planes of its arcs of S and -S
    (``HORIZON``). Lunes where S and -S are one arc have no grazing directions. The crossing
    directions also get the two convex cones about ±n̄ above (below) every sector's plane:
    they lie in the crossing region and cover the poles, where every lune's cone meets the
    others at one point (the union left specks of the pair regions there)."""
    nbar, x, y, br, ni, nk = lunes
    lo = br
    hi = np.append(br[1:], br[0] + 2 * np.pi)
    w = lambda phi: np.cos(phi)[:, None] * y - np.sin(phi)[:, None] * x      # n̄ × u(φ)
    wl, wh = w(lo), -w(hi)
    out = []
    for j in range(len(br)):
        same = np.abs(ni[j] - nk[j]).max() < 1e-12
        if not crossing and same:
            continue
        for s, t in ((1.0, 1.0), (-1.0, -1.0)) if crossing else ((1.0, -1.0), (-1.0, 1.0)):
            m = np.array([wl[j], wh[j], s * ni[j], t * nk[j]])
            lab = np.array([LUNE, LUNE, HORIZON, HORIZON])
            out.append((m[:3], lab[:3]) if same else (m, lab))
    if crossing:
        n = np.unique(np.concatenate([ni, nk]), axis=0)
        out += [(s * n, np.full(len(n), HORIZON)) for s in (1.0, -1.0)]
    return out


def in_crossing(lunes, d):
    """(M,) bool: the lines along directions d (M,3) cross the sheet of :func:`sheet_lunes`."""
    nbar, x, y, br, ni, nk = lunes
    phi = np.arctan2(d @ y, d @ x) % (2 * np.pi)
    j = (np.searchsorted(br, phi, side="right") - 1) % len(br)
    return np.sign(np.einsum("ij,ij->i", d, ni[j])) == np.sign(np.einsum("ij,ij->i", d, nk[j]))


def arrangement_cells(N):
    """[(signs (k,), representative direction)] of every cell of the arrangement of the planes
    through the origin with normals N (k,3)."""
    k = len(N)
    if k == 0:
        return [(np.zeros(0), np.array([0, 0, 1.0]))]
    reps = []
    if k == 1:
        reps = [N[0], -N[0]]
    else:
        for i in range(k):
            for j in range(i + 1, k):
                x = np.cross(N[i], N[j])
                if np.linalg.norm(x) < 1e-9:
                    continue
                x /= np.linalg.norm(x)
                ni = N[i] - (N[i] @ x) * x
                nj = N[j] - (N[j] @ x) * x
                for s in (1.0, -1.0):
                    for si in (1.0, -1.0):
                        for sj in (1.0, -1.0):
                            r = s * x + 1e-4 * (si * ni / np.linalg.norm(ni) + sj * nj / np.linalg.norm(nj))
                            reps.append(r / np.linalg.norm(r))
        if not reps:            # all planes through one line and parallel: k == 1 really
            reps = [N[0], -N[0]]
    reps = np.array(reps)
    sg = np.sign(reps @ N.T)
    ok = np.all(sg != 0, axis=1)
    reps, sg = reps[ok], sg[ok]
    keys, inv = np.unique(sg, axis=0, return_inverse=True)
    inv = inv.ravel()
    out = []
    for c in range(len(keys)):
        r = reps[inv == c].sum(0)
        out.append((keys[c], r / np.linalg.norm(r)))
    return out


def _covers_disk(sectors) -> bool:
    """Whether the sectors of one plane, facing one way, cover the whole disk around the point
    (a point inside a face, or a vertex inside a sheet of faces in one plane; the two sides of a
    sheet modelled twice, back to back, are two sheets)."""
    groups = []                                   # [normal, angle]
    for a, b, n, full in sectors:
        ang = 2 * np.pi if full else float(np.arctan2(np.cross(a, b) @ n, a @ b) % (2 * np.pi))
        for g in groups:
            if g[0] @ n > 1 - 1e-9:
                g[1] += ang
                break
        else:
            groups.append([n, ang])
    return any(g[1] >= 2 * np.pi - 1e-6 for g in groups)


def enters_solid(sectors, d):
    """(M,) bool: the directions d (M,3) leave the point into the solid bounded by the closed
    star ``sectors`` (nearest-feature test with face, edge and vertex pseudonormals)."""
    d = np.asarray(d, float).reshape(-1, 3)
    M = len(d)
    best = np.full(M, np.inf)
    sign = np.zeros(M)
    rays, rpn = [], []
    vpn = np.zeros(3)
    for a, b, n, full in sectors:
        nd = d @ n
        if full:
            inside = np.ones(M, bool)
            vpn += 2 * np.pi * n
        else:
            dp = d - nd[:, None] * n
            ca = np.cross(a, dp) @ n >= 0
            cb = np.cross(dp, b) @ n >= 0
            convex = np.cross(a, b) @ n >= 0
            inside = (ca & cb) if convex else (ca | cb)
            vpn += (np.arctan2(np.cross(a, b) @ n, a @ b) % (2 * np.pi)) * n
            for r in (a, b):
                for j, q in enumerate(rays):
                    if q @ r > 1 - 1e-9:
                        rpn[j] = rpn[j] + n
                        break
                else:
                    rays.append(r)
                    rpn.append(n.copy())
        dist = np.where(inside, np.abs(nd), np.inf)
        better = dist < best
        best = np.where(better, dist, best)
        sign = np.where(better, nd, sign)
    for r, pn in zip(rays, rpn):
        dr = d @ r
        dist = np.where(dr > 0, np.sqrt(np.maximum(1 - dr * dr, 0.0)), np.inf)
        better = dist < best
        best = np.where(better, dist, best)
        sign = np.where(better, d @ pn, sign)
    apex = best > 1.0
    sign = np.where(apex, d @ vpn, sign)
    return sign < 0


class VertexPolyhedron(VisibilityPolyhedron):
    """V_P of a point on the surface over all the directions that leave it freely.

    Attributes as :class:`VisibilityPolyhedron` (``normal`` is None), plus ``inside_sheet``
    (v lies inside an open sheet of its own faces, and is the up blocker of every segment through
    it), ``planes`` (k,3) the
    star's planes, ``cones`` [(signs (k,), free, free_back)] the cells of their arrangement,
    and ``sectors`` per closed component of the star (for :meth:`is_free`); inside an open
    sheet that is not planar, ``sheet`` the sectors of each closed fan (else None), ``lunes`` its
    :func:`sheet_lunes` (None where it is no height field) and ``sheet_cones`` {crossing:
    cones} the directions whose lines cross it at v and those that graze it."""

    def __init__(self, scene, point, include_lights=True):
        self.scene = scene
        self.include_lights = include_lights
        self.point = P = np.asarray(point, np.float64).reshape(3)
        self.normal = None
        eps = scene.epsilon
        pieces = own_pieces(scene, P)
        own = np.unique(scene.piece_face[pieces])
        self.own_faces = own
        self.upface = OWN if len(own) else -1
        # the star: v's planar faces whole, and the pieces through v of its non-planar ones
        star = star_polygons(scene, pieces)
        star_face = np.array([f for _, _, f in star], np.int64)
        comp, closed = _components(scene)
        self.solid_stars = []
        for c in np.unique(comp[star_face]) if len(star) else []:
            if closed[c]:
                self.solid_stars.append(local_sectors(P, [s for s in star if comp[s[2]] == c], eps))
        # the star's planes, each once
        self.planes = unique_planes([n for _, n, _ in star])
        # rows neither seen nor occluding: v's pieces, and the rest of its planar faces (a
        # non-planar face's other pieces are seen from v where its surface folds)
        folded = scene.nonplanar_faces()
        rows = np.isin(scene.piece_face, own[~folded[own]])
        rows[pieces] = True
        self._drop_rows = np.flatnonzero(rows)
        # inside an open sheet (its own faces in one plane cover the whole disk around it) every
        # line through v that is not in that plane crosses the sheet at v: the segments through
        # v end there on both sides, so v is their up blocker (OWN), as it is for a solid
        sectors = local_sectors(P, star, eps) if len(star) else []
        self.inside_sheet = _covers_disk(sectors) if len(star) else False
        # inside open sheets that are not planar (``sheet``: the sectors of each closed fan),
        # the lines that cross one at v end there, the others (grazing them) run on behind v.
        # ``sheet_cones`` {crossing: convex cones} parts the two: by lunes about the sheet's
        # mean normal where v is inside one sheet, a height field over it (``lunes``), else by
        # the arrangement of the sheets' planes
        self.sheet = self.lunes = self.sheet_cones = None
        cycles = [] if self.solid_stars or self.inside_sheet else fan_cycles(sectors)
        if cycles:
            self.sheet = [[sectors[i] for i in c] for c in cycles]
            self.lunes = sheet_lunes(self.sheet[0]) if len(cycles) == 1 else None
            self.sheet_cones = ({c: lune_cones(self.lunes, crossing=c) for c in (True, False)}
                                if self.lunes is not None else fan_cones(self.sheet))
        self.cones = self._cones()
        self._drop_seam_planes()
        self._build_cones(include_lights)

    # ------------------------------------------------------------------ the arrangement
    def is_free(self, d) -> np.ndarray:
        """(M,) bool: directions d leave the vertex without entering a solid."""
        d = np.asarray(d, float).reshape(-1, 3)
        free = np.ones(len(d), bool)
        for st in self.solid_stars:
            free &= ~enters_solid(st, d)
        return free

    def _leaves_freely(self, d):
        return self.is_free(d)

    def _ends_at_point(self, d):
        """(M,) bool: the segments along d end at v behind it (v is their up blocker): -d
        enters v's solid, or the line crosses the sheet v is inside (every direction inside a
        planar sheet: those in its plane are a set of measure zero, and no cell is there)."""
        d = np.asarray(d, float).reshape(-1, 3)
        if self.inside_sheet:
            return np.ones(len(d), bool)
        if self.lunes is not None:
            return in_crossing(self.lunes, d)
        if self.sheet is not None:
            return crosses_fans(self.sheet, d)
        return ~self.is_free(-d)

    def _free_back(self, r):
        """Whether the segments along cone representative r run on behind v (to a face there),
        not ending at v: -r leaves freely, and v is inside no planar sheet."""
        return bool(self.is_free(-r)[0]) and not self.inside_sheet

    def _kinds(self):
        """{signs: (free, free_back)} of the cones (free_back None in a solid cone)."""
        out = {}
        for s, r in self.cones:
            free = bool(self.is_free(r)[0])
            out[tuple(s)] = (free, self._free_back(r) if free else None)
        return out

    def _drop_seam_planes(self):
        """Leave out the planes that are seams wherever they bound a cone (the cones on their
        two sides are alike: every plane of an open star's, and those of v's faces lying
        inside a free region): the arrangement of the others has cones of one kind each, and
        its fewer, wider cones cut the targets less (thin cones between planes a few degrees
        apart cut them into slivers that the union leaves out)."""
        kinds = self._kinds()
        keep = []
        for i in range(len(self.planes)):
            for s, k in kinds.items():
                other = list(s)
                other[i] = -other[i]
                o = kinds.get(tuple(other))
                if o is not None and o != k:
                    keep.append(i)
                    break
        if len(keep) < len(self.planes):
            self.planes = self.planes[keep]
            self.cones = self._cones()

    def _cones(self):
        """[(signs, representative direction)] of every cell of the planes' arrangement."""
        return arrangement_cells(self.planes)

    # ------------------------------------------------------------------ V-cells per cone
    def _global_frames(self, include_lights):
        verts, nv, face, normals, offsets, _, _ = targets_and_pool(self.scene, include_lights)
        h = normals @ self.point - offsets
        folded = np.concatenate([self.scene.nonplanar_faces(), np.zeros(len(self.scene.lights), bool)])
        toward = normals * np.where(h >= 0, 1.0, -1.0)[:, None]
        # a non-planar face's frame from the pieces v sees of it
        seen = np.abs(h) > self.scene.epsilon
        seen[self._drop_rows] = False
        frames, self._split_faces = face_frames(self.point, verts, nv, face, toward, seen, np.arange(len(nv)),
                                                folded, group_base(self.scene))
        return frames

    def _build_cones(self, include_lights):
        frames = self._global_frames(include_lights)
        self.frames = frames
        kinds = self._kinds()
        info = [(signs,) + kinds[tuple(signs)] for signs, _ in self.cones]
        self.cone_info = info
        index = {tuple(s): i for i, (s, _, _) in enumerate(info)}
        parts = []
        for signs, free, free_back in info:
            if not free:
                continue
            clips = [(s * n, -SEAM - i) for i, (s, n) in enumerate(zip(signs, self.planes))]
            if self.sheet is not None:
                # the lines crossing the sheet at v end there (OWN), the others run on behind
                got = [self._visible_pieces(include_lights, clips, free_back=fb, up_value=OWN,
                                            drop_rows=self._drop_rows, frames=frames,
                                            regions=self.sheet_cones[fb])
                       for fb in (False, True)]
                down, up, lab, a3, b3, grp = (np.concatenate([g[k] for g in got]) for k in range(6))
                keep = lab != LUNE
                down, up, lab, a3, b3, grp = down[keep], up[keep], lab[keep], a3[keep], b3[keep], grp[keep]
            else:
                down, up, lab, a3, b3, grp = self._visible_pieces(include_lights, clips, free_back=free_back,
                                                                  up_value=OWN, drop_rows=self._drop_rows,
                                                                  frames=frames)
            # a plane between two free cones of the same kind is a seam, else v's horizon
            seam = lab <= -SEAM
            for i in np.unique(-SEAM - lab[seam]):
                other = signs.copy()
                other[i] = -other[i]
                j = index.get(tuple(other))
                m = lab == -SEAM - i
                if j is not None and info[j][1] and info[j][2] == free_back:
                    keep = ~m
                    down, up, lab, a3, b3, grp = down[keep], up[keep], lab[keep], a3[keep], b3[keep], grp[keep]
                else:
                    lab = np.where(m, HORIZON, lab)
            parts.append((down, up, lab, a3, b3, grp))
        if parts:
            down, up, lab, a3, b3, grp = (np.concatenate([p[k] for p in parts]) for k in range(6))
        else:
            down = up = lab = grp = np.zeros(0, np.int64)
            a3 = b3 = np.zeros((0, 3))
        self._finish(down, up, lab, a3, b3, grp)

    def face_at(self, directions) -> np.ndarray:
        """Face first seen along each direction; ``OWN`` where the direction enters the
        vertex's own solid, -1 where nothing is hit."""
        d = np.asarray(directions, float).reshape(-1, 3)
        cell = self.cell_at(d)
        down = np.array([c.downface for c in self.oriented_cells] + [-1])
        return np.where(self.is_free(d), down[cell], OWN)


def vertex_polyhedron(scene, point, include_lights=True) -> VertexPolyhedron:
    """V-cells of a surface point (a scene vertex, or any point) over every free direction."""
    return VertexPolyhedron(scene, point, include_lights)
