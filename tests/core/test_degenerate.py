"""Degenerate input gets a clear error or a defined result; the progress callback reports.

Bad input raises :class:`RoughnessError` (a ``ValueError``) with a message
that says what is wrong. Degenerate but meaningful meshes give a defined,
finite result, checked here against what the spec implies (beta = 0 at
boundary, non-manifold and zero-area edges; R = 0 on loose vertices).
"""

import numpy as np
import pytest

from blender_addon.core import (
    ComputationCancelled,
    MeshError,
    MeshTopology,
    RoughnessError,
    compute_roughness,
    dihedral_angles,
    maxdim,
    shapes,
)

K = dict(epsilon=0.05, curvature_radius=0.03)
STAGES = {"smoothing", "curvature", "curvature_smoothed", "average", "average_smoothed", "done"}


@pytest.fixture(scope="module")
def sphere():
    v, f = shapes.icosphere(3)  # 642 vertices
    return v, f, compute_roughness(v, f, **K)


def _sane(res, n):
    for name in ("roughness", "curvature", "curvature_smoothed", "average_curvature", "average_curvature_smoothed"):
        a = getattr(res, name)
        assert a.shape == (n,), name
        assert np.all(np.isfinite(a)), name
    assert res.smoothed_vertices.shape == (n, 3)
    assert np.all(np.isfinite(res.smoothed_vertices))
    assert np.all(res.roughness >= 0)
    assert np.all(res.curvature >= 0)


def _edge_id(topo, a, b):
    lo, hi = min(a, b), max(a, b)
    k = np.flatnonzero((topo.edges[:, 0] == lo) & (topo.edges[:, 1] == hi))
    assert len(k) == 1
    return int(k[0])


# --------------------------------------------------------------------------- errors


def test_roughness_error_is_a_value_error():
    assert issubclass(RoughnessError, ValueError)
    assert issubclass(RoughnessError, MeshError)


def _bad(sphere_vf):
    v, f = sphere_vf
    nan = v.copy()
    nan[3, 1] = np.nan
    inf = v.copy()
    inf[5, 0] = np.inf
    ninf = v.copy()
    ninf[7, 2] = -np.inf
    over = f.copy()
    over[2, 1] = len(v)
    under = f.copy()
    under[4, 0] = -1
    return [
        ("empty", (np.zeros((0, 3)), np.zeros((0, 3), int)), {}, r"empty"),
        ("empty lists", ([], []), {}, r"shape|empty"),
        ("no faces", (v, np.zeros((0, 3), int)), {}, r"no faces"),
        ("nan", (nan, f), {}, r"NaN or infinite.*vertex 3"),
        ("inf", (inf, f), {}, r"NaN or infinite.*vertex 5"),
        ("-inf", (ninf, f), {}, r"NaN or infinite.*vertex 7"),
        ("epsilon 0", (v, f), {"epsilon": 0.0}, r"epsilon must be positive"),
        ("epsilon < 0", (v, f), {"epsilon": -0.01}, r"epsilon must be positive"),
        ("epsilon nan", (v, f), {"epsilon": float("nan")}, r"epsilon must be positive"),
        ("epsilon inf", (v, f), {"epsilon": float("inf")}, r"epsilon must be positive"),
        ("epsilon not a number", (v, f), {"epsilon": "big"}, r"epsilon must be a number"),
        ("epsilon 5.0", (v, f), {"epsilon": 5.0}, r"epsilon = 5 .*out of range"),
        ("epsilon 0.6", (v, f), {"epsilon": 0.6}, r"epsilon .*out of range"),
        (
            "absolute epsilon huge",
            (v, f),
            {"epsilon": 5.0, "absolute": True},
            r"epsilon = 5 scene units = 2.5 .*out of range",
        ),
        ("rho < 0", (v, f), {"curvature_radius": -0.005}, r"curvature_radius must be positive"),
        ("rho 0", (v, f), {"curvature_radius": 0}, r"curvature_radius must be positive"),
        ("rho huge", (v, f), {"curvature_radius": 3.0}, r"curvature_radius .*out of range"),
        ("index too large", (v, over), {}, rf"face 2 .*out of range for {len(v)} vertices"),
        ("index negative", (v, under), {}, r"face 4 .*\-1.*out of range"),
        ("2-D vertices", (v[:, :2], f), {}, r"vertices must have shape \(N, 3\)"),
        ("1-D vertices", (v.ravel(), f), {}, r"vertices must have shape \(N, 3\)"),
        ("quads", (v, np.concatenate([f, f[:, :1]], axis=1)), {}, r"faces must be triangles"),
        ("flat faces", (v, f.ravel()), {}, r"faces must be triangles"),
        ("text", ("abc", f), {}, r"numeric arrays"),
        ("collapsed to a point", (np.zeros((3, 3)), np.array([[0, 1, 2]])), {}, r"flat to a point"),
        ("iterations < 0", (v, f), {"iterations": -1}, r"iterations"),
        ("iterations huge", (v, f), {"iterations": 10**6}, r"iterations"),
        # Not silently 2, not an OverflowError.
        ("iterations 2.7", (v, f), {"iterations": 2.7}, r"iterations must be a whole number, got 2.7"),
        ("iterations inf", (v, f), {"iterations": float("inf")}, r"iterations must be a whole number, got inf"),
        ("iterations nan", (v, f), {"iterations": float("nan")}, r"iterations must be a whole number"),
        ("iterations True", (v, f), {"iterations": True}, r"iterations must be a whole number, got True"),
        ("iterations text", (v, f), {"iterations": "5"}, r"iterations must be a whole number, got '5'"),
        ("iterations None", (v, f), {"iterations": None}, r"iterations must be a whole number"),
    ]


