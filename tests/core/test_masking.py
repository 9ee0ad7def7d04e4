"""Masking (spec §5): exact 1-D 2-means, the masking noise, equal-count draws."""

import itertools

import numpy as np
import pytest

from blender_addon.core.masking import (
    classify_rough,
    equal_count_masks,
    masking_noise,
    two_means_1d,
)
from blender_addon.core.mesh import maxdim


def sse(values, high):
    """Within-cluster sum of squares of a partition."""
    out = 0.0
    for part in (values[high], values[~high]):
        if len(part):
            out += float(((part - part.mean()) ** 2).sum())
    return out


def brute_threshold(values):
    """Every threshold between distinct sorted values; the first of least SSE."""
    best, best_mask = np.inf, np.zeros(len(values), bool)
    for t in np.unique(values)[:-1]:
        mask = values > t
        s = sse(values, mask)
        if best == np.inf or s < best - 1e-12 * max(1.0, best):
            best, best_mask = s, mask
    return best, best_mask


def brute_partition(values):
    """Least SSE over every split of the values into two non-empty sets."""
    n = len(values)
    best = np.inf
    for bits in itertools.product([False, True], repeat=n - 1):
        mask = np.array((False,) + bits)  # the first value is low: each split once
        if mask.any():
            best = min(best, sse(values, mask))
    return best


@pytest.mark.parametrize("seed", range(60))
def test_two_means_equals_brute_force_over_thresholds(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 40))
    kind = seed % 3
    if kind == 0:
        x = rng.normal(size=n)
    elif kind == 1:
        x = rng.exponential(size=n) ** 3  # skewed, like a roughness map
    else:
        x = rng.integers(0, 4, size=n).astype(float)  # many ties
    if np.unique(x).size < 2:
        x[0] += 1.0
    best, mask = brute_threshold(x)
    got = classify_rough(x)
    assert sse(x, got) == pytest.approx(best, rel=1e-9, abs=1e-12)
    np.testing.assert_array_equal(got, mask)


@pytest.mark.parametrize("seed", range(25))
def test_two_means_is_the_global_optimum_over_all_partitions(seed):
    # In 1-D the optimal 2-means clusters are the sides of a threshold; check
    # against every subset, not just thresholds.
    rng = np.random.default_rng(100 + seed)
    x = rng.normal(size=int(rng.integers(2, 11))) * rng.uniform(0.1, 10)
    got = two_means_1d(x)
    assert got.split
    assert got.within_ss == pytest.approx(brute_partition(x), rel=1e-9, abs=1e-12)
    assert sse(x, got.high) == pytest.approx(got.within_ss, rel=1e-9, abs=1e-12)


def test_rough_is_the_higher_mean_cluster_and_threshold_separates():
    x = np.array([0.1, 0.2, 0.15, 5.0, 4.0, 0.12, 6.0])
    res = two_means_1d(x)
    np.testing.assert_array_equal(res.high, [False, False, False, True, True, False, True])
    assert res.high_mean > res.low_mean
    assert res.high_mean == pytest.approx(5.0)
    assert np.all(x[res.high] > res.threshold) and np.all(x[~res.high] <= res.threshold)


def test_ties_stay_together():
    x = np.array([1.0, 1.0, 1.0, 5.0, 5.0, 1.0])
    np.testing.assert_array_equal(classify_rough(x), x == 5.0)
    rng = np.random.default_rng(7)
    for _ in range(50):
        y = rng.integers(0, 6, size=30).astype(float)
        r = classify_rough(y)
        for value in np.unique(y):
            assert len(set(r[y == value])) == 1


def test_symmetric_ties_pick_the_lowest_threshold():
    # {0, 1, 2}: splitting after 0 or after 1 gives the same SSE; the rule
    # (lowest threshold) makes both 1 and 2 rough.
    np.testing.assert_array_equal(classify_rough(np.array([0.0, 1.0, 2.0])), [False, True, True])


@pytest.mark.parametrize("x", [np.zeros(10), np.full(5, 3.25), np.array([2.0]), np.zeros(0)])
def test_constant_single_or_empty_input_has_no_rough_vertex(x):
    res = two_means_1d(x)
    assert not res.split
    assert res.high.shape == x.shape and not res.high.any()
    assert np.isnan(res.threshold)


