"""The cluster search (issue 18.1, cluster_windows.c): the same windows as numpy, whole clusters taken at once.

The path is forced with ``native.CLUSTER_RADIUS = 0`` (every UMBRELLA and
VALUES call) and small cells, so that the meshes stay small and many
clusters still fall wholly inside the balls. The counts (members and edge
points) must be numpy's exactly, the sums to 1e-12 relative; the rows must
not depend on the threads, the blocks or the cell size.
"""

import os

import numpy as np
import pytest
from test_native import _all_rows, _degenerate_meshes, _reference_rows, assert_close
from thin_parts import THIN

from blender_addon.core import MeshTopology, compute_roughness, load_mesh, native, shapes, window_sums
from blender_addon.core.native import UMBRELLA, VALUES

ok, why = native.available()
pytestmark = pytest.mark.skipif(not ok, reason=f"the native kernel is unavailable: {why}")

MODES = (UMBRELLA, VALUES)


@pytest.fixture(params=[(1.0 / 3.0, 1), (0.15, 1), (0.1, 3)], ids=["cells r/3", "cells 0.15 r", "3 levels from 0.1 r"])
def clusters(request, monkeypatch):
    """The cluster search forced for UMBRELLA and VALUES: cells of two sizes (in radii), and three nested levels."""
    monkeypatch.setattr(native, "CLUSTER_RADIUS", 0.0)
    monkeypatch.setattr(native, "CLUSTER_CELL", request.param[0])
    monkeypatch.setattr(native, "CLUSTER_LEVELS", request.param[1])
    return request.param


@pytest.fixture(scope="module")
def bumpy():
    v, f = shapes.cube_sphere(12)
    v = shapes.displace(v, f, np.ones(len(v), bool), amplitude=0.06, wavelength=0.7, seed=3)
    v = v + np.random.default_rng(0).normal(scale=0.01, size=v.shape)
    return v, f, MeshTopology.build(len(v), f)


def _rows(topo, v, r, threads=2):
    values = np.random.default_rng(7).normal(size=(len(v), 3))
    return {
        m: window_sums.window_rows(m, topo, v, r, values if m == VALUES else None, threads=threads, backend="native")
        for m in MODES
    }, values


def _numpy_rows(topo, v, r, values):
    return {m: window_sums.window_rows(m, topo, v, r, values if m == VALUES else None, backend="numpy") for m in MODES}


def _assert_same_windows(got, want):
    for m in MODES:
        assert np.array_equal(got[m][:, -1], want[m][:, -1]), m  # members and edge points, exactly
        assert_close(got[m], want[m], rel=1e-12)


def _taken_whole(topo, v, r):
    """How many (source, cluster) pairs the search takes whole: the path must really be exercised."""
    km = native.kernel_mesh(topo)
    p = native.checked_positions(v, km.n)
    cl = native.window_calls.Clusters(native.load(), km, p, np.zeros(1), 0, native.CLUSTER_CELL * r).levels[0]
    centre = cl.centre.reshape(-1, 3)
    d = np.linalg.norm(centre[None, :, :] - p[::17, None, :], axis=2)
    return int(((d + cl.radius[None, :]) < r * (1 - 1e-9)).sum()), cl


def test_the_clusters_are_connected_pieces_of_cells(bumpy, monkeypatch):
    v, f, topo = bumpy
    monkeypatch.setattr(native, "CLUSTER_CELL", 1.0 / 3.0)
    _, cl = _taken_whole(topo, v, 0.4)
    label = cl.label
    assert label.min() == 0 and label.max() == cl.count - 1
    assert np.array_equal(np.bincount(label), cl.size)
    # Each cluster is connected over its own edges: a BFS inside it reaches all of it.
    e = topo.edges
    same = label[e[:, 0]] == label[e[:, 1]]
    adj = [[] for _ in range(len(v))]
    for a, b in e[same]:
        adj[a].append(b)
        adj[b].append(a)
    seen = np.zeros(len(v), bool)
    for K in range(cl.count):
        start = int(np.flatnonzero(label == K)[0])
        stack, seen[start] = [start], True
        while stack:
            for b in adj[stack.pop()]:
                if not seen[b]:
                    seen[b] = True
                    stack.append(b)
    assert seen.all()
    # The bounding spheres hold their members; the boundary lists are exactly the half-edges that leave.
    centre = cl.centre.reshape(-1, 3)
    assert np.all(np.linalg.norm(v - centre[label], axis=1) <= cl.radius[label])
    assert cl.bptr[-1] == int((~same).sum()) * 2
    pairs = cl.bslot.reshape(-1, 2)[: cl.bptr[-1]]
    assert np.all(label[topo.indices[pairs[:, 1]]] != label[pairs[:, 0]])
    owner = np.repeat(np.arange(cl.count), np.diff(cl.bptr))
    assert np.array_equal(label[pairs[:, 0]], owner)


