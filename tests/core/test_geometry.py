"""The curvature has its closed-form values on spheres, planes and cylinders.

The normal-cycle curvature of spec §2 must give the known values on shapes
whose curvature is known in closed form:

- a sphere of radius r: both principal curvatures are 1/r, so
  ``C = (1/r + 1/r) / 2 * D = D / r`` (2 when ``D = 2r``);
- a flat patch: ``C = 0`` and the roughness is 0;
- a cylinder of radius r: principal curvatures (0, 1/r), so ``C`` is half
  the sphere's value at the same radius and the same ``D``.

The meshes are fine with respect to the curvature radius (rho = a few mean
edge lengths), the regime where the estimate converges.
"""

import numpy as np
import pytest

from blender_addon.core import (
    MeshTopology,
    compute_roughness,
    dihedral_angles,
    maxdim,
    mesh_curvature,
    normal_cycle_curvature,
    principal_curvatures,
    shapes,
)
from blender_addon.core.curvature import curvature_tensors
from blender_addon.core.mesh import mean_edge_length


def _full(tensors):
    """(N, 6) upper triangles -> (N, 3, 3) symmetric matrices."""
    full = np.empty((len(tensors), 3, 3))
    for c, (i, j) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        full[:, i, j] = tensors[:, c]
        full[:, j, i] = tensors[:, c]
    return full


def _random_rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


# --------------------------------------------------------------------------- sphere


@pytest.mark.parametrize(
    "make, radius, rho_edges, tol_all, tol_mean",
    [
        # Icosphere level 5 (10,242 vertices): observed C/(D/r) in [0.984, 1.026], mean 1.0001.
        (lambda r: shapes.icosphere(5, r), 0.37, 4.0, 0.04, 0.01),
        # Cube-sphere n = 32 (6,146 vertices, skewer triangles near the cube's corners):
        # observed [0.958, 1.015], mean 0.990.
        (lambda r: shapes.cube_sphere(32, r), 2.5, 4.0, 0.05, 0.02),
    ],
    ids=["icosphere5", "cube_sphere32"],
)
def test_sphere_curvature_is_maxdim_over_radius(make, radius, rho_edges, tol_all, tol_mean):
    v, f = make(radius)
    topo = MeshTopology.build(len(v), f)
    d = maxdim(v)
    assert d == pytest.approx(2 * radius, rel=1e-3)
    rho = rho_edges * mean_edge_length(topo, v)
    # Fine tessellation: the ball is several edges wide but small against the sphere.
    assert rho < 0.25 * radius
    c = mesh_curvature(v, f, rho)
    ratio = c / (d / radius)
    assert np.all(np.isfinite(c))
    assert np.abs(ratio - 1).max() < tol_all, (ratio.min(), ratio.max())
    assert abs(ratio.mean() - 1) < tol_mean, ratio.mean()


def test_sphere_curvature_does_not_depend_on_its_size():
    """C is dimensionless: the same tessellation at two radii gives the same C."""
    v, f = shapes.icosphere(4)
    topo = MeshTopology.build(len(v), f)
    rho = 3.0 * mean_edge_length(topo, v)
    c1 = mesh_curvature(v, f, rho)
    c2 = mesh_curvature(v * 4.25, f, rho * 4.25)
    np.testing.assert_allclose(c2, c1, rtol=1e-9, atol=1e-9 * c1.max())
    assert c1.mean() == pytest.approx(2.0, rel=0.03)  # D / r with D = 2r


def test_sphere_principal_curvatures_are_both_one_over_r():
    r = 1.6
    v, f = shapes.icosphere(5, r)
    topo = MeshTopology.build(len(v), f)
    rho = 4.0 * mean_edge_length(topo, v)
    k_small, k_large = principal_curvatures(curvature_tensors(topo, v, rho))
    # The mesh is convex and beta > 0 everywhere: both eigenvalues are positive.
    assert np.all(k_small > 0)
    assert np.all(np.abs(k_small) <= np.abs(k_large))
    np.testing.assert_allclose(k_small * r, 1.0, atol=0.06)
    np.testing.assert_allclose(k_large * r, 1.0, atol=0.06)
    assert np.mean(k_small * r) == pytest.approx(1.0, abs=0.03)
    assert np.mean(k_large * r) == pytest.approx(1.0, abs=0.03)


def test_dihedral_sign_is_positive_on_a_convex_sphere_and_flips_with_orientation():
    v, f = shapes.icosphere(4)  # outward-facing triangles
    topo = MeshTopology.build(len(v), f)
    beta = dihedral_angles(topo, v)
    assert len(beta) == len(topo.edges) == 3 * len(f) // 2
    assert np.all(beta > 0)
    # A fine sphere bends by about edge length / r at each edge (r = 1 here).
    length = np.linalg.norm(v[topo.edges[:, 1]] - v[topo.edges[:, 0]], axis=1)
    assert np.all(beta < 2 * length)
    assert np.all(beta > 0.3 * length)
    # Inward-facing triangles make the same surface concave.
    flipped = f[:, ::-1].copy()
    beta_in = dihedral_angles(MeshTopology.build(len(v), flipped), v)
    np.testing.assert_allclose(beta_in, -beta, rtol=0, atol=1e-15)