def test_nan_and_inf_take_no_part_and_are_never_rough():
    x = np.array([0.1, np.nan, 0.2, 5.0, np.inf, 4.0, -np.inf, 0.15])
    finite = np.isfinite(x)
    got = classify_rough(x)
    assert not got[~finite].any()
    np.testing.assert_array_equal(got[finite], classify_rough(x[finite]))
    assert not classify_rough(np.full(4, np.nan)).any()


def test_invalid_vertices_take_no_part_and_are_never_rough():
    rng = np.random.default_rng(3)
    x = rng.exponential(size=200)
    valid = rng.random(200) > 0.2
    x[~valid] = 1e6  # would dominate if it took part
    got = classify_rough(x, valid)
    assert not got[~valid].any()
    np.testing.assert_array_equal(got[valid], classify_rough(x[valid]))
    with pytest.raises(ValueError):
        classify_rough(x, valid[:-1])


def test_deterministic_permutation_and_affine_invariant():
    rng = np.random.default_rng(11)
    x = rng.gamma(2.0, size=1000)
    a = classify_rough(x)
    np.testing.assert_array_equal(a, classify_rough(x.copy()))
    perm = rng.permutation(len(x))
    np.testing.assert_array_equal(classify_rough(x[perm]), a[perm])
    np.testing.assert_array_equal(classify_rough(3.0 * x + 7.0), a)
    assert 0 < a.sum() < len(x)


def test_two_means_rejects_2d_input():
    with pytest.raises(ValueError):
        classify_rough(np.zeros((3, 2)))


# --- masking noise -----------------------------------------------------------


