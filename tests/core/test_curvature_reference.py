"""The curvature against Lavoué's own implementation (MEPP2) on Bimba.

``../shared/reference/bimba_curvature_r{0.005,0.003}_mepp2.txt`` hold, per
vertex of ``../shared/meshes/bimba_original.off`` in file order,
``kmin kmax C`` from MEPP2 (see ``../shared/reference/README.md``):
``kmax = |largest eigenvalue|``, ``kmin`` = the second one times the sign
of the largest, ``C = (|kmin| + |kmax|) / 2 * maxdim``.

Two known differences, which decide where agreement is asserted:

- MEPP2 takes ``beta = asin(sin angle)``: a fold (a dihedral angle beyond
  pi/2, a flipped triangle) counts as nearly flat. ``dihedral="mepp2"``
  reproduces it; the spec's default ``"angle"`` counts the fold in full.
- Where the ball holds more than the clipped incident edges (a vertex with an
  incident edge shorter than the radius), MEPP2's search skips edges that
  point back to the centre, while the spec counts every edge with an end in
  the window: the project reads higher there.

Skipped when ``../shared`` is absent (a fresh clone).
"""

from pathlib import Path

import numpy as np
import pytest

from blender_addon.core import MeshTopology, dihedral_angles, maxdim, mesh_curvature, principal_curvatures
from blender_addon.core.curvature import curvature_tensors

SHARED = Path(__file__).resolve().parents[2].parent / "shared"
MESH = SHARED / "meshes" / "bimba_original.off"
REFERENCE = {r: SHARED / "reference" / f"bimba_curvature_r{r}_mepp2.txt" for r in (0.005, 0.003)}
# Mean C over the mesh, as the reference README gives it.
REFERENCE_MEAN = {0.005: 26.04, 0.003: 43.24}

pytestmark = pytest.mark.skipif(
    not (MESH.is_file() and all(p.is_file() for p in REFERENCE.values())),
    reason="../shared (Bimba and the MEPP2 reference curvatures in ../shared/reference) is absent",
)


def _read_off(path):
    """A small OFF reader, independent of blender_addon.core.io: header, comments, fans."""
    tokens = []
    with open(path, "rb") as fh:
        for line in fh:
            line = line.split(b"#", 1)[0].split()
            tokens.extend(line)
    assert tokens[0].endswith(b"OFF"), tokens[0]
    nv, nf = int(tokens[1]), int(tokens[2])
    pos = 4
    v = np.array(tokens[pos : pos + 3 * nv], dtype=np.float64).reshape(nv, 3)
    pos += 3 * nv
    faces = []
    for _ in range(nf):
        k = int(tokens[pos])
        idx = [int(x) for x in tokens[pos + 1 : pos + 1 + k]]
        pos += 1 + k
        faces += [[idx[0], idx[i], idx[i + 1]] for i in range(1, k - 1)]
    return v, np.array(faces, dtype=np.int64)


@pytest.fixture(scope="module")
def bimba():
    v, f = _read_off(MESH)
    try:
        from blender_addon.core.io import load_mesh
    except ImportError:  # io.py not there yet: the private reader alone
        load_mesh = None
    if load_mesh is not None:
        v2, f2 = load_mesh(str(MESH))
        np.testing.assert_array_equal(v2, v)
        np.testing.assert_array_equal(f2, f)
    assert v.shape == (8857, 3) and f.shape == (17710, 3)
    topo = MeshTopology.build(len(v), f)
    d = maxdim(v)
    assert d == pytest.approx(1.0, abs=1e-4)
    length = np.linalg.norm(v[topo.edges[:, 1]] - v[topo.edges[:, 0]], axis=1)
    shortest = np.full(len(v), np.inf)
    np.minimum.at(shortest, topo.edges[:, 0], length)
    np.minimum.at(shortest, topo.edges[:, 1], length)
    beta = np.abs(dihedral_angles(topo, v, "angle"))
    steepest = np.zeros(len(v))
    np.maximum.at(steepest, topo.edges[:, 0], beta)
    np.maximum.at(steepest, topo.edges[:, 1], beta)
    return dict(v=v, f=f, topo=topo, d=d, shortest=shortest, steepest=steepest)


def _reference(r):
    ref = np.loadtxt(REFERENCE[r])
    assert ref.shape == (8857, 3)
    return ref


def _ours(bimba, r, dihedral):
    tensors = curvature_tensors(bimba["topo"], bimba["v"], r * bimba["d"], dihedral=dihedral)
    k_small, k_large = principal_curvatures(tensors)
    c = (np.abs(k_small) + np.abs(k_large)) / 2 * bimba["d"]
    return k_small, k_large, c


RADII = pytest.mark.parametrize("r", [0.005, 0.003])


