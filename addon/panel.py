"""The sidebar tab "Visibility" of the 3D Viewport.

The panel is drawn as a list of sections (``SECTIONS``), each a function of (layout, context);
later features (skeleton counts, V-cell and discontinuity overlays) add a section.

The skeleton is a sub-panel "Skeleton" (``SKELETON_SECTIONS``) under the main one: it can be
folded away, and the main panel keeps exactly its bake and overlay buttons.
"""
import bpy

from . import reporting
from .op_bake import VISIBILITY_OT_bake_direct_light
from .op_overlays import VISIBILITY_OT_clear_overlays, VISIBILITY_OT_show_visibility
from .op_skeleton import VISIBILITY_OT_compute_skeleton, VISIBILITY_OT_show_vcells
from .settings import BAKE_OPTION_NAMES


def draw_bake(layout, context):
    settings = context.scene.visibility
    box = layout.box()
    box.label(text="Exact Direct Light", icon='LIGHT_AREA')
    col = box.column()
    col.use_property_split = True
    col.use_property_decorate = False
    col.prop(settings, "attribute_name")
    col.prop(settings, "domain")
    col.prop(settings, "include_albedo")
    col.prop(settings, "selected_only")
    col.prop(settings, "disk_segments")
    col.prop(settings, "epsilon")
    op = box.operator(VISIBILITY_OT_bake_direct_light.bl_idname, icon='RENDER_STILL')
    for name in BAKE_OPTION_NAMES:
        setattr(op, name, getattr(settings, name))


def draw_overlays(layout, context):
    box = layout.box()
    box.label(text="Overlays", icon='OVERLAY')
    box.operator(VISIBILITY_OT_show_visibility.bl_idname, icon='PIVOT_CURSOR')
    box.operator(VISIBILITY_OT_clear_overlays.bl_idname, icon='TRASH')


def draw_last_report(layout, context):
    message = reporting.last_message()
    if message:
        layout.label(text=message, icon='INFO')


def draw_skeleton(layout, context):
    counts = context.scene.visibility.skeleton
    box = layout.box()
    box.label(text="Visibility Skeleton", icon='MESH_DATA')
    settings = context.scene.visibility
    box.prop(settings, "vertex_cells")
    box.operator(VISIBILITY_OT_compute_skeleton.bl_idname, icon='PLAY').vertex_cells = settings.vertex_cells
    if counts.valid:
        col = box.column(align=True)
        col.label(text=f"0-cells: {counts.e4} E4, {counts.vee} VEE, {counts.vv} VV")
        col.label(text=f"Degenerate: {counts.degenerate}; boundary: {counts.face + counts.end + counts.cross + counts.near}; "
                       f"blocker cuts: {counts.block}")
        col.label(text=f"1-cells: {counts.ve} VE, {counts.eee} EEE"
                       + (f", {counts.ve_v} VE_V ({counts.corner} corners)" if counts.ve_v else ""))
        col.label(text=f"{counts.polygons} polygons, {counts.seconds:.3g} s")
    else:
        box.label(text="Not computed yet")
    box.operator(VISIBILITY_OT_show_vcells.bl_idname, icon='VERTEXSEL')


SECTIONS = [draw_bake, draw_overlays, draw_last_report]
SKELETON_SECTIONS = [draw_skeleton]


class VIEW3D_PT_visibility(bpy.types.Panel):
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Visibility"
    bl_label = "Visibility Skeleton"

    def draw(self, context):
        for section in SECTIONS:
            section(self.layout, context)


class VIEW3D_PT_visibility_skeleton(bpy.types.Panel):
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Visibility"
    bl_label = "Skeleton"
    bl_parent_id = "VIEW3D_PT_visibility"

    def draw(self, context):
        for section in SKELETON_SECTIONS:
            section(self.layout, context)
