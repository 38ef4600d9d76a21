"""`python build.py` makes a zip that Blender validates, installs, enables and can use.

The zip is built once per test session (wheels are cached in wheels/). Installing runs in a
fresh Python process with its own temporary BLENDER_USER_RESOURCES, because bpy state is
process-global and the user's own Blender setup must never be touched.
"""

from __future__ import annotations

import importlib.util
import json
import os
import pathlib
import subprocess
import sys
import tomllib
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXT_ID = "visibility_skeleton"
MODULE = f"bl_ext.user_default.{EXT_ID}"
PLATFORMS = ("linux-x64", "windows-x64", "macos-arm64")
OPERATORS = ("bake_direct_light", "show_visibility", "clear_overlays")


def _load_build_module():
    # Loaded by path under its own name: `build` could be PyPI's `build` package.
    spec = importlib.util.spec_from_file_location("vs_build_script", ROOT / "build.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def build_mod():
    return _load_build_module()


@pytest.fixture(scope="module")
def manifest():
    with open(ROOT / "blender_manifest.toml", "rb") as fh:
        return tomllib.load(fh)


@pytest.fixture(scope="module")
def zip_path(build_mod):
    path = build_mod.build(verbose=False)
    assert path.is_file(), path
    return path


def test_manifest_declares_the_extension(manifest):
    assert manifest["id"] == EXT_ID
    assert manifest["type"] == "add-on"
    assert manifest["blender_version_min"] == "4.2.0"
    assert sorted(manifest["platforms"]) == sorted(PLATFORMS)
    assert len(manifest["tagline"]) < 64 and manifest["tagline"][-1].isalnum()


def test_manifest_bundles_trimesh_and_embreex_for_every_platform_but_not_numpy(manifest, build_mod):
    wheels = [os.path.basename(w) for w in manifest["wheels"]]
    assert all(w.startswith(("./wheels/")) for w in manifest["wheels"])
    assert not any(w.lower().startswith("numpy") for w in wheels), "numpy is Blender's own"
    for dist in ("trimesh", "embreex"):
        served = set()
        for w in wheels:
            name, version, _ = build_mod.parse_wheel_filename(w)
            if name == dist:
                assert "cp311" in w or "py3-none-any" in w, f"{w} is not for CPython 3.11"
                served |= build_mod.wheel_blender_platforms(w)
        assert "any" in served or served >= set(PLATFORMS), f"{dist} wheels serve only {served}"


def test_zip_holds_the_package_and_all_wheels_and_no_development_files(zip_path, manifest):
    assert zip_path.parent == ROOT / "dist"
    with zipfile.ZipFile(zip_path) as zf:
        assert zf.testzip() is None
        names = set(zf.namelist())
    for required in ("blender_manifest.toml", "__init__.py", "core/__init__.py", "addon/__init__.py"):
        assert required in names, f"{required} missing from {zip_path.name}"
    for wheel in manifest["wheels"]:
        assert wheel.removeprefix("./") in names, f"{wheel} missing from {zip_path.name}"
    # Only the wheels the manifest lists, even if wheels/ holds stale ones.
    assert {n for n in names if n.startswith("wheels/")} == {w.removeprefix("./") for w in manifest["wheels"]}
    forbidden_dirs = ("tests/", "benchmarks/", "sample_blends/", "dist/", ".git/", ".ci/", ".pytest_cache/")
    for name in names:
        assert not name.startswith(forbidden_dirs), f"development file in zip: {name}"
        assert "__pycache__/" not in name and not name.endswith(".pyc"), name
        assert ".blend" not in name, f"blend file in zip: {name}"
        assert name not in ("build.py", "bake_sample.py", "requirements.txt", ".gitignore"), name


# Each script runs in a fresh interpreter with BLENDER_USER_RESOURCES pointing to a temporary dir
# and prints one "RESULT <json>" line.
_INSTALL_SCRIPT = r"""
import importlib, json, sys
import bpy, addon_utils

zip_path, module, operators = sys.argv[1], sys.argv[2], sys.argv[3].split(",")
out = {}
# A fresh user dir already has the "user_default" repository: no repo set-up is needed.
out["repos"] = [r.module for r in bpy.context.preferences.extensions.repos]
out["install"] = sorted(bpy.ops.extensions.package_install_files(
    filepath=zip_path, repo="user_default", enable_on_install=True))
out["enabled"] = list(addon_utils.check(module))
out["operators"] = {op: (op in dir(bpy.ops.visibility)) for op in operators}
out["idname"] = bpy.ops.visibility.bake_direct_light.idname() if out["operators"].get("bake_direct_light") else None
try:
    core = importlib.import_module(module + ".core")
    out["core"] = core.__file__
except Exception as ex:
    out["core"] = None
    out["core_error"] = repr(ex)
# Wheels are unpacked here; Blender removes them again when the extension is disabled.
out["site_packages"] = bpy.utils.user_resource(
    "EXTENSIONS", path=".local/lib/python{}.{}/site-packages".format(*sys.version_info[:2]))
print("RESULT " + json.dumps(out))
"""

# Uses the bundled wheels alone: Blender appends its wheel dir to sys.path *after* the
# interpreter's site-packages, so inside Blender the pip-installed trimesh/embreex would win.
_WHEELS_SCRIPT = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import numpy as np, embreex, trimesh
from trimesh.ray.ray_pyembree import RayMeshIntersector
box = trimesh.creation.box(extents=(2, 2, 2))
hit = RayMeshIntersector(box).intersects_first(np.array([[0, 0, 5.0]]), np.array([[0, 0, -1.0]]))
print("RESULT " + json.dumps({"embreex": embreex.__file__, "trimesh": trimesh.__file__, "hit": int(hit[0])}))
"""

# A new Blender session: enable the already installed extension, then disable it.
_DISABLE_SCRIPT = r"""
import json, sys
import bpy, addon_utils
module, operators = sys.argv[1], sys.argv[2].split(",")
addon_utils.enable(module, default_set=True)
enabled = list(addon_utils.check(module))
addon_utils.disable(module, default_set=True)
print("RESULT " + json.dumps({"enabled": enabled,
                              "left": [op for op in operators if op in dir(bpy.ops.visibility)]}))
"""


def _run(args, env, cwd, timeout=600):
    proc = subprocess.run(args, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    lines = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, (
        f"subprocess failed (exit {proc.returncode})\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}")
    return json.loads(lines[-1][len("RESULT "):]), proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def installed(zip_path, tmp_path_factory):
    """Install the zip headless into an empty Blender user dir, use its wheels, disable it."""
    user_dir = tmp_path_factory.mktemp("blender_user")
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user_dir))
    ops = ",".join(OPERATORS)
    result, log = _run([sys.executable, "-c", _INSTALL_SCRIPT, str(zip_path), MODULE, ops], env, user_dir)
    result["log"], result["user_dir"] = log, str(user_dir)
    site = pathlib.Path(result["site_packages"])
    result["unpacked"] = sorted(p.name for p in site.iterdir()) if site.is_dir() else []
    if "embreex" in result["unpacked"]:
        result["wheels"], _ = _run([sys.executable, "-c", _WHEELS_SCRIPT, str(site)], env, user_dir)
    if result["enabled"] == [True, True]:
        result["disable"], _ = _run([sys.executable, "-c", _DISABLE_SCRIPT, MODULE, ops], env, user_dir)
    return result


def test_headless_install_enables_the_extension_and_its_operators(installed):
    log = installed["log"]
    assert "user_default" in installed["repos"], installed["repos"]
    assert installed["install"] == ["FINISHED"], log
    assert installed["enabled"] == [True, True], f"extension not enabled:\n{log}"
    missing = [op for op, ok in installed["operators"].items() if not ok]
    assert not missing, f"operators not registered: {missing}\n{log}"
    assert installed["idname"] == "VISIBILITY_OT_bake_direct_light"
    assert installed["core"], f"{MODULE}.core does not import: {installed.get('core_error')}\n{log}"
    assert pathlib.Path(installed["core"]).is_relative_to(installed["user_dir"]), installed["core"]


def test_bundled_linux_wheels_are_unpacked_and_work_on_their_own(installed):
    unpacked = installed["unpacked"]
    assert "embreex" in unpacked and "trimesh" in unpacked, f"wheels not unpacked: {unpacked}"
    assert "numpy" not in unpacked, "numpy must come from Blender, not from the zip"
    site = pathlib.Path(installed["site_packages"])
    wheels = installed["wheels"]
    assert pathlib.Path(wheels["embreex"]).is_relative_to(site), wheels
    assert pathlib.Path(wheels["trimesh"]).is_relative_to(site), wheels
    assert wheels["hit"] >= 0, "bundled embreex found no hit on a box straight ahead"


def test_disabling_the_extension_unregisters_everything(installed):
    assert "disable" in installed, "extension was never enabled"
    assert installed["disable"]["enabled"] == [True, True]
    assert installed["disable"]["left"] == [], "unregister left operators behind"
