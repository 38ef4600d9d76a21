"""``visibility.bake_direct_light``: exact direct light (E/π, Cycles DIFFUSE/DIRECT units) of
every corner of the receiving meshes, stored in a FLOAT_COLOR attribute.

Headless (``execute``) it runs at once. From the UI (``invoke``) it runs as a modal operator
that computes chunks of corners on a timer, shows progress and stops on Esc; attributes are
written only when every corner is done, so a cancelled or failed bake changes nothing.
"""
from __future__ import annotations

import time

import bpy
import numpy as np

from .. import core
from . import color_attribute, reporting, scene_io
from .settings import BAKE_OPTION_NAMES, bake_properties

#: Corners per timer tick of the modal bake (about a tenth of a second of work).
CHUNK = 2000


class BakeJob:
    """One bake: the scene and the receiving corners are read at construction, the light is
    computed by ``run`` (all at once) or ``step`` (one chunk), and ``write`` stores it.

    Raises scene_io.SceneInputError / core.VisibilityError with a message for the user.
    """

    def __init__(self, context, attribute_name="ExactDirect", domain='CORNER',
                 include_albedo=False, selected_only=False, disk_segments=32, epsilon=0.0):
        self.t0 = time.perf_counter()
        self.attribute_name, self.domain = attribute_name, domain
        self.include_albedo = include_albedo
        self.messages: list[tuple[str, str]] = []
        receivers = self._receivers(context, selected_only)
        self.data = scene_io.read_scene(context, receivers, disk_segments=disk_segments,
                                        epsilon=epsilon if epsilon > 0 else None)
        self.messages += self.data.messages
        if not self.data.light_names:
            skipped = [m for level, m in self.data.messages if m.startswith("Light '")]
            if skipped:
                raise scene_io.SceneInputError("No supported area light: " + "; ".join(skipped))
            raise scene_io.SceneInputError(
                "No area light in the scene: add a visible Area light "
                "(Square, Rectangle, Disk or Ellipse)")
        if not self.data.receivers:
            raise scene_io.SceneInputError(
                "Nothing to bake: " + "; ".join(m for _, m in self.messages if "Object '" in m))
        self.result = np.zeros((len(self.data.corner_positions), 3))
        self.done = 0

    def _receivers(self, context, selected_only: bool) -> list:
        meshes = scene_io.visible_meshes(context)
        if not meshes:
            raise scene_io.SceneInputError("No visible mesh object in the scene")
        if selected_only:
            meshes = [ob for ob in meshes if ob.select_get()]
            if not meshes:
                raise scene_io.SceneInputError(
                    "Selected Only is on, but no visible mesh object is selected")
        editing = [ob.name for ob in meshes if ob.mode == 'EDIT']
        if editing:
            raise scene_io.SceneInputError(
                f"Object '{editing[0]}' is in Edit Mode: switch to Object Mode first")
        chosen, by_mesh = [], {}
        for ob in meshes:
            if ob.data.library is not None or not ob.data.is_editable:
                self.messages.append(('WARNING', f"Object '{ob.name}': its mesh is linked from a "
                                                 "library and cannot be changed; skipped"))
                continue
            problem = color_attribute.name_problem(ob.data, self.attribute_name)
            if problem:
                raise scene_io.SceneInputError(problem)
            if ob.data.name in by_mesh:
                self.messages.append(('WARNING', f"Object '{ob.name}' shares mesh "
                                                 f"'{ob.data.name}' with '{by_mesh[ob.data.name]}'"
                                                 "; baked from the latter only"))
                continue
            by_mesh[ob.data.name] = ob.name
            chosen.append(ob)
        if not chosen:
            raise scene_io.SceneInputError("No mesh object that can be baked: "
                                           + "; ".join(m for _, m in self.messages))
        return chosen

    # --- computing ------------------------------------------------------------------------

    @property
    def n_corners(self) -> int:
        return len(self.result)

    @property
    def fraction(self) -> float:
        return self.done / self.n_corners if self.n_corners else 1.0

    @property
    def finished(self) -> bool:
        return self.done >= self.n_corners

    def step(self, count: int = CHUNK) -> bool:
        """Compute the next ``count`` corners; True when all are done."""
        a, b = self.done, min(self.done + count, self.n_corners)
        if b > a:
            self.result[a:b] = core.direct_light(
                self.data.scene, self.data.corner_positions[a:b], self.data.corner_normals[a:b],
                rgb=True)
        self.done = b
        return self.finished

    def run(self, progress=None) -> None:
        """Compute every corner in one batched call; progress(fraction) -> bool as in core."""
        if self.n_corners:
            self.result[:] = core.direct_light(
                self.data.scene, self.data.corner_positions, self.data.corner_normals,
                rgb=True, progress=progress)
        self.done = self.n_corners

    # --- writing ------------------------------------------------------------------------------

    def write(self) -> str:
        """Write every receiver's attribute; returns the summary. Nothing is written if a
        value is not finite (the error names the object)."""
        values = self.result * self.data.corner_albedo if self.include_albedo else self.result
        for r in self.data.receivers:
            bad = ~np.isfinite(values[r.start:r.stop]).all(axis=1)
            if bad.any():
                raise core.SceneError(f"Object '{r.object_name}': the direct light is not finite "
                                      f"at {int(bad.sum())} of its {r.n_corners} corners; "
                                      "nothing was written")
        written, corners = 0, 0
        for r in self.data.receivers:
            ob = bpy.data.objects.get(r.object_name)
            mesh = ob.data if ob is not None and ob.type == 'MESH' else None
            if (mesh is None or mesh.name != r.mesh_name or len(mesh.loops) != r.n_corners
                    or ob.mode == 'EDIT'):
                self.messages.append(('WARNING', f"Object '{r.object_name}' changed during the "
                                                 "bake; skipped"))
                continue
            rgb = values[r.start:r.stop]
            if self.domain == 'POINT':
                rgb = color_attribute.point_mean(r.corner_vert, r.n_vertices, rgb)
            note = color_attribute.write(mesh, self.attribute_name, self.domain, rgb)
            if note:
                self.messages.append(('WARNING', note))
            written += 1
            corners += r.n_corners
        seconds = time.perf_counter() - self.t0
        return (f"Baked exact direct light into '{self.attribute_name}' ({self.domain}): "
                f"{written} objects, {corners} corners, {len(self.data.light_names)} lights, "
                f"{seconds:.2f} s")


