"""Adaptive smoothing driven by the scale epsilon (paper §4, spec §3).

Taubin's two-step filter, with the umbrella operator taken over the edge
points of the window ``W(v, epsilon)`` instead of the one-ring:

    s(v) = 1/n * sum_i (e_i - p_v)
    v_m  = p_v + lambda * s(p_v)       lambda =  0.6307
    v'   = v_m + mu * s(v_m)           mu     = -0.6732

Because the edge points lie on the sphere of radius epsilon whatever the
tessellation, the filter depends on the scale and not on the connectivity.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from . import native
from .mesh import MeshTopology
from .native import UMBRELLA
from .window_sums import resolve_backend, resolve_threads, window_rows

TAUBIN_LAMBDA = 0.6307
TAUBIN_MU = -0.6732


def edge_point_umbrella(
    topology: MeshTopology,
    positions,
    epsilon: float,
    progress: Optional[Callable[[float], None]] = None,
    backend: str = "auto",
    threads: Optional[int] = None,
    zordered: bool = False,
):
    """``s(v)``: the mean of ``e_i - p_v`` over the edge points of ``W(v, epsilon)``.

    A vertex whose window has no edge point (a small component wholly
    inside the ball) gets ``s = 0`` and so does not move.
    """
    rows = window_rows(
        UMBRELLA, topology, positions, epsilon, backend=backend, threads=threads, progress=progress, zordered=zordered
    )
    count = rows[:, 3]
    # Where there is no edge point the sums are 0, and 0 / 1 keeps them 0: the
    # same quotients as a masked divide, without its slow masked loop; column
    # by column, since numpy's broadcast of (N, 3) by (N, 1) runs loops of 3.
    count = np.where(count > 0, count, 1.0)
    mean = np.empty((len(rows), 3))
    for c in range(3):
        np.divide(rows[:, c], count, out=mean[:, c])
    return mean


def adaptive_smoothing(
    topology: MeshTopology,
    positions,
    epsilon: float,
    iterations: int = 5,
    lam: float = TAUBIN_LAMBDA,
    mu: float = TAUBIN_MU,
    progress: Optional[Callable[[float], None]] = None,
    backend: str = "auto",
    threads: Optional[int] = None,
    zordered: bool = False,
):
    """Smoothed copy of ``positions`` after ``iterations`` Taubin steps at scale ``epsilon``.

    Each half-step moves all vertices at once (Jacobi), and the windows of
    the second half-step are taken on the ``v_m`` positions. ``backend`` and
    ``threads`` are those of :func:`~.window_sums.window_rows`.
    """
    p = np.array(positions, dtype=np.float64, copy=True)
    steps = 2 * int(iterations)
    backend = resolve_backend(backend)  # one warning for all the half-steps
    for k in range(steps):
        factor = lam if k % 2 == 0 else mu
        sub = None
        if progress is not None:
            sub = lambda f, k=k: progress((k + f) / steps)  # noqa: E731
        if backend == "native":
            # The same divisions, products and sums in C, on the threads.
            rows = window_rows(
                UMBRELLA, topology, p, epsilon, backend=backend, threads=threads, progress=sub, zordered=zordered
            )
            native.umbrella_step(rows, factor, p, resolve_threads(threads))
            continue
        step = edge_point_umbrella(topology, p, epsilon, sub, backend, threads, zordered)
        p += np.multiply(step, factor, out=step)
    return p


def laplacian_smoothing(topology: MeshTopology, positions, iterations: int = 15, lam: float = 0.5):
    """Plain umbrella-operator Laplacian smoothing over the one-ring.

    Not part of the roughness: it is the connectivity-driven baseline of the
    paper's Figure 5, whose result depends on the mesh resolution.
    """
    p = np.array(positions, dtype=np.float64, copy=True)
    deg = topology.degree.astype(np.float64)
    src = np.repeat(np.arange(topology.n_vertices), topology.degree)
    has = deg > 0
    for _ in range(int(iterations)):
        mean = np.zeros_like(p)
        for c in range(3):
            mean[:, c] = np.bincount(src, weights=p[topology.indices, c], minlength=len(p))
        mean[has] /= deg[has, None]
        p[has] += lam * (mean[has] - p[has])
    return p
