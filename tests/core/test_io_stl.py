"""STL: binary and ascii readers, size-based detection, merged corners."""

import struct

import numpy as np
import pytest

from blender_addon.core.io import MeshFormatError, load_mesh, save_stl

# Two triangles of a unit square sharing the edge 0-2.
SQUARE = [[(0, 0, 0), (1, 0, 0), (1, 1, 0)], [(0, 0, 0), (1, 1, 0), (0, 1, 0)]]


def binary_stl(triangles, header=b"binary"):
    body = b"".join(struct.pack("<12fH", 0, 0, 1, *np.ravel(t), 0) for t in triangles)
    return header.ljust(80, b"\0") + struct.pack("<I", len(triangles)) + body


def ascii_stl(triangles, name="square"):
    out = [f"solid {name}"]
    for t in triangles:
        out += ["  facet normal 0 0 1", "    outer loop"]
        out += [f"      vertex {x!r} {y!r} {z!r}" for x, y, z in t]
        out += ["    endloop", "  endfacet"]
    return "\n".join(out + [f"endsolid {name}", ""]).encode()


def write(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    return path


@pytest.mark.parametrize("make", [binary_stl, ascii_stl])
def test_equal_corners_are_merged_in_order_of_first_appearance(tmp_path, make):
    vertices, faces = load_mesh(write(tmp_path, "s.stl", make(SQUARE)))
    assert vertices.dtype == np.float64 and faces.dtype == np.int64
    np.testing.assert_array_equal(vertices, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    np.testing.assert_array_equal(faces, [[0, 1, 2], [0, 2, 3]])


def test_a_binary_header_starting_with_solid_is_binary(tmp_path):
    # Many exporters write 'solid ...' into the binary header: the size decides.
    path = write(tmp_path, "b.stl", binary_stl(SQUARE, header=b"solid made by a CAD tool"))
    assert load_mesh(path)[0].shape == (4, 3)


def test_zero_and_negative_zero_are_one_vertex(tmp_path):
    tris = [[(0.0, 0, 0), (1, 0, 0), (0, 1, 0)], [(-0.0, 0, 0), (0, 1, 0), (0, 0, 1)]]
    vertices, faces = load_mesh(write(tmp_path, "z.stl", ascii_stl(tris)))
    assert len(vertices) == 4 and faces.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_ascii_float64_exact_and_several_solids(tmp_path):
    tris = [[(0.1, 1 / 3, 1e-300), (1, 0, 0), (0, 1, 0)]]
    data = ascii_stl(tris, "a") + ascii_stl([[(1, 0, 0), (0, 1, 0), (5, 5, 5)]], "b")
    vertices, faces = load_mesh(write(tmp_path, "a.stl", data.replace(b"\n", b"\r\n")))
    np.testing.assert_array_equal(vertices[0], [0.1, 1 / 3, 1e-300])
    assert faces.tolist() == [[0, 1, 2], [1, 2, 3]]


def test_stl_errors_name_file_and_line(tmp_path):
    good = ascii_stl(SQUARE)
    with pytest.raises(MeshFormatError, match=r"^a\.stl: line 4: bad vertex coordinate '1_0'$"):
        load_mesh(write(tmp_path, "a.stl", good.replace(b"vertex 0 0 0", b"vertex 1_0 0 0", 1)))
    with pytest.raises(MeshFormatError, match=r"^b\.stl: line 5: a 'vertex' line with 2 values$"):
        load_mesh(write(tmp_path, "b.stl", good.replace(b"vertex 1 0 0", b"vertex 1 0", 1)))
    with pytest.raises(MeshFormatError, match=r"^c\.stl: line 7: expected a line 'endloop'$"):
        load_mesh(write(tmp_path, "c.stl", good.replace(b"vertex 1 1 0", b"vertex 1 1 0\nvertex 2 2 2", 1)))
    with pytest.raises(MeshFormatError, match=r"^d\.stl: truncated: the last facet has no line 'endfacet'$"):
        load_mesh(write(tmp_path, "d.stl", good.rsplit(b"endfacet", 1)[0]))
    with pytest.raises(MeshFormatError, match=r"^e\.stl: line 2: unknown ascii STL keyword 'facets'$"):
        load_mesh(write(tmp_path, "e.stl", good.replace(b"facet normal", b"facets normal", 1)))
    with pytest.raises(MeshFormatError, match=r"^f\.stl: neither ascii STL .* nor binary STL \(183 bytes"):
        load_mesh(write(tmp_path, "f.stl", binary_stl(SQUARE)[:-1]))
    with pytest.raises(MeshFormatError, match=r"^g\.stl: vertex 1: non-finite"):
        load_mesh(write(tmp_path, "g.stl", binary_stl([[(0, 0, 0), (float("inf"), 0, 0), (0, 1, 0)]])))
    with pytest.raises(MeshFormatError, match=r"^h\.stl: neither .*at least 84"):
        load_mesh(write(tmp_path, "h.stl", b"not an stl"))


@pytest.mark.parametrize("ascii", [False, True])
def test_save_stl_fans_polygons_and_writes_unit_normals(tmp_path, ascii):
    vertices = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], dtype=np.float64)
    path = tmp_path / "q.stl"
    save_stl(path, vertices, [[0, 1, 2, 3]], ascii=ascii)
    v, f = load_mesh(path)
    np.testing.assert_array_equal(v, vertices)
    assert f.tolist() == [[0, 1, 2], [0, 2, 3]]
    if not ascii:
        data = path.read_bytes()
        assert len(data) == 84 + 2 * 50
        assert struct.unpack_from("<3f", data, 84) == (0.0, 0.0, 1.0)
