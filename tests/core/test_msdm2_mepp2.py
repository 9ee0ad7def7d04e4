"""MSDM2 by MEPP2's rules (spec §6, "MEPP2 window"): MEPP2's own values, the walk, both backends, the old rule."""

import glob
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from blender_addon.core import mepp2_window as mw
from blender_addon.core import native
from blender_addon.core.curvature import edge_tensors
from blender_addon.core.masking import masking_noise
from blender_addon.core.mesh import MeshTopology
from blender_addon.core.mesh import maxdim as bbox_maxdim
from blender_addon.core.msdm2 import msdm2, msdm2_directed
from blender_addon.core.native import mepp2 as native_mepp2
from blender_addon.core.shapes import displace, grid, icosphere

SHARED = Path(__file__).resolve().parents[2].parent / "shared"
NATIVE_DIR = Path(native.__file__).resolve().parent

# MEPP2's values (../shared/reference/README.md): (dist->ref, ref->dist, symmetric).
MEPP2 = {
    "bimba_noise0015.off": (0.491359, 0.464303, 0.477831),
    "bimba_deformed.obj": (0.390897, 0.372344, 0.381620),
}
# window="full", saved from the code before MEPP2's rules became the default
# (commit 2103aaf): (symmetric, dist->ref, ref->dist).
FULL_SPHERE = (0.10747544794276746, 0.10734940260882278, 0.10760149327671215)
FULL_BIMBA = {
    "bimba_noise0015.off": (0.47776098924508076, 0.48574469519860886, 0.46977728329155266),
    "bimba_deformed.obj": (0.3816614634826973, 0.3868916756750639, 0.3764312512903307),
}


# --- a library that holds the walk -------------------------------------------------


@pytest.fixture(scope="module")
def walk_lib(tmp_path_factory):
    """The kernel with ``mepp2_window.c``: the project's own where it has it, else built here from every ``*.c``."""
    ok, _ = native_mepp2.available()
    if ok:
        yield
        return
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        pytest.skip("the kernel library has no MEPP2 window and there is no C compiler to build one")
    lib = tmp_path_factory.mktemp("kernel") / "kernel_with_walk.so"
    sources = sorted(glob.glob(str(NATIVE_DIR / "*.c")))
    subprocess.run([cc, *native.CFLAGS, "-o", str(lib), *sources, "-lm"], check=True, capture_output=True)
    mp = pytest.MonkeyPatch()
    mp.setenv("ROUGHNESS_NATIVE_LIB", str(lib))
    native._reset_for_tests()
    try:
        assert native_mepp2.available()[0], native_mepp2.available()[1]
        yield
    finally:
        mp.undo()
        native._reset_for_tests()


# --- meshes ---------------------------------------------------------------------


def bumpy(level=3, seed=0):
    v, f = icosphere(level)
    return displace(v, f, np.ones(len(v), bool), 0.03, 0.5, seed), f


@pytest.fixture(scope="module")
def pair():
    v, f = bumpy(3)
    return v, f, masking_noise(v, None, 0.002, seed=2)


@pytest.fixture(scope="module")
def bimba():
    path = SHARED / "meshes" / "bimba_original.off"
    if not path.is_file():
        pytest.skip(f"the shared data folder is absent ({path} not found)")
    from blender_addon.core.io import load_mesh

    return load_mesh(path)


def load_reference(name):
    from blender_addon.core.io import load_mesh

    return load_mesh(SHARED / "reference" / name)


def awkward_grid():
    """A bordered grid of unit spacing with a duplicated vertex (zero-length edges) and vertices on the spheres."""
    v, f = grid(8, 8.0)  # 9 x 9 vertices, spacing exactly 1, centred at 0
    v[:, 2] = 0.02 * np.maximum(v[:, 0], 0.0) ** 2 * (1.0 + 0.1 * v[:, 1])  # flat for x <= 0, curved beyond
    # A sliver: vertex 40's twin at the same place, joined by a zero-area face.
    n = len(v)
    v = np.vstack([v, v[40]])
    f = np.vstack([f, [[40, 41, n]]])
    return v, f


