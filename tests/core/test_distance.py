"""Distances between meshes (spec §6): closest points, Hausdorff mean, MSDM2."""

from pathlib import Path

import numpy as np
import pytest

from blender_addon.core import native
from blender_addon.core.distance import (
    TriangleBVH,
    closest_point_on_triangles,
    closest_points,
    hausdorff_mean,
    radius_pairs,
    surface_distance,
)
from blender_addon.core.masking import masking_noise
from blender_addon.core.msdm2 import msdm2, msdm2_directed
from blender_addon.core.shapes import cube_sphere, displace, grid, icosphere

SHARED = Path(__file__).resolve().parents[2].parent / "shared"


# --- independent references ---------------------------------------------------


def brute_point_triangle(p, a, b, c):
    """Squared distance point-triangle by another route: the plane projection
    where it falls inside, else the nearest of the three edges."""
    n = np.cross(b - a, c - a)
    nn = (n * n).sum(1)
    out = np.full(len(p), np.inf)
    ok = nn > 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        q = p - (((p - a) * n).sum(1) / nn)[:, None] * n
        u = (np.cross(b - q, c - q) * n).sum(1) / nn
        v = (np.cross(c - q, a - q) * n).sum(1) / nn
        w = 1.0 - u - v
    inside = ok & (u >= 0) & (v >= 0) & (w >= 0)
    out[inside] = ((p - q) ** 2).sum(1)[inside]
    for x, y in ((a, b), (b, c), (c, a)):
        e = y - x
        e2 = (e * e).sum(1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(e2 > 0, ((p - x) * e).sum(1) / e2, 0.0)
        t = np.clip(t, 0, 1)
        out = np.minimum(out, ((p - x - t[:, None] * e) ** 2).sum(1))
    return out


def brute_closest(vertices, faces, points):
    """Least squared distance of each point over every triangle."""
    m = len(faces)
    a, b, c = (np.tile(vertices[faces[:, k]], (len(points), 1)) for k in range(3))
    d2 = brute_point_triangle(np.repeat(points, m, axis=0), a, b, c)
    return d2.reshape(len(points), m).min(axis=1)


def rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def bumpy_sphere(level=4, seed=0):
    v, f = icosphere(level)
    return displace(v, f, np.ones(len(v), bool), 0.03, 0.5, seed), f


# --- point-triangle ------------------------------------------------------------


def test_point_triangle_against_brute_force():
    rng = np.random.default_rng(0)
    k = 20000
    p, a, b, c = (rng.normal(size=(k, 3)) for _ in range(4))
    bary, d2 = closest_point_on_triangles(p, a, b, c)
    np.testing.assert_allclose(d2, brute_point_triangle(p, a, b, c), rtol=1e-9, atol=1e-12)
    assert bary.min() >= 0.0
    np.testing.assert_allclose(bary.sum(1), 1.0, atol=1e-12)
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    np.testing.assert_allclose(((p - q) ** 2).sum(1), d2, rtol=1e-9, atol=1e-12)


def test_point_triangle_degenerate_triangles():
    rng = np.random.default_rng(1)
    k = 3000
    p = rng.normal(size=(k, 3))
    a = rng.normal(size=(k, 3))
    b = rng.normal(size=(k, 3))
    collinear = a + rng.uniform(-2, 3, size=(k, 1)) * (b - a)
    for tri in ((a, b, collinear), (a, a, b), (a, a, a), (collinear, a, b)):
        bary, d2 = closest_point_on_triangles(p, *tri)
        assert np.isfinite(bary).all() and bary.min() >= 0
        np.testing.assert_allclose(bary.sum(1), 1.0, atol=1e-12)
        np.testing.assert_allclose(d2, brute_point_triangle(p, *tri), rtol=1e-9, atol=1e-12)


def test_point_on_a_corner_gets_exact_unit_coordinates():
    a, b, c = np.array([[0.0, 0, 0]]), np.array([[1.0, 0.2, 0]]), np.array([[0.3, 1.1, 0.4]])
    for k, p in enumerate((a, b, c)):
        bary, d2 = closest_point_on_triangles(p, a, b, c)
        expect = np.zeros((1, 3))
        expect[0, k] = 1.0
        np.testing.assert_array_equal(bary, expect)
        assert d2[0] == 0.0


# --- the BVH -------------------------------------------------------------------

NATIVE_OK, NATIVE_WHY = native.available()
BACKENDS = [
    "numpy",
    pytest.param(
        "native", marks=pytest.mark.skipif(not NATIVE_OK, reason=f"the native kernel is unavailable: {NATIVE_WHY}")
    ),
]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", range(4))
def test_bvh_against_brute_force_on_a_triangle_soup(seed, backend):
    rng = np.random.default_rng(seed)
    v = rng.uniform(size=(400, 3))
    f = rng.integers(0, 400, size=(700, 3))  # some faces repeat an index: degenerate
    pts = np.concatenate(
        [
            rng.uniform(-0.2, 1.2, size=(1500, 3)),
            rng.normal(scale=20.0, size=(50, 3)),  # far outside
            v[:50],
        ]
    )  # on the surface
    res = TriangleBVH(v, f, leaf_size=[2, 4, 8, 16][seed]).closest(pts, backend=backend)
    np.testing.assert_allclose(res.distance**2, brute_closest(v, f, pts), rtol=1e-9, atol=1e-14)
    np.testing.assert_array_equal(res.distance[-50:], 0.0)
    # The face and barycentric coordinates give the closest point and its distance.
    tri = v[f[res.face]]
    q = np.einsum("qk,qkj->qj", res.bary, tri)
    np.testing.assert_allclose(q, res.points, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts - q, axis=1), res.distance, rtol=1e-9, atol=1e-12)


