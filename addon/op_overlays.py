"""Overlays: visibility structure as generated geometry in the collection "Visibility Overlays".

``visibility.show_visibility`` draws V_P of the 3D cursor (§5.1): the boundaries of its V-cells
on their blockers, as one edge-only mesh object. ``visibility.clear_overlays`` removes what the
add-on generated. Generated objects carry the custom property ``visibility_overlay`` (its value
says what they show); objects without it are the user's and are never touched.
"""
from __future__ import annotations

import contextlib

import bpy
import numpy as np

from .. import core
from . import reporting, scene_io

OVERLAY_COLLECTION = scene_io.OVERLAY_COLLECTION
OVERLAY_TAG = scene_io.OVERLAY_TAG
VP_KIND = "visibility_polyhedron"
VP_NAME = "VisibilityPolyhedron"


def overlay_collection(scene, create: bool):
    """The overlay collection, linked to ``scene`` (made if missing and ``create``)."""
    collection = bpy.data.collections.get(OVERLAY_COLLECTION)
    if collection is None and create:
        collection = bpy.data.collections.new(OVERLAY_COLLECTION)
        collection[OVERLAY_TAG] = "collection"
    if collection is not None and create and collection.name not in scene.collection.children:
        scene.collection.children.link(collection)
    return collection


def remove_overlays(collection, kind: str | None = None) -> int:
    """Delete the generated objects of ``collection`` (only those of ``kind`` if given) and
    their mesh data when nothing else uses it. Returns how many objects were removed."""
    removed = 0
    for ob in list(collection.objects):
        if OVERLAY_TAG not in ob.keys() or (kind is not None and ob[OVERLAY_TAG] != kind):
            continue
        data = ob.data
        bpy.data.objects.remove(ob, do_unlink=True)
        if isinstance(data, bpy.types.Mesh) and data.users == 0:
            bpy.data.meshes.remove(data)
        removed += 1
    return removed


def polyline_mesh(name: str, loops) -> bpy.types.Mesh:
    """An edge-only mesh of closed polylines, each an (n,3) array (a repeated first point at the
    end is dropped; loops of fewer than 3 points stay open)."""
    points, edges, offset = [], [], 0
    for loop in loops:
        loop = np.asarray(loop, dtype=np.float64).reshape(-1, 3)
        if len(loop) > 3 and np.allclose(loop[0], loop[-1]):
            loop = loop[:-1]
        n = len(loop)
        if n < 2:
            continue
        i = np.arange(n)
        pairs = np.stack([i, (i + 1) % n], axis=1) if n >= 3 else np.array([[0, 1]])
        points.append(loop)
        edges.append(pairs + offset)
        offset += n
    mesh = bpy.data.meshes.new(name)
    if points:
        co = np.concatenate(points).astype(np.float32)
        ev = np.concatenate(edges).astype(np.int32)
        mesh.vertices.add(len(co))
        mesh.vertices.foreach_set("co", co.ravel())
        mesh.edges.add(len(ev))
        mesh.edges.foreach_set("vertices", ev.ravel())
    mesh.update()
    return mesh


@contextlib.contextmanager
def object_mode(context):
    """Leave Edit Mode while the scene is read (the evaluated mesh of an object in Edit Mode
    has no vertices to read), and go back to it afterwards."""
    ob = context.view_layer.objects.active
    editing = ob is not None and ob.mode == 'EDIT'
    if editing:
        bpy.ops.object.mode_set(mode='OBJECT')
    try:
        yield
    finally:
        if editing:
            try:
                if ob.mode != 'EDIT':
                    bpy.ops.object.mode_set(mode='EDIT')
            except (ReferenceError, RuntimeError):
                pass


class VISIBILITY_OT_show_visibility(bpy.types.Operator):
    """Draw the visibility polyhedron of the 3D cursor: the V-cell boundaries on their blockers"""

    bl_idname = "visibility.show_visibility"
    bl_label = "Show Visibility of Cursor"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        reporting.begin()
        settings = getattr(context.scene, "visibility", None)
        segments = settings.disk_segments if settings is not None else 32
        epsilon = settings.epsilon if settings is not None and settings.epsilon > 0 else None
        point = np.array(context.scene.cursor.location, dtype=np.float64)
        try:
            with object_mode(context):
                data = scene_io.read_scene(context, (), disk_segments=segments, epsilon=epsilon)
            vp = core.visibility_polyhedron(data.scene, point)
            loops = [np.asarray(p, dtype=np.float64) for p in vp.boundary_polylines()]
        except Exception as exc:  # noqa: BLE001 - every failure becomes a report
            reporting.report(self, 'ERROR', reporting.failure_text(exc))
            return {'CANCELLED'}
        reporting.report_all(self, data.messages)

        collection = overlay_collection(context.scene, create=True)
        remove_overlays(collection, VP_KIND)
        mesh = polyline_mesh(VP_NAME, loops)
        ob = bpy.data.objects.new(VP_NAME, mesh)
        ob[OVERLAY_TAG] = VP_KIND
        ob["cursor"] = point.tolist()
        ob.show_in_front = True
        ob.hide_render = True  # an overlay, not part of the render or of a Cycles bake
        collection.objects.link(ob)
        reporting.report(self, 'INFO', (
            f"Visibility of the cursor at ({point[0]:.3g}, {point[1]:.3g}, {point[2]:.3g}): "
            f"{len(vp.vcells)} V-cells, {len(loops)} boundary loops, "
            f"{len(mesh.edges)} edges in '{ob.name}'"))
        return {'FINISHED'}


class VISIBILITY_OT_clear_overlays(bpy.types.Operator):
    """Remove the objects the add-on generated in the "Visibility Overlays" collection"""

    bl_idname = "visibility.clear_overlays"
    bl_label = "Clear Overlays"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        reporting.begin()
        collection = bpy.data.collections.get(OVERLAY_COLLECTION)
        if collection is None:
            reporting.report(self, 'INFO', "No overlays to clear")
            return {'FINISHED'}
        removed = remove_overlays(collection)
        if collection.objects or collection.children:
            kept = ", ".join(f"'{ob.name}'" for ob in collection.objects)
            reporting.report(self, 'WARNING', (
                f"Removed {removed} overlay objects; kept the collection '{collection.name}' "
                f"because it also holds objects the add-on did not make: {kept or 'collections'}"))
        else:
            bpy.data.collections.remove(collection)
            reporting.report(self, 'INFO', f"Removed {removed} overlay objects and the "
                                           f"collection '{OVERLAY_COLLECTION}'")
        return {'FINISHED'}
