"""Tests of blender_addon.core.io: OFF / OBJ / PLY readers and writers."""

import pickle
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from blender_addon.core.io import (
    MeshFormatError,
    load_mesh,
    load_mesh_polygons,
    save_obj,
    save_off,
    save_ply,
    triangulate_polygons,
)

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "meshes"

# A unit square (quad 0-1-2-3) with an apex 4 above it: a square pyramid.
PYRAMID_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]], dtype=np.float64)
PYRAMID_POLYS = [[0, 1, 2, 3], [0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]
PYRAMID_F = np.array([[0, 1, 2], [0, 2, 3], [0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])


def write(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode("ascii"))
    return path


def check(path, vertices, faces):
    v, f = load_mesh(path)
    assert v.dtype == np.float64 and v.shape == (len(vertices), 3)
    assert f.dtype == np.int64 and f.shape == (len(faces), 3)
    np.testing.assert_array_equal(v, np.asarray(vertices, dtype=np.float64))
    np.testing.assert_array_equal(f, np.asarray(faces, dtype=np.int64).reshape(-1, 3))


def real_mesh(name):
    path = SHARED / name
    if not path.is_file():
        pytest.skip(f"../shared/meshes/{path.name} is absent (the sample meshes beside the checkout)")
    return path


# ------------------------------------------------------------------ OFF


def test_off_plain_quad_is_fan_triangulated(tmp_path):
    path = write(
        tmp_path,
        "p.off",
        "OFF\n5 5 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 0.5 1\n4 0 1 2 3\n3 0 1 4\n3 1 2 4\n3 2 3 4\n3 3 0 4\n",
    )
    check(path, PYRAMID_V, PYRAMID_F)
    v, (indices, counts) = load_mesh_polygons(path)
    np.testing.assert_array_equal(counts, [4, 3, 3, 3, 3])
    np.testing.assert_array_equal(indices, np.concatenate(PYRAMID_POLYS))
    assert indices.dtype == counts.dtype == np.int64


def test_noff_comments_blank_lines_latin1_and_counts_on_keyword_line(tmp_path):
    content = (
        b"NOFF 4 2 0 # counts on the keyword line\n"
        b"# caf\xe9 \xff\xfe: not UTF-8\n"
        b"\n"
        b"0 0 0  0 0 1\n"
        b"1 0 0  0 0 1 # trailing comment\r\n"
        b"   \n"
        b"1 1 0  0 0 1\n"
        b"# between vertices \xe9\n"
        b"0 1 0  0 0 1\n"
        b"3 0 1 2\n"
        b"\t3 0 2 3\n"
    )
    check(write(tmp_path, "n.off", content), PYRAMID_V[:4], [[0, 1, 2], [0, 2, 3]])


def test_coff_vertex_and_face_colours_are_ignored(tmp_path):
    content = (
        "COFF\n# colours on vertices (RGBA) and faces (RGB or RGBA)\n4 2 0\n"
        "0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1 1 0 0 0 255 255\n0 1 0 9 9 9 255\n"
        "3 0 1 2 255 0 0\n3 0 2 3 0.1 0.2 0.3 1.0\n"
    )
    check(write(tmp_path, "c.off", content), PYRAMID_V[:4], [[0, 1, 2], [0, 2, 3]])


@pytest.mark.parametrize(
    "keyword, extra",
    [
        ("CNOFF", " 0 0 1 1 1 1 1"),
        ("STOFF", " 0.25 0.75"),
        ("STCNOFF", " 0 0 1 1 1 1 1 0.5 0.5"),
    ],
)
def test_off_variants_with_extra_vertex_columns(tmp_path, keyword, extra):
    rows = "".join(" ".join(map(repr, p)) + extra + "\n" for p in PYRAMID_V.tolist())
    content = f"{keyword}\n5 5 0\n{rows}4 0 1 2 3\n3 0 1 4\n3 1 2 4\n3 2 3 4\n3 3 0 4\n"
    check(write(tmp_path, "x.off", content), PYRAMID_V, PYRAMID_F)


def test_off_without_keyword_homogeneous_and_ndim(tmp_path):
    check(
        write(tmp_path, "bare.off", "3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
        [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
        [[0, 1, 2]],
    )
    check(
        write(tmp_path, "h.off", "4OFF\n3 1 0\n0 0 0 2\n2 0 0 2\n0 4 0 2\n3 0 1 2\n"),
        [[0, 0, 0], [1, 0, 0], [0, 2, 0]],
        [[0, 1, 2]],
    )
    check(
        write(tmp_path, "n.off", "nOFF\n3\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
        [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
        [[0, 1, 2]],
    )
    with pytest.raises(MeshFormatError, match=r"n4\.off: line 1: unsupported dimension 4"):
        load_mesh(write(tmp_path, "n4.off", "nOFF 4\n1 0 0\n0 0 0 0\n"))


def test_off_crlf_and_short_faces_dropped(tmp_path):
    content = "OFF\r\n3 3 0\r\n0 0 0\r\n1 0 0\r\n0 1 0\r\n2 0 1\r\n3 0 1 2\r\n0\r\n"
    path = write(tmp_path, "d.off", content)
    check(path, [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    _, (indices, counts) = load_mesh_polygons(path)
    np.testing.assert_array_equal(counts, [3])


def test_off_binary(tmp_path):
    body = struct.pack(">3i", 5, 5, 0) + struct.pack(">15f", *PYRAMID_V.ravel())
    for poly in PYRAMID_POLYS:
        body += struct.pack(f">{len(poly) + 2}i", len(poly), *poly, 0)
    check(write(tmp_path, "b.off", b"OFF BINARY\n" + body), PYRAMID_V, PYRAMID_F)
    # all-triangle faces with a colour each take the vectorised path
    body = struct.pack(">3i", 4, 2, 0) + struct.pack(">12f", *PYRAMID_V[:4].ravel())
    body += struct.pack(">5i3f", 3, 0, 1, 2, 3, 1, 0, 0) + struct.pack(">5i3f", 3, 0, 2, 3, 3, 0, 1, 0)
    check(write(tmp_path, "t.off", b"# binary\nOFF BINARY\n" + body), PYRAMID_V[:4], [[0, 1, 2], [0, 2, 3]])
    with pytest.raises(MeshFormatError, match=r"t\.off: truncated: expected 2 faces, found 1"):
        load_mesh(write(tmp_path, "t.off", b"OFF BINARY\n" + body[:-4]))


def test_off_errors_name_file_and_line(tmp_path):
    good = "OFF\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n"
    with pytest.raises(MeshFormatError, match=r"^t1\.off: truncated: expected 8857 vertices, found 6$"):
        load_mesh(write(tmp_path, "t1.off", good.replace("4 2 0", "8857 2 0", 1)))
    with pytest.raises(MeshFormatError, match=r"^t2\.off: truncated: expected 2 faces, found 1$"):
        load_mesh(write(tmp_path, "t2.off", good.rsplit("3 0 2 3", 1)[0]))
    with pytest.raises(MeshFormatError, match=r"^bad\.off: line 5: bad number 'x'$"):
        load_mesh(write(tmp_path, "bad.off", good.replace("1 1 0", "1 x 0")))
    with pytest.raises(MeshFormatError, match=r"^r\.off: line 8: face 1: vertex index 9 out of range"):
        load_mesh(write(tmp_path, "r.off", good.replace("3 0 2 3", "3 0 9 3")))
    with pytest.raises(MeshFormatError, match=r"line 8: face 1: expected 4 vertex indices, found 3"):
        load_mesh(write(tmp_path, "s.off", good.replace("3 0 2 3", "4 0 2 3")))
    with pytest.raises(MeshFormatError, match=r"line 4: vertex 1: expected 3 coordinates, found 2"):
        load_mesh(write(tmp_path, "c.off", good.replace("1 0 0", "1 0", 1)))
    with pytest.raises(MeshFormatError, match=r"line 7: face 0: bad vertex index '1.5'"):
        load_mesh(write(tmp_path, "f.off", good.replace("3 0 1 2", "3 0 1.5 2")))
    with pytest.raises(MeshFormatError, match=r"^h\.off: line 2: bad vertex count 'a'"):
        load_mesh(write(tmp_path, "h.off", "OFF\na 2 0\n"))
    with pytest.raises(MeshFormatError, match=r"^e\.off: empty file$"):
        load_mesh(write(tmp_path, "e.off", b""))
    with pytest.raises(MeshFormatError, match=r"^w\.off: empty file$"):
        load_mesh(write(tmp_path, "w.off", b" \n\n "))
    with pytest.raises(MeshFormatError, match=r"^k\.off: truncated: no vertex and face counts"):
        load_mesh(write(tmp_path, "k.off", b"OFF\n# nothing else\n"))


# ------------------------------------------------------------------ OBJ


def test_obj_vt_vn_tokens_quads_negative_indices_and_ignored_statements(tmp_path):
    content = (
        "# exported \xe9\n"
        "mtllib pyramid.mtl\n"
        "o pyramid\n"
        "v 0 0 0\n"
        "v 1 0 0 1.0\n"  # with w
        "v 1 1 0 1 0 0\n"  # with r g b
        "v 0 1 0 1.0 0.5 0.5 0.5\n"
        "vt 0 0\nvt 1 0\nvt 1 1\n"
        "vn 0 0 1\nvp 0.5\n"
        "g base\nusemtl stone\ns off\n"
        "f 1/1/1 2/2/1 3/3/1 4/1/1\n"  # v/vt/vn quad
        "v 0.5 0.5 1\n"
        "s 1\n"
        "f -5//1 -4//1 -1//1\n"  # relative, v//vn
        "f 2/2 3/3 5/1\n"  # v/vt
        "f 3 4 -1\n"
        "l 1 2\n"
        "f -2 -5 -1 # trailing comment\n"
    )
    path = write(tmp_path, "m.obj", content.encode("latin-1"))
    check(path, PYRAMID_V, PYRAMID_F)
    _, (indices, counts) = load_mesh_polygons(path)
    np.testing.assert_array_equal(counts, [4, 3, 3, 3, 3])


def test_obj_line_continuation_crlf_and_short_faces(tmp_path):
    content = "v 0 0 0\r\nv 1 \\\r\n 0 0\r\nv 0 1 0\r\nf 1 2\r\nf 1 \\\n2 3\r\nf 1 2 4\r\n"
    with pytest.raises(MeshFormatError, match=r"^c\.obj: line 8: vertex index 4 out of range"):
        load_mesh(write(tmp_path, "c.obj", content))
    check(write(tmp_path, "c.obj", content.rsplit("f 1 2 4", 1)[0]), [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])


def test_obj_errors_name_file_and_line(tmp_path):
    good = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    with pytest.raises(MeshFormatError, match=r"^a\.obj: line 4: bad vertex index 'x'$"):
        load_mesh(write(tmp_path, "a.obj", good.replace("f 1 2 3", "f 1 2 x")))
    with pytest.raises(MeshFormatError, match=r"^a\.obj: line 4: bad vertex index 'x'$"):
        load_mesh(write(tmp_path, "a.obj", good.replace("f 1 2 3", "f 1/1 2/2 x/3")))
    with pytest.raises(MeshFormatError, match=r"line 4: bad vertex index '0'"):
        load_mesh(write(tmp_path, "z.obj", good.replace("f 1 2 3", "f 0 1 2")))
    with pytest.raises(MeshFormatError, match=r"line 4: vertex index 7 out of range \(3 vertices\)"):
        load_mesh(write(tmp_path, "r.obj", good.replace("f 1 2 3", "f 1 2 7")))
    with pytest.raises(MeshFormatError, match=r"line 4: vertex index -4 out of range \(3 vertices defined"):
        load_mesh(write(tmp_path, "n.obj", good.replace("f 1 2 3", "f -1 -2 -4")))
    with pytest.raises(MeshFormatError, match=r"^v\.obj: line 2: bad vertex coordinate '1,0'$"):
        load_mesh(write(tmp_path, "v.obj", good.replace("v 1 0 0", "v 1,0 0 0")))
    with pytest.raises(MeshFormatError, match=r"line 3: vertex needs 3 coordinates, found 2"):
        load_mesh(write(tmp_path, "s.obj", good.replace("v 0 1 0", "v 0 1")))
    with pytest.raises(MeshFormatError, match=r"^e\.obj: empty file$"):
        load_mesh(write(tmp_path, "e.obj", ""))


# ------------------------------------------------------------------ PLY

# Vertex: x double, y float, z short, then normals, a colour and a list of
# varying length; face: a flag before the list, a quality after it; a
# 'material' element with a list before the vertices and 'edge' after.
PLY_HEADER = """ply
format {fmt} 1.0
comment made by test_io
obj_info nothing
element material 2
property list uchar float diffuse
property uchar id
element vertex 5
property double x
property float y
property short z
property float nx
property uchar red
property list uchar int neighbours
element face {nfaces}
property uchar flags
property list {count} {index} {name}
property float quality
element edge 2
property int vertex1
property int vertex2
end_header
"""
PLY_ASCII_BODY = """3 0.1 0.2 0.3 1
0 2
0 0 0 0.5 255 2 1 3
1 0 0 0.5 0 0
1 1 0 0.5 12 4 0 1 2 3
0 1 0 0.5 7 1 4
0.5 0.5 1 0.5 8 1 0
1 4 0 1 2 3 0.5
2 3 0 1 4 0.5
3 3 1 2 4 0.5
4 3 2 3 4 0.5
5 3 3 0 4 -2.5
0 1
2 3
"""


def ply_binary(endian, count="uchar", index="int", name="vertex_indices", faces=PYRAMID_POLYS):
    """The PLY_HEADER layout in binary, packed with struct."""
    codes = {"uchar": "B", "ushort": "H", "int": "i", "uint": "I", "short": "h"}
    header = PLY_HEADER.format(fmt=f"binary_{endian}_endian", count=count, index=index, name=name, nfaces=len(faces))
    e = "<" if endian == "little" else ">"
    body = struct.pack(e + "B3fB", 3, 0.1, 0.2, 0.3, 1) + struct.pack(e + "BB", 0, 2)
    neighbours = [[1, 3], [], [0, 1, 2, 3], [4], [0]]
    for p, nb in zip(PYRAMID_V, neighbours):
        body += struct.pack(e + "dfhfBB", p[0], p[1], int(p[2]), 0.5, 9, len(nb))
        body += struct.pack(e + f"{len(nb)}i", *nb)
    for k, poly in enumerate(faces):
        body += struct.pack(e + "B" + codes[count], k, len(poly))
        body += struct.pack(e + codes[index] * len(poly), *poly) + struct.pack(e + "f", 0.5)
    body += struct.pack(e + "4i", 0, 1, 2, 3)
    return header.encode("ascii") + body


def test_ply_ascii_extra_properties_lists_and_elements(tmp_path):
    header = PLY_HEADER.format(fmt="ascii", count="uchar", index="int", name="vertex_indices", nfaces=5)
    path = write(tmp_path, "a.ply", header + PLY_ASCII_BODY)
    check(path, PYRAMID_V, PYRAMID_F)
    _, (indices, counts) = load_mesh_polygons(path)
    np.testing.assert_array_equal(counts, [4, 3, 3, 3, 3])
    np.testing.assert_array_equal(indices, np.concatenate(PYRAMID_POLYS))


def test_ply_ascii_uniform_triangles_crlf(tmp_path):
    content = (
        "ply\r\nformat ascii 1.0\r\nelement vertex 4\r\nproperty float x\r\nproperty float y\r\n"
        "property float z\r\nelement face 2\r\nproperty list uchar uint vertex_index\r\n"
        "end_header\r\n0 0 0\r\n1 0 0\r\n1 1 0\r\n0 1 0\r\n3 0 1 2\r\n3 0 2 3\r\n"
    )
    check(write(tmp_path, "u.ply", content), PYRAMID_V[:4], [[0, 1, 2], [0, 2, 3]])


@pytest.mark.parametrize("endian", ["little", "big"])
@pytest.mark.parametrize(
    "count, index, name",
    [
        ("uchar", "int", "vertex_indices"),
        ("int", "uint", "vertex_index"),
        ("ushort", "short", "vertex_indices"),
    ],
)
def test_ply_binary_both_byte_orders(tmp_path, endian, count, index, name):
    check(write(tmp_path, "b.ply", ply_binary(endian, count, index, name)), PYRAMID_V, PYRAMID_F)
    # all triangles: the one-frombuffer path
    triangles = PYRAMID_F.tolist()
    check(write(tmp_path, "t.ply", ply_binary(endian, count, index, name, triangles)), PYRAMID_V, PYRAMID_F)


def test_ply_point_cloud_and_empty_elements(tmp_path):
    content = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n"
        "property float y\nproperty float z\nelement face 0\n"
        "property list uchar int vertex_indices\nend_header\n"
    ).encode() + struct.pack("<6f", 1, 2, 3, 4, 5, 6)
    check(write(tmp_path, "p.ply", content), [[1, 2, 3], [4, 5, 6]], np.zeros((0, 3)))
    check(
        write(tmp_path, "q.ply", content.replace(b"element face 0\nproperty list uchar int vertex_indices\n", b"")),
        [[1, 2, 3], [4, 5, 6]],
        np.zeros((0, 3)),
    )


def test_ply_errors(tmp_path):
    data = ply_binary("little")
    with pytest.raises(MeshFormatError, match=r"^t\.ply: truncated: element 'face' expects 5 instances, found 4$"):
        load_mesh(write(tmp_path, "t.ply", data[: -8 * 2 - 10]))
    cut = data.index(b"end_header\n") + 11 + 22 + 2 + 30
    with pytest.raises(MeshFormatError, match=r"truncated: element 'vertex' expects 5 instances, found 1$"):
        load_mesh(write(tmp_path, "v.ply", data[:cut]))
    triangles = ply_binary("big", faces=PYRAMID_F.tolist())
    with pytest.raises(MeshFormatError, match=r"truncated: element 'edge' expects 2 instances, found 1$"):
        load_mesh(write(tmp_path, "e.ply", triangles[:-4]))
    bad = ply_binary("little", faces=[[0, 1, 2], [0, 2, 5]])
    with pytest.raises(MeshFormatError, match=r"^r\.ply: face 1: vertex index 5 out of range \(the mesh has 5"):
        load_mesh(write(tmp_path, "r.ply", bad))

    header = PLY_HEADER.format(fmt="ascii", count="uchar", index="int", name="vertex_indices", nfaces=5)
    with pytest.raises(MeshFormatError, match=r"^x\.ply: line 27: bad number 'x'$"):
        load_mesh(write(tmp_path, "x.ply", header + PLY_ASCII_BODY.replace("1 1 0 0.5", "1 x 0 0.5")))
    with pytest.raises(MeshFormatError, match=r"^i\.ply: line 32: face 2: vertex index 7 out of range"):
        load_mesh(write(tmp_path, "i.ply", header + PLY_ASCII_BODY.replace("3 3 1 2 4", "3 3 1 2 7")))
    with pytest.raises(MeshFormatError, match=r"^a\.ply: truncated: element 'face' expects 5 instances, found 3$"):
        load_mesh(write(tmp_path, "a.ply", header + PLY_ASCII_BODY.split("4 3 2 3 4")[0]))
    with pytest.raises(MeshFormatError, match=r"truncated: element 'edge' expects 2 instances, found 1$"):
        load_mesh(write(tmp_path, "a.ply", header + PLY_ASCII_BODY.rsplit("2 3", 1)[0]))

    with pytest.raises(MeshFormatError, match=r"^h\.ply: line 1: not a PLY file"):
        load_mesh(write(tmp_path, "h.ply", "OFF\n0 0 0\n"))
    with pytest.raises(MeshFormatError, match=r"^h\.ply: truncated header: no 'end_header'"):
        load_mesh(write(tmp_path, "h.ply", "ply\nformat ascii 1.0\nelement vertex 0\n"))
    with pytest.raises(MeshFormatError, match=r"^h\.ply: line 3: property line before any element"):
        load_mesh(write(tmp_path, "h.ply", "ply\nformat ascii 1.0\nproperty quad x\nend_header\n"))
    with pytest.raises(MeshFormatError, match=r"line 4: bad property line 'property quad x'"):
        load_mesh(write(tmp_path, "h.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n"))
    with pytest.raises(MeshFormatError, match=r"^h\.ply: no 'vertex' element"):
        load_mesh(write(tmp_path, "h.ply", "ply\nformat ascii 1.0\nend_header\n"))
    with pytest.raises(MeshFormatError, match=r"^h\.ply: element 'vertex' has no scalar property 'z'"):
        load_mesh(
            write(
                tmp_path,
                "h.ply",
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
            )
        )
    with pytest.raises(MeshFormatError, match=r"^h\.ply: line 2: unsupported format line 'format binary 1.0'"):
        load_mesh(write(tmp_path, "h.ply", "ply\nformat binary 1.0\nend_header\n"))
    with pytest.raises(MeshFormatError, match=r"^h\.ply: the header has no 'format' line"):
        load_mesh(write(tmp_path, "h.ply", "ply\nelement vertex 0\nend_header\n"))


# -------------------------------------------------------------- writers


@pytest.mark.parametrize("ext", [".off", ".obj", ".ply"])
def test_writers_round_trip_exactly(tmp_path, ext):
    rng = np.random.default_rng(7)
    vertices = rng.normal(size=(50, 3)) * 1e3
    vertices[0] = [1e-300, -0.0, 1 / 3]
    faces = rng.integers(0, 50, size=(80, 3))
    path = tmp_path / f"r{ext}"
    {".off": save_off, ".obj": save_obj, ".ply": save_ply}[ext](path, vertices, faces)
    check(path, vertices, faces)
    # quads stay quads
    quads = rng.integers(0, 50, size=(10, 4))
    {".off": save_off, ".obj": save_obj, ".ply": save_ply}[ext](str(path), vertices, quads)
    v, (indices, counts) = load_mesh_polygons(path)
    np.testing.assert_array_equal(indices, quads.ravel())
    np.testing.assert_array_equal(counts, np.full(10, 4))


def test_save_ply_colours_and_float32(tmp_path):
    path = tmp_path / "c.ply"
    colors = np.array([[1.0, 0.5, 0.0], [0.0, 0.0, 1.0], [0.2, 1.2, -1], [1, 1, 1], [0, 0, 0]])
    save_ply(path, PYRAMID_V, PYRAMID_F, colors=colors)
    data = path.read_bytes()
    header, body = data.split(b"end_header\n")
    assert header.startswith(b"ply\nformat binary_little_endian 1.0\n")
    assert b"property uchar red\nproperty uchar green\nproperty uchar blue\n" in header
    table = np.frombuffer(body, [("xyz", "<f8", 3), ("rgb", "u1", 3)], 5)
    np.testing.assert_array_equal(table["rgb"][:3], [[255, 128, 0], [0, 0, 255], [51, 255, 0]])
    check(path, PYRAMID_V, PYRAMID_F)

    rgba = np.full((5, 4), 200, dtype=np.uint8)
    save_ply(path, PYRAMID_V, PYRAMID_F, colors=rgba, dtype=np.float32)
    assert b"property float x" in path.read_bytes() and b"property uchar alpha" in path.read_bytes()
    check(path, PYRAMID_V, PYRAMID_F)  # exact in float32
    with pytest.raises(ValueError, match="colors"):
        save_ply(path, PYRAMID_V, PYRAMID_F, colors=rgba[:3])
    with pytest.raises(ValueError, match="face indices"):
        save_off(path, PYRAMID_V, PYRAMID_F + 5)


# -------------------------------------------------------------- general


def test_dispatch_and_error_type(tmp_path):
    path = write(tmp_path, "UPPER.OFF", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    assert load_mesh(path)[1].tolist() == [[0, 1, 2]]
    assert load_mesh(str(path))[1].tolist() == [[0, 1, 2]]
    with pytest.raises(MeshFormatError, match=r"^model\.xyz: unknown mesh format .\.xyz."):
        load_mesh(tmp_path / "model.xyz")
    with pytest.raises(MeshFormatError, match=r"^noext: unknown mesh format ''"):
        load_mesh(tmp_path / "noext")
    with pytest.raises(FileNotFoundError):
        load_mesh(tmp_path / "missing.obj")
    try:
        load_mesh(write(tmp_path, "l.obj", "v 0 0 0\nf 1 2 q\n"))
    except MeshFormatError as e:
        assert isinstance(e, ValueError)
        assert e.line == 2 and e.path == str(tmp_path / "l.obj")
        again = pickle.loads(pickle.dumps(e))
        assert str(again) == str(e) == "l.obj: line 2: bad vertex index 'q'" and again.line == 2


def test_triangulate_polygons():
    tris = triangulate_polygons([0, 1, 2, 3, 4, 5, 6, 7, 8, 9], [5, 3, 2])
    np.testing.assert_array_equal(tris, [[0, 1, 2], [0, 2, 3], [0, 3, 4], [5, 6, 7]])
    assert triangulate_polygons([], []).shape == (0, 3)


# ---------------------------------------------------------- real meshes


@pytest.mark.parametrize(
    "name, nv, nf, maxdim",
    [
        ("bimba_original.off", 8857, 17710, 1.0),
        ("armadillo.obj", 40002, 80000, 1.0),
        ("fandisk.obj", 6475, 12946, 5.24),
    ],
)
def test_real_meshes(name, nv, nf, maxdim):
    vertices, faces = load_mesh(real_mesh(name))
    assert vertices.shape == (nv, 3) and faces.shape == (nf, 3)
    assert faces.min() == 0 and faces.max() == nv - 1
    assert np.isfinite(vertices).all()
    assert np.ptp(vertices, axis=0).max() == pytest.approx(maxdim, rel=5e-3)
    # no degenerate triangles from a mis-parse
    assert (faces[:, 0] != faces[:, 1]).all() and (faces[:, 1] != faces[:, 2]).all()


def test_real_mesh_round_trip(tmp_path):
    vertices, faces = load_mesh(real_mesh("armadillo.obj"))
    for ext, save in [(".ply", save_ply), (".off", save_off)]:
        save(tmp_path / f"a{ext}", vertices, faces)
        check(tmp_path / f"a{ext}", vertices, faces)


def test_dragon_ascii_ply():
    """The scale test: 34 MB of ascii, about 1 s here (no 'slow' marker is registered)."""
    start = time.perf_counter()
    vertices, faces = load_mesh(real_mesh("dragon_vrip.ply"))
    elapsed = time.perf_counter() - start
    assert vertices.shape == (437645, 3) and faces.shape == (871414, 3)
    assert faces.min() == 0 and faces.max() == 437644
    np.testing.assert_allclose(vertices[0], [0.032027, 0.056575, -0.0503644])
    assert elapsed < 30, f"dragon took {elapsed:.1f} s: the ascii path is no longer vectorised"


def test_public_names_and_tables():
    from blender_addon import core
    from blender_addon.core import io

    for name in ("load_mesh", "MeshFormatError", "save_obj", "save_off", "save_ply"):
        assert getattr(core, name) is getattr(io, name)
    assert sorted(io.READERS) == sorted(io.WRITERS) == [".obj", ".off", ".ply", ".stl"]


def test_save_mesh_dispatches_by_extension(tmp_path):
    from blender_addon.core.io import save_mesh

    for ext in (".off", ".obj", ".ply", ".stl"):
        save_mesh(tmp_path / f"p{ext}", PYRAMID_V, PYRAMID_F)
        check(tmp_path / f"p{ext}", PYRAMID_V, PYRAMID_F)
    with pytest.raises(ValueError, match="unknown mesh format '.xyz'"):
        save_mesh(tmp_path / "p.xyz", PYRAMID_V, PYRAMID_F)
