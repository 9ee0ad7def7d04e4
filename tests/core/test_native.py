"""The native kernel (issue 9): the same window sums as numpy, the loader's refusals, threads.

- Every mode's rows equal sums taken over a plain pure-Python breadth-first
  search of spec §1 (test_windows' reference), and the numpy backend's rows
  to relative 1e-12, on generated meshes, degenerate ones (zero-length
  edges, duplicate and loose vertices, boundaries, non-manifold edges) and
  the shared meshes.
- The smoothing is bit for bit numpy's (same order of additions), and no
  output depends on the thread count or the block size.
- A library of another version, a missing file, a missing compiler: refused
  with a clear message; "auto" then falls back to numpy with a warning.
"""

import json
import os
import subprocess
import warnings

import numpy as np
import pytest
from test_windows import _adjacency, _reference_window  # the plain BFS of spec §1

from blender_addon.core import (
    ComputationCancelled,
    MeshTopology,
    RoughnessError,
    average_curvature,
    compute_roughness,
    load_mesh,
    native,
    shapes,
    window_sums,
)
from blender_addon.core.curvature import curvature_tensors, edge_tensors, normal_cycle_curvature
from blender_addon.core.mesh import mean_edge_length
from blender_addon.core.msdm2 import msdm2
from blender_addon.core.native import MOMENTS, TENSORS, UMBRELLA, VALUES, platforms
from blender_addon.core.smoothing import adaptive_smoothing

ok, why = native.available()
pytestmark = pytest.mark.skipif(not ok, reason=f"the native kernel is unavailable: {why}")

ARRAYS = (
    "roughness",
    "curvature",
    "curvature_smoothed",
    "average_curvature",
    "average_curvature_smoothed",
    "smoothed_vertices",
)


def assert_close(got, want, rel=1e-12):
    """Equal to ``rel`` of the array's largest magnitude (what 'relative 1e-12 on the array' means)."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape
    scale = max(float(np.abs(want).max(initial=0.0)), 1e-300)
    assert float(np.abs(got - want).max(initial=0.0)) <= rel * scale


@pytest.fixture(params=["one source at a time", "gangs of 64"])
def gangs(request, monkeypatch):
    """Both searches of UMBRELLA and VALUES: one source at a time (numpy's order), and 64 at once."""
    on = request.param == "gangs of 64"
    monkeypatch.setattr(native, "GANG_RADIUS", 0.0 if on else np.inf)
    return on


@pytest.fixture(scope="module")
def random_mesh():
    v, f = shapes.cube_sphere(7)
    v = shapes.displace(v, f, np.ones(len(v), bool), amplitude=0.06, wavelength=0.7, seed=3)
    v = v + np.random.default_rng(0).normal(scale=0.02, size=v.shape)
    return v, f, MeshTopology.build(len(v), f)


def _degenerate_meshes():
    """Meshes that break the usual assumptions, each with a radius that spans several rings."""
    out = {}
    v, f = shapes.grid(6)  # a boundary all round
    out["boundary"] = (v, f, 0.3)
    # Duplicate vertices (a seam: two coincident copies, unconnected) and a loose vertex.
    v2, f2 = shapes.grid(5)
    dup = np.vstack([v2, v2[:3], [[5.0, 5.0, 5.0]]])
    f_dup = f2.copy()
    f_dup[f_dup == 0] = len(v2)
    out["duplicate_and_loose"] = (dup, f_dup, 0.4)
    # Zero-length edges: a face collapsed onto one edge, and a vertex doubled in place.
    v3, f3 = shapes.icosphere(2)
    v3 = np.vstack([v3, v3[:1]])
    f3 = np.vstack([f3, [[0, len(v3) - 1, 1]]])
    out["zero_length"] = (v3, f3, 0.5)
    # Non-manifold: three fins on one edge.
    vn = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1], [0.5, 0.2, -1]], float)
    fn = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 0, 5]])
    out["non_manifold"] = (vn, fn, 0.8)
    return out


def _all_rows(topo, v, r, backend, threads=2):
    rng = np.random.default_rng(7)
    values = rng.normal(size=(len(v), 3))
    et = edge_tensors(topo, v)
    curv = rng.random((len(v), 2))
    data = {UMBRELLA: None, VALUES: values, TENSORS: et, MOMENTS: curv}
    return {
        m: window_sums.window_rows(m, topo, v, r, d, backend=backend, threads=threads) for m, d in data.items()
    }, data


