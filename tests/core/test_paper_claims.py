"""The paper's claims, on meshes the project generates (they run on a fresh clone).

- Paper §4 / Figure 5 (spec §3): the adaptive smoothing, and so the roughness, does not
  depend on the mesh resolution where the edges are shorter than epsilon;
  plain Laplacian smoothing with a fixed iteration count does.
- Paper §5 / Figure 1 (spec §4): rough regions are told apart from sharp edges and smooth
  parts.
"""

import numpy as np
import pytest

from blender_addon.core import MeshTopology, adaptive_smoothing, compute_roughness, laplacian_smoothing
from blender_addon.core.masking import classify_rough
from blender_addon.core.shapes import cube_sphere, displace, feature_shape, grid, noise_field


def classify(values):
    from blender_addon.core.masking import classify_rough

    return classify_rough(values)


def bumpy_patch(n):
    """A unit square with a round bumpy region: the same surface at any resolution.

    The bumps are a function of the position, of wavelength 0.12 and
    amplitude 0.015 (epsilon / 4 for epsilon = 0.06), fading out at the
    region's rim.
    """
    v, f = grid(n, 1.0)
    rr = np.hypot(v[:, 0], v[:, 1])
    v[:, 2] += 0.015 * noise_field(v, 0.12, seed=3) * np.clip((0.3 - rr) / 0.05, 0.0, 1.0)
    return v, f, rr < 0.25


def grid_match(coarse_n, fine_n, v_coarse, v_fine):
    """Index of the fine vertex at the same (x, y) as each coarse one (the grids nest)."""
    step = fine_n // coarse_n
    i = np.round((v_coarse[:, 0] + 0.5) * coarse_n).astype(int) * step
    j = np.round((v_coarse[:, 1] + 0.5) * coarse_n).astype(int) * step
    m = i * (fine_n + 1) + j
    assert np.allclose(v_fine[m, :2], v_coarse[:, :2])
    return m


@pytest.fixture(scope="module")
def two_resolutions():
    """The bumpy patch at 2,401 and 9,409 vertices; epsilon is 3 and 6 edge lengths."""
    out = {}
    for n in (48, 96):
        v, f, bumpy = bumpy_patch(n)
        out[n] = (v, f, bumpy, compute_roughness(v, f, epsilon=0.06, curvature_radius=0.03))
    return out


def test_roughness_independent_of_resolution(two_resolutions):
    vc, _, bumpy, rc = two_resolutions[48]
    vf, _, _, rf = two_resolutions[96]
    assert rc.mean_edge_length < 0.06 / 2 and not rc.coarse
    m = grid_match(48, 96, vc, vf)
    coarse, fine = rc.roughness, rf.roughness[m]
    assert np.corrcoef(coarse, fine)[0, 1] > 0.9
    assert np.corrcoef(coarse[bumpy], fine[bumpy])[0, 1] > 0.9
    # Not only correlated: the same level of roughness, and far above the flat part.
    assert fine[bumpy].mean() == pytest.approx(coarse[bumpy].mean(), rel=0.15)
    assert coarse[bumpy].mean() > 5 * coarse[~bumpy].mean()


def test_rough_cluster_same_at_both_resolutions(two_resolutions):
    vc, _, bumpy, rc = two_resolutions[48]
    vf, _, _, rf = two_resolutions[96]
    m = grid_match(48, 96, vc, vf)
    rough_c = classify(rc.roughness)
    rough_f = classify(rf.roughness)[m]
    assert (rough_c == rough_f).mean() > 0.9
    assert rough_c[bumpy].mean() > 0.8 and rough_f[bumpy].mean() > 0.8


@pytest.fixture(scope="module")
def smoothed_spheres():
    """A bumpy sphere (radius 1) at 6,146 and 24,578 vertices, smoothed both ways.

    epsilon = 0.16 (0.08 of the bounding box): about 3 edges of the coarse
    mesh and 6 of the fine one.
    """
    out = {}
    for n in (32, 64):
        v, f = cube_sphere(n)
        v = displace(v, f, v[:, 2] > 0.2, 0.04, 0.32, seed=2)
        topo = MeshTopology.build(len(v), f)
        out[n] = (v, f, adaptive_smoothing(topo, v, 0.16, 5), laplacian_smoothing(topo, v, 15))
    return out


