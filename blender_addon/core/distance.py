"""Distances between triangle meshes: closest points, Hausdorff mean, radius pairs (spec §6).

Everything is vectorised numpy, processed in chunks so that memory stays
bounded:

- :func:`closest_points` finds the closest point on a mesh of each query
  point with a bounding-volume hierarchy (:class:`~.bvh.TriangleBVH`).
- :func:`radius_pairs` finds every pair of points closer than a radius with
  a grid hash: columns of side r/2 on two axes, sorted on the third.
- :func:`hausdorff_mean` / :func:`surface_distance` measure the mean and
  maximum point-to-surface distances both ways.
- MSDM2, Lavoué's multiscale metric, is in :mod:`.msdm2`.

The metrics work for meshes of different connectivity: every comparison is
point to surface, never vertex to vertex.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Optional, Tuple

import numpy as np

from .bvh import ClosestPoints, TriangleBVH, closest_point_on_triangles
from .mesh import bounds, validate_mesh
from .mesh import maxdim as bbox_maxdim
from .mesh import referenced_vertices as referenced

__all__ = [
    "ClosestPoints",
    "SurfaceDistance",
    "TriangleBVH",
    "closest_points",
    "closest_point_on_triangles",
    "hausdorff_mean",
    "radius_pairs",
    "surface_distance",
]

# Work arrays are sized by these many (point, point) candidates; ~2M keeps
# every temporary under a few tens of MB.
_CANDIDATE_BUDGET = 1 << 21


def _dot(x, y):
    return np.einsum("ij,ij->i", x, y)


def closest_points(vertices, faces, points) -> ClosestPoints:
    """Closest point on the triangle mesh ``(vertices, faces)`` of each query point."""
    return TriangleBVH(vertices, faces).closest(points)


# ---------------------------------------------------------------------------
# Fixed-radius neighbours
# ---------------------------------------------------------------------------


def radius_pairs(
    points, radius: float, budget: int = _CANDIDATE_BUDGET
) -> Iterator[Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Every ordered pair ``(i, j)`` with ``|p_i - p_j| <= radius``, ``i == j`` included.

    Yields chunks ``(i, j, d2)``; each source ``i`` appears in exactly one
    chunk, with all its neighbours. See :func:`radius_chunks` for the grid.
    """
    for sources, i_local, j, d2 in radius_chunks(points, radius, budget):
        yield sources[i_local], j, d2


# Columns of side r/2 within reach of a point: offsets -2..2 on both axes.
_COLUMN_OFFSETS = np.array([(i, j) for i in range(-2, 3) for j in range(-2, 3)], dtype=np.int64)