@pytest.mark.parametrize("h, sign", [(-0.5, +1.0), (0.5, -1.0)], ids=["ridge", "valley"])
def test_dihedral_of_a_hand_made_hinge(h, sign):
    """Two triangles on the x axis, both normals with +z: the hinge is convex (a ridge)
    when the wings go down, concave (a valley) when they go up. The angle between the
    normals (0, -h, 1) and (0, h, 1) is 2 atan|h|."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, h], [0.5, -1, h]], dtype=float)
    f = np.array([[0, 1, 2], [1, 0, 3]])
    topo = MeshTopology.build(4, f)
    beta = dihedral_angles(topo, v)
    edge = np.flatnonzero((topo.edges[:, 0] == 0) & (topo.edges[:, 1] == 1))
    assert len(edge) == 1
    assert beta[edge[0]] == pytest.approx(sign * 2 * np.arctan(0.5), abs=1e-14)
    others = np.setdiff1d(np.arange(len(beta)), edge)
    assert np.all(beta[others] == 0.0)  # boundary edges
    assert dihedral_angles(topo, v, "mepp2")[edge[0]] == pytest.approx(beta[edge[0]], abs=1e-14)


# --------------------------------------------------------------------------- flat


def test_flat_grid_has_zero_curvature_and_zero_roughness():
    v, f = shapes.grid(30, size=3.0)
    topo = MeshTopology.build(len(v), f)
    assert np.all(dihedral_angles(topo, v) == 0.0)
    res = compute_roughness(v, f, epsilon=0.05, curvature_radius=0.03)
    assert res.maxdim == 3.0
    assert np.all(res.curvature == 0.0)
    assert np.all(res.curvature_smoothed == 0.0)
    assert np.all(res.roughness == 0.0)
    assert np.all(res.average_curvature == 0.0)
    # The smoothing pulls the open boundary in (observed 0.10) but never out of the plane.
    assert np.all(res.smoothed_vertices[:, 2] == 0.0)
    assert np.abs(res.smoothed_vertices - v).max() > 1e-2


def test_irregular_flat_grid_has_zero_curvature_and_zero_roughness():
    v, f = shapes.grid(30, size=3.0)
    # In-plane jitter keeps the patch exactly flat but makes it irregular.
    rng = np.random.default_rng(4)
    v[:, :2] += rng.uniform(-0.3, 0.3, size=(len(v), 2)) * (3.0 / 30)
    topo = MeshTopology.build(len(v), f)
    assert np.all(dihedral_angles(topo, v) == 0.0)
    res = compute_roughness(v, f, epsilon=0.05, curvature_radius=0.03)
    assert np.all(res.curvature == 0.0)
    assert np.all(res.roughness == 0.0)
    assert np.all(res.smoothed_vertices[:, 2] == 0.0)
    # Near the open boundary the smoothing slides some vertices over their
    # neighbours in the plane: the flipped triangles are folds of pi, which the
    # spec's beta counts in full (C_s > 0 there, observed up to ~56) and MEPP2's
    # asin(sin beta) counts as flat.
    res2 = compute_roughness(v, f, epsilon=0.05, curvature_radius=0.03, dihedral="mepp2")
    assert np.abs(res2.curvature_smoothed).max() < 1e-12
    assert np.all(res2.roughness == 0.0)


def test_tilted_flat_grid_has_zero_curvature_to_round_off():
    v, f = shapes.grid(24, size=2.0)
    v = v @ _random_rotation(7).T + np.array([0.3, -2.0, 1.1])
    res = compute_roughness(v, f, epsilon=0.05, curvature_radius=0.03)
    assert np.abs(res.curvature).max() < 1e-12
    assert np.abs(res.curvature_smoothed).max() < 1e-12
    assert np.abs(res.roughness).max() < 1e-12


# --------------------------------------------------------------------------- cylinder


def _cylinder_setup():
    r = 1.0
    v, f = shapes.cylinder(96, 30, radius=r, height=2.0)  # D = 2r: the height equals the diameter
    topo = MeshTopology.build(len(v), f)
    rho = 3.5 * mean_edge_length(topo, v)
    # Away from the open rims: the ball of radius rho does not reach them.
    away = np.abs(v[:, 2]) < 1.0 - rho - 1e-9
    return r, v, f, topo, rho, away


def test_cylinder_principal_curvatures_are_zero_and_one_over_r():
    r, v, f, topo, rho, away = _cylinder_setup()
    assert away.sum() > 0.6 * len(v)
    tensors = curvature_tensors(topo, v, rho)
    k_small, k_large = principal_curvatures(tensors)
    assert np.abs(k_small[away]).max() < 1e-9 / r  # observed ~1e-15
    np.testing.assert_allclose(k_large[away] * r, 1.0, atol=0.03)  # observed 1.0068
    # The normal cycle puts the bending on the edges across the fold: its large
    # eigenvector is the direction of least curvature, the cylinder's axis.
    _, vec = np.linalg.eigh(_full(tensors[away]))
    assert np.all(np.abs(vec[:, 2, 2]) > 0.999)


def test_cylinder_curvature_is_half_the_spheres():
    r, v, f, topo, rho, away = _cylinder_setup()
    d = 2.0 * r
    assert maxdim(v) == pytest.approx(d)
    c_cyl = normal_cycle_curvature(topo, v, rho, d)
    # Observed 1.0068 everywhere away from the rims (exactly 1 in the limit).
    np.testing.assert_allclose(c_cyl[away], 1.0, rtol=0.03)

    vs, fs = shapes.icosphere(5, r)
    ts = MeshTopology.build(len(vs), fs)
    rho_s = 3.5 * mean_edge_length(ts, vs)
    c_sph = normal_cycle_curvature(ts, vs, rho_s, d)
    ratio = c_cyl[away].mean() / c_sph.mean()
    assert ratio == pytest.approx(0.5, rel=0.04), ratio
    # At the rims the boundary edges count beta = 0 and the ball is cut: lower C, still finite.
    rim = ~away
    assert np.all(np.isfinite(c_cyl[rim]))
    assert c_cyl[rim].mean() < c_cyl[away].mean()
