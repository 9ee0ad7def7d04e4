"""Per-source sums over the local windows, on either backend (spec §1).

Every stage of the roughness reduces each source's window to a few numbers,
and nothing else; this module computes those rows:

- ``UMBRELLA`` (smoothing, §3): the sum of the edge-point vectors
  ``e - p_v`` at radius ``r`` and their count;
- ``VALUES`` (averages, §4.3): the sum of per-vertex values over the
  window vertices and the edge points (eq. 2 interpolation), and the count;
- ``TENSORS`` (curvature, §2): the sum of the edge tensors over the window's
  edges clipped at the ball (whole edges twice at 0.5, clipped ones at t);
- ``MOMENTS`` (MSDM2, §6): Gaussian-weighted moments of two curvatures.

``backend="native"`` runs the C kernel (:mod:`.native`) on threads over
blocks of sources; ``"numpy"`` runs :func:`~.windows.iter_local_windows` in
this thread, the reference. A source's row depends on nothing but its own
window, so the rows do not depend on the block size or the thread count.
"""

from __future__ import annotations

import numbers
import os
import threading
import time
import warnings
from typing import Callable, Optional

import numpy as np

from . import native
from .native import MOMENTS, TENSORS, UMBRELLA, VALUES
from .native.workers import run_blocks
from .windows import edge_point_values, iter_local_windows
from .zorder import morton_order

BACKENDS = ("auto", "native", "numpy")
# Sources per kernel call: a few milliseconds to some tens of them, so that
# progress and cancel stay responsive on the largest windows.
BLOCK_SOURCES = 1024

_clock_lock = threading.Lock()
_window_seconds = [0.0]


def window_seconds() -> float:
    """Total wall time spent in window sums in this process (for the stage timings)."""
    return _window_seconds[0]


def available_cores() -> int:
    """The processors this process may run on (its affinity where the OS says, else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _thread_count(value, what: str) -> int:
    # As roughness._check_iterations: a bool is an int to Python, int(2.5) is 2
    # and int("2") is 2, and each would be silently taken for something else.
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{what} must be a whole number, got {value!r}")
    if not np.isfinite(value) or value != int(value):
        raise ValueError(f"{what} must be a whole number, got {value!r}")
    if value < 1:
        raise ValueError(f"{what} must be at least 1, got {int(value)}")
    return int(value)


def default_threads() -> int:
    """``ROUGHNESS_THREADS``, else every available core; at most the available cores."""
    env = os.environ.get("ROUGHNESS_THREADS", "").strip()
    if env:
        try:
            value = int(env)
        except ValueError:
            raise ValueError(f"ROUGHNESS_THREADS must be an integer, got {env!r}") from None
        return min(_thread_count(value, "ROUGHNESS_THREADS"), available_cores())
    return available_cores()


def resolve_threads(threads) -> int:
    """The threads a computation runs on: ``threads`` (None: :func:`default_threads`), capped at
    :func:`available_cores`: more threads than cores only add scratches (12 bytes a vertex each)
    and switches. A bool, a fraction or a string is refused."""
    if threads is None:
        return default_threads()
    return min(_thread_count(threads, "threads"), available_cores())


def resolve_backend(backend: str, warn: bool = True) -> str:
    """``"native"`` or ``"numpy"``; "auto" warns once per call when it falls back, saying why.

    ``"native"`` where the kernel cannot load raises :class:`~.native.NativeUnavailable`.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return "numpy"
    ok, reason = native.available()
    if ok:
        return "native"
    if backend == "native":
        raise native.NativeUnavailable(f"the native backend is unavailable: {reason}")
    if warn:
        warnings.warn(f"roughness: using the slower numpy backend, because {reason}", RuntimeWarning, stacklevel=3)
    return "numpy"


def window_rows(
    mode: int,
    topology,
    positions,
    radius: float,
    data=None,
    *,
    backend: str = "auto",
    threads: Optional[int] = None,
    progress: Optional[Callable[[float], None]] = None,
    zordered: bool = False,
) -> np.ndarray:
    """(N, width) rows of ``mode`` for every vertex (see the module docstring).

    ``data``: the (N,) or (N, k) values of ``VALUES``, the (E, 6) edge
    tensors of ``TENSORS``, the (N, 2) curvatures of ``MOMENTS``.
    ``zordered`` says the vertices are already numbered along a Z-order
    curve, so the sources can go in index order.
    """
    which = resolve_backend(backend)
    n = topology.n_vertices
    p = native.checked_positions(positions, n)
    r = float(radius)
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"the window radius must be positive and finite, got {radius!r}")
    t0 = time.perf_counter()
    try:
        if which == "numpy":
            return _numpy_rows(mode, topology, p, r, data, progress, zordered)
        return _native_rows(mode, topology, p, r, data, resolve_threads(threads), progress, zordered)
    finally:
        with _clock_lock:
            _window_seconds[0] += time.perf_counter() - t0


# ---------------------------------------------------------------------------
# Native


_scratch_lock = threading.Lock()
_scratch_cache = []


def _take_scratch(n):
    with _scratch_lock:
        for i, s in enumerate(_scratch_cache):
            if s.n == n:
                return _scratch_cache.pop(i)
    return native.Scratch(n)


