"""The narrow windows' per-item kernels (issue 18, item 3): what their speed-ups must not change.

- ``rk_curvature_magnitudes`` diagonalises several tensors side by side:
  each result is the one of its own Jacobi sweeps, bit for bit, whatever
  tensors share its group and wherever a range begins or ends.
- The smoothing's search keeps numpy's order bit for bit where a source's
  one-ring alone outgrows the queue (a fan of 40 triangles, a queue of 16).
- The smoothing's and the tensors' one-source sums in two lanes (SSE2 or
  NEON) give the bits of the plain C lanes (``RK_PLAIN_PAIRS``).
- ``rk_edge_tensors`` takes mepp2's ``asin(sin theta)`` as ``atan(sn / |cos|)``
  below 0.98 rad: equal to numpy's edge by edge to a few ulp, on hinges of
  every opening from flat to folded, convex and concave, in both
  conventions, the threshold included.
"""

import os

import numpy as np
import pytest

from blender_addon.core import MeshTopology, native, window_sums
from blender_addon.core.curvature import edge_tensors
from blender_addon.core.smoothing import adaptive_smoothing

ok, why = native.available()
pytestmark = pytest.mark.skipif(not ok, reason=f"the native kernel is unavailable: {why}")

_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _upper(full):
    return np.ascontiguousarray(np.stack([full[:, i, j] for i, j in _UPPER], axis=1))


def _mixed_tensors(n=203):
    """Generic, sphere-like, cylinder-like, diagonal (converged at once), zero and tiny tensors, shuffled."""
    rng = np.random.default_rng(18)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    nn = axis[:, :, None] * axis[:, None, :]
    k = rng.uniform(0.1, 10, size=(n, 1, 1))
    parts = [
        rng.normal(size=(n, 6)),
        _upper((np.eye(3)[None] - nn) * k),
        _upper(nn * k),
        _upper(np.eye(3)[None] * k),
        np.zeros((5, 6)),
        rng.normal(size=(7, 6)) * 1e-200,
    ]
    t = np.concatenate(parts)
    return np.ascontiguousarray(t[rng.permutation(len(t))])


def _magnitudes(t, begin, end, out):
    native.load().rk_curvature_magnitudes(begin, end, t.ctypes.data, out.ctypes.data)


def test_curvature_magnitudes_do_not_depend_on_their_group():
    t = _mixed_tensors()
    whole = np.full(len(t), np.nan)
    _magnitudes(t, 0, len(t), whole)
    assert np.isfinite(whole).all()
    alone = np.full(len(t), np.nan)
    for i in range(len(t)):
        _magnitudes(t, i, i + 1, alone)
    assert np.array_equal(whole, alone)
    rng = np.random.default_rng(3)
    for _ in range(5):
        cuts = np.unique(np.concatenate([[0, len(t)], rng.integers(0, len(t), size=9)]))
        split = np.full(len(t), np.nan)
        for b, e in zip(cuts[:-1], cuts[1:]):
            _magnitudes(t, int(b), int(e), split)
        assert np.array_equal(whole, split)


def test_curvature_magnitudes_write_their_range_only():
    t = _mixed_tensors()
    out = np.full(len(t) + 2, -7.0)
    inner = out[1:-1]
    _magnitudes(t, 5, 11, inner)
    assert np.all(inner[:5] == -7.0) and np.all(inner[11:] == -7.0) and out[0] == -7.0 and out[-1] == -7.0
    assert np.all(inner[5:11] >= 0.0)


def _hinges(openings):
    """Two two-triangle hinges per dihedral angle, convex and concave, each turned and moved its own way.

    Returns the positions, the topology and the hinge edges, in the order of ``openings`` (each twice).
    """
    rng = np.random.default_rng(7)
    verts, faces = [], []
    for i, phi in enumerate(np.repeat(openings, 2)):
        # Shared edge along x; the second face turned by phi about it, from flat (0) to folded back (pi).
        side = 1.0 if i % 2 else -1.0
        local = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.4, 1.0, 0.0], [0.6, -np.cos(phi), side * np.sin(phi)]])
        q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        verts.append(local @ q.T * rng.uniform(0.5, 2.0) + rng.normal(size=3) * 5)
        faces.append(np.array([[0, 1, 2], [1, 0, 3]]) + 4 * i)
    v, f = np.concatenate(verts), np.concatenate(faces)
    topo = MeshTopology.build(len(v), f)
    inner = np.flatnonzero(topo.edge_faces[:, 0] >= 0)
    assert len(inner) == 2 * len(openings)
    return v, topo, inner


def test_edge_tensors_fast_angles_equal_numpy_edge_by_edge():
    # The fast path ends where sn = 1.5 |cos|: theta = atan(1.5) or pi - atan(1.5).
    edge = float(np.arctan(1.5))
    openings = np.concatenate(
        [
            [0.0, 1e-9, 1e-4, 0.01, 0.3, 0.9, edge - 1e-9, edge, edge + 1e-9, 1.2, np.pi / 2 - 1e-3],
            np.pi - np.array([0.0, 1e-9, 1e-4, 0.01, 0.3, 0.9, edge - 1e-9, edge, edge + 1e-9, 1.2, np.pi / 2 - 1e-3]),
            np.linspace(0.0, np.pi, 61),
        ]
    )
    v, topo, inner = _hinges(openings)
    for dihedral in ("mepp2", "angle"):
        got = edge_tensors(topo, v, dihedral, backend="native")[inner]
        want = edge_tensors(topo, v, dihedral)[inner]
        size = np.abs(want).max(axis=1)
        err = np.abs(got - want).max(axis=1)
        # Opening phi is theta; where mepp2 reduces pi - theta, numpy's sin(pi - x) rounds x to an ulp of pi.
        folded = np.repeat(openings, 2) > np.pi / 2
        lengths = np.linalg.norm(v[topo.edges[inner, 1]] - v[topo.edges[inner, 0]], axis=1)
        assert np.any(got.sum(axis=1) > 0) and np.any(got.sum(axis=1) < 0)  # convex and concave
        assert np.all(err[~folded] <= 8 * np.finfo(float).eps * size[~folded] + 1e-300)
        assert np.all(err[folded] <= 8 * np.finfo(float).eps * (size[folded] + np.pi * lengths[folded]))
        assert np.array_equal(got == 0, want == 0)