def _reference_rows(topo, v, r, data):
    """Each mode's row by its definition, from the plain BFS of test_windows."""
    adj = _adjacency(len(v), topo.faces)
    edge_id = {tuple(e): i for i, e in enumerate(topo.edges.tolist())}
    rows = {m: np.zeros((len(v), w)) for m, w in ((UMBRELLA, 4), (VALUES, 4), (TENSORS, 6), (MOMENTS, 6))}
    vals, et, curv = data[VALUES], data[TENSORS], data[MOMENTS]
    h2 = r * r
    for s in range(len(v)):
        inside, points, inside_edges = _reference_window(v, adj, s, r)
        for (a, b), t in points.items():
            e = v[a] + t * (v[b] - v[a]) - v[s]
            rows[UMBRELLA][s, :3] += e
            rows[VALUES][s, :3] += (1 - t) * vals[a] + t * vals[b]
            rows[TENSORS][s] += t * et[edge_id[(min(a, b), max(a, b))]]
            c = (1 - t) * curv[a] + t * curv[b] - curv[s]
            w = np.exp(-2.0)
            rows[MOMENTS][s] += [w, w * c[0], w * c[1], w * c[0] ** 2, w * c[1] ** 2, w * c[0] * c[1]]
        rows[UMBRELLA][s, 3] = len(points)
        for j in inside:
            rows[VALUES][s, :3] += vals[j]
            c = curv[j] - curv[s]
            w = np.exp(-2.0 * float(((v[j] - v[s]) ** 2).sum()) / h2)
            rows[MOMENTS][s] += [w, w * c[0], w * c[1], w * c[0] ** 2, w * c[1] ** 2, w * c[0] * c[1]]
        rows[VALUES][s, 3] = len(inside) + len(points)
        for a, b in inside_edges:
            rows[TENSORS][s] += 0.5 * et[edge_id[(min(a, b), max(a, b))]]
    return rows


@pytest.mark.parametrize("r", [0.09, 0.3, 0.7, 2.6])
def test_kernel_rows_equal_sums_over_a_plain_bfs(random_mesh, r, gangs):
    v, _, topo = random_mesh
    got, data = _all_rows(topo, v, r, "native")
    want = _reference_rows(topo, v, r, data)
    for mode in want:
        assert_close(got[mode], want[mode], rel=1e-11)
    assert np.array_equal(got[VALUES][:, 3], want[VALUES][:, 3])  # the counts exactly
    assert np.array_equal(got[UMBRELLA][:, 3], want[UMBRELLA][:, 3])


@pytest.mark.parametrize("name", sorted(_degenerate_meshes()))
def test_degenerate_meshes_both_backends_and_the_plain_bfs(name, gangs):
    v, f, r = _degenerate_meshes()[name]
    topo = MeshTopology.build(len(v), f)
    nat, data = _all_rows(topo, v, r, "native")
    ref, _ = _all_rows(topo, v, r, "numpy")
    plain = _reference_rows(topo, v, r, data)
    for mode in nat:
        assert np.all(np.isfinite(nat[mode]))
        assert_close(nat[mode], ref[mode])
        assert_close(nat[mode], plain[mode], rel=1e-11)
    assert np.array_equal(nat[UMBRELLA][:, 3], ref[UMBRELLA][:, 3])  # the same windows exactly
    assert np.array_equal(nat[VALUES][:, 3], ref[VALUES][:, 3])
    if not gangs:  # in numpy's order of additions, the smoothing's sums are numpy's bit for bit
        assert np.array_equal(nat[UMBRELLA], ref[UMBRELLA])


@pytest.mark.parametrize("r", [0.09, 0.3, 0.7, 1.3])
def test_both_backends_agree_on_every_mode(random_mesh, r, gangs):
    v, _, topo = random_mesh
    nat, _ = _all_rows(topo, v, r, "native")
    ref, _ = _all_rows(topo, v, r, "numpy")
    for mode in nat:
        assert_close(nat[mode], ref[mode])
    assert np.array_equal(nat[UMBRELLA][:, 3], ref[UMBRELLA][:, 3])
    assert np.array_equal(nat[VALUES][:, 3], ref[VALUES][:, 3])
    if not gangs:
        assert np.array_equal(nat[UMBRELLA], ref[UMBRELLA])


