"""Local windows W(v, r) and their edge points are exactly spec §1's.

- On small hand-made meshes whose coordinates make the answer computable by
  hand, the window vertices, the edge points' edges, their t and positions
  are exactly the spec's.
- The connectivity rule: a second sheet inside the ball, not connected
  to v inside the ball, is not in the window.
- The vectorised chunked search (the numpy backend) equals a plain
  pure-Python breadth-first search, vertex by vertex, whatever the chunk
  size and the stamp budget. test_native.py holds the native kernel's sums
  to the same plain search.
"""

from collections import deque
from math import sqrt

import numpy as np
import pytest

from blender_addon.core import MeshTopology, iter_local_windows, local_window, shapes
from blender_addon.core import windows as windows_mod

# --------------------------------------------------------------------------- helpers


def _edge_point_dict(w):
    return {(int(a), int(b)): float(t) for a, b, t in zip(w.edge_a, w.edge_b, w.edge_t)}


def _check_edge_point_geometry(pos, w):
    """Every edge point lies on its edge at t, on the sphere, t in (0, 1], a in, b out."""
    pv = pos[w.vertex]
    r = w.radius
    assert len(w.edge_points) == len(w.edge_a) == len(w.edge_b) == len(w.edge_t)
    if len(w.edge_t) == 0:
        return
    assert np.all(w.edge_t > 0) and np.all(w.edge_t <= 1)
    expected = pos[w.edge_a] + w.edge_t[:, None] * (pos[w.edge_b] - pos[w.edge_a])
    np.testing.assert_allclose(w.edge_points, expected, rtol=0, atol=1e-12 * max(r, 1.0))
    np.testing.assert_allclose(np.linalg.norm(w.edge_points - pv, axis=1), r, rtol=1e-12)
    assert np.all(np.isin(w.edge_a, w.vertices))
    assert not np.any(np.isin(w.edge_b, w.vertices))
    assert np.all(np.linalg.norm(pos[w.edge_a] - pv, axis=1) < r)
    assert np.all(np.linalg.norm(pos[w.edge_b] - pv, axis=1) >= r)


def _boundary_edges(f):
    sides = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(sides, axis=0, return_counts=True)
    return {tuple(e) for e in uniq[count == 1].tolist()}


# A fan of four triangles around vertex 0 at the origin; the rim edges are boundary edges.
FAN_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float)
FAN_F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])


def _grid3():
    """A 3x3 grid: vertex 3 i + j at (i, j, 0), each unit square cut along (i, j)-(i+1, j+1)."""
    v = np.array([[i, j, 0] for i in range(3) for j in range(3)], dtype=float)
    f = []
    for i in range(2):
        for j in range(2):
            a, b, c, d = 3 * i + j, 3 * (i + 1) + j, 3 * (i + 1) + j + 1, 3 * i + j + 1
            f += [[a, b, c], [a, c, d]]
    return v, np.array(f)


# --------------------------------------------------------------------------- hand-made meshes


def test_fan_centre_window_smaller_than_the_spokes():
    topo = MeshTopology.build(5, FAN_F)
    w = local_window(topo, FAN_V, 0, 0.5)
    assert w.vertices.tolist() == [0]
    assert _edge_point_dict(w) == {(0, 1): 0.5, (0, 2): 0.5, (0, 3): 0.5, (0, 4): 0.5}
    np.testing.assert_array_equal(w.edge_points, 0.5 * FAN_V[1:])
    _check_edge_point_geometry(FAN_V, w)


def test_fan_vertex_exactly_on_the_sphere_is_outside_with_t_equal_to_one():
    """The ball is open: |p_b - p_v| = r puts b outside, and its edge point is b itself (t = 1)."""
    topo = MeshTopology.build(5, FAN_F)
    w = local_window(topo, FAN_V, 0, 1.0)
    assert w.vertices.tolist() == [0]
    assert _edge_point_dict(w) == {(0, 1): 1.0, (0, 2): 1.0, (0, 3): 1.0, (0, 4): 1.0}
    np.testing.assert_array_equal(w.edge_points, FAN_V[1:])