_CASES = _bad(shapes.icosphere(1))


@pytest.mark.parametrize("args, kwargs, message", [c[1:] for c in _CASES], ids=[c[0] for c in _CASES])
def test_bad_input_raises_a_clear_roughness_error(args, kwargs, message):
    with pytest.raises(RoughnessError, match=message):
        compute_roughness(*args, **kwargs)


@pytest.mark.parametrize("iterations", [3.0, np.int64(3), np.float32(3)])
def test_whole_iterations_of_any_numeric_type_are_accepted(iterations):
    v, f = shapes.icosphere(2)
    assert compute_roughness(v, f, iterations=iterations).iterations == 3


def test_unknown_dihedral_convention_is_a_value_error():
    v, f = shapes.icosphere(1)
    with pytest.raises(ValueError, match="dihedral convention"):
        compute_roughness(v, f, dihedral="signed")


def test_bad_input_does_not_modify_the_arrays():
    v, f = shapes.icosphere(1)
    v[0, 0] = np.nan
    v0, f0 = v.copy(), f.copy()
    with pytest.raises(RoughnessError):
        compute_roughness(v, f)
    assert np.array_equal(v, v0, equal_nan=True) and np.array_equal(f, f0)


# --------------------------------------------------------------------------- defined results


def test_zero_area_face_closing_a_t_junction(sphere):
    """Split one triangle of the sphere at the midpoint m of an edge (a, b) and close the
    crack with the zero-area face (a, b, m): the mesh stays closed and manifold, and the
    three edges of that face count beta = 0."""
    v, f, base = sphere
    topo0 = MeshTopology.build(len(v), f)
    a, b = topo0.edges[0].tolist()
    k = [i for i, t in enumerate(f.tolist()) if a in t and b in t][0]
    tri = f[k].tolist()
    c = [x for x in tri if x not in (a, b)][0]
    m = len(v)
    v2 = np.concatenate([v, [(v[a] + v[b]) / 2]])

    def swap(t, old, new):
        return [new if x == old else x for x in t]

    f2 = f.tolist()
    f2[k] = swap(tri, b, m)
    f2 += [swap(tri, a, m), swap(tri, c, m)]  # the last is (a, b, m), same orientation
    f2 = np.array(f2)
    zero = v2[f2[-1]]
    assert np.linalg.norm(np.cross(zero[1] - zero[0], zero[2] - zero[0])) < 1e-15

    topo = MeshTopology.build(len(v2), f2)
    beta = dihedral_angles(topo, v2)
    for x, y in ((a, b), (a, m), (b, m)):
        assert beta[_edge_id(topo, x, y)] == 0.0
    assert dihedral_angles(topo0, v)[_edge_id(topo0, a, b)] > 0.05  # it was a bent edge

    res = compute_roughness(v2, f2, **K)
    _sane(res, len(v2))
    assert res.maxdim == base.maxdim
    # Far from the defect the curvature is the sphere's, unchanged.
    far = np.linalg.norm(v - v[a], axis=1) > 4 * base.curvature_radius
    far &= np.linalg.norm(v - v[b], axis=1) > 4 * base.curvature_radius
    assert far.sum() > 600
    np.testing.assert_allclose(res.curvature[:m][far], base.curvature[far], rtol=1e-12)
    # Near it, a and b lose the bend of (a, b): less curvature, never more.
    assert res.curvature[a] < base.curvature[a] and res.curvature[b] < base.curvature[b]
    assert res.roughness.max() < 2 * base.roughness.max() + 1e-9


