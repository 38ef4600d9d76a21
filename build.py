#!/usr/bin/env python3
"""Build the installable extension zip: ``python build.py`` -> ``dist/<id>-<version>.zip``.

Steps:

1. Download the wheels that ``blender_manifest.toml`` lists under ``wheels`` with pip into
   ``wheels/`` (files already there are reused; ``wheels/`` is git-ignored).
2. Find Blender's own extension tool ``blender_ext.py`` inside the installed ``bpy`` package
   (``<bpy>/<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py``) without importing bpy.
3. ``blender_ext.py build``: one zip holding every platform's wheels (no ``--split-platforms``).
4. ``blender_ext.py validate`` on the zip.

Any failure exits non-zero with a message saying what went wrong. Needs only Python 3.11, pip
and ``pip install -r requirements.txt`` (for the bpy package that carries ``blender_ext.py``).
Set ``BLENDER_EXT`` to the path of a ``blender_ext.py`` to use another one.
"""

from __future__ import annotations

import glob
import importlib.util
import os
import pathlib
import subprocess
import sys
import tempfile
import tomllib
import zipfile

ROOT = pathlib.Path(__file__).resolve().parent
MANIFEST = ROOT / "blender_manifest.toml"
WHEELS_DIR = ROOT / "wheels"
DIST_DIR = ROOT / "dist"

# Blender 4.2 - 5.0 embed CPython 3.11; the bundled wheels must be built for it.
BLENDER_PYTHON_VERSION = "3.11"


class BuildError(RuntimeError):
    """A build step failed; the message says which and why."""


def _log(verbose: bool, msg: str) -> None:
    if verbose:
        print(f"[build] {msg}", flush=True)


def read_manifest(path: pathlib.Path = MANIFEST) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise BuildError(f"manifest not found: {path}") from None
    except tomllib.TOMLDecodeError as ex:
        raise BuildError(f"manifest {path} is not valid TOML: {ex}") from None


def parse_wheel_filename(filename: str) -> tuple[str, str, list[str]]:
    """``name-ver(-build)?-py-abi-plat.whl`` -> (distribution, version, [platform tags])."""
    stem = filename[:-len(".whl")] if filename.endswith(".whl") else None
    parts = stem.split("-") if stem else []
    if len(parts) not in (5, 6):
        raise BuildError(f"not a wheel file name following the spec: {filename!r}")
    return parts[0], parts[1], parts[-1].split(".")


def wheel_blender_platforms(filename: str) -> set[str]:
    """Blender platforms a wheel serves ("any" serves all), e.g. win_amd64 -> {"windows-x64"}."""
    found: set[str] = set()
    for tag in parse_wheel_filename(filename)[2]:
        if tag == "any":
            return {"any"}
        os_name = ("linux" if "linux" in tag else "windows" if tag.startswith("win") else
                   "macos" if tag.startswith("macosx") else tag)
        if tag.endswith("universal2"):
            found |= {f"{os_name}-x64", f"{os_name}-arm64"}
        elif tag.endswith(("x86_64", "amd64")):
            found.add(f"{os_name}-x64")
        elif tag.endswith(("arm64", "aarch64")):
            found.add(f"{os_name}-arm64")
        else:
            found.add(tag)
    return found


def check_wheel_coverage(manifest: dict) -> None:
    """Every declared platform must get a wheel of every bundled distribution."""
    platforms = manifest.get("platforms") or []
    by_dist: dict[str, set[str]] = {}
    for entry in manifest.get("wheels") or []:
        name = os.path.basename(entry)
        by_dist.setdefault(parse_wheel_filename(name)[0], set()).update(wheel_blender_platforms(name))
    for dist, served in sorted(by_dist.items()):
        if "any" in served:
            continue
        missing = [p for p in platforms if p not in served]
        if missing:
            raise BuildError(f"manifest lists no {dist} wheel for platform(s) {', '.join(missing)}")


def _wheel_is_readable(path: pathlib.Path) -> bool:
    try:
        with zipfile.ZipFile(path) as zf:
            return any(n.endswith(".dist-info/WHEEL") for n in zf.namelist())
    except (OSError, zipfile.BadZipFile):
        return False


