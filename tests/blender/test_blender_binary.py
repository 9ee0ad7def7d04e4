"""The add-on's tests inside a real Blender binary (Debian's 3.4 here): pytest
itself runs in Blender (``tests/blender/run.py``), on the same test files as
the bpy module, plus the legacy install (``test_blender_legacy_addon.py``) in
a Blender of its own; and the modal operator in a window under Xvfb.

Skipped when no ``blender`` is on PATH; ``ROUGHNESS_BLENDER`` can name
another binary.  Needs no ``bpy`` module in the Python running pytest."""

import os
import shutil
import signal
import subprocess

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
RUNNER = os.path.join(HERE, "run.py")


def blender_binary():
    return os.environ.get("ROUGHNESS_BLENDER") or shutil.which("blender")


def windowed_blender(script, *args):
    """The command that runs ``script`` (with ``args`` after ``--``) in a
    Blender with a window, on a virtual screen, with simulated events."""
    screen = ["xvfb-run", "-a", "-s", "-screen 0 1280x800x24"]
    return [
        *screen,
        blender_binary(),
        "--factory-startup",
        "--enable-event-simulate",
        "--python-exit-code",
        "1",
        "--python",
        script,
        "--",
        *args,
    ]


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
    proc = subprocess.Popen(
        cmd,
        cwd=cwd,
        env=blender_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail("timed out after %d s:\n%s" % (timeout, out[-6000:]))
    return proc.returncode, out


def run_pytest_in_blender(tmp_path, *pytest_args, timeout=900):
    cmd = [
        blender_binary(),
        "--background",
        "--factory-startup",
        "--python-exit-code",
        "1",
        "--python",
        RUNNER,
        "--",
        *pytest_args,
        "-q",
        "-rs",
        "--basetemp",
        str(tmp_path / "pytest"),
    ]
    return run(cmd, str(tmp_path), timeout=timeout)


NO_BINARY = "no blender binary on PATH (apt-get install blender python3-numpy python3-pytest)"


@pytest.mark.skipif(blender_binary() is None, reason=NO_BINARY)
def test_the_legacy_zip_installs_and_runs_in_the_real_binary(tmp_path):
    code, log = run_pytest_in_blender(tmp_path, "tests/blender/test_blender_legacy_addon.py")
    assert code == 0, log[-6000:]
    assert "3 passed" in log, log[-3000:]


@pytest.mark.skipif(blender_binary() is None, reason=NO_BINARY)
def test_the_add_on_tests_pass_in_the_real_binary(tmp_path):
    code, log = run_pytest_in_blender(
        tmp_path,
        "tests/blender/test_blender_operator.py",
        "tests/blender/test_blender_settings.py",
        "tests/blender/test_blender_masking.py",
        "tests/blender/test_blender_render.py",
        timeout=1500,
    )
    assert code == 0, log[-6000:]
    assert " passed" in log and " failed" not in log, log[-3000:]


MODAL_SCRIPT = os.path.join(HERE, "run_modal_in_blender.py")

#: The tests that drive a real Blender window (the binary under Xvfb).
needs_window = pytest.mark.skipif(
    blender_binary() is None or shutil.which("xvfb-run") is None,
    reason="needs a blender binary and xvfb-run (apt-get install xvfb) for a Blender with a window",
)


@needs_window
def test_modal_operator_in_a_window_progress_and_esc_cancel(tmp_path):
    import json

    result = tmp_path / "modal.json"
    cmd = windowed_blender(MODAL_SCRIPT, "--result", str(result))
    code, log = run(cmd, str(tmp_path), timeout=600)
    assert result.is_file(), log[-6000:]
    out = json.loads(result.read_text())
    assert out["errors"] == [] and out["exit"] == 0, out["errors"] or log

    full = out["runs"]["full"]
    assert full["invoke"] == ["RUNNING_MODAL"]  # a big mesh runs in the modal path
    assert full["written"] and full["has_result"] and full["max"] > 0.0
    assert full["active_color"] == "roughness_color"
    assert full["shading"] == ["SOLID", "VERTEX"]  # the view shows the colours
    samples = full["samples"]
    # The timer that samples job.fraction runs between the window's redraws;
    # on a loaded machine it fired once in the whole run (a CI run of
    # 2026-12-24: [0.7469]). A fraction above the start's 0 says the bar moved;
    # every sample after it must rise.
    assert samples and samples == sorted(samples) and samples[-1] > 0.0

    cancel = out["runs"]["cancel"]
    assert cancel["invoke"] == ["RUNNING_MODAL"]
    assert "esc_at" in cancel  # Esc was pressed mid-run
    assert cancel["unchanged"]  # ... and the map is the old one
    assert cancel["last_epsilon_percent"] == 1.0  # the stats are the old run's