def test_each_level_is_a_union_of_clusters_of_the_level_below(bumpy):
    # What makes several levels exact: a coarse cluster decided first never holds a finer one taken before.
    v, _, topo = bumpy
    km = native.kernel_mesh(topo)
    p = native.checked_positions(v, km.n)
    cl = native.window_calls.Clusters(native.load(), km, p, np.zeros(1), 0, 0.05, levels=4)
    counts = [lv.count for lv in cl.levels]
    assert counts == sorted(counts, reverse=True) and counts[0] > counts[-1] > 1
    for fine, coarse in zip(cl.levels[:-1], cl.levels[1:]):
        parent = np.full(fine.count, -1)
        parent[fine.label] = coarse.label
        assert np.array_equal(parent[fine.label], coarse.label)
    with pytest.raises(ValueError, match="levels"):
        native.window_calls.Clusters(native.load(), km, p, np.zeros(1), 0, 0.05, levels=9)


@pytest.mark.parametrize("r", [0.09, 0.3, 0.7, 1.3])
def test_cluster_rows_equal_the_plain_bfs_and_numpy(bumpy, r, clusters):
    v, _, topo = bumpy
    if r >= 0.3:
        assert _taken_whole(topo, v, r)[0] > 0
    got, values = _rows(topo, v, r)
    _assert_same_windows(got, _numpy_rows(topo, v, r, values))
    all_rows, data = _all_rows(topo, v, r, "native")
    plain = _reference_rows(topo, v, r, data)
    for m in MODES:
        assert_close(all_rows[m], plain[m], rel=1e-11)
        assert np.array_equal(all_rows[m][:, -1], plain[m][:, -1])


@pytest.mark.parametrize("name", sorted(THIN))
def test_cluster_rows_on_thin_parts(name, clusters):
    # Two sheets in one ball: a cluster of the far sheet may lie inside the ball, but is never reached.
    make, r = THIN[name]
    v, f = make()
    topo = MeshTopology.build(len(v), f)
    got, values = _rows(topo, v, r)
    _assert_same_windows(got, _numpy_rows(topo, v, r, values))


@pytest.mark.parametrize("name", sorted(_degenerate_meshes()))
def test_cluster_rows_on_degenerate_meshes(name, clusters):
    v, f, r = _degenerate_meshes()[name]
    topo = MeshTopology.build(len(v), f)
    got, values = _rows(topo, v, r)
    _assert_same_windows(got, _numpy_rows(topo, v, r, values))


def test_a_vertex_exactly_on_the_sphere_and_one_huge_triangle(clusters):
    # A grid whose vertices fall exactly at distance r of many sources (r a whole number of steps),
    # plus one triangle far larger than the ball, joined to the grid at a corner.
    v, f = shapes.grid(9)
    v = np.asarray(v, float)
    step = float(np.min(np.abs(np.diff(np.unique(v[:, 0])))))
    n = len(v)
    v = np.vstack([v, [[50.0, 0.0, 0.0], [0.0, 50.0, 0.0]]])
    f = np.vstack([f, [[0, n, n + 1]]])
    topo = MeshTopology.build(len(v), f)
    for r in (2 * step, 3 * step, 1e3):
        got, values = _rows(topo, v, r)
        _assert_same_windows(got, _numpy_rows(topo, v, r, values))


