"""Cycles as an independent oracle for the exact direct-light bake.

Two halves:

* Blender side (needs ``bpy``): build or open a scene, bake it with
  ``bpy.ops.visibility.bake_direct_light`` and with Cycles
  (``bpy.ops.object.bake(type='DIFFUSE', pass_filter={'DIRECT'}, target='VERTEX_COLORS')``) into
  FLOAT_COLOR CORNER attributes, read both back corner by corner.
* Statistics (numpy only): compare the exact bake with Cycles, with a per-corner tolerance taken
  from Cycles' own measured noise (several bakes with different ``scene.cycles.seed``) and its own
  measured error on closed-form scenes (a plane under a square light; every receiver alone).

Run as a script it is the heavy half of ``tests/test_cycles_bake.py``: a fresh interpreter (so
``BLENDER_USER_RESOURCES`` set by the caller takes effect before ``bpy`` is imported) that
installs the built extension zip, runs the comparison and writes its numbers as JSON:

    BLENDER_USER_RESOURCES=/tmp/u python tests/cycles_oracle.py --zip dist/x.zip --json out.json
    python tests/cycles_oracle.py --source --json out.json        # use the source tree instead

What Cycles does for a color-attribute bake (Blender's object_bake_api.cc,
``bake_targets_populate_pixels_color_attributes``, and Cycles' init_from_bake.h): one bake
"pixel" per mesh corner, on the first loop triangle of that corner at the vertex, which Cycles
then nudges 1e-4 (object units, for coordinates below 1) towards the triangle's centre
(``cycles_bake_points``), with the corner's face normal (flat shading). The random sequence is
hash(vertex index) XOR scene.cycles.seed. The result goes to the mesh's *active* color
attribute; a POINT attribute gets the mean of the vertex's corners. The DIRECT diffuse pass
without COLOR is E/pi (irradiance over pi), independent of the material: ``units_calibration``
checks this against a closed form.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_blends"

# --------------------------------------------------------------------------- closed form


def polygon_irradiance(points, normals, polygon):
    """Irradiance per unit radiance, E/L, at points (M,3) with unit normals (M,3) from a polygon
    (K,3) that is unoccluded and wholly above every point's horizon (Lambert's formula):

        E/L = 1/2 * sum_i gamma_i * n . unit(r_i x r_{i+1}),  r_i = polygon[i] - point.

    The sign is taken so that the result is positive (the light faces the points)."""
    r = np.asarray(polygon, float)[None, :, :] - np.asarray(points, float)[:, None, :]
    r /= np.linalg.norm(r, axis=2, keepdims=True)
    r1 = np.roll(r, -1, axis=1)
    c = np.cross(r, r1)
    c /= np.linalg.norm(c, axis=2, keepdims=True)
    gamma = np.arccos(np.clip((r * r1).sum(2), -1.0, 1.0))
    return 0.5 * np.abs((gamma * (c * np.asarray(normals, float)[:, None, :]).sum(2)).sum(1))


def clipped_polygon_irradiance(points, normals, polygon, light_normal):
    """E/L for points (M,3), normals (M,3) from a one-sided polygon light (K,3) emitting along
    light_normal (3,), nothing occluding: zero behind the light, the polygon clipped to each
    point's horizon (Sutherland-Hodgman on the plane n.(x - p) = 0) otherwise."""
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    polygon = np.asarray(polygon, float)
    out = np.zeros(len(points))
    front = (points - polygon[0]) @ np.asarray(light_normal, float) > 0
    h = np.einsum("mkj,mj->mk", polygon[None, :, :] - points[:, None, :], normals)  # heights (M,K)
    whole = front & (h > 0).all(1)
    if whole.any():
        out[whole] = polygon_irradiance(points[whole], normals[whole], polygon)
    for i in np.flatnonzero(front & ~whole & (h > 0).any(1)):
        clipped = []
        for k in range(len(polygon)):
            a, b, ha, hb = polygon[k], polygon[(k + 1) % len(polygon)], h[i, k], h[i, (k + 1) % len(polygon)]
            if ha > 0:
                clipped.append(a)
            if (ha > 0) != (hb > 0):
                clipped.append(a + (b - a) * (ha / (ha - hb)))
        if len(clipped) >= 3:
            out[i] = polygon_irradiance(points[i:i + 1], normals[i:i + 1], np.array(clipped))[0]
    return out


# --------------------------------------------------------------------------- statistics


