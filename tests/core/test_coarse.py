"""The coarse-mesh advice: its numbers clear the warning when followed, and
the batch's summary says what the add-on reports."""

import json
import os
import subprocess
import sys

import numpy as np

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


# --- issue 20, item 11: a box that is mostly empty ---------------------------


def _patch_and_far_triangle(n=20):
    v, f = shapes.grid(n)
    v = np.asarray(v, dtype=np.float64) / 100.0  # 1% of the box once the far triangle is there
    far = np.array([[1.0, 1.0, 1.0], [1.01, 1.0, 1.0], [1.0, 1.01, 1.0]])
    return np.vstack([v, far]), np.vstack([f, np.array([[0, 1, 2]]) + len(v)])


def test_a_mesh_that_fills_its_box_gets_no_empty_box_warning():
    from blender_addon.core.coarse import bulk_side, panel_lines, sparse_box_message

    v, _ = shapes.icosphere(3)
    assert bulk_side(v) > 0.9
    assert sparse_box_message(bulk_side(v), 0.01) == ""
    assert panel_lines(0.005, 0.01, bulk_side(v)) == []


def test_a_dense_patch_and_one_far_triangle_name_the_mostly_empty_box():
    from blender_addon.core.coarse import bulk_side, sparse_box_message, sparse_box_warning

    v, f = _patch_and_far_triangle()
    bulk = bulk_side(v)
    assert 0.005 < bulk < 0.02  # the patch: 1% of the box's side
    assert bulk_side(v[:-3]) > 0.9  # without the far triangle the patch fills its box
    text = sparse_box_message(bulk, 0.01)
    assert "relative to a box that is mostly empty" in text and "98% of the vertices" in text
    assert "remove the outlying parts" in text and "set epsilon to about 0.01%" in text
    assert sparse_box_warning("Patch", bulk, 0.01) == "Patch: " + text
    # The advice keeps epsilon's share of the part where the vertices are.
    assert "about 0.25%" in sparse_box_message(0.05, 0.05)


def test_the_panel_lines_say_both_cases_in_short_lines():
    from blender_addon.core.coarse import panel_lines

    coarse = panel_lines(0.035, 0.01)
    assert coarse[0] == "Edges > epsilon:" and "Subdivide twice," in coarse and coarse[-1] == "or Epsilon \u2265 3.5%"
    both = panel_lines(0.035, 0.01, 0.05)
    assert both[: len(coarse)] == coarse and "Box mostly empty:" in both
    assert all(len(line) <= 20 for line in both), both  # the sidebar's width
