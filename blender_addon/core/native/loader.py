"""Finding, building and loading the kernel's library, and its ctypes signatures.

Not a Python extension module: one library per platform serves every
Python version Blender ships. ``ctypes`` releases the GIL during the call,
so Python threads run it on blocks of sources in parallel.

The library is found, in order: ``ROUGHNESS_NATIVE_LIB`` (exactly that
file), else ``platforms.library_path()``; in a source checkout (the C
sources are beside this file) that one is built with ``cc`` when it is
missing or older than a source, unless ``lib/build-info.json`` records it as
the build of these very sources (an installed add-on, which carries them). A
library whose ``rk_version()`` differs from :data:`KERNEL_VERSION` is
refused, never called.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
import threading
from typing import Tuple

from . import platforms

#: Must equal the library's ``rk_version()`` (RK_VERSION in roughness_kernel.h).
KERNEL_VERSION = 11

_p, _i32, _i64, _f64 = ctypes.c_void_p, ctypes.c_int32, ctypes.c_int64, ctypes.c_double
_WINDOWS_ARGS = [_i32, _i64, _p, _p, _p, _p, _p, _i64, _f64, _p, _i64, _p, _i64, _p]

#: name -> (restype, argtypes) of every function of roughness_kernel.h; pointers are c_void_p
#: (the wrappers pass ``.ctypes.data`` integers). tests/core/test_native_header.py checks it.
SIGNATURES = {
    "rk_version": (_i32, []),
    "rk_windows": (_i32, _WINDOWS_ARGS),
    "rk_gang_windows": (_i32, _WINDOWS_ARGS),
    "rk_cluster_labels": (_i64, [_i64, _p, _p, _p, _f64, _i64, _p, _p]),
    "rk_cluster_fill": (None, [_i64, _p, _p, _p, _p, _i64, _p]),
    "rk_cluster_windows": (_i32, _WINDOWS_ARGS + [_p, _i64, _p]),
    "rk_curvature_magnitudes": (None, [_i64, _i64, _p, _p]),
    "rk_face_normals": (None, [_i64, _i64, _p, _p, _p, _p, _f64, _f64, _p, _p]),
    "rk_edge_tensors": (None, [_i64, _i64, _p, _p, _p, _p, _p, _p, _i32, _p]),
    "rk_closest": (_i32, [_i64, _i64, _p, _i64, _p, _p, _p, _i64, _p, _p, _p, _p, _p, _p, _p, _p]),
    "rk_topology_count": (None, [_i64, _i64, _i64, _p, _p, _p, _p]),
    "rk_topology_starts": (None, [_i64, _i64, _p]),
    "rk_topology_scatter": (None, [_i64, _i64, _p, _p, _p, _p]),
    "rk_topology_sort": (_i64, [_i64, _i64, _i64, _p, _p, _p, _p, _p]),
    "rk_topology_offsets": (None, [_i64, _i64, _p, _p]),
    "rk_topology_edges": (None, [_i64, _i64, _i64, _p, _p, _p, _p, _p, _p]),
    "rk_topology_csr": (None, [_i64, _i64, _p, _p, _p, _p, _p, _p]),
    "rk_edge_length_sums": (None, [_i64, _i64, _i64, _p, _p, _p]),
    "rk_morton_codes": (None, [_i64, _i64, _p, _p, _f64, _p]),
    "rk_sort_codes": (None, [_i64, _p, _p, _p, _p, _p]),
    "rk_umbrella_step": (None, [_i64, _i64, _p, _f64, _p]),
    "mw_version": (_i32, []),
    "mw_curvature_tensors": (None, [_i64, _p, _p, _p, _p, _p, _p, _i32, _p, _i64, _p, _p, _p, _p, _p]),
    "mw_local_scores": (_i32, [_i64, _p, _p, _p, _p, _p, _p, _p, _i32, _p, _i64, _p, _p, _p, _p, _p, _p, _i64]),
}


class RKScratch(ctypes.Structure):
    """``struct rk_scratch`` of roughness_kernel.h, field for field."""

    _fields_ = [
        ("capacity", _i64),
        ("generation", _i64),
        ("stamp", _p),
        ("cpos", _p),
        ("queue", _p),
        ("qinfo", _p),
        ("cand", _p),
        ("epbuf", _p),
        ("mbuf", _p),
    ]


class RKClusters(ctypes.Structure):
    """``struct rk_clusters`` of roughness_kernel.h, field for field."""

    _fields_ = [
        ("count", _i64),
        ("label", _p),
        ("centre", _p),
        ("radius", _p),
        ("size", _p),
        ("sums", _p),
        ("bptr", _p),
        ("bslot", _p),
    ]


class NativeUnavailable(RuntimeError):
    """The kernel cannot be used here; the message says why."""


_lock = threading.Lock()
_state = {"lib": None, "error": None}


def compile_command(cc: str, output: str) -> list:
    """The host build of the package's kernel: every ``.c`` file, the flags of :mod:`.platforms`."""
    return [cc, *platforms.CFLAGS, *platforms.LINK_FLAGS, "-fPIC", "-o", output, *platforms.sources(), "-lm"]


