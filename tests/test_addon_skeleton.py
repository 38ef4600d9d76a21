"""``visibility.compute_skeleton`` and ``visibility.show_vcells``, headless.

The skeleton's counts are core.build_skeleton's on the scene scene_io reads; they land in
``scene.visibility.skeleton`` and the module cache, and a file when asked. The UI path builds in
a background thread watched by a modal timer: bpy from PyPI has no event loop, so the
operator's own ``modal`` is driven by hand with TIMER and ESC events (as in test_addon_modal),
and the thread is real. V-cells of a vertex are drawn as one tagged overlay object.
"""
import re
import threading
import time
from types import SimpleNamespace

import pytest

from addon_fixtures import *  # noqa: F401,F403
from addon_fixtures import addon, fresh  # noqa: F401

COLLECTION = "Visibility Overlays"
TIMER = SimpleNamespace(type='TIMER', value='NOTHING')
ESC = SimpleNamespace(type='ESC', value='PRESS')
RIGHT = SimpleNamespace(type='RIGHTMOUSE', value='PRESS')
MOUSE = SimpleNamespace(type='MOUSEMOVE', value='NOTHING')

CUBES = (  # (name, size, location, rotation): some rotated, all clear of the floor
    ("Box", 0.5, (0.3, 0.2, 0.6), (0.3, 0.2, 0.5)),
    ("Block", 0.4, (-0.4, -0.3, 0.25), (0.0, 0.0, 0.7)),
    ("Tilted", 0.3, (0.5, -0.5, 0.4), (0.6, 0.0, 0.0)),
    ("Leaning", 0.25, (-0.3, 0.45, 0.5), (0.2, 0.9, 0.1)),
    ("Spinning", 0.2, (0.0, -0.1, 0.9), (1.0, 0.4, 0.0)),
)


def op_skeleton():
    return pkg().addon.op_skeleton


def add_cube(name, size, location, rotation=(0, 0, 0)):
    bpy.ops.mesh.primitive_cube_add(size=size, location=location, rotation=rotation)
    ob = bpy.context.active_object
    ob.name = ob.data.name = name
    return ob


def room(n_cubes=3):
    """A 2x2 floor grid and n rotated cubes (5 cubes give E4 0-cells as well)."""
    floor = add_grid("Floor", size=2.0, subdivisions=2)
    cubes = [add_cube(*spec) for spec in CUBES[:n_cubes]]
    bpy.ops.object.select_all(action='DESELECT')
    return floor, cubes


def counts_on_scene():
    s = bpy.context.scene.visibility.skeleton
    return {"valid": s.valid, "E4": s.e4, "VEE": s.vee, "VV": s.vv,
            "degenerate": s.degenerate, "FACE": s.face, "END": s.end, "CROSS": s.cross,
            "BLOCK": s.block, "NEAR": s.near, "VE": s.ve, "EEE": s.eee, "CORNER": s.corner, "VE_V": s.ve_v,
            "polygons": s.polygons}


def core_skeleton(epsilon=None):
    """core.build_skeleton on scene_io's scene of the current Blender scene."""
    scene = pkg().addon.scene_io.read_scene(bpy.context, (), epsilon=epsilon).scene
    return scene, core().build_skeleton(scene)


def overlay_objects(kind=None):
    collection = bpy.data.collections.get(COLLECTION)
    obs = list(collection.objects) if collection else []
    return [ob for ob in obs if kind is None or ob.get("visibility_overlay") == kind]


# --- compute_skeleton, headless ------------------------------------------------------------

def test_counts_equal_core_build_skeleton_on_scene_io_scene(fresh):
    room(n_cubes=5)
    before = user_state()
    n_objects, n_meshes = len(bpy.data.objects), len(bpy.data.meshes)
    scene, expected = core_skeleton()
    want = expected.counts()
    assert want["E4"] > 0 and want["VEE"] > 0 and want["VV"] > 0  # a scene that has all kinds

    assert bpy.ops.visibility.compute_skeleton() == {'FINISHED'}

    got = counts_on_scene()
    assert got == {"valid": True, **want, "polygons": scene.n_faces}
    assert scene.n_faces == 4 + 5 * 6
    props = bpy.context.scene.visibility.skeleton
    assert props.seconds > 0 and props.epsilon == pytest.approx(scene.epsilon)
    cached = op_skeleton().LAST_SKELETON[bpy.context.scene.name]
    assert cached.counts() == want
    np.testing.assert_array_equal(cached.kind, expected.kind)
    level, text = reports()[-1]
    assert level == 'INFO'
    assert re.fullmatch(
        rf"Skeleton: {want['E4']} E4, {want['VEE']} VEE, {want['VV']} VV 0-cells "
        rf"\({want['degenerate']} degenerate\), {want['VE']} VE and {want['EEE']} EEE 1-cells "
        rf"in [0-9.]+ s, 34 polygons", text), text
    # it changes nothing of the user's
    assert user_state() == before
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == (n_objects, n_meshes)


