"""The gangs (gang_windows.c, issue 18): their marks in the shared stamp, and TENSORS in gangs.

A gang marks its vertices base + 1 + slot and then moves the scratch's
counter past the marks it used, so that the next search (a gang or the
one-source search, on the same scratch) sees none of them as its own; near
the counter's limit the stamps are cleared first. These tests force each of
those paths on a small mesh and compare the rows with a fresh scratch's.
The curvature's edge tensors (TENSORS) go through the gangs too: equal to
the one-source search to round-off, the same bits whatever the blocks and
threads, and the whole pipeline numpy's to 1e-12 with every search in gangs.
"""

import os

import numpy as np
import pytest

from blender_addon.core import MeshTopology, compute_roughness, load_mesh, native, shapes, window_sums
from blender_addon.core.curvature import edge_tensors
from blender_addon.core.native import TENSORS, UMBRELLA, VALUES

ok, why = native.available()
pytestmark = pytest.mark.skipif(not ok, reason=f"the native kernel is unavailable: {why}")

INT32_MAX = 2**31 - 1


@pytest.fixture(scope="module")
def mesh():
    v, f = shapes.cube_sphere(9)
    v = shapes.displace(v, f, np.ones(len(v), bool), amplitude=0.05, wavelength=0.6, seed=5)
    return v, MeshTopology.build(len(v), f)


def _rows(topo, v, scratch, monkeypatch, gang_radius=0.0):
    """UMBRELLA at 0.4 and VALUES at 0.7 (several rings), every block on ``scratch`` if given."""
    monkeypatch.setattr(native, "GANG_RADIUS", gang_radius)
    if scratch is not None:
        monkeypatch.setattr(window_sums, "_take_scratch", lambda n: scratch)
        monkeypatch.setattr(window_sums, "_give_scratch", lambda s: None)
    values = np.random.default_rng(2).normal(size=(len(v), 2))
    return [
        window_sums.window_rows(UMBRELLA, topo, v, 0.4, backend="native", threads=1),
        window_sums.window_rows(VALUES, topo, v, 0.7, values, backend="native", threads=1),
        window_sums.window_rows(TENSORS, topo, v, 0.5, edge_tensors(topo, v), backend="native", threads=1),
    ]


def _assert_same(rows, want):
    for got, expected in zip(rows, want):
        assert np.array_equal(got, expected)


def test_gangs_near_the_counter_limit_clear_the_stamps_and_give_the_same_rows(mesh, monkeypatch):
    v, topo = mesh
    want = _rows(topo, v, None, monkeypatch)
    scratch = native.Scratch(len(v))
    # Old marks everywhere, up to the counter, which is a few gangs from its limit.
    scratch.struct.generation = INT32_MAX - scratch.capacity - 10
    scratch.stamp[:] = scratch.struct.generation - np.arange(len(v)) % 3
    _assert_same(_rows(topo, v, scratch, monkeypatch), want)
    assert scratch.struct.generation < INT32_MAX // 2  # the stamps were cleared on the way


@pytest.mark.parametrize("capacity", [64, 100])
def test_a_gang_cut_short_by_the_scratch_leaves_no_mark_behind(mesh, monkeypatch, capacity):
    # 64 fits the gang's sources but not its union: the gang stops midway, the
    # scratch grows and the same gang runs again with fresh marks.
    v, topo = mesh
    want = _rows(topo, v, None, monkeypatch)
    scratch = native.Scratch(len(v), capacity=capacity)
    _assert_same(_rows(topo, v, scratch, monkeypatch), want)
    assert scratch.capacity > capacity


def test_gangs_and_one_source_searches_take_turns_on_one_scratch(mesh, monkeypatch):
    v, topo = mesh
    gangs = _rows(topo, v, None, monkeypatch)
    single = _rows(topo, v, None, monkeypatch, gang_radius=np.inf)
    scratch = native.Scratch(len(v))
    for _ in range(2):
        _assert_same(_rows(topo, v, scratch, monkeypatch), gangs)
        _assert_same(_rows(topo, v, scratch, monkeypatch, gang_radius=np.inf), single)
    # Both searches give the same windows: exactly the same counts (TENSORS has none).
    for g, s in zip(gangs[:2], single[:2]):
        assert np.array_equal(g[:, -1], s[:, -1])
        np.testing.assert_allclose(g[:, :-1], s[:, :-1], rtol=0, atol=1e-12 * np.abs(s[:, :-1]).max())
    np.testing.assert_allclose(gangs[2], single[2], rtol=0, atol=1e-12 * np.abs(single[2]).max())


