"""The visibility skeleton and the V-cells of a mesh vertex.

``visibility.compute_skeleton`` builds the visibility skeleton of the visible geometry with
``core.build_skeleton``: its 0-cells (E4, VEE, VV, and the boundary ones) and 1-cells (VE, EEE). Lights take no part in it (they are not
geometry here), so the scene is read without them. Headless (``execute``) it runs at once. From
the UI (``invoke``) the construction runs in a background thread (it touches no Blender data)
while a modal timer shows its progress; Esc or right-click cancels it, and nothing changes.
The result is kept in ``LAST_SKELETON[scene name]`` (with its ``core.Scene`` in ``LAST_SCENE``)
and its counts in ``scene.visibility.skeleton``; ``filepath`` also saves it (.npz).

``visibility.show_vcells`` draws the V-cells of one mesh vertex (the active vertex in Edit Mode,
else the vertex nearest to the 3D cursor): ``core.vertex_polyhedron``, over every direction that
leaves the vertex without entering a solid.
"""
from __future__ import annotations

import contextlib
import os
import threading
import time

import bpy
import numpy as np
from bpy.props import BoolProperty, StringProperty

from .. import core
from . import reporting, scene_io
from .op_overlays import OVERLAY_TAG, object_mode, overlay_collection, polyline_mesh, remove_overlays

#: The last skeleton computed for each scene (by scene name) and the core.Scene it is of
#: (its face, edge and vertex ids refer to that scene); emptied when a file is loaded.
LAST_SKELETON: dict[str, core.VisibilitySkeleton] = {}
LAST_SCENE: dict[str, core.Scene] = {}

@bpy.app.handlers.persistent
def forget_skeletons(*_args) -> None:
    """load_post handler: a skeleton cached for a scene name of the previous file is not of
    the scene of that name in the new one."""
    LAST_SKELETON.clear()
    LAST_SCENE.clear()


def register_handlers() -> None:
    if forget_skeletons not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(forget_skeletons)


def unregister_handlers() -> None:
    while forget_skeletons in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(forget_skeletons)
    forget_skeletons()


#: Seconds between two looks at the background construction (modal timer).
POLL_SECONDS = 0.1

VCELLS_KIND = "vcells"

#: scene_io messages that concern lights or materials: irrelevant to the skeleton's geometry.
_NOT_GEOMETRY = ("Light '", "Material '")


# --- reading ---------------------------------------------------------------------------------

def read_geometry(context, epsilon: float | None = None):
    """(core.Scene, messages): every visible surface in world space, read by
    ``scene_io.read_scene``, WITHOUT the lights (they would enlarge the automatic ε and add
    warnings, but they are not occluders of the skeleton). Raises SceneInputError when there
    is no mesh with faces, core.SceneError for unusable geometry."""
    with object_mode(context):
        data = scene_io.read_scene(context, (), epsilon=epsilon)
    messages = [(level, text) for level, text in data.messages
                if not text.startswith(_NOT_GEOMETRY)]
    scene = data.scene
    if scene.lights:
        lit = scene
        scene = core.Scene.from_polygons(lit.vertices, lit.faces, (), face_object=lit.face_object,
                                         object_names=lit.object_names, epsilon=epsilon)
        if lit.input_face_index is not None and scene.input_face_index is not None:
            scene.input_face_index = lit.input_face_index[scene.input_face_index]
    return scene, messages


def output_path(filepath: str) -> str | None:
    """The absolute .npz path to save to (None for an empty filepath); checked before the
    construction so that a bad path fails at once."""
    if not filepath:
        return None
    path = bpy.path.abspath(filepath)
    if not path.lower().endswith(".npz"):
        path += ".npz"
    path = os.path.abspath(path)
    folder = os.path.dirname(path)
    if os.path.isdir(path):
        raise core.VisibilityError(f"Cannot save the skeleton to '{path}': it is a folder")
    if not os.path.isdir(folder):
        raise core.VisibilityError(f"Cannot save the skeleton to '{path}': the folder "
                                   f"'{folder}' does not exist")
    if not os.access(folder, os.W_OK):
        raise core.VisibilityError(f"Cannot save the skeleton to '{path}': the folder "
                                   f"'{folder}' is not writable")
    return path


