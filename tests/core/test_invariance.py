"""The roughness is invariant under the motions the spec's Notation names.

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
    np.testing.assert_allclose(res.smoothed_vertices, 3.7 * base.smoothed_vertices, rtol=0, atol=1e-10 * res.maxdim)


def test_translation_leaves_the_roughness_unchanged(shape, base):
    v, f, _ = shape
    shift = np.array([12.5, -7.0, 3.25])
    res = compute_roughness(v + shift, f, epsilon=EPS, curvature_radius=RHO)
    assert res.maxdim == pytest.approx(base.maxdim, rel=1e-12)
    _assert_same(res.roughness, base.roughness)
    _assert_same(res.curvature, base.curvature)
    np.testing.assert_allclose(res.smoothed_vertices, base.smoothed_vertices + shift, rtol=0, atol=1e-10 * res.maxdim)


def _quantisation_tolerance(v, f, offset, values):
    """How far the map may move when the input is moved far from the origin.

    At ``offset`` the coordinates are quantised to ``u = ulp(offset)``
    (1.2e-10 at 1e6). A dihedral angle ``beta ~ l / r`` over an edge of
    length ``l`` then moves by about ``u / l``, a relative change of
    ``u r / l^2``, and so does ``C``, its averages and ``R``: with
    ``r ~ D`` that is ``u D / l^2`` of the largest value. Ten times it.
    """
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edge = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).mean()
    u = np.spacing(float(np.abs(offset).max()))
    return 10.0 * u * maxdim(v) / edge**2 * np.abs(values).max() + 1e-9 * np.abs(values).max()


# Far away: a scan in survey coordinates (UTM: easting ~5e5, northing ~5e6)
# and translations up to 1e6. Before the degenerate-face tolerance followed
# the mesh's own box, every R was 0 from 1e5 on.
FAR = {
    "1e3": [1e3, 1e3, 1e3],
    "1e4": [-1e4, 0.0, 1e4],
    "1e5": [1e5, 1e5, -1e5],
    "1e6": [1e6, 1e6, 1e6],
    "utm": [5e5, 5e6, 120.0],
}


@pytest.mark.parametrize("name", sorted(FAR))
def test_far_translation_leaves_the_roughness_unchanged(shape, base, name):
    v, f, _ = shape
    shift = np.array(FAR[name])
    res = compute_roughness(v + shift, f, epsilon=EPS, curvature_radius=RHO)
    assert res.maxdim == pytest.approx(base.maxdim, rel=1e-9)
    for got, expected in (
        (res.roughness, base.roughness),
        (res.curvature, base.curvature),
        (res.curvature_smoothed, base.curvature_smoothed),
    ):
        tol = _quantisation_tolerance(v, f, shift, expected)
        assert tol < 1e-4 * np.abs(expected).max()  # the tolerance itself stays tight
        np.testing.assert_allclose(got, expected, rtol=0, atol=tol)
    np.testing.assert_allclose(
        res.smoothed_vertices, base.smoothed_vertices + shift, rtol=0, atol=1e3 * np.spacing(np.abs(shift).max())
    )


def test_a_far_loose_vertex_changes_nothing(shape, base):
    v, f, _ = shape
    far = np.concatenate([v, [[1e6, 0.0, 0.0]]])
    res = compute_roughness(far, f, epsilon=EPS, curvature_radius=RHO)
    assert res.maxdim == base.maxdim  # D is the box of the vertices the faces use
    assert res.roughness[-1] == 0.0
    _assert_same(res.roughness[:-1], base.roughness)
    _assert_same(res.curvature[:-1], base.curvature)


def test_a_far_loose_vertex_on_a_far_mesh(shape, base):
    v, f, _ = shape
    shift = np.array(FAR["utm"])
    far = np.concatenate([v + shift, [[-1e6, 0.0, 0.0]]])
    res = compute_roughness(far, f, epsilon=EPS, curvature_radius=RHO)
    np.testing.assert_allclose(
        res.roughness[:-1], base.roughness, rtol=0, atol=_quantisation_tolerance(v, f, shift, base.roughness)
    )
    np.testing.assert_allclose(res.smoothed_vertices[-1], far[-1], rtol=0, atol=0)


# Extreme scales: squared lengths overflow from about 1e154 and go
# subnormal below 1e-154. The computation runs on the positions scaled by an
# exact power of two, so the map is the same to round-off, and the lengths
# come back in the caller's units.
EXTREME = [1e80, 1e-80, 1e155, 1e-160, 1e300, 1e-300]


@pytest.mark.parametrize("factor", EXTREME, ids=[f"{x:g}" for x in EXTREME])
def test_extreme_scales_give_the_same_map(shape, base, factor):
    v, f, _ = shape
    res = compute_roughness(v * factor, f, epsilon=EPS, curvature_radius=RHO)
    _rough_map_check(res)
    _assert_same(res.roughness, base.roughness)
    _assert_same(res.curvature, base.curvature)
    assert res.maxdim == pytest.approx(factor * base.maxdim, rel=1e-12)
    assert res.epsilon == pytest.approx(factor * base.epsilon, rel=1e-12)
    np.testing.assert_allclose(res.smoothed_vertices / factor, base.smoothed_vertices, rtol=0, atol=1e-10 * base.maxdim)


@pytest.mark.parametrize("factor", EXTREME, ids=[f"{x:g}" for x in EXTREME])
def test_extreme_scales_with_absolute_radii_are_per_scene_unit(shape, base_abs, factor):
    v, f, _ = shape
    res = compute_roughness(
        v * factor,
        f,
        epsilon=base_abs.epsilon * factor,
        curvature_radius=base_abs.curvature_radius * factor,
        absolute=True,
    )
    assert np.isfinite(res.roughness).all()
    # A curvature is one over a length: per scene unit, it scales as 1 / factor.
    _assert_same(res.roughness * factor, base_abs.roughness)
    _assert_same(res.curvature * factor, base_abs.curvature)
    assert res.curvature_radius == pytest.approx(base_abs.curvature_radius * factor, rel=1e-12)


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
    np.testing.assert_allclose(res.smoothed_vertices, base.smoothed_vertices @ q.T, rtol=0, atol=1e-10 * res.maxdim)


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
    res = compute_roughness(v, f, epsilon=base.epsilon, curvature_radius=base.curvature_radius, absolute=True)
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
    res = compute_roughness(
        moved, f, epsilon=base_abs.epsilon, curvature_radius=base_abs.curvature_radius, absolute=True
    )
    _assert_same(res.roughness, base_abs.roughness)
    _assert_same(res.curvature, base_abs.curvature)
    _assert_same(res.curvature_smoothed, base_abs.curvature_smoothed)
    # The smoothed mesh moves with the mesh.
    np.testing.assert_allclose(
        res.smoothed_vertices, base_abs.smoothed_vertices @ q.T + shift, rtol=0, atol=1e-10 * res.maxdim
    )


def test_absolute_radii_axis_permutation_and_translation_leave_the_roughness_unchanged(shape, base_abs):
    v, f, _ = shape
    moved = v @ SIGNED_PERMUTATIONS["quarter_y"].T + np.array([-4.0, 2.0, 9.5])
    res = compute_roughness(
        moved, f, epsilon=base_abs.epsilon, curvature_radius=base_abs.curvature_radius, absolute=True
    )
    _assert_same(res.roughness, base_abs.roughness)


def test_absolute_radii_scale_with_the_model(shape, base_abs):
    """Absolute radii do not follow a scaling: twice the size with the same radii in
    scene units sees relatively finer detail, a different map."""
    v, f, _ = shape
    res = compute_roughness(
        2.0 * v, f, epsilon=base_abs.epsilon, curvature_radius=base_abs.curvature_radius, absolute=True
    )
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
    np.testing.assert_allclose(res.smoothed_vertices, base.smoothed_vertices[perm], rtol=0, atol=1e-12 * base.maxdim)
