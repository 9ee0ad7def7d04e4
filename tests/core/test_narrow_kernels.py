"""The narrow windows' per-item kernels (issue 18, item 3): what their speed-ups must not change.

- ``rk_curvature_magnitudes`` diagonalises several tensors side by side:
  each result is the one of its own Jacobi sweeps, bit for bit, whatever
  tensors share its group and wherever a range begins or ends.
"""

import numpy as np
import pytest

from blender_addon.core import native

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
