"""Hostile input at the kernel's door (issue 20): thread counts and topologies that lie.

- ``threads`` is capped at the cores this process may use, and the result
  says the count that ran; a bool, a fraction or a string is refused, as
  ``iterations`` is. (Before: ``threads=1000`` ran 1000 threads and said so.)
- A :class:`MeshTopology` whose faces do not match its edges is refused
  before any C runs. (Before: the kernel read past the mesh and returned a
  map; numpy raised IndexError.)
"""

import dataclasses
import os

import numpy as np
import pytest

from blender_addon.core import MeshTopology, RoughnessError, compute_roughness, native, shapes, window_sums
from blender_addon.core.curvature import edge_tensors

needs_native = pytest.mark.skipif(not native.available()[0], reason="the native kernel does not load here")


def test_available_cores_follow_the_affinity():
    cores = window_sums.available_cores()
    assert cores >= 1
    if hasattr(os, "sched_getaffinity"):
        assert cores == len(os.sched_getaffinity(0))


def test_threads_are_capped_at_the_cores():
    cores = window_sums.available_cores()
    assert window_sums.resolve_threads(1000) == cores
    assert window_sums.resolve_threads(1) == 1
    assert window_sums.resolve_threads(np.int64(cores)) == cores
    assert window_sums.resolve_threads(2.0) == min(2, cores)  # a whole float is a whole number


def test_the_environment_is_capped_too(monkeypatch):
    monkeypatch.setenv("ROUGHNESS_THREADS", "1000")
    assert window_sums.resolve_threads(None) == window_sums.available_cores()
    monkeypatch.setenv("ROUGHNESS_THREADS", "0")
    with pytest.raises(ValueError, match="ROUGHNESS_THREADS must be at least 1"):
        window_sums.resolve_threads(None)


@pytest.mark.parametrize("bad", [True, False, np.True_, 2.5, "2", [2], float("nan"), float("inf"), 0, -3])
def test_threads_that_are_not_a_whole_positive_number_are_refused(bad):
    with pytest.raises(ValueError, match="threads must be"):
        window_sums.resolve_threads(bad)


@needs_native
def test_the_result_says_the_threads_that_ran():
    v, f = shapes.cube_sphere(8)
    r = compute_roughness(v, f, epsilon=0.1, curvature_radius=0.05, backend="native", threads=1000)
    assert r.threads == window_sums.available_cores()
    one = compute_roughness(v, f, epsilon=0.1, curvature_radius=0.05, backend="native", threads=1)
    assert np.array_equal(r.roughness, one.roughness)
    for bad in (True, 2.5, "2"):
        with pytest.raises(RoughnessError, match="threads must be a whole number"):
            compute_roughness(v, f, epsilon=0.1, curvature_radius=0.05, backend="native", threads=bad)


def _lying_topology():
    v, f = shapes.cube_sphere(6)
    topo = MeshTopology.build(len(v), f)
    # The same faces in another order: every array keeps its shape and range,
    # but edge_faces now name faces that do not hold the edge.
    shuffled = f[np.random.default_rng(0).permutation(len(f))]
    return v, dataclasses.replace(topo, faces=shuffled)


@needs_native
def test_faces_that_do_not_match_the_edges_are_refused_before_the_kernel():
    v, bad = _lying_topology()
    with pytest.raises(ValueError, match="faces and edges disagree"):
        compute_roughness(v, bad.faces, topology=bad, epsilon=0.1, curvature_radius=0.05, backend="native")
    with pytest.raises(ValueError, match="faces and edges disagree"):
        edge_tensors(bad, v, "mepp2", backend="native")
    # numpy refuses it too, in its own words.
    with pytest.raises(IndexError):
        compute_roughness(v, bad.faces, topology=bad, epsilon=0.1, curvature_radius=0.05, backend="numpy")


@needs_native
def test_a_csr_that_does_not_hold_two_half_edges_per_edge_is_refused():
    v, f = shapes.cube_sphere(4)
    topo = MeshTopology.build(len(v), f)
    fewer = dataclasses.replace(topo, edges=topo.edges[:-1], edge_faces=topo.edge_faces[:-1])
    with pytest.raises(ValueError, match="half-edges for .* edges"):
        native.kernel_mesh(fewer)