def test_lights_are_not_geometry_of_the_skeleton(fresh):
    room()
    assert bpy.ops.visibility.compute_skeleton() == {'FINISHED'}
    without = counts_on_scene()
    eps_without = bpy.context.scene.visibility.skeleton.epsilon
    add_area_light("Area", location=(0, 0, 3.0), size=2.0)  # enlarges the scene by far
    bpy.ops.object.light_add(type='POINT', location=(0, 0, 1.5))
    assert bpy.ops.visibility.compute_skeleton() == {'FINISHED'}
    assert counts_on_scene() == without
    assert bpy.context.scene.visibility.skeleton.epsilon == pytest.approx(eps_without)
    assert not any("Light '" in m for _, m in reports())  # no light warnings either
    cached = op_skeleton().LAST_SCENE[bpy.context.scene.name]
    assert cached.lights == []


def test_epsilon_setting_is_used(fresh):
    room()
    bpy.context.scene.visibility.epsilon = 1e-4
    assert bpy.ops.visibility.compute_skeleton() == {'FINISHED'}
    assert op_skeleton().LAST_SKELETON[bpy.context.scene.name].epsilon == pytest.approx(1e-4)
    assert bpy.context.scene.visibility.skeleton.epsilon == pytest.approx(1e-4)
    _, expected = core_skeleton(epsilon=1e-4)
    assert {k: v for k, v in counts_on_scene().items() if k in expected.counts()} == \
        expected.counts()


def test_filepath_saves_a_skeleton_that_loads_back(fresh, tmp_path):
    room()
    path = tmp_path / "room.npz"
    assert bpy.ops.visibility.compute_skeleton(filepath=str(path)) == {'FINISHED'}
    assert path.is_file() and not (tmp_path / "room.npz.part").exists()
    loaded = core().VisibilitySkeleton.load(path)
    cached = op_skeleton().LAST_SKELETON[bpy.context.scene.name]
    assert loaded.counts() == cached.counts()
    assert sum(loaded.counts()[k] for k in ("E4", "VEE", "VV")) > 0
    np.testing.assert_allclose(loaded.segment, cached.segment)
    assert str(path) in reports()[-1][1]
    # without the extension, .npz is added
    assert bpy.ops.visibility.compute_skeleton(filepath=str(tmp_path / "plain")) == {'FINISHED'}
    assert core().VisibilitySkeleton.load(tmp_path / "plain.npz").counts() == cached.counts()


def test_unwritable_filepath_is_an_error_and_changes_nothing(fresh, tmp_path):
    room(n_cubes=2)
    assert bpy.ops.visibility.compute_skeleton() == {'FINISHED'}
    previous = counts_on_scene()
    cached = op_skeleton().LAST_SKELETON[bpy.context.scene.name]
    bpy.data.objects["Block"].location.x += 0.3  # a different scene now
    target = tmp_path / "missing" / "sk.npz"
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.visibility.compute_skeleton(filepath=str(target))
    assert not target.exists() and not target.parent.exists()
    errors = [m for level, m in reports() if level == 'ERROR']
    assert len(errors) == 1 and str(target) in errors[0] and "Traceback" not in errors[0]
    assert counts_on_scene() == previous
    assert op_skeleton().LAST_SKELETON[bpy.context.scene.name] is cached