def _give_scratch(scratch):
    # Kept for the next call: its pages are mapped already. A few at most.
    with _scratch_lock:
        _scratch_cache.insert(0, scratch)
        del _scratch_cache[4:]


def release_scratches():
    """Free the kept scratches (12 bytes a vertex each), at the end of a computation."""
    with _scratch_lock:
        _scratch_cache.clear()


def _native_rows(mode, topology, p, r, data, threads, progress, zordered):
    lib = native.load()
    km = native.kernel_mesh(topology)
    values, k = native.checked_data(mode, data, km)
    n = km.n
    out = np.zeros((n, native.width(mode, k)))
    sources = np.arange(n, dtype=np.int64) if zordered else morton_order(p).astype(np.int64)
    call = native.BlockCall(lib, mode, km, p, values, k, r, out)

    def work(i, scratch):
        call(sources[i * BLOCK_SOURCES : (i + 1) * BLOCK_SOURCES], scratch)

    n_blocks = -(-n // BLOCK_SOURCES)
    run_blocks(work, n_blocks, threads, progress, setup=lambda: _take_scratch(n), teardown=_give_scratch)
    return out


# ---------------------------------------------------------------------------
# numpy (the reference)


def _numpy_rows(mode, topology, p, r, data, progress, zordered):
    n = topology.n_vertices
    if mode == UMBRELLA:
        out = np.zeros((n, 4))
        for chunk in iter_local_windows(
            topology,
            p,
            r,
            edge_vectors=True,
            members=False,
            edge_ends=False,
            vector_sums=True,
            ordered=zordered,
            progress=progress,
        ):
            out[chunk.sources, :3] = chunk.ep_vec_sum
            out[chunk.sources, 3] = chunk.ep_count
        return out
    if mode == VALUES:
        values = np.asarray(data, dtype=np.float64)
        values = values[:, None] if values.ndim == 1 else values
        k = values.shape[1]
        out = np.zeros((n, k + 1))
        for c in range(k):
            sub = None if progress is None else (lambda f, c=c: progress((c + f) / k))
            col = np.ascontiguousarray(values[:, c])
            for chunk in iter_local_windows(
                topology, p, r, members=False, edge_ends=False, values=col, ordered=zordered, progress=sub
            ):
                out[chunk.sources, c] = chunk.value_sum
                out[chunk.sources, k] = chunk.member_count
        return out
    if mode == TENSORS:
        edge_t = np.asarray(data, dtype=np.float64)
        out = np.zeros((n, 6))
        for chunk in iter_local_windows(topology, p, r, inside_edges=True, ordered=zordered, progress=progress):
            out[chunk.sources] = _tensor_rows(chunk, topology, edge_t)
        return out
    if mode == MOMENTS:
        curv = np.asarray(data, dtype=np.float64)
        out = np.zeros((n, 6))
        for chunk in iter_local_windows(topology, p, r, ordered=zordered, progress=progress):
            out[chunk.sources] = _moment_rows(chunk, p, curv[:, 0], curv[:, 1], r)
        return out
    raise ValueError(f"unknown window mode {mode!r}")


def _tensor_rows(chunk, topology, edge_t):
    s = len(chunk.sources)
    hedge = topology.halfedge_edge
    # Whole edges are met twice (once from each end), clipped ones once.
    src = np.concatenate([chunk.in_src, chunk.ep_src])
    edge = hedge[np.concatenate([chunk.in_halfedge, chunk.ep_halfedge])]
    weight = np.concatenate([np.full(len(chunk.in_src), 0.5), chunk.ep_t])
    out = np.zeros((s, 6))
    for c in range(6):
        out[:, c] = np.bincount(src, weights=weight * edge_t[edge, c], minlength=s)
    return out


def moments(n, loc, w, dx, dy):
    """Weighted sums ``W, Sx, Sy, Sxx, Syy, Sxy`` (6, n) per source of the deviations ``dx, dy``."""
    wx = w * dx
    wy = w * dy
    return np.stack([np.bincount(loc, weights=v, minlength=n) for v in (w, wx, wy, wx * dx, wy * dy, wx * dy)])


def _moment_rows(chunk, points, x, y, h):
    src = chunk.sources
    diff = points[chunk.vert] - points[src[chunk.vert_src]]
    d2 = diff[:, 0] * diff[:, 0]
    d2 += diff[:, 1] * diff[:, 1]
    d2 += diff[:, 2] * diff[:, 2]
    w = np.exp(d2 * (-2.0 / (h * h)))
    cx, cy = x[src], y[src]
    part = moments(len(src), chunk.vert_src, w, x[chunk.vert] - cx[chunk.vert_src], y[chunk.vert] - cy[chunk.vert_src])
    ex = edge_point_values(chunk, x)
    ey = edge_point_values(chunk, y)
    w_edge = np.exp(-2.0)  # d = h, sigma = h / 2
    part += moments(len(src), chunk.ep_src, np.full(len(ex), w_edge), ex - cx[chunk.ep_src], ey - cy[chunk.ep_src])
    return part.T
