"""Invariance (issue 2, "Faithful to the paper", item 2; spec, Notation).

- Radii relative to maxdim: translation, uniform scaling and the rotations
  (and mirrors) that permute the axes keep the axis-aligned box's largest
  side D up to the scale, so they leave the roughness unchanged up to float
  error. A general rotation changes D, so it is not among them.
- Absolute radii (scene units): every rigid motion leaves it unchanged (C is
  then per scene unit, not per D, which a rotation would change).
- Re-ordering the vertices (faces remapped) re-orders the result the same way.

The mesh is the project's feature shape: sharp rims, a smooth side and a
noisy patch, so the roughness map is far from trivial.
"""

import numpy as np
import pytest

from blender_addon.core import compute_roughness, maxdim, shapes

EPS = 0.05
RHO = 0.025


def _rough_map_check(res):
    r = res.roughness
    assert np.all(np.isfinite(r))
    assert r.max() > 1.0  # observed ~14 on the noisy patch
    assert 0.05 < (r > 0).mean() < 0.95


@pytest.fixture(scope="module")
def shape():
    v, f, noisy = shapes.feature_shape(n=24, epsilon=EPS)
    return v, f, noisy


@pytest.fixture(scope="module")
def base(shape):
    v, f, noisy = shape
    res = compute_roughness(v, f, epsilon=EPS, curvature_radius=RHO)
    _rough_map_check(res)
    # The map is about the noise: the noisy patch is far rougher than the rest.
    assert res.roughness[noisy].mean() > 10 * res.roughness[~noisy].mean()
    return res


def _assert_same(got, expected):
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def _random_rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


# Signed permutations of the axes: quarter turns about x, y, z, a cyclic
# permutation (a third of a turn about the diagonal) and a mirror.
SIGNED_PERMUTATIONS = {
    "quarter_x": np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float),
    "quarter_y": np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float),
    "quarter_z": np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float),
    "half_z": np.array([[-1, 0, 0], [0, -1, 0], [0, 0, 1]], float),
    "cyclic": np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float),
    "mirror_x": np.array([[-1, 0, 0], [0, 1, 0], [0, 0, 1]], float),
}


# --------------------------------------------------------------------------- relative radii


def test_uniform_scaling_leaves_the_roughness_unchanged(shape, base):
    v, f, _ = shape
    res = compute_roughness(v * 3.7, f, epsilon=EPS, curvature_radius=RHO)
    assert res.maxdim == pytest.approx(3.7 * base.maxdim, rel=1e-12)
    assert res.epsilon == pytest.approx(3.7 * base.epsilon, rel=1e-12)
    _assert_same(res.roughness, base.roughness)
    _assert_same(res.curvature, base.curvature)
    _assert_same(res.curvature_smoothed, base.curvature_smoothed)
    np.testing.assert_allclose(res.smoothed_vertices, 3.7 * base.smoothed_vertices,
                               rtol=0, atol=1e-10 * res.maxdim)


def test_translation_leaves_the_roughness_unchanged(shape, base):
    v, f, _ = shape
    shift = np.array([12.5, -7.0, 3.25])
    res = compute_roughness(v + shift, f, epsilon=EPS, curvature_radius=RHO)
    assert res.maxdim == pytest.approx(base.maxdim, rel=1e-12)
    _assert_same(res.roughness, base.roughness)
    _assert_same(res.curvature, base.curvature)
    np.testing.assert_allclose(res.smoothed_vertices, base.smoothed_vertices + shift,
                               rtol=0, atol=1e-10 * res.maxdim)


@pytest.mark.parametrize("name", sorted(SIGNED_PERMUTATIONS))
def test_axis_permutations_leave_the_roughness_unchanged(shape, base, name):
    v, f, _ = shape
    q = SIGNED_PERMUTATIONS[name]
    assert abs(abs(np.linalg.det(q)) - 1) < 1e-15
    moved = v @ q.T
    assert maxdim(moved) == maxdim(v)  # the box is only relabelled
    res = compute_roughness(moved, f, epsilon=EPS, curvature_radius=RHO)
    _assert_same(res.roughness, base.roughness)
    _assert_same(res.curvature, base.curvature)
    _assert_same(res.curvature_smoothed, base.curvature_smoothed)
    np.testing.assert_allclose(res.smoothed_vertices, base.smoothed_vertices @ q.T,
                               rtol=0, atol=1e-10 * res.maxdim)


def test_general_rotation_changes_maxdim(shape):
    """Why relative radii are not invariant under every rotation: D changes."""
    v, _, _ = shape
    moved = v @ _random_rotation(11).T
    assert abs(maxdim(moved) / maxdim(v) - 1) > 0.05


