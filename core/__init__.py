"""Visibility Skeleton core: the visibility complex of a polygonal scene, in numpy.

Blender-independent (never imports bpy). Names follow Hoberock, Hornus and Hart, "Radiance
Space, as Represented by the Visibility 2-Skeleton" (2009).
"""
from .errors import Cancelled, SceneError, UnsupportedLight, VisibilityError
from .lights import AreaLight, light_from_blender
from .scene import Scene
from .direct import direct_light
from .polyhedron import VCell, VEHalfCell, VisibilityPolyhedron, visibility_polyhedron
from .skeleton import VisibilitySkeleton, ZeroCell, build_skeleton
from .vertex_cells import OWN, VertexPolyhedron, vertex_polyhedron

__all__ = ["AreaLight", "Cancelled", "Scene", "SceneError", "UnsupportedLight", "VCell",
           "VEHalfCell", "VisibilityError", "VisibilityPolyhedron", "direct_light",
           "light_from_blender", "visibility_polyhedron", "VisibilitySkeleton", "ZeroCell",
           "build_skeleton", "OWN", "VertexPolyhedron", "vertex_polyhedron"]