def _cloud(n=500, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.uniform(-1, 1, size=(n, 3))
    v[:, 0] *= 2.0  # maxdim = 4 (almost)
    return v


def test_noise_is_seeded_and_reproducible():
    v = _cloud()
    mask = np.arange(len(v)) % 3 == 0
    a = masking_noise(v, mask, 0.01, seed=5)
    np.testing.assert_array_equal(a, masking_noise(v, mask, 0.01, seed=5))
    assert not np.array_equal(a, masking_noise(v, mask, 0.01, seed=6))


def test_noise_bounds_and_only_masked_vertices_move():
    v = _cloud()
    d = maxdim(v)
    mask = np.random.default_rng(1).random(len(v)) < 0.3
    out = masking_noise(v, mask, amplitude=0.0015, seed=0)
    delta = out - v
    assert out is not v and not np.shares_memory(out, v)
    np.testing.assert_array_equal(delta[~mask], 0.0)
    assert np.abs(delta[mask]).max() <= 0.0015 * d
    # Uniform in [-a, a]: the components fill the range, mean 0, E|x| = a/2.
    comp = delta[mask].ravel() / (0.0015 * d)
    assert comp.min() < -0.95 and comp.max() > 0.95
    assert abs(comp.mean()) < 0.1
    assert np.abs(comp).mean() == pytest.approx(0.5, abs=0.05)
    assert np.count_nonzero(delta[mask]) == delta[mask].size


def test_noise_input_untouched_absolute_and_maxdim():
    v = _cloud()
    before = v.copy()
    out = masking_noise(v, None, amplitude=0.02, seed=0, absolute=True)
    np.testing.assert_array_equal(v, before)
    assert np.abs(out - v).max() <= 0.02
    assert np.abs(out - v).max() > 0.019
    rel = masking_noise(v, None, amplitude=0.02, seed=0, maxdim=1.0)
    np.testing.assert_array_equal(rel, out)  # a = 0.02 * 1.0
    np.testing.assert_array_equal(masking_noise(v, None, amplitude=0.0), v)


def test_noise_is_the_same_draw_whichever_cluster():
    # Vertex i moves by the same vector whether its cluster or all are noised.
    v = _cloud()
    rough = np.arange(len(v)) % 2 == 0
    all_ = masking_noise(v, None, seed=3) - v
    on_rough = masking_noise(v, rough, seed=3) - v
    on_smooth = masking_noise(v, ~rough, seed=3) - v
    np.testing.assert_array_equal(on_rough + on_smooth, all_)


def test_noise_rejects_bad_input():
    v = _cloud(10)
    with pytest.raises(ValueError):
        masking_noise(v, np.ones(9, bool))
    with pytest.raises(ValueError):
        masking_noise(v, np.ones(10, int))
    with pytest.raises(ValueError):
        masking_noise(v, None, amplitude=-1.0)
    with pytest.raises(ValueError):
        masking_noise(v[:, :2], None)


# --- equal-count draws -------------------------------------------------------


def test_equal_count_masks():
    rng = np.random.default_rng(0)
    rough = rng.random(1000) < 0.2
    valid = rng.random(1000) > 0.05
    r, s = equal_count_masks(rough, valid, seed=4)
    k = min((rough & valid).sum(), (~rough & valid).sum())
    assert r.sum() == s.sum() == k
    assert not (r & ~(rough & valid)).any()  # drawn from the valid rough vertices
    assert not (s & ~(~rough & valid)).any()  # and from the valid smooth ones
    assert not (r & s).any()
    r2, s2 = equal_count_masks(rough, valid, seed=4)
    np.testing.assert_array_equal(r, r2)
    np.testing.assert_array_equal(s, s2)
    r3, s3 = equal_count_masks(rough, valid, seed=5)
    assert not np.array_equal(s, s3)
    r4, s4 = equal_count_masks(rough, valid, seed=4, count=10)
    assert r4.sum() == s4.sum() == 10
    with pytest.raises(ValueError):
        equal_count_masks(rough, valid, count=k + 1)


def test_equal_count_masks_with_an_empty_cluster():
    r, s = equal_count_masks(np.zeros(20, bool))
    assert r.sum() == s.sum() == 0


# --- issue 20: large offsets and values near the float64 limit ---------------


def test_a_large_common_offset_gives_the_split_of_the_values_themselves():
    """1e15 + U[0,1): the values are the quantised U plus an exact offset, so
    the optimal split is the one of ``x - 1e15``, and so is its error."""
    u = np.random.default_rng(0).random(2000)
    x = 1e15 + u
    shifted = x - 1e15  # exact: both are within a factor of two
    best, best_mask = brute_threshold(shifted)
    got = two_means_1d(x)
    np.testing.assert_array_equal(got.high, best_mask)
    assert sse(shifted, got.high) == pytest.approx(best, rel=1e-12)
    assert got.threshold - 1e15 == float(np.max(shifted[~best_mask]))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_values_near_the_float64_limit_split_as_the_same_values_scaled_down(sign):
    """A power of two scales exactly: values up to 1.7e308 split exactly as the
    same values over 2**1023 do, with finite means and no warning."""
    import warnings

    small = np.random.default_rng(1).random(500) * 1.9 * sign
    small[:40] *= -0.5  # both signs: the span is wider than the largest value
    big = small * 2.0**1023
    assert np.isfinite(big).all() and np.abs(big).max() > 1e308
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a, b = two_means_1d(small), two_means_1d(big)
    np.testing.assert_array_equal(a.high, b.high)
    assert b.threshold == a.threshold * 2.0**1023
    assert b.low_mean == pytest.approx(a.low_mean * 2.0**1023, rel=1e-12)
    assert b.high_mean == pytest.approx(a.high_mean * 2.0**1023, rel=1e-12)
    assert b.split and np.isfinite([b.low_mean, b.high_mean]).all()


def test_constant_values_near_the_limit_have_a_finite_mean():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = two_means_1d(np.full(10, 1.5e308))
    assert not got.split and got.low_mean == 1.5e308 and got.within_ss == 0.0


@pytest.mark.parametrize("maxdim_value", [-1.0, float("nan"), float("inf")])
def test_noise_with_a_bad_maxdim_says_so_in_the_users_terms(maxdim_value):
    with pytest.raises(ValueError, match=r"maxdim = .* is not a finite length >= 0"):
        masking_noise(_cloud(10), None, maxdim=maxdim_value)
