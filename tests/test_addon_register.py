"""The add-on registers its operators, panel and settings, and unregisters all of them."""
from types import SimpleNamespace

from addon_fixtures import *  # noqa: F401,F403
from addon_fixtures import addon, fresh  # noqa: F401

OPERATORS = ("VISIBILITY_OT_bake_direct_light", "VISIBILITY_OT_show_visibility",
             "VISIBILITY_OT_clear_overlays")


def settings_class():
    return pkg().addon.settings.VisibilitySettings


def test_registered(fresh):
    for name in OPERATORS + ("VIEW3D_PT_visibility",):
        assert hasattr(bpy.types, name), name
    assert settings_class().is_registered
    assert bpy.types.VIEW3D_PT_visibility.bl_category == "Visibility"
    assert bpy.context.scene.visibility.attribute_name == "ExactDirect"
    assert bpy.context.scene.visibility.domain == 'CORNER'


def test_unregister_removes_everything_and_register_again(addon, fresh):
    addon.unregister()
    try:
        for name in OPERATORS + ("VIEW3D_PT_visibility",):
            assert not hasattr(bpy.types, name), name
        assert not settings_class().is_registered
        assert not hasattr(bpy.types.Scene, "visibility")
        assert not hasattr(bpy.ops.visibility, "bake_direct_light") or \
            "bake_direct_light" not in dir(bpy.ops.visibility)
    finally:
        addon.register()
    assert bpy.ops.visibility.clear_overlays() == {'FINISHED'}





def test_panel_draws_bake_options_and_buttons(fresh):
    settings = bpy.context.scene.visibility
    settings.attribute_name, settings.domain, settings.include_albedo = "Mine", 'POINT', True
    log = []
    bpy.types.VIEW3D_PT_visibility.draw(SimpleNamespace(layout=FakeLayout(log)), bpy.context)
    props = [e[1] for e in log if e[0] == "prop"]
    assert {"attribute_name", "domain", "include_albedo", "selected_only",
            "disk_segments", "epsilon"} <= set(props)
    buttons = {e[1]: e[2] for e in log if e[0] == "operator"}
    assert set(buttons) == {"visibility.bake_direct_light", "visibility.show_visibility",
                            "visibility.clear_overlays"}
    bake_button = buttons["visibility.bake_direct_light"]
    assert (bake_button.attribute_name, bake_button.domain, bake_button.include_albedo) == \
        ("Mine", 'POINT', True)
