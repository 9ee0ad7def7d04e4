"""Install the add-on as a user does: build the zips, install the extension
into a throw-away user folder with Blender's own installer, enable it, and
run the operator; and install the legacy zip into Debian's Blender 3.4.
Both zips carry the native kernel for every platform, its C source and
LICENSE, and the installed copy finds its own platform's library.

Runs in a subprocess: ``BLENDER_USER_RESOURCES`` must be set before ``bpy``
is imported, so it cannot share the test process's ``bpy``."""

import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
import build_native  # noqa: E402  (standard library only; imports no bpy)

sys.path.pop(0)
platforms = build_native.platforms
HAS_KERNEL = os.path.isfile(platforms.SOURCE)
LIBRARIES = ["core/native/lib/" + platforms.library_name(tag) for tag in platforms.TARGETS]
NATIVE = LIBRARIES + ["core/native/roughness_kernel.c", "core/native/lib/build-info.json"]


def check_native_files(names, prefix=""):
    """The zip carries LICENSE and, once the kernel's source is in the
    package, the five libraries with the C source beside them."""
    assert prefix + "LICENSE" in names
    shipped = [prefix + n for n in NATIVE]
    if HAS_KERNEL:
        assert set(shipped) <= set(names), sorted(set(shipped) - set(names))
    else:
        assert not set(shipped) & set(names)
    # Only the five builds: no host cc or sanitizer build, no temporary file.
    lib_dir = prefix + "core/native/lib/"
    assert sorted(n for n in names if n.startswith(lib_dir)) == sorted(
        prefix + n for n in NATIVE if n.startswith("core/native/lib/") and HAS_KERNEL
    )


CHILD = textwrap.dedent(r"""
    import json, sys
    import bpy, numpy as np
    zip_path = sys.argv[1]
    out = {}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    res = bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo='user_default', enable_on_install=True)
    out["install"] = sorted(res)
    out["addons"] = sorted(a.module for a in bpy.context.preferences.addons)
    out["has_operator"] = hasattr(bpy.types, "MESH_OT_roughness_compute")
    bpy.ops.mesh.primitive_monkey_add()
    out["compute"] = sorted(bpy.ops.mesh.roughness_compute())
    me = bpy.context.object.data
    a = me.attributes.get("roughness")
    c = me.attributes.get("roughness_color")
    out["roughness"] = a and [a.domain, a.data_type, len(a.data)]
    out["color"] = c and [c.domain, c.data_type, len(c.data)]
    out["active_color"] = me.color_attributes.active_color.name
    values = np.empty(len(me.vertices), np.float32)
    a.data.foreach_get("value", values)
    out["max"] = float(values.max())
    s = bpy.context.scene.roughness
    out["last_vertices"] = s.compute_result.vertices
    out["n_vertices"] = len(me.vertices)
    # The add-on's own modules come from the installed copy, not the repo.
    out["module_files"] = sorted({m.__file__ for name, m in sys.modules.items()
                                  if name.endswith("mesh_roughness") and getattr(m, "__file__", None)})
    import importlib
    out["native"] = native_status(importlib.import_module(
        "bl_ext.user_default.mesh_roughness.core.native.platforms"))
    print("RESULT " + json.dumps(out))
""")

# Shared by both children: where the installed copy's library is, and what
# its version function answers when ctypes loads it.
NATIVE_STATUS = textwrap.dedent(r"""
    def native_status(platforms):
        import ctypes, os
        path = platforms.library_path()
        status = {"path": path, "exists": bool(path) and os.path.isfile(path),
                  "source": os.path.isfile(platforms.SOURCE),
                  # The shipped record names this very library and source.
                  "recorded": platforms.recorded_build() is not None}
        if status["exists"]:
            lib = ctypes.CDLL(path)
            fn = getattr(lib, "rk_version", None) or lib.roughness_kernel_version
            fn.restype = ctypes.c_int
            status["version"] = fn()
        return status
""")