def test_face_with_a_repeated_index(sphere):
    v, f, base = sphere
    topo0 = MeshTopology.build(len(v), f)
    a, b = topo0.edges[10].tolist()
    far_vertex = int(np.argmin(v @ v[a]))  # the antipode of a: (a, far) is no edge
    f2 = np.concatenate([f, [[a, a, b], [b, far_vertex, far_vertex], [a, a, a]]])
    topo = MeshTopology.build(len(v), f2)
    assert len(topo.edges) == len(topo0.edges) + 1  # (b, far) is new; no self-loop edges
    beta = dihedral_angles(topo, v)
    assert beta[_edge_id(topo, a, b)] == 0.0  # next to a zero-area face
    assert beta[_edge_id(topo, b, far_vertex)] == 0.0
    res = compute_roughness(v, f2, **K)
    _sane(res, len(v))
    assert res.maxdim == base.maxdim


def test_duplicate_vertices_along_a_cut_seam(sphere):
    """Cut the sphere in two along the equator by duplicating the seam's vertices
    (an unwelded UV seam): two open halves with coincident boundaries."""
    v, f, base = sphere
    upper = v[f].mean(axis=1)[:, 2] > 0
    seam = np.intersect1d(f[upper].ravel(), f[~upper].ravel())
    assert len(seam) > 10
    copy = np.full(len(v), -1)
    copy[seam] = len(v) + np.arange(len(seam))
    lower_f = f[~upper].copy()
    lower_f[np.isin(lower_f, seam)] = copy[lower_f[np.isin(lower_f, seam)]]
    v2 = np.concatenate([v, v[seam]])
    f2 = np.concatenate([f[upper], lower_f])
    res = compute_roughness(v2, f2, **K)
    _sane(res, len(v2))
    # Each copy of a seam vertex sees one half only, and the seam edges are boundary
    # edges (beta = 0): each copy gets less curvature than the welded vertex, but
    # not nothing (observed 0.11 to 0.51 of it: the seam zigzags), and the two
    # copies together keep most of it (observed 0.60 to 0.69).
    ratios = [c / base.curvature[seam] for c in (res.curvature[seam], res.curvature[copy[seam]])]
    for ratio in ratios:
        assert np.all((ratio > 0.05) & (ratio < 0.9)), ratio
    assert np.all((ratios[0] + ratios[1] > 0.5) & (ratios[0] + ratios[1] < 1.0))
    # Away from the seam the curvature is the closed sphere's.
    far = np.abs(v[:, 2]) > 4 * base.curvature_radius
    np.testing.assert_allclose(res.curvature[: len(v)][far], base.curvature[far], rtol=1e-12)


