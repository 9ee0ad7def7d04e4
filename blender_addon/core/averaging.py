"""The average curvature over the windows at twice the scale (paper §5, spec §4.3)."""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from .mesh import MeshTopology
from .native import VALUES
from .window_sums import window_rows


def average_curvature(
    topology: MeshTopology,
    positions,
    curvature,
    radius: float,
    progress: Optional[Callable[[float], None]] = None,
    backend: str = "auto",
    threads: Optional[int] = None,
    zordered: bool = False,
):
    """``AC(v)``: the mean of ``C`` over all members of ``W(v, radius)`` (spec §4.3).

    The members are the window vertices and the edge points, where ``C`` is
    interpolated along the edge (eq. 2). ``backend`` and ``threads`` are
    those of :func:`~.window_sums.window_rows`.
    """
    values = np.asarray(curvature, dtype=np.float64)
    if values.shape != (topology.n_vertices,):
        raise ValueError(f"curvature must have shape ({topology.n_vertices},), got {values.shape}")
    rows = window_rows(
        VALUES,
        topology,
        positions,
        radius,
        values,
        backend=backend,
        threads=threads,
        progress=progress,
        zordered=zordered,
    )
    return rows[:, 0] / rows[:, 1]