@pytest.mark.parametrize("r", [0.05, 0.2, 0.5, 1.5])
def test_tensors_in_gangs_equal_the_one_source_search_whatever_the_blocks_and_threads(mesh, monkeypatch, r):
    # From inside the first ring (no member but the source) to most of the sphere.
    v, topo = mesh
    et = edge_tensors(topo, v)
    monkeypatch.setattr(native, "GANG_RADIUS", np.inf)
    single = window_sums.window_rows(TENSORS, topo, v, r, et, backend="native", threads=1)
    monkeypatch.setattr(native, "GANG_RADIUS", 0.0)
    assert native.kernel_mesh(topo).mode_for(TENSORS, v, r) == TENSORS | native.GANGS
    gangs = window_sums.window_rows(TENSORS, topo, v, r, et, backend="native", threads=1)
    np.testing.assert_allclose(gangs, single, rtol=0, atol=1e-12 * np.abs(single).max())
    for block, threads in ((7, 1), (100, 2), (13, 3)):
        monkeypatch.setattr(window_sums, "BLOCK_SOURCES", block)
        rows = window_sums.window_rows(TENSORS, topo, v, r, et, backend="native", threads=threads)
        assert np.array_equal(rows, gangs), (block, threads)


def test_roughness_on_bimba_with_every_search_in_gangs_equals_numpy(shared_dir, monkeypatch):
    # The smoothing, the averages and both curvatures' windows in gangs (test_native covers fandisk and Armadillo).
    monkeypatch.setattr(native, "GANG_RADIUS", 0.0)
    v, f = load_mesh(os.path.join(shared_dir, "meshes", "bimba_original.off"))
    nat = compute_roughness(v, f, backend="native", threads=2)
    ref = compute_roughness(v, f, backend="numpy")
    arrays = ("roughness", "curvature", "curvature_smoothed", "average_curvature", "average_curvature_smoothed")
    for name in arrays + ("smoothed_vertices",):
        got, want = getattr(nat, name), getattr(ref, name)
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), name


@pytest.mark.parametrize("k", [1, 2])
@pytest.mark.parametrize("r", [0.2, 0.7, 1.5])
def test_values_in_gangs_by_whole_blocks_depend_on_the_window_alone(mesh, monkeypatch, r, k):
    # VALUES adds a block of 16 indices wholly inside a window as one sum: at
    # 0.7 and 1.5 most of the sphere's blocks are, at 0.2 few. Equal to the
    # one-source search to round-off, and the same bits whatever the gangs
    # (the blocks of sources, the threads): which blocks a source takes whole
    # is its window's matter alone.
    v, topo = mesh
    values = np.random.default_rng(4).normal(size=(len(v), k))
    data = values[:, 0] if k == 1 else values
    monkeypatch.setattr(native, "GANG_RADIUS", np.inf)
    single = window_sums.window_rows(VALUES, topo, v, r, data, backend="native", threads=1)
    monkeypatch.setattr(native, "GANG_RADIUS", 0.0)
    gangs = window_sums.window_rows(VALUES, topo, v, r, data, backend="native", threads=1)
    assert np.array_equal(gangs[:, -1], single[:, -1])
    np.testing.assert_allclose(gangs[:, :-1], single[:, :-1], rtol=0, atol=1e-12 * np.abs(single[:, :-1]).max())
    for block, threads in ((7, 1), (100, 2), (13, 3), (1, 1)):
        monkeypatch.setattr(window_sums, "BLOCK_SOURCES", block)
        rows = window_sums.window_rows(VALUES, topo, v, r, data, backend="native", threads=threads)
        assert np.array_equal(rows, gangs), (block, threads)