@RADII
def test_reference_file_is_what_the_readme_says(bimba, r):
    ref = _reference(r)
    assert ref[:, 2].mean() == pytest.approx(REFERENCE_MEAN[r], abs=0.005)
    assert np.all(ref[:, 1] >= 0)
    assert np.all(np.abs(ref[:, 0]) <= ref[:, 1] * (1 + 1e-12))
    # C carries the factor maxdim = 0.999995 of this mesh.
    np.testing.assert_allclose(ref[:, 2], (np.abs(ref[:, 0]) + ref[:, 1]) / 2 * bimba["d"], rtol=1e-9)


@RADII
def test_mepp2_convention_matches_vertex_by_vertex_where_the_ball_holds_the_incident_edges(bimba, r):
    ref = _reference(r)
    k_small, k_large, c = _ours(bimba, r, "mepp2")
    # Every incident edge longer than the radius: the ball holds the clipped
    # incident edges only, and both implementations sum the same terms.
    clipped = bimba["shortest"] > r * bimba["d"]
    assert clipped.mean() > 0.95  # observed 97.4% (r = 0.005) and 99.7% (r = 0.003)
    # Observed agreement: 3e-13 relative on C, 7e-11 absolute on k (k up to ~400).
    np.testing.assert_allclose(c[clipped], ref[clipped, 2], rtol=1e-9, atol=1e-9)
    scale = ref[:, 1].max()
    np.testing.assert_allclose(np.abs(k_large[clipped]), ref[clipped, 1], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(k_small[clipped] * np.sign(k_large[clipped]), ref[clipped, 0], rtol=0, atol=1e-9 * scale)


@RADII
def test_mepp2_convention_whole_mesh_mean(bimba, r):
    ref = _reference(r)
    _, _, c = _ours(bimba, r, "mepp2")
    assert np.all(np.isfinite(c))
    # Observed 26.42 against 26.04 and 43.33 against 43.24.
    assert c.mean() == pytest.approx(REFERENCE_MEAN[r], rel=0.03)
    # Where the ball holds more than the incident edges, the spec counts the edges
    # MEPP2 skips: the project reads higher there, in the main (observed median +31%, +39%).
    rest = bimba["shortest"] <= r * bimba["d"]
    assert rest.sum() >= 10
    assert np.median(c[rest] / ref[rest, 2] - 1) > 0.05
    assert np.mean(c[rest] >= ref[rest, 2]) > 0.75


@RADII
def test_spec_convention_matches_where_there_is_no_fold(bimba, r):
    ref = _reference(r)
    k_small, k_large, c = _ours(bimba, r, "angle")
    clipped = bimba["shortest"] > r * bimba["d"]
    no_fold = bimba["steepest"] < np.pi / 2
    both = clipped & no_fold
    assert both.mean() > 0.94  # observed 95.7% and 97.9%
    np.testing.assert_allclose(c[both], ref[both, 2], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.abs(k_large[both]), ref[both, 1], rtol=0, atol=1e-9 * ref[:, 1].max())
    # At a fold the spec counts the whole angle (beta beyond pi/2), MEPP2 only
    # pi - beta: the two differ there, the spec reading higher in the main
    # (observed: 97% of these vertices higher, mean C 1.47 times MEPP2's).
    fold = clipped & ~no_fold
    assert fold.sum() >= 20
    assert np.all(np.abs(c[fold] - ref[fold, 2]) > 1e-6 * ref[fold, 2])
    assert np.mean(c[fold] > ref[fold, 2]) > 0.9
    assert c[fold].mean() > 1.2 * ref[fold, 2].mean()
    # Over the mesh (observed 26.99 and 44.27).
    assert c.mean() == pytest.approx(REFERENCE_MEAN[r], rel=0.05)


@RADII
def test_principal_curvature_ordering_agrees(bimba, r):
    ref = _reference(r)
    k_small, k_large, _ = _ours(bimba, r, "mepp2")
    assert np.all(np.abs(k_small) <= np.abs(k_large))
    clipped = bimba["shortest"] > r * bimba["d"]
    # Same magnitudes in the same order, hence the same min/max labelling.
    ours_order = np.abs(k_small[clipped]) <= np.abs(k_large[clipped])
    ref_order = np.abs(ref[clipped, 0]) <= ref[clipped, 1]
    assert np.array_equal(ours_order, ref_order)
    # The sign of kmin relative to kmax (elliptic against hyperbolic points) agrees
    # wherever kmin is not round-off.
    clear = clipped & (np.abs(ref[:, 0]) > 1e-6 * ref[:, 1].max())
    assert np.array_equal(np.sign(k_small[clear] * k_large[clear]), np.sign(ref[clear, 0]))


def test_mesh_curvature_entry_point_gives_the_same(bimba):
    """The public array-in, array-out function, with D from the mesh."""
    ref = _reference(0.005)
    c = mesh_curvature(bimba["v"], bimba["f"], 0.005 * bimba["d"], dihedral="mepp2")
    clipped = bimba["shortest"] > 0.005 * bimba["d"]
    np.testing.assert_allclose(c[clipped], ref[clipped, 2], rtol=1e-9, atol=1e-9)