# --------------------------------------------------------------------------- absolute radii


def _rigid(v, seed):
    q = _random_rotation(seed)
    shift = np.array([0.3, -1.2, 5.0])
    return v @ q.T + shift, q, shift


@pytest.fixture(scope="module")
def base_abs(shape, base):
    """The same radii as ``base``, given in scene units."""
    v, f, _ = shape
    res = compute_roughness(v, f, epsilon=base.epsilon, curvature_radius=base.curvature_radius,
                            absolute=True)
    assert res.epsilon == base.epsilon and res.curvature_radius == base.curvature_radius
    # With absolute radii C is per scene unit, with relative ones per maxdim: the
    # same map up to that unit, so that no rotation can change it through D.
    assert base.curvature_scale == base.maxdim
    assert res.curvature_scale == 1.0
    _assert_same(res.roughness * base.maxdim, base.roughness)
    _assert_same(res.curvature * base.maxdim, base.curvature)
    np.testing.assert_array_equal(res.smoothed_vertices, base.smoothed_vertices)
    return res


@pytest.mark.parametrize("seed", [3, 8])
def test_absolute_radii_any_rigid_motion_leaves_the_roughness_unchanged(shape, base_abs, seed):
    v, f, _ = shape
    moved, q, shift = _rigid(v, seed)
    assert abs(maxdim(moved) / maxdim(v) - 1) > 0.05  # a rotation that changes the box
    res = compute_roughness(moved, f, epsilon=base_abs.epsilon,
                            curvature_radius=base_abs.curvature_radius, absolute=True)
    _assert_same(res.roughness, base_abs.roughness)
    _assert_same(res.curvature, base_abs.curvature)
    _assert_same(res.curvature_smoothed, base_abs.curvature_smoothed)
    # The smoothed mesh moves with the mesh.
    np.testing.assert_allclose(res.smoothed_vertices, base_abs.smoothed_vertices @ q.T + shift,
                               rtol=0, atol=1e-10 * res.maxdim)


def test_absolute_radii_axis_permutation_and_translation_leave_the_roughness_unchanged(shape, base_abs):
    v, f, _ = shape
    moved = v @ SIGNED_PERMUTATIONS["quarter_y"].T + np.array([-4.0, 2.0, 9.5])
    res = compute_roughness(moved, f, epsilon=base_abs.epsilon,
                            curvature_radius=base_abs.curvature_radius, absolute=True)
    _assert_same(res.roughness, base_abs.roughness)


def test_absolute_radii_scale_with_the_model(shape, base_abs):
    """Absolute radii do not follow a scaling: twice the size with the same radii in
    scene units sees relatively finer detail, a different map."""
    v, f, _ = shape
    res = compute_roughness(2.0 * v, f, epsilon=base_abs.epsilon,
                            curvature_radius=base_abs.curvature_radius, absolute=True)
    assert np.all(np.isfinite(res.roughness))
    assert np.abs(res.roughness - base_abs.roughness / 2).max() > 0.05 * base_abs.roughness.max()


# --------------------------------------------------------------------------- vertex order


def _reorder(v, f, seed):
    """Shuffle the vertices (remapping the faces), the faces, and rotate each face's
    indices cyclically (which keeps its orientation)."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(v))  # new vertex k is old vertex perm[k]
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(v))
    f2 = inv[f]
    f2 = f2[rng.permutation(len(f2))]
    shift = rng.integers(0, 3, len(f2))
    f2 = np.take_along_axis(f2, (np.arange(3)[None, :] + shift[:, None]) % 3, axis=1)
    return v[perm], f2, perm


@pytest.mark.parametrize("absolute", [False, True], ids=["relative", "absolute"])
def test_vertex_order_permutes_the_result_the_same_way(shape, base, base_abs, absolute):
    v, f, _ = shape
    v2, f2, perm = _reorder(v, f, seed=5)
    assert not np.array_equal(perm, np.arange(len(v)))
    if absolute:
        kw = dict(epsilon=base.epsilon, curvature_radius=base.curvature_radius, absolute=True)
        base = base_abs
    else:
        kw = dict(epsilon=EPS, curvature_radius=RHO)
    res = compute_roughness(v2, f2, **kw)
    assert res.maxdim == base.maxdim
    _assert_same(res.roughness, base.roughness[perm])
    _assert_same(res.curvature, base.curvature[perm])
    _assert_same(res.average_curvature_smoothed, base.average_curvature_smoothed[perm])
    np.testing.assert_allclose(res.smoothed_vertices, base.smoothed_vertices[perm],
                               rtol=0, atol=1e-12 * base.maxdim)
