"""The project installs as a package, with one version everywhere it is written."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _pyproject_version():
    text = open(os.path.join(ROOT, "pyproject.toml"), encoding="utf-8").read()
    return re.search(r'^version\s*=\s*"([^"]+)"', text, re.M).group(1)


def test_one_version_in_pyproject_manifest_and_bl_info():
    version = _pyproject_version()
    manifest = open(os.path.join(ROOT, "blender_addon", "blender_manifest.toml"), encoding="utf-8").read()
    assert re.search(r'^version\s*=\s*"([^"]+)"', manifest, re.M).group(1) == version
    # bl_info is read without importing the add-on (which needs bpy to register).
    tree = ast.parse(open(os.path.join(ROOT, "blender_addon", "__init__.py"), encoding="utf-8").read())
    bl_info = next(
        ast.literal_eval(node.value)
        for node in tree.body
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "bl_info" for t in node.targets)
    )
    assert ".".join(map(str, bl_info["version"])) == version


def test_pip_install_gives_the_package_and_the_command(tmp_path):
    target = tmp_path / "site"
    leftovers = ("build", "mesh_roughness.egg-info")
    before = {name for name in leftovers if os.path.lexists(os.path.join(ROOT, name))}
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--disable-pip-version-check",
            "--target",
            str(target),
            ROOT,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert (target / "blender_addon" / "core" / "__init__.py").is_file()
    # The build leaves no second copy of the sources in the checkout (packaging/build_backend.py).
    assert {name for name in leftovers if os.path.lexists(os.path.join(ROOT, name))} == before
    # Every source of the kernel is installed, so that the installed copy can build its library.
    native_dir = os.path.join(ROOT, "blender_addon", "core", "native")
    sources = {f for f in os.listdir(native_dir) if f.endswith((".c", ".h"))}
    assert sources and sources <= set(os.listdir(target / "blender_addon" / "core" / "native"))
    script = target / "bin" / "mesh-roughness"
    assert script.is_file()
    # From another folder, the installed package answers (not the checkout).
    env = dict(os.environ, PYTHONPATH=str(target))
    out = subprocess.run(
        [sys.executable, "-c", "import blender_addon.core as c; print(c.__file__)"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.stdout.strip().startswith(str(target)), out.stderr
    helped = subprocess.run(
        [sys.executable, str(script), "--help"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60
    )
    assert helped.returncode == 0 and "roughness" in helped.stdout, helped.stderr
