"""The geometry cache of live updates: the same map, bit for bit, with the
geometry-only work done once per mesh."""

import numpy as np
import pytest

from blender_addon.core import ComputationCancelled, RoughnessError, compute_roughness
from blender_addon.core.cache import MAX_CURVATURES, GeometryCache
from blender_addon.core.shapes import cube_sphere, displace


@pytest.fixture(scope="module")
def bumpy():
    v, f = cube_sphere(14)
    return displace(v, f, v[:, 2] > 0.3, 0.01, 0.1, seed=1), f


FIELDS = (
    "roughness",
    "curvature",
    "curvature_smoothed",
    "average_curvature",
    "average_curvature_smoothed",
    "smoothed_vertices",
)


def assert_same(a, b):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert (a.maxdim, a.epsilon, a.curvature_radius, a.mean_edge_length) == (
        b.maxdim,
        b.epsilon,
        b.curvature_radius,
        b.mean_edge_length,
    )


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_cached_maps_equal_uncached_ones_across_epsilons(bumpy, backend):
    v, f = bumpy
    try:
        compute_roughness(v, f, backend=backend)
    except RoughnessError as exc:
        pytest.skip(str(exc))
    cache = GeometryCache()
    for i, eps in enumerate((0.02, 0.04, 0.02)):
        got = compute_roughness(v, f, epsilon=eps, backend=backend, cache=cache)
        assert_same(got, compute_roughness(v, f, epsilon=eps, backend=backend))
        # The first call builds; every later one reuses the geometry and C.
        assert cache.geometry_hits == i and cache.curvature_hits == i


def test_a_new_curvature_radius_is_computed_and_kept(bumpy):
    v, f = bumpy
    cache = GeometryCache()
    for rho in (0.01, 0.02, 0.01):
        got = compute_roughness(v, f, curvature_radius=rho, backend="numpy", cache=cache)
        assert_same(got, compute_roughness(v, f, curvature_radius=rho, backend="numpy"))
    assert cache.curvature_hits == 1
    for k in range(MAX_CURVATURES + 2):
        compute_roughness(v, f, curvature_radius=0.03 + 0.001 * k, backend="numpy", cache=cache)
    assert len(cache._curvatures) == MAX_CURVATURES


def test_an_edited_mesh_drops_what_was_kept(bumpy):
    v, f = bumpy
    cache = GeometryCache()
    compute_roughness(v, f, backend="numpy", cache=cache)
    moved = v.copy()
    moved[0] += 0.01
    got = compute_roughness(moved, f, backend="numpy", cache=cache)
    assert cache.geometry_hits == 0 and cache.curvature_hits == 0
    assert_same(got, compute_roughness(moved, f, backend="numpy"))
    # Same positions, other triangles: the topology is another one too.
    flipped = f[:, [0, 2, 1]]
    compute_roughness(moved, flipped, backend="numpy", cache=cache)
    assert cache.geometry_hits == 0


def test_a_mesh_far_from_the_origin_uses_the_cache_in_its_frame(bumpy):
    v, f = bumpy
    far = v * 1e-30 + 2e-30  # far below the float range the computation runs in
    cache = GeometryCache()
    first = compute_roughness(far, f, backend="numpy", cache=cache)
    again = compute_roughness(far, f, backend="numpy", cache=cache)
    assert cache.geometry_hits == 1
    assert_same(first, again)


def test_a_cancelled_run_keeps_the_cache_usable(bumpy):
    v, f = bumpy
    cache = GeometryCache()
    with pytest.raises(ComputationCancelled):
        compute_roughness(v, f, backend="numpy", cache=cache, progress=lambda fraction, stage: stage != "curvature")
    assert_same(compute_roughness(v, f, backend="numpy", cache=cache), compute_roughness(v, f, backend="numpy"))


def test_topology_and_cache_together_are_refused(bumpy):
    from blender_addon.core import MeshTopology

    v, f = bumpy
    with pytest.raises(RoughnessError, match="not both"):
        compute_roughness(v, f, topology=MeshTopology.build(len(v), f), cache=GeometryCache())