def radius_chunks(points, radius, budget=_CANDIDATE_BUDGET):
    """:func:`radius_pairs` by chunks of sources: ``(sources, i_local, j, d2)``.

    A grid hash on two axes and a sorted third (:class:`_ColumnGrid`): the
    neighbours of ``p`` in a column at horizontal distance ``d_h`` lie in the
    height range ``|z - z_p| <= sqrt(r^2 - d_h^2)``, one contiguous run of the
    sorted points found by binary search. The candidates hug the ball, so
    few are rejected by the exact test ``|p_i - p_j|^2 <= r^2``. ``sources``
    are the chunk's source indices and ``i_local`` indexes into them, so
    that per-source sums need a bincount of the chunk's size only.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    n = len(pts)
    if n == 0:
        return
    r = float(radius)
    if not (r > 0 and np.isfinite(r)):
        raise ValueError(f"radius must be positive and finite, got {radius}")
    grid = _ColumnGrid(pts, r)
    r2 = r * r
    n_off = len(_COLUMN_OFFSETS)
    src_step = max(1, budget // 512)
    for s0 in range(0, n, src_step):
        s1 = min(n, s0 + src_step)
        first, cnt = grid.runs(s0, s1)
        per_source = cnt.reshape(s1 - s0, n_off).sum(axis=1)
        cum = np.cumsum(per_source)
        a = 0
        while a < s1 - s0:
            prev = cum[a - 1] if a else 0
            b = max(int(np.searchsorted(cum, prev + budget, side="right")), a + 1)
            c = cnt[a * n_off : b * n_off]
            seg = np.cumsum(c) - c
            total = int(cum[b - 1] - prev)
            # Runs of the sorted points: the gathers read memory almost in order.
            js = np.repeat(first[a * n_off : b * n_off] - seg, c) + np.arange(total)
            i_local = np.repeat(np.arange(b - a), per_source[a:b])
            diff = np.repeat(grid.spts[s0 + a : s0 + b], per_source[a:b], axis=0)
            diff -= grid.spts[js]
            d2 = _dot(diff, diff)
            keep = d2 <= r2
            yield grid.order[s0 + a : s0 + b], i_local[keep], grid.order[js[keep]], d2[keep]
            a = b


class _ColumnGrid:
    """Points bucketed in vertical columns of side ``r/2`` and sorted by (column, height).

    ``order`` is the sorted order of the points, ``spts`` the points in it;
    the columns are on the two shortest axes of the box, the height is the
    longest (fewer, fuller columns).
    """

    def __init__(self, pts, r):
        lo, hi = bounds(pts)
        z_axis = int(np.argmax(hi - lo))
        xy_axes = [k for k in range(3) if k != z_axis]
        self.side = side = 0.5 * r
        xy = pts[:, xy_axes] - lo[xy_axes]
        z = pts[:, z_axis] - lo[z_axis]
        col = np.floor(xy / side).astype(np.int64) + 2  # two empty columns each side
        ny = int(col[:, 1].max()) + 3
        ckey = col[:, 0] * ny + col[:, 1]
        self.order = order = np.lexsort((z, ckey))
        ukey, ucount = np.unique(ckey[order], return_counts=True)
        self.rank = rank = np.repeat(np.arange(len(ukey)), ucount)  # column rank of each sorted point
        # One sorted key for (column, height); columns are spaced by more than
        # the widest height range, so a run never spills into the next column.
        self.span = span = float(z.max()) + 2.0 * r + 1.0
        self.skey = rank * span + z[order]
        self.sxy, self.sz, self.spts = xy[order], z[order], pts[order]
        off = _COLUMN_OFFSETS[:, 0] * ny + _COLUMN_OFFSETS[:, 1]
        nkey = ukey[:, None] + off[None, :]
        pos = np.minimum(np.searchsorted(ukey, nkey), len(ukey) - 1)
        self.nrank = np.where(ukey[pos] == nkey, pos, -1)  # (columns, 25): the neighbour columns' ranks
        self.ucol = np.stack([ukey // ny, ukey % ny], axis=1)
        self.r2 = r * r
        # Height ranges are widened by a relative 1e-9 and a few ulps of the key,
        # so rounding can only add candidates, which the exact test removes.
        self.slack = 1e-9 * r + 8.0 * np.finfo(float).eps * (len(ukey) * span)

    def runs(self, s0, s1):
        """For the sorted points ``s0:s1`` and each of their 25 neighbour columns, the run of candidates.

        Returns ``(first, count)``, flat (point-major): the run starts at
        sorted position ``first`` and holds ``count`` points (0 where the
        column is empty or out of reach).
        """
        cr = self.rank[s0:s1]
        nb = self.nrank[cr]  # (S, 25)
        ccol = (self.ucol[cr][:, None, :] + _COLUMN_OFFSETS[None, :, :] - 2).astype(np.float64) * self.side
        # Horizontal distance from each point to each neighbour column.
        pxy = self.sxy[s0:s1, None, :]
        gap = np.maximum(np.maximum(ccol - pxy, pxy - (ccol + self.side)), 0.0)
        h2 = self.r2 - np.einsum("sok,sok->so", gap, gap)
        ok = (nb >= 0) & (h2 >= 0)
        hz = np.sqrt(np.maximum(h2, 0.0)) + self.slack
        base = nb * self.span + self.sz[s0:s1, None]
        first = np.searchsorted(self.skey, np.where(ok, base - hz, 0.0), side="left")
        last = np.searchsorted(self.skey, np.where(ok, base + hz, 0.0), side="right")
        return first.ravel(), np.where(ok, last - first, 0).ravel()


# ---------------------------------------------------------------------------
# Hausdorff mean distance
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SurfaceDistance:
    """Point-to-surface distances between two meshes, both ways (spec §6).

    ``d12`` (N1,): distance of each vertex of mesh 1 to surface 2, NaN for
    vertices referenced by no triangle; ``d21`` likewise. Means and maxima
    are over the referenced vertices. ``mean`` / ``max`` are the larger of
    the two directions, in model units; ``maxdim`` is ``D`` of mesh 1, and
    ``mean_relative`` / ``max_relative`` are ``mean / D`` and ``max / D``.
    """

    d12: np.ndarray
    d21: np.ndarray
    mean_12: float
    mean_21: float
    max_12: float
    max_21: float
    maxdim: float

    @property
    def mean(self) -> float:
        return max(self.mean_12, self.mean_21)

    @property
    def max(self) -> float:
        return max(self.max_12, self.max_21)

    @property
    def mean_relative(self) -> float:
        return self.mean / self.maxdim if self.maxdim > 0 else float("nan")

    @property
    def max_relative(self) -> float:
        return self.max / self.maxdim if self.maxdim > 0 else float("nan")


def _one_way(v_from, f_from, bvh_to, backend="numpy", threads=None):
    used = referenced(len(v_from), f_from)
    d = np.full(len(v_from), np.nan)
    d[used] = bvh_to.closest(v_from[used], backend=backend, threads=threads).distance
    return d, float(d[used].mean()), float(d[used].max())


def surface_distance(v1, f1, v2, f2, *, backend: str = "numpy", threads: Optional[int] = None) -> SurfaceDistance:
    """Mean and maximum vertex-to-surface distance both ways (spec §6, Hausdorff mean).

    ``mean_12 = mean over the vertices x of mesh 1 of min over y in surface 2 of |x - y|``
    (point to triangle, not point to vertex), and the same from 2 to 1.
    ``backend="native"`` searches the closest points in C (:meth:`TriangleBVH.closest`).
    """
    v1, f1 = validate_mesh(v1, f1)
    v2, f2 = validate_mesh(v2, f2)
    d12, m12, x12 = _one_way(v1, f1, TriangleBVH(v2, f2), backend, threads)
    d21, m21, x21 = _one_way(v2, f2, TriangleBVH(v1, f1), backend, threads)
    return SurfaceDistance(d12, d21, m12, m21, x12, x21, bbox_maxdim(v1, referenced(len(v1), f1)))


def hausdorff_mean(v1, f1, v2, f2) -> float:
    """Symmetric Hausdorff mean distance in model units: the larger of the two mean distances.

    See :func:`surface_distance` for both directions, the maximum and the
    values relative to ``D``.
    """
    return surface_distance(v1, f1, v2, f2).mean