def test_triangle_soup_has_no_curvature_and_no_roughness(sphere):
    """Fully unwelded (every face its own three vertices): no edge has two faces."""
    v, f, _ = sphere
    vs = v[f.ravel()]
    fs = np.arange(len(vs)).reshape(-1, 3)
    topo = MeshTopology.build(len(vs), fs)
    assert np.all(dihedral_angles(topo, vs) == 0.0)
    res = compute_roughness(vs, fs, **K)
    _sane(res, len(vs))
    assert np.all(res.curvature == 0.0) and np.all(res.roughness == 0.0)


def test_loose_vertices_get_zero_and_change_nothing_else(sphere):
    v, f, base = sphere
    n = len(v)
    loose = np.array(
        [
            [100.0, 100.0, 100.0],  # far away: would change maxdim if it counted
            v[17],  # coincident with a surface vertex
            0.99 * v[300],  # just under the surface
            [0.0, 0.0, 0.0],
        ]
    )
    v2 = np.concatenate([v, loose])
    res = compute_roughness(v2, f, **K)
    _sane(res, len(v2))
    assert res.maxdim == base.maxdim == maxdim(v)
    assert np.all(res.roughness[n:] == 0.0)
    assert np.all(res.curvature[n:] == 0.0)
    assert np.array_equal(res.smoothed_vertices[n:], loose)
    # Equal up to round-off: R is a difference of window averages, and the
    # loose vertices change the order in which those are summed.
    scale = np.abs(base.average_curvature).max()
    np.testing.assert_allclose(res.roughness[:n], base.roughness, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(res.curvature[:n], base.curvature, rtol=1e-12)
    np.testing.assert_allclose(res.smoothed_vertices[:n], base.smoothed_vertices, rtol=0, atol=1e-14)

    # Loose vertices first, the mesh after: the same (order is not meaning).
    v3 = np.concatenate([loose, v])
    res3 = compute_roughness(v3, f + len(loose), **K)
    assert np.all(res3.roughness[: len(loose)] == 0.0)
    np.testing.assert_allclose(res3.roughness[len(loose) :], base.roughness, rtol=0, atol=1e-12 * scale)


def test_open_cylinder_boundaries():
    v, f = shapes.cylinder(64, 20, radius=1.0, height=2.0)
    res = compute_roughness(v, f, **K)
    _sane(res, len(v))
    rim = np.abs(np.abs(v[:, 2]) - 1.0) < 1e-12
    assert rim.sum() == 128
    inner = np.abs(v[:, 2]) < 1.0 - 2 * res.curvature_radius
    # C = D / (2r) = 1 in the middle (observed 1.042 at this resolution), half at
    # the rims where half the ball is cut away and the boundary edges count beta = 0.
    np.testing.assert_allclose(res.curvature[inner], 1.0, rtol=0.06)
    np.testing.assert_allclose(res.curvature[rim] / res.curvature[inner].mean(), 0.5, rtol=0.05)
    # A smooth surface: no roughness anywhere, rims included (observed exactly 0).
    assert res.roughness.max() < 1e-3 * res.curvature.mean()
    # The rims are boundaries: the smoothing moves them, but stays near the surface.
    assert np.abs(res.smoothed_vertices - v).max() < res.epsilon


def test_open_grid_with_a_noisy_disc():
    v, f = shapes.grid(40, size=1.0)
    disc = np.linalg.norm(v[:, :2], axis=1) < 0.25
    v = v.copy()
    v[disc, 2] += 0.0125 * shapes.noise_field(v[disc], 0.05, seed=1)
    res = compute_roughness(v, f, **K)
    _sane(res, len(v))
    boundary = (np.abs(v[:, 0]) == 0.5) | (np.abs(v[:, 1]) == 0.5)
    # The noise is rough (observed mean ~10), the flat boundary is not (observed 0).
    assert res.roughness[disc].mean() > 3.0
    assert np.all(res.roughness[boundary] == 0.0)
    assert np.all(res.curvature[boundary] == 0.0)


def test_three_triangles_sharing_one_edge_alone():
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -0.5, 0.8], [0.5, -0.5, -0.8]], float)
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    topo = MeshTopology.build(5, f)
    k = _edge_id(topo, 0, 1)
    assert np.all(topo.edge_faces[k] == -1)
    beta = dihedral_angles(topo, v)
    assert np.all(beta == 0.0)  # one non-manifold edge, the rest boundary
    res = compute_roughness(v, f, **K)
    _sane(res, 5)
    assert np.all(res.curvature == 0.0) and np.all(res.roughness == 0.0)


