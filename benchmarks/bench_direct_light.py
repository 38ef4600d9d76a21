#!/usr/bin/env python3
"""Benchmark: exact direct-light bake vs Cycles at 16/64/256/1024 spp (issue 2, item 11).

    python benchmarks/bench_direct_light.py            # both scenes; prints a Markdown table
    python benchmarks/bench_direct_light.py --quick    # small variants, to check the script

Scenes (built with sample_blends/make_samples.py, the same code as the committed samples):
* "Cornell box": cornell_box.blend as committed (24x24 quads per wall, 8x8 per block side).
* "Cornell box, fine + 10 cubes": 40x40 quads per wall, 12x12 per block side and ten more small
  cubes (6x6 quads per side) on the floor: 17 objects, 49,856 corners.

For each: the exact bake through bpy.ops.visibility.bake_direct_light (CORNER, add-on loaded from
the source tree), then Cycles bakes of the same corners (DIFFUSE, pass_filter={'DIRECT'},
FLOAT_COLOR CORNER, CPU, no adaptive sampling, max_bounces 0 since only direct light is asked
for, world removed) at each sample count, all in one run on this machine. Errors are Cycles minus
exact at the vertices, in the baked units (E/pi); "rel" columns divide by the mean exact value of
the lit corners. Part of Cycles' error at high spp is not noise: Cycles shades a point 0.1 mm
inside each corner's triangle, not the vertex (see tests/cycles_oracle.py); the last column is
the RMS error against the exact value at those points, computed with core.direct_light.

Writes benchmarks/out/bench_direct_light.json (all numbers) and prints the table. Not a test.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
import cycles_oracle as co  # noqa: E402

SPPS = (16, 64, 256, 1024)


def scenes(quick: bool):
    if quick:
        return [("Cornell box (quick)", dict(wall_segments=8, box_segments=3, extra_boxes=0)),
                ("Cornell box + 10 cubes (quick)", dict(wall_segments=10, box_segments=3, extra_boxes=10))]
    return [("Cornell box", dict(wall_segments=24, box_segments=8, extra_boxes=0)),
            ("Cornell box, fine + 10 cubes", dict(wall_segments=40, box_segments=12, extra_boxes=10))]


def bench_scene(name: str, params: dict, spps, seed: int = 1) -> dict:
    import bpy
    ms = co.make_samples_module()
    scene = ms.cornell_box(**params)
    scene.world = None
    bpy.context.view_layer.update()
    objects = co.mesh_objects(scene)
    corners = sum(len(ob.data.loops) for ob in objects)
    print(f"\n== {name}: {len(objects)} objects, {corners} corners", flush=True)
    exact_s = co.exact_bake("ExactDirect")
    exact = co.read_corners(objects, "ExactDirect")
    print(f"   exact bake {exact_s:.2f} s", flush=True)
    pos, nor, *_ = co.corner_geometry(objects)
    t = time.perf_counter()
    at_points = co.exact_at(co.cycles_bake_points(objects), nor)
    points_s = time.perf_counter() - t
    lit = exact > 1e-3 * exact.max()
    scale = float(exact[lit].mean())
    rows = []
    for spp in spps:
        secs = co.cycles_bake_direct(scene, f"Cycles{spp}", spp, seed, objects)
        c = co.read_corners(objects, f"Cycles{spp}")
        d = c - exact
        row = {"spp": spp, "cycles_seconds": secs,
               "max_abs_error": float(np.abs(d).max()), "rms_error": float(np.sqrt((d ** 2).mean())),
               "max_rel_error": float(np.abs(d).max() / scale), "rms_rel_error": float(np.sqrt((d ** 2).mean()) / scale),
               "rms_error_at_bake_points": float(np.sqrt(((c - at_points) ** 2).mean()))}
        rows.append(row)
        print(f"   Cycles {spp:5d} spp {secs:8.2f} s  max {row['max_abs_error']:.3e}  rms {row['rms_error']:.3e}", flush=True)
    t64 = next((r["cycles_seconds"] for r in rows if r["spp"] == 64), None)
    return {"scene": name, "params": params, "objects": len(objects), "corners": corners,
            "lit_corners": int(lit.sum()), "mean_lit_value": scale, "exact_seconds": exact_s,
            "exact_at_bake_points_seconds": points_s, "cycles": rows,
            "ratio_exact_to_cycles64": exact_s / t64 if t64 else None}


def markdown(results) -> str:
    lines = ["| scene | corners | exact bake (s) | Cycles spp | Cycles (s) | max error | RMS error | RMS rel | "
             "RMS vs exact at Cycles' points | exact ÷ Cycles-64 time |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        for k, row in enumerate(r["cycles"]):
            first = k == 0
            ratio = r["ratio_exact_to_cycles64"]
            head = [r["scene"], str(r["corners"]), f"{r['exact_seconds']:.1f}"] if first else ["", "", ""]
            tail = f"{ratio:.2f}" if first and ratio else ""
            lines.append("| " + " | ".join(head + [
                str(row["spp"]), f"{row['cycles_seconds']:.1f}", f"{row['max_abs_error']:.2e}",
                f"{row['rms_error']:.2e}", f"{100 * row['rms_rel_error']:.3f} %",
                f"{row['rms_error_at_bake_points']:.2e}", tail]) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Exact bake vs Cycles: time and error table.")
    ap.add_argument("--quick", action="store_true", help="small scenes, to check the script runs")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "out" / "bench_direct_light.json")
    args = ap.parse_args(argv)
    import bpy
    co.load_source_tree()
    results = [bench_scene(name, params, SPPS) for name, params in scenes(args.quick)]
    table = markdown(results)
    meta = {"blender": bpy.app.version_string, "python": platform.python_version(),
            "machine": platform.machine(), "processor": platform.processor() or platform.machine(),
            "cpu_count": __import__("os").cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M:%S"),
            "cycles": "CPU, no adaptive sampling, max_bounces 0, light threshold 0, world removed, seed 1"}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"meta": meta, "results": results, "markdown": table}, indent=1))
    print()
    print(f"Blender {meta['blender']}, {meta['cpu_count']} CPU threads ({meta['machine']}); errors in E/pi, "
          f"Cycles minus exact at the vertices; rel = / mean exact value of lit corners.")
    print()
    print(table)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
