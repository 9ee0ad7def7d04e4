"""What every writer checks and how the text writers format rows."""

from __future__ import annotations

import numpy as np


def check_mesh(vertices, faces):
    """(N, 3) float64 vertices and (M, k) int64 faces, k >= 3, indices in range."""
    vertices = np.asarray(vertices, dtype=np.float64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must be (N, 3), got shape {vertices.shape}")
    faces = np.asarray(faces)
    if faces.size == 0:
        faces = np.zeros((0, 3), dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] < 3 or faces.dtype.kind not in "iu":
        raise ValueError(f"faces must be an (M, k) integer array with k >= 3, got {faces.dtype} {faces.shape}")
    faces = faces.astype(np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"face indices must lie in [0, {len(vertices)})")
    return vertices, faces


def write_rows(f, row_format, rows, chunk=100_000):
    """Write ``row_format % row`` for each row; %-formatting a chunk at a time stays in C."""
    for start in range(0, len(rows), chunk):
        block = rows[start : start + chunk]
        f.write((row_format * len(block)) % tuple(block.ravel().tolist()))