def test_fan_whole_mesh_inside_gives_no_edge_point():
    topo = MeshTopology.build(5, FAN_F)
    w = local_window(topo, FAN_V, 0, 1.5)
    assert w.vertices.tolist() == [0, 1, 2, 3, 4]
    assert len(w.edge_t) == 0 and w.edge_points.shape == (0, 3)


def test_fan_rim_vertex_window_by_hand():
    """From vertex 1 = (1, 0, 0), r = 1.2: only 0 is within reach (2 and 4 are at sqrt 2,
    3 at 2). Edge points, by hand:
      (1, 2), (1, 4): |t (-1, +-1, 0)| = 1.2              -> t = 1.2 / sqrt 2  (boundary edges)
      (0, 2), (0, 4): |(-1, t, 0)| = 1.2                  -> t = sqrt 0.44
      (0, 3):         |(-1 - t, 0, 0)| = 1.2              -> t = 0.2
    """
    topo = MeshTopology.build(5, FAN_F)
    w = local_window(topo, FAN_V, 1, 1.2)
    assert w.vertices.tolist() == [0, 1]
    expected = {(1, 2): 1.2 / sqrt(2), (1, 4): 1.2 / sqrt(2), (0, 2): sqrt(0.44), (0, 4): sqrt(0.44), (0, 3): 0.2}
    got = _edge_point_dict(w)
    assert set(got) == set(expected)
    for k, t in expected.items():
        assert got[k] == pytest.approx(t, abs=1e-15), k
    by_edge = {k: p for k, p in zip(zip(w.edge_a.tolist(), w.edge_b.tolist()), w.edge_points)}
    np.testing.assert_allclose(by_edge[(0, 3)], [-0.2, 0, 0], atol=1e-15)
    np.testing.assert_allclose(by_edge[(0, 2)], [0, sqrt(0.44), 0], atol=1e-15)
    np.testing.assert_allclose(by_edge[(1, 4)], [1 - 1.2 / sqrt(2), -1.2 / sqrt(2), 0], atol=1e-15)
    # Boundary edges (the rim) give edge points like any other edge.
    boundary = _boundary_edges(FAN_F)
    assert {(1, 2), (1, 4)} <= {tuple(sorted(k)) for k in got} & boundary
    _check_edge_point_geometry(FAN_V, w)


def test_grid_centre_window_by_hand():
    """Centre (1, 1) of the 3x3 grid, r = 1.2: its four axis neighbours are in (distance 1),
    the corners out (sqrt 2).
      diagonals (4, 0), (4, 8):        t = 1.2 / sqrt 2
      border edges from the neighbours to the corners, e.g. (1, 0) from (0, 1) to (0, 0):
      |(-1, -t, 0)| = 1.2  ->  t = sqrt 0.44, all eight of them boundary edges.
    """
    v, f = _grid3()
    topo = MeshTopology.build(9, f)
    w = local_window(topo, v, 4, 1.2)
    assert w.vertices.tolist() == [1, 3, 4, 5, 7]
    s = sqrt(0.44)
    expected = {
        (4, 0): 1.2 / sqrt(2),
        (4, 8): 1.2 / sqrt(2),
        (1, 0): s,
        (1, 2): s,
        (3, 0): s,
        (3, 6): s,
        (5, 2): s,
        (5, 8): s,
        (7, 6): s,
        (7, 8): s,
    }
    got = _edge_point_dict(w)
    assert set(got) == set(expected)
    for k, t in expected.items():
        assert got[k] == pytest.approx(t, abs=1e-15), k
    by_edge = {k: p for k, p in zip(zip(w.edge_a.tolist(), w.edge_b.tolist()), w.edge_points)}
    np.testing.assert_allclose(by_edge[(1, 0)], [0, 1 - s, 0], atol=1e-15)
    np.testing.assert_allclose(by_edge[(7, 8)], [2, 1 + s, 0], atol=1e-15)
    np.testing.assert_allclose(by_edge[(4, 8)], [1 + 0.6 * sqrt(2), 1 + 0.6 * sqrt(2), 0], atol=1e-15)
    boundary = _boundary_edges(f)
    on_boundary = {k for k in got if tuple(sorted(k)) in boundary}
    assert on_boundary == set(expected) - {(4, 0), (4, 8)}
    _check_edge_point_geometry(v, w)


