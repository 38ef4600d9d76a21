#!/usr/bin/env python3
"""Benchmark: DISK and ELLIPSE lights as equal-area regular polygons vs Cycles.

    python benchmarks/disk_lights.py                  # 32768 spp, about 9 minutes on 2 cores
    python benchmarks/disk_lights.py --samples 256    # quick check of the script (about 1 minute)
    python benchmarks/disk_lights.py --control-samples 2048 8192   # + the control at other counts

core.lights.light_from_blender replaces a DISK or ELLIPSE area light by a regular polygon with
``segments`` sides and the same area (the ellipse: that polygon scaled to the ellipse's axes),
so the radiance, and the power, are unchanged. This measures what that costs against Cycles,
which samples the true disk or ellipse.

Scene (built here, the add-on loaded from the source tree): a 1 m x 1 m floor at z = 0 (20 x 20
quads, real vertices), a 0.2 m square card at z = 0.25 (turned 15 deg about Z and 8 deg about X)
casting a penumbra, one area light of 50 W centred 0.5 m above the floor, facing down and tilted
20 deg about X: DISK of size 0.4, or ELLIPSE of 0.5 x 0.25. World removed.

Per light: two Cycles bakes (DIFFUSE, pass_filter {'DIRECT'}, FLOAT_COLOR CORNER, CPU, no
adaptive sampling, seeds 1 and 2) of the floor; the reference is their mean and the per-corner
noise of one bake is s = |a - b| / sqrt(2). Then bpy.ops.visibility.bake_direct_light with
disk_segments = 8 ... 128. All statistics are over the floor's lit corners (reference above 1 %
of its maximum); "rel" is (exact - Cycles) / Cycles. Cycles shades a point ~0.1 mm inside each
corner's triangle, not the vertex (tests/cycles_oracle.py, cycles_bake_points). In this scene's
deep penumbra (down to 2 % of the maximum) that moves the value by up to ~0.8 %, 0.05 % RMS,
comparable to Cycles' noise at high sample counts; so the comparison adds to each baked value
the nudge exact(bake point) - exact(vertex), computed with core at 32 segments (its dependence
on the segment count is second order). The JSON also has the raw numbers at the vertices.
"Excess over noise" is sqrt(max(RMS^2 - noise_ref^2, 0)): what is left of the RMS difference
once the reference's own noise (the mean of the two bakes: one bake's sigma / sqrt(2)) is
taken out. A third light, a SQUARE of the disk's area (core's polygon is exact there), is the
control: its difference to Cycles is the floor that no segment count can go below.

Without Cycles, the approximation alone: the on-axis point under a parallel light at height h
has a closed form, E/pi = L * a*b / sqrt((a^2+h^2)(b^2+h^2)) for an ellipse of semi-axes a, b
(L * R^2/(R^2+h^2) for a disk); core.direct_light of each polygon is compared with it. On the
benchmark scene itself, each segment count is also compared with a 256-gon (column "vs 256-gon").

Writes benchmarks/out/disk_lights.json and prints a Markdown table. Not a test.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
import cycles_oracle as co  # noqa: E402

SEGMENTS = (8, 16, 32, 64, 128)
FINE_SEGMENTS = 256  # proxy for the true shape on the benchmark scene (core only, no bake)
FINE_CHUNK = 256  # core's memory grows with segments^2 per point: 512 segments x 1600 points > 20 GB
LIGHTS = (("DISK", (0.4, 0.4)), ("ELLIPSE", (0.5, 0.25)))
# Control: a SQUARE light of the disk's area, which core represents exactly; whatever differs
# from Cycles here (units, float32 colours, Cycles' own bias) is not the polygon approximation.
CONTROL = ("SQUARE", (0.2 * math.sqrt(math.pi),) * 2)
POWER = 50.0
HEIGHT = 0.5
TILT_DEG = 20.0
SEEDS = (1, 2)
LIT_FRACTION = 1e-2


def core_module():
    return importlib.import_module(co.addon_package().__name__ + ".core")


def scene_io_module():
    return importlib.import_module(co.addon_package().__name__ + ".addon.scene_io")


def build_scene(shape: str, size):
    """Fresh file: floor grid, tilted card, one area light. Returns (scene, floor)."""
    import bpy
    from mathutils import Matrix, Vector
    ms = co.make_samples_module()
    scene = ms.reset_file()
    mat = ms.principled("Grey", (0.5, 0.5, 0.5, 1.0))
    floor = ms.mesh_object("Floor", *ms.grid_patch((-0.5, -0.5, 0.0), (1.0, 0, 0), (0, 1.0, 0), 20, 20), mat)
    card_m = (Matrix.Translation((0.03, 0.02, 0.25)) @ Matrix.Rotation(math.radians(15.0), 4, 'Z')
              @ Matrix.Rotation(math.radians(8.0), 4, 'X'))
    card = [card_m @ Vector((x * 0.1, y * 0.1, 0.0)) for x, y in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    ms.mesh_object("Card", card, [(0, 1, 2, 3)], mat)
    ms.area_light("Light", (0.0, 0.0, HEIGHT), size, POWER, shape=shape,
                  rotation=Matrix.Rotation(math.radians(TILT_DEG), 4, 'X'))
    scene.world = None
    bpy.context.view_layer.update()
    return scene, floor


def exact_at(points, normals, segments: int, chunk: int = 4096):
    """core.direct_light at arbitrary points of the current scene, lights read with ``segments``
    (each distinct (point, normal) evaluated once)."""
    import bpy
    data = scene_io_module().read_scene(bpy.context, (), disk_segments=segments)
    key, inverse = np.unique(np.concatenate([points, normals], 1), axis=0, return_inverse=True)
    values = core_module().direct_light(data.scene, key[:, :3], key[:, 3:], chunk=chunk)
    return values[inverse.ravel()]


def closed_form_check(shape: str, size) -> list[dict]:
    """On-axis point under a parallel, untilted light at HEIGHT: core vs closed form."""
    core = core_module()
    a, b = 0.5 * size[0], 0.5 * size[1]
    h = HEIGHT
    L = POWER / (math.pi * math.pi * a * b)  # normalize on: the true shape's area
    closed = L * a * b / math.sqrt((a * a + h * h) * (b * b + h * h))
    M = np.eye(4)
    M[2, 3] = h
    floor = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
    rows = []
    for n in SEGMENTS:
        light = core.lights.light_from_blender(M, shape, size[0], size[1], POWER, segments=n)
        sc = core.Scene.from_polygons(floor, [[0, 1, 2, 3]], [light])
        value = float(core.direct_light(sc, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))[0])
        rows.append({"segments": n, "core": value, "closed_form": closed,
                     "relative_error": value / closed - 1.0})
    return rows


def bench_light(shape: str, size, samples: int, control: bool = False) -> dict:
    scene, floor = build_scene(shape, size)
    objects = [floor]
    pos, nor, *_ = co.corner_geometry(objects)
    print(f"\n== {shape} {size[0]} x {size[1]}: floor {len(pos)} corners", flush=True)
    runs, cyc_s = [], []
    for seed in SEEDS:
        cyc_s.append(co.cycles_bake_direct(scene, f"Cycles{seed}", samples, seed, objects))
        runs.append(co.read_corners(objects, f"Cycles{seed}"))
        print(f"   Cycles {samples} spp seed {seed}: {cyc_s[-1]:.1f} s", flush=True)
    runs = np.array(runs)
    ref = runs.mean(0)
    sigma = np.abs(runs[0] - runs[1]) / math.sqrt(2.0)  # one bake's noise, per corner
    lit = ref > LIT_FRACTION * ref.max()
    noise_rel = float(np.sqrt(((sigma[lit] / ref[lit]) ** 2).mean()))
    t = time.perf_counter()
    fine = exact_at(pos, nor, 32 if control else FINE_SEGMENTS, FINE_CHUNK)
    fine_s = time.perf_counter() - t
    # Cycles' bake points vs the vertices (32 segments: the nudge hardly depends on them)
    bake_points = co.cycles_bake_points(objects)
    nudge = exact_at(bake_points, nor, 32) - exact_at(pos, nor, 32)
    noise_ref = noise_rel / math.sqrt(len(SEEDS))
    rows = []
    for n in ((None,) if control else SEGMENTS):
        secs = co.exact_bake(f"Exact{n}", disk_segments=32 if n is None else n)
        raw = co.read_corners(objects, f"Exact{n}")  # the operator's values at the vertices
        ex = raw + nudge  # ... moved to Cycles' bake points
        rel = (ex[lit] - ref[lit]) / ref[lit]
        rel_raw = (raw[lit] - ref[lit]) / ref[lit]
        rel_fine = (raw[lit] - fine[lit]) / fine[lit]
        rms = float(np.sqrt((rel ** 2).mean()))
        row = {"segments": n, "exact_seconds": secs,
               "mean_rel_diff": float(rel.mean()),
               "rms_rel_diff": rms,
               "rms_excess_over_noise": math.sqrt(max(rms ** 2 - noise_ref ** 2, 0.0)),
               "max_abs_rel_diff": float(np.abs(rel).max()),
               "max_abs_diff": float(np.abs(ex - ref).max()),
               "rel_diff_of_sums": float((ex[lit].sum() - ref[lit].sum()) / ref[lit].sum()),
               "at_vertices": {"mean_rel_diff": float(rel_raw.mean()),
                               "rms_rel_diff": float(np.sqrt((rel_raw ** 2).mean())),
                               "max_abs_diff": float(np.abs(raw - ref).max())},
               "rms_rel_diff_vs_fine": float(np.sqrt((rel_fine ** 2).mean())),
               "max_abs_rel_diff_vs_fine": float(np.abs(rel_fine).max()),
               "mean_rel_diff_vs_fine": float(rel_fine.mean())}
        rows.append(row)
        print(f"   exact {n or '-':>4} segments: {secs:.2f} s  mean rel {100 * row['mean_rel_diff']:+.3f} %  "
              f"rms rel {100 * row['rms_rel_diff']:.3f} %", flush=True)
    return {
        "shape": shape, "size": list(size), "samples": samples, "seeds": list(SEEDS),
        "corners": int(len(pos)), "lit_corners": int(lit.sum()), "lit_fraction": LIT_FRACTION,
        "reference_max": float(ref.max()), "reference_mean_lit": float(ref[lit].mean()),
        "cycles_seconds": cyc_s,
        "cycles_noise_rel_rms_one_bake": noise_rel,
        "cycles_noise_rel_rms_reference": noise_ref,
        # standard error of a mean over the lit corners (corners of one vertex share Cycles'
        # random numbers, so the vertices count as the independent samples)
        "cycles_noise_of_mean_rel": noise_ref / math.sqrt(len(np.unique(pos[lit], axis=0))),
        "cycles_seed_difference_of_sums": float((runs[0][lit].sum() - runs[1][lit].sum()) / ref[lit].sum()),
        "fine_segments": FINE_SEGMENTS, "fine_seconds": fine_s,
        "bake_point_nudge_rel_rms": float(np.sqrt(((nudge[lit] / fine[lit]) ** 2).mean())),
        "bake_point_nudge_rel_max": float(np.abs(nudge[lit] / fine[lit]).max()),
        "rows": rows,
        "control": control,
        "closed_form": [] if control else closed_form_check(shape, size),
    }


def pct(x: float, signed: bool = False) -> str:
    return f"{100 * x:+.3f}" if signed else f"{100 * x:.3f}"


def table(results) -> str:
    lines = [
        "| shape | segments | mean rel. diff to Cycles (%) | RMS rel. diff (%) | max abs diff (E/π) "
        "| Cycles noise, one bake / reference (RMS rel. σ, %) | excess over noise (%) "
        "| RMS rel. diff vs 256-gon (%) | exact s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        noise = f"{pct(r['cycles_noise_rel_rms_one_bake'])} / {pct(r['cycles_noise_rel_rms_reference'])}"
        name = f"{r['shape']} {r['size'][0]:.3g}×{r['size'][1]:.3g}" + (" (control)" if r["control"] else "")
        for row in r["rows"]:
            lines.append(
                f"| {name} | {row['segments'] or 'exact'} "
                f"| {pct(row['mean_rel_diff'], True)} | {pct(row['rms_rel_diff'])} "
                f"| {row['max_abs_diff']:.2e} | {noise} | {pct(row['rms_excess_over_noise'])} "
                f"| {'—' if r['control'] else pct(row['rms_rel_diff_vs_fine'])} "
                f"| {row['exact_seconds']:.2f} |")
    return "\n".join(lines)


def closed_form_lines(results) -> str:
    out = []
    for r in results:
        if r["control"]:
            continue
        errs = ", ".join(f"{c['segments']}: {c['relative_error']:+.2e}" for c in r["closed_form"])
        out.append(f"Closed form, {r['shape']} {r['size'][0]:g}×{r['size'][1]:g} parallel at h = {HEIGHT} m, "
                   f"on axis (E/π = {r['closed_form'][0]['closed_form']:.6f}): core polygon relative error "
                   f"by segments {errs}")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=32768)
    ap.add_argument("--control-samples", type=int, nargs="*", default=[],
                    help="also bake the SQUARE control at these sample counts: Cycles' mean level "
                         "moves by ~0.01-0.02 %% between sample counts, more than its seed-to-seed spread")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "out" / "disk_lights.json"))
    args = ap.parse_args(argv)
    import bpy
    co.load_source_tree()
    t0 = time.perf_counter()
    results = [bench_light(shape, size, args.samples) for shape, size in LIGHTS]
    results.append(bench_light(*CONTROL, args.samples, control=True))
    extra = [bench_light(*CONTROL, spp, control=True) for spp in args.control_samples]
    total = time.perf_counter() - t0
    report = {"blender": bpy.app.version_string, "machine": platform.processor() or platform.machine(),
              "python": platform.python_version(), "samples": args.samples, "total_seconds": total,
              "results": results, "control_at_other_sample_counts": extra}
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1))
    print()
    print(f"Cycles {args.samples} spp x {len(SEEDS)} seeds (reference = their mean), floor corners with "
          f"reference > {LIT_FRACTION:g} x max; rel = (exact - Cycles) / Cycles, exact moved to Cycles' "
          f"bake points.")
    print()
    print(table(results))
    print()
    print(closed_form_lines(results))
    for r in results:
        print(f"{r['shape']}: {r['lit_corners']}/{r['corners']} lit corners, Cycles {sum(r['cycles_seconds']):.0f} s "
              f"for both bakes; reference max {r['reference_max']:.3f} E/π; noise of a mean over the lit "
              f"corners {pct(r['cycles_noise_of_mean_rel'])} %; moving to Cycles' bake points changes the "
              f"exact value by {pct(r['bake_point_nudge_rel_rms'])} % RMS ({pct(r['bake_point_nudge_rel_max'])} % max)")
    for r in extra:
        row = r["rows"][0]
        print(f"SQUARE control at {r['samples']} spp: mean rel. diff {pct(row['mean_rel_diff'], True)} %, "
              f"of sums {pct(row['rel_diff_of_sums'], True)} %, seed-to-seed difference of sums "
              f"{pct(r['cycles_seed_difference_of_sums'], True)} %")
    print(f"\ntotal {total:.0f} s; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