# --- MEPP2's values ----------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(MEPP2))
def test_bimba_pairs_within_0_2_percent_of_mepp2(bimba, name):
    """Measured: noise +0.002% / -0.03% / -0.01%, deformed -0.006% / -0.03% / -0.02% (dist->ref, ref->dist, sym)."""
    v0, f0 = bimba
    v1, f1 = load_reference(name)
    res = msdm2(v0, f0, v1, f1, return_local=True)
    dr, rd, sym = MEPP2[name]
    assert res.dist_to_ref == pytest.approx(dr, rel=0.002)
    assert res.ref_to_dist == pytest.approx(rd, rel=0.002)
    assert res.value == pytest.approx(sym, rel=0.002)
    g, local = msdm2_directed(v0, f0, v1, f1)
    assert g == res.dist_to_ref and np.array_equal(local, res.local_dist)
    g, _ = msdm2_directed(v1, f1, v0, f0)
    assert g == res.ref_to_dist


def test_bimba_against_itself_is_exactly_zero(bimba):
    v, f = bimba
    res = msdm2(v, f, v, f, return_local=True)
    assert res.value == 0.0 and res.dist_to_ref == 0.0 and res.ref_to_dist == 0.0
    assert not res.local_dist.any() and not res.local_ref.any()


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_a_mesh_against_itself_is_exactly_zero(walk_lib, pair, backend):
    v, f, _ = pair
    assert msdm2(v, f, v, f, backend=backend) == 0.0
    g, local = msdm2_directed(v, f, v, f, backend=backend)
    assert g == 0.0 and not local.any()


# --- invariance --------------------------------------------------------------------