def test_rows_do_not_depend_on_threads_or_blocks(random_mesh, monkeypatch, gangs):
    # With gangs too: a block of 7 makes gangs of 7 and other neighbours, and
    # each source's edge points are still summed in one order, its own.
    v, _, topo = random_mesh
    base, _ = _all_rows(topo, v, 0.5, "native", threads=1)
    monkeypatch.setattr(window_sums, "BLOCK_SOURCES", 7)
    for threads in (1, 2, 5):
        rows, _ = _all_rows(topo, v, 0.5, "native", threads=threads)
        for mode in base:
            assert np.array_equal(rows[mode], base[mode]), (mode, threads)


def test_a_tiny_queue_grows_and_gives_the_same_rows(random_mesh, monkeypatch, gangs):
    v, _, topo = random_mesh
    base, _ = _all_rows(topo, v, 1.3, "native")
    monkeypatch.setattr(window_sums, "_take_scratch", lambda n: native.Scratch(n, capacity=1))
    rows, _ = _all_rows(topo, v, 1.3, "native")
    for mode in base:
        assert np.array_equal(rows[mode], base[mode])


def test_gangs_are_chosen_by_the_radius_in_edge_lengths(random_mesh):
    v, _, topo = random_mesh
    km = native.kernel_mesh(topo)
    edge = km.mean_edge_length(v)
    assert km.mode_for(UMBRELLA, v, 0.5 * native.GANG_RADIUS * edge) == UMBRELLA
    assert km.mode_for(UMBRELLA, v, native.GANG_RADIUS * edge) == UMBRELLA | native.GANGS
    assert km.mode_for(VALUES, v, 10 * edge) == VALUES | native.GANGS
    assert km.mode_for(TENSORS, v, 10 * edge) == TENSORS | native.GANGS
    assert km.mode_for(MOMENTS, v, 10 * edge) == MOMENTS  # one source at a time only


def test_stages_agree_on_both_backends(random_mesh):
    v, _, topo = random_mesh
    for fn in (
        lambda b: adaptive_smoothing(topo, v, 0.3, 5, backend=b),
        lambda b: curvature_tensors(topo, v, 0.4, backend=b),
        lambda b: normal_cycle_curvature(topo, v, 0.4, 2.0, backend=b, reference=v * 1.01),
        lambda b: average_curvature(topo, v, v[:, 0] ** 2, 0.6, backend=b),
    ):
        assert_close(fn("native"), fn("numpy"))
    assert np.array_equal(
        adaptive_smoothing(topo, v, 0.3, 5, backend="native"), adaptive_smoothing(topo, v, 0.3, 5, backend="numpy")
    )


@pytest.mark.parametrize(
    "name", ["random", "boundary", "duplicate_and_loose", "zero_length", "non_manifold", "flipped_faces"]
)
def test_edge_tensors_in_c_equal_numpy(random_mesh, name):
    if name == "random":
        v, f, _ = random_mesh
    elif name == "flipped_faces":
        v, f = shapes.icosphere(2)
        f = f.copy()
        f[::3] = f[::3, ::-1]  # the orientation BFS flips them back
    else:
        v, f, _ = _degenerate_meshes()[name]
    topo = MeshTopology.build(len(v), f)
    # A copy turned about its face normals and folded in places, for the fold guard.
    moved = v + np.random.default_rng(5).normal(scale=0.05, size=v.shape)
    for dihedral in ("mepp2", "angle"):
        for pos, ref in ((v, None), (moved, v), (moved, None)):
            want = edge_tensors(topo, pos, dihedral, ref)
            got = edge_tensors(topo, pos, dihedral, ref, backend="native")
            assert_close(got, want)
            # Where numpy's beta is zero (boundary, folded, degenerate), C's is zero too.
            assert np.array_equal(got == 0, want == 0)


def test_per_item_kernels_do_not_depend_on_threads(random_mesh, monkeypatch):
    v, _, topo = random_mesh
    moved = v * 1.01 + 0.003 * np.sin(7 * v)
    tensors = curvature_tensors(topo, v, 0.4, backend="native")
    one = (
        edge_tensors(topo, moved, "mepp2", v, backend="native", threads=1),
        native.curvature_magnitudes(tensors, threads=1),
    )
    monkeypatch.setattr(native, "_MIN_PER_THREAD", 7)  # split even this small mesh, unevenly
    for threads in (2, 3):
        many = (
            edge_tensors(topo, moved, "mepp2", v, backend="native", threads=threads),
            native.curvature_magnitudes(tensors, threads=threads),
        )
        for a, b in zip(one, many):
            assert np.array_equal(a, b)


