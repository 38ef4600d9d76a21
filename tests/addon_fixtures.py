"""Shared fixtures and scene builders for the add-on tests (bpy from PyPI, headless).

The source tree is loaded as the package ``visibility_skeleton`` (as Blender would install it)
and registered once per session. bpy is process-global, so every test starts from
``read_factory_settings(use_empty=True)`` and builds its scene in code.

Import into a test module with ``from addon_fixtures import *`` (pytest puts tests/ on sys.path).
"""
from __future__ import annotations

import math
from types import SimpleNamespace
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).parent.parent
PACKAGE = "visibility_skeleton"

__all__ = ["bpy", "np", "addon", "fresh", "pkg", "core", "add_grid", "add_area_light",
           "add_material", "mesh_snapshot", "all_mesh_snapshots", "world_vertices",
           "corner_values", "reports", "bake", "scene_for_core", "user_state", "RecordingWM",
           "RecordingWorkspace", "FakeLayout"]


def load_package():
    """Import the repository as the extension package (without installing it)."""
    from bake_sample import import_source_package   # tests/conftest.py puts the root on sys.path
    return import_source_package()


@pytest.fixture(scope="session")
def addon():
    """The registered add-on package, from the source tree. Every test module that imports
    this fixture gets its own copy of it, so it registers only if the source tree's classes
    are not the registered ones; the process ends with it registered."""
    module = load_package()
    ours = module.addon.op_bake.VISIBILITY_OT_bake_direct_light
    if getattr(bpy.types, ours.__name__, None) is not ours:  # not registered, or another copy
        module.register()
    return module


@pytest.fixture
def fresh(addon):
    """An empty factory scene with the add-on registered."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy.context.scene


def pkg():
    return sys.modules[PACKAGE]


def core():
    """The core package as the add-on uses it (``visibility_skeleton.core``)."""
    return sys.modules[PACKAGE + ".core"]


# --- scene builders ------------------------------------------------------------------------

def add_grid(name, size=2.0, subdivisions=4, location=(0, 0, 0), rotation=(0, 0, 0)):
    """A square grid mesh object (z up) of ``subdivisions`` x ``subdivisions`` quads."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=subdivisions, y_subdivisions=subdivisions,
                                    size=size, location=location, rotation=rotation)
    ob = bpy.context.active_object
    ob.name = ob.data.name = name
    return ob


def add_area_light(name="Area", location=(0, 0, 1.0), shape='SQUARE', size=1.0, size_y=1.0,
                   energy=100.0, rotation=(0, 0, 0), color=(1, 1, 1)):
    """An area light facing down (local -Z) by default."""
    data = bpy.data.lights.new(name, 'AREA')
    data.shape, data.size, data.size_y, data.energy = shape, size, size_y, energy
    data.color = color
    ob = bpy.data.objects.new(name, data)
    ob.location, ob.rotation_euler = location, rotation
    bpy.context.scene.collection.objects.link(ob)
    return ob


def add_material(ob, rgb):
    mat = bpy.data.materials.new(f"{ob.name}_mat")
    bsdf = next(n for n in mat.node_tree.nodes if n.type == 'BSDF_PRINCIPLED')
    bsdf.inputs["Base Color"].default_value = (*rgb, 1.0)
    ob.data.materials.append(mat)
    return mat


# --- reading back --------------------------------------------------------------------------

_FIELD = {'FLOAT': 'value', 'INT': 'value', 'INT8': 'value', 'BOOLEAN': 'value',
          'FLOAT_VECTOR': 'vector', 'FLOAT2': 'vector', 'INT32_2D': 'value',
          'FLOAT_COLOR': 'color', 'BYTE_COLOR': 'color', 'QUATERNION': 'value',
          'FLOAT4X4': 'value', 'INT16_2D': 'value', 'INT8_2D': 'value'}
_WIDTH = {'FLOAT_VECTOR': 3, 'FLOAT2': 2, 'INT32_2D': 2, 'FLOAT_COLOR': 4, 'BYTE_COLOR': 4,
          'QUATERNION': 4, 'FLOAT4X4': 16, 'INT16_2D': 2, 'INT8_2D': 2}