def test_adaptive_smoothing_independent_of_resolution(smoothed_spheres):
    from blender_addon.core.distance import surface_distance

    _, fc, adaptive_c, laplace_c = smoothed_spheres[32]
    _, ff, adaptive_f, laplace_f = smoothed_spheres[64]
    eps = 0.16
    adaptive = surface_distance(adaptive_c, fc, adaptive_f, ff)
    laplace = surface_distance(laplace_c, fc, laplace_f, ff)
    # Nearly the same surface: a small fraction of epsilon apart.
    assert adaptive.max < 0.15 * eps
    assert adaptive.mean < 0.02 * eps
    # The paper's Figure 5: 15 Laplacian iterations flatten the coarse mesh far more.
    assert laplace.mean > 3 * adaptive.mean
    shrink = lambda v: 1.0 - np.linalg.norm(v, axis=1).mean()  # noqa: E731
    assert abs(shrink(adaptive_c) - shrink(adaptive_f)) < 0.01 * eps
    assert shrink(laplace_c) > 2 * shrink(laplace_f) > 0


@pytest.fixture(scope="module")
def feature():
    """Sharp rims, a smooth side, flat caps and a noisy patch (amplitude eps/4, wavelength eps)."""
    eps = 0.04
    v, f, noisy = feature_shape(n=64, epsilon=eps)
    return v, f, noisy, compute_roughness(v, f, epsilon=eps)


def test_rough_is_not_edge(feature):
    v, _, noisy, result = feature
    r = result.roughness
    rough = classify(r)
    assert rough[noisy].mean() >= 0.9
    assert rough[~noisy].mean() <= 0.05
    # The rims are sharp features: the curvature is high there, the roughness is not.
    radial = np.hypot(v[:, 0], v[:, 1])
    rim = (np.abs(np.abs(v[:, 2]) - 1.0) < 1e-9) & (radial > 0.999)
    assert rim.sum() > 100
    smooth_side = (radial > 0.999) & (np.abs(v[:, 2]) < 0.9) & ~noisy
    smooth_side &= np.abs(np.arctan2(v[:, 1], v[:, 0])) > 1.5
    assert np.median(result.curvature[rim]) > 5 * np.median(result.curvature[smooth_side])
    # The rims survive the smoothing (the noise does not): after it they
    # are still the most curved places.
    ac_s = result.average_curvature_smoothed
    assert np.median(ac_s[rim]) > max(np.median(ac_s[noisy]), 5 * np.median(ac_s[smooth_side]))
    assert np.percentile(r[rim], 95) < 0.1 * np.median(r[noisy])
    assert not rough[rim].any()


def test_roughness_zero_on_smooth_sphere():
    v, f = cube_sphere(24)
    r = compute_roughness(v, f, epsilon=0.06, curvature_radius=0.03).roughness
    noisy = displace(v, f, v[:, 2] > 0.5, 0.015 * 2, 0.06 * 2, seed=5)
    rn = compute_roughness(noisy, f, epsilon=0.06, curvature_radius=0.03).roughness
    assert r.max() < 0.05 * rn.max()


def test_demo_rims_are_not_rough_at_the_demos_settings():
    """The README's claim about the demo: its rims are not rough, on its own mesh and settings.

    At n = 48 (mean edge 2.1% of D, twice epsilon: the spec's coarse regime,
    the windows little more than the one-ring) every other rim vertex moved
    5 times farther in the smoothing than its neighbours, where the caps'
    grid meets the rim square on (0, 90, 180, 270 degrees): 56 of its 384 rim
    vertices came out rough. From n = 56 on no rim vertex is rough; the demo
    uses n = 112, the first n whose mean edge (0.92% of D) is under epsilon,
    so that it gives no coarse-mesh warning.
    """
    from blender_addon.demo import DEMO_SHAPE_N

    eps = 0.01  # the demo's --epsilon 1 (percent)
    v, f, noisy = feature_shape(DEMO_SHAPE_N, epsilon=eps)
    v = v.astype(np.float32).astype(np.float64)  # as the demo reads it back from Blender
    result = compute_roughness(v, f, epsilon=eps, curvature_radius=0.005)
    rough = classify_rough(result.roughness)
    assert result.mean_edge_length < eps  # the demo's mesh is not coarse: no warning
    radial = np.hypot(v[:, 0], v[:, 1])
    rim = (np.abs(np.abs(v[:, 2]) - 1.0) < 1e-6) & (radial > 1 - 1e-6)
    assert rim.sum() == 8 * DEMO_SHAPE_N
    assert not rough[rim].any()
    assert rough[noisy].mean() > 0.9
    assert rough[~noisy].mean() < 0.01
