"""Blender glue of Visibility Skeleton: read the scene, call ``core``, write results, report.

No geometry here (DESIGN.md): ``scene_io`` reads the evaluated scene into ``core.Scene``,
``op_bake`` and ``op_overlays`` are the operators, ``panel`` the sidebar tab "Visibility".
"""
import bpy

from . import op_bake, op_overlays, panel, settings

CLASSES = (
    settings.VisibilitySettings,
    op_bake.VISIBILITY_OT_bake_direct_light,
    op_overlays.VISIBILITY_OT_show_visibility,
    op_overlays.VISIBILITY_OT_clear_overlays,
    panel.VIEW3D_PT_visibility,
)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    settings.attach()


def unregister():
    settings.detach()
    for cls in reversed(CLASSES):
        if getattr(cls, "is_registered", True):
            bpy.utils.unregister_class(cls)
