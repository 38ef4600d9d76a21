#!/usr/bin/env python3
"""Benchmark: how core.build_skeleton (0-cells E4, VEE, VV and the 1-cells between them) scales with scene size.

    python benchmarks/bench_skeleton.py                    # default run, random boxes up to 1,000 polygons
    python benchmarks/bench_skeleton.py --quick            # scenes up to ~120 polygons, a smoke run
    python benchmarks/bench_skeleton.py --max-polygons 500 --budget 120
    python benchmarks/bench_skeleton.py --zero-cells-only  # build_skeleton(..., one_cells=False)

Scenes (no lights; the skeleton does not depend on them):
* the Cornell box of tests/oracles.py with 8x8 and 24x24 quads per wall (same geometry);
* random boxes: k closed boxes of 6 quads (12 to 1,002 polygons), each rotated by a random 3-D
  rotation (QR of a normal matrix) about its center, sizes uniform 0.3-1.0 per axis, centers
  uniform in a cube of side 1.2 k^(1/3) (constant density), seed = k; only k with 6k below
  --max-polygons + 6;
* Suzanne (bpy primitive_monkey_add) at subdivision-surface level 0 and 1, world space, from the
  evaluated mesh: non-convex, so it has saddle and concave generators.
--quick keeps only scenes up to 120 polygons (the Cornell box then has 2x2 quads per wall).

Per row: polygons (scene.n_faces), feature / generator edges, generator vertices, every count of
sk.counts() (0-cells E4, VEE, VV, degenerate, then whatever else core reports, e.g. 1-cells), the
boundary 0-cells that were one line with another and joined it (report["boundary_cells_joined"]), the
wall clock of build_skeleton alone and of its 0-cell stage (report["seconds_0_cells"], when core
gives it), the tracemalloc peak of the build (Python and numpy allocations; embree's own memory is
not traced) and the max RSS of the process that ran it; rows print as they finish. Each scene is
built in a forked child: first timed, then, when that took at most --trace-limit seconds, again
under tracemalloc (tracing slows Python code 1.5-4x). A child still building after --budget seconds is killed (core's own
cancel hook is only polled at its progress ticks) and gives no row; among the random boxes that
ends the family: the larger sizes are listed as skipped, never estimated. Last, least-squares
exponents b of time ~ polygons^b and of E4+VEE+VV ~ polygons^b over the random-box family.
Every core module is imported before the first fork, so one run times one version of core (its
sources' sha1 is in the header). Not a test.
"""
from __future__ import annotations

import argparse
import datetime
import hashlib
import importlib
import multiprocessing as mp
import os
import pathlib
import platform
import resource
import sys
import time
import tracemalloc

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import core  # noqa: E402
from core.rays import embree_available  # noqa: E402
from oracles import box, cornell_box, merge  # noqa: E402

CORE_FILES = sorted((ROOT / "core").glob("*.py"))
for _f in CORE_FILES:                         # core imports some modules lazily, inside functions
    importlib.import_module(f"core.{_f.stem}")
CORE_SHA1 = hashlib.sha1(b"".join(f.read_bytes() for f in CORE_FILES)).hexdigest()[:12]

BOX_COUNTS = (2, 5, 10, 20, 40, 80, 167)


def random_boxes(k: int):
    rng = np.random.default_rng(k)
    side = 1.2 * k ** (1 / 3)
    parts = []
    for _ in range(k):
        V, F = box((0, 0, 0), rng.uniform(0.3, 1.0, 3))
        Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
        Q = Q * np.sign(np.diag(R))          # uniformly distributed orthogonal matrix
        if np.linalg.det(Q) < 0:             # make it a rotation, so the quads stay outward
            Q[:, 0] = -Q[:, 0]
        parts.append((V @ Q.T + rng.uniform(0, side, 3), F))
    return core.Scene.from_polygons(*merge(*parts), lights=[])