def neighbour_rms(values, positions, groups, k: int = 9):
    """RMS of values over each sample's k nearest samples (itself included) within its group.

    A two-bake noise estimate at one corner is a single draw (it is near zero by chance one time
    in ten); Cycles' noise varies smoothly over a surface, so pooling a small neighbourhood of the
    same surface (same object and normal) gives a usable per-corner sigma."""
    values = np.asarray(values, float)
    out = np.empty_like(values)
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        p = positions[idx]
        kk = min(k, len(idx))
        for start in range(0, len(idx), 1024):
            block = slice(start, start + 1024)
            d2 = ((p[block, None, :] - p[None, :, :]) ** 2).sum(2)
            near = np.argpartition(d2, kk - 1, axis=1)[:, :kk]
            out[idx[block]] = np.sqrt((values[idx][near] ** 2).mean(1))
    return out


def compare(exact, cycles_runs, positions, normals, object_index, *, nudge=None, quantum=None,
            floor_rel: float = 0.0, z: float = 5.0, lit_fraction: float = 1e-3, contact=None):
    """Compare the exact bake with K >= 2 Cycles bakes of different seeds, corner by corner.

    exact: (C,) E/pi per corner (the operator's bake, at the vertex); cycles_runs: (K, C);
    positions, normals (C,3); object_index (C,).
    nudge: (C,) exact(Cycles' bake point) - exact(vertex): Cycles does not shade the vertex but a
    point 0.1 mm inside the corner's first triangle (cycles_bake_points); in a penumbra or near
    the light's plane that moves the value by up to ~1 %, one way or the other per corner.
    quantum: (C,) one light sample's share of the corner's value where the light is partly
    occluded: the unoccluded closed form at the bake point over the sample count (see below);
    zero where nothing occludes.
    floor_rel: Cycles' own relative error on the unoccluded twin at its bake points, measured.
    contact: optional (C,) bool, corners that touch another object (concave junctions).

    Noise: per corner s = sample standard deviation over the K seeds (K = 2: |c1 - c2|/sqrt(2)).
    A few-draw estimate is near zero by chance now and then, and Cycles' noise varies smoothly
    over a surface, so s is pooled as the RMS over the corner's surface neighbourhood
    (neighbour_rms, 9 samples of the same object and normal), never below the corner's own s.
    Cycles samples the light stratified (tabulated Sobol), so in a thin penumbra the number of
    unoccluded samples hardly changes with the seed: any two seeds give the very same value at
    ~1 % of the penumbra corners, while the error is a sample or two. So the per-bake noise is
    sqrt(s_pool^2 + quantum^2): never finer than one light sample. The per-corner test is

        |m - (exact + nudge)| <= z * sqrt((s_pool^2 + quantum^2) / K) + floor_rel * exact + abs_floor

    with m the mean of the K bakes. z = 5: under "exact is right and Cycles is unbiased" the left
    side is Cycles' noise of the mean; a 5-sigma excursion at any of ~10^4 corners happens by
    chance with probability ~1 % for Gaussian noise. abs_floor = 1e-6 * max(exact), the float32
    resolution of the colours. Measured on the 12x12 Cornell box with 16 seeds resampled 30
    times: K = 2 gives a chance failure in ~1 of 30 runs, K = 4 in none; without the quantum
    term K = 4 gives ~0.3 per run, without pooling ~8.
    Corners over the bound are counted, split into contacts and the rest, never hidden.
    Returns a dict of numbers, with (C,) arrays under "_arrays".
    """
    exact = np.asarray(exact, float)
    runs = np.asarray(cycles_runs, float)
    K = runs.shape[0]
    mean = runs.mean(0)
    groups = object_index.astype(np.int64) * 64 + _normal_bucket(normals)
    s_corner = runs.std(0, ddof=1)  # K = 2: |c1 - c2| / sqrt(2)
    s_pool = np.maximum(neighbour_rms(s_corner, positions, groups), s_corner)
    nudge = np.zeros_like(exact) if nudge is None else np.asarray(nudge, float)
    quantum = np.zeros_like(exact) if quantum is None else np.asarray(quantum, float)
    abs_floor = 1e-6 * max(float(exact.max()), 1e-30)
    sigma = np.sqrt((s_pool ** 2 + quantum ** 2) / K)
    bound = z * sigma + floor_rel * exact + abs_floor
    diff = mean - exact  # raw: Cycles minus exact at the vertex
    resid = mean - (exact + nudge)  # Cycles minus exact at Cycles' own bake point
    lit = exact > lit_fraction * exact.max()
    rel = diff[lit] / exact[lit]
    over = np.abs(resid) > bound
    over_raw = np.abs(diff) > bound
    contact = np.zeros_like(lit) if contact is None else np.asarray(contact, bool)
    zscore = np.abs(resid) / np.maximum(sigma, abs_floor)
    zscore_raw = np.abs(diff) / np.maximum(sigma, abs_floor)
    result = {
        "corners": int(exact.size),
        "lit_corners": int(lit.sum()),
        "cycles_runs": int(K),
        "z": z,
        "floor_rel": float(floor_rel),
        "abs_floor": abs_floor,
        "exact_max": float(exact.max()),
        # (sum of Cycles - sum of exact) / sum of exact over lit corners: noise averages out, a 1 %
        # scale error of the exact bake shows as -1 %.
        "relative_difference_of_sums": float((mean[lit].sum() - exact[lit].sum()) / exact[lit].sum()),
        "mean_signed_relative_difference": float(rel.mean()),
        "mean_abs_relative_difference": float(np.abs(rel).mean()),
        "median_abs_relative_difference": float(np.median(np.abs(rel))),
        "max_abs_relative_difference": float(np.abs(rel).max()),
        "mean_abs_relative_difference_at_bake_points": float(np.abs(resid[lit] / exact[lit]).mean()),
        "max_abs_difference": float(np.abs(diff).max()),
        "rms_difference": float(np.sqrt((diff ** 2).mean())),
        "max_abs_residual_at_bake_points": float(np.abs(resid).max()),
        "rms_residual_at_bake_points": float(np.sqrt((resid ** 2).mean())),
        "median_noise_rel_lit": float(np.median(s_corner[lit] / exact[lit])),
        "max_noise_rel_lit": float(np.max(s_corner[lit] / exact[lit])),
        "nudge_effect_rel_max": float(np.abs(nudge[lit] / exact[lit]).max()),
        "nudge_effect_rel_rms": float(np.sqrt(((nudge[lit] / exact[lit]) ** 2).mean())),
        "max_z": float(zscore.max()),
        "rms_z": float(np.sqrt((zscore[lit] ** 2).mean())),
        "fraction_z_over_3": float((zscore[lit] > 3).mean()),
        "corners_over_bound": int(over.sum()),
        "corners_over_bound_at_contacts": int((over & contact).sum()),
        "corners_over_bound_elsewhere": int((over & ~contact).sum()),
        "corners_over_bound_without_nudge": int(over_raw.sum()),
        "max_z_without_nudge": float(zscore_raw.max()),
        "contact_corners": int(contact.sum()),
        "exact_zero_corners": int((exact == 0).sum()),
        "cycles_max_where_exact_zero": float(mean[exact == 0].max()) if (exact == 0).any() else 0.0,
    }
    result["_arrays"] = {"mean": mean, "s_corner": s_corner, "s_pool": s_pool, "bound": bound,
                         "diff": diff, "resid": resid, "lit": lit, "over": over, "zscore": zscore}
    return result


