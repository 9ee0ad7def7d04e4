"""The Z-order in C (kernel version 10): numpy's permutation exactly.

The renumbering decides the order in which every window adds its members,
so the kernel's ``morton_order`` must give numpy's stable argsort of the
same codes, ties by index, on any points: ties, a flat or single point,
points on the far corner (the grid's last cell) and arbitrary floats.
"""

import os

import numpy as np
import pytest

from blender_addon.core import compute_roughness, load_mesh, native, roughness
from blender_addon.core.zorder import ZOrder, morton_order

hypothesis = pytest.importorskip("hypothesis", reason="hypothesis is not installed (pip install hypothesis)")
from hypothesis import given, settings  # noqa: E402  (after the importorskip)
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

ok, why = native.available()
pytestmark = pytest.mark.skipif(not ok, reason=f"the native kernel is unavailable: {why}")


def _numpy_order(points):
    with np.errstate(invalid="ignore"):  # numpy casts a NaN cell (0 after its mask)
        return np.argsort(ZOrder(points).codes(points), kind="stable")


def _cases():
    rng = np.random.default_rng(3)
    grid = rng.integers(0, 4, size=(2000, 3)).astype(np.float64)  # 64 distinct points: long runs of ties
    return {
        "random": rng.normal(size=(5000, 3)),
        "ties": grid,
        "one point": np.array([[0.5, -2.0, 3.0]]),
        "the same point thrice": np.tile([[1.0, 2.0, 3.0]], (3, 1)),
        "flat": np.column_stack([rng.random(300), rng.random(300), np.zeros(300)]),
        "corners": np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]] * 5),
        "huge and tiny": np.array([[1e300, -1e300, 0.0], [-1e300, 1e300, 5e-324], [0.0, 0.0, 0.0]]),
        "a span of subnormals": np.array([[0.0, 0.0, 0.0], [5e-324, 0.0, 0.0], [0.0, 1e-323, 0.0]]),
        "a NaN and an infinity": np.array([[0.0, 1.0, 2.0], [np.nan, 0.0, 0.0], [0.0, np.inf, 1.0], [1.0, 1.0, 1.0]]),
    }


@pytest.mark.parametrize("name", sorted(_cases()))
def test_the_kernels_z_order_is_numpys_permutation(name, monkeypatch):
    points = _cases()[name]
    want = _numpy_order(points)
    monkeypatch.setattr(native, "_MIN_PER_THREAD", 1)  # the codes split over the threads
    for threads in (1, 2, 3):
        with np.errstate(invalid="ignore"):  # the NaN, the subnormals' infinite scale: numpy's own order
            got = morton_order(points, backend="native", threads=threads)
        assert got.dtype == np.int64 and np.array_equal(got, want), threads
    assert np.array_equal(np.sort(want), np.arange(len(points)))


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, 300), st.just(3)),
        elements=st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False),
    )
)
def test_any_finite_points_give_numpys_permutation(points):
    with np.errstate(invalid="ignore"):  # a span of a few subnormals: numpy's scale overflows, and it sorts them
        got = morton_order(points, backend="native")
    assert np.array_equal(got, _numpy_order(points))


def test_float32_points_keep_numpys_own_precision():
    points = np.random.default_rng(5).random((500, 3)).astype(np.float32)
    assert np.array_equal(morton_order(points, backend="native"), _numpy_order(points))


def test_the_roughness_is_the_same_bits_with_either_z_order(shared_dir, monkeypatch):
    v, f = load_mesh(os.path.join(shared_dir, "meshes", "bimba_original.off"))[:2]
    got = compute_roughness(v, f, backend="native", threads=1)
    monkeypatch.setattr(roughness, "morton_order", lambda points, *args: _numpy_order(points))
    want = compute_roughness(v, f, backend="native", threads=1)
    assert np.array_equal(got.roughness, want.roughness)
    assert np.array_equal(got.smoothed_vertices, want.smoothed_vertices)
