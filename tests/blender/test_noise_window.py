"""Masking Noise from a real Blender 3.4 window under Xvfb
(``noise_in_window.py``): with Suzanne framed and the sidebar open, the
copy lands beside the original at its size, and both are on screen outside
the sidebar (the view widened to take them in).

Skipped without a blender binary or xvfb-run."""

import json
import os

import pytest
from test_blender_binary import needs_window, run, windowed_blender

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "noise_in_window.py")


@needs_window
def test_the_noisy_copy_lands_in_view_beside_the_original(tmp_path):
    result = tmp_path / "noise.json"
    cmd = windowed_blender(SCRIPT, "--result", str(result), "--output", str(tmp_path / "noise.png"))
    code, log = run(cmd, str(tmp_path), timeout=600)
    assert result.is_file(), log[-6000:]
    out = json.loads(result.read_text())
    assert out["original_before"]["inside"], out
    assert out["copy"]["inside"] and out["original"]["inside"], out
    # Side by side on screen, the copy on the left, same size, not overlapping.
    copy, original = out["copy"], out["original"]
    assert copy["x"][1] < original["x"][0]
    assert copy["x"][1] - copy["x"][0] == pytest.approx(original["x"][1] - original["x"][0], rel=0.02)
    assert copy["y"] == pytest.approx(original["y"], abs=2.0)
    assert out["view_distance_after"] > out["view_distance_before"]  # widened: framed, the copy would not fit
