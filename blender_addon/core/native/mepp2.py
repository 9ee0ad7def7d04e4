"""ctypes binding of ``mepp2_window.c``: MSDM2's MEPP2 windows in C (see :mod:`..mepp2_window`).

The functions live in the kernel's one library (the build compiles every
``*.c`` of this folder into it). A library without them, or with another
``mw_version()``, is not called: :func:`available` says why, and MSDM2 runs
the numpy reference with a warning.
"""

from __future__ import annotations

import ctypes
import queue
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Tuple

import numpy as np

from . import NativeUnavailable, checked_positions, kernel_mesh, load

#: Must equal the library's ``mw_version()``.
MW_VERSION = 1
#: Centres per call: a few milliseconds of work, so threads share the load evenly.
BLOCK = 1024

_lock = threading.Lock()
_bound = {}


def _lib():
    lib = load()
    with _lock:
        if _bound.get("lib") is lib:
            return lib
        try:
            version, curv, local = lib.mw_version, lib.mw_curvature_tensors, lib.mw_local_scores
        except AttributeError:
            raise NativeUnavailable(
                "the kernel library has no MEPP2 window (mw_version, mw_curvature_tensors, mw_local_scores): "
                "it was built without mepp2_window.c"
            ) from None
        version.restype = ctypes.c_int32
        version.argtypes = []
        found = int(version())
        if found != MW_VERSION:
            raise NativeUnavailable(f"the kernel's MEPP2 window is version {found}, this add-on needs {MW_VERSION}")
        p, i64, i32 = ctypes.c_void_p, ctypes.c_int64, ctypes.c_int32
        curv.restype = None
        curv.argtypes = [i64, p, p, p, p, p, p, i32, p, i64, p, p, p, p]
        local.restype = None
        local.argtypes = [i64, p, p, p, p, p, p, p, i32, p, i64, p, p, p, p, p]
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
    def __init__(self, n: int, members: int):
        self.mark = np.zeros(n, dtype=np.int64)
        self.epoch = np.zeros(1, dtype=np.int64)
        self.stack = np.empty(n, dtype=np.int64)
        self.members = np.empty(4 * members, dtype=np.float64) if members else np.empty(4)


def _run_blocks(sources, threads, n, members, call):
    """``call(begin, end, scratch)`` over blocks of ``sources``; each thread has its own scratch."""
    starts = list(range(0, len(sources), BLOCK))
    threads = max(1, min(int(threads), len(starts)))
    scratches = queue.SimpleQueue()
    for _ in range(threads):
        scratches.put(_Scratch(n, members))

    def run(start):
        scratch = scratches.get()
        try:
            call(start, min(start + BLOCK, len(sources)), scratch)
        finally:
            scratches.put(scratch)

    if threads == 1:
        for start in starts:
            run(start)
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        for fut in [pool.submit(run, start) for start in starts]:
            fut.result()


def _checked_sources(sources, n):
    src = np.ascontiguousarray(sources, dtype=np.int64)
    if src.ndim != 1 or (len(src) and (src.min() < 0 or src.max() >= n)):
        raise ValueError(f"sources must be vertex indices below {n}")
    return src


def _checked_radii(radii):
    r = np.ascontiguousarray(np.atleast_1d(np.asarray(radii, dtype=np.float64)))
    if r.ndim != 1 or not len(r) or not (np.isfinite(r).all() and (r > 0).all()):
        raise ValueError(f"the window radii must be positive and finite, got {radii!r}")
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
    src = np.arange(km.n, dtype=np.int64)
    out = np.zeros((km.n, nr, 6))
    fn = lib.mw_curvature_tensors
    head = (km.n, km.indptr.ctypes.data, km.indices.ctypes.data, km.hedge.ctypes.data, p.ctypes.data, et.ctypes.data,
            r.ctypes.data, nr)  # fmt: skip

    def call(b, e, s):
        fn(*head, src[b:].ctypes.data, e - b, out[b:].ctypes.data, s.mark.ctypes.data, s.epoch.ctypes.data,
           s.stack.ctypes.data)  # fmt: skip

    _run_blocks(src, threads, km.n, 0, call)
    return out.transpose(1, 0, 2)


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
    src = _checked_sources(sources, km.n)
    out = np.zeros((len(src), nr))
    fn = lib.mw_local_scores
    head = (km.n, km.indptr.ctypes.data, km.indices.ctypes.data, p.ctypes.data, m.ctypes.data, xs.ctypes.data,
            ys.ctypes.data, r.ctypes.data, nr)  # fmt: skip

    def call(b, e, s):
        fn(*head, src[b:].ctypes.data, e - b, out[b:].ctypes.data, s.mark.ctypes.data, s.epoch.ctypes.data,
           s.stack.ctypes.data, s.members.ctypes.data)  # fmt: skip

    _run_blocks(src, threads, km.n, km.n + len(km.indices) + 1, call)
    return out.T