def _normal_bucket(normals):
    """Small int per axis-ish normal direction, to keep surfaces apart in neighbour pooling."""
    n = np.asarray(normals, float)
    key = np.round(n * 4).astype(np.int64) + 4
    return (key[:, 0] * 81 + key[:, 1] * 9 + key[:, 2]) % 64


def contact_corners(positions, object_index, triangles, triangle_object, tol: float):
    """(C,) bool: the corner lies within tol of a triangle of another object.

    Those are the concave junctions the sample scenes have on purpose (walls meeting the floor,
    blocks standing on it), where the shaded point lies on another surface or 0.1 mm from it."""
    positions = np.asarray(positions, float)
    object_index = np.asarray(object_index, np.int64)
    uniq, inv = np.unique(np.round(positions / tol).astype(np.int64), axis=0, return_inverse=True)
    inv = inv.ravel()
    # first corner of every distinct (position, object) pair
    key = np.unique(np.stack([inv, object_index], 1), axis=0, return_index=True)[1]
    pts, objs = positions[key], object_index[key]
    a, b, c = (triangles[:, i, :] for i in range(3))
    res = np.zeros(len(key), bool)
    for start in range(0, len(key), 256):
        sl = slice(start, start + 256)
        d = _point_triangle_distance(pts[sl], a, b, c)
        d[objs[sl][:, None] == triangle_object[None, :]] = np.inf
        res[sl] = (d < tol).any(1)
    code = inv.astype(np.int64) * (int(object_index.max()) + 1) + object_index
    return np.isin(code, code[key][res])


