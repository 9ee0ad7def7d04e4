"""MSDM2's scales and local statistics (spec §6): the curvature at the three
scales, the Gaussian-weighted moments of the two curvatures over each
vertex's neighbourhood, the local scores they give, and their Minkowski
pooling into one number.

The moments are sums of deviations from the centre vertex's own values
over either the local windows of spec §1 (through the roughness's kernel,
:mod:`.window_sums`) or Euclidean balls; :mod:`.msdm2` chooses and calls.
"""

from __future__ import annotations

import numpy as np

from .curvature import edge_tensors, normal_cycle_curvature
from .distance import radius_chunks
from .native import MOMENTS
from .window_sums import window_rows

#: Curvature radii of the three MSDM2 scales, as fractions of D (spec §6).
MSDM2_RADII = (0.002, 0.003, 0.004)
#: Window radius over curvature radius.
MSDM2_WINDOW = 5.0


def scale_curvatures(mesh, d, curvature_fn, backend, threads):
    """``C`` of ``mesh`` at the three scales (3, N), the radii scaled by ``d``; ``curvature_fn(v, f, radius, maxdim=d)``
    replaces the normal cycle where given."""
    if curvature_fn is not None:
        return np.stack(
            [np.asarray(curvature_fn(mesh.v, mesh.f, r * d, maxdim=d), dtype=np.float64) for r in MSDM2_RADII]
        )
    # The edge tensors do not depend on the radius: one computation for the three scales.
    edge_t = edge_tensors(mesh.topology, mesh.v, backend=backend, threads=threads)
    return np.stack(
        [
            normal_cycle_curvature(mesh.topology, mesh.v, r * d, d, backend=backend, threads=threads, edge_t=edge_t)
            for r in MSDM2_RADII
        ]
    )


def _sorted_moments(n, loc, w, dx, dy):
    """The moments of :func:`.window_sums.moments` where ``loc`` is sorted and holds every source (one reduceat)."""
    terms = np.empty((6, len(w)))
    terms[0] = w
    np.multiply(w, dx, out=terms[1])
    np.multiply(w, dy, out=terms[2])
    np.multiply(terms[1], dx, out=terms[3])
    np.multiply(terms[2], dy, out=terms[4])
    np.multiply(terms[1], dy, out=terms[5])
    starts = np.flatnonzero(np.r_[True, loc[1:] != loc[:-1]])
    return np.add.reduceat(terms, starts, axis=1)


def ball_moments(points, x_curv, y_curv, windows):
    """Sums over the sampled vertices within ``h`` of each vertex (Euclidean ball)."""
    n = len(points)
    sums = np.zeros((len(windows), 6, n))
    for sources, i_local, j, d2 in radius_chunks(points, max(windows)):
        for s, h in enumerate(windows):
            m = d2 <= h * h
            loc = i_local[m]  # still sorted, and each source has itself
            jm = j[m]
            w = np.exp(d2[m] * (-2.0 / (h * h)))
            dx = x_curv[s, jm]
            dx -= x_curv[s, sources][loc]
            dy = y_curv[s, jm]
            dy -= y_curv[s, sources][loc]
            sums[s][:, sources] = _sorted_moments(len(sources), loc, w, dx, dy)
    return sums


def window_moments(topology, points, x_curv, y_curv, windows, backend, threads):
    """Sums over the members of the local windows ``W(x, h)`` of spec §1.

    The members are the window vertices (the connected part of the ball)
    and the edge points where the mesh edges leave the sphere, with both
    curvatures interpolated there as in the paper's eq. (2). Edge points lie
    on the sphere, at distance ``h``.
    """
    sums = np.zeros((len(windows), 6, len(points)))
    for s, h in enumerate(windows):
        curv = np.stack([x_curv[s], y_curv[s]], axis=1)
        sums[s] = window_rows(MOMENTS, topology, points, h, curv, backend=backend, threads=threads).T
    return sums


def local_scores(sums, x_curv, y_curv):
    """Local MSDM2 of each vertex from its weighted sums, mean over the scales (spec §6).

    ``L = |mu_X - mu_Y| / (max(mu_X, mu_Y) + 1)``,
    ``C = |s_X - s_Y| / (max(s_X, s_Y) + 1)``,
    ``S = |s_X s_Y - s_XY| / (s_X s_Y + 1)``, local = ``(L + C + 0.5 S) / 2.5``.

    The sums are of deviations from the centre vertex's own values: that
    keeps the one-pass variance accurate, and X == Y gives bit-identical
    sigma_X, sigma_Y and sigma_XY, hence 0.
    """
    wsum, sx_, sy_, sxx, syy, sxy = (sums[:, k] for k in range(6))
    mx = sx_ / wsum
    my = sy_ / wsum
    sig_x = np.sqrt(np.maximum(sxx / wsum - mx * mx, 0.0))
    sig_y = np.sqrt(np.maximum(syy / wsum - my * my, 0.0))
    cov = sxy / wsum - mx * my
    mu_x = mx + x_curv
    mu_y = my + y_curv
    lum = np.abs(mu_x - mu_y) / (np.maximum(mu_x, mu_y) + 1.0)
    con = np.abs(sig_x - sig_y) / (np.maximum(sig_x, sig_y) + 1.0)
    struct = np.abs(sig_x * sig_y - cov) / (sig_x * sig_y + 1.0)
    return ((lum + con + 0.5 * struct) / 2.5).mean(axis=0)


def pool(local):
    """Minkowski pooling of spec §6: ``(mean local^3)^(1/3)``."""
    return float(np.cbrt(np.mean(local**3))) if len(local) else 0.0