def test_grid_corner_window_by_hand():
    """Corner (0, 0), r = 1.2: neighbours 1 = (0, 1) and 3 = (1, 0) are in.
      (0, 4): diagonal                               t = 1.2 / sqrt 2
      (1, 2): |(0, 1 + t, 0)| = 1.2                  t = 0.2
      (1, 4): |(t, 1, 0)| = 1.2                      t = sqrt 0.44
      (1, 5): |(t, 1 + t, 0)| = 1.2, t^2 + t - 0.22  t = (sqrt 1.88 - 1) / 2
    and the same by symmetry from 3.
    """
    v, f = _grid3()
    topo = MeshTopology.build(9, f)
    w = local_window(topo, v, 0, 1.2)
    assert w.vertices.tolist() == [0, 1, 3]
    q = (sqrt(1.88) - 1) / 2
    expected = {
        (0, 4): 1.2 / sqrt(2),
        (1, 2): 0.2,
        (1, 4): sqrt(0.44),
        (1, 5): q,
        (3, 6): 0.2,
        (3, 4): sqrt(0.44),
        (3, 7): q,
    }
    got = _edge_point_dict(w)
    assert set(got) == set(expected)
    for k, t in expected.items():
        assert got[k] == pytest.approx(t, abs=1e-15), k
    _check_edge_point_geometry(v, w)


def test_edge_point_t_is_tiny_but_positive_when_the_inside_end_touches_the_sphere():
    """The window vertex a sits 1e-12 inside the sphere: t is of that order, never 0."""
    v = np.array([[0, 0, 0], [1 - 1e-12, 0, 0], [2, 0, 0], [0.5, 1, 0], [1.5, 1, 0]], dtype=float)
    f = np.array([[0, 1, 3], [1, 4, 3], [1, 2, 4]])
    topo = MeshTopology.build(5, f)
    w = local_window(topo, v, 0, 1.0)
    assert w.vertices.tolist() == [0, 1]
    got = _edge_point_dict(w)
    assert 0 < got[(1, 2)] < 1e-10
    _check_edge_point_geometry(v, w)


# --------------------------------------------------------------------------- connectivity rule


def test_two_parallel_sheets_do_not_enter_each_others_windows():
    va, fa = shapes.grid(8, size=1.0)  # spacing 0.125
    vb = va + np.array([0.0, 0.0, 0.05])  # a second sheet 0.05 above, not connected
    v = np.concatenate([va, vb])
    f = np.concatenate([fa, fa + len(va)])
    n = len(va)
    topo = MeshTopology.build(len(v), f)
    r = 0.3
    for src in (40, 0, 8 + n):  # centre of sheet A, a corner of A, a vertex of B
        w = local_window(topo, v, src, r)
        near = np.flatnonzero(np.linalg.norm(v - v[src], axis=1) < r)
        own = near[(near < n) == (src < n)]
        other = near[(near < n) != (src < n)]
        assert len(other) >= 4  # the other sheet does enter the ball
        # The window is the whole disc of the source's own sheet, nothing of the other.
        assert w.vertices.tolist() == sorted(own.tolist())
        assert np.all((w.edge_b < n) == (src < n))
        _check_edge_point_geometry(v, w)


def _folded_strip(h=0.05):
    """A strip 0.2 wide, from x = 0 to 1 at z = 0, up by h at x = 1 and back to x = 0 at z = h.

    Vertex 3 c + k is column c (0..10 bottom, 11..21 top), row k (y = 0.1 k).
    """
    xs = np.concatenate([np.linspace(0, 1, 11), np.linspace(1, 0, 11)])
    zs = np.concatenate([np.zeros(11), np.full(11, h)])
    v = np.array([[x, 0.1 * k, z] for x, z in zip(xs, zs) for k in range(3)])
    f = []
    for c in range(21):
        for k in range(2):
            a, b = 3 * c + k, 3 * (c + 1) + k
            f += [[a, b, b + 1], [a, b + 1, a + 1]]
    return v, np.array(f), 33  # the first 33 vertices are the bottom sheet