def test_cluster_rows_do_not_depend_on_threads_or_blocks(bumpy, monkeypatch, clusters):
    v, _, topo = bumpy
    base, _ = _rows(topo, v, 0.5, threads=1)
    monkeypatch.setattr(window_sums, "BLOCK_SOURCES", 7)
    for threads in (1, 2, 5):
        rows, _ = _rows(topo, v, 0.5, threads=threads)
        for m in MODES:
            assert np.array_equal(rows[m], base[m]), (m, threads)
    # A queue of one entry grows, and the rows stay the same bit for bit.
    monkeypatch.setattr(window_sums, "_take_scratch", lambda n: native.Scratch(n, capacity=1))
    rows, _ = _rows(topo, v, 0.5)
    for m in MODES:
        assert np.array_equal(rows[m], base[m])


def test_the_cluster_search_is_chosen_by_the_radius(bumpy, monkeypatch):
    v, _, topo = bumpy
    km = native.kernel_mesh(topo)
    edge = km.mean_edge_length(v)
    monkeypatch.setattr(native, "CLUSTER_RADIUS", 6.0)
    assert km.mode_for(VALUES, v, 6.0 * edge) == VALUES | native.CLUSTERS
    assert km.mode_for(UMBRELLA, v, 6.0 * edge) == UMBRELLA | native.CLUSTERS
    assert km.mode_for(VALUES, v, 5.0 * edge) == VALUES | native.GANGS
    assert km.mode_for(native.TENSORS, v, 6.0 * edge) == native.TENSORS | native.GANGS  # never the clusters
    monkeypatch.setattr(native, "CLUSTER_RADIUS", np.inf)
    assert not km.mode_for(VALUES, v, 1e9 * edge) & native.CLUSTERS


def test_roughness_with_clusters_equals_numpy(monkeypatch):
    v, f = shapes.cube_sphere(10)
    v = shapes.displace(v, f, np.ones(len(v), bool), amplitude=0.05, wavelength=0.5, seed=5)
    kw = dict(epsilon=0.06, curvature_radius=0.02, iterations=2)
    ref = compute_roughness(v, f, backend="numpy", **kw)
    monkeypatch.setattr(native, "CLUSTER_RADIUS", 0.0)
    nat = compute_roughness(v, f, backend="native", threads=2, **kw)
    for field in ("curvature", "curvature_smoothed", "average_curvature", "smoothed_vertices", "roughness"):
        assert_close(getattr(nat, field), getattr(ref, field))


@pytest.mark.parametrize("name", ["fandisk.obj", "bimba_original.off"])
def test_cluster_rows_on_the_shared_meshes(shared_dir, name, clusters):
    v, f = load_mesh(os.path.join(shared_dir, "meshes", name))
    v = np.asarray(v, float)
    topo = MeshTopology.build(len(v), f)
    side = float((v.max(0) - v.min(0)).max())
    r = 0.02 * side  # the averages' 2 epsilon
    got, values = _rows(topo, v, r)
    _assert_same_windows(got, _numpy_rows(topo, v, r, values))


def test_a_far_vertex_and_tiny_cells_keep_the_levels_nested(bumpy, monkeypatch):
    # Cells 1e-12 of the radius and a loose vertex 1e200 away: the cell indices pass 2^63 and are bounded, and
    # the coarser levels still nest, so the rows stay numpy's.
    v, f, _ = bumpy
    v = np.vstack([v, [[1e200, 0.0, 0.0]]])
    topo = MeshTopology.build(len(v), f)
    monkeypatch.setattr(native, "CLUSTER_RADIUS", 0.0)
    monkeypatch.setattr(native, "CLUSTER_CELL", 1e-12)
    monkeypatch.setattr(native, "CLUSTER_LEVELS", 3)
    got, values = _rows(topo, v, 0.5)
    _assert_same_windows(got, _numpy_rows(topo, v, 0.5, values))
    assert got[VALUES][-1, -1] == 1  # the loose vertex's window is itself