def test_invariant_to_rigid_motion_and_uniform_scale(pair):
    v, f, w = pair
    base = msdm2(v, f, w, f)
    assert 0.05 < base < 0.5
    quarter = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # keeps the box, hence D
    shift = np.array([10.0, -4.0, 2.5])
    assert msdm2(v @ quarter.T + shift, f, w @ quarter.T + shift, f) == pytest.approx(base, rel=1e-9)
    assert msdm2(3.7 * v + shift, f, 3.7 * w + shift, f) == pytest.approx(base, rel=1e-9)
    # A general rotation changes the box: with D fixed the value is kept.
    q, _ = np.linalg.qr(np.random.default_rng(5).normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    d = 1.3
    fixed = msdm2(v, f, w, f, maxdim=d)
    assert msdm2(v @ q.T + shift, f, w @ q.T + shift, f, maxdim=d) == pytest.approx(fixed, rel=1e-9)
    assert msdm2(2.5 * v @ q.T, f, 2.5 * w @ q.T, f, maxdim=2.5 * d) == pytest.approx(fixed, rel=1e-9)


def test_each_direction_takes_d_from_its_sampled_mesh(pair):
    v, f, w = pair
    big = w * 1.0  # the same shape...
    big[np.argmax(big[:, 0])] += [0.2, 0, 0]  # ...with one vertex pulled out: its box is wider
    res = msdm2(v, f, big, f, return_local=True)
    assert res.maxdim == pytest.approx(bbox_maxdim(big))
    g_rd, _ = msdm2_directed(big, f, v, f)  # v sampled: D = v's own box
    g_rd_fixed, _ = msdm2_directed(big, f, v, f, maxdim=bbox_maxdim(v))
    assert res.ref_to_dist == g_rd == g_rd_fixed


# --- the old rule stays reachable -----------------------------------------------------


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_window_full_gives_the_values_before_mepp2(walk_lib, pair, backend):
    v, f, w = pair
    res = msdm2(v, f, w, f, return_local=True, window="full", backend=backend)
    assert (res.value, res.dist_to_ref, res.ref_to_dist) == pytest.approx(FULL_SPHERE, rel=1e-12)
    g, _ = msdm2_directed(v, f, w, f, window="full", backend=backend)
    assert g == pytest.approx(FULL_SPHERE[1], rel=1e-12)
    assert msdm2(v, f, w, f, backend=backend) != pytest.approx(FULL_SPHERE[0], rel=1e-3)


@pytest.mark.parametrize("name", sorted(FULL_BIMBA))
def test_window_full_gives_the_values_before_mepp2_on_bimba(bimba, name):
    v0, f0 = bimba
    v1, f1 = load_reference(name)
    res = msdm2(v0, f0, v1, f1, return_local=True, window="full")
    assert (res.value, res.dist_to_ref, res.ref_to_dist) == pytest.approx(FULL_BIMBA[name], rel=1e-12)


# --- the walk ------------------------------------------------------------------------


def mepp2_walk_literal(topology, positions, radius, s, rule):
    """MEPP2's walk transcribed literally, one centre: a stack, a visited set, the direction test.

    Returns the visited vertices (centre first) and the used half-edges as ``(a, b, t, inside)``.
    """
    o = positions[s]
    visited, stack, used = [s], [s], []
    seen = {s}
    while stack:
        a = stack.pop()
        pa = positions[a]
        for k in range(topology.indptr[a], topology.indptr[a + 1]):
            b = int(topology.indices[k])
            vec = positions[b] - pa
            if not (a == s or float(vec @ (pa - o)) > 0.0):
                continue
            t, inside, _ = mw.clip(vec[None], (pa - o)[None], radius, rule)
            used.append((a, b, float(t[0]), bool(inside[0])))
            if inside[0] and b not in seen:
                seen.add(b)
                visited.append(b)
                stack.append(b)
    return visited, used


@pytest.mark.parametrize("rule", [mw.CURVATURE, mw.STATISTICS])
@pytest.mark.parametrize("radius", [0.6, 1.0, 2.0, 3.5])
def test_walk_equals_the_literal_depth_first_walk(rule, radius):
    v, f = awkward_grid()
    topo = MeshTopology.build(len(v), f)
    sources = np.arange(len(v))
    wk = mw.walk(topo, v, radius, sources, rule)
    for s in sources:
        visited, used = mepp2_walk_literal(topo, v, radius, s, rule)
        got_v = [s] + sorted(wk.vert[wk.vert_src == s].tolist())
        assert got_v[0] == visited[0] and sorted(got_v[1:]) == sorted(visited[1:])
        m = wk.edge_src == s
        got = sorted(
            zip(
                topo.halfedge_source[wk.edge_slot[m]].tolist(),
                topo.indices[wk.edge_slot[m]].tolist(),
                wk.edge_t[m].tolist(),
                wk.edge_inside[m].tolist(),
            )
        )
        assert got == sorted(used)
        # Every vertex once, every edge at most once (never from both ends).
        assert len(set(visited)) == len(visited)
        edges = [tuple(sorted((a, b))) for a, b, _, _ in used]
        assert len(set(edges)) == len(edges)


def test_walk_skips_the_edges_that_point_back():
    # A flat fan: centre 0, a ring 1..6 at distance 1 and an outer vertex 7 beyond vertices 1 and 2.
    ang = np.arange(6) * np.pi / 3
    ring = np.c_[np.cos(ang), np.sin(ang), np.zeros(6)]
    far = 1.6 * np.array([np.cos(np.pi / 6), np.sin(np.pi / 6), 0.0])
    v = np.vstack([[0, 0, 0], ring, far])
    f = np.array([[0, i, i % 6 + 1] for i in range(1, 7)] + [[1, 7, 2]])
    topo = MeshTopology.build(len(v), f)
    wk = mw.walk(topo, v, 1.5, [0], mw.STATISTICS)
    assert sorted(wk.vert.tolist()) == [1, 2, 3, 4, 5, 6]
    pairs = {(int(topo.halfedge_source[k]), int(topo.indices[k])) for k in wk.edge_slot}
    # The ring's edges run along the sphere, not away from the centre: none is used; nor are edges back to 0.
    assert not any(b == 0 or (a > 0 and 0 < b < 7) for a, b in pairs)
    # The edges to 7 leave the ball: each gives one edge point, from the ring vertex's side.
    assert pairs == {(0, i) for i in range(1, 7)} | {(1, 7), (2, 7)}
    win, x1, p1, _, _ = mw.statistics_members(topo, v, v, np.arange(8.0), np.arange(8.0), wk)
    assert len(win) == 1 + 6 + 2  # the centre, the ring, the two edge points
    # The edge points lie on the sphere, their values interpolated along the edge.
    np.testing.assert_allclose(np.linalg.norm(p1[-2:], axis=1), 1.5, rtol=1e-14)
    assert all(1 < x < 7 for x in x1[-2:])


# --- both backends ------------------------------------------------------------------


def walk_inputs(v, f, seed=0):
    topo = MeshTopology.build(len(v), f)
    rng = np.random.default_rng(seed)
    x = rng.random((3, len(v)))
    y = x + 0.2 * rng.random((3, len(v)))
    matched = v + 0.01 * rng.normal(size=v.shape)
    return topo, x, y, matched


@pytest.mark.parametrize("mesh", ["bumpy", "awkward", "six radii"])
def test_the_c_walk_equals_the_numpy_walk(walk_lib, mesh):
    v, f = bumpy(3) if mesh == "bumpy" else awkward_grid()
    d = bbox_maxdim(v)
    radii = {
        "bumpy": [0.02 * d, 0.06 * d, 0.125 * d],
        "awkward": [0.6, 1.0, 2.0],
        # As MSDM2 asks for both directions' D at once: equal and nearly equal radii.
        "six radii": [0.6, 0.6, 1.0, 1.0 + 1e-12, 2.0, 3.5],
    }[mesh]
    topo, x, y, matched = walk_inputs(v, f)
    x, y = (np.resize(a, (len(radii), len(v))) for a in (x, y))
    et = edge_tensors(topo, v)
    got = native_mepp2.curvature_tensors(topo, v, radii, et, threads=2)
    for s, r in enumerate(radii):
        want = mw.curvature_tensors(topo, v, r, et)
        np.testing.assert_allclose(got[s], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    assert np.abs(got).max() > 0
    sources = np.arange(len(v))
    got = native_mepp2.local_scores(topo, v, matched, x, y, radii, sources, threads=2)
    for s, r in enumerate(radii):
        want = mw.local_scores(topo, v, matched, x[s], y[s], r, sources)
        np.testing.assert_allclose(got[s], want, rtol=1e-12, atol=1e-14)
        assert want.min() > 0


def test_the_c_walk_does_not_depend_on_the_thread_count(walk_lib, pair):
    v, f, w = pair
    topo, x, y, matched = walk_inputs(v, f, seed=3)
    radii = [0.05, 0.1, 0.2]
    sources = np.arange(len(v))[::-1].copy()
    one = native_mepp2.local_scores(topo, v, matched, x, y, radii, sources, threads=1)
    three = native_mepp2.local_scores(topo, v, matched, x, y, radii, sources, threads=3)
    assert np.array_equal(one, three)
    et = edge_tensors(topo, v)
    assert np.array_equal(
        native_mepp2.curvature_tensors(topo, v, radii, et, threads=1),
        native_mepp2.curvature_tensors(topo, v, radii, et, threads=3),
    )
    assert msdm2(v, f, w, f, backend="native", threads=1) == msdm2(v, f, w, f, backend="native", threads=2)


def test_msdm2_both_backends_agree(walk_lib, pair):
    v, f, w = pair
    a = msdm2(v, f, w, f, return_local=True, backend="native")
    b = msdm2(v, f, w, f, return_local=True, backend="numpy")
    assert a.value == pytest.approx(b.value, rel=1e-12)
    assert a.dist_to_ref == pytest.approx(b.dist_to_ref, rel=1e-12)
    assert a.ref_to_dist == pytest.approx(b.ref_to_dist, rel=1e-12)
    np.testing.assert_allclose(a.local_dist, b.local_dist, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a.local_ref, b.local_ref, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", sorted(MEPP2))
def test_msdm2_both_backends_agree_on_bimba(walk_lib, bimba, name):
    # On noised meshes a third of the vertices lie closest to a side or a corner of the surface, where
    # the two closest-point searches find different triangles at rounding-level distances: the tie rule
    # makes the matched curvature the same.
    v0, f0 = bimba
    v1, f1 = load_reference(name)
    a = msdm2(v0, f0, v1, f1, return_local=True, backend="native")
    b = msdm2(v0, f0, v1, f1, return_local=True, backend="numpy")
    assert a.value == pytest.approx(b.value, rel=1e-12)
    np.testing.assert_allclose(a.local_dist, b.local_dist, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a.local_ref, b.local_ref, rtol=1e-12, atol=1e-14)


def test_a_library_without_the_walk_falls_back_to_numpy_with_a_warning(pair, monkeypatch):
    v, f, w = pair
    want = msdm2(v, f, w, f, backend="numpy")

    def missing():
        return False, "the kernel library has no MEPP2 window"

    monkeypatch.setattr(native_mepp2, "available", missing)
    if native.available()[0]:
        with pytest.warns(RuntimeWarning, match="MEPP2 windows use the slower numpy backend.*no MEPP2 window"):
            got = msdm2(v, f, w, f, backend="native")
        assert got == pytest.approx(want, rel=1e-12)


# --- bad input -------------------------------------------------------------------------


@pytest.mark.parametrize("maxdim", [1e-300, 1e300, 1e-7, 1e7])
@pytest.mark.parametrize("window", ["mepp2", "full"])
def test_maxdim_out_of_range_says_so_in_the_users_terms(pair, maxdim, window):
    v, f, w = pair
    own = bbox_maxdim(w)
    with pytest.raises(ValueError, match=r"maxdim = .* out of range .* largest side is .* 1e\+06"):
        msdm2(v, f, w, f, maxdim=maxdim * own, window=window)
    with pytest.raises(ValueError, match="maxdim"):
        msdm2_directed(v, f, w, f, maxdim=maxdim * own, window=window)


def test_maxdim_within_range_is_accepted(pair):
    v, f, w = pair
    own = bbox_maxdim(w)
    for factor in (0.5, 2.0):
        assert 0 <= msdm2(v, f, w, f, maxdim=factor * own) < 1


def test_unknown_options_are_refused(pair):
    v, f, w = pair
    with pytest.raises(ValueError, match="window must be one of"):
        msdm2(v, f, w, f, window="mepp")
    with pytest.raises(ValueError, match="maxdim must be a number"):
        msdm2(v, f, w, f, maxdim="large")
    with pytest.raises(ValueError, match="maxdim must be positive"):
        msdm2(v, f, w, f, maxdim=-1.0)


def test_the_member_buffer_grows_for_wide_windows(walk_lib, monkeypatch):
    v, f = bumpy(3)
    topo, x, y, matched = walk_inputs(v, f, seed=4)
    radii = [0.3, 0.6, 1.2]  # the last window holds most of the sphere's 642 vertices and their edges
    sources = np.arange(0, len(v), 7)
    want = native_mepp2.local_scores(topo, v, matched, x, y, radii, sources, threads=1)
    monkeypatch.setattr(native_mepp2, "MEMBERS", 4)
    got = native_mepp2.local_scores(topo, v, matched, x, y, radii, sources, threads=2)
    assert np.array_equal(got, want)
    np.testing.assert_allclose(want[2], mw.local_scores(topo, v, matched, x[2], y[2], radii[2], sources), rtol=1e-12)


def test_the_c_walk_refuses_radii_it_cannot_share(walk_lib, pair):
    v, f, _ = pair
    topo, x, y, matched = walk_inputs(v, f)
    with pytest.raises(ValueError, match="ascending"):
        native_mepp2.local_scores(topo, v, matched, x, y, [0.2, 0.1, 0.3], np.arange(5))
    with pytest.raises(ValueError, match="1 to 8"):
        native_mepp2.local_scores(topo, v, matched, x, y, np.full(9, 0.1), np.arange(5))
