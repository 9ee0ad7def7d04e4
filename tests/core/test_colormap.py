"""The colour map (``blender_addon/core/colormap.py``): pure numpy, no bpy."""

import numpy as np
import pytest

from blender_addon.core.colormap import COLORMAP_STOPS, auto_range, colormap, roughness_colors, srgb_to_linear


def test_stops_run_from_dark_blue_to_red():
    assert COLORMAP_STOPS[0][1] == (0.0, 0.0, 0.5)
    assert COLORMAP_STOPS[-1][1] == (1.0, 0.0, 0.0)
    names = {(0.0, 1.0, 1.0): "cyan", (0.0, 1.0, 0.0): "green", (1.0, 1.0, 0.0): "yellow"}
    seen = [names[c] for _, c in COLORMAP_STOPS if c in names]
    assert seen == ["cyan", "green", "yellow"]
    np.testing.assert_allclose(colormap(np.array([0.0, 0.6, 1.0])), [[0, 0, 0.5], [0, 1, 0], [1, 0, 0]])


def test_range_clips_and_is_returned():
    colors, rng = roughness_colors(np.array([-1.0, 0.0, 0.5, 1.0, 9.0]), 0.0, 1.0)
    assert rng == (0.0, 1.0)
    assert colors.shape == (5, 4) and colors.dtype == np.float32
    np.testing.assert_allclose(colors[:, 3], 1.0)
    np.testing.assert_allclose(colors[0], colors[1])  # below vmin: dark blue
    np.testing.assert_allclose(colors[3], colors[4])  # above vmax: red
    np.testing.assert_allclose(colors[4, :3], [1, 0, 0])


def test_auto_range_uses_percentiles():
    values = np.r_[np.zeros(900), np.linspace(0.0, 1.0, 100), 1000.0]
    lo, hi = auto_range(values)
    assert lo == 0.0 and hi < 1.0  # the outlier does not squash the map
    _, rng = roughness_colors(values)
    assert rng == (lo, hi)
    assert auto_range(values, (0.0, 100.0)) == (0.0, 1000.0)
    with pytest.raises(ValueError):
        auto_range(values, (50.0, 10.0))


def test_degenerate_and_non_finite_values():
    colors, rng = roughness_colors(np.zeros(4))
    assert rng == (0.0, 0.0)
    np.testing.assert_allclose(colors[:, :3], np.tile([0, 0, 0.5], (4, 1)))
    colors, _ = roughness_colors(np.array([0.0, np.nan, 1.0]), 0.0, 1.0)
    np.testing.assert_allclose(colors[1, :3], [0.5, 0.5, 0.5])
    colors, rng = roughness_colors(np.array([]))
    assert colors.shape == (0, 4) and rng == (0.0, 0.0)


def test_linear_output_is_srgb_decoded():
    srgb, _ = roughness_colors(np.array([0.1, 0.5, 0.9]), 0.0, 1.0)
    lin, _ = roughness_colors(np.array([0.1, 0.5, 0.9]), 0.0, 1.0, linear=True)
    np.testing.assert_allclose(lin[:, :3], srgb_to_linear(srgb[:, :3]), rtol=1e-6)
    assert srgb_to_linear(0.5) == pytest.approx(0.21404, abs=1e-4)
    np.testing.assert_allclose(srgb_to_linear(np.array([0.0, 1.0])), [0.0, 1.0])
