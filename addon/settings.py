"""Panel settings stored on the Scene (``scene.visibility``), mirrored by the bake operator.

``scene.visibility.skeleton`` holds the counts of the last ``visibility.compute_skeleton`` run
(written by that operator only; the panel shows them).
"""
import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)

DOMAIN_ITEMS = (
    ('CORNER', "Face Corner", "One value per face corner: exact per face"),
    ('POINT', "Vertex", "Mean of the corners of each vertex, as Cycles does for vertex colors"),
)


def bake_properties(cls):
    """Add the bake options to a PropertyGroup or an Operator class (one definition for both)."""
    ann = cls.__dict__.get("__annotations__", {})
    cls.__annotations__ = ann
    ann["attribute_name"] = StringProperty(
        name="Attribute", default="ExactDirect",
        description="Color attribute (FLOAT_COLOR) that receives the direct light")
    ann["domain"] = EnumProperty(name="Domain", items=DOMAIN_ITEMS, default='CORNER',
                                 description="Where the values are stored")
    ann["include_albedo"] = BoolProperty(
        name="Include Albedo", default=False,
        description="Multiply by the material's base color (Cycles' DIRECT + COLOR)")
    ann["selected_only"] = BoolProperty(
        name="Selected Only", default=False,
        description="Bake only the selected meshes; all visible meshes still cast shadows")
    ann["disk_segments"] = IntProperty(
        name="Disk Segments", default=32, min=3, max=1024,
        description="Sides of the equal-area polygon that stands for a disk or ellipse light")
    ann["epsilon"] = FloatProperty(
        name="Epsilon", default=0.0, min=0.0, precision=6, step=0.0001,
        description="Robustness tolerance ε of the visibility computations, in scene units "
                    "(0: automatic, relative to the scene's size)")
    return cls


class SkeletonCounts(bpy.types.PropertyGroup):
    """What the last skeleton computation of this scene found (``valid`` once there is one)."""

    valid: BoolProperty(name="Computed", default=False,
                        description="A skeleton was computed for this scene")
    e4: IntProperty(name="E4", min=0, description="0-cells grazing four edges")
    vee: IntProperty(name="VEE", min=0, description="0-cells through a vertex grazing two edges")
    vv: IntProperty(name="VV", min=0, description="0-cells through two vertices")
    degenerate: IntProperty(name="Degenerate", min=0,
                            description="0-cells grazing more generators than their kind needs")
    face: IntProperty(name="FACE", min=0, description="Boundary 0-cells: a 1-cell's line turns "
                                                      "into a face plane of its generators")
    end: IntProperty(name="END", min=0, description="Boundary 0-cells: a 1-cell's contact runs "
                                                    "off its edge at a vertex that is no generator")
    cross: IntProperty(name="CROSS", min=0, description="Boundary 0-cells: a 1-cell's contact "
                                                        "passes through a face (objects interpenetrate)")
    near: IntProperty(name="NEAR", min=0, description="Boundary 0-cells: a 1-cell's line grazes one "
                                                      "more generator where a feature within ε blocks it")
    block: IntProperty(name="BLOCK", min=0, description="0-cells where a VE or EEE 1-cell is cut: an "
                                                        "end of its segments leaves its blocker face")
    ve: IntProperty(name="VE", min=0, description="1-cells through a vertex grazing an edge")
    eee: IntProperty(name="EEE", min=0, description="1-cells grazing three edges")
    ve_v: IntProperty(name="VE_V", min=0, description="1-cells of the vertices' V-cells that are not "
                                                      "grazing VE cells (segments ending on the vertex or "
                                                      "on the edge); 0 unless Vertex Cells was on")
    corner: IntProperty(name="CORNER", min=0, description="0-cells where those 1-cells end on no other 0-cell")
    polygons: IntProperty(name="Polygons", min=0, description="Faces of the scene it was built from")
    seconds: FloatProperty(name="Seconds", min=0.0, precision=3,
                           description="Time the construction took")
    epsilon: FloatProperty(name="Epsilon", min=0.0, precision=9,
                           description="The tolerance ε it was built with, in scene units")


@bake_properties
class VisibilitySettings(bpy.types.PropertyGroup):
    """Options shown in the sidebar; the bake button passes them to the operator."""

    skeleton: PointerProperty(type=SkeletonCounts)
    vertex_cells: BoolProperty(name="Vertex Cells", default=False,
                               description="Compute Skeleton also adds every vertex's VE cells that end on "
                                           "the vertex or on their edge (VE_V) and their CORNER 0-cells; "
                                           "it builds every vertex's V-cells, so it takes longer")


BAKE_OPTION_NAMES = ("attribute_name", "domain", "include_albedo", "selected_only",
                     "disk_segments", "epsilon")


def attach():
    bpy.types.Scene.visibility = bpy.props.PointerProperty(type=VisibilitySettings)


def detach():
    if hasattr(bpy.types.Scene, "visibility"):
        del bpy.types.Scene.visibility