@pytest.mark.skipif(not NATIVE_OK, reason=f"the native kernel is unavailable: {NATIVE_WHY}")
def test_bvh_native_equals_numpy_and_does_not_depend_on_threads(monkeypatch):
    v, f = bumpy_sphere(4)
    rng = np.random.default_rng(4)
    pts = np.concatenate([v + rng.normal(scale=0.01, size=v.shape), rng.normal(scale=5.0, size=(300, 3)), v])
    bvh = TriangleBVH(v, f)
    want = bvh.closest(pts)
    got = bvh.closest(pts, backend="native", threads=1)
    # The same closest points; only exact ties (a shared corner or edge) may
    # name another face, whose coordinates give that same point.
    np.testing.assert_allclose(got.distance, want.distance, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got.points, want.points, rtol=0, atol=1e-14)
    assert (got.face == want.face).mean() > 0.98
    values = rng.normal(size=len(v))
    np.testing.assert_allclose(got.interpolate(f, values), want.interpolate(f, values), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got.distance[-len(v) :], 0.0)
    monkeypatch.setattr(native, "_MIN_PER_THREAD", 100)  # split even these few queries
    for threads in (2, 3):
        again = bvh.closest(pts, chunk=1000, backend="native", threads=threads)
        assert np.array_equal(again.distance, got.distance) and np.array_equal(again.face, got.face)


def test_bvh_on_a_mesh_near_the_surface():
    v, f = bumpy_sphere(3)
    rng = np.random.default_rng(2)
    pts = v + rng.uniform(-0.02, 0.02, size=v.shape)
    res = closest_points(v, f, pts)
    np.testing.assert_allclose(res.distance**2, brute_closest(v, f, pts), rtol=1e-9, atol=1e-14)


def test_bvh_vertex_queries_interpolate_exactly():
    v, f = bumpy_sphere(3)
    values = np.random.default_rng(3).normal(size=len(v))
    res = closest_points(v, f, v)
    np.testing.assert_array_equal(res.distance, 0.0)
    np.testing.assert_array_equal(res.interpolate(f, values), values)


def test_bvh_single_triangle_and_rejects_non_finite_queries():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    f = np.array([[0, 1, 2]])
    res = closest_points(v, f, np.array([[0.25, 0.25, 2.0], [2.0, 2.0, 0.0]]))
    np.testing.assert_allclose(res.distance, [2.0, np.sqrt(4.5)])
    np.testing.assert_allclose(res.points, [[0.25, 0.25, 0], [0.5, 0.5, 0]])
    with pytest.raises(ValueError):
        closest_points(v, f, np.array([[np.nan, 0, 0]]))


# --- fixed-radius neighbours ---------------------------------------------------


