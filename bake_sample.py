#!/usr/bin/env python3
"""Main job: bake exact direct light into the sample Cornell box and render the result.

    python bake_sample.py                      # sample_blends/cornell_box.blend -> sample_blends/out/
    python bake_sample.py --blend my.blend --out /tmp/out

Loads the add-on from this source tree (as package ``visibility_skeleton``, no install needed),
opens the .blend, runs ``bpy.ops.visibility.bake_direct_light(domain='CORNER',
include_albedo=True)``, and writes

* ``<out>/<name>_baked.blend``: the scene with the FLOAT_COLOR corner attribute "ExactDirect"
  on every mesh (the user's materials untouched);
* ``<out>/<name>_baked.png``: a Cycles render of the BAKED COLOURS, not a lighting render: each
  mesh shows its attribute through an Emission shader of strength 1, world black, 'Standard'
  view transform (no AgX/Filmic tone mapping), so a pixel is the baked value (sRGB-encoded).

Prints a short summary: objects, corners, lights, bake seconds, output paths.
Needs only ``pip install -r requirements.txt`` (bpy, numpy, trimesh, embreex).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent
DEFAULT_BLEND = ROOT / "sample_blends" / "cornell_box.blend"
DEFAULT_OUT = ROOT / "sample_blends" / "out"
ATTRIBUTE = "ExactDirect"


def import_source_package():
    """Import this source tree as the extension package ``visibility_skeleton`` (no install,
    no registration); the same module object on every call."""
    if "visibility_skeleton" in sys.modules:
        return sys.modules["visibility_skeleton"]
    spec = importlib.util.spec_from_file_location(
        "visibility_skeleton", ROOT / "__init__.py", submodule_search_locations=[str(ROOT)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["visibility_skeleton"] = mod
    spec.loader.exec_module(mod)
    return mod


def load_addon():
    """Register the add-on from the source tree as package ``visibility_skeleton``."""
    import bpy
    mod = import_source_package()
    ours = mod.addon.op_bake.VISIBILITY_OT_bake_direct_light
    if getattr(bpy.types, ours.__name__, None) is not ours:
        mod.register()
    return mod


def scene_counts(scene):
    meshes = [ob for ob in scene.objects if ob.type == 'MESH' and ob.visible_get()]
    lights = [ob for ob in scene.objects if ob.type == 'LIGHT' and ob.visible_get()]
    return meshes, sum(len(ob.data.loops) for ob in meshes), lights


def baked_colors_material(attribute: str):
    """Emission (strength 1) of the color attribute: the render shows the stored values."""
    import bpy
    mat = bpy.data.materials.new("VS_ShowBakedColors")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    attr = nt.nodes.new("ShaderNodeVertexColor")
    attr.layer_name = attribute
    emit = nt.nodes.new("ShaderNodeEmission")
    emit.inputs["Strength"].default_value = 1.0
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(attr.outputs["Color"], emit.inputs["Color"])
    nt.links.new(emit.outputs["Emission"], out.inputs["Surface"])
    return mat


def render_baked_colors(scene, png: Path, attribute: str, samples: int = 16, resolution: int = 512):
    """Render the baked attribute as seen by the scene camera (call after saving the .blend)."""
    import bpy
    mat = baked_colors_material(attribute)
    for ob in scene.objects:
        if ob.type != 'MESH':
            continue
        me = ob.data
        if not me.materials:
            me.materials.append(mat)
        for slot in ob.material_slots:
            slot.link = 'OBJECT'  # the mesh's own material list stays as it is
            slot.material = mat
    scene.world = None  # black background
    scene.render.engine = 'CYCLES'
    scene.cycles.device = 'CPU'
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.render.resolution_x = resolution
    scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = 'Standard'
    scene.view_settings.look = 'None'
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.render.image_settings.file_format = 'PNG'
    scene.render.filepath = str(png)
    if scene.camera is None:
        raise RuntimeError("the scene has no camera to render the baked colors from")
    bpy.ops.render.render(write_still=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Bake exact direct light into a sample scene and render it.")
    ap.add_argument("--blend", type=Path, default=DEFAULT_BLEND, help=f"scene to bake (default {DEFAULT_BLEND.relative_to(ROOT)})")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT.relative_to(ROOT)})")
    ap.add_argument("--samples", type=int, default=16, help="Cycles samples of the PNG render of the baked colors")
    args = ap.parse_args(argv)

    if not args.blend.exists():
        print(f"error: {args.blend} does not exist (python sample_blends/make_samples.py writes the samples)",
              file=sys.stderr)
        return 2
    import bpy
    load_addon()
    bpy.ops.wm.open_mainfile(filepath=str(args.blend.resolve()))
    scene = bpy.context.scene
    meshes, corners, lights = scene_counts(scene)

    t = time.perf_counter()
    try:
        bpy.ops.visibility.bake_direct_light(attribute_name=ATTRIBUTE, domain='CORNER', include_albedo=True)
    except RuntimeError as ex:  # the operator reported an ERROR: its message says what is wrong
        print(f"error: bake failed: {ex}", file=sys.stderr)
        return 1
    seconds = time.perf_counter() - t

    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.blend.stem
    blend_out = (args.out / f"{stem}_baked.blend").resolve()
    png_out = (args.out / f"{stem}_baked.png").resolve()
    bpy.context.preferences.filepaths.save_version = 0  # no .blend1 next to the output
    bpy.ops.wm.save_as_mainfile(filepath=str(blend_out), copy=True, compress=True)

    values = []
    for ob in meshes:
        attr = ob.data.color_attributes.get(ATTRIBUTE)
        if attr is not None:
            import numpy as np
            buf = np.empty(len(attr.data) * 4, np.float32)
            attr.data.foreach_get("color", buf)
            values.append(buf.reshape(-1, 4)[:, :3])
    t_render = time.perf_counter()
    render_baked_colors(scene, png_out, ATTRIBUTE, samples=args.samples)
    render_seconds = time.perf_counter() - t_render

    print()
    print(f"scene        {args.blend}")
    print(f"objects      {len(meshes)} meshes, {len(lights)} light(s): {', '.join(ob.name for ob in lights)}")
    print(f"corners      {corners}")
    if values:
        import numpy as np
        v = np.concatenate(values)
        print(f"baked        '{ATTRIBUTE}' (FLOAT_COLOR, CORNER, albedo included): "
              f"min {v.min():.4f}, mean {v.mean():.4f}, max {v.max():.4f}")
    print(f"bake         {seconds:.2f} s (exact, noise-free)")
    print(f"render       {render_seconds:.2f} s (Cycles, {args.samples} samples, emission of the baked colors)")
    print(f"wrote        {blend_out}")
    print(f"wrote        {png_out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
