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

Both carry the native kernel for every platform (one zip for all: see the
README's "In Blender" section): the zig-built libraries in
``core/native/lib/``, their C source beside them in ``core/native/``, and
``LICENSE``.  Libraries that are missing, stale or not zig builds are built
first with ``scripts/build_native.py``; if that fails, no zip is made (and
no empty ``dist/`` is left).  ``--legacy-only`` where zig cannot be had (no
``ziglang`` and no ``.venv`` to install it into, as on a fresh clone) makes
a zip without prebuilt libraries and says so: an installed copy then builds
its own machine's library with ``cc`` from the source it carries, or runs on
numpy.

Only the standard library is used here; ``bpy`` is never imported.
"""

import argparse
import fnmatch
import glob
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile

import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCE = os.path.join(ROOT, "blender_addon")
MANIFEST = os.path.join(SOURCE, "blender_manifest.toml")
LICENSE = os.path.join(ROOT, "LICENSE")
# The libraries are added from the build's list, not from whatever the folder holds.
LIB_REL = os.path.join("core", "native", "lib")


def _load_build_native():
    spec = importlib.util.spec_from_file_location("_build_native", os.path.join(ROOT, "scripts", "build_native.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


build_native = _load_build_native()
platforms = build_native.platforms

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
        hits = sorted(glob.glob(os.path.join(root, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")))
        if hits:
            return hits[-1]
    return None


def _excluded(name, patterns):
    return any(fnmatch.fnmatch(name, p) for p in patterns)


def zig_obtainable():
    """True when zig runs here or ``build_native.py`` can pip-install it (into .venv)."""
    return build_native.find_zig() is not None or build_native._venv_python() is not None


def native_files(build=True, host_only_fallback=False):
    """(absolute path, path relative to the package) of the zig-built
    libraries of every platform and their build record, built first where
    missing or stale.  Empty, with a note, while the package has no kernel
    source at all.

    ``host_only_fallback`` (the legacy zip): where zig cannot be had, no
    library at all, said plainly.  The zip carries the C source, so an
    installed copy builds its own machine's library with ``cc`` when it first
    loads the kernel (as a source checkout does), and runs on numpy where
    there is no ``cc``.  (A ``cc`` build here would be no help elsewhere: it
    needs this machine's glibc, which ``build_native.py`` refuses to ship.)"""
    if not os.path.isfile(platforms.SOURCE):
        print(
            "note: %s does not exist yet: the zips carry no native kernel" % os.path.relpath(platforms.SOURCE, ROOT),
            flush=True,
        )
        return []
    problems = build_native.zig_build_problems()
    if problems and host_only_fallback and not zig_obtainable():
        print(
            "note: no zig here, so the legacy zip carries NO prebuilt native library: an installed copy "
            "builds its own with cc the first time it computes (from the C source it carries), or runs "
            "on numpy (the same maps, several times slower) where there is no cc. For every platform's "
            "library: pip install ziglang, then run this again.",
            flush=True,
        )
        return []
    if problems and build:
        print("building the native libraries with zig first: " + "; ".join(problems.values()), flush=True)
        cmd = [
            build_native.python_executable(),
            os.path.join(ROOT, "scripts", "build_native.py"),
            "--source",
            platforms.SOURCE,
            "--out",
            platforms.LIB_DIR,
            "--target",
            *problems,
        ]
        subprocess.run(cmd)
        problems = build_native.zig_build_problems()
    if problems:
        raise SystemExit(
            "no zip made: it must carry the zig builds of %s for all %d platforms, and %s. "
            "Build them with `python scripts/build_native.py --all` (needs the ziglang package: "
            "pip install ziglang), or build the legacy zip alone with --legacy-only, which "
            "without zig carries no prebuilt library."
            % (os.path.relpath(platforms.SOURCE, ROOT), len(platforms.TARGETS), "; ".join(problems.values()))
        )
    names = [platforms.library_name(tag) for tag in platforms.TARGETS]
    return [
        (os.path.join(platforms.LIB_DIR, name), os.path.join(LIB_REL, name))
        for name in names + [build_native.BUILD_INFO]
    ]


def shipped_files(extra_exclude=(), native=None):
    """Every file of a zip: the package's sources, the native libraries
    (``native``, default ``native_files()``) and LICENSE."""
    native = native_files() if native is None else native
    return package_files(extra_exclude) + native + [(LICENSE, "LICENSE")]


def package_files(extra_exclude=()):
    """(absolute path, path relative to the package) of every source file shipped."""
    patterns = EXCLUDE + tuple(extra_exclude)
    out = []
    for dirpath, dirnames, filenames in os.walk(SOURCE):
        dirnames[:] = sorted(
            d
            for d in dirnames
            if not _excluded(d, patterns) and os.path.relpath(os.path.join(dirpath, d), SOURCE) != LIB_REL
        )
        for name in sorted(filenames):
            if _excluded(name, patterns):
                continue
            path = os.path.join(dirpath, name)
            out.append((path, os.path.relpath(path, SOURCE)))
    return out


def build_legacy(dist, manifest, files=None):
    module = manifest["id"]
    path = os.path.join(dist, "%s-%s-legacy.zip" % (module, manifest["version"]))
    files = shipped_files(LEGACY_EXCLUDE) if files is None else files
    os.makedirs(dist, exist_ok=True)
    tmp = path + ".tmp"
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for src, rel in files:
            zf.write(src, "%s/%s" % (module, rel.replace(os.sep, "/")))
    os.replace(tmp, path)
    return path


def build_extension(dist, manifest, blender_ext, files=None):
    path = os.path.join(dist, "%s-%s.zip" % (manifest["id"], manifest["version"]))
    files = shipped_files() if files is None else files
    os.makedirs(dist, exist_ok=True)
    # blender_ext.py zips a folder: give it one that holds exactly what
    # ships (the repo's lib/ folder may also hold a host cc build).
    with tempfile.TemporaryDirectory(prefix="build_addon-") as stage:
        for src, rel in files:
            os.makedirs(os.path.dirname(os.path.join(stage, rel)), exist_ok=True)
            shutil.copy2(src, os.path.join(stage, rel))
        # The builder honours [build] paths_exclude_pattern of the manifest.
        subprocess.run([sys.executable, blender_ext, "validate", stage], check=True)
        if os.path.exists(path):
            os.remove(path)
        subprocess.run(
            [sys.executable, blender_ext, "build", "--source-dir", stage, "--output-filepath", path], check=True
        )
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--dist", default=os.path.join(ROOT, "dist"), help="output folder (default: dist/ at the repository root)"
    )
    parser.add_argument("--blender-ext", help="path of blender_ext.py")
    parser.add_argument("--legacy-only", action="store_true", help="build only the legacy add-on zip (no bpy needed)")
    args = parser.parse_args(argv)

    manifest = read_manifest()
    # dist/ is made only when a zip is written into it: a failed build leaves no empty folder.
    dist = os.path.abspath(args.dist)
    blender_ext = None
    if not args.legacy_only:
        blender_ext = find_blender_ext(args.blender_ext)
        if blender_ext is None:
            raise SystemExit(
                "blender_ext.py not found: run this with a Python that has the bpy "
                "wheel installed, pass --blender-ext PATH, or use --legacy-only"
            )
    native = native_files(host_only_fallback=args.legacy_only)
    built = [build_legacy(dist, manifest, shipped_files(LEGACY_EXCLUDE, native))]
    if blender_ext:
        built.append(build_extension(dist, manifest, blender_ext, shipped_files((), native)))
    for path in built:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
