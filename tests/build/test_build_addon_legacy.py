"""``scripts/build_addon.py --legacy-only`` on a fresh clone without zig: the
committed sources (copied to a folder with no ``.venv`` and no built
libraries) give a legacy zip with the C source and no prebuilt library, and
say so; the unpacked zip builds its own machine's library with ``cc``; a
failed build leaves no empty ``dist/``."""

import importlib.util
import os
import shutil
import subprocess
import sys
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "blender_addon", "core", "native"))
import platforms  # noqa: E402  (the file alone: no numpy, no bpy)

sys.path.pop(0)

HOST = platforms.host_tag()

pytestmark = [
    pytest.mark.skipif(sys.version_info < (3, 11), reason="build_addon.py reads the manifest with tomllib (3.11+)"),
    pytest.mark.skipif(
        bool(os.environ.get("ZIG")) or importlib.util.find_spec("ziglang") is not None,
        reason="this Python has zig (ziglang or $ZIG): the no-zig path is not what it would take",
    ),
    pytest.mark.skipif(not os.path.isfile(platforms.SOURCE), reason="no native kernel source yet"),
]


@pytest.fixture
def clone(tmp_path):
    """The repository's committed kind of tree: sources, scripts and LICENSE,
    without .venv and without the libraries a checkout builds for itself."""
    root = tmp_path / "clone"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "lib")
    shutil.copytree(os.path.join(ROOT, "blender_addon"), root / "blender_addon", ignore=ignore)
    shutil.copytree(os.path.join(ROOT, "scripts"), root / "scripts", ignore=ignore)
    shutil.copy(os.path.join(ROOT, "LICENSE"), root / "LICENSE")
    return root


def build(clone, **env):
    environ = {k: v for k, v in os.environ.items() if k not in ("ZIG", "ROUGHNESS_NATIVE_LIB")}
    environ.update(env)
    return subprocess.run(
        [sys.executable, str(clone / "scripts" / "build_addon.py"), "--legacy-only"],
        cwd=str(clone),
        env=environ,
        capture_output=True,
        text=True,
        timeout=300,
    )


def zip_names(clone):
    zips = sorted((clone / "dist").glob("*-legacy.zip"))
    assert len(zips) == 1, zips
    with zipfile.ZipFile(zips[0]) as zf:
        return zips[0], zf.namelist()


def test_without_zig_the_legacy_zip_has_the_source_and_says_it_has_no_library(clone, tmp_path):
    proc = build(clone)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "carries NO prebuilt native library" in proc.stdout and "pip install ziglang" in proc.stdout
    path, names = zip_names(clone)
    assert proc.stdout.strip().splitlines()[-1] == str(path)
    assert not any("/core/native/lib/" in n for n in names)
    for name in ("__init__.py", "core/native/roughness_kernel.c", "core/native/platforms.py", "LICENSE"):
        assert "mesh_roughness/" + name in names
    assert not any(n.endswith("blender_manifest.toml") for n in names)


@pytest.mark.skipif(HOST is None or shutil.which(os.environ.get("CC", "cc")) is None, reason="needs cc")
def test_the_unpacked_zip_builds_its_own_library_with_cc(clone, tmp_path):
    """What an installed copy does the first time it computes: the loader,
    finding the source and no library, builds this machine's with cc."""
    pytest.importorskip("numpy")
    assert build(clone).returncode == 0
    path, _ = zip_names(clone)
    out = tmp_path / "addons"
    with zipfile.ZipFile(path) as zf:
        zf.extractall(out)
    code = "from mesh_roughness.core import native; print(native.available())"
    environ = {k: v for k, v in os.environ.items() if k != "ROUGHNESS_NATIVE_LIB"}
    environ["PYTHONPATH"] = str(out)
    proc = subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().startswith("(True"), proc.stdout
    assert (out / "mesh_roughness" / "core" / "native" / "lib" / platforms.library_name(HOST)).is_file()


def test_a_failed_build_leaves_no_empty_dist(clone):
    # Without bpy (and so without blender_ext.py) the extension cannot be built.
    if importlib.util.find_spec("bpy") is not None:
        pytest.skip("this Python has bpy, so blender_ext.py is found")
    proc = subprocess.run(
        [sys.executable, str(clone / "scripts" / "build_addon.py")], cwd=str(clone), capture_output=True, text=True
    )
    assert proc.returncode != 0 and "blender_ext.py not found" in proc.stderr
    assert not (clone / "dist").exists()
