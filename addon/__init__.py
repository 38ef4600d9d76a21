"""Blender glue of Visibility Skeleton: read the scene, call ``core``, write results, report.

No geometry here (DESIGN.md): ``scene_io`` reads the evaluated scene into ``core.Scene``,
``op_bake``, ``op_overlays`` and ``op_skeleton`` are the operators, ``panel`` the sidebar tab
"Visibility".
"""
import bpy

from . import op_bake, op_overlays, op_skeleton, panel, settings

CLASSES = (
    settings.SkeletonCounts,
    settings.VisibilitySettings,
    op_bake.VISIBILITY_OT_bake_direct_light,
    op_overlays.VISIBILITY_OT_show_visibility,
    op_overlays.VISIBILITY_OT_clear_overlays,
    op_skeleton.VISIBILITY_OT_compute_skeleton,
    op_skeleton.VISIBILITY_OT_show_vcells,
    panel.VIEW3D_PT_visibility,
    panel.VIEW3D_PT_visibility_skeleton,
)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    settings.attach()
    op_skeleton.register_handlers()


def unregister():
    op_skeleton.unregister_handlers()
    settings.detach()
    for cls in reversed(CLASSES):
        if getattr(cls, "is_registered", True):
            bpy.utils.unregister_class(cls)