@pytest.mark.parametrize("radius,budget", [(0.05, 1 << 21), (0.12, 3000), (5.0, 1 << 21), (1e-4, 500)])
def test_radius_pairs_against_brute_force(radius, budget):
    rng = np.random.default_rng(0)
    pts = rng.uniform(size=(1500, 3)) * [1.0, 0.5, 0.2]
    pts[:20] = pts[20:40]  # duplicates
    got = np.zeros((len(pts), len(pts)), bool)
    seen_src = []
    for i, j, d2 in radius_pairs(pts, radius, budget=budget):
        assert not got[i, j].any()  # every pair once
        got[i, j] = True
        np.testing.assert_allclose(d2, ((pts[i] - pts[j]) ** 2).sum(1), rtol=1e-12, atol=1e-18)
        seen_src.append(np.unique(i))
    expect = ((pts[:, None] - pts[None]) ** 2).sum(-1) <= radius * radius
    np.testing.assert_array_equal(got, expect)
    # Each source comes in one chunk only, with all its neighbours.
    src = np.concatenate(seen_src)
    assert len(src) == len(np.unique(src)) == len(pts)


def test_radius_pairs_edge_cases():
    assert list(radius_pairs(np.zeros((0, 3)), 1.0)) == []
    ((i, j, d2),) = list(radius_pairs(np.ones((1, 3)), 1.0))
    assert i.tolist() == [0] and j.tolist() == [0] and d2.tolist() == [0.0]
    with pytest.raises(ValueError):
        list(radius_pairs(np.ones((2, 3)), 0.0))


# --- Hausdorff mean ------------------------------------------------------------


def test_hausdorff_of_a_mesh_with_itself_is_zero():
    v, f = bumpy_sphere(3)
    assert hausdorff_mean(v, f, v, f) == 0.0


@pytest.mark.parametrize("offset", [1e-3, 0.05, 0.3])
def test_hausdorff_of_a_plane_and_its_offset_copy(offset):
    v, f = grid(20, 1.0)
    w = v + [0.0, 0.0, offset]
    res = surface_distance(v, f, w, f)
    assert res.mean_12 == pytest.approx(offset, rel=1e-12)
    assert res.mean_21 == pytest.approx(offset, rel=1e-12)
    assert res.max == pytest.approx(offset, rel=1e-12)
    assert hausdorff_mean(v, f, w, f) == pytest.approx(offset, rel=1e-12)
    assert res.maxdim == pytest.approx(1.0)
    assert res.mean_relative == pytest.approx(offset, rel=1e-12)


def test_hausdorff_different_tessellations_of_one_plane():
    v1, f1 = grid(8, 1.0)
    v2, f2 = grid(13, 1.0)
    res = surface_distance(v1, f1, v2, f2)
    assert res.max < 1e-15


def test_hausdorff_concentric_spheres_and_both_directions():
    v, f = icosphere(3)
    w, g = icosphere(4, radius=1.1)
    res = surface_distance(v, f, w, g)
    # Every vertex of the small sphere is 0.1 below the big sphere's facets
    # minus their sagitta; the big sphere's vertices lie 0.1 above the small
    # one's facets plus theirs: both means bracket 0.1.
    assert 0.09 < res.mean_12 < 0.1 < res.mean_21 < 0.11
    assert res.mean == res.mean_21
    assert res.max >= res.mean
    assert len(res.d12) == len(v) and len(res.d21) == len(w)


def test_hausdorff_ignores_unreferenced_vertices():
    v, f = grid(6, 1.0)
    w = np.concatenate([v + [0, 0, 0.01], [[5.0, 5.0, 5.0]]])
    res = surface_distance(v, f, w, f)
    assert np.isnan(res.d21[-1])
    assert res.mean_21 == pytest.approx(0.01) and res.max == pytest.approx(0.01)


# --- MSDM2 ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def sphere():
    return bumpy_sphere(4)


@pytest.mark.parametrize("neighbourhood", ["window", "ball"])
def test_msdm2_of_a_mesh_with_itself_is_zero(sphere, neighbourhood):
    v, f = sphere
    res = msdm2(v, f, v, f, return_local=True, neighbourhood=neighbourhood)
    assert abs(res.value) <= 1e-12
    assert np.abs(res.local_dist).max() <= 1e-12 and np.abs(res.local_ref).max() <= 1e-12


@pytest.mark.parametrize("neighbourhood", ["window", "ball"])
def test_msdm2_grows_with_noise_amplitude(sphere, neighbourhood):
    v, f = sphere
    values = [
        msdm2(v, f, masking_noise(v, None, a, seed=1), f, neighbourhood=neighbourhood)
        for a in (0.00025, 0.0005, 0.001, 0.002, 0.004)
    ]
    assert all(0 < x < 1 for x in values)
    assert np.all(np.diff(values) > 0), values


