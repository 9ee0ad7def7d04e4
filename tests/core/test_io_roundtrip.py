"""Write-then-read round trips of every writer and reader (hypothesis).

OFF, OBJ and PLY (ascii, and binary in both byte orders) give the vertices
back bit for bit and the polygons as written; float32 PLY and binary STL
give the float32 rounding of the vertices; STL gives the same triangles'
corners, its vertices merged and numbered by first appearance.
"""

import os
import tempfile

import numpy as np
import pytest

from blender_addon.core.io import (
    load_mesh,
    load_mesh_polygons,
    save_obj,
    save_off,
    save_ply,
    save_stl,
)

hypothesis = pytest.importorskip("hypothesis", reason="hypothesis is not installed (pip install hypothesis)")
from hypothesis import given, settings  # noqa: E402  (after the importorskip)
from hypothesis import strategies as st  # noqa: E402  (after the importorskip)
from hypothesis.extra import numpy as hnp  # noqa: E402  (after the importorskip)

ROUND_TRIP = settings(max_examples=40, deadline=None)


@st.composite
def meshes(draw, width=64, max_k=5):
    """(vertices (N, 3) float64, faces (M, k) int64) with any finite coordinates."""
    n = draw(st.integers(1, 30))
    floats = st.floats(allow_nan=False, allow_infinity=False, width=width)
    vertices = draw(hnp.arrays(np.float64, (n, 3), elements=floats))
    k = draw(st.integers(3, max_k))
    m = draw(st.integers(0, 20))
    faces = draw(hnp.arrays(np.int64, (m, k), elements=st.integers(0, n - 1)))
    return vertices, faces


def round_trip(save, name, vertices, faces, **options):
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, name)
        save(path, vertices, faces, **options)
        return load_mesh_polygons(path)


def assert_polygons(result, vertices, faces):
    v, (indices, counts) = result
    assert v.dtype == np.float64 and indices.dtype == counts.dtype == np.int64
    np.testing.assert_array_equal(v, vertices)
    assert np.array_equal(np.signbit(v), np.signbit(vertices))  # -0.0 stays -0.0
    np.testing.assert_array_equal(indices, faces.ravel())
    np.testing.assert_array_equal(counts, np.full(len(faces), faces.shape[1]))


@ROUND_TRIP
@given(meshes())
def test_off_round_trip(mesh):
    assert_polygons(round_trip(save_off, "m.off", *mesh), *mesh)


@ROUND_TRIP
@given(meshes())
def test_obj_round_trip(mesh):
    assert_polygons(round_trip(save_obj, "m.obj", *mesh), *mesh)


@ROUND_TRIP
@given(meshes(), st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian"]))
def test_ply_round_trip(mesh, encoding):
    assert_polygons(round_trip(save_ply, "m.ply", *mesh, encoding=encoding), *mesh)


@ROUND_TRIP
@given(meshes(width=32), st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian"]), st.booleans())
def test_ply_float32_and_colours_round_trip(mesh, encoding, alpha):
    vertices, faces = mesh
    colours = np.arange(len(vertices) * (3 + alpha)).reshape(len(vertices), -1) % 256
    result = round_trip(save_ply, "m.ply", vertices, faces, encoding=encoding, dtype=np.float32, colors=colours)
    assert_polygons(result, vertices.astype(np.float32).astype(np.float64), faces)


def fan(faces):
    k = faces.shape[1]
    return np.stack([faces[:, [0, j, j + 1]] for j in range(1, k - 1)], axis=1).reshape(-1, 3)


@ROUND_TRIP
@given(meshes(), st.booleans())
def test_stl_round_trip(mesh, ascii):
    vertices, faces = mesh
    if not ascii:
        with np.errstate(over="ignore"):
            vertices = vertices.astype(np.float32).astype(np.float64)
        if not np.isfinite(vertices).all():
            return  # beyond float32: binary STL cannot hold it (the reader refuses inf)
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "m.stl")
        save_stl(path, mesh[0], faces, ascii=ascii)
        v, f = load_mesh(path)
    triangles = fan(faces)
    np.testing.assert_array_equal(v[f], vertices[triangles])
    # merged: one vertex per distinct corner, in order of first appearance
    corners = vertices[triangles].reshape(-1, 3)
    distinct = np.unique(corners + 0.0, axis=0)  # + 0.0 makes -0.0 equal to 0.0
    assert len(v) == len(distinct)
    _, first = np.unique(f.ravel(), return_index=True)
    np.testing.assert_array_equal(f.ravel()[np.sort(first)], np.arange(len(v)))