def mesh_snapshot(mesh, skip=()):
    """{(name, type, domain): raw bytes} of every attribute (internal ones included) but ``skip``,
    plus the counts of vertices/edges/faces/corners: equal snapshots mean untouched data."""
    snap = {"counts": (len(mesh.vertices), len(mesh.edges), len(mesh.polygons), len(mesh.loops))}
    for attr in mesh.attributes:
        if attr.name in skip:
            continue
        width = _WIDTH.get(attr.data_type, 1)
        dtype = np.bool_ if attr.data_type == 'BOOLEAN' else (
            np.int32 if attr.data_type.startswith('INT') else np.float32)
        buf = np.zeros(len(attr.data) * width, dtype=dtype)
        attr.data.foreach_get(_FIELD[attr.data_type], buf)
        snap[(attr.name, attr.data_type, attr.domain)] = buf.tobytes()
    return snap


def all_mesh_snapshots(skip=()):
    return {me.name: mesh_snapshot(me, skip) for me in bpy.data.meshes}


def world_vertices(ob):
    co = np.empty(len(ob.data.vertices) * 3, np.float32)
    ob.data.vertices.foreach_get("co", co)
    M = np.array(ob.matrix_world)
    return co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def corner_values(ob, name="ExactDirect"):
    """(n,4) float32 values of the color attribute ``name`` of ``ob``'s mesh."""
    attr = ob.data.attributes[name]
    buf = np.empty(len(attr.data) * 4, np.float32)
    attr.data.foreach_get("color", buf)
    return buf.reshape(-1, 4)


def reports():
    """(level, message) pairs of the last Visibility operator run."""
    return list(sys.modules[PACKAGE + ".addon.reporting"].LAST_REPORTS)


def bake(**kw):
    """Run the bake headless; returns the operator's result set (RuntimeError on ERROR)."""
    return bpy.ops.visibility.bake_direct_light(**kw)


def scene_for_core(objects, lights, segments=32):
    """A core.Scene built straight from the objects' world-space data, independently of
    addon/scene_io (a Python loop per face is fine for the tiny test scenes)."""
    c = core()
    vertices, faces, offset = [], [], 0
    for ob in objects:
        vertices.append(world_vertices(ob))
        faces += [[offset + i for i in p.vertices] for p in ob.data.polygons]
        offset += len(ob.data.vertices)
    area_lights = [c.lights.light_from_blender(
        np.array(L.matrix_world), L.data.shape, L.data.size, L.data.size_y, L.data.energy,
        tuple(L.data.color), L.data.spread, normalize=L.data.normalize, segments=segments,
        name=L.name) for L in lights]
    return c.Scene.from_polygons(np.concatenate(vertices), faces, area_lights)


def user_state():
    """Every user object's collection, transform and mesh data."""
    bpy.context.view_layer.update()
    users = [ob for ob in bpy.data.objects if "visibility_overlay" not in ob.keys()]
    return ({ob.name: (ob.users_collection[0].name, tuple(map(tuple, ob.matrix_world)))
             for ob in users},
            {ob.name: mesh_snapshot(ob.data) for ob in users if ob.type == 'MESH'})


# --- stand-ins for Blender's window manager, workspace and panel layout ---------------------

class RecordingWM:
    def __init__(self):
        self.calls = []

    def progress_begin(self, a, b):
        self.calls.append(("begin", a, b))

    def progress_update(self, v):
        self.calls.append(("update", v))

    def progress_end(self):
        self.calls.append(("end",))

    def event_timer_remove(self, timer):
        self.calls.append(("timer_remove", timer))


class RecordingWorkspace:
    def __init__(self):
        self.status = []

    def status_text_set(self, text):
        self.status.append(text)


class FakeLayout:
    """Records what a panel draws (labels, properties, operator buttons and their settings)."""

    def __init__(self, log):
        self.log = log

    def box(self, **kw):
        return FakeLayout(self.log)

    column = row = box

    def label(self, text="", **kw):
        self.log.append(("label", text))

    def prop(self, data, name, **kw):
        assert hasattr(data, name), name
        self.log.append(("prop", name))

    def operator(self, idname, **kw):
        button = SimpleNamespace()
        self.log.append(("operator", idname, button))
        return button