def monkey(level: int):
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_monkey_add()
    ob = bpy.context.active_object
    if level:
        ob.modifiers.new("subsurf", "SUBSURF").levels = level
    ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    M = np.array(ev.matrix_world)
    V = np.array([v.co for v in me.vertices], float) @ M[:3, :3].T + M[:3, 3]
    F = [list(p.vertices) for p in me.polygons]
    ev.to_mesh_clear()
    return core.Scene.from_polygons(V, F, lights=[])


def max_rss_mib(who=resource.RUSAGE_SELF):
    return resource.getrusage(who).ru_maxrss / 1024   # KiB on Linux


def _build(scene, kw, trace_limit, out, tick):
    """In the child: the timed build and its counts, then the traced rebuild if cheap enough."""
    t = time.perf_counter()
    sk = core.build_skeleton(scene, progress=lambda f: tick.__setitem__(slice(0, 2), [f, time.perf_counter() - t]),
                             **kw)
    sec = time.perf_counter() - t
    r = sk.report
    out.send(dict(polygons=scene.n_faces, fe=r["feature_edges"], ge=r["generator_edges"],
                  gv=r["generator_vertices"], counts=sk.counts(), joined=r.get("boundary_cells_joined", ""),
                  seconds=sec, s0=r.get("seconds_0_cells"),
                  rss=max_rss_mib()))
    peak = None
    if sec <= trace_limit:
        tracemalloc.start()
        core.build_skeleton(scene, **kw)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    out.send(peak)


def measure(name, scene, kw, trace_limit, budget):
    """One row; past the budget {'stopped': 'still building after ...'}, and if the child dies (an
    exception, whose traceback it prints, or a signal) {'stopped': 'failed ...'}."""
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(False)
    tick = ctx.Array("d", 2)
    child = ctx.Process(target=_build, args=(scene, kw, trace_limit, send, tick))
    sys.stdout.flush()
    child.start()
    send.close()
    try:
        if not recv.poll(budget):
            child.kill()
            print(f"  {name}: killed after {budget:g} s", file=sys.stderr, flush=True)
            return dict(stopped=f"still building after the {budget:g} s budget (last progress tick "
                                f"{tick[0]:.2f} at {tick[1]:.0f} s)")
        row = dict(scene=name, **recv.recv())
        row["mib"] = recv.recv()
    except EOFError:
        child.join()
        return dict(stopped=f"failed, child exit code {child.exitcode} (last progress tick {tick[0]:.2f})")
    finally:
        child.join()
    row["cells"] = sum(row["counts"][k] for k in ("E4", "VEE", "VV"))
    return row


