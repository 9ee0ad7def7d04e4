#!/usr/bin/env python3
"""Build the add-on zips into ``dist/``.

    python scripts/build_addon.py            # both zips
    python scripts/build_addon.py --legacy-only

Two zips come out:

- ``dist/mesh_roughness-<version>.zip``: the extension for Blender 4.2+
  (drag it onto Blender, or Edit > Preferences > Get Extensions > Install
  from Disk).  It is validated and built by ``blender_ext.py``, the tool
  that ships inside Blender and inside the ``bpy`` wheel, so the Python that
  runs this script needs ``bpy`` installed (or pass ``--blender-ext PATH``,
  or set ``BLENDER_EXT``).
- ``dist/mesh_roughness-<version>-legacy.zip``: the legacy add-on for
  Blender 3.x (Edit > Preferences > Add-ons > Install), with the package
  folder ``mesh_roughness/`` at the root of the zip.

Only the standard library is used here; ``bpy`` is never imported.
"""

import argparse
import fnmatch
import glob
import importlib.util
import os
import subprocess
import sys
import tomllib
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCE = os.path.join(ROOT, "blender_addon")
MANIFEST = os.path.join(SOURCE, "blender_manifest.toml")

# Left out of both zips (matched against names of files and folders).
EXCLUDE = ("__pycache__", "*.pyc", "*.pyo", ".*", "tests")
# Left out of the legacy zip only: a 4.2+ Blender would treat a zip with a
# manifest as an extension.
LEGACY_EXCLUDE = ("blender_manifest.toml",)


def read_manifest():
    with open(MANIFEST, "rb") as fh:
        return tomllib.load(fh)


def find_blender_ext(explicit=None):
    """Path of ``blender_ext.py``: ``explicit``, ``$BLENDER_EXT``, or the copy
    inside the installed ``bpy`` wheel (found without importing ``bpy``)."""
    for candidate in (explicit, os.environ.get("BLENDER_EXT")):
        if candidate:
            if not os.path.isfile(candidate):
                raise SystemExit("blender_ext.py not found at %s" % candidate)
            return candidate
    spec = importlib.util.find_spec("bpy")
    roots = []
    if spec is not None:
        roots += list(spec.submodule_search_locations or [])
        if spec.origin:
            roots.append(os.path.dirname(spec.origin))
    for root in roots:
        hits = sorted(glob.glob(os.path.join(
            root, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")))
        if hits:
            return hits[-1]
    return None


def _excluded(name, patterns):
    return any(fnmatch.fnmatch(name, p) for p in patterns)


def package_files(extra_exclude=()):
    """(absolute path, path relative to the package) of every file shipped."""
    patterns = EXCLUDE + tuple(extra_exclude)
    out = []
    for dirpath, dirnames, filenames in os.walk(SOURCE):
        dirnames[:] = sorted(d for d in dirnames if not _excluded(d, patterns))
        for name in sorted(filenames):
            if _excluded(name, patterns):
                continue
            path = os.path.join(dirpath, name)
            out.append((path, os.path.relpath(path, SOURCE)))
    return out


def build_legacy(dist, manifest):
    module = manifest["id"]
    path = os.path.join(dist, "%s-%s-legacy.zip" % (module, manifest["version"]))
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for src, rel in package_files(LEGACY_EXCLUDE):
            zf.write(src, "%s/%s" % (module, rel.replace(os.sep, "/")))
    return path


def build_extension(dist, manifest, blender_ext):
    path = os.path.join(dist, "%s-%s.zip" % (manifest["id"], manifest["version"]))
    # The builder honours [build] paths_exclude_pattern of the manifest.
    subprocess.run([sys.executable, blender_ext, "validate", SOURCE], check=True)
    if os.path.exists(path):
        os.remove(path)
    subprocess.run([sys.executable, blender_ext, "build", "--source-dir", SOURCE,
                    "--output-filepath", path], check=True)
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dist", default=os.path.join(ROOT, "dist"),
                        help="output folder (default: dist/ at the repository root)")
    parser.add_argument("--blender-ext", help="path of blender_ext.py")
    parser.add_argument("--legacy-only", action="store_true",
                        help="build only the legacy add-on zip (no bpy needed)")
    args = parser.parse_args(argv)

    manifest = read_manifest()
    dist = os.path.abspath(args.dist)
    os.makedirs(dist, exist_ok=True)
    built = [build_legacy(dist, manifest)]
    if not args.legacy_only:
        blender_ext = find_blender_ext(args.blender_ext)
        if blender_ext is None:
            raise SystemExit(
                "blender_ext.py not found: run this with a Python that has the bpy "
                "wheel installed, pass --blender-ext PATH, or use --legacy-only")
        built.append(build_extension(dist, manifest, blender_ext))
    for path in built:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
