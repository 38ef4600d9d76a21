"""Overlays live in their own collection; re-running replaces them, clearing removes only
them, and user objects are never touched."""
import pytest

from addon_fixtures import *  # noqa: F401,F403
from addon_fixtures import addon, fresh  # noqa: F401

COLLECTION = "Visibility Overlays"


def room():
    floor = add_grid("Floor", size=2.0, subdivisions=2)
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.3, 0.2, 0.6))
    box = bpy.context.active_object
    box.name = "Box"
    add_area_light("Area", location=(0, 0, 1.5))
    bpy.context.scene.cursor.location = (-0.2, -0.1, 0.3)
    return floor, box


def overlay_objects():
    collection = bpy.data.collections.get(COLLECTION)
    return list(collection.objects) if collection else []


def test_show_visibility_makes_one_edge_mesh_in_its_collection(fresh):
    room()
    before = user_state()
    assert bpy.ops.visibility.show_visibility() == {'FINISHED'}
    collection = bpy.data.collections[COLLECTION]
    assert collection.name in bpy.context.scene.collection.children
    (ob,) = overlay_objects()
    assert ob.name == "VisibilityPolyhedron" and ob.type == 'MESH'
    assert len(ob.data.polygons) == 0 and len(ob.data.edges) > 0
    assert ob.hide_render
    assert user_state() == before
    assert "V-cells" in reports()[-1][1]


def test_show_visibility_draws_the_core_boundary_polylines(fresh):
    floor, box = room()
    bpy.ops.visibility.show_visibility()
    (ob,) = overlay_objects()
    co = np.empty(len(ob.data.vertices) * 3, np.float32)
    ob.data.vertices.foreach_get("co", co)
    scene = scene_for_core([floor, box], [bpy.data.objects["Area"]])
    loops = core().visibility_polyhedron(scene, np.array([-0.2, -0.1, 0.3])).boundary_polylines()
    drawn = co.reshape(-1, 3)
    expected = np.concatenate([np.asarray(l, float).reshape(-1, 3) for l in loops])
    assert len(drawn) <= len(expected)
    # every drawn point is one of core's boundary points
    d = np.linalg.norm(drawn[:, None, :] - expected[None, :, :], axis=2).min(axis=1)
    assert d.max() < 1e-5


def test_rerun_replaces_the_overlay_and_its_mesh(fresh):
    room()
    bpy.ops.visibility.show_visibility()
    n_meshes = len(bpy.data.meshes)
    old_mesh = overlay_objects()[0].data.name
    bpy.context.scene.cursor.location = (0.5, -0.5, 0.2)
    bpy.ops.visibility.show_visibility()
    (ob,) = overlay_objects()
    assert ob.name == "VisibilityPolyhedron"
    assert len(bpy.data.meshes) == n_meshes
    assert ob.data.name == old_mesh or old_mesh not in bpy.data.meshes


def test_overlays_do_not_change_a_bake(fresh):
    floor, box = room()
    bake(attribute_name="Before")
    bpy.ops.visibility.show_visibility()
    bake(attribute_name="After")
    assert "After" not in overlay_objects()[0].data.attributes
    np.testing.assert_array_equal(corner_values(floor, "Before"), corner_values(floor, "After"))


def test_clear_overlays_removes_only_its_collection(fresh):
    room()
    before = user_state()
    bpy.ops.visibility.show_visibility()
    assert bpy.ops.visibility.clear_overlays() == {'FINISHED'}
    assert COLLECTION not in bpy.data.collections
    assert not any("visibility_overlay" in ob.keys() for ob in bpy.data.objects)
    assert "VisibilityPolyhedron" not in bpy.data.meshes
    assert user_state() == before
    assert bpy.ops.visibility.clear_overlays() == {'FINISHED'}  # nothing left: still fine


def test_clear_overlays_keeps_user_objects_put_into_the_collection(fresh):
    floor, box = room()
    bpy.ops.visibility.show_visibility()
    bpy.data.collections[COLLECTION].objects.link(box)
    bpy.ops.visibility.clear_overlays()
    assert COLLECTION in bpy.data.collections
    assert [ob.name for ob in overlay_objects()] == ["Box"]
    assert any(level == 'WARNING' and "'Box'" in m for level, m in reports())


def test_show_visibility_without_mesh_is_a_clear_error(fresh):
    add_area_light("Area")
    with pytest.raises(RuntimeError, match="No visible mesh object"):
        bpy.ops.visibility.show_visibility()
    assert COLLECTION not in bpy.data.collections


def test_show_visibility_from_edit_mode_reads_the_whole_mesh(fresh):
    """An object in Edit Mode used to be read with no vertices: the cursor's V-cells ignored it.
    Now the scene is read in Object Mode and Edit Mode is restored."""
    floor, box = room()
    bpy.ops.visibility.show_visibility()
    want = len(overlay_objects()[0].data.vertices)
    bpy.context.view_layer.objects.active = box
    bpy.ops.object.mode_set(mode='EDIT')
    assert bpy.ops.visibility.show_visibility() == {'FINISHED'}
    assert box.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')
    (ob,) = overlay_objects()
    assert len(ob.data.vertices) == want > 0