def test_folded_strip_other_side_stays_out_unless_the_fold_is_in_the_ball():
    v, f, n_bottom = _folded_strip()
    topo = MeshTopology.build(len(v), f)
    src = 1  # (0, 0.1, 0) on the bottom sheet; (0, 0.1, 0.05) on the top sheet is 0.05 away
    top_near = [i for i in range(n_bottom, len(v)) if np.linalg.norm(v[i] - v[src]) < 0.3]
    assert len(top_near) >= 9
    w = local_window(topo, v, src, 0.3)
    assert w.vertices.max() < n_bottom
    expected = [i for i in range(n_bottom) if np.linalg.norm(v[i] - v[src]) < 0.3]
    assert w.vertices.tolist() == expected
    assert np.all(w.edge_b < n_bottom)
    _check_edge_point_geometry(v, w)

    # A ball that holds the fold: the top sheet is connected to the source inside it.
    w = local_window(topo, v, src, 1.5)
    assert w.vertices.tolist() == list(range(len(v)))
    assert len(w.edge_t) == 0

    # Next to the fold, the other side is reached through the fold within the ball.
    src = 3 * 9 + 1  # (0.9, 0.1, 0)
    w = local_window(topo, v, src, 0.25)
    reached_top = w.vertices[w.vertices >= n_bottom]
    near_top = [i for i in range(n_bottom, len(v)) if np.linalg.norm(v[i] - v[src]) < 0.25]
    assert reached_top.tolist() == near_top and len(near_top) > 0
    _check_edge_point_geometry(v, w)


# --------------------------------------------------------------------------- against a plain BFS


def _adjacency(n, f):
    adj = [set() for _ in range(n)]
    for a, b, c in f.tolist():
        for x, y in ((a, b), (b, c), (c, a)):
            if x != y:
                adj[x].add(y)
                adj[y].add(x)
    return [sorted(s) for s in adj]


def _reference_window(pos, adj, v, r):
    """Spec §1, literally: BFS over edges that never leaves the open ball, and one edge
    point per edge (a, b) with a in the window and b outside."""
    p = [tuple(map(float, q)) for q in pos]
    pv = p[v]
    r2 = r * r

    def d2(i):
        dx, dy, dz = p[i][0] - pv[0], p[i][1] - pv[1], p[i][2] - pv[2]
        return dx * dx + dy * dy + dz * dz

    inside = {v}
    todo = deque([v])
    points = {}
    while todo:
        a = todo.popleft()
        for b in adj[a]:
            if b in inside:
                continue
            if d2(b) < r2:
                inside.add(b)
                todo.append(b)
            else:
                # |u + t w| = r with u = p_a - p_v, w = p_b - p_a: the root in (0, 1].
                u = [p[a][k] - pv[k] for k in range(3)]
                w = [p[b][k] - p[a][k] for k in range(3)]
                qa = sum(x * x for x in w)
                qb = sum(x * y for x, y in zip(u, w))
                qc = sum(x * x for x in u) - r2
                points[(a, b)] = (-qb + sqrt(qb * qb - qa * qc)) / qa
    inside_edges = {(a, b) for a in inside for b in adj[a] if b in inside}
    return inside, points, inside_edges