def _build(target: str) -> None:
    """Build the host library from the sources with ``cc``, atomically (tests import in parallel)."""
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        raise NativeUnavailable("no library for this platform and no C compiler (cc) to build one")
    os.makedirs(os.path.dirname(target), exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(target), suffix=".tmp")
    os.close(fd)
    try:
        run = subprocess.run(compile_command(cc, tmp), capture_output=True, text=True)
        if run.returncode != 0:
            raise NativeUnavailable(f"building the kernel with {cc} failed: {run.stderr.strip()[:400]}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _is_recorded_build(path: str) -> bool:
    """True when ``lib/build-info.json`` names ``path`` as the build of the current sources."""
    tag = platforms.host_tag()
    if tag is None or os.path.basename(path) != platforms.library_name(tag):
        return False
    return platforms.recorded_build(tag, lib_dir=os.path.dirname(path)) is not None


def _library_file() -> str:
    forced = os.environ.get("ROUGHNESS_NATIVE_LIB", "").strip()
    if forced:
        if not os.path.isfile(forced):
            raise NativeUnavailable(f"ROUGHNESS_NATIVE_LIB={forced} is not a file")
        return forced
    path = platforms.library_path()
    if path is None:
        raise NativeUnavailable("no build of the kernel exists for this platform")
    has_sources = os.path.isfile(platforms.SOURCE)
    stale = has_sources and (
        not os.path.isfile(path) or os.path.getmtime(path) < platforms.newest_source_mtime(platforms.SOURCE_DIR)
    )
    if stale and os.path.isfile(path) and _is_recorded_build(path):
        # An installed add-on ships the sources beside its zig builds: the
        # record says this file is the build of these very sources, whatever
        # times the unpacking gave them, so a host cc must not replace it.
        stale = False
    if stale:
        try:
            _build(path)
        except NativeUnavailable:
            # An installed add-on whose files' times were reset, on a machine
            # without cc: the shipped library is still good if its version is.
            if not os.path.isfile(path):
                raise
    if not os.path.isfile(path):
        raise NativeUnavailable(f"the kernel library {os.path.basename(path)} is missing")
    return path


def _open(path: str):
    try:
        lib = ctypes.CDLL(path)
    except OSError as exc:
        raise NativeUnavailable(f"cannot load {path}: {exc}") from None
    try:
        version = lib.rk_version
    except AttributeError:
        raise NativeUnavailable(f"{path} exports no rk_version(): not the roughness kernel") from None
    version.restype, version.argtypes = SIGNATURES["rk_version"]
    found = int(version())
    if found != KERNEL_VERSION:
        raise NativeUnavailable(
            f"{os.path.basename(path)} is kernel version {found}, this add-on needs {KERNEL_VERSION}: "
            "rebuild it (scripts/build_native.py) or reinstall the add-on"
        )
    for name, (restype, argtypes) in SIGNATURES.items():
        try:
            fn = getattr(lib, name)
        except AttributeError:
            raise NativeUnavailable(f"{path} (version {found}) exports no {name}()") from None
        fn.restype, fn.argtypes = restype, argtypes
    return lib


def load():
    """The loaded library (cached), or :class:`NativeUnavailable` saying why not.

    A failure is cached too: a failing build is not retried on every call.
    """
    with _lock:
        if _state["lib"] is None and _state["error"] is not None:
            raise NativeUnavailable(_state["error"])
        if _state["lib"] is None:
            try:
                _state["lib"] = _open(_library_file())
            except NativeUnavailable as exc:
                _state["error"] = str(exc)
                raise
        return _state["lib"]


def available() -> Tuple[bool, str]:
    """``(True, path-ish reason)`` where the kernel loads, else ``(False, why)``."""
    try:
        load()
    except NativeUnavailable as exc:
        return False, str(exc)
    return True, "the native kernel is loaded"


def _reset_for_tests():
    with _lock:
        _state["lib"] = None
        _state["error"] = None
