"""Bad input gives a clear message naming the object or light, never a traceback, and leaves
every mesh's attributes and vertex data as they were (DESIGN.md, Robustness)."""
import math

import pytest

from addon_fixtures import *  # noqa: F401,F403
from addon_fixtures import addon, fresh  # noqa: F401


def bake_fails(**kw) -> str:
    """Run the bake, expect Blender's RuntimeError for an ERROR report; return its message."""
    before = all_mesh_snapshots()
    with pytest.raises(RuntimeError) as info:
        bake(**kw)
    assert all_mesh_snapshots() == before, "a failed bake changed mesh data"
    assert "Traceback" not in str(info.value)
    errors = [m for level, m in reports() if level == 'ERROR']
    assert len(errors) == 1 and errors[0] in str(info.value)
    return errors[0]


def test_no_light_at_all(fresh):
    add_grid("Floor")
    assert "No area light" in bake_fails()


def test_only_a_point_light_is_named_as_not_an_area_light(fresh):
    add_grid("Floor")
    bpy.ops.object.light_add(type='POINT', location=(0, 0, 1))
    bpy.context.active_object.name = "Bulb"
    message = bake_fails()
    assert "'Bulb'" in message and "not an area light" in message


def test_no_mesh(fresh):
    add_area_light("Area")
    assert "No visible mesh object" in bake_fails()


def test_hidden_meshes_do_not_count(fresh):
    add_grid("Floor").hide_set(True)
    add_area_light("Area")
    assert "No visible mesh object" in bake_fails()


def test_spread_below_180_degrees_is_unsupported_and_named(fresh):
    add_grid("Floor")
    add_area_light("Narrow").data.spread = math.radians(90)
    message = bake_fails()
    assert "'Narrow'" in message and "spread" in message


def test_unsupported_light_is_skipped_when_another_light_works(fresh):
    floor = add_grid("Floor")
    add_area_light("Narrow", location=(0.5, 0, 1)).data.spread = math.radians(90)
    add_area_light("Wide", location=(-0.5, 0, 1))
    assert bake() == {'FINISHED'}
    warnings = [m for level, m in reports() if level == 'WARNING']
    assert any("'Narrow'" in m and "spread" in m for m in warnings)
    assert "1 lights" in reports()[-1][1]
    assert np.all(np.isfinite(corner_values(floor)))


def test_nan_vertex_coordinates_name_the_object(fresh):
    floor = add_grid("Floor")
    add_grid("Other", location=(0, 0, 0.3), size=0.5)
    add_area_light("Area")
    co = np.empty(len(floor.data.vertices) * 3, np.float32)
    floor.data.vertices.foreach_get("co", co)
    co[3:6] = np.nan
    floor.data.vertices.foreach_set("co", co)
    floor.data.update()
    message = bake_fails()
    assert "'Floor'" in message and "NaN" in message
    assert "'Other'" not in message


def test_attribute_name_of_a_uv_map_is_refused(fresh):
    add_grid("Floor")
    add_area_light("Area")
    assert "UV map" in bake_fails(attribute_name="UVMap")


@pytest.mark.parametrize("name", ["", ".hidden", "position"])
def test_reserved_attribute_names_are_refused(fresh, name):
    add_grid("Floor")
    add_area_light("Area")
    assert "name" in bake_fails(attribute_name=name)


def test_selected_only_with_nothing_selected(fresh):
    add_grid("Floor").select_set(False)
    add_area_light("Area")
    assert "no visible mesh object is selected" in bake_fails(selected_only=True)


def test_object_in_edit_mode(fresh):
    floor = add_grid("Floor")
    add_area_light("Area")
    bpy.context.view_layer.objects.active = floor
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        message = bake_fails()
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')
    assert "'Floor'" in message and "Edit Mode" in message


def test_only_receiver_changed_by_modifiers(fresh):
    floor = add_grid("Floor")
    floor.modifiers.new("Subdivision", 'SUBSURF')
    add_area_light("Area")
    message = bake_fails()
    assert "'Floor'" in message and "apply them first" in message


def test_unexpected_failure_is_one_line_not_a_traceback(fresh, monkeypatch):
    add_grid("Floor")
    add_area_light("Area")

    def broken(*args, **kw):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(pkg().addon.op_bake.core, "direct_light", broken)
    message = bake_fails()
    assert "ZeroDivisionError" in message and "boom" in message


def test_degenerate_only_mesh_names_the_object(fresh):
    flat = add_grid("Collapsed")
    add_area_light("Area")
    flat.data.vertices.foreach_set("co", np.zeros(len(flat.data.vertices) * 3, np.float32))
    flat.data.update()
    message = bake_fails()
    assert "'Collapsed'" in message and "degenerate" in message


def test_zero_scale_receiver_is_named(fresh):
    add_grid("Squashed").scale = (1.0, 0.0, 1.0)
    add_area_light("Area")
    message = bake_fails()
    assert "'Squashed'" in message and "scaled to zero" in message


def test_zero_scale_receiver_is_skipped_when_others_bake(fresh):
    squashed = add_grid("Squashed", location=(0, 0, 0.2))
    squashed.scale = (1.0, 0.0, 1.0)
    floor = add_grid("Floor")
    add_area_light("Area")
    assert bake() == {'FINISHED'}
    assert "ExactDirect" not in squashed.data.attributes
    assert "ExactDirect" in floor.data.attributes
    assert any(level == 'WARNING' and "'Squashed'" in m for level, m in reports())