def save_skeleton(skeleton, path: str) -> None:
    """Write to a temporary file next to ``path``, then replace it: a failed save leaves
    whatever was at ``path`` as it was."""
    part = path + ".part"
    try:
        skeleton.save(part)
        os.replace(part, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.remove(part)
        raise core.VisibilityError(f"Cannot save the skeleton to '{path}': "
                                   f"{exc.strerror or exc}") from None


# --- the construction ------------------------------------------------------------------------

class SkeletonJob:
    """One skeleton construction: the scene is read at construction (main thread), the
    skeleton is built by ``run`` (here) or ``start`` (a background thread that never touches
    bpy), and ``finish`` saves and publishes it (main thread).

    ``fraction`` is the progress so far; ``cancel()`` makes the construction stop at its next
    progress tick (core.Cancelled); ``error`` holds what the thread raised.
    """

    def __init__(self, context, epsilon: float = 0.0, filepath: str = "", vertex_cells: bool = False):
        self.t0 = time.perf_counter()
        self.vertex_cells = bool(vertex_cells)
        self.scene_name = context.scene.name
        self.path = output_path(filepath)
        self.scene, self.messages = read_geometry(context, epsilon if epsilon > 0 else None)
        self.fraction = 0.0
        self.skeleton: core.VisibilitySkeleton | None = None
        self.error: BaseException | None = None
        self._cancel = threading.Event()
        self._thread: threading.Thread | None = None

    # --- computing -------------------------------------------------------------------------

    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def cancel(self) -> None:
        self._cancel.set()

    def run(self, progress=None) -> None:
        """Build the skeleton here; progress(fraction) is called along the way. Raises
        core.Cancelled after ``cancel()``, core.VisibilityError for bad input."""
        def tick(fraction):
            self.fraction = fraction
            if progress is not None:
                progress(fraction)

        self.skeleton = core.build_skeleton(self.scene, progress=tick, cancel=self.cancelled,
                                            vertex_cells=self.vertex_cells)
        self.fraction = 1.0

    def _thread_main(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            self.error = exc

    def start(self) -> None:
        self._thread = threading.Thread(target=self._thread_main, name="visibility-skeleton",
                                        daemon=True)
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the background thread; True when it has ended."""
        if self._thread is not None:
            self._thread.join(timeout)
        return not self.running

    # --- publishing ------------------------------------------------------------------------

    def finish(self) -> str:
        """Save the skeleton if a path was given, then keep it and write its counts on the
        scene; returns the summary. If anything fails, nothing was changed."""
        if self.error is not None:
            raise self.error
        skeleton = self.skeleton
        scene = bpy.data.scenes.get(self.scene_name)
        if scene is None:
            raise core.VisibilityError(f"Scene '{self.scene_name}' was removed during the "
                                       "skeleton computation; nothing was stored")
        if self.path:
            save_skeleton(skeleton, self.path)
        counts = skeleton.counts()
        seconds = float(skeleton.report.get("seconds", time.perf_counter() - self.t0))
        LAST_SKELETON[self.scene_name] = skeleton
        LAST_SCENE[self.scene_name] = self.scene
        settings = getattr(scene, "visibility", None)
        if settings is not None:
            out = settings.skeleton
            out.e4, out.vee, out.vv = counts["E4"], counts["VEE"], counts["VV"]
            out.degenerate = counts["degenerate"]
            out.face, out.end, out.cross = counts["FACE"], counts["END"], counts["CROSS"]
            out.near, out.block = counts["NEAR"], counts["BLOCK"]
            out.ve, out.eee = counts["VE"], counts["EEE"]
            out.ve_v, out.corner = counts["VE_V"], counts["CORNER"]
            out.polygons = self.scene.n_faces
            out.seconds = seconds
            out.epsilon = skeleton.epsilon
            out.valid = True
        text = (f"Skeleton: {counts['E4']} E4, {counts['VEE']} VEE, {counts['VV']} VV 0-cells "
                f"({counts['degenerate']} degenerate), {counts['VE']} VE and {counts['EEE']} EEE "
                f"1-cells")
        if self.vertex_cells:
            text += f", {counts['VE_V']} VE_V 1-cells of the vertices' V-cells ({counts['CORNER']} CORNER 0-cells)"
        text += f" in {seconds:.3g} s, {self.scene.n_faces} polygons"
        if self.path:
            text += f"; saved to '{self.path}'"
        return text


class VISIBILITY_OT_compute_skeleton(reporting.ModalProgress, bpy.types.Operator):
    """Compute the visibility skeleton of the visible meshes: its 0-cells (E4, VEE, VV) and the
    1-cells (VE, EEE) between them"""

    status_label = "Visibility skeleton"
    bl_idname = "visibility.compute_skeleton"
    bl_label = "Compute Skeleton"
    bl_options = {'REGISTER'}

    filepath: StringProperty(
        name="File", subtype='FILE_PATH', default="", options={'SKIP_SAVE'},
        description="Also save the skeleton to this .npz file (empty: do not save)")
    vertex_cells: BoolProperty(
        name="Vertex Cells", default=False,
        description="Also add the VE cells of every vertex's V-cells that are not grazing VE cells "
                    "(segments ending on the vertex or on the edge, the self-occlusion case) and their "
                    "CORNER 0-cells; builds every vertex's V-cells, so it takes longer")

    @staticmethod
    def _epsilon(context) -> float:
        settings = getattr(context.scene, "visibility", None)
        return settings.epsilon if settings is not None else 0.0

    def _fail(self, exc: BaseException):
        if isinstance(exc, core.Cancelled):
            reporting.report(self, 'WARNING', "Skeleton cancelled; nothing was changed")
        else:
            reporting.report(self, 'ERROR', reporting.failure_text(exc))
        return {'CANCELLED'}

    def _finish(self, job: SkeletonJob):
        reporting.report(self, 'INFO', job.finish())
        return {'FINISHED'}

    def execute(self, context):
        reporting.begin()
        try:
            job = SkeletonJob(context, self._epsilon(context), self.filepath, self.vertex_cells)
            reporting.report_all(self, job.messages)
            self._run_with_progress(context, job)
            return self._finish(job)
        except Exception as exc:  # noqa: BLE001 - every failure becomes a report
            return self._fail(exc)

    # --- modal path (UI): the construction runs in a thread, the timer watches it ---------------

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        reporting.begin()
        try:
            self._job = SkeletonJob(context, self._epsilon(context), self.filepath, self.vertex_cells)
        except Exception as exc:  # noqa: BLE001
            return self._fail(exc)
        reporting.report_all(self, self._job.messages)
        self._job.start()
        self._begin_modal(context, POLL_SECONDS)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        job = self._job
        if event.type in {'ESC', 'RIGHTMOUSE'} and event.value == 'PRESS':
            job.cancel()  # the thread stops at its next progress tick; its result is dropped
            self._stop(context)
            self._job = None
            return self._fail(core.Cancelled())
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        if job.running:
            context.window_manager.progress_update(int(1000 * job.fraction))
            self._status(context, f"{100 * job.fraction:.0f}%")
            return {'RUNNING_MODAL'}
        self._stop(context)
        self._job = None
        try:
            return self._finish(job)
        except Exception as exc:  # noqa: BLE001
            return self._fail(exc)

    def cancel(self, context):
        """Blender ends the modal operator (file loaded, window closed): stop the thread."""
        job = getattr(self, "_job", None)
        if job is not None:
            job.cancel()
            self._job = None
            with contextlib.suppress(Exception):
                self._stop(context)


# --- V-cells of a vertex -----------------------------------------------------------------------

def _world(co32: np.ndarray, M: np.ndarray) -> np.ndarray:
    """World positions of float32 object-space coordinates, computed as scene_io does (so a
    vertex lands exactly on the scene's vertex)."""
    return co32.astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def _evaluated_vertices(ob, depsgraph) -> np.ndarray:
    me = ob.evaluated_get(depsgraph).data
    co = scene_io._foreach(me.vertices, "co", len(me.vertices), 3, np.float32)
    return _world(co.reshape(-1, 3), scene_io._matrix(ob.matrix_world))


def edit_mode_vertex(context):
    """(object name, vertex index) of the active vertex in Edit Mode (or of the only selected
    vertex of the objects in Edit Mode); None outside Edit Mode. Raises SceneInputError when
    no single vertex is chosen."""
    ob = context.edit_object
    if ob is None:
        return None
    if ob.type != 'MESH':
        raise scene_io.SceneInputError(f"Object '{ob.name}' is in Edit Mode but is not a mesh: "
                                       "edit a mesh, or switch to Object Mode to use the vertex "
                                       "nearest to the 3D cursor")
    import bmesh

    bm = bmesh.from_edit_mesh(ob.data)
    bm.verts.index_update()  # the order Blender writes them in when leaving Edit Mode
    active = bm.select_history.active
    if isinstance(active, bmesh.types.BMVert) and not active.hide:
        return ob.name, active.index
    chosen = []
    editing = [o for o in getattr(context, "objects_in_mode", None) or [ob] if o.type == 'MESH']
    for other in editing:
        obm = bm if other == ob else bmesh.from_edit_mesh(other.data)
        if obm is not bm:
            obm.verts.index_update()
        chosen += [(other.name, v.index) for v in obm.verts if v.select and not v.hide]
        if len(chosen) > 1:
            break
    if len(chosen) != 1:
        raise scene_io.SceneInputError(
            "Edit Mode: make one vertex active (click it) or select exactly one vertex "
            f"({'none' if not chosen else 'several'} selected); in Object Mode the vertex "
            "nearest to the 3D cursor is used")
    return chosen[0]


def nearest_vertex(context, depsgraph, point: np.ndarray):
    """(object, vertex index, world position) of the evaluated mesh vertex nearest to
    ``point`` over all visible mesh objects (overlays excluded)."""
    best = None
    for ob in scene_io.visible_meshes(context):
        co = _evaluated_vertices(ob, depsgraph)
        if not len(co):
            continue
        d = np.einsum("ij,ij->i", co - point, co - point)
        i = int(np.argmin(d))
        if best is None or d[i] < best[0]:
            best = (d[i], ob, i, co[i])
    if best is None:
        raise scene_io.SceneInputError("No mesh vertex in the scene: add a visible mesh object")
    return best[1], best[2], best[3]


class VISIBILITY_OT_show_vcells(bpy.types.Operator):
    """Draw the V-cells of a mesh vertex (the active vertex in Edit Mode, else the vertex
    nearest to the 3D cursor): every direction leaving the vertex without entering a solid,
    with the V-cell boundaries on the faces seen. The point is not moved off the surface"""

    bl_idname = "visibility.show_vcells"
    bl_label = "Show V-Cells of Vertex"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        reporting.begin()
        settings = getattr(context.scene, "visibility", None)
        segments = settings.disk_segments if settings is not None else 32
        epsilon = settings.epsilon if settings is not None and settings.epsilon > 0 else None
        cursor = np.array(context.scene.cursor.location, dtype=np.float64)
        notes = []
        try:
            picked = edit_mode_vertex(context)  # read before Edit Mode is left
            with object_mode(context):
                depsgraph = context.evaluated_depsgraph_get()
                if picked is None:
                    ob, index, point = nearest_vertex(context, depsgraph, cursor)
                    n_evaluated = len(ob.evaluated_get(depsgraph).data.vertices)
                    if n_evaluated != len(ob.data.vertices):
                        notes.append(('WARNING', f"Object '{ob.name}': its modifiers change the "
                                                 f"vertex count; vertex {index} is one of the "
                                                 f"{n_evaluated} of the evaluated mesh"))
                else:
                    ob = bpy.data.objects[picked[0]]
                    index = picked[1]
                    co = _evaluated_vertices(ob, depsgraph)
                    if len(co) != len(ob.data.vertices):
                        raise scene_io.SceneInputError(
                            f"Object '{ob.name}': its modifiers change the vertex count "
                            f"({len(ob.data.vertices)} → {len(co)}), so vertex {index} has no "
                            "evaluated position; use Object Mode and the 3D cursor")
                    point = co[index]
                data = scene_io.read_scene(context, (), disk_segments=segments, epsilon=epsilon)
                vp = core.vertex_polyhedron(data.scene, point)
                loops = [np.asarray(p, dtype=np.float64) for p in vp.boundary_polylines()]
                self._draw(context, ob.name, index, point, vp, loops)
        except Exception as exc:  # noqa: BLE001 - every failure becomes a report
            reporting.report(self, 'ERROR', reporting.failure_text(exc))
            return {'CANCELLED'}
        reporting.report_all(self, data.messages + notes)
        reporting.report(self, 'INFO', f"{len(vp.vcells)} V-cells at {ob.name} vertex {index}")
        return {'FINISHED'}

    @staticmethod
    def _draw(context, object_name, index, point, vp, loops):
        collection = overlay_collection(context.scene, create=True)
        remove_overlays(collection, VCELLS_KIND)
        name = f"VCells {object_name}[{index}]"
        mesh = polyline_mesh(name, loops)
        ob = bpy.data.objects.new(name, mesh)
        ob[OVERLAY_TAG] = VCELLS_KIND
        ob["source_object"] = object_name
        ob["vertex_index"] = int(index)
        ob["vcells"] = len(vp.vcells)
        ob["point"] = [float(x) for x in point]
        ob.show_in_front = True
        ob.hide_render = True  # an overlay, not part of the render or of a Cycles bake
        collection.objects.link(ob)
        return ob
