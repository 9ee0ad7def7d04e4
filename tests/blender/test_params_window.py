"""The Epsilon field dragged in Debian's Blender 3.4 window under Xvfb, and the
Classify figures marked out of date after the map changes
(``params_in_window.py``; issue 21 items 12 and 5).

Skipped without a blender binary or xvfb-run."""

import json
import os

import pytest
from test_blender_binary import needs_window, run, windowed_blender

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "params_in_window.py")


@needs_window
def test_a_70_pixel_drag_moves_epsilon_by_about_one_percent_and_old_classes_go_stale(tmp_path):
    result = tmp_path / "params.json"
    code, log = run(windowed_blender(SCRIPT, "--result", str(result)), str(tmp_path), timeout=300)
    assert result.is_file(), log[-6000:]
    out = json.loads(result.read_text())
    print("params in a window:", json.dumps(out))
    assert out["errors"] == [], out["errors"]
    assert out["start"] == pytest.approx(2.0)
    # The field moved with the mouse (the tab and the field were found) ...
    assert out["values"][-1] < out["start"] and out["after_drag"] < out["start"] - 0.5
    # ... but not to the floor: with the soft range 0.1-5% it went to 0.1% (measured).
    assert out["after_drag"] > 0.5
    assert out["stale_before"] is None
    assert out["compute"] == ["FINISHED"] and out["stale_after"] == "Suzanne's map changed"