def test_non_manifold_fin_on_a_sphere(sphere):
    """A third triangle (a fin) on an edge of the sphere: that edge counts beta = 0."""
    v, f, base = sphere
    topo0 = MeshTopology.build(len(v), f)
    a, b = topo0.edges[25].tolist()
    tip = len(v)
    v2 = np.concatenate([v, [1.1 * (v[a] + v[b])]])
    f2 = np.concatenate([f, [[a, b, tip]]])
    topo = MeshTopology.build(len(v2), f2)
    k = _edge_id(topo, a, b)
    assert np.all(topo.edge_faces[k] == -1)
    beta0 = dihedral_angles(topo0, v)
    beta = dihedral_angles(topo, v2)
    assert beta0[_edge_id(topo0, a, b)] > 0.05 and beta[k] == 0.0
    assert beta[_edge_id(topo, a, tip)] == 0.0 and beta[_edge_id(topo, b, tip)] == 0.0
    # Every other edge keeps its angle.
    same = [i for i, (x, y) in enumerate(topo0.edges.tolist()) if {x, y} != {a, b}]
    ids = [_edge_id(topo, *topo0.edges[i].tolist()) for i in same]
    np.testing.assert_array_equal(beta[ids], beta0[same])
    res = compute_roughness(v2, f2, **K)
    _sane(res, len(v2))
    assert res.curvature[a] < base.curvature[a]
    far = (np.linalg.norm(v - v[a], axis=1) > 4 * base.curvature_radius) & (
        np.linalg.norm(v - v[b], axis=1) > 4 * base.curvature_radius
    )
    np.testing.assert_allclose(res.curvature[: len(v)][far], base.curvature[far], rtol=1e-12)


def test_collinear_triangles_only():
    """A mesh whose every face has zero area, but whose box has an extent."""
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float)
    f = np.array([[0, 1, 2], [1, 2, 3], [0, 2, 3]])
    res = compute_roughness(v, f, **K)
    _sane(res, 4)
    assert np.all(res.curvature == 0.0) and np.all(res.roughness == 0.0)


# --------------------------------------------------------------------------- progress


# The stages run one after the other, each on all the kernel threads: one order whatever their count.
PIPELINE_ORDER = ["smoothing", "curvature", "curvature_smoothed", "average", "average_smoothed", "done"]


@pytest.mark.parametrize("threads", [1, 2])
def test_progress_fractions_and_stage_names(threads):
    v, f = shapes.icosphere(3)
    calls = []

    def progress(fraction, stage):
        calls.append((fraction, stage))
        return None  # None means: go on

    res = compute_roughness(v, f, progress=progress, threads=threads, **K)
    _sane(res, len(v))
    fractions = [c[0] for c in calls]
    stages = [c[1] for c in calls]
    assert len(calls) >= 10
    assert all(0.0 <= x <= 1.0 for x in fractions)
    assert all(b >= a for a, b in zip(fractions, fractions[1:])), fractions
    assert calls[0] == (0.0, "smoothing")
    assert calls[-1] == (1.0, "done")
    # Stages come in pipeline order, each in one run.
    order = [s for i, s in enumerate(stages) if i == 0 or stages[i - 1] != s]
    assert order == PIPELINE_ORDER
    assert set(stages) == set(PIPELINE_ORDER)
    # Every stage is timed, whichever thread ran it, and the result is the one without a callback.
    assert set(res.timings) >= STAGES - {"done"}
    np.testing.assert_array_equal(res.roughness, compute_roughness(v, f, threads=threads, **K).roughness)