def build_zips(dist):
    build = subprocess.run(
        [sys.executable, os.path.join(ROOT, "scripts", "build_addon.py"), "--dist", str(dist)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert build.returncode == 0, build.stdout + build.stderr
    return build


def check_installed_native(native, user):
    if not HAS_KERNEL:
        assert not native["source"] and not native["exists"]
        return
    assert native["source"]
    assert native["exists"] and native["path"].startswith(str(user)), native
    assert native["recorded"], native
    assert native["version"] > 0


def test_build_and_install_the_extension(tmp_path):
    pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")
    dist = tmp_path / "dist"
    build_zips(dist)
    zips = sorted(p.name for p in dist.iterdir())
    assert len(zips) == 2, zips
    ext_zip = next(p for p in dist.iterdir() if not p.name.endswith("-legacy.zip"))
    legacy_zip = next(p for p in dist.iterdir() if p.name.endswith("-legacy.zip"))
    with zipfile.ZipFile(ext_zip) as zf:
        names = zf.namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "core/roughness.py" in names and "core/colormap.py" in names
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)
    check_native_files(names)
    with zipfile.ZipFile(legacy_zip) as zf:
        legacy = zf.namelist()
    assert "mesh_roughness/__init__.py" in legacy
    assert all(n.startswith("mesh_roughness/") for n in legacy)
    check_native_files(legacy, "mesh_roughness/")

    user = tmp_path / "user"
    user.mkdir()
    script = tmp_path / "child.py"
    script.write_text(NATIVE_STATUS + CHILD)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    env.pop("PYTHONPATH", None)
    # The installed copy must find its own library, not the one CI points at.
    env.pop("ROUGHNESS_NATIVE_LIB", None)
    # Run from the temporary folder, so that the repo's package cannot be
    # imported by accident instead of the installed one.
    proc = subprocess.run(
        [sys.executable, str(script), str(ext_zip)],
        cwd=str(tmp_path),
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(lines[-1][len("RESULT ") :])
    assert out["install"] == ["FINISHED"]
    assert "bl_ext.user_default.mesh_roughness" in out["addons"]
    assert out["has_operator"]
    assert out["compute"] == ["FINISHED"]
    assert out["roughness"] == ["POINT", "FLOAT", out["n_vertices"]]
    assert out["color"] == ["POINT", "FLOAT_COLOR", out["n_vertices"]]
    assert out["active_color"] == "roughness_color"
    assert out["max"] > 0.0
    assert out["last_vertices"] == out["n_vertices"]
    assert out["module_files"] and all(f.startswith(str(user)) for f in out["module_files"])
    check_installed_native(out["native"], user)


LEGACY_CHILD = textwrap.dedent(r"""
    import importlib, json, os, sys
    import bpy
    zip_path, user = sys.argv[sys.argv.index("--") + 1:]
    os.environ["BLENDER_USER_SCRIPTS"] = user
    out = {"install": sorted(bpy.ops.preferences.addon_install(filepath=zip_path)),
           "enable": sorted(bpy.ops.preferences.addon_enable(module="mesh_roughness"))}
    out["module"] = importlib.import_module("mesh_roughness").__file__
    out["native"] = native_status(importlib.import_module("mesh_roughness.core.native.platforms"))
    print("RESULT " + json.dumps(out))
""")


def blender_binary():
    return os.environ.get("ROUGHNESS_BLENDER") or shutil.which("blender")


@pytest.mark.skipif(
    blender_binary() is None, reason="no blender binary on PATH (apt-get install blender python3-numpy)"
)
def test_legacy_zip_installs_in_the_blender_binary_with_its_library(tmp_path):
    """Debian's Blender 3.4 installs the legacy zip as the Preferences do,
    and the installed copy's library for this machine loads."""
    dist = tmp_path / "dist"
    build_zips(dist)
    legacy_zip = next(p for p in dist.iterdir() if p.name.endswith("-legacy.zip"))
    user = tmp_path / "scripts"
    user.mkdir()
    script = tmp_path / "legacy_child.py"
    script.write_text(NATIVE_STATUS + LEGACY_CHILD)
    env = dict(os.environ)
    for var in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "ROUGHNESS_NATIVE_LIB"):
        env.pop(var, None)
    # Debian's blender finds its Python (and python3-numpy) through PATH.
    binary = os.path.realpath(blender_binary())
    env["PATH"] = os.pathsep.join([os.path.dirname(binary), "/usr/bin", env.get("PATH", "")])
    proc = subprocess.run(
        [
            binary,
            "--background",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
            str(script),
            "--",
            str(legacy_zip),
            str(user),
        ],
        cwd=str(tmp_path),
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(lines[-1][len("RESULT ") :])
    assert out["install"] == ["FINISHED"] and out["enable"] == ["FINISHED"]
    assert out["module"].startswith(str(user))
    check_installed_native(out["native"], user)