def _point_triangle_distance(p, a, b, c):
    """Distances (P,T) from points p (P,3) to triangles (a, b, c each (T,3)): closest point by
    projecting on the plane if inside, else the nearest of the three edges."""
    p = p[:, None, :]
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=1)
    ok = nn > 0
    n = n / np.where(ok, nn, 1.0)[:, None]
    dist_plane = ((p - a) * n).sum(2)
    q = p - dist_plane[..., None] * n
    inside = np.ones(dist_plane.shape, bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= (np.cross(v - u, q - u) * n).sum(2) >= 0
    best = np.where(inside & ok, np.abs(dist_plane), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        e = v - u
        t = np.clip(((p - u) * e).sum(2) / np.maximum((e * e).sum(1), 1e-300), 0.0, 1.0)
        d = np.linalg.norm(p - (u + t[..., None] * e), axis=2)
        best = np.minimum(best, d)
    return best


# --------------------------------------------------------------------------- Blender side


def load_source_tree():
    """Register the add-on from the repository as package ``visibility_skeleton`` (contract)."""
    sys.path.insert(0, str(ROOT))
    try:
        from bake_sample import load_addon
    finally:
        sys.path.remove(str(ROOT))
    return load_addon()


def install_zip(zip_path: Path):
    """Install and enable the built extension into the user repository of this process."""
    import bpy
    result = bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo='user_default', enable_on_install=True)
    if 'FINISHED' not in result:
        raise RuntimeError(f"package_install_files returned {result}")
    module = "bl_ext.user_default.visibility_skeleton"
    if module not in bpy.context.preferences.addons:
        raise RuntimeError(f"{module} is not enabled after installing {zip_path}")
    bpy.ops.visibility.bake_direct_light.get_rna_type()  # raises KeyError if not registered
    return result


def make_samples_module():
    spec = importlib.util.spec_from_file_location("make_samples", SAMPLES / "make_samples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def mesh_objects(scene):
    return [ob for ob in scene.objects if ob.type == 'MESH' and not ob.hide_render]


def configure_cycles(scene, samples: int, seed: int):
    """Plain, unbiased Cycles settings for an estimate of direct light alone."""
    scene.render.engine = 'CYCLES'
    c = scene.cycles
    c.device = 'CPU'
    c.samples = samples
    c.use_adaptive_sampling = False  # fixed sample count: the noise is what we measure
    c.seed = seed
    c.use_animated_seed = False
    c.light_sampling_threshold = 0.0  # never cull a light sample
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.max_bounces = 0  # DIRECT needs no bounce; the units experiment shows 0 and 12 agree
    scene.world = None


def cycles_bake_direct(scene, attribute_name: str, samples: int, seed: int, objects=None) -> float:
    """Cycles DIFFUSE/DIRECT bake of every mesh into a FLOAT_COLOR CORNER attribute. Seconds."""
    import bpy
    objects = mesh_objects(scene) if objects is None else objects
    configure_cycles(scene, samples, seed)
    for ob in scene.objects:
        ob.select_set(False)
    for ob in objects:
        me = ob.data
        attr = me.color_attributes.get(attribute_name)
        if attr is None or attr.domain != 'CORNER' or attr.data_type != 'FLOAT_COLOR':
            if attr is not None:
                me.color_attributes.remove(attr)
            attr = me.color_attributes.new(attribute_name, 'FLOAT_COLOR', 'CORNER')
        me.color_attributes.active_color = attr  # Cycles writes the *active* color attribute
        ob.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]
    t = time.perf_counter()
    result = bpy.ops.object.bake(type='DIFFUSE', pass_filter={'DIRECT'}, target='VERTEX_COLORS',
                                 use_clear=True, margin=0, use_selected_to_active=False)
    seconds = time.perf_counter() - t
    if 'FINISHED' not in result:
        raise RuntimeError(f"Cycles bake returned {result}")
    return seconds


def exact_bake(attribute_name: str = "ExactDirect", **kwargs) -> float:
    import bpy
    t = time.perf_counter()
    result = bpy.ops.visibility.bake_direct_light(attribute_name=attribute_name, domain='CORNER', **kwargs)
    seconds = time.perf_counter() - t
    if 'FINISHED' not in result:
        raise RuntimeError(f"bake_direct_light returned {result}")
    return seconds


def addon_package():
    """The registered Visibility Skeleton package (installed extension or source tree)."""
    for name in ("bl_ext.user_default.visibility_skeleton", "visibility_skeleton"):
        if name in sys.modules:
            return sys.modules[name]
    raise RuntimeError("Visibility Skeleton is not loaded")


def exact_at(points, normals):
    """E/pi at arbitrary points with the add-on's own scene reader and core (same scene as the bake)."""
    import bpy
    import importlib
    pkg = addon_package().__name__
    scene_io = importlib.import_module(pkg + ".addon.scene_io")
    core = importlib.import_module(pkg + ".core")
    data = scene_io.read_scene(bpy.context, ())
    return core.direct_light(data.scene, points, normals)


def read_corners(objects, attribute_name: str):
    """(C,) mean of RGB of a CORNER color attribute, all objects concatenated (white lights)."""
    out = []
    for ob in objects:
        me = ob.data
        buf = np.empty(len(me.loops) * 4, np.float32)
        me.color_attributes[attribute_name].data.foreach_get("color", buf)
        out.append(buf.reshape(-1, 4)[:, :3].astype(float))
    return np.concatenate(out).mean(1) if out else np.zeros(0)


def corner_geometry(objects):
    """World-space corner positions (C,3), face normals (C,3), object index (C,), vertex index (C,),
    and the triangles (T,3,3) with their object index (T,) for contact tests."""
    pos, nor, obj, vid, tris, tri_obj = [], [], [], [], [], []
    for k, ob in enumerate(objects):
        me = ob.data
        mw = np.array(ob.matrix_world, float)
        co = np.empty(len(me.vertices) * 3, np.float32)
        me.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3).astype(float) @ mw[:3, :3].T + mw[:3, 3]
        cv = np.empty(len(me.loops), np.int64)
        me.loops.foreach_get("vertex_index", cv)
        fn = np.empty(len(me.polygons) * 3, np.float32)
        me.polygons.foreach_get("normal", fn)
        nmat = np.linalg.inv(mw[:3, :3]).T
        fn = fn.reshape(-1, 3).astype(float) @ nmat.T
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        starts = np.empty(len(me.polygons), np.int64)
        me.polygons.foreach_get("loop_start", starts)
        totals = np.empty(len(me.polygons), np.int64)
        me.polygons.foreach_get("loop_total", totals)
        face_of_corner = np.repeat(np.arange(len(me.polygons)), totals)
        pos.append(co[cv])
        nor.append(fn[face_of_corner])
        obj.append(np.full(len(cv), k))
        vid.append(cv)
        me.calc_loop_triangles()
        lt = np.empty(len(me.loop_triangles) * 3, np.int64)
        me.loop_triangles.foreach_get("vertices", lt)
        tris.append(co[lt.reshape(-1, 3)])
        tri_obj.append(np.full(len(me.loop_triangles), k))
    return (np.concatenate(pos), np.concatenate(nor), np.concatenate(obj), np.concatenate(vid),
            np.concatenate(tris), np.concatenate(tri_obj))