def slope(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    return float(np.polyfit(np.log(x), np.log(y), 1)[0]) if len(x) >= 2 and (y > 0).all() else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-polygons", type=int, default=1000, help="largest random-box scene")
    ap.add_argument("--quick", action="store_true", help="only scenes up to ~120 polygons")
    ap.add_argument("--budget", type=float, default=240.0, help="seconds per build")
    ap.add_argument("--trace-limit", type=float, default=30.0,
                    help="rebuild under tracemalloc only when the timed build took at most this")
    ap.add_argument("--zero-cells-only", action="store_true", help="build_skeleton(..., one_cells=False)")
    a = ap.parse_args()
    kw = dict(one_cells=False) if a.zero_cells_only else {}
    cap = min(a.max_polygons, 120) if a.quick else a.max_polygons
    t_all = time.perf_counter()
    print(f"# build_skeleton benchmark, {datetime.datetime.now():%Y-%m-%d %H:%M}")
    print(f"# {platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"numpy {np.__version__}, embree available: {embree_available()}")
    print(f"# core sources sha1 {CORE_SHA1}; build_skeleton(scene{', one_cells=False' if kw else ''}), "
          f"budget {a.budget:g} s per build")
    print()
    rows, notes, keys = [], [], ["E4", "VEE", "VV", "degenerate"]

    def emit(r):
        """Print a table row as soon as it is measured (the header with the first one)."""
        if not rows:
            if not kw:      # whatever else this core counts (1-cells, boundary 0-cells)
                keys.extend(k for k in r["counts"] if k not in keys)
            cols = ["scene", "polygons", "feature edges", "generator edges", "generator vertices", *keys,
                    "boundary joined", "0-cell s", "build s", "tracemalloc peak MiB", "max RSS MiB"]
            print("| " + " | ".join(cols) + " |")
            print("|---" + "|---:" * (len(cols) - 1) + "|")
        rows.append(r)
        cells = [r["scene"], r["polygons"], r["fe"], r["ge"], r["gv"], *(r["counts"].get(k, "") for k in keys),
                 r["joined"], "" if r["s0"] is None else f"{r['s0']:.2f}", f"{r['seconds']:.2f}",
                 "—" if r["mib"] is None else f"{r['mib']:.0f}", f"{r['rss']:.0f}"]
        print("| " + " | ".join(map(str, cells)) + " |", flush=True)

    def run(name, scene):
        row = measure(name, scene, kw, a.trace_limit, a.budget)
        if "stopped" in row:
            notes.append(f"{name} ({scene.n_faces} polygons): {row['stopped']}, no row")
            return None
        emit(row)
        return row

    def fixed(name, scene):
        if a.quick and scene.n_faces > 120:
            notes.append(f"{name} ({scene.n_faces} polygons) skipped: --quick")
        else:
            run(name, scene)

    for n in (2,) if a.quick else (8, 24):
        V, F, _ = cornell_box(n)
        fixed(f"Cornell box {n}x{n}", core.Scene.from_polygons(V, F, lights=[]))
    family = []
    ks = [k for k in BOX_COUNTS if 6 * k < max(cap, 12) + 6]    # 167 boxes = 1,002 polygons count as 1,000
    if len(ks) < len(BOX_COUNTS):
        notes.append(f"random boxes k={', '.join(map(str, BOX_COUNTS[len(ks):]))} not run: above {cap} polygons")
    for i, k in enumerate(ks):
        row = run(f"random boxes k={k}", random_boxes(k))
        if row is None:
            if i + 1 < len(ks):
                notes.append(f"random boxes k={', '.join(map(str, ks[i + 1:]))} skipped: k={k} gave no row")
            break
        family.append(row)
    try:
        import bpy  # noqa: F401
    except Exception as e:  # noqa: BLE001
        notes.append(f"Suzanne rows skipped: bpy does not import ({e!r})")
    else:
        for level in (0, 1):
            fixed(f"Suzanne, subsurf level {level}", monkey(level))

    print()
    for s in notes:
        print(f"* {s}")
    if any(r["mib"] is None for r in rows):
        print(f"* tracemalloc peak '—': the timed build took more than {a.trace_limit:.0f} s, not rebuilt traced")
    P = [r["polygons"] for r in family]
    if P:
        fits = [("build time", [r["seconds"] for r in family]), ("E4+VEE+VV", [r["cells"] for r in family])]
        if all(r["s0"] is not None for r in family):
            fits.insert(1, ("0-cell time", [r["s0"] for r in family]))
        print(f"* random boxes, {len(P)} sizes ({P[0]}-{P[-1]} polygons), least squares on log-log, "
              f"all sizes (last two alone): " + ", ".join(
                  f"{name} ~ polygons^{slope(P, y):.2f} ({slope(P[-2:], y[-2:]):.2f})" for name, y in fits))
    print(f"* max RSS (getrusage): this process {max_rss_mib():.0f} MiB (with bpy loaded), largest child "
          f"{max_rss_mib(resource.RUSAGE_CHILDREN):.0f} MiB (a build, killed ones too, or a helper bpy runs at import)")
    print(f"* total runtime {time.perf_counter() - t_all:.0f} s")


if __name__ == "__main__":
    main()
