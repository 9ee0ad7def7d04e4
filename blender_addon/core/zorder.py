"""Z-order (Morton) codes: points that are close in space get close codes.

Sorting by them makes chunks of sources spatially compact (the window
search) and orders the triangles of the closest-point tree (distance).
"""

import numpy as np

from .mesh import bounds


def _spread_bits(x):
    """Insert two zero bits between the low 21 bits of ``x`` (Morton encoding)."""
    x = x.astype(np.uint64) & np.uint64(0x1FFFFF)
    for shift, mask in (
        (32, 0x1F00000000FFFF),
        (16, 0x1F0000FF0000FF),
        (8, 0x100F00F00F00F00F),
        (4, 0x10C30C30C30C30C3),
        (2, 0x1249249249249249),
    ):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


class ZOrder:
    """Morton (Z-order) codes on a 2^21 grid over the bounding cube of some points."""

    def __init__(self, points):
        self.lo, hi = bounds(points)
        span = float((hi - self.lo).max())
        self.scale = (2**21 - 1) / span if span > 0 else 0.0

    def codes(self, points):
        q = np.clip(np.floor((points - self.lo) * self.scale), 0, 2**21 - 1).astype(np.int64)
        one, two = np.uint64(1), np.uint64(2)
        return _spread_bits(q[:, 0]) | (_spread_bits(q[:, 1]) << one) | (_spread_bits(q[:, 2]) << two)


def morton_order(points, backend: str = "numpy", threads: int = 1):
    """Indices that sort ``points`` (N, 3) along the Z-order curve.

    ``backend`` "native" or "auto" computes the same permutation in C where
    the kernel loads (a radix sort: numpy's stable argsort of the codes was
    most of the serial time before a computation's first window search).
    """
    z = ZOrder(points)
    # Float64 points only: numpy computes the codes of others in their own
    # precision. A finite corner and a positive finite scale also say that
    # every point is finite (the kernel refuses others; numpy sorts them).
    finite = np.isfinite(z.lo).all() and np.isfinite(z.scale) and z.scale > 0
    if backend != "numpy" and np.asarray(points).dtype == np.float64 and finite:
        from . import native  # the kernel imports this module

        if native.available()[0]:
            return native.morton_order(points, z.lo, z.scale, threads)
    return np.argsort(z.codes(points), kind="stable")


def renumbered_faces(order, faces):
    """``faces`` in the numbering where vertex ``order[i]`` becomes ``i`` (``order`` a permutation)."""
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    return inverse[faces]
