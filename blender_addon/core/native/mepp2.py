"""ctypes binding of ``mepp2_window.c``: MSDM2's MEPP2 windows in C (see :mod:`..mepp2_window`).

The functions live in the kernel's one library (the build compiles every
``*.c`` of this folder into it). A library without them, or with another
``mw_version()``, is not called: :func:`available` says why, and MSDM2 runs
the numpy reference with a warning.
"""

from __future__ import annotations

import threading
from typing import Tuple

import numpy as np

from ..zorder import morton_order
from . import NativeUnavailable, checked_positions, kernel_mesh, load
from .workers import run_blocks

#: Must equal the library's ``mw_version()``.
MW_VERSION = 1
#: Centres per call: a few milliseconds of work, so threads share the load evenly.
BLOCK = 1024
#: Radii one call may take (the kernel's MW_MAX_SCALES).
MAX_SCALES = 8
#: Members a thread's buffer holds at first; a window with more makes it grow (the kernel says so).
MEMBERS = 1 << 14
_MEMBERS_FULL = 1

_lock = threading.Lock()
_bound = {}


def _lib():
    # The loader has set every signature (roughness_kernel.h, loader.SIGNATURES)
    # and refused a library without these functions; the walk's own version
    # guards against a kernel whose walk changed under this binding.
    lib = load()
    with _lock:
        if _bound.get("lib") is lib:
            return lib
        found = int(lib.mw_version())
        if found != MW_VERSION:
            raise NativeUnavailable(f"the kernel's MEPP2 window is version {found}, this add-on needs {MW_VERSION}")
        _bound["lib"] = lib
        return lib


def available() -> Tuple[bool, str]:
    """``(True, ...)`` where the library loads and has the MEPP2 window, else ``(False, why)``."""
    try:
        _lib()
    except NativeUnavailable as exc:
        return False, str(exc)
    return True, "the native MEPP2 window is loaded"


class _Scratch:
    """One thread's buffers (see the comment block of mepp2_window.c); ``members`` grows on demand."""

    def __init__(self, n: int, nr: int):
        self.mark = np.zeros(n, dtype=np.int64)
        self.epoch = np.zeros(1, dtype=np.int64)
        self.stacks = np.empty(nr * n, dtype=np.int32)
        self.seen = np.empty(n, dtype=np.int32)
        self.grow(MEMBERS)

    def grow(self, capacity):
        self.capacity = int(capacity)
        self.members = np.empty(5 * self.capacity, dtype=np.float64)

    def head(self):
        return (self.mark.ctypes.data, self.epoch.ctypes.data, self.stacks.ctypes.data, self.seen.ctypes.data)


def _run_blocks(sources, threads, n, nr, call):
    """``call(begin, end, scratch)`` over blocks of ``sources``; each thread has its own scratch."""
    total = len(sources)
    run_blocks(
        lambda i, scratch: call(i * BLOCK, min((i + 1) * BLOCK, total), scratch),
        -(-total // BLOCK),
        threads,
        setup=lambda: _Scratch(n, nr),
    )


def _checked_sources(sources, n):
    src = np.ascontiguousarray(sources, dtype=np.int64)
    if src.ndim != 1 or (len(src) and (src.min() < 0 or src.max() >= n)):
        raise ValueError(f"sources must be vertex indices below {n}")
    return src


def _checked_radii(radii):
    r = np.ascontiguousarray(np.atleast_1d(np.asarray(radii, dtype=np.float64)))
    if r.ndim != 1 or not 1 <= len(r) <= MAX_SCALES or not (np.isfinite(r).all() and (r > 0).all()):
        raise ValueError(f"the window radii must be 1 to {MAX_SCALES} positive finite values, got {radii!r}")
    if np.any(np.diff(r) < 0):
        # One walk serves every radius: each window must hold the one before.
        raise ValueError(f"the window radii must be ascending, got {radii!r}")
    return r


def curvature_tensors(topology, positions, radii, edge_t, threads: int = 1) -> np.ndarray:
    """:func:`..mepp2_window.curvature_tensors` in C for every radius at once: (len(radii), N, 6), on ``threads``."""
    lib = _lib()
    km = kernel_mesh(topology)
    p = checked_positions(positions, km.n)
    et = np.ascontiguousarray(edge_t, dtype=np.float64)
    if et.shape != (km.n_edges, 6) or not np.isfinite(et).all():
        raise ValueError(f"edge tensors must be finite, of shape ({km.n_edges}, 6), got {et.shape}")
    r = _checked_radii(radii)
    nr = len(r)
    # Centres along a Z-order curve: neighbouring walks share cache lines (Armadillo: 17% less time).
    src = morton_order(p).astype(np.int64)
    out = np.zeros((km.n, nr, 6))
    fn = lib.mw_curvature_tensors
    head = (km.n, km.indptr.ctypes.data, km.indices.ctypes.data, km.hedge.ctypes.data, p.ctypes.data, et.ctypes.data,
            r.ctypes.data, nr)  # fmt: skip

    def call(b, e, s):
        fn(*head, src[b:].ctypes.data, e - b, out[b:].ctypes.data, *s.head())

    _run_blocks(src, threads, km.n, nr, call)
    result = np.empty_like(out)
    result[src] = out
    return result.transpose(1, 0, 2)


def local_scores(topology, positions, matched, x, y, radii, sources, threads: int = 1) -> np.ndarray:
    """:func:`..mepp2_window.local_scores` in C for every scale at once, on ``threads``.

    ``x``, ``y`` (S, N) the curvatures of the S scales, ``radii`` (S,); returns (S, len(sources)).
    """
    lib = _lib()
    km = kernel_mesh(topology)
    p = checked_positions(positions, km.n)
    m = checked_positions(matched, km.n)
    r = _checked_radii(radii)
    nr = len(r)
    xs, ys = (np.ascontiguousarray(np.asarray(a, dtype=np.float64).T) for a in (x, y))
    if xs.shape != (km.n, nr) or ys.shape != (km.n, nr) or not (np.isfinite(xs).all() and np.isfinite(ys).all()):
        raise ValueError(f"curvatures must be finite, of shape ({nr}, {km.n})")
    given = _checked_sources(sources, km.n)
    order = morton_order(p[given]) if len(given) > 1 else np.arange(len(given))
    src = np.ascontiguousarray(given[order])
    out = np.zeros((len(src), nr))
    fn = lib.mw_local_scores
    head = (km.n, km.indptr.ctypes.data, km.indices.ctypes.data, p.ctypes.data, m.ctypes.data, xs.ctypes.data,
            ys.ctypes.data, r.ctypes.data, nr)  # fmt: skip

    # A window holds the centre, at most n - 1 other vertices and one point per half-edge, at each radius.
    most = nr * (km.n + len(km.indices))

    def call(b, e, s):
        while fn(*head, src[b:].ctypes.data, e - b, out[b:].ctypes.data, *s.head(), s.members.ctypes.data,
                 s.capacity) == _MEMBERS_FULL:  # fmt: skip
            if s.capacity >= most:
                raise RuntimeError("the MEPP2 window's member buffer overflowed its bound")
            s.grow(min(2 * s.capacity, most))

    _run_blocks(src, threads, km.n, nr, call)
    result = np.empty_like(out)
    result[order] = out
    return result.T
