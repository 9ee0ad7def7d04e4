"""Windows on thin parts (issue 18.2): where a ball holds two sheets, every search keeps the far one out.

On a folded strip, a thin-walled tube and a comb of close fins, the kernel's
rows (one source at a time and in gangs of 64) equal the plain BFS of spec
§1 and the numpy backend, mode by mode, and the whole pipeline equals
numpy's to 1e-12. Each mesh is first shown to be a real thin case: some
balls hold vertices that their window does not.
"""

import numpy as np
import pytest
from test_native import _all_rows, _reference_rows, assert_close
from test_windows import _adjacency, _reference_window
from thin_parts import THIN

from blender_addon.core import MeshTopology, compute_roughness, native

ok, why = native.available()
pytestmark = pytest.mark.skipif(not ok, reason=f"the native kernel is unavailable: {why}")


@pytest.fixture(params=["one source at a time", "gangs of 64"])
def gangs(request, monkeypatch):
    """Both searches of UMBRELLA and VALUES (as test_native's fixture)."""
    monkeypatch.setattr(native, "GANG_RADIUS", 0.0 if request.param == "gangs of 64" else np.inf)


def _mesh(name):
    make, r = THIN[name]
    v, f = make()
    return v, f, MeshTopology.build(len(v), f), r


@pytest.mark.parametrize("name", sorted(THIN))
def test_the_meshes_are_thin_where_it_matters(name):
    v, f, topo, r = _mesh(name)
    assert topo.edge_faces.min(initial=0) >= -1 and len(topo.edges) > 0
    adj = _adjacency(len(v), f)
    cut = 0
    for s in range(0, len(v), 7):
        inside, _, _ = _reference_window(v, adj, s, r)
        in_ball = int((((v - v[s]) ** 2).sum(axis=1) < r * r).sum())
        cut += in_ball > len(inside)
    # A good share of the balls reach the other sheet, which their window leaves out.
    assert cut >= len(range(0, len(v), 7)) // 5


@pytest.mark.parametrize("name", sorted(THIN))
def test_kernel_rows_equal_the_plain_bfs_on_thin_parts(name, gangs):
    v, _, topo, r = _mesh(name)
    got, data = _all_rows(topo, v, r, "native")
    want = _reference_rows(topo, v, r, data)
    for mode in want:
        assert_close(got[mode], want[mode], rel=1e-12)


@pytest.mark.parametrize("name", sorted(THIN))
def test_both_backends_agree_on_thin_parts(name, gangs):
    v, _, topo, r = _mesh(name)
    got, _ = _all_rows(topo, v, r, "native")
    want, _ = _all_rows(topo, v, r, "numpy")
    for mode in want:
        assert_close(got[mode], want[mode])


@pytest.mark.parametrize("name", sorted(THIN))
def test_roughness_on_thin_parts_both_backends(name, gangs):
    v, f, _, r = _mesh(name)
    side = float((v.max(0) - v.min(0)).max())
    kw = dict(epsilon=r / side, curvature_radius=0.5 * r / side, iterations=2)
    nat = compute_roughness(v, f, backend="native", threads=2, **kw)
    ref = compute_roughness(v, f, backend="numpy", **kw)
    for field in ("curvature", "curvature_smoothed", "average_curvature", "smoothed_vertices"):
        assert_close(getattr(nat, field), getattr(ref, field))
    # R is a difference of curvatures (a smooth tube's R is 1e-4 of its C): its round-off is the C's.
    scale = float(np.abs(ref.curvature).max())
    assert float(np.abs(nat.roughness - ref.roughness).max()) <= 1e-12 * scale
    assert np.all(np.isfinite(nat.roughness))
