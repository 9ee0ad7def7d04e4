"""The coarse-mesh advice: its numbers clear the warning when followed, and
the batch's summary says what the add-on reports."""

import json
import os
import subprocess
import sys

from blender_addon.core import compute_roughness, shapes
from blender_addon.core.coarse import coarse_advice, coarse_message, coarse_warning
from blender_addon.core.io import save_off

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_coarse_advice_clears_the_warning_when_followed():
    # Subdividing halves the edges; the advised levels bring them under epsilon.
    for mean_edge, eps in ((0.035, 0.01), (0.011, 0.01), (0.02, 0.01), (0.0201, 0.01)):
        levels, eps_percent = coarse_advice(mean_edge, eps)
        assert mean_edge / 2**levels <= eps < mean_edge / 2 ** (levels - 1)
        assert eps_percent / 100.0 >= mean_edge and eps_percent / 100.0 - mean_edge < 0.001
    assert coarse_advice(0.005, 0.01)[0] == 0


def test_coarse_warning_names_the_object_and_gives_both_ways_out():
    text = coarse_warning("Suzanne", 0.035, 0.01)
    assert text == "Suzanne: " + coarse_message(0.035, 0.01)
    assert "subdivide twice" in text and "at least 3.5%" in text and "tessellation" in text


def test_the_batch_summary_gives_the_same_advice(tmp_path):
    v, f = shapes.icosphere(2)  # 162 vertices: edges of about 15% of the box
    save_off(str(tmp_path / "coarse.off"), v, f)
    mean_edge = compute_roughness(v, f).mean_edge_length
    assert mean_edge > 0.01
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "blender_addon.cli",
            "roughness",
            str(tmp_path / "coarse.off"),
            "-o",
            str(out),
            "--formats",
            "npz",
        ],
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=ROOT),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with open(out / "summary.json") as fh:
        row = json.load(fh)["rows"][0]
    assert row["message"] == coarse_message(mean_edge, 0.01)