def _chunk_windows(topo, pos, r, **kw):
    """{source: (vertex set, {(a, b): t}, directed inside edges, edge vectors)} from the chunks."""
    out = {}
    for ch in iter_local_windows(topo, pos, r, edge_vectors=True, inside_edges=True, **kw):
        for i, s in enumerate(ch.sources.tolist()):
            assert s not in out  # every source once
            vm = ch.vert_src == i
            em = ch.ep_src == i
            im = ch.in_src == i
            verts = ch.vert[vm].tolist()
            assert len(verts) == len(set(verts))  # no vertex twice in a window
            assert verts.count(s) == 1
            pts = {(a, b): t for a, b, t in zip(ch.ep_a[em].tolist(), ch.ep_b[em].tolist(), ch.ep_t[em].tolist())}
            assert len(pts) == int(em.sum())
            he = ch.in_halfedge[im]
            ins = list(zip(topo.halfedge_source[he].tolist(), topo.indices[he].tolist()))
            assert len(ins) == len(set(ins))
            vec = {
                (a, b): tuple(x) for a, b, x in zip(ch.ep_a[em].tolist(), ch.ep_b[em].tolist(), ch.ep_vec[em].tolist())
            }
            # The CSR half-edge of each edge point is the edge (a, b) itself.
            eh = ch.ep_halfedge[em]
            assert np.array_equal(topo.halfedge_source[eh], ch.ep_a[em])
            assert np.array_equal(topo.indices[eh], ch.ep_b[em])
            out[s] = (set(verts), pts, set(ins), vec)
    return out


@pytest.fixture(scope="module")
def random_mesh():
    """A displaced cube-sphere: 296 vertices, irregular edges of 0.1 to 0.4."""
    v, f = shapes.cube_sphere(7)
    v = shapes.displace(v, f, np.ones(len(v), bool), amplitude=0.06, wavelength=0.7, seed=3)
    v = v + np.random.default_rng(0).normal(scale=0.02, size=v.shape)
    return v, f, MeshTopology.build(len(v), f)


@pytest.mark.parametrize("r", [0.09, 0.3, 0.7, 1.3, 2.6])
def test_chunked_search_equals_a_plain_bfs(random_mesh, r):
    v, f, topo = random_mesh
    assert len(v) == 296
    adj = _adjacency(len(v), f)
    # Small chunks: each chunk's box then leaves most of the mesh out, which the
    # search must handle (the default chunk holds the whole of this small mesh).
    got = _chunk_windows(topo, v, r, chunk_size=16)
    assert sorted(got) == list(range(len(v)))
    sizes = []
    for s in range(len(v)):
        verts, pts, ins = _reference_window(v, adj, s, r)
        g_verts, g_pts, g_ins, g_vec = got[s]
        assert g_verts == verts, s
        assert set(g_pts) == set(pts), s
        for k, t in pts.items():
            assert abs(g_pts[k] - t) <= 1e-12, (s, k, g_pts[k], t)
            assert 0 < g_pts[k] <= 1
            a, b = k
            e = v[a] + g_pts[k] * (v[b] - v[a]) - v[s]
            assert np.allclose(g_vec[k], e, rtol=0, atol=1e-12)
        assert g_ins == ins, s
        sizes.append(len(verts))
    # The radii span one-ring-only windows to the whole sphere.
    if r == 0.09:
        assert max(sizes) == 1
    if r == 2.6:
        assert min(sizes) == len(v)
        assert all(not got[s][1] for s in got)


def test_iter_local_windows_agrees_with_local_window(random_mesh):
    v, f, topo = random_mesh
    r = 0.45
    got = _chunk_windows(topo, v, r)
    n_points = 0
    for s in range(0, len(v), 3):
        w = local_window(topo, v, s, r)
        assert w.vertex == s and w.radius == r
        g_verts, g_pts, _, _ = got[s]
        assert w.vertices.tolist() == sorted(g_verts)
        assert _edge_point_dict(w) == g_pts
        _check_edge_point_geometry(v, w)
        n_points += len(w.edge_t)
    assert n_points > 1000


def test_windows_of_a_subset_of_sources(random_mesh):
    v, _, topo = random_mesh
    r = 0.5
    full = _chunk_windows(topo, v, r)
    sub = np.array([5, 290, 17, 0, 133])
    part = _chunk_windows(topo, v, r, sources=sub)
    assert sorted(part) == sorted(sub.tolist())
    for s in sub.tolist():
        assert part[s] == full[s]


