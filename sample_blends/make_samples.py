"""Build the sample scenes of Visibility Skeleton with the bpy module.

    python sample_blends/make_samples.py          # writes cornell_box.blend, shadow_hole.blend here

The script is deterministic (factory settings, no randomness) and is also imported by the
Cycles oracle test and the benchmark, which build coarser or finer variants with the same code:

    cornell_box(wall_segments=24, box_segments=8)   -> builds the scene into bpy.context.scene
    shadow_hole(ground_segments=48, ...)           -> idem
    save(path)                                      -> writes the current file

Units are metres. The Cornell box keeps the classic dimensions of the Cornell measurement
data (room 0.556 x 0.559 x 0.5488 m, blocks 0.165 m and 0.33 m high, light 0.13 x 0.105 m),
mapped to Blender axes as X = 0.278 - x, Y = z - 0.2795, Z = y (Z up, open front at -Y, red
wall on the left as the camera sees it). Every surface is a real grid of quads (no modifiers),
so the vertices carry the soft shadows; flat shading, so each corner's normal is its face's.

Degenerate on purpose: the blocks' bottom faces are coplanar with the floor, walls meet the
floor and each other along shared lines (separate open meshes), and the light hangs 1 mm under
the ceiling, facing down.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import bpy
from mathutils import Matrix, Vector

HERE = Path(__file__).resolve().parent

# Classic Cornell box (Cornell Program of Computer Graphics measurement data), millimetres,
# in its own axes (x across, y up, z into the box).
ROOM_X, ROOM_Y, ROOM_Z = 556.0, 548.8, 559.2
SHORT_BLOCK = [(130.0, 65.0), (82.0, 225.0), (240.0, 272.0), (290.0, 114.0)]  # (x, z), height 165
TALL_BLOCK = [(423.0, 247.0), (265.0, 296.0), (314.0, 456.0), (472.0, 406.0)]  # (x, z), height 330
LIGHT_SIZE = (0.130, 0.105)  # metres, x by z of the classic light
LIGHT_DROP = 0.001  # the light hangs this far under the ceiling (m)
LIGHT_POWER = 2.0  # watts: floor below the light gets E/pi ~ 0.6, x 0.73 albedo ~ 0.45

WHITE = (0.73, 0.73, 0.73, 1.0)
RED = (0.63, 0.065, 0.05, 1.0)
GREEN = (0.14, 0.45, 0.091, 1.0)


def classic_to_blender(x_mm: float, z_mm: float, y_mm: float = 0.0) -> Vector:
    """Classic Cornell coordinates (mm; x across, y up, z depth) -> Blender metres."""
    return Vector(((ROOM_X / 2 - x_mm) / 1000.0, (z_mm - ROOM_Z / 2) / 1000.0, y_mm / 1000.0))


# ----------------------------------------------------------------------------- building blocks

def reset_file() -> bpy.types.Scene:
    # Factory startup file, empty; unlike read_factory_settings this keeps the preferences, so
    # an installed, enabled extension stays enabled (the Cycles oracle builds scenes after install).
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    scene.world = None  # only the area lights light the scene
    scene.render.engine = 'CYCLES'
    scene.cycles.device = 'CPU'
    scene.render.resolution_x = 512
    scene.render.resolution_y = 512
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = 'Standard'
    return scene


def principled(name: str, color) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True  # Blender 5 materials always have nodes (the flag is deprecated)
    bsdf = next(n for n in mat.node_tree.nodes if n.type == 'BSDF_PRINCIPLED')
    bsdf.inputs["Base Color"].default_value = color
    mat.diffuse_color = color  # viewport solid-mode colour
    return mat


def grid_patch(origin, u, v, nu: int, nv: int, offset: int = 0):
    """Quad grid over the parallelogram origin + s*u + t*v, s,t in [0,1].

    Faces are counter-clockwise around u x v, so that is the face normal.
    Returns (vertices list of Vector, faces list of 4-tuples) with indices starting at offset.
    """
    origin, u, v = Vector(origin), Vector(u), Vector(v)
    verts = [origin + u * (i / nu) + v * (j / nv) for j in range(nv + 1) for i in range(nu + 1)]
    row = nu + 1
    faces = [
        (offset + j * row + i, offset + j * row + i + 1, offset + (j + 1) * row + i + 1, offset + (j + 1) * row + i)
        for j in range(nv) for i in range(nu)
    ]
    return verts, faces


def bilinear_patch(p00, p10, p11, p01, nu: int, nv: int, offset: int = 0):
    """Quad grid over the planar quadrilateral p00 p10 p11 p01 (counter-clockwise = normal side)."""
    p00, p10, p11, p01 = map(Vector, (p00, p10, p11, p01))
    verts = []
    for j in range(nv + 1):
        t = j / nv
        for i in range(nu + 1):
            s = i / nu
            verts.append(p00 * ((1 - s) * (1 - t)) + p10 * (s * (1 - t)) + p11 * (s * t) + p01 * ((1 - s) * t))
    row = nu + 1
    faces = [
        (offset + j * row + i, offset + j * row + i + 1, offset + (j + 1) * row + i + 1, offset + (j + 1) * row + i)
        for j in range(nv) for i in range(nu)
    ]
    return verts, faces


def mesh_object(name: str, verts, faces, material, *, merge: float = 0.0) -> bpy.types.Object:
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(v) for v in verts], [], faces)
    if merge > 0.0:
        import bmesh
        bm = bmesh.new()
        bm.from_mesh(me)
        bmesh.ops.remove_doubles(bm, verts=bm.verts, dist=merge)
        bm.to_mesh(me)
        bm.free()
    me.shade_flat()
    me.validate()
    me.update()
    me.materials.append(material)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def prism(name: str, footprint, height: float, segments: int, material) -> bpy.types.Object:
    """Closed box: the planar quadrilateral footprint (z=0) extruded up by height, every face a grid."""
    pts = [Vector((p.x, p.y, 0.0)) for p in footprint]
    area2 = sum(pts[i].x * pts[(i + 1) % 4].y - pts[(i + 1) % 4].x * pts[i].y for i in range(4))
    if area2 < 0:  # make it counter-clockwise seen from above
        pts.reverse()
    up = Vector((0.0, 0.0, height))
    n_up = max(1, round(segments * height / max((pts[1] - pts[0]).length, 1e-9)))
    verts, faces = [], []

    def add(patch):
        vs, fs = patch
        verts.extend(vs)
        faces.extend(fs)

    add(bilinear_patch(pts[0] + up, pts[1] + up, pts[2] + up, pts[3] + up, segments, segments, len(verts)))  # top
    add(bilinear_patch(pts[0], pts[3], pts[2], pts[1], segments, segments, len(verts)))  # bottom, on the floor
    for i in range(4):
        a, b = pts[i], pts[(i + 1) % 4]
        add(bilinear_patch(a, b, b + up, a + up, segments, n_up, len(verts)))  # outward: (b-a) x Z
    return mesh_object(name, verts, faces, material, merge=1e-6)


def area_light(name: str, location, size, power: float, *, shape='RECTANGLE', rotation=Matrix()) -> bpy.types.Object:
    ld = bpy.data.lights.new(name, 'AREA')
    ld.shape = shape
    ld.size = size[0]
    ld.size_y = size[1]
    ld.energy = power
    ld.color = (1.0, 1.0, 1.0)
    ob = bpy.data.objects.new(name, ld)
    ob.matrix_world = Matrix.Translation(location) @ rotation  # emits along local -Z: down by default
    bpy.context.scene.collection.objects.link(ob)
    return ob


def camera(location, look_at, fov_deg: float) -> bpy.types.Object:
    cd = bpy.data.cameras.new("Camera")
    cd.lens_unit = 'FOV'
    cd.angle = math.radians(fov_deg)
    cd.clip_start = 0.01
    ob = bpy.data.objects.new("Camera", cd)
    direction = Vector(look_at) - Vector(location)
    ob.matrix_world = Matrix.Translation(location) @ direction.to_track_quat('-Z', 'Y').to_matrix().to_4x4()
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.scene.camera = ob
    return ob


# ----------------------------------------------------------------------------- scenes

def cornell_box(wall_segments: int = 24, box_segments: int = 8, light_power: float = LIGHT_POWER,
                extra_boxes: int = 0) -> bpy.types.Scene:
    """The classic Cornell box (metres), built into a fresh file. Returns the scene.

    wall_segments: quads along each side of floor, ceiling and the three walls.
    box_segments: quads along each horizontal side of the blocks (vertical sides get as many
    per metre). extra_boxes: small extra cubes on the floor (for the larger benchmark scene).
    """
    scene = reset_file()
    white, red, green = principled("White", WHITE), principled("Red", RED), principled("Green", GREEN)
    hx, hy, h = ROOM_X / 2000.0, ROOM_Z / 2000.0, ROOM_Y / 1000.0
    n = wall_segments
    X, Y, Z = Vector((2 * hx, 0, 0)), Vector((0, 2 * hy, 0)), Vector((0, 0, h))
    # Each wall's face normal points into the room (u x v).
    mesh_object("Floor", *grid_patch((-hx, -hy, 0), X, Y, n, n), white)
    mesh_object("Ceiling", *grid_patch((-hx, -hy, h), Y, X, n, n), white)
    mesh_object("BackWall", *grid_patch((-hx, hy, 0), X, Z, n, n), white)
    mesh_object("LeftWall", *grid_patch((-hx, -hy, 0), Y, Z, n, n), red)
    mesh_object("RightWall", *grid_patch((hx, -hy, 0), Z, Y, n, n), green)

    prism("ShortBox", [classic_to_blender(x, z) for x, z in SHORT_BLOCK], 0.165, box_segments, white)
    prism("TallBox", [classic_to_blender(x, z) for x, z in TALL_BLOCK], 0.330, box_segments, white)
    for k in range(extra_boxes):
        # Small cubes along the front half of the floor, turned a little each: more occluders.
        s = 0.06
        cx = -hx + 0.07 + (k % 5) * (2 * hx - 0.14) / 4
        cy = -hy + 0.06 + (k // 5) * 0.08
        a = 0.3 * (k + 1)
        ca, sa = math.cos(a), math.sin(a)
        foot = [Vector((cx + ca * dx - sa * dy, cy + sa * dx + ca * dy, 0.0))
                for dx, dy in ((-s / 2, -s / 2), (s / 2, -s / 2), (s / 2, s / 2), (-s / 2, s / 2))]
        prism(f"Cube{k:02d}", foot, s, max(2, box_segments // 2), white)

    area_light("Light", (0.0, 0.0, h - LIGHT_DROP), LIGHT_SIZE, light_power)
    camera(classic_to_blender(278.0, -800.0, 273.0), classic_to_blender(278.0, 279.6, 273.0), 39.3)
    return scene


def triangle_patch(a, b, c, n: int, offset: int = 0):
    """Triangle a b c (counter-clockwise = normal side) split into n*n congruent triangles."""
    a, b, c = map(Vector, (a, b, c))
    index = {}
    verts = []
    for i in range(n + 1):
        for j in range(n + 1 - i):
            index[i, j] = offset + len(verts)
            verts.append(a + (b - a) * (i / n) + (c - a) * (j / n))
    faces = []
    for i in range(n):
        for j in range(n - i):
            faces.append((index[i, j], index[i + 1, j], index[i, j + 1]))
            if i + j + 1 < n:
                faces.append((index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]))
    return verts, faces


def shadow_hole(ground_segments: int = 48, triangle_segments: int = 6, light_power: float = 25.0) -> bpy.types.Scene:
    """Paper Fig. 4a: a small triangle in front of a larger one, under a square light.

    Seen from a ground vertex, the small triangle (z = 0.6) lies inside the silhouette of the
    large one (z = 1.1): the large triangle's V-cell has a hole (Fig. 4a). From other ground
    points the small triangle lies inside the light's silhouette, so the light's visible region
    has a hole and the ground gets a shadow island surrounded by light; under the large
    triangle's edge the two shadows overlap. Both triangles face up, towards the light.
    """
    scene = reset_file()
    ground = principled("Ground", WHITE)
    big = principled("LargeTriangle", (0.2, 0.35, 0.73, 1.0))
    small = principled("SmallTriangle", (0.8, 0.45, 0.1, 1.0))
    mesh_object("Ground", *grid_patch((-2.0, -2.0, 0.0), (4.0, 0, 0), (0, 4.0, 0), ground_segments, ground_segments), ground)
    mesh_object("LargeTriangle", *triangle_patch((-0.9, -0.5, 1.1), (0.5, -0.7, 1.1), (0.1, 0.8, 1.1), triangle_segments), big)
    mesh_object("SmallTriangle", *triangle_patch((0.3, 0.0, 0.6), (0.65, 0.1, 0.6), (0.4, 0.4, 0.6), triangle_segments), small)
    area_light("Light", (0.0, 0.0, 2.0), (1.0, 1.0), light_power, shape='SQUARE')
    camera((0.6, -4.0, 3.6), (0.1, 0.0, 0.2), 45.0)
    return scene


def corner_count() -> int:
    return sum(len(ob.data.loops) for ob in bpy.context.scene.objects if ob.type == 'MESH')


def save(path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.context.preferences.filepaths.save_version = 0  # no .blend1 backups next to committed files
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True)


def main(argv=None) -> int:
    out = HERE
    for build, name in ((cornell_box, "cornell_box.blend"), (shadow_hole, "shadow_hole.blend")):
        scene = build()
        save(out / name)
        meshes = [ob for ob in scene.objects if ob.type == 'MESH']
        print(f"{name}: {len(meshes)} mesh objects, {corner_count()} corners, "
              f"{sum(ob.type == 'LIGHT' for ob in scene.objects)} light(s) -> {out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