def test_the_umbrella_step_in_c_is_numpys_half_step_bit_for_bit(monkeypatch):
    rng = np.random.default_rng(11)
    rows = rng.normal(size=(500, 4))
    rows[:, 3] = rng.integers(0, 9, size=500)  # counts, a ninth of them 0: no edge point
    rows[rows[:, 3] == 0, :3] = 0.0
    start = rng.normal(size=(500, 3))
    for factor in (0.6307, -0.6732):
        want = start.copy()
        count = np.where(rows[:, 3] > 0, rows[:, 3], 1.0)
        want += np.multiply(rows[:, :3] / count[:, None], factor)
        monkeypatch.setattr(native, "_MIN_PER_THREAD", 7)
        for threads in (1, 2, 3):
            got = start.copy()
            native.umbrella_step(rows, factor, got, threads)
            assert np.array_equal(got, want), (factor, threads)
    assert np.array_equal(got[rows[:, 3] == 0], start[rows[:, 3] == 0])  # no edge point: in place
    with pytest.raises(ValueError, match="shape"):
        native.umbrella_step(rows[:, :3], 0.5, start.copy())
    with pytest.raises(ValueError, match="in place"):
        native.umbrella_step(rows, 0.5, np.asfortranarray(start))
    with pytest.raises(ValueError, match="finite"):
        native.umbrella_step(rows, float("nan"), start.copy())


def test_mean_edge_length_in_c_equals_numpy_whatever_the_threads(monkeypatch):
    # 30,720 edges: eight chunks of rk_edge_length_sums, the last one partial.
    v, f = shapes.icosphere(5)
    v = v * (1.0 + 0.1 * np.sin(5 * v[:, :1]))
    topo = MeshTopology.build(len(v), f)
    want = mean_edge_length(topo, v)
    one = mean_edge_length(topo, v, backend="native")
    assert one == pytest.approx(want, rel=1e-14)
    monkeypatch.setattr(native, "_MIN_PER_THREAD", 1)  # the chunks split over threads
    for threads in (2, 3):
        assert native.mean_edge_length(topo, v, threads=threads) == one
    # A regular tetrahedron's six edges, every one of length 2 sqrt(2), and a mesh of no edge.
    tet = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    faces = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    assert mean_edge_length(MeshTopology.build(4, faces), tet, backend="native") == pytest.approx(
        2 * np.sqrt(2), rel=1e-15
    )
    collapsed = MeshTopology.build(3, np.array([[0, 0, 0]]))
    assert mean_edge_length(collapsed, np.zeros((3, 3)), backend="native") == 0.0


def _topology_cases():
    cases = {name: (v, f) for name, (v, f, _) in _degenerate_meshes().items()}
    v, f = shapes.icosphere(2)
    flipped = f.copy()
    flipped[::3] = flipped[::3, ::-1]
    cases["flipped_faces"] = (v, flipped)
    # Collapsed faces (self-loops), a face twice, an edge of three faces, an unused vertex.
    cases["collapsed_and_repeated"] = (
        np.vstack([v, [[9.0, 9, 9]]]),
        np.vstack([f, [[0, 0, 1], [0, 1, 0], [2, 2, 2], f[5], [1, 0, 7]]]),
    )
    rng = np.random.default_rng(0)
    cases["soup"] = (rng.normal(size=(50, 3)), rng.integers(0, 50, size=(300, 3)))
    # A hub: one vertex in 400 faces given in random order, some twice and some reversed
    # (rk_topology_sort sorts a vertex's sides by heapsort past 32, by insertion below).
    ring = np.arange(1, 402)
    fan = np.stack([np.zeros(400, dtype=np.int64), ring[:-1], ring[1:]], axis=1)
    fan = np.vstack([fan, fan[:40], fan[40:60, ::-1]])[rng.permutation(460)]
    angle = np.linspace(0.0, 2 * np.pi, 401)
    hub = np.vstack([[0.0, 0.0, 1.0], np.stack([np.cos(angle), np.sin(angle), np.zeros(401)], axis=1)])
    cases["hub"] = (hub, fan)
    return cases


