#!/usr/bin/env python3
"""Benchmark: the VE_V 1-cells of every vertex's V-cells (``VisibilitySkeleton.add_vertex_cells``).

    python benchmarks/bench_vertex_cells.py            # the scenes below, one after another
    python benchmarks/bench_vertex_cells.py --quick    # the three smallest
    python benchmarks/bench_vertex_cells.py --suzanne  # Suzanne only, every 20th vertex (--every K;
                                                       # all 507 would take about half an hour)

Per scene: polygons, vertices whose V-cells were built (one per point), their V-cell pieces, how
many of those are made of the skeleton's own VE 1-cells (found by shafts, not by the families'
walks), how many grazing pieces no skeleton cell holds (UNMATCHED) and how many bound no V-cell
(in loops or chains V_P drops as thin; no new cells are made of them), the new VE_V cells by
reason, CORNER 0-cells (after those of different vertices on one line became one: how many
became another vertex's corner, and a skeleton 0-cell), grazing cells cut where their edge's
face changes, the V-cell loops' corners that run through one 0-cell of the skeleton's graph
(from ``linked_vcells``, after the cuts), the rays of ``tests/oracles.vertex_cell_rays`` that agree (float64 ray casting), and the seconds of
``build_skeleton`` and of ``add_vertex_cells``. On Suzanne the cells are built for every K-th
vertex only (``--every``, 20 by default), the oracles run on those, and the columns say so. Not a
test.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "benchmarks")]

import numpy as np  # noqa: E402

import core  # noqa: E402
from oracles import vcell_loop_corners, vertex_cell_rays  # noqa: E402
from scenes import box_on_floor, cornell_scene, random_tilted, suzanne  # noqa: E402
from bench_skeleton import random_boxes  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the three smallest scenes")
    ap.add_argument("--suzanne", action="store_true", help="Suzanne only, every K-th vertex (--every)")
    ap.add_argument("--every", type=int, default=20, help="with --suzanne: build the cells of every K-th vertex")
    args = ap.parse_args()
    scenes = [("box on the floor", box_on_floor), ("Cornell box 3x3", lambda: cornell_scene(3)),
              ("random tilted (seed 0)", lambda: random_tilted(0)),
              ("random boxes x10", lambda: random_boxes(10)), ("Cornell box 8x8", lambda: cornell_scene(8)),
              ("random boxes x20", lambda: random_boxes(20))]
    if args.quick:
        scenes = scenes[:3]
    if args.suzanne:
        scenes = [("Suzanne", suzanne)]
    cols = ("scene", "polygons", "vertices", "pieces", "made of skeleton VE cells", "unmatched", "in no V-cell",
            "VE_V",
            "NON_SILHOUETTE", "OWN", "SELF_OCCLUSION", "HORIZON", "INTERSECTION", "NO_GENERATOR", "CORNER",
            "corners joined", "corners on skeleton 0-cells", "VE cells cut",
            "loop corners through one 0-cell", "rays agree", "build s", "vertex cells s")
    print("| " + " | ".join(cols) + " |")
    print("|" + "|".join(["---"] + ["---:"] * (len(cols) - 1)) + "|")
    for name, make in scenes:
        scene = make()
        t = time.perf_counter()
        sk = core.build_skeleton(scene)
        t_build = time.perf_counter() - t
        t = time.perf_counter()
        some = np.unique(scene.mesh.start)[::args.every] if args.suzanne else None
        rep = sk.add_vertex_cells(scene, vertices=some)
        t_add = time.perf_counter() - t
        linked, total, _, _ = vcell_loop_corners(scene, sk)
        agree, rays = vertex_cell_rays(scene, sk)
        of = "" if some is None else f" (every {args.every}th vertex)"
        r = rep["by_reason"]
        row = (name, scene.n_faces, rep["vertices"], rep["half_cells"], rep["in_skeleton"], rep["unmatched_pieces"],
               rep["thin_pieces"], rep["cells_new"], r["NON_SILHOUETTE"], r["OWN"], r["SELF_OCCLUSION"], r["HORIZON"], r["INTERSECTION"], r["NO_GENERATOR"],
               rep["corners_new"], rep["corners_joined"], rep["corners_on_skeleton_lines"], rep["cells_cut"],
               f"{linked:,} of {total:,}{of}", f"{agree:,} of {rays:,}{of}",
               f"{t_build:.2f}", f"{t_add:.2f}")
        print("| " + " | ".join(f"{x:,}" if isinstance(x, (int, np.integer)) else str(x) for x in row) + " |",
              flush=True)


if __name__ == "__main__":
    main()
