"""The computation's frame: the positions scaled by a power of two and centred, exactly.

The measure runs where the mesh's box has a side of order 1 and its centre
near 0 (spec, Notation: R is invariant under translation and scale), and so
does MSDM2. The scaling by a power of two is exact, so a mesh already in
range is computed as given and any other gives the same bits as its copy
moved into range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import MeshError, bounds, referenced_vertices

# Far from a box of side ~1 centred near 0, squared lengths and cross products overflow (x 1e155) or go
# subnormal (x 1e-160), and survey coordinates (+5e6) waste the float's
# mantissa on the offset. Meshes in this range are computed as given.
FRAME_EXPONENTS = 20
FRAME_OFFSET = 16.0


@dataclass(frozen=True)
class Frame:
    """Caller's positions = ``ldexp(local, exponent) + centre``; the scaling is exact."""

    centre: np.ndarray
    exponent: int

    def length(self, value):
        return float(np.ldexp(value, self.exponent))


def normalise(v, f):
    """The positions in the computation's frame and the frame, or ``(v, None)`` if ``v`` is in range."""
    used = referenced_vertices(len(v), f)
    lo, hi = bounds(v if used.all() else v[used])
    # Halves first: hi - lo itself overflows for a box near the float's limit.
    half = (hi / 2 - lo / 2).max()
    if not half > 0:
        return v, None  # the main check says the mesh is flat to a point
    centre = lo / 2 + hi / 2
    exponent = int(np.frexp(half)[1]) + 1
    if abs(exponent) <= FRAME_EXPONENTS and np.abs(centre).max() <= FRAME_OFFSET * 2 * half:
        return v, None
    local = np.ldexp(v - centre, -exponent)
    if not np.isfinite(local).all():
        raise MeshError("a vertex lies so far from the mesh that its distance overflows float64")
    return local, Frame(centre, exponent)