@pytest.mark.parametrize("threads", [1, 2, 3])
@pytest.mark.parametrize("name", sorted(_topology_cases()))
def test_topology_in_c_is_numpys_exactly(name, threads, monkeypatch):
    v, f = _topology_cases()[name]
    want = MeshTopology.build(len(v), f)
    # Every case split over the threads, however few its faces (the hub's 460 in three ranges).
    monkeypatch.setattr(native, "_MIN_PER_THREAD", 1)
    monkeypatch.setattr(native, "_TOPOLOGY_FACES_PER_THREAD", 1)
    got = MeshTopology.build(len(v), f, backend="native", threads=threads)
    for field in (
        "faces",
        "edges",
        "indptr",
        "indices",
        "halfedge_edge",
        "halfedge_source",
        "edge_faces",
        "referenced",
        "face_flip",
    ):
        a, b = getattr(got, field), getattr(want, field)
        assert a.dtype == b.dtype and np.array_equal(a, b), field
    with pytest.raises(ValueError, match="out of range"):
        native.topology_arrays(int(np.max(f)), f)


def _roughness_both(v, f, **kw):
    nat = compute_roughness(v, f, backend="native", threads=2, **kw)
    ref = compute_roughness(v, f, backend="numpy", **kw)
    two = min(2, window_sums.available_cores())  # capped at the cores there are
    assert (nat.backend, nat.threads, ref.backend, ref.threads) == ("native", two, "numpy", 1)
    for name in ARRAYS:
        assert_close(getattr(nat, name), getattr(ref, name))
    return nat, ref


def test_roughness_on_a_feature_shape_both_backends():
    v, f, _ = shapes.feature_shape(24, epsilon=0.03)
    nat, ref = _roughness_both(v, f, epsilon=0.03, curvature_radius=0.015)
    assert np.array_equal(nat.smoothed_vertices, ref.smoothed_vertices)
    assert nat.roughness.max() > 0


@pytest.mark.parametrize("name", ["fandisk.obj", "bimba_original.off", "armadillo.obj"])
def test_roughness_on_the_shared_meshes_both_backends(shared_dir, name):
    v, f = load_mesh(os.path.join(shared_dir, "meshes", name))
    nat, ref = _roughness_both(v, f)
    assert np.array_equal(nat.smoothed_vertices, ref.smoothed_vertices)


@pytest.mark.parametrize("name", ["fandisk.obj", "armadillo.obj"])
def test_roughness_with_gangs_equals_numpy_to_round_off(shared_dir, name, monkeypatch):
    # Gangs sum in another order than numpy: the smoothing differs at round-off,
    # which its ten searches and the curvature must not amplify past 1e-12.
    monkeypatch.setattr(native, "GANG_RADIUS", 0.0)
    v, f = load_mesh(os.path.join(shared_dir, "meshes", name))
    _roughness_both(v, f)


def test_msdm2_both_backends(random_mesh):
    v, f, _ = random_mesh
    w = v + np.random.default_rng(2).normal(scale=0.01, size=v.shape)
    a = msdm2(v, f, w, f, return_local=True, backend="native")
    b = msdm2(v, f, w, f, return_local=True, backend="numpy")
    assert a.value == pytest.approx(b.value, rel=1e-12)
    assert_close(a.local_dist, b.local_dist)
    assert_close(a.local_ref, b.local_ref)
    assert abs(msdm2(v, f, v, f, backend="native")) <= 1e-12


def test_cancel_stops_the_threads_soon(monkeypatch):
    v, f = shapes.icosphere(4)
    monkeypatch.setattr(window_sums, "BLOCK_SOURCES", 64)
    calls = []

    def progress(fraction, stage):
        calls.append((fraction, stage))
        return len(calls) < 5

    with pytest.raises(ComputationCancelled):
        compute_roughness(v, f, epsilon=0.05, curvature_radius=0.02, backend="native", threads=2, progress=progress)
    assert len(calls) == 5
    # The pool is gone and the scratches are reusable: the next run is whole.
    r = compute_roughness(v, f, epsilon=0.05, curvature_radius=0.02, backend="native", threads=2)
    assert np.all(np.isfinite(r.roughness))


# --- the loader -----------------------------------------------------------------