def test_msdm2_local_maps_and_pooling(sphere):
    v, f = sphere
    top = v[:, 2] > 0
    noisy = masking_noise(v, top, 0.002, seed=0)
    res = msdm2(v, f, noisy, f, return_local=True)
    assert res.local_dist.shape == (len(v),) and res.local_ref.shape == (len(v),)
    assert res.local_dist.min() >= 0 and res.local_dist.max() < 1
    assert res.dist_to_ref == pytest.approx(np.cbrt(np.mean(res.local_dist**3)), rel=1e-12)
    assert res.ref_to_dist == pytest.approx(np.cbrt(np.mean(res.local_ref**3)), rel=1e-12)
    assert res.value == pytest.approx(0.5 * (res.dist_to_ref + res.ref_to_dist), rel=1e-12)
    assert res.value == msdm2(v, f, noisy, f)
    # The noise is on the top half: the local map shows it there.
    far_top, far_bottom = v[:, 2] > 0.3, v[:, 2] < -0.3
    assert res.local_dist[far_top].mean() > 10 * res.local_dist[far_bottom].mean()
    g, local = msdm2_directed(v, f, noisy, f)
    assert g == pytest.approx(res.dist_to_ref, rel=1e-12)
    np.testing.assert_allclose(local, res.local_dist, rtol=1e-12)
    assert res.maxdim == pytest.approx(float((noisy.max(0) - noisy.min(0)).max()))


@pytest.fixture(scope="module")
def noisy_pair(sphere):
    v, f = sphere
    return v, f, masking_noise(v, None, 0.002, seed=2)


def test_msdm2_invariant_to_uniform_scale_and_translation(noisy_pair):
    v, f, w = noisy_pair
    base = msdm2(v, f, w, f)
    moved = msdm2(3.7 * v + [10.0, -4.0, 2.5], f, 3.7 * w + [10.0, -4.0, 2.5], f)
    assert moved == pytest.approx(base, rel=1e-9)


def test_msdm2_invariant_to_rigid_motion(noisy_pair):
    v, f, w = noisy_pair
    base = msdm2(v, f, w, f)
    # A quarter turn keeps the bounding box, hence D.
    quarter = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert msdm2(v @ quarter.T, f, w @ quarter.T, f) == pytest.approx(base, rel=1e-9)
    # A general rotation changes the box: with D fixed, the value is kept.
    rot = rotation(5)
    d = float((w.max(0) - w.min(0)).max())
    fixed = msdm2(v, f, w, f, maxdim=d)
    assert msdm2(v @ rot.T + 1.0, f, w @ rot.T + 1.0, f, maxdim=d) == pytest.approx(fixed, rel=1e-9)
    # With D from the rotated box, the radii change by the box's change only.
    assert msdm2(v @ rot.T, f, w @ rot.T, f) == pytest.approx(base, rel=0.02)


def test_msdm2_invariant_to_vertex_order(noisy_pair):
    v, f, w = noisy_pair
    perm = np.random.default_rng(0).permutation(len(v))
    inv = np.argsort(perm)
    res = msdm2(v, f, w, f, return_local=True)
    # Reorder the distorted mesh only: its connectivity changes, its surface does not.
    got = msdm2(v, f, w[perm], inv[f], return_local=True)
    assert got.value == pytest.approx(res.value, rel=1e-9)
    np.testing.assert_allclose(got.local_dist, res.local_dist[perm], rtol=1e-9, atol=1e-15)


def test_msdm2_different_connectivity():
    # The same sphere tessellated two ways, and at two resolutions: point to
    # surface matching makes them comparable, and they read far closer than
    # the same mesh with noise on it.
    v5, f5 = icosphere(5)
    noise = msdm2(v5, f5, masking_noise(v5, None, 0.0015, seed=0), f5)
    other = msdm2(v5, f5, *cube_sphere(40))
    v4, f4 = icosphere(4)
    coarse = msdm2(v4, f4, v5, f5, return_local=True)
    noise4 = msdm2(v4, f4, masking_noise(v4, None, 0.0015, seed=0), f4)
    assert 0 < other < 0.25 * noise, (other, noise)
    assert 0 < coarse.value < 0.6 * noise4, (coarse.value, noise4)
    assert coarse.local_dist.shape == (len(v5),) and coarse.local_ref.shape == (len(v4),)