def test_a_failed_save_keeps_an_existing_file(fresh, tmp_path, monkeypatch):
    room(n_cubes=1)
    path = tmp_path / "keep.npz"
    path.write_bytes(b"old")
    previous = counts_on_scene()

    def broken(self, p):
        open(p, "wb").write(b"partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(core().VisibilitySkeleton, "save", broken)
    with pytest.raises(RuntimeError, match="No space left"):
        bpy.ops.visibility.compute_skeleton(filepath=str(path))
    assert path.read_bytes() == b"old" and not (tmp_path / "keep.npz.part").exists()
    assert counts_on_scene() == previous and not previous["valid"]


def fake_operator():
    """An object that runs the operator class's own code (Blender operators cannot be
    instantiated from Python)."""
    cls = op_skeleton().VISIBILITY_OT_compute_skeleton
    names = ("execute", "modal", "cancel", "_stop", "_status", "status_label", "_begin_modal", "_run_with_progress", "_finish", "_fail", "_epsilon")
    op = type("FakeSkeletonOperator", (), {n: cls.__dict__[n] if n in cls.__dict__ else getattr(cls, n) for n in names})()
    op.report = lambda level, message: None
    op.filepath, op.vertex_cells = "", False
    return op


def test_empty_scene_is_cancelled_with_a_clear_message(fresh):
    add_area_light("Area")
    with pytest.raises(RuntimeError, match="No visible mesh object"):
        bpy.ops.visibility.compute_skeleton()
    assert [level for level, _ in reports()] == ['ERROR']
    assert not bpy.context.scene.visibility.skeleton.valid
    assert bpy.context.scene.name not in op_skeleton().LAST_SKELETON
    reports_before = len(bpy.data.objects)
    assert fake_operator().execute(bpy.context) == {'CANCELLED'}  # the return value itself
    assert len(bpy.data.objects) == reports_before
    assert "No visible mesh object" in reports()[-1][1]


def test_invoke_default_headless_computes_at_once(fresh):
    room(n_cubes=1)
    assert bpy.ops.visibility.compute_skeleton('INVOKE_DEFAULT') == {'FINISHED'}
    assert bpy.context.scene.visibility.skeleton.valid


def test_edit_mode_is_read_and_kept(fresh):
    floor, (box, *_) = room(n_cubes=2)
    bpy.context.view_layer.objects.active = box
    bpy.ops.object.mode_set(mode='EDIT')
    assert bpy.ops.visibility.compute_skeleton() == {'FINISHED'}
    assert box.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')
    assert counts_on_scene()["polygons"] == 4 + 2 * 6


# --- the UI path: background thread + modal timer --------------------------------------------







def modal_operator():
    """The operator's modal code with a job started as invoke() starts it."""
    op = fake_operator()
    op._job = op_skeleton().SkeletonJob(bpy.context)
    op._job.start()
    op._timer = object()
    context = SimpleNamespace(window_manager=RecordingWM(), workspace=RecordingWorkspace())
    return op, context


def drive(op, context, limit=30.0):
    """TIMER events until the operator leaves its modal loop."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < limit:
        result = op.modal(context, TIMER)
        if result != {'RUNNING_MODAL'}:
            return result
        time.sleep(0.01)
    raise AssertionError("the modal skeleton did not finish")


class Gate:
    """Replaces core.build_skeleton: runs the real one, but its first progress tick waits
    until the test opens the gate, so that events arrive during the build."""

    def __init__(self, real):
        self.real, self.entered, self.open = real, threading.Event(), threading.Event()

    def __call__(self, scene, **kw):
        progress = kw["progress"]

        def tick(f):
            progress(f)
            self.entered.set()
            assert self.open.wait(10)

        return self.real(scene, **{**kw, "progress": tick})


def test_modal_builds_in_a_thread_with_progress_and_equals_execute(fresh, monkeypatch):
    room(n_cubes=3)
    assert bpy.ops.visibility.compute_skeleton() == {'FINISHED'}
    sync = counts_on_scene()
    bpy.context.scene.visibility.skeleton.valid = False
    gate = Gate(core().build_skeleton)
    monkeypatch.setattr(op_skeleton().core, "build_skeleton", gate)
    op, context = modal_operator()
    assert gate.entered.wait(10)
    main = threading.current_thread()
    assert op._job._thread is not main and op._job.running  # it builds in its own thread
    assert op.modal(context, MOUSE) == {'PASS_THROUGH'}  # Blender stays responsive
    assert op.modal(context, TIMER) == {'RUNNING_MODAL'}
    assert not bpy.context.scene.visibility.skeleton.valid  # nothing written before the end
    gate.open.set()
    assert drive(op, context) == {'FINISHED'}
    assert counts_on_scene() == {**sync, "valid": True}
    updates = [c[1] for c in context.window_manager.calls if c[0] == "update"]
    assert updates and updates == sorted(updates) and 0 <= updates[0] < 1000
    assert context.window_manager.calls[-1] == ("end",)
    assert context.workspace.status[-1] is None
    assert any(s and "%" in s and "Esc" in s for s in context.workspace.status)
    assert reports()[-1][1].startswith("Skeleton: ")


@pytest.mark.parametrize("event", [ESC, RIGHT], ids=["esc", "right-click"])
def test_cancel_during_the_build_returns_cancelled_and_keeps_previous_counts(
        fresh, monkeypatch, event):
    room(n_cubes=2)
    assert bpy.ops.visibility.compute_skeleton() == {'FINISHED'}
    previous = counts_on_scene()
    cached = op_skeleton().LAST_SKELETON[bpy.context.scene.name]
    bpy.data.objects["Block"].location.x += 0.3  # a result would differ now
    gate = Gate(core().build_skeleton)
    monkeypatch.setattr(op_skeleton().core, "build_skeleton", gate)
    op, context = modal_operator()
    job = op._job
    assert gate.entered.wait(10)  # the thread is inside core.build_skeleton
    assert op.modal(context, event) == {'CANCELLED'}
    assert ("end",) in context.window_manager.calls
    assert context.workspace.status[-1] is None
    assert reports()[-1] == ('WARNING', "Skeleton cancelled; nothing was changed")
    gate.open.set()
    assert job.wait(10)
    # core stopped at its next tick through the job's cancel callback
    assert isinstance(job.error, core().Cancelled) and job.skeleton is None
    assert counts_on_scene() == previous
    assert op_skeleton().LAST_SKELETON[bpy.context.scene.name] is cached


def test_the_cancel_callback_stops_core(fresh):
    room(n_cubes=1)
    job = op_skeleton().SkeletonJob(bpy.context)
    job.cancel()
    with pytest.raises(core().Cancelled):
        job.run()
    assert job.skeleton is None


def test_failure_in_the_thread_is_reported_and_changes_nothing(fresh, monkeypatch):
    room(n_cubes=1)
    monkeypatch.setattr(op_skeleton().core, "build_skeleton",
                        lambda *a, **k: (_ for _ in ()).throw(MemoryError("out of memory")))
    op, context = modal_operator()
    assert drive(op, context) == {'CANCELLED'}
    assert reports()[-1][0] == 'ERROR' and "MemoryError" in reports()[-1][1]
    assert not bpy.context.scene.visibility.skeleton.valid
    assert context.window_manager.calls[-1] == ("end",)


# --- show_vcells ---------------------------------------------------------------------------

def vertex_world(ob, i):
    return world_vertices(ob)[i]


def lowest_corner(ob):
    co = world_vertices(ob)
    return int(np.argmin(co[:, 2] * 10 + co[:, 0])), co


def test_show_vcells_at_the_vertex_nearest_to_the_cursor(fresh):
    floor, (box, *_) = room(n_cubes=2)
    add_area_light("Area", location=(0, 0, 1.8))
    i, co = lowest_corner(box)
    bpy.context.scene.cursor.location = co[i] + np.array([0.02, -0.01, -0.03])
    before = user_state()
    assert bpy.ops.visibility.show_vcells() == {'FINISHED'}
    (ob,) = overlay_objects()
    assert ob["visibility_overlay"] == "vcells" and ob.type == 'MESH'
    assert ob.name == f"VCells Box[{i}]"
    assert ob["source_object"] == "Box" and ob["vertex_index"] == i
    np.testing.assert_allclose(ob["point"], co[i], atol=1e-6)
    # the same V_P as core's at that vertex, on scene_io's scene
    scene = pkg().addon.scene_io.read_scene(bpy.context, ()).scene
    vp = core().vertex_polyhedron(scene, np.array(ob["point"]))
    assert ob["vcells"] == len(vp.vcells) > 0
    assert len(ob.data.edges) > 0 and len(ob.data.polygons) == 0
    drawn = np.empty(len(ob.data.vertices) * 3, np.float32)
    ob.data.vertices.foreach_get("co", drawn)
    expected = np.concatenate([np.asarray(l, float).reshape(-1, 3)
                               for l in vp.boundary_polylines()])
    d = np.linalg.norm(drawn.reshape(-1, 3)[:, None] - expected[None], axis=2).min(axis=1)
    assert d.max() < 1e-5
    assert ob.hide_render and ob.show_in_front
    assert user_state() == before
    assert reports()[-1] == ('INFO', f"{len(vp.vcells)} V-cells at Box vertex {i}")


def test_rerun_replaces_only_the_vcells_overlay_and_clear_removes_it(fresh):
    floor, (box, block) = room(n_cubes=2)
    add_area_light("Area", location=(0, 0, 1.8))
    before = user_state()
    bpy.context.scene.cursor.location = (-0.2, -0.1, 0.3)
    bpy.ops.visibility.show_visibility()
    i, co = lowest_corner(box)
    bpy.context.scene.cursor.location = co[i]
    bpy.ops.visibility.show_vcells()
    n_meshes = len(bpy.data.meshes)
    first = overlay_objects("vcells")[0].name
    j, co = lowest_corner(block)
    bpy.context.scene.cursor.location = co[j]
    assert bpy.ops.visibility.show_vcells() == {'FINISHED'}
    (ob,) = overlay_objects("vcells")
    assert ob.name == f"VCells Block[{j}]" != first
    assert first not in bpy.data.objects and first not in bpy.data.meshes
    assert len(bpy.data.meshes) == n_meshes
    assert [o.name for o in overlay_objects("visibility_polyhedron")] == ["VisibilityPolyhedron"]
    assert bpy.ops.visibility.clear_overlays() == {'FINISHED'}
    assert overlay_objects() == [] and COLLECTION not in bpy.data.collections
    assert user_state() == before


def test_overlay_is_not_part_of_the_scene_it_is_read_from(fresh):
    floor, (box,) = room(n_cubes=1)
    bpy.context.scene.cursor.location = vertex_world(box, 0)
    bpy.ops.visibility.show_vcells()
    first = overlay_objects("vcells")[0]["vcells"]
    bpy.ops.visibility.show_vcells()
    assert overlay_objects("vcells")[0]["vcells"] == first
    assert bpy.ops.visibility.compute_skeleton() == {'FINISHED'}
    assert counts_on_scene()["polygons"] == 4 + 6


def enter_edit_mode(ob):
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    bpy.ops.object.mode_set(mode='EDIT')
    import bmesh
    bm = bmesh.from_edit_mesh(ob.data)
    bm.verts.ensure_lookup_table()
    for v in bm.verts:
        v.select = False
    bm.select_history.clear()
    return bm


def test_edit_mode_active_vertex_is_used_and_edit_mode_kept(fresh):
    import bmesh
    floor, (box, block) = room(n_cubes=2)
    i, co = lowest_corner(box)
    far = int(np.argmax(np.linalg.norm(co - co[i], axis=1)))
    bpy.context.scene.cursor.location = co[i]  # nearest would be vertex i: edit mode wins
    bm = enter_edit_mode(box)
    bm.verts[far].select = True
    bm.select_history.add(bm.verts[far])
    bmesh.update_edit_mesh(box.data)
    assert bpy.ops.visibility.show_vcells() == {'FINISHED'}
    assert box.mode == 'EDIT' and bpy.context.mode == 'EDIT_MESH'
    (ob,) = overlay_objects("vcells")
    assert ob["source_object"] == "Box" and ob["vertex_index"] == far != i
    np.testing.assert_allclose(ob["point"], co[far], atol=1e-6)
    assert reports()[-1][1].endswith(f"V-cells at Box vertex {far}")
    bpy.ops.object.mode_set(mode='OBJECT')


def test_edit_mode_only_selected_vertex_and_the_edited_position(fresh):
    import bmesh
    floor, (box,) = room(n_cubes=1)
    bm = enter_edit_mode(box)
    bm.verts[3].select = True  # selected, not active
    bm.verts[3].co.z += 0.05   # an edit not yet written to the mesh
    bmesh.update_edit_mesh(box.data)
    assert bpy.ops.visibility.show_vcells() == {'FINISHED'}
    (ob,) = overlay_objects("vcells")
    assert ob["vertex_index"] == 3
    assert box.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')
    np.testing.assert_allclose(ob["point"], vertex_world(box, 3), atol=1e-6)


def test_edit_mode_without_a_single_vertex_is_a_clear_error(fresh):
    floor, (box,) = room(n_cubes=1)
    bm = enter_edit_mode(box)
    for k in (1, 2):
        bm.verts[k].select = True
    with pytest.raises(RuntimeError, match="exactly one vertex"):
        bpy.ops.visibility.show_vcells()
    assert box.mode == 'EDIT' and overlay_objects() == []
    bpy.ops.object.mode_set(mode='OBJECT')


def test_show_vcells_without_mesh_vertex_is_a_clear_error(fresh):
    add_area_light("Area")
    empty = bpy.data.objects.new("Empty", bpy.data.meshes.new("Empty"))
    bpy.context.scene.collection.objects.link(empty)
    with pytest.raises(RuntimeError, match="No mesh vertex"):
        bpy.ops.visibility.show_vcells()
    assert COLLECTION not in bpy.data.collections


# --- panel ---------------------------------------------------------------------------------

def draw_skeleton_panel():
    log = []
    panel = bpy.types.VIEW3D_PT_visibility_skeleton
    assert panel.bl_parent_id == "VIEW3D_PT_visibility" and panel.bl_category == "Visibility"
    panel.draw(SimpleNamespace(layout=FakeLayout(log)), bpy.context)
    return log


def test_panel_shows_the_buttons_and_the_counts(fresh):
    log = draw_skeleton_panel()
    assert [e[1] for e in log if e[0] == "operator"] == ["visibility.compute_skeleton",
                                                         "visibility.show_vcells"]
    assert ("label", "Not computed yet") in log
    room(n_cubes=5)
    bpy.ops.visibility.compute_skeleton()
    c = counts_on_scene()
    labels = [e[1] for e in draw_skeleton_panel() if e[0] == "label"]
    assert f"0-cells: {c['E4']} E4, {c['VEE']} VEE, {c['VV']} VV" in labels
    assert (f"Degenerate: {c['degenerate']}; boundary: {c['FACE'] + c['END'] + c['CROSS']}; "
            f"blocker cuts: {c['BLOCK']}") in labels
    assert f"1-cells: {c['VE']} VE, {c['EEE']} EEE" in labels
    assert any(t.startswith(f"{c['polygons']} polygons, ") and t.endswith(" s") for t in labels)


def test_vertex_cells_option_adds_the_vertices_ve_cells(fresh):
    """With Vertex Cells on (the panel's checkbox, passed to the button), compute_skeleton adds
    the VE_V 1-cells and CORNER 0-cells of every vertex, as core's build with vertex_cells."""
    floor, (box,) = room(n_cubes=1)
    settings = bpy.context.scene.visibility
    log = draw_skeleton_panel()
    assert ("prop", "vertex_cells") in log
    button = next(e[2] for e in log if e[0] == "operator" and e[1] == "visibility.compute_skeleton")
    assert button.vertex_cells is False
    settings.vertex_cells = True
    button = next(e[2] for e in draw_skeleton_panel() if e[0] == "operator" and e[1] == "visibility.compute_skeleton")
    assert button.vertex_cells is True
    assert bpy.ops.visibility.compute_skeleton(vertex_cells=True) == {'FINISHED'}
    scene = pkg().addon.scene_io.read_scene(bpy.context, (), epsilon=None).scene
    want = core().build_skeleton(scene, vertex_cells=True).counts()
    props = bpy.context.scene.visibility.skeleton
    assert want["VE_V"] > 0 and (props.ve_v, props.corner, props.ve) == (want["VE_V"], want["CORNER"], want["VE"])
    assert op_skeleton().LAST_SKELETON[bpy.context.scene.name].counts() == want
    assert f"{want['VE_V']} VE_V 1-cells" in reports()[-1][1]
    labels = [e[1] for e in draw_skeleton_panel() if e[0] == "label"]
    assert f"1-cells: {want['VE']} VE, {want['EEE']} EEE, {want['VE_V']} VE_V ({want['CORNER']} corners)" in labels


def test_loading_a_file_forgets_the_cached_skeletons(fresh):
    room(n_cubes=1)
    bpy.ops.visibility.compute_skeleton()
    assert bpy.context.scene.name in op_skeleton().LAST_SKELETON
    bpy.ops.wm.read_factory_settings(use_empty=True)  # a new file with a scene of that name
    assert bpy.context.scene.name not in op_skeleton().LAST_SKELETON
    assert not bpy.context.scene.visibility.skeleton.valid
