"""The bake operator writes exactly what core.direct_light computes, where it was asked to,
and nothing else."""
import math

from addon_fixtures import *  # noqa: F401,F403 - fixtures and helpers
from addon_fixtures import addon, fresh  # noqa: F401 - explicit for readers


def floor_and_occluder():
    """A 4x4-quad floor under a square light, a small tilted-free quad occluder in between
    (off centre, so nothing is symmetric)."""
    floor = add_grid("Floor", size=2.0, subdivisions=4)
    occluder = add_grid("Occluder", size=0.4, subdivisions=1, location=(0.1, 0.05, 0.6))
    light = add_area_light("Area", location=(0, 0, 1.0), size=1.0, energy=100.0)
    return floor, occluder, light


def expected_corners(obs, light, receiver, normal=(0, 0, 1), **kw):
    """core.direct_light at the corners of ``receiver`` (flat: one normal), scene built
    directly from the objects."""
    scene = scene_for_core(obs, [light], **kw)
    cv = np.array([l.vertex_index for l in receiver.data.loops])
    points = world_vertices(receiver)[cv]
    normals = np.broadcast_to(np.asarray(normal, float), points.shape)
    return core().direct_light(scene, points, normals, rgb=True)


def assert_close(values, expected):
    scale = max(float(np.abs(expected).max()), 1e-12)
    np.testing.assert_allclose(values, expected, rtol=1e-5, atol=1e-6 * scale)


def test_bake_writes_float_color_corner_equal_to_core(fresh):
    floor, occluder, light = floor_and_occluder()
    assert bake() == {'FINISHED'}

    for ob in (floor, occluder):
        attr = ob.data.attributes["ExactDirect"]
        assert (attr.data_type, attr.domain) == ('FLOAT_COLOR', 'CORNER')
        colors = ob.data.color_attributes
        assert colors.active_color_name == "ExactDirect"
        assert colors.render_color_index == colors.find("ExactDirect")
        values = corner_values(ob)
        assert np.all(np.isfinite(values)) and np.all(values[:, 3] == 1.0)
        expected = expected_corners([floor, occluder], light, ob)
        assert_close(values[:, :3], expected)
        lit = expected.max(axis=1) > 1e-6
        assert np.all(values[lit, :3] > 0)
    # the occluder's top sees the whole light; most of the floor is lit too
    assert np.all(corner_values(occluder)[:, :3] > 0)
    assert np.mean(corner_values(floor)[:, 0] > 0) > 0.8
    level, summary = reports()[-1]
    assert level == 'INFO'
    assert "2 objects" in summary and "68 corners" in summary and "1 lights" in summary


def test_point_domain_is_the_mean_of_each_vertex_corners(fresh):
    floor, occluder, light = floor_and_occluder()
    bake(attribute_name="C", domain='CORNER')
    bake(attribute_name="P", domain='POINT')
    attr = floor.data.attributes["P"]
    assert (attr.data_type, attr.domain) == ('FLOAT_COLOR', 'POINT')
    corners = corner_values(floor, "C")[:, :3].astype(np.float64)
    cv = np.array([l.vertex_index for l in floor.data.loops])
    mean = np.array([corners[cv == v].mean(axis=0) for v in range(len(floor.data.vertices))])
    assert_close(corner_values(floor, "P")[:, :3], mean)


def test_include_albedo_multiplies_by_base_color(fresh):
    floor, occluder, light = floor_and_occluder()
    add_material(floor, (0.2, 0.5, 0.8))
    bake(attribute_name="Plain")
    bake(attribute_name="Albedo", include_albedo=True)
    plain, albedo = corner_values(floor, "Plain")[:, :3], corner_values(floor, "Albedo")[:, :3]
    assert_close(albedo, plain * np.array([0.2, 0.5, 0.8], np.float32))
    # no material: Cycles' default surface, a diffuse BSDF of 0.8
    assert_close(corner_values(occluder, "Albedo")[:, :3], corner_values(occluder, "Plain")[:, :3] * 0.8)


def test_selected_only_bakes_selected_but_all_meshes_occlude(fresh):
    floor, occluder, light = floor_and_occluder()
    bake(attribute_name="All")
    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)
    floor.select_set(True)
    bake(attribute_name="Sel", selected_only=True)
    assert "Sel" not in occluder.data.attributes
    assert_close(corner_values(floor, "Sel"), corner_values(floor, "All"))
    assert "1 objects" in reports()[-1][1]


def test_rerun_replaces_the_attribute(fresh):
    floor, occluder, light = floor_and_occluder()
    bake()
    first = corner_values(floor).copy()
    n_colors = len(floor.data.color_attributes)
    light.data.energy = 200.0
    bake()
    assert len(floor.data.color_attributes) == n_colors
    assert [a.name for a in floor.data.attributes].count("ExactDirect") == 1
    assert_close(corner_values(floor)[:, :3], 2 * first[:, :3])


def test_attribute_of_another_type_or_domain_is_replaced_and_reported(fresh):
    floor, occluder, light = floor_and_occluder()
    floor.data.color_attributes.new("ExactDirect", 'BYTE_COLOR', 'POINT')
    occluder.data.attributes.new("ExactDirect", 'FLOAT', 'FACE')
    bake()
    for ob in (floor, occluder):
        attr = ob.data.attributes["ExactDirect"]
        assert (attr.data_type, attr.domain) == ('FLOAT_COLOR', 'CORNER')
    notes = [m for level, m in reports() if "replaced" in m]
    assert any("'Floor'" in m and "BYTE_COLOR" in m for m in notes)
    assert any("'Occluder'" in m and "FLOAT" in m for m in notes)