def download_wheels(manifest: dict, *, verbose: bool = True) -> list[pathlib.Path]:
    """Make sure every wheel in the manifest exists under ROOT (download with pip if not)."""
    entries = manifest.get("wheels") or []
    if not entries:
        raise BuildError("manifest lists no wheels")
    result = []
    for entry in entries:
        target = (ROOT / entry).resolve()
        if target.parent != WHEELS_DIR:
            raise BuildError(f"wheel {entry!r} must live directly in ./wheels/")
        if target.is_file() and _wheel_is_readable(target):
            _log(verbose, f"cached   {target.name}")
            result.append(target)
            continue
        dist, version, plat_tags = parse_wheel_filename(target.name)
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
               "--disable-pip-version-check", "--python-version", BLENDER_PYTHON_VERSION]
        if plat_tags != ["any"]:
            for tag in plat_tags:
                cmd += ["--platform", tag]
        WHEELS_DIR.mkdir(exist_ok=True)
        # Download into a scratch dir and move the one expected file: an interrupted download
        # never leaves a half-written wheel in the cache, and a different file name (pip chose
        # another build) is an error, not a silent substitution.
        with tempfile.TemporaryDirectory(dir=WHEELS_DIR, prefix=".download-") as tmp:
            _log(verbose, f"download {target.name}")
            proc = subprocess.run(cmd + ["-d", tmp, f"{dist}=={version}"],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                raise BuildError(f"pip could not download {target.name}:\n"
                                 f"$ {' '.join(cmd)} -d {tmp} {dist}=={version}\n"
                                 f"{proc.stdout}{proc.stderr}")
            got = pathlib.Path(tmp) / target.name
            if not got.is_file():
                names = ", ".join(sorted(os.listdir(tmp))) or "nothing"
                raise BuildError(f"pip downloaded {names} instead of {target.name}; "
                                 f"fix the file name in {MANIFEST.name}")
            os.replace(got, target)
        result.append(target)
    return result


def find_blender_ext() -> pathlib.Path:
    """Path of Blender's ``blender_ext.py`` shipped inside the installed bpy package."""
    override = os.environ.get("BLENDER_EXT")
    if override:
        path = pathlib.Path(override)
        if not path.is_file():
            raise BuildError(f"BLENDER_EXT={override} does not exist")
        return path
    spec = importlib.util.find_spec("bpy")  # locates bpy without importing (starting) Blender
    if spec is None:
        raise BuildError("the bpy package is not installed; run: pip install -r requirements.txt")
    dirs = list(spec.submodule_search_locations or [])
    if not dirs and spec.origin:
        dirs = [os.path.dirname(spec.origin)]
    candidates = sorted(
        p for d in dirs
        for p in glob.glob(os.path.join(d, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")))
    if not candidates:
        raise BuildError(f"blender_ext.py not found under the bpy package in {dirs}")
    return pathlib.Path(candidates[-1])


def _run_blender_ext(blender_ext: pathlib.Path, args: list[str], what: str, verbose: bool) -> str:
    cmd = [sys.executable, str(blender_ext), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    output = (proc.stdout + proc.stderr).strip()
    if proc.returncode != 0:
        raise BuildError(f"blender_ext.py {what} failed (exit {proc.returncode}):\n"
                         f"$ {' '.join(cmd)}\n{output}")
    if output:
        for line in output.splitlines():
            _log(verbose, f"  {line}")
    return output


def build(verbose: bool = True) -> pathlib.Path:
    """Download wheels, build and validate the zip; return its path. Raises BuildError."""
    manifest = read_manifest()
    for key in ("id", "version"):
        if not manifest.get(key):
            raise BuildError(f"manifest has no {key!r}")
    check_wheel_coverage(manifest)
    download_wheels(manifest, verbose=verbose)

    blender_ext = find_blender_ext()
    _log(verbose, f"using {blender_ext}")

    DIST_DIR.mkdir(exist_ok=True)
    out = DIST_DIR / f"{manifest['id']}-{manifest['version']}.zip"
    if out.exists():
        out.unlink()  # a stale zip must never pass for a fresh one
    _run_blender_ext(blender_ext, ["build", "--source-dir", str(ROOT), "--output-filepath", str(out)],
                     "build", verbose)
    if not out.is_file():
        raise BuildError(f"blender_ext.py build reported success but {out} is missing")
    _run_blender_ext(blender_ext, ["validate", str(out)], "validate", verbose)
    _log(verbose, f"built {out} ({out.stat().st_size / 2**20:.1f} MiB)")
    return out


def main() -> int:
    try:
        path = build(verbose=True)
    except BuildError as ex:
        print(f"build.py: error: {ex}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