def _double_fan(k=40):
    """Two rings of k vertices about an apex, bumped: the apex has k neighbours."""
    ang = 2 * np.pi * np.arange(k) / k
    rng = np.random.default_rng(11)
    ring1 = np.stack([np.cos(ang), np.sin(ang), 0.1 * rng.normal(size=k)], axis=1) * 0.3
    ring2 = np.stack([np.cos(ang + np.pi / k), np.sin(ang + np.pi / k), 0.1 * rng.normal(size=k)], axis=1) * 0.7
    v = np.concatenate([[[0.0, 0.0, 0.2]], ring1, ring2])
    i = np.arange(k)
    j = (i + 1) % k
    fan = np.stack([np.zeros(k, dtype=int), 1 + i, 1 + j], axis=1)
    outer = np.stack([1 + i, 1 + k + i, 1 + j], axis=1)
    inner = np.stack([1 + j, 1 + k + i, 1 + k + j], axis=1)
    band = np.concatenate([outer, inner])
    return v, np.concatenate([fan, band])


def test_smoothing_with_a_one_ring_over_the_queue_equals_numpy(monkeypatch):
    v, f = _double_fan()
    topo = MeshTopology.build(len(v), f)
    assert np.diff(topo.indptr).max() >= 40
    monkeypatch.setattr(native, "GANG_RADIUS", np.inf)  # the one-source search, whatever the radius
    want = adaptive_smoothing(topo, v, 0.5, 2, backend="numpy")
    assert np.array_equal(adaptive_smoothing(topo, v, 0.5, 2, backend="native"), want)
    monkeypatch.setattr(window_sums, "_take_scratch", lambda n: native.Scratch(n, capacity=1))
    assert np.array_equal(adaptive_smoothing(topo, v, 0.5, 2, backend="native"), want)


@pytest.fixture(scope="module")
def plain_pairs_library(tmp_path_factory):
    """The kernel built with RK_PLAIN_PAIRS: every two-lane operation in plain C, one lane after the other."""
    import ctypes
    import shutil
    import subprocess

    from blender_addon.core.native import loader, platforms

    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        pytest.skip("no C compiler")
    path = str(tmp_path_factory.mktemp("plain") / "plain_pairs.so")
    cmd = [cc, "-DRK_PLAIN_PAIRS", *platforms.CFLAGS, *platforms.LINK_FLAGS, "-fPIC", "-o", path]
    subprocess.run(cmd + platforms.sources() + ["-lm"], check=True)
    lib = ctypes.CDLL(path)
    for name, (restype, argtypes) in loader.SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, argtypes
    return lib


@pytest.mark.parametrize("fraction", [0.03, 0.08, 0.2])
def test_two_lane_sums_equal_the_plain_c_lanes_bit_for_bit(plain_pairs_library, monkeypatch, fraction):
    """The smoothing's and the tensors' one-source windows, SSE2 / NEON lanes against plain C: the same rows."""
    from blender_addon.core import shapes
    from blender_addon.core.native import loader, window_calls

    v, f = shapes.cube_sphere(6)
    v = shapes.displace(v, f, v[:, 2] > 0.3, 0.02, 0.1, seed=3)
    km = window_calls.KernelMesh(MeshTopology.build(len(v), f))
    v = np.ascontiguousarray(v, dtype=np.float64)
    monkeypatch.setattr(window_calls, "_gang_radius", lambda: np.inf)
    tensors = np.random.default_rng(5).normal(size=(km.n_edges, 6))
    radius = fraction * float(np.ptp(v, axis=0).max())
    sources = np.arange(len(v), dtype=np.int64)
    for mode, data in ((window_calls.UMBRELLA, None), (window_calls.TENSORS, tensors)):
        checked, k = window_calls.checked_data(mode, data, km)
        rows = []
        for lib in (loader.load(), plain_pairs_library):
            out = np.zeros((len(v), window_calls.width(mode, k)))
            window_calls.BlockCall(lib, mode, km, v, checked, k, radius, out)(sources, window_calls.Scratch(len(v)))
            rows.append(out)
        if mode == window_calls.UMBRELLA:
            assert np.all(rows[0][:, 3] > 2)  # several edge points a window: pairs and a last one alone
        assert np.array_equal(rows[0], rows[1])


def test_two_lane_jacobi_equals_the_plain_c_lanes_bit_for_bit(plain_pairs_library):
    t = _mixed_tensors()
    got, want = np.full(len(t), np.nan), np.full(len(t), np.nan)
    _magnitudes(t, 0, len(t), got)
    plain_pairs_library.rk_curvature_magnitudes(0, len(t), t.ctypes.data, want.ctypes.data)
    assert np.array_equal(got, want)