def test_other_attributes_are_unchanged_byte_for_byte(fresh):
    floor, occluder, light = floor_and_occluder()
    rng = np.random.default_rng(1)
    paint = floor.data.color_attributes.new("Paint", 'BYTE_COLOR', 'CORNER')
    paint.data.foreach_set("color", rng.random(len(paint.data) * 4).astype(np.float32))
    other = floor.data.color_attributes.new("Other", 'FLOAT_COLOR', 'POINT')
    other.data.foreach_set("color", rng.random(len(other.data) * 4).astype(np.float32) * 5)
    weight = occluder.data.attributes.new("weight", 'FLOAT', 'POINT')
    weight.data.foreach_set("value", rng.random(len(weight.data)).astype(np.float32))
    assert "UVMap" in floor.data.uv_layers
    before = all_mesh_snapshots(skip={"ExactDirect"})
    bake()
    bake(domain='POINT', attribute_name="ExactDirect")  # replaced, still nothing else touched
    assert all_mesh_snapshots(skip={"ExactDirect"}) == before


def test_world_transform_of_normals_and_positions(fresh):
    """A tilted, non-uniformly scaled receiver: corner normals are transformed by the inverse
    transpose of the object matrix, positions by the matrix."""
    floor = add_grid("Tilted", size=2.0, subdivisions=3, rotation=(math.radians(25), 0, 0))
    floor.scale = (1.5, 0.7, 1.0)
    light = add_area_light("Area", location=(0, 0, 1.5), size=1.0, energy=50.0)
    bpy.context.view_layer.update()
    bake()
    M3 = np.array(floor.matrix_world)[:3, :3]
    normal = np.linalg.inv(M3).T @ [0, 0, 1]
    normal /= np.linalg.norm(normal)
    expected = expected_corners([floor], light, floor, normal=normal)
    assert_close(corner_values(floor)[:, :3], expected)
    assert np.all(expected > 0)


def test_mirrored_receiver_keeps_its_normals(fresh):
    floor, occluder, light = floor_and_occluder()
    floor.scale = (-1.0, 1.0, 1.0)
    bpy.context.view_layer.update()
    bake()
    expected = expected_corners([floor, occluder], light, floor)
    assert_close(corner_values(floor)[:, :3], expected)
    assert np.mean(corner_values(floor)[:, 0] > 0) > 0.8


def test_topology_changing_modifier_skips_that_object_with_its_name(fresh):
    floor, occluder, light = floor_and_occluder()
    floor.modifiers.new("Subdivision", 'SUBSURF')
    assert bake() == {'FINISHED'}
    assert "ExactDirect" not in floor.data.attributes
    assert "ExactDirect" in occluder.data.attributes
    assert any(level == 'WARNING' and "'Floor'" in m and "apply them first" in m
               for level, m in reports())


def test_modifier_keeping_topology_bakes_the_evaluated_mesh(fresh):
    floor, occluder, light = floor_and_occluder()
    lift = floor.modifiers.new("Lift", 'DISPLACE')  # moves every vertex up by 0.1
    lift.strength, lift.mid_level = 0.1, 0.0
    bake()
    lifted = add_grid("Lifted", size=2.0, subdivisions=4, location=(0, 0, 0.1))
    bpy.context.view_layer.update()
    expected = expected_corners([lifted, occluder], light, lifted)
    assert_close(corner_values(floor)[:, :3], expected)


def test_curve_and_text_objects_cast_shadows(fresh):
    floor = add_grid("Floor", size=2.0, subdivisions=4)
    light = add_area_light("Area", location=(0, 0, 1.0), size=1.0, energy=100.0)
    bake(attribute_name="Open")
    bpy.ops.object.text_add(location=(-0.3, -0.2, 0.5))
    bpy.context.active_object.data.body = "W"
    bake(attribute_name="Text")
    assert corner_values(floor, "Text")[:, 0].sum() < corner_values(floor, "Open")[:, 0].sum()


def test_chunked_bake_equals_batched_and_writes_nothing_until_the_end(fresh):
    """The modal path computes chunks on a timer; dropping the job (Esc) leaves the data as it
    was."""
    floor, occluder, light = floor_and_occluder()
    op_bake = pkg().addon.op_bake
    before = all_mesh_snapshots()
    chunked = op_bake.BakeJob(bpy.context)
    while not chunked.step(7):
        pass
    batched = op_bake.BakeJob(bpy.context)
    batched.run()
    assert_close(chunked.result, batched.result)
    assert all_mesh_snapshots() == before  # cancelled: nothing written
    chunked.write()
    assert "ExactDirect" in floor.data.attributes


def test_collection_instances_cast_shadows(fresh):
    floor, occluder, light = floor_and_occluder()
    bake(attribute_name="Direct")
    props = bpy.data.collections.new("Props")
    bpy.context.scene.collection.objects.unlink(occluder)
    props.objects.link(occluder)
    empty = bpy.data.objects.new("PropsInstance", None)
    empty.instance_type, empty.instance_collection = 'COLLECTION', props
    bpy.context.scene.collection.objects.link(empty)
    bake(attribute_name="Instanced")
    assert_close(corner_values(floor, "Instanced"), corner_values(floor, "Direct"))
    assert "Instanced" not in occluder.data.attributes  # instances receive nothing
