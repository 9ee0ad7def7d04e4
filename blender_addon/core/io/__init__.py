"""Read and write meshes as numpy arrays: OFF, OBJ, PLY and STL.

One module per format (``off``, ``obj``, ``ply``, ``stl``), each with a
reader from bytes and a writer; this module picks them by extension from
the tables ``READERS`` and ``WRITERS``.

The readers return the vertices in file order as an (N, 3) float64 array and
the faces as an (M, 3) int64 array of 0-based vertex indices; polygons are
fan-triangulated, (v0, v1, v2), (v0, v2, v3), ..., and faces with fewer than
three vertices are dropped. ``load_mesh_polygons`` keeps the polygons. STL
has no shared vertices: its exactly equal corners are merged, and its
vertices are numbered by first appearance (see ``stl``).

A file that cannot be read right is refused: ``MeshFormatError`` (a
``ValueError``) whose message names the file and the line (text) or the
element and index (binary) at fault. That covers counts that disagree with
the body, numbers outside a strict ASCII grammar, non-finite coordinates,
indices naming no vertex, and anything but a regular file. Memory stays
proportional to the file's size whatever its header claims. Geometry is
not otherwise validated (degenerate faces are the core's business).

Pure numpy; no bpy.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np

from .errors import Fail, MeshFormatError
from .obj import read_obj, save_obj
from .off import read_off, save_off
from .ply import read_ply, save_ply
from .stl import read_stl, save_stl
from .text import ranges

__all__ = [
    "READERS",
    "WRITERS",
    "MeshFormatError",
    "load_mesh",
    "load_mesh_polygons",
    "save_mesh",
    "save_obj",
    "save_off",
    "save_ply",
    "save_stl",
    "triangulate_polygons",
]

READERS = {".off": read_off, ".obj": read_obj, ".ply": read_ply, ".stl": read_stl}
WRITERS = {".off": save_off, ".obj": save_obj, ".ply": save_ply, ".stl": save_stl}


def load_mesh(path):
    """Read an OFF, OBJ, PLY or STL file (chosen by extension, any case).

    Returns ``(vertices, faces)``: (N, 3) float64 in file order (for STL, in
    order of first appearance after merging equal corners) and (M, 3) int64
    triangles. Raises MeshFormatError for a malformed file, an unknown
    extension or a path that is not a regular file, FileNotFoundError for a
    missing one (other OSErrors as they come).
    """
    vertices, (indices, counts) = load_mesh_polygons(path)
    return vertices, triangulate_polygons(indices, counts)


def load_mesh_polygons(path):
    """Read a mesh file keeping its polygons.

    Returns ``(vertices, (indices, counts))``: vertices (N, 3) float64, and
    the polygons as a flat int64 array of vertex indices with an int64 array
    of the number of vertices of each polygon (polygons with fewer than
    three vertices are dropped). ``offsets = cumsum(counts) - counts``.
    """
    path = os.fspath(path)
    reader = READERS.get(Path(path).suffix.lower())
    if reader is None:
        known = ", ".join(sorted(READERS))
        raise MeshFormatError(path, f"unknown mesh format {Path(path).suffix!r}: expected {known}")
    try:
        data = _read_regular_file(path)
        if not data or data.isspace():
            raise Fail("empty file")
        vertices, indices, counts = reader(data)
        vertices = np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3)
        bad = np.flatnonzero(~np.isfinite(vertices).all(axis=1))
        if bad.size:
            raise Fail(f"vertex {int(bad[0])}: non-finite coordinate {vertices[bad[0]].tolist()}")
    except Fail as e:
        raise MeshFormatError(path, e.reason, e.line) from None
    except MemoryError:
        raise MeshFormatError(path, "out of memory while reading the file") from None
    keep = counts >= 3
    if not keep.all():
        indices = indices[np.repeat(keep, counts)]
        counts = counts[keep]
    return vertices, (indices.astype(np.int64, copy=False), counts.astype(np.int64, copy=False))


def _read_regular_file(path):
    """The bytes of ``path``, refusing FIFOs, devices, sockets and directories.

    A FIFO would block the open and ``/dev/zero`` would never end: stat first,
    then open without blocking and check the opened file again (the name may
    have been swapped in between).
    """
    try:
        mode = os.stat(path).st_mode
    except ValueError:  # a NUL in the name
        raise Fail("bad file name") from None
    if not stat.S_ISREG(mode):
        raise Fail("not a regular file")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    fd = os.open(path, flags)
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise Fail("not a regular file")
        return f.read()


def save_mesh(path, vertices, faces, **options):
    """Write a mesh in the format of ``path``'s extension; ``options`` go to the writer."""
    writer = WRITERS.get(Path(os.fspath(path)).suffix.lower())
    if writer is None:
        raise ValueError(f"unknown mesh format {Path(os.fspath(path)).suffix!r}: expected {', '.join(sorted(WRITERS))}")
    writer(path, vertices, faces, **options)


def triangulate_polygons(indices, counts):
    """Fan-triangulate polygons given as flat ``indices`` and per-polygon ``counts``.

    Polygon (v0, ..., vk) gives (v0, v1, v2), (v0, v2, v3), ...; polygons with
    fewer than three vertices give nothing. Returns (M, 3) int64.
    """
    indices = np.asarray(indices, dtype=np.int64)
    counts = np.asarray(counts, dtype=np.int64)
    if counts.size and (counts == 3).all():
        return indices.reshape(-1, 3)
    starts = np.cumsum(counts) - counts
    ntri = np.maximum(counts - 2, 0)
    apex = np.repeat(starts, ntri)
    second = ranges(starts + 1, ntri)
    return np.stack([indices[apex], indices[second], indices[second + 1]], axis=1).reshape(-1, 3)
