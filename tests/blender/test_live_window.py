"""Live roughness in Debian's Blender 3.4: ``test_live.py`` inside the binary,
and with a window, under Xvfb (``live_in_window.py``), ten values of epsilon
50 ms apart on Armadillo.

Skipped without a blender binary, xvfb-run or the shared meshes."""

import json
import os

import pytest
from test_blender_binary import NO_BINARY, blender_binary, needs_window, run, run_pytest_in_blender, windowed_blender

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "live_in_window.py")
ARMADILLO = os.path.join(HERE, "..", "..", "..", "shared", "meshes", "armadillo.obj")

#: The poller's own longest stay on the main thread (reading arrays, writing
#: the map): the budget of a frame, with room for a loaded machine.
POLL_BUDGET_SECONDS = 0.1
#: How much longer than the same drag with Live off the event loop may stall:
#: Blender's own redraws of the view (software OpenGL here) are the baseline.
STALL_MARGIN_SECONDS = 1.0


@pytest.mark.skipif(blender_binary() is None, reason=NO_BINARY)
def test_the_live_tests_pass_in_the_real_binary(tmp_path):
    code, log = run_pytest_in_blender(tmp_path, "tests/blender/test_live.py", timeout=600)
    assert code == 0, log[-6000:]
    assert " passed" in log and " failed" not in log, log[-3000:]


@needs_window
@pytest.mark.skipif(
    not os.path.isfile(ARMADILLO),
    reason="../shared/meshes/armadillo.obj is absent (the sample meshes beside the checkout)",
)
def test_live_follows_ten_values_and_writes_only_the_last_in_a_window(tmp_path):
    result = tmp_path / "live.json"
    cmd = windowed_blender(SCRIPT, "--result", str(result), "--mesh", os.path.abspath(ARMADILLO))
    code, log = run(cmd, str(tmp_path), timeout=600)
    assert result.is_file(), log[-6000:]
    out = json.loads(result.read_text())
    print("live in a window:", json.dumps(out))
    assert out["errors"] == [] and out["exit"] == 0, out["errors"] or log[-6000:]
    assert out["vertices"] == 40002
    # Only the last value was written, and it is the core's map at that value.
    assert len(out["writes"]) == 1, out["writes"]
    assert out["writes"][0][1] == pytest.approx(out["last_value_percent"] / 100.0, rel=1e-5)  # float32
    assert out["final_equals_core"]
    assert out["final_epsilon_percent"] == pytest.approx(out["last_value_percent"], rel=1e-5)
    # The drag replaced running computations, where its values came faster
    # than a computation: on a busy host the window's main thread can set
    # them more slowly (one CI run: 0.36 s a map, the main thread's timers
    # 0.33 s apart). test_live.py's gated test checks the cancel itself.
    if out["drag_seconds"] / (out["drag_values"] - 1) < 0.5 * out["compute_seconds"]:
        assert out["cancelled"] >= 1, out
    assert out["longest_poll_seconds"] < POLL_BUDGET_SECONDS
    assert out["max_gap_seconds"] < out["baseline_max_gap_seconds"] + STALL_MARGIN_SECONDS
