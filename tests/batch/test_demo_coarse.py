"""The demo warns about a coarse mesh as the panel and the batch do: the same
line (core.coarse.coarse_warning), with the mean edge of the mesh it ran on."""

import os
from types import SimpleNamespace

import numpy as np
import pytest

from blender_addon import demo
from blender_addon.core.coarse import coarse_warning
from blender_addon.core.mesh import referenced_vertices
from blender_addon.core.shapes import icosphere

SHARED = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "..", "shared")


def state(vertices, faces):
    return SimpleNamespace(vertices=vertices, faces=faces, valid=referenced_vertices(len(vertices), faces))


def test_a_coarse_mesh_gets_the_panels_warning_with_its_numbers():
    v, f = icosphere(2)  # 162 vertices: the mean edge is about 15% of the box side
    lines = demo.coarse_warnings("ball", state(v, f), 0.01)
    assert len(lines) == 1
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    mean_edge = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).mean() / np.ptp(v, axis=0).max()
    assert lines[0] == coarse_warning("ball", mean_edge, 0.01)
    assert lines[0].startswith(
        "ball: the mean edge (%.2f%% of the box) is longer than epsilon (1.00%%)" % (100 * mean_edge)
    )
    # epsilon above the mean edge: no warning
    assert demo.coarse_warnings("ball", state(v, f), 1.01 * mean_edge) == []


def test_bimba_gets_the_warning_the_panel_and_the_batch_give():
    path = os.path.join(SHARED, "meshes", "bimba_original.off")
    if not os.path.isfile(path):
        pytest.skip("../shared/meshes/bimba_original.off is absent (the sample meshes beside the checkout)")
    from blender_addon.core.io import load_mesh

    v, f = load_mesh(path)
    (line,) = demo.coarse_warnings("bimba_original", state(v, f), 0.01)
    assert "the mean edge (1.84% of the box) is longer than epsilon (1.00%)" in line
    assert line.endswith("subdivide once, or set epsilon to at least 1.9%")
