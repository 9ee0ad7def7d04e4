"""Run ``run_in_blender.py`` inside a real Blender binary (Debian's 3.4 in
CI): the add-on installed as a legacy add-on, then the operator's checks.

Skipped when no ``blender`` is on PATH; ``ROUGHNESS_BLENDER`` can name
another binary.  Needs no ``bpy`` module in the Python running pytest."""

import os
import shutil
import subprocess

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "run_in_blender.py")


def blender_binary():
    return os.environ.get("ROUGHNESS_BLENDER") or shutil.which("blender")


@pytest.mark.skipif(blender_binary() is None,
                    reason="no blender binary on PATH (apt-get install blender python3-numpy)")
def test_addon_in_the_real_blender_binary(tmp_path):
    cmd = [blender_binary(), "--background", "--factory-startup", "--python-exit-code", "1",
           "--python", SCRIPT]
    env = dict(os.environ)
    # The binary must use its own Python and numpy, not the test venv's.
    for var in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV"):
        env.pop(var, None)
    proc = subprocess.run(cmd, cwd=str(tmp_path), env=env, capture_output=True, text=True,
                          timeout=900)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-6000:]
    assert " checks, 0 failed" in proc.stdout, log[-6000:]
    assert "ok   suzanne_attributes_equal_core" in proc.stdout
