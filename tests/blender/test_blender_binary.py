"""Run ``run_in_blender.py`` inside a real Blender binary (Debian's 3.4 in
CI): the add-on installed as a legacy add-on, then the operator's checks.

Skipped when no ``blender`` is on PATH; ``ROUGHNESS_BLENDER`` can name
another binary.  Needs no ``bpy`` module in the Python running pytest."""

import os
import shutil
import signal
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "run_in_blender.py")


def blender_binary():
    return os.environ.get("ROUGHNESS_BLENDER") or shutil.which("blender")


def blender_env():
    """The environment for the binary: it must find its own Python and
    numpy (Debian's blender looks for its Python on PATH, so a pyenv or venv
    Python first on PATH hides python3-numpy from it)."""
    env = dict(os.environ)
    for var in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYENV_VERSION"):
        env.pop(var, None)
    binary = os.path.realpath(blender_binary())
    env["PATH"] = os.pathsep.join([os.path.dirname(binary), "/usr/bin", env.get("PATH", "")])
    return env


def run(cmd, cwd, timeout):
    """Run ``cmd`` in its own process group, killed whole on timeout (so no
    Blender outlives the test), and return (returncode, stdout + stderr)."""
    proc = subprocess.Popen(cmd, cwd=cwd, env=blender_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail("timed out after %d s:\n%s" % (timeout, out[-6000:]))
    return proc.returncode, out


@pytest.mark.skipif(blender_binary() is None,
                    reason="no blender binary on PATH (apt-get install blender python3-numpy)")
def test_addon_in_the_real_blender_binary(tmp_path):
    cmd = [blender_binary(), "--background", "--factory-startup", "--python-exit-code", "1",
           "--python", SCRIPT]
    code, log = run(cmd, str(tmp_path), timeout=900)
    assert code == 0, log[-6000:]
    assert " checks, 0 failed" in log, log[-6000:]
    assert "ok   suzanne_attributes_equal_core" in log


MODAL_SCRIPT = os.path.join(HERE, "run_modal_in_blender.py")


@pytest.mark.skipif(blender_binary() is None or shutil.which("xvfb-run") is None,
                    reason="needs a blender binary and xvfb-run (apt-get install xvfb) "
                           "for a Blender with a window")
def test_modal_operator_in_a_window_progress_and_esc_cancel(tmp_path):
    import json

    result = tmp_path / "modal.json"
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x800x24", blender_binary(),
           "--factory-startup", "--enable-event-simulate", "--python-exit-code", "1",
           "--python", MODAL_SCRIPT, "--", "--result", str(result)]
    code, log = run(cmd, str(tmp_path), timeout=600)
    assert result.is_file(), log[-6000:]
    out = json.loads(result.read_text())
    assert out["errors"] == [] and out["exit"] == 0, out["errors"] or log

    full = out["runs"]["full"]
    assert full["invoke"] == ["RUNNING_MODAL"]      # a big mesh runs in the modal path
    assert full["written"] and full["has_result"] and full["max"] > 0.0
    assert full["active_color"] == "roughness_color"
    assert full["shading"] == ["SOLID", "VERTEX"]   # the view shows the colours
    samples = full["samples"]
    assert len(samples) >= 2 and samples == sorted(samples) and samples[-1] > samples[0]

    cancel = out["runs"]["cancel"]
    assert cancel["invoke"] == ["RUNNING_MODAL"]
    assert "esc_at" in cancel                          # Esc was pressed mid-run
    assert cancel["unchanged"]                          # ... and the map is the old one
    assert cancel["last_epsilon_percent"] == 1.0        # the stats are the old run's
