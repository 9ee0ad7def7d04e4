"""MSDM2, Lavoué's multiscale mesh distortion metric (SGP 2011), as spec §6 fixes it.

At three scales, the curvature of both meshes, matched point to surface,
compared through Gaussian-weighted statistics over local windows. The
window sums go through the same kernel as the roughness
(:mod:`.window_sums`); each mesh's topology is built once and serves all
the scales.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .curvature import edge_tensors, normal_cycle_curvature
from .distance import TriangleBVH, radius_chunks, referenced
from .mesh import MeshTopology, validate_mesh
from .mesh import maxdim as bbox_maxdim
from .native import MOMENTS
from .window_sums import release_scratches, resolve_backend, window_rows

__all__ = ["MSDM2Result", "MSDM2_RADII", "NEIGHBOURHOODS", "msdm2", "msdm2_directed"]

#: Curvature radii of the three MSDM2 scales, as fractions of D (spec §6).
MSDM2_RADII = (0.002, 0.003, 0.004)
#: Window radius over curvature radius.
MSDM2_WINDOW = 5.0
#: Neighbourhoods the MSDM2 statistics can be taken over (see :func:`msdm2`).
NEIGHBOURHOODS = ("window", "ball")


@dataclass(frozen=True)
class MSDM2Result:
    """MSDM2 both ways (spec §6).

    ``value`` is the symmetric global score, the mean of ``dist_to_ref``
    (each distorted vertex matched to the reference surface) and
    ``ref_to_dist``. ``local_dist`` (N_dist,) and ``local_ref`` (N_ref,) are
    the per-vertex local scores (mean over the scales) of the two
    directions; vertices referenced by no triangle take no part and get 0.
    ``maxdim`` is the ``D`` every radius was scaled by.
    """

    value: float
    dist_to_ref: float
    ref_to_dist: float
    local_dist: np.ndarray
    local_ref: np.ndarray
    maxdim: float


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


def _ball_moments(points, x_curv, y_curv, windows):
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


def _window_moments(topology, points, x_curv, y_curv, windows, backend, threads):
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


def _local_scores(sums, x_curv, y_curv):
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


def _pool(local):
    """Minkowski pooling of spec §6: ``(mean local^3)^(1/3)``."""
    return float(np.cbrt(np.mean(local**3))) if len(local) else 0.0


class _Mesh:
    """One side of the comparison: its arrays, its topology (built once) and its BVH."""

    def __init__(self, v, f, backend="numpy"):
        self.v, self.f = v, f
        self.topology = MeshTopology.build(len(v), f, backend=backend)
        self.used = self.topology.referenced
        self._bvh = None

    @property
    def bvh(self):
        if self._bvh is None:
            self._bvh = TriangleBVH(self.v, self.f)
        return self._bvh


def _scale_curvatures(mesh, d, curvature_fn, backend, threads):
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


def _directed(samp, samp_curv, tgt, tgt_curv, d, neighbourhood, backend, threads):
    """One direction: every vertex of the sampled mesh against the target surface."""
    used = samp.used
    y = np.zeros_like(samp_curv)
    # Barycentric interpolation of the target's curvature, every scale at once.
    y[:, used] = (
        tgt.bvh.closest(samp.v[used], backend=backend, threads=threads).interpolate(tgt.bvh.faces, tgt_curv.T).T
    )
    windows = [MSDM2_WINDOW * r * d for r in MSDM2_RADII]
    if neighbourhood == "window":
        sums = _window_moments(samp.topology, samp.v, samp_curv, y, windows, backend, threads)[:, :, used]
    else:
        sums = _ball_moments(samp.v[used], samp_curv[:, used], y[:, used], windows)
    local = np.zeros(len(samp.v))
    local[used] = _local_scores(sums, samp_curv[:, used], y[:, used])
    return _pool(local[used]), local


def _resolve_maxdim(dist_v, dist_f, maxdim):
    d = bbox_maxdim(dist_v, referenced(len(dist_v), dist_f)) if maxdim is None else float(maxdim)
    if not (np.isfinite(d) and d > 0):
        raise ValueError(f"maxdim must be positive and finite, got {d}")
    return d


def _in_frame(ref_v, dist_v, dist_f, maxdim):
    """Both meshes in the frame of the distorted one (see :func:`.roughness._normalise`), and ``maxdim`` in it.

    MSDM2 does not change under a common translation and scale, but far from
    a box of side ~1 its squared lengths overflow or go subnormal (x 1e155
    gave 0.0, x 1e-160 a LinAlgError): it is computed in the frame instead.
    """
    from .roughness import _normalise  # roughness imports the stages, so not at the top

    local, frame = _normalise(dist_v, dist_f)
    if frame is None:
        return ref_v, dist_v, maxdim
    ref_local = np.ldexp(ref_v - frame.centre, -frame.exponent)
    if not np.isfinite(ref_local).all():
        raise ValueError("the reference mesh lies so far from the distorted one that their distance overflows")
    if maxdim is not None:
        maxdim = float(np.ldexp(float(maxdim), -frame.exponent))
    return ref_local, local, maxdim


def _check_neighbourhood(neighbourhood):
    if neighbourhood not in NEIGHBOURHOODS:
        raise ValueError(f"neighbourhood must be one of {NEIGHBOURHOODS}, got {neighbourhood!r}")


def msdm2_directed(
    ref_v,
    ref_f,
    dist_v,
    dist_f,
    *,
    maxdim: Optional[float] = None,
    neighbourhood: str = "window",
    curvature_fn: Optional[Callable] = None,
    backend: str = "auto",
    threads: Optional[int] = None,
):
    """MSDM2 of one direction: each vertex of the distorted mesh matched to the reference.

    Returns ``(global, local)``, the global score and the (N_dist,) local
    map; see :func:`msdm2` for the definition and the parameters.
    """
    _check_neighbourhood(neighbourhood)
    ref_v, ref_f = validate_mesh(ref_v, ref_f)
    dist_v, dist_f = validate_mesh(dist_v, dist_f)
    _resolve_maxdim(dist_v, dist_f, maxdim)  # the caller's value checked in the caller's units
    ref_v, dist_v, maxdim = _in_frame(ref_v, dist_v, dist_f, maxdim)
    d = _resolve_maxdim(dist_v, dist_f, maxdim)
    backend = resolve_backend(backend)
    ref, dist = _Mesh(ref_v, ref_f, backend), _Mesh(dist_v, dist_f, backend)
    return _directed(
        dist,
        _scale_curvatures(dist, d, curvature_fn, backend, threads),
        ref,
        _scale_curvatures(ref, d, curvature_fn, backend, threads),
        d,
        neighbourhood,
        backend,
        threads,
    )


def msdm2(
    ref_v,
    ref_f,
    dist_v,
    dist_f,
    return_local: bool = False,
    *,
    maxdim: Optional[float] = None,
    neighbourhood: str = "window",
    curvature_fn: Optional[Callable] = None,
    backend: str = "auto",
    threads: Optional[int] = None,
):
    """Symmetric MSDM2 (Lavoué, SGP 2011) as spec §6 fixes it; 0 for identical meshes.

    At each scale ``i = 0, 1, 2``: the curvature ``C`` of spec §2 with
    radius ``rho_i = (0.002 + 0.001 i) D`` on both meshes; every vertex
    ``x`` of one mesh is matched to its closest point on the other surface,
    where the curvature is interpolated barycentrically; around ``x``, within
    ``h_i = 5 rho_i``, weights ``exp(-d^2 / (2 sigma^2))``, ``sigma = h_i / 2``,
    give the means, deviations and covariance of the two curvatures, and

        L = |mu_X - mu_Y| / (max(mu_X, mu_Y) + 1)
        C = |s_X - s_Y| / (max(s_X, s_Y) + 1)
        S = |s_X s_Y - s_XY| / (s_X s_Y + 1)
        local_i = (L + C + 0.5 S) / 2.5

    The local score is the mean of ``local_i`` over the scales, the global
    score of a direction ``(mean local^3)^(1/3)``, and the result the mean of
    the two directions.

    ``neighbourhood`` says what "within h" holds:

    - ``"window"`` (default): the local window ``W(x, h)`` of spec §1, the
      connected vertices of the ball and the edge points on its sphere with
      interpolated curvatures, as in Lavoué's MSDM2 and MEPP2. Where edges
      are about as long as ``h`` (Bimba: 0.018 D against h = 0.010 D to
      0.020 D) most vertices have no other vertex in the ball, and the
      edge points are what carries the deviations and covariance.
    - ``"ball"``: spec §6 read literally, the vertices within Euclidean
      distance ``h`` (a grid hash). It reads about 15% lower than MEPP2 on
      Bimba, because of the above.

    ``D`` is ``maxdim`` of the *distorted* mesh (``dist_v``), as MEPP2 takes
    it, and the same ``D`` serves both directions and both meshes, so that
    the curvatures are computed once per mesh and scale. Pass ``maxdim`` to
    fix it (e.g. for exact invariance under a general rotation, which
    changes the bounding box). Vertices referenced by no triangle take no
    part. ``curvature_fn(v, f, radius, maxdim=)`` replaces the spec §2
    curvature (default :func:`.curvature.normal_cycle_curvature` on each
    mesh's topology). ``backend`` and ``threads`` are those of
    :func:`~.roughness.compute_roughness`. Meshes far from a box of side
    about 1 at the origin are computed in a translated and rescaled frame
    (exact powers of two), as :func:`~.roughness.compute_roughness` does;
    ``curvature_fn`` then receives the positions and radii of that frame.

    Returns the global score, or with ``return_local`` an
    :class:`MSDM2Result` holding both directions and their local maps.
    """
    _check_neighbourhood(neighbourhood)
    ref_v, ref_f = validate_mesh(ref_v, ref_f)
    dist_v, dist_f = validate_mesh(dist_v, dist_f)
    _resolve_maxdim(dist_v, dist_f, maxdim)  # the caller's value checked in the caller's units
    ref_v, dist_v, maxdim = _in_frame(ref_v, dist_v, dist_f, maxdim)
    d = _resolve_maxdim(dist_v, dist_f, maxdim)
    backend = resolve_backend(backend)
    ref, dist = _Mesh(ref_v, ref_f, backend), _Mesh(dist_v, dist_f, backend)
    c_ref = _scale_curvatures(ref, d, curvature_fn, backend, threads)
    c_dist = _scale_curvatures(dist, d, curvature_fn, backend, threads)
    try:
        g_dr, l_dr = _directed(dist, c_dist, ref, c_ref, d, neighbourhood, backend, threads)
        g_rd, l_rd = _directed(ref, c_ref, dist, c_dist, d, neighbourhood, backend, threads)
    finally:
        release_scratches()
    value = 0.5 * (g_dr + g_rd)
    if not return_local:
        return value
    return MSDM2Result(value, g_dr, g_rd, l_dr, l_rd, d)