@bake_properties
class VISIBILITY_OT_bake_direct_light(reporting.ModalProgress, bpy.types.Operator):
    """Bake exact, noise-free direct light from the area lights into a color attribute"""

    status_label = "Visibility bake"
    bl_idname = "visibility.bake_direct_light"
    bl_label = "Bake Exact Direct Light"
    bl_options = {'REGISTER', 'UNDO'}

    def _options(self) -> dict:
        return {name: getattr(self, name) for name in BAKE_OPTION_NAMES}

    def _fail(self, exc: BaseException):
        reporting.report(self, 'ERROR', reporting.failure_text(exc))
        return {'CANCELLED'}

    def _flush_messages(self, job: BakeJob) -> None:
        reporting.report_all(self, job.messages)
        job.messages.clear()

    def _finish(self, job: BakeJob):
        summary = job.write()
        self._flush_messages(job)
        reporting.report(self, 'INFO', summary)
        return {'FINISHED'}

    def execute(self, context):
        reporting.begin()
        try:
            job = BakeJob(context, **self._options())
            self._flush_messages(job)
            self._run_with_progress(context, job)
            return self._finish(job)
        except Exception as exc:  # noqa: BLE001 - every failure becomes a report
            return self._fail(exc)

    # --- modal path (UI) ------------------------------------------------------------------

    def invoke(self, context, event):
        settings = getattr(context.scene, "visibility", None)
        if settings is not None:  # options not given by the caller come from the panel
            for name in BAKE_OPTION_NAMES:
                if not self.properties.is_property_set(name, ghost=False):
                    setattr(self, name, getattr(settings, name))
        if bpy.app.background or context.window is None:
            return self.execute(context)
        reporting.begin()
        try:
            self._job = BakeJob(context, **self._options())
            self._flush_messages(self._job)
        except Exception as exc:  # noqa: BLE001
            return self._fail(exc)
        self._begin_modal(context, 0.01)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type == 'ESC' and event.value == 'PRESS':
            self._stop(context)
            self._job = None
            reporting.report(self, 'WARNING', "Bake cancelled; nothing was changed")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        job = self._job
        try:
            if not job.step(CHUNK):
                context.window_manager.progress_update(int(1000 * job.fraction))
                self._status(context, f"{job.done} of {job.n_corners} corners")
                return {'RUNNING_MODAL'}
            self._stop(context)
            self._job = None
            return self._finish(job)
        except Exception as exc:  # noqa: BLE001
            self._stop(context)
            self._job = None
            return self._fail(exc)