@pytest.fixture
def fresh_loader(monkeypatch):
    native._reset_for_tests()
    yield monkeypatch
    monkeypatch.undo()
    native._reset_for_tests()


def _cc(tmp_path, body, name):
    src = tmp_path / (name + ".c")
    src.write_text(body)
    lib = tmp_path / (name + ".so")
    subprocess.run(["cc", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    return str(lib)


@pytest.mark.skipif(
    not platforms.host_tag() or not platforms.host_tag().startswith("linux"),
    reason="builds test libraries with cc for Linux",
)
def test_a_library_of_another_version_is_refused_never_called(tmp_path, fresh_loader):
    # Its rk_windows would crash the process if it were ever called.
    lib = _cc(
        tmp_path,
        "#include <stdint.h>\nint32_t rk_version(void){return 999;}\n"
        "int32_t rk_windows(void){ *(volatile int*)0 = 1; return 0; }\n",
        "old",
    )
    fresh_loader.setenv("ROUGHNESS_NATIVE_LIB", lib)
    with pytest.raises(native.NativeUnavailable, match=f"version 999.*needs {native.KERNEL_VERSION}"):
        native.load()
    assert native.available()[0] is False
    v, f = shapes.icosphere(1)
    with pytest.raises(RoughnessError, match="version 999"):
        compute_roughness(v, f, backend="native")
    with pytest.warns(RuntimeWarning, match="numpy backend.*version 999"):
        r = compute_roughness(v, f, epsilon=0.3, curvature_radius=0.2, backend="auto")
    assert r.backend == "numpy" and r.threads == 1


def test_a_missing_library_file_is_a_clear_error(tmp_path, fresh_loader):
    fresh_loader.setenv("ROUGHNESS_NATIVE_LIB", str(tmp_path / "nothing.so"))
    ok, reason = native.available()
    assert not ok and "is not a file" in reason


def test_no_library_and_no_compiler_falls_back_to_numpy(tmp_path, fresh_loader):
    fresh_loader.delenv("ROUGHNESS_NATIVE_LIB", raising=False)
    fresh_loader.setattr(platforms, "library_path", lambda tag=None: str(tmp_path / "lib" / "k.so"))
    fresh_loader.setenv("CC", "no-such-compiler")
    ok, reason = native.available()
    assert not ok and "no C compiler" in reason
    v, f = shapes.icosphere(1)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = compute_roughness(v, f, epsilon=0.3, curvature_radius=0.2)
    assert r.backend == "numpy"
    assert len(caught) == 1 and "no C compiler" in str(caught[0].message)


def test_the_loader_builds_a_missing_or_stale_library(tmp_path, fresh_loader):
    fresh_loader.delenv("ROUGHNESS_NATIVE_LIB", raising=False)
    target = tmp_path / "lib" / "k.so"
    fresh_loader.setattr(platforms, "library_path", lambda tag=None: str(target))
    native.load()
    assert target.is_file()
    assert not [p for p in os.listdir(target.parent) if p.endswith(".tmp")]
    # Older than its source: rebuilt.
    os.utime(target, (0, 0))
    native._reset_for_tests()
    native.load()
    assert target.stat().st_mtime > 0


@pytest.mark.skipif(platforms.host_tag() is None, reason="no library name for this platform")
def test_a_recorded_build_is_never_rebuilt_even_when_older_than_its_source(tmp_path, fresh_loader):
    # An installed add-on: its zig build, the source beside it, the record of
    # both hashes, and file times that make the library look stale.
    fresh_loader.delenv("ROUGHNESS_NATIVE_LIB", raising=False)
    lib_dir = tmp_path / "lib"
    fresh_loader.setattr(platforms, "LIB_DIR", str(lib_dir))
    native.load()
    target = lib_dir / platforms.library_name(platforms.host_tag())
    assert target.is_file()
    record = {
        platforms.host_tag(): {
            "library_sha256": platforms._sha256(str(target)),
            "source_sha256": platforms.sources_sha256(),
        }
    }
    (lib_dir / platforms.BUILD_INFO).write_text(json.dumps(record))
    os.utime(target, (0, 0))
    native._reset_for_tests()
    assert native.available()[0]
    assert target.stat().st_mtime == 0  # used as shipped, not rebuilt
    # A record of another library (or another source) does not count: rebuilt.
    record[platforms.host_tag()]["library_sha256"] = "0" * 64
    (lib_dir / platforms.BUILD_INFO).write_text(json.dumps(record))
    native._reset_for_tests()
    assert native.available()[0]
    assert target.stat().st_mtime > 0


def test_bad_backend_and_threads_are_clear_errors():
    v, f = shapes.icosphere(1)
    with pytest.raises(RoughnessError, match="backend must be one of"):
        compute_roughness(v, f, backend="gpu")
    with pytest.raises(RoughnessError, match="threads must be at least 1"):
        compute_roughness(v, f, backend="native", threads=0)


def test_the_wrapper_checks_what_the_kernel_trusts(random_mesh):
    v, _, topo = random_mesh
    with pytest.raises(ValueError, match="finite"):
        window_sums.window_rows(
            UMBRELLA, topo, np.where(np.arange(len(v))[:, None] == 3, np.nan, v), 0.3, backend="native"
        )
    with pytest.raises(ValueError, match="shape"):
        window_sums.window_rows(UMBRELLA, topo, v[:-1], 0.3, backend="native")
    with pytest.raises(ValueError, match="shape"):
        window_sums.window_rows(TENSORS, topo, v, 0.3, np.zeros((3, 6)), backend="native")
    with pytest.raises(ValueError, match="radius"):
        window_sums.window_rows(UMBRELLA, topo, v, float("nan"), backend="native")
    bad = MeshTopology(**{**topo.__dict__, "indices": topo.indices + len(v)})
    with pytest.raises(ValueError, match="out of range"):
        window_sums.window_rows(UMBRELLA, bad, v, 0.3, backend="native")


def test_a_given_topology_and_absolute_radii_both_backends(random_mesh):
    # With the caller's topology the vertices keep their order: the kernel Z-orders its sources itself.
    v, f, topo = random_mesh
    nat, ref = _roughness_both(v, f, epsilon=0.3, curvature_radius=0.15, absolute=True, topology=topo)
    assert np.array_equal(nat.smoothed_vertices, ref.smoothed_vertices)
    assert nat.roughness.max() > 0


def test_curvature_magnitudes_equal_eigvalsh_on_hard_tensors():
    """Jacobi in C against LAPACK: generic, sphere-like (two equal eigenvalues), cylinder-like, tiny, huge."""
    from blender_addon.core.curvature import principal_curvatures

    rng = np.random.default_rng(5)
    n = rng.normal(size=(3000, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    nn = n[:, :, None] * n[:, None, :]
    k = rng.uniform(0.1, 10, size=(3000, 1, 1))
    cases = [
        rng.normal(size=(3000, 6)),
        np.zeros((4, 6)),
        rng.normal(size=(100, 6)) * 1e-200,
        rng.normal(size=(100, 6)) * 1e150,
    ]
    for full in ((np.eye(3)[None] - nn) * k, nn * k):
        t = np.stack([full[:, i, j] for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))], axis=1)
        cases += [t, t + 1e-12 * rng.normal(size=t.shape)]
    for t in cases:
        k1, k2 = principal_curvatures(t)
        want = np.abs(k1) + np.abs(k2)
        got = native.curvature_magnitudes(t)
        assert np.all(np.abs(got - want) <= 1e-14 * np.abs(want) + 1e-300)
    with pytest.raises(ValueError, match="finite"):
        native.curvature_magnitudes(np.full((2, 6), np.nan))


def test_msdm2_at_extreme_scales_equals_msdm2_at_scale_one(random_mesh):
    """Computed in the frame of the distorted mesh: no overflow (x 1e155), no subnormals (x 1e-160)."""
    v, f, _ = random_mesh
    w = v + np.random.default_rng(4).normal(scale=0.01, size=v.shape)
    base = msdm2(v, f, w, f)
    assert base > 0
    for scale in (1e80, 1e-80, 1e155, 1e-160):
        for shift in (0.0, 3.0 * scale):
            got = msdm2(v * scale + shift, f, w * scale + shift, f)
            assert got == pytest.approx(base, rel=1e-9), (scale, shift)
    # An explicit maxdim is in the caller's units.
    d = 3.0
    assert msdm2(v * 1e155, f, w * 1e155, f, maxdim=d * 1e155) == pytest.approx(msdm2(v, f, w, f, maxdim=d), rel=1e-9)