@pytest.mark.parametrize("stop_at", ["smoothing", "curvature_smoothed", "average_smoothed", "done"])
def test_returning_false_cancels(stop_at):
    v, f = shapes.icosphere(2)
    calls = []

    def progress(fraction, stage):
        calls.append((fraction, stage))
        return stage != stop_at

    with pytest.raises(ComputationCancelled):
        compute_roughness(v, f, progress=progress, **K)
    # It stops at once: the refusing call is the last one.
    assert calls[-1][1] == stop_at
    assert [c[1] for c in calls].count(stop_at) == 1
    assert not issubclass(ComputationCancelled, ValueError)


def test_cancel_in_the_middle_of_the_smoothing():
    v, f = shapes.icosphere(3)
    calls = []

    def progress(fraction, stage):
        calls.append(fraction)
        return fraction < 0.3

    with pytest.raises(ComputationCancelled, match="smoothing"):
        compute_roughness(v, f, progress=progress, **K)
    assert 0.3 <= calls[-1] < 0.62  # inside the smoothing's share
    assert all(x < 0.3 for x in calls[:-1])


@pytest.mark.parametrize("with_progress", [False, True])
def test_an_error_of_the_chain_beside_is_raised_as_it_is(monkeypatch, with_progress):
    """On two threads the input mesh's C runs beside the smoothing: its error reaches the caller unchanged."""
    from blender_addon.core import roughness

    real = roughness.normal_cycle_curvature

    def failing(topology, positions, *args, reference=None, **kwargs):
        if reference is None:  # the input mesh's C, not the smoothed mesh's
            raise ArithmeticError("the original mesh's curvature failed")
        return real(topology, positions, *args, reference=reference, **kwargs)

    monkeypatch.setattr(roughness, "normal_cycle_curvature", failing)
    v, f = shapes.icosphere(3)
    progress = (lambda fraction, stage: None) if with_progress else None
    for threads in (1, 2):
        with pytest.raises(ArithmeticError, match="original mesh"):
            compute_roughness(v, f, progress=progress, threads=threads, **K)


def test_one_thread_and_two_give_the_same_bits():
    v, f = shapes.icosphere(3)
    one = compute_roughness(v, f, threads=1, **K)
    two = compute_roughness(v, f, threads=2, **K)
    for name in ("roughness", "curvature", "curvature_smoothed", "average_curvature", "smoothed_vertices"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name))


def test_empty_lists_say_the_mesh_is_empty():
    with pytest.raises(RoughnessError, match="empty"):
        compute_roughness([], [])


def test_fractional_face_indices_are_an_error():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    with pytest.raises(RoughnessError, match="integers"):
        compute_roughness(v, np.array([[0, 1, 1.5]]))
    # Integral floats (as some readers give) are taken as the integers they are.
    grid_v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    r = compute_roughness(grid_v, np.array([[0.0, 1, 2], [1, 3, 2]]), epsilon=0.3, curvature_radius=0.2)
    assert np.array_equal(r.roughness, np.zeros(4))


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_masking_noise_on_a_non_finite_vertex_is_a_clear_error(value):
    # Not the random generator's OverflowError.
    from blender_addon.core import masking_noise
    from blender_addon.core.mesh import MeshError

    v, _ = shapes.icosphere(1)
    v[4, 2] = value
    before = v.copy()
    with pytest.raises(MeshError, match=r"NaN or infinite coordinates .*vertex 4"):
        masking_noise(v)
    np.testing.assert_array_equal(v, before)
    with pytest.raises(ValueError, match="not a finite length"):
        masking_noise(shapes.icosphere(1)[0], maxdim=np.inf)