@pytest.mark.parametrize("r", [0.3, 0.9])
def test_chunking_and_budget_give_identical_windows(random_mesh, monkeypatch, r):
    v, _, topo = random_mesh
    base = _chunk_windows(topo, v, r)
    for size in (1, 7, 64, 10_000):
        assert _chunk_windows(topo, v, r, chunk_size=size) == base, size
    # A tiny stamp budget makes the search split chunks and fall back to
    # per-source matrices.
    monkeypatch.setattr(windows_mod, "STAMP_BUDGET", 200)
    assert _chunk_windows(topo, v, r, chunk_size=50) == base


def test_progress_of_the_window_search_reaches_one(random_mesh):
    v, _, topo = random_mesh
    seen = []
    n = 0
    for ch in iter_local_windows(topo, v, 0.3, chunk_size=50, progress=seen.append):
        n += len(ch.sources)
    assert n == len(v)
    assert len(seen) >= 6
    assert all(0 <= x <= 1 for x in seen)
    assert seen == sorted(seen) and seen[-1] == 1.0


@pytest.mark.parametrize("r", [0.09, 0.3, 0.7, 1.3])
def test_lighter_outputs_are_the_same_windows(random_mesh, r):
    """``members=False``, ``edge_ends=False`` and ``vector_sums=True`` leave out
    parts of the windows, and change nothing in what they keep."""
    v, f, topo = random_mesh
    full = {}
    for ch in iter_local_windows(topo, v, r, edge_vectors=True, chunk_size=40):
        s = len(ch.sources)
        for k, src in enumerate(ch.sources):
            mine = ch.ep_src == k
            full[int(src)] = (np.sort(ch.vert[ch.vert_src == k]), ch.ep_vec[mine].sum(axis=0), int(mine.sum()))
        assert s > 0
    seen = set()
    for ch in iter_local_windows(
        topo, v, r, edge_vectors=True, members=False, edge_ends=False, vector_sums=True, chunk_size=40
    ):
        assert len(ch.vert) == len(ch.vert_src) == 0
        assert len(ch.ep_a) == len(ch.ep_b) == len(ch.ep_t) == len(ch.ep_halfedge) == 0
        assert ch.ep_vec is None
        for k, src in enumerate(ch.sources):
            _, total, count = full[int(src)]
            assert ch.ep_count[k] == count
            np.testing.assert_allclose(ch.ep_vec_sum[k], total, rtol=0, atol=1e-12)
            seen.add(int(src))
    assert seen == set(full) == set(range(len(v)))
    # The sums need no edge_vectors=True: the same numbers without it.
    for ch, alone in zip(
        iter_local_windows(topo, v, r, edge_vectors=True, vector_sums=True, chunk_size=40),
        iter_local_windows(topo, v, r, vector_sums=True, chunk_size=40),
    ):
        assert np.array_equal(alone.sources, ch.sources)
        assert np.array_equal(alone.ep_vec_sum, ch.ep_vec_sum) and np.array_equal(alone.ep_count, ch.ep_count)
    # Window vertices alone, without the edge ends: the same sets.
    for ch in iter_local_windows(topo, v, r, edge_ends=False, chunk_size=40):
        for k, src in enumerate(ch.sources):
            assert np.array_equal(np.sort(ch.vert[ch.vert_src == k]), full[int(src)][0])


@pytest.mark.parametrize("r", [0.09, 0.3, 0.7, 1.3])
def test_value_sums_in_the_search_equal_window_sums(random_mesh, r):
    """``values=`` sums over the members during the search, as window_sums does after it."""
    v, f, topo = random_mesh
    values = np.random.default_rng(5).random(len(v))
    plain = {}
    for ch in iter_local_windows(topo, v, r, chunk_size=40):
        total, count = windows_mod.window_sums(ch, values)
        plain.update({int(s): (t, c) for s, t, c in zip(ch.sources, total, count)})
    n = 0
    for ch in iter_local_windows(topo, v, r, members=False, edge_ends=False, values=values, chunk_size=40):
        for s, t, c in zip(ch.sources, ch.value_sum, ch.member_count):
            assert c == plain[int(s)][1]
            assert abs(t - plain[int(s)][0]) <= 1e-12 * max(1.0, abs(t))
            n += 1
    assert n == len(v)
