"""Visual masking: rough/smooth classification and the masking noise (paper §6, spec §5).

- :func:`two_means_1d` / :func:`classify_rough`: the exact global optimum of
  2-means on the roughness values. In one dimension the optimal clusters
  are the two sides of a threshold, so sorting and scanning every
  threshold with prefix sums finds it; no seed, no iterations.
- :func:`masking_noise`: uniform noise on the vertices of one cluster.
- :func:`equal_count_masks`: the fair comparison of spec §5, the same
  number of vertices drawn from each cluster.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .mesh import MeshError, check_finite_vertices
from .mesh import maxdim as bbox_maxdim

__all__ = ["TwoMeans", "classify_rough", "equal_count_masks", "masking_noise", "two_means_1d"]


@dataclass(frozen=True)
class TwoMeans:
    """The optimal split of a set of values into two clusters.

    ``high`` (N,) is True for the members of the higher-mean cluster;
    ``member`` (N,) for the values that took part (valid and finite).
    Members with a value ``> threshold`` are in the high cluster. Where
    fewer than two distinct values took part there is no split: ``high`` is
    all False, ``threshold`` is NaN and ``split`` False.
    """

    high: np.ndarray
    member: np.ndarray
    threshold: float
    low_mean: float
    high_mean: float
    within_ss: float
    split: bool


def _members(values, valid):
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"values must be one-dimensional, got shape {x.shape}")
    member = np.isfinite(x)
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != x.shape:
            raise ValueError(f"valid has shape {valid.shape}, values {x.shape}")
        member &= valid
    return x, member


def two_means_1d(values, valid=None) -> TwoMeans:
    """Exact 1-D 2-means (spec §5): the threshold minimising the within-cluster sum of squares.

    With the values sorted, ``x_1 <= ... <= x_n``, the split after ``k``
    minimises ``SSE(k) = sum (x - mean_low)^2 + sum (x - mean_high)^2``, which
    is the same as maximising the between-cluster term

        n_low n_high / n * (mean_low - mean_high)^2 = n / (k (n - k)) * S_k^2

    where ``S_k`` is the prefix sum of the centred values. Every ``k`` is
    scanned at once. Splits fall only between distinct values, so equal
    values always share a cluster; among equally good splits the lowest
    threshold wins, so the result is deterministic.

    Values that are NaN or infinite, or where ``valid`` is False (vertices
    referenced by no triangle), take no part and are never in the high
    cluster.

    Guaranteed for every finite input: the scan works on the values shifted
    by the smallest and divided by a power of two, so a common offset (1e15
    + U[0,1)) splits as the offset-free values do, values up to the float64
    limit split as the same values scaled down by a power of two, and the
    means are finite. ``within_ss`` is ``inf`` when the sum of squares itself
    exceeds float64 (values spread over more than about 1e154).
    """
    x, member = _members(values, valid)
    idx = np.flatnonzero(member)
    high = np.zeros(x.shape, dtype=bool)
    vals = np.sort(x[idx])
    n = len(vals)
    if n == 0:
        return TwoMeans(high, member, float("nan"), float("nan"), float("nan"), 0.0, False)
    # The scan runs on d = (vals - vals[0]) / scale, scale a power of two
    # above every |value|: dividing by it is exact, the difference is exact
    # for values within a factor of two of each other (1e15 + U[0,1)), and
    # d lies in [0, 2], so neither the mean (whose error on the raw values
    # can exceed their spread) nor the squared prefix sums (which overflow
    # near 1e308) lose the split.
    exponent = int(np.frexp(max(abs(vals[0]), abs(vals[-1])))[1])
    base = np.ldexp(vals[0], -exponent)
    d = np.ldexp(vals, -exponent) - base
    if n < 2 or vals[0] == vals[-1]:
        return TwoMeans(high, member, float("nan"), float(vals[0]), float("nan"), 0.0, False)
    centred = d - d.mean()
    centred -= centred.mean()  # a second pass takes the first mean's rounding out
    prefix = np.cumsum(centred)[:-1]
    k = np.arange(1, n, dtype=np.float64)
    between = prefix * prefix * (n / (k * (n - k)))
    between[vals[1:] == vals[:-1]] = -np.inf  # no split inside a run of equal values
    best = int(np.argmax(between))  # the first maximum: the lowest threshold
    threshold = float(vals[best])
    high[idx] = x[idx] > threshold
    low, upper = d[: best + 1], d[best + 1 :]
    low_mean, high_mean = low.mean(), upper.mean()
    within = float(((low - low_mean) ** 2).sum() + ((upper - high_mean) ** 2).sum())
    with np.errstate(over="ignore"):  # a sum of squares beyond float64 is inf, as it is
        within = float(np.ldexp(within, 2 * exponent))
    return TwoMeans(
        high,
        member,
        threshold,
        float(np.ldexp(base + low_mean, exponent)),
        float(np.ldexp(base + high_mean, exponent)),
        within,
        True,
    )


def classify_rough(roughness, valid=None) -> np.ndarray:
    """(N,) bool, True for the rough cluster: exact 1-D 2-means on the roughness (spec §5).

    The rough cluster is the one with the higher mean. ``valid`` (N,) bool
    marks the vertices that take part (e.g. ``MeshTopology.referenced``);
    the others, and NaN or infinite values, are never rough. Constant input
    has no split: no vertex is rough. See :func:`two_means_1d`.
    """
    return two_means_1d(roughness, valid).high


def masking_noise(
    vertices,
    mask=None,
    amplitude: float = 0.0015,
    seed: Optional[int] = 0,
    absolute: bool = False,
    maxdim: Optional[float] = None,
) -> np.ndarray:
    """A new (N, 3) array: the vertices of ``mask`` moved by uniform noise (spec §5).

    Each masked vertex moves by a vector with independent components drawn
    uniformly in ``[-a, a]``; ``a = amplitude * D`` (``D`` the bounding box's
    largest side, or ``maxdim`` when given), or ``a = amplitude`` in model
    units when ``absolute``. ``mask`` is an (N,) bool array (None: every
    vertex). The generator is ``numpy.random.default_rng(seed)``, so the same
    seed gives the same noise. A displacement is drawn for every vertex and
    applied to the masked ones only: vertex ``i`` moves by the same vector
    whichever cluster is noised, so the rough and smooth variants differ in
    where the noise is, not in its draw.
    """
    v = np.array(vertices, dtype=np.float64, copy=True)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (N, 3), got {v.shape}")
    if mask is None:
        mask = np.ones(len(v), dtype=bool)
    mask = np.asarray(mask)
    if mask.dtype != bool or mask.shape != (len(v),):
        raise ValueError(f"mask must be a bool array of shape ({len(v)},), got {mask.dtype} {mask.shape}")
    amp = float(amplitude)
    if not (np.isfinite(amp) and amp >= 0):
        raise ValueError(f"amplitude must be finite and >= 0, got {amplitude}")
    check_finite_vertices(v, ": the noise needs a finite box")
    if maxdim is not None and not (np.isfinite(float(maxdim)) and float(maxdim) >= 0):
        raise ValueError(
            f"maxdim = {maxdim!r} is not a finite length >= 0: it stands for the bounding box's "
            f"largest side (the noise is amplitude x maxdim)"
        )
    a = amp if absolute else amp * (bbox_maxdim(v) if maxdim is None else float(maxdim))
    if not np.isfinite(a):
        raise MeshError(f"the noise amplitude {amp:g} x maxdim {maxdim} is not a finite length")
    noise = np.random.default_rng(seed).uniform(-a, a, size=v.shape)
    v[mask] += noise[mask]
    return v


def equal_count_masks(
    rough, valid=None, seed: Optional[int] = 0, count: Optional[int] = None
) -> Tuple[np.ndarray, np.ndarray]:
    """``(rough_pick, smooth_pick)``: the same number of vertices drawn from each cluster.

    The fair comparison of spec §5: the clusters differ in size, and noise
    on fewer vertices lowers every distortion measure by itself. ``count``
    vertices (default: the size of the smaller cluster) are drawn at random,
    without replacement, from the rough cluster and from the smooth one
    (the valid vertices that are not rough). Seeded, so reproducible.
    """
    rough = np.asarray(rough, dtype=bool)
    valid = np.ones(rough.shape, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    if valid.shape != rough.shape:
        raise ValueError(f"valid has shape {valid.shape}, rough {rough.shape}")
    rough_idx = np.flatnonzero(rough & valid)
    smooth_idx = np.flatnonzero(~rough & valid)
    k = min(len(rough_idx), len(smooth_idx)) if count is None else int(count)
    if k < 0 or k > min(len(rough_idx), len(smooth_idx)):
        raise ValueError(f"count {k} exceeds a cluster: {len(rough_idx)} rough, {len(smooth_idx)} smooth")
    rng = np.random.default_rng(seed)
    out = []
    for idx in (rough_idx, smooth_idx):
        pick = np.zeros(rough.shape, dtype=bool)
        pick[rng.choice(idx, size=k, replace=False)] = True
        out.append(pick)
    return out[0], out[1]