def light_polygons(scene):
    """[(corners (4,3) world, lit-side normal (3,), radiance)] of the SQUARE/RECTANGLE area lights."""
    from mathutils import Vector
    out = []
    for ob in scene.objects:
        if ob.type != 'LIGHT' or ob.data.type != 'AREA' or ob.hide_render:
            continue
        ld = ob.data
        if ld.shape not in {'SQUARE', 'RECTANGLE'} or ld.spread < math.pi - 1e-6:
            raise ValueError(f"the closed form covers square/rectangle Lambertian lights, not {ob.name}")
        sx = ld.size / 2
        sy = (ld.size_y if ld.shape == 'RECTANGLE' else ld.size) / 2
        mw = ob.matrix_world
        corners = np.array([tuple(mw @ Vector((x * sx, y * sy, 0.0))) for x, y in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        area = float(np.linalg.norm(np.cross(corners[1] - corners[0], corners[3] - corners[0])))
        normal = -np.array(mw.to_3x3() @ Vector((0.0, 0.0, 1.0)))  # lit side is local -Z
        power = ld.energy * 2.0 ** ld.exposure
        radiance = power / (math.pi * area) if ld.normalize else power / math.pi
        out.append((corners, normal / np.linalg.norm(normal), radiance * float(np.mean(ld.color))))
    return out


def unoccluded_closed_form(scene, positions, normals):
    """(C,) E/pi at the corners with nothing in the way (sum over the scene's lights)."""
    total = np.zeros(len(positions))
    for corners, normal, radiance in light_polygons(scene):
        total += radiance * clipped_polygon_irradiance(positions, normals, corners, normal) / math.pi
    return total


def unoccluded_twin(scene, objects, attribute_name: str, samples: int, seed: int) -> float:
    """Cycles bake of every receiver alone (all other meshes hidden from render). Seconds."""
    hidden = {ob.name: ob.hide_render for ob in objects}
    seconds = 0.0
    try:
        for ob in objects:
            for other in objects:
                other.hide_render = other is not ob
            seconds += cycles_bake_direct(scene, attribute_name, samples, seed, [ob])
    finally:
        for ob in objects:
            ob.hide_render = hidden[ob.name]
    return seconds


def cycles_bake_points(objects):
    """(C,3) world positions where Cycles really shades each corner of a color-attribute bake.

    Blender gives Cycles, for corner l, the first loop triangle holding l with barycentric
    coordinates exactly at that vertex (object_bake_api.cc); Cycles then nudges a sample that is
    exactly at a vertex towards the triangle's centre, by min(|to_center|, max(max|P|, 1) * 1e-4)
    in object space (init_from_bake.h, bake_offset_towards_center), and clamps the barycentrics
    to [1e-5, 1 - 1e-5]. So Cycles does not bake the vertex but a point ~0.1 mm inside one of its
    triangles; in a penumbra or at a contact that is a visible difference. Reproduced here in
    float32, as Cycles computes it."""
    out = []
    f32 = np.float32
    for ob in objects:
        me = ob.data
        co = np.empty(len(me.vertices) * 3, f32)
        me.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        me.calc_loop_triangles()
        nt = len(me.loop_triangles)
        tri_loops = np.empty(nt * 3, np.int64)
        me.loop_triangles.foreach_get("loops", tri_loops)
        tri_verts = np.empty(nt * 3, np.int64)
        me.loop_triangles.foreach_get("vertices", tri_verts)
        tri_loops, tri_verts = tri_loops.reshape(-1, 3), tri_verts.reshape(-1, 3)
        # first triangle (in loop-triangle order) that holds each corner, and the slot j in it
        flat = tri_loops.ravel()
        first = np.full(len(me.loops), -1, np.int64)
        order = np.arange(flat.size)[::-1]
        first[flat[order]] = order  # later writes win: reversed order leaves the first occurrence
        t, j = first // 3, first % 3
        V = co[tri_verts[t]]  # (C,3,3) float32
        P = V[np.arange(len(t)), j]
        center = V.sum(1) / f32(3.0)
        to_center = center - P
        length = np.sqrt((to_center * to_center).sum(1, dtype=f32))
        step = np.minimum(length, np.maximum(np.abs(P).max(1), f32(1.0)) * f32(1e-4))
        offset_P = P + to_center / np.where(length > 0, length, f32(1.0))[:, None] * step[:, None]
        v1, v2, vP = V[:, 1] - V[:, 0], V[:, 2] - V[:, 0], offset_P - V[:, 0]
        d11, d12, d22 = (v1 * v1).sum(1), (v1 * v2).sum(1), (v2 * v2).sum(1)
        dP1, dP2 = (vP * v1).sum(1), (vP * v2).sum(1)
        denom = d11 * d22 - d12 * d12
        ok = denom != 0
        denom = np.where(ok, denom, f32(1.0))
        lo, hi = f32(1e-5), f32(1.0 - 1e-5)
        ov = np.clip((d22 * dP1 - d12 * dP2) / denom, lo, hi)
        ow = np.clip((d11 * dP2 - d12 * dP1) / denom, lo, hi)
        ou = np.clip(f32(1.0) - ov - ow, lo, hi)
        # Cycles' (u, v) = (ou, ov) weight tri_verts[0] and [1]; the rest goes to [2]
        # (bake_offset_towards_center returns (offset_u, offset_v) for triangle_point_normal).
        u = np.where(ok, ou, f32(0.0))
        v = np.where(ok, ov, f32(0.0))
        Pn = u[:, None] * V[:, 0] + v[:, None] * V[:, 1] + (f32(1.0) - u - v)[:, None] * V[:, 2]
        mw = np.array(ob.matrix_world, float)
        out.append(Pn.astype(float) @ mw[:3, :3].T + mw[:3, 3])
    return np.concatenate(out)


def units_calibration(samples: int, seeds=(1, 2), with_exact: bool = True) -> dict:
    """Plane under an unoccluded, tilted square light: Cycles DIFFUSE/DIRECT vs E/pi in closed form.

    Builds its own file (factory settings), so call it before loading the scene under test.
    Returns the ratio Cycles / (E/pi) and Cycles' relative error, which sets floor_rel."""
    import bpy
    from mathutils import Matrix, Vector
    ms = make_samples_module()
    scene = ms.reset_file()
    mat = ms.principled("Grey", (0.5, 0.5, 0.5, 1.0))
    ms.mesh_object("Plane", *ms.grid_patch((-1.5, -1.5, 0.0), (3.0, 0, 0), (0, 3.0, 0), 16, 16), mat)
    power, size = 100.0, 1.0
    light = ms.area_light("Light", (0.2, 0.1, 1.0), (size, size), power, shape='SQUARE',
                          rotation=Matrix.Rotation(0.3, 4, 'X'))
    bpy.context.view_layer.update()
    objects = mesh_objects(scene)
    pos, nor, *_ = corner_geometry(objects)
    mw = light.matrix_world
    corners = np.array([tuple(mw @ Vector((x * size / 2, y * size / 2, 0.0)))
                        for x, y in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    area = float(np.linalg.norm(np.cross(corners[1] - corners[0], corners[3] - corners[0])))
    radiance = power / (math.pi * area)  # DESIGN.md: L = P / (pi A), normalize on
    closed = radiance * polygon_irradiance(pos, nor, corners) / math.pi  # E / pi
    runs = []
    for s in seeds:
        cycles_bake_direct(scene, f"Cycles{s}", samples, s, objects)
        runs.append(read_corners(objects, f"Cycles{s}"))
    runs = np.array(runs)
    mean = runs.mean(0)
    rel = mean / closed - 1.0
    out = {
        "corners": int(closed.size),
        "samples": samples,
        "closed_form_min": float(closed.min()),
        "closed_form_max": float(closed.max()),
        "ratio_cycles_to_E_over_pi_mean": float((mean / closed).mean()),
        "ratio_cycles_to_E_mean": float((mean / (closed * math.pi)).mean()),
        "cycles_rel_error_rms": float(np.sqrt((rel ** 2).mean())),
        "cycles_rel_error_max": float(np.abs(rel).max()),
        "cycles_rel_noise_rms": float(np.sqrt(((runs.std(0, ddof=1) / closed) ** 2).mean())),
    }
    if with_exact:
        exact_bake("ExactDirect")
        exact = read_corners(objects, "ExactDirect")
        out["exact_rel_error_max"] = float(np.abs(exact / closed - 1.0).max())
    return out


def run(scene_kind: str, samples: int, seeds, wall_segments: int, box_segments: int,
        blend: str | None = None, calibrate: bool = True) -> dict:
    """The whole comparison in this (Blender) process; returns JSON-able numbers."""
    import bpy
    report = {"blender": bpy.app.version_string, "samples": samples, "seeds": list(seeds)}
    if calibrate:
        report["calibration"] = units_calibration(samples, seeds)
    ms = make_samples_module()
    if blend:
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        scene = bpy.context.scene
    elif scene_kind == "cornell":
        scene = ms.cornell_box(wall_segments=wall_segments, box_segments=box_segments)
    elif scene_kind == "shadow_hole":
        scene = ms.shadow_hole(ground_segments=wall_segments, triangle_segments=box_segments)
    else:
        raise ValueError(scene_kind)
    scene.world = None
    bpy.context.view_layer.update()
    objects = mesh_objects(scene)
    report["scene"] = str(blend or scene_kind)
    report["objects"] = len(objects)
    report["exact_seconds"] = exact_bake("ExactDirect")
    exact = read_corners(objects, "ExactDirect")
    pos, nor, obj, vid, tris, tri_obj = corner_geometry(objects)
    bake_points = cycles_bake_points(objects)
    t = time.perf_counter()
    at_vertex = exact_at(pos, nor)
    at_bake_point = exact_at(bake_points, nor)
    report["exact_at_points_seconds"] = time.perf_counter() - t
    # the operator's stored colours are core's values at the vertices (float32 storage)
    report["operator_vs_core_max_rel"] = float(np.max(np.abs(exact - at_vertex) / np.maximum(at_vertex, 1e-3 * at_vertex.max())))
    nudge = at_bake_point - at_vertex
    runs, secs = [], []
    for s in seeds:
        secs.append(cycles_bake_direct(scene, f"Cycles{s}", samples, s, objects))
        runs.append(read_corners(objects, f"Cycles{s}"))
    report["cycles_seconds"] = secs
    # Unoccluded twin: each receiver alone under the light, where the answer is closed form at
    # Cycles' bake points. Its worst relative error is the floor of the per-corner bound.
    report["twin_seconds"] = unoccluded_twin(scene, objects, "Twin", samples, seeds[0])
    twin = read_corners(objects, "Twin")
    closed = unoccluded_closed_form(scene, bake_points, nor)
    lit_twin = closed > 1e-3 * closed.max()
    twin_rel = twin[lit_twin] / closed[lit_twin] - 1.0
    closed_vertex = unoccluded_closed_form(scene, pos, nor)
    report["twin"] = {
        "corners": int(lit_twin.sum()),
        "cycles_rel_error_max": float(np.abs(twin_rel).max()),
        "cycles_rel_error_rms": float(np.sqrt((twin_rel ** 2).mean())),
        "cycles_rel_error_max_if_compared_at_vertices": float(np.abs(twin[lit_twin] / closed_vertex[lit_twin] - 1).max()),
    }
    size = float(np.linalg.norm(pos.max(0) - pos.min(0)))
    contact = contact_corners(pos, obj, tris, tri_obj, tol=1e-6 * size)
    # One light sample's share of the value, where something occludes part of the light: there
    # Cycles' stratified visibility count is all the seed-to-seed spread can show. Unoccluded
    # corners have no such step (their noise is the measured one, ~1e-5 relative).
    partly = at_bake_point < closed * (1.0 - 1e-5)
    quantum = np.where(partly, closed / samples, 0.0)
    stats = compare(exact, np.array(runs), pos, nor, obj, nudge=nudge, quantum=quantum,
                    floor_rel=report["twin"]["cycles_rel_error_max"], contact=contact)
    arrays = stats.pop("_arrays")
    # The same test on an exact bake 1 % too bright: it must fail (what the test can see).
    sens = compare(exact * 1.01, np.array(runs), pos, nor, obj, nudge=nudge * 1.01, quantum=quantum,
                   floor_rel=report["twin"]["cycles_rel_error_max"], contact=contact)
    report["sensitivity_1pct"] = {k: sens[k] for k in (
        "relative_difference_of_sums", "mean_abs_relative_difference", "corners_over_bound")}
    # Where nothing occludes, the exact bake must be the closed form (to float32 storage).
    stats["corners_equal_to_unoccluded_closed_form"] = int(
        (np.abs(exact - closed_vertex) <= 1e-6 * closed_vertex.max()).sum())
    report["comparison"] = stats
    # The worst corners, for the report: where they are and what both sides say.
    over = np.flatnonzero(arrays["over"])
    order = over[np.argsort(-arrays["zscore"][over])][:25]
    names = [ob.name for ob in objects]
    report["worst_corners"] = [
        {"object": names[obj[i]], "vertex": int(vid[i]), "position": [round(float(x), 6) for x in pos[i]],
         "normal": [round(float(x), 3) for x in nor[i]], "exact": float(exact[i]),
         "exact_at_bake_point": float(at_bake_point[i]),
         "cycles_mean": float(arrays["mean"][i]), "cycles_runs": [float(r[i]) for r in runs],
         "cycles_minus_exact_at_vertex": float(arrays["mean"][i] - exact[i]),
         "cycles_minus_exact_at_bake_point": float(arrays["mean"][i] - at_bake_point[i]),
         "bound": float(arrays["bound"][i]), "z": float(arrays["zscore"][i]),
         "contact": bool(contact[i]), "unoccluded_closed_form": float(closed_vertex[i])}
        for i in order]
    return report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--zip", help="extension zip to install (BLENDER_USER_RESOURCES must be set)")
    ap.add_argument("--source", action="store_true", help="register the add-on from the source tree")
    ap.add_argument("--scene", default="cornell", choices=("cornell", "shadow_hole"))
    ap.add_argument("--blend", help="open this .blend instead of building a scene")
    ap.add_argument("--wall-segments", type=int, default=12)
    ap.add_argument("--box-segments", type=int, default=4)
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--no-calibration", action="store_true")
    ap.add_argument("--json", required=True)
    args = ap.parse_args(argv)
    import bpy  # noqa: F401  (after the caller set BLENDER_USER_RESOURCES)
    if args.zip:
        install_zip(Path(args.zip))
    elif args.source:
        load_source_tree()
    else:
        ap.error("give --zip or --source")
    t = time.perf_counter()
    report = run(args.scene, args.samples, args.seeds, args.wall_segments, args.box_segments,
                 blend=args.blend, calibrate=not args.no_calibration)
    report["total_seconds"] = time.perf_counter() - t
    Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
