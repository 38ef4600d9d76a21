"""End to end: the built extension, installed into a fresh user directory, bakes the same light
that Cycles converges to, corner by corner (issue 2, item 10, "end to end").

The heavy part runs in a subprocess (tests/cycles_oracle.py) so that BLENDER_USER_RESOURCES
takes effect before bpy starts and the install cannot leak into other tests. It

1. checks the units: Cycles' DIFFUSE/DIRECT bake of a plane under an unoccluded square light is
   E/pi of the closed form (Lambert's polygon formula);
2. installs dist/*.zip with bpy.ops.extensions.package_install_files and enables it;
3. builds the Cornell box (classic dimensions, 12x12 quads per wall, 4x4 per block side: 3,904
   corners, the same code as sample_blends/cornell_box.blend, coarser for CI time), runs
   bpy.ops.visibility.bake_direct_light(attribute_name='ExactDirect', domain='CORNER');
4. bakes Cycles four times (1024 spp, seeds 1-4, world removed) into FLOAT_COLOR CORNER attributes;
5. bakes each receiver alone (the "unoccluded twin") to measure Cycles' own error floor against
   the closed form at Cycles' real bake points (0.1 mm inside a triangle, see cycles_oracle).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
import cycles_oracle  # noqa: E402  (numpy-only at import time)

SAMPLES = 1024
SEEDS = (1, 2, 3, 4)  # four seeds: see cycles_oracle.compare for why not two


def _build_zip() -> Path:
    sys.path.insert(0, str(ROOT))
    try:
        import build
    finally:
        sys.path.remove(str(ROOT))
    return Path(build.build(verbose=False))


@pytest.fixture(scope="module")
def oracle(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cycles_oracle")
    zip_path = _build_zip()
    out = tmp / "oracle.json"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp / "blender_user"))
    cmd = [sys.executable, str(ROOT / "tests" / "cycles_oracle.py"), "--zip", str(zip_path),
           "--json", str(out), "--scene", "cornell", "--wall-segments", "12", "--box-segments", "4",
           "--samples", str(SAMPLES), "--seeds", *map(str, SEEDS)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0 or not out.exists():
        raise AssertionError(f"oracle subprocess failed ({proc.returncode}):\n"
                             f"{proc.stdout[-4000:]}\n{proc.stderr[-6000:]}")
    report = json.loads(out.read_text())
    _print_report(report)
    return report


def _print_report(r):
    c, cal, tw = r["comparison"], r["calibration"], r["twin"]
    print(f"\n[units] plane under a square light, {cal['corners']} corners, {cal['samples']} spp: "
          f"Cycles / (E/pi) = {cal['ratio_cycles_to_E_over_pi_mean']:.6f}, Cycles / E = "
          f"{cal['ratio_cycles_to_E_mean']:.6f}; exact bake vs closed form max rel {cal['exact_rel_error_max']:.2e}")
    print(f"[scene] {r['scene']}: {c['corners']} corners ({c['lit_corners']} lit), exact {r['exact_seconds']:.2f} s, "
          f"Cycles {SAMPLES} spp x{len(r['cycles_seconds'])}: {', '.join(f'{s:.2f}' for s in r['cycles_seconds'])} s")
    print(f"[twin]  Cycles vs closed form at its bake points: max rel {tw['cycles_rel_error_max']:.2e}, "
          f"rms {tw['cycles_rel_error_rms']:.2e} (at the vertices instead: max {tw['cycles_rel_error_max_if_compared_at_vertices']:.2e})")
    print(f"[diff]  (sum Cycles - sum exact) / sum exact = {c['relative_difference_of_sums']:+.3e}; "
          f"mean |rel diff| = {c['mean_abs_relative_difference']:.3e} (median {c['median_abs_relative_difference']:.3e}, "
          f"max {c['max_abs_relative_difference']:.3e}); mean signed rel diff {c['mean_signed_relative_difference']:+.3e}")
    print(f"[noise] Cycles per-bake noise / value over lit corners: median {c['median_noise_rel_lit']:.2e}, "
          f"max {c['max_noise_rel_lit']:.2e}; nudge effect rms {c['nudge_effect_rel_rms']:.2e}, max {c['nudge_effect_rel_max']:.2e}")
    print(f"[bound] |Cycles - (exact + nudge)| <= {c['z']:g} sigma + {c['floor_rel']:.2e} * exact + {c['abs_floor']:.1e}: "
          f"{c['corners_over_bound']} corners over ({c['corners_over_bound_at_contacts']} at contacts of "
          f"{c['contact_corners']}, {c['corners_over_bound_elsewhere']} elsewhere); rms z {c['rms_z']:.2f}, max z {c['max_z']:.1f}; "
          f"without the nudge: {c['corners_over_bound_without_nudge']} over")
    s = r.get("sensitivity_1pct")
    if s:
        print(f"[1 %]   the same test with exact x 1.01: sums {s['relative_difference_of_sums']:+.3e}, "
              f"{s['corners_over_bound']} corners over")
    for w in r["worst_corners"][:10]:
        print(f"        over: {w['object']} v{w['vertex']} at {w['position']} n={w['normal']}: exact {w['exact']:.6g}, "
              f"exact at bake point {w['exact_at_bake_point']:.6g}, Cycles {w['cycles_mean']:.6g} "
              f"(runs {', '.join(f'{x:.6g}' for x in w['cycles_runs'])}), bound {w['bound']:.2g}, z {w['z']:.1f}, "
              f"contact {w['contact']}")


def test_cycles_direct_diffuse_bake_is_irradiance_over_pi(oracle):
    cal = oracle["calibration"]
    # Cycles' own noise here is ~2e-4 per corner; its mean over 1024 corners is within 1e-4 of 1.
    assert abs(cal["ratio_cycles_to_E_over_pi_mean"] - 1.0) < 1e-3
    assert cal["exact_rel_error_max"] < 1e-5  # the installed bake on the same plane: closed form


def test_cycles_bake_points_are_modelled(oracle):
    # Unoccluded, every corner has a closed form; Cycles matches it at its nudged bake points to
    # its float32 precision, and visibly less well at the vertices themselves.
    tw = oracle["twin"]
    assert tw["cycles_rel_error_rms"] < 2e-4
    assert tw["cycles_rel_error_max"] < tw["cycles_rel_error_max_if_compared_at_vertices"]


def test_exact_bake_mean_relative_difference_to_cycles_below_half_percent(oracle):
    c = oracle["comparison"]
    assert abs(c["relative_difference_of_sums"]) < 5e-3
    assert abs(c["mean_signed_relative_difference"]) < 5e-3
    assert c["mean_abs_relative_difference"] < 5e-3
    assert c["corners_equal_to_unoccluded_closed_form"] > 0.5 * c["corners"]
    assert c["cycles_max_where_exact_zero"] == 0.0  # exact umbra / back-facing: Cycles has no light either


def test_exact_bake_within_cycles_noise_at_every_corner(oracle):
    c = oracle["comparison"]
    # Every corner, the contacts included (walls meeting the floor, blocks standing on it): once
    # Cycles' real bake point is accounted for (0.1 mm inside a triangle, cycles_oracle.compare),
    # Cycles and the exact bake agree there too; a corner over the bound is printed above with
    # both values and whether it is a contact.
    assert c["corners_over_bound"] == 0, oracle["worst_corners"]


def test_the_comparison_would_catch_a_one_percent_error(oracle):
    s = oracle["sensitivity_1pct"]
    assert abs(s["relative_difference_of_sums"]) > 5e-3 or s["mean_abs_relative_difference"] > 5e-3
    assert s["corners_over_bound"] > 0.5 * oracle["comparison"]["lit_corners"]


# --------------------------------------------------------------------------- statistics alone


def _synthetic(rng, n=4000, noise=1e-3):
    pos = np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 1, n), np.zeros(n)])
    nor = np.tile([0.0, 0.0, 1.0], (n, 1))
    truth = 0.5 + 0.3 * pos[:, 0]
    sigma = noise * truth * (1 + 4 * (pos[:, 1] > 0.5))  # two noise levels, as lit vs penumbra
    runs = truth + sigma * rng.standard_normal((2, n))
    return truth, runs, pos, nor, np.zeros(n, int)


def test_compare_accepts_the_truth_and_rejects_one_percent():
    rng = np.random.default_rng(7)
    truth, runs, pos, nor, obj = _synthetic(rng)
    ok = cycles_oracle.compare(truth, runs, pos, nor, obj)
    assert ok["corners_over_bound"] <= 2  # 5 sigma with a pooled two-draw sigma: a rare chance hit
    off = cycles_oracle.compare(truth * 1.01, runs, pos, nor, obj)
    assert off["corners_over_bound"] > 0.5 * len(truth)
    assert abs(off["relative_difference_of_sums"] + 0.0099) < 1e-3


def test_closed_form_matches_a_point_under_a_square():
    # Lambert's polygon formula against the irradiance integral (cos * cos / r^2 over the light's
    # area) summed on a fine grid, for a point on the axis and for the half clipped by a horizon.
    a, h = 1.0, 0.7
    square = np.array([[-a / 2, -a / 2, h], [a / 2, -a / 2, h], [a / 2, a / 2, h], [-a / 2, a / 2, h]])
    e = cycles_oracle.polygon_irradiance(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), square)[0]
    u = (np.arange(2000) + 0.5) / 2000 * a - a / 2
    X, Y = np.meshgrid(u, u)
    r2 = X ** 2 + Y ** 2 + h ** 2
    brute = (h * h / r2 ** 2).sum() * (a / 2000) ** 2  # cos_r cos_l / r^2 dA
    assert abs(e - brute) < 1e-6 * brute
    clipped = cycles_oracle.clipped_polygon_irradiance(np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]]),
                                                       square, np.array([0.0, 0.0, -1.0]))[0]
    half = (X > 0)
    brute_x = (np.where(half, X * h / r2 ** 2, 0.0)).sum() * (a / 2000) ** 2
    assert abs(clipped - brute_x) < 1e-5 * brute_x
