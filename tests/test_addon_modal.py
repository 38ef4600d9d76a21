"""The UI path of the bake: invoke() and the modal timer loop.

bpy from PyPI has no event loop, so the modal handler is driven by hand: the operator's own
``modal`` function is called with TIMER and ESC events on a recording window manager.
"""
from types import SimpleNamespace

from addon_fixtures import *  # noqa: F401,F403
from addon_fixtures import addon, fresh  # noqa: F401


def modal_operator(**options):
    """An object that runs the operator class's own modal code (Blender operators cannot be
    instantiated from Python), with a job prepared as invoke() prepares it."""
    op_bake = pkg().addon.op_bake
    cls = op_bake.VISIBILITY_OT_bake_direct_light
    names = ("modal", "_stop", "_status", "status_label", "_finish", "_fail", "_flush_messages")
    Fake = type("FakeModal", (), {n: getattr(cls, n) for n in names})
    op = Fake()
    op.report = lambda level, message: None
    op._job = op_bake.BakeJob(bpy.context, **options)
    op._timer = object()
    context = SimpleNamespace(window_manager=RecordingWM(), workspace=RecordingWorkspace())
    return op, context


def scene():
    floor = add_grid("Floor", size=2.0, subdivisions=16)  # 1024 corners
    add_grid("Occluder", size=0.4, subdivisions=1, location=(0.1, 0.05, 0.6))
    add_area_light("Area", location=(0, 0, 1.0))
    return floor


TIMER = SimpleNamespace(type='TIMER', value='NOTHING')
ESC = SimpleNamespace(type='ESC', value='PRESS')
MOUSE = SimpleNamespace(type='MOUSEMOVE', value='NOTHING')


def test_modal_bake_runs_in_chunks_with_progress_and_equals_execute(fresh, monkeypatch):
    monkeypatch.setattr(pkg().addon.op_bake, "CHUNK", 300)
    floor = scene()
    bake(attribute_name="Sync")
    op, context = modal_operator(attribute_name="Modal")
    assert op.modal(context, MOUSE) == {'PASS_THROUGH'}  # Blender stays responsive
    results = []
    for _ in range(100):
        results.append(op.modal(context, TIMER))
        if results[-1] != {'RUNNING_MODAL'}:
            break
        assert "Modal" not in floor.data.attributes  # nothing written before the end
    assert results[-1] == {'FINISHED'}
    assert len(results) == 4  # 1028 corners in chunks of 300
    updates = [c[1] for c in context.window_manager.calls if c[0] == "update"]
    assert updates == sorted(updates) and 0 < updates[0] < 1000
    assert context.window_manager.calls[-1] == ("end",)
    assert context.workspace.status[-1] is None
    np.testing.assert_allclose(corner_values(floor, "Modal"), corner_values(floor, "Sync"),
                               rtol=1e-6, atol=1e-7)


def test_escape_cancels_and_changes_nothing(fresh, monkeypatch):
    monkeypatch.setattr(pkg().addon.op_bake, "CHUNK", 300)
    scene()
    before = all_mesh_snapshots()
    op, context = modal_operator()
    assert op.modal(context, TIMER) == {'RUNNING_MODAL'}
    assert op.modal(context, ESC) == {'CANCELLED'}
    assert all_mesh_snapshots() == before
    assert ("end",) in context.window_manager.calls
    assert reports()[-1] == ('WARNING', "Bake cancelled; nothing was changed")


def test_failure_during_modal_bake_is_reported_and_changes_nothing(fresh, monkeypatch):
    scene()
    before = all_mesh_snapshots()
    op, context = modal_operator()
    monkeypatch.setattr(pkg().addon.op_bake.core, "direct_light",
                        lambda *a, **k: (_ for _ in ()).throw(MemoryError("out of memory")))
    assert op.modal(context, TIMER) == {'CANCELLED'}
    assert all_mesh_snapshots() == before
    assert reports()[-1][0] == 'ERROR' and "MemoryError" in reports()[-1][1]


def test_invoke_default_headless_bakes_at_once(fresh):
    """Headless (bpy module, ``blender -b``) there is no event loop: 'INVOKE_DEFAULT' bakes
    synchronously instead of starting a modal operator that would never run."""
    floor = scene()
    assert bpy.ops.visibility.bake_direct_light('INVOKE_DEFAULT', attribute_name="Given",
                                                 domain='POINT') == {'FINISHED'}
    assert floor.data.attributes["Given"].domain == 'POINT'
    assert "Given" in reports()[-1][1]
