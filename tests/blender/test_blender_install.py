"""Install the add-on as a user does: build the extension zip, install it
into a throw-away user folder with Blender's own installer, enable it, and
run the operator.

Runs in a subprocess: ``BLENDER_USER_RESOURCES`` must be set before ``bpy``
is imported, so it cannot share the test process's ``bpy``."""

import json
import os
import subprocess
import sys
import textwrap
import zipfile

import pytest

pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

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
    print("RESULT " + json.dumps(out))
""")


def test_build_and_install_the_extension(tmp_path):
    dist = tmp_path / "dist"
    build = subprocess.run(
        [sys.executable, os.path.join(ROOT, "scripts", "build_addon.py"), "--dist", str(dist)],
        capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    zips = sorted(p.name for p in dist.iterdir())
    assert len(zips) == 2, zips
    ext_zip = next(p for p in dist.iterdir() if not p.name.endswith("-legacy.zip"))
    legacy_zip = next(p for p in dist.iterdir() if p.name.endswith("-legacy.zip"))
    with zipfile.ZipFile(ext_zip) as zf:
        names = zf.namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "core/roughness.py" in names and "core/colormap.py" in names
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)
    with zipfile.ZipFile(legacy_zip) as zf:
        legacy = zf.namelist()
    assert "mesh_roughness/__init__.py" in legacy
    assert all(n.startswith("mesh_roughness/") for n in legacy)

    user = tmp_path / "user"
    user.mkdir()
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    env.pop("PYTHONPATH", None)
    # Run from the temporary folder, so that the repo's package cannot be
    # imported by accident instead of the installed one.
    proc = subprocess.run([sys.executable, str(script), str(ext_zip)], cwd=str(tmp_path),
                          env=env, capture_output=True, text=True, timeout=300)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(lines[-1][len("RESULT "):])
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