def test_msdm2_unreferenced_vertices_take_no_part(noisy_pair):
    v, f, w = noisy_pair
    base = msdm2(v, f, w, f, return_local=True)
    w2 = np.concatenate([w, [[0.0, 0.0, 0.0]]])  # inside the sphere, in no face
    got = msdm2(v, f, w2, f, return_local=True)
    assert got.value == pytest.approx(base.value, rel=1e-12)
    assert got.local_dist[-1] == 0.0


def test_msdm2_rejects_bad_input(noisy_pair):
    v, f, w = noisy_pair
    with pytest.raises(ValueError):
        msdm2(v, f, w, f, neighbourhood="sphere")
    with pytest.raises(ValueError):
        msdm2(v, f, w, f, maxdim=0.0)
    with pytest.raises(ValueError):
        msdm2(v, f, np.zeros((0, 3)), np.zeros((0, 3), int))


# --- MEPP2's reference values on Bimba ----------------------------------------

REFERENCE = {
    # distorted file: (dist->ref, ref->dist, symmetric), MEPP2
    "bimba_noise0015.off": (0.491359, 0.464303, 0.477831),
    "bimba_deformed.obj": (0.390897, 0.372344, 0.381620),
}


@pytest.fixture(scope="module")
def bimba():
    path = SHARED / "meshes" / "bimba_original.off"
    if not path.is_file():
        pytest.skip(f"../shared/meshes/{path.name} is absent (the sample meshes beside the checkout)")
    from blender_addon.core.io import load_mesh

    return load_mesh(path)


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_msdm2_against_mepp2_on_bimba(bimba, name):
    """Within 2% per direction and 1% symmetric of MEPP2.

    We measure -1.0% / +1.3% / +0.1% (noise) and -0.7% / +1.4% / +0.4%
    (deformed) for dist->ref / ref->dist / symmetric. The gap is one of
    definition, not of precision. Most of it is the matched curvature:
    spec §6 interpolates it barycentrically at the closest point, MEPP2
    weighs the triangle's corners by Heron areas measured from the vertex
    itself, off the surface; with MEPP2's rule both directions come within
    -0.5% (measured). The rest (under 0.6%) is MEPP2's weighting of the
    reference statistics by distances between matched points (under 0.1%),
    its window skipping edges that point back to the centre, and the few
    vertices where the curvatures differ (see the reference README).
    """
    from blender_addon.core.io import load_mesh

    v0, f0 = bimba
    v1, f1 = load_mesh(SHARED / "reference" / name)
    res = msdm2(v0, f0, v1, f1, return_local=True)
    dr, rd, sym = REFERENCE[name]
    assert res.dist_to_ref == pytest.approx(dr, rel=0.02)
    assert res.ref_to_dist == pytest.approx(rd, rel=0.02)
    assert res.value == pytest.approx(sym, rel=0.01)


def test_msdm2_bimba_with_itself(bimba):
    v0, f0 = bimba
    assert msdm2(v0, f0, v0, f0) <= 1e-12


def test_bvh_far_queries_and_split_chunks(monkeypatch):
    # Far from the surface the Morton guess is poor and the frontier wide:
    # force the bound tightening and the halving of the query chunks.
    from blender_addon.core import bvh

    monkeypatch.setattr(bvh, "_WIDE_FRONTIER", 1)
    monkeypatch.setattr(bvh, "_CANDIDATE_BUDGET", 64)
    calls = []
    query = bvh.TriangleBVH._query_chunk
    monkeypatch.setattr(bvh.TriangleBVH, "_query_chunk", lambda self, p: calls.append(len(p)) or query(self, p))
    v, f = bumpy_sphere(2)
    rng = np.random.default_rng(9)
    pts = np.concatenate([rng.normal(scale=8.0, size=(120, 3)), v[:30] * 1.01])
    res = TriangleBVH(v, f, leaf_size=4).closest(pts)
    np.testing.assert_allclose(res.distance**2, brute_closest(v, f, pts), rtol=1e-9, atol=1e-14)
    # One chunk of 150 queries, halved again and again (down to two queries at least once).
    assert calls[0] == len(pts) and len(calls) > 8 and min(calls) <= 2
