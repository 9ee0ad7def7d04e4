"""Hostile and inconsistent files: each is read right or refused with a
MeshFormatError naming the file, in memory bounded by the file's size."""

import os
import re
import struct
import threading
import tracemalloc

import numpy as np
import pytest

from blender_addon.core.io import MeshFormatError, load_mesh, load_mesh_polygons

TRIANGLE_OFF = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"


def write(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode("latin-1"))
    return path


def refused(path, pattern):
    """Load ``path``, expecting a MeshFormatError that names it and matches ``pattern``."""
    with pytest.raises(MeshFormatError, match=pattern) as info:
        load_mesh(path)
    assert str(info.value).startswith(path.name + ": ")
    return info.value


def peak_bytes(function):
    """Peak traced allocation while ``function`` runs (numpy reports to tracemalloc)."""
    tracemalloc.start()
    try:
        function()
    except MeshFormatError:
        pass
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    return peak


PLY_HEAD = "ply\nformat {fmt} 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\n"


# ------------------------------------------------ headers that claim too much


@pytest.mark.parametrize(
    "extra",
    [
        "element junk 1000000000\n",  # no properties at all
        "element junk 1000000000\nproperty uchar a\n",
        "element face 1000000000000\nproperty list uchar int vertex_indices\n",  # 10^12
        "element face 1000000000000000000000000000000\nproperty list uchar int vertex_indices\n",  # 10^30
        "element face 4294967295\nproperty list uint64 int vertex_indices\n",
    ],
)
@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_huge_element_counts_are_checked_against_the_body_before_allocating(tmp_path, fmt, extra):
    head = PLY_HEAD.format(fmt=fmt, nv=3) + extra + "end_header\n"
    if fmt == "ascii":
        body = b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
    else:
        e = "<" if "little" in fmt else ">"
        body = struct.pack(e + "9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack(e + "B3i", 3, 0, 1, 2)
    path = write(tmp_path, "big.ply", head.encode() + body)
    if extra.startswith("element junk 1000000000\n"):
        # an element of no properties takes no room however many: the face after it is read
        peak = peak_bytes(lambda: load_mesh(path))
    else:
        peak = peak_bytes(lambda: refused(path, "truncated|after the elements|bad list length"))
    assert peak < 1_000_000 + 64 * path.stat().st_size


def test_huge_vertex_counts_in_ply_and_off(tmp_path):
    for fmt in ("ascii", "binary_little_endian"):
        path = write(tmp_path, "v.ply", PLY_HEAD.format(fmt=fmt, nv=10**15) + "end_header\n0 0 0\n")
        assert peak_bytes(lambda p=path: refused(p, r"truncated: element 'vertex' expects 10+ instances")) < 2**20
    path = write(tmp_path, "v.off", "OFF\n1000000000000 1 0\n0 0 0\n")
    refused(path, "truncated: expected 1000000000000 vertices, found 1")
    # binary OFF: the face count is bounded by the words left before anything is allocated
    body = struct.pack(">3i", 3, 2**31 - 1, 0) + struct.pack(">9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
    path = write(tmp_path, "b.off", b"OFF BINARY\n" + body + struct.pack(">5i", 3, 0, 1, 2, 0))
    assert peak_bytes(lambda: refused(path, r"truncated: expected 2147483647 faces")) < 2**20


@pytest.mark.parametrize("length", ["1e300", "1e30", "4294967296", "-1", "2.5", "nan"])
def test_absurd_ascii_list_lengths(tmp_path, length):
    head = PLY_HEAD.format(fmt="ascii", nv=3) + "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    path = write(tmp_path, "l.ply", head + f"0 0 0\n1 0 0\n0 1 0\n{length} 0 1 2\n")
    refused(path, r"line 13: (element 'face' index 0: bad list length|bad number)")


# ---------------------------------------------- the wrong exception, no name


@pytest.mark.parametrize("count", ["\u00b2", "\u0661", "1_0", "+-3", "0x10", "1e3", "3.0"])
def test_element_and_off_counts_take_ascii_digits_only(tmp_path, count):
    # str.isdigit() accepts '²' (one byte in latin-1); int() takes Arabic digits and '1_0'
    for encoding in ("utf-8", "latin-1"):
        try:
            count.encode(encoding)
        except UnicodeEncodeError:
            continue
        head = PLY_HEAD.format(fmt="ascii", nv=count)
        refused(write(tmp_path, "c.ply", (head + "end_header\n0 0 0\n").encode(encoding)), r"line 3: bad element count")
        refused(write(tmp_path, "c.off", f"OFF\n{count} 0 0\n0 0 0\n".encode(encoding)), r"line 2: bad vertex count")


@pytest.mark.parametrize("token", ["1_0", "nan", "inf", "-Infinity", "1/2", "0x1p3", "\u0661", "1e5e3", "1-2", "--1"])
def test_numbers_follow_a_strict_ascii_grammar(tmp_path, token):
    refused(
        write(tmp_path, "v.obj", f"v {token} 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".encode()),
        r"^v\.obj: line 1: bad vertex coordinate",
    )
    refused(
        write(tmp_path, "v.off", TRIANGLE_OFF.replace("1 0 0", f"{token} 0 0").encode("utf-8")),
        r"^v\.off: line 4: bad number",
    )
    ply = PLY_HEAD.format(fmt="ascii", nv=1) + f"end_header\n{token} 0 0\n"
    refused(write(tmp_path, "v.ply", ply.encode("utf-8")), r"^v\.ply: line 8: bad number")


def test_non_finite_binary_coordinates_are_refused(tmp_path):
    head = PLY_HEAD.format(fmt="binary_little_endian", nv=2) + "end_header\n"
    path = write(tmp_path, "n.ply", head.encode() + struct.pack("<6f", 0, 0, 0, 1, float("nan"), 0))
    refused(path, r"^n\.ply: vertex 1: non-finite coordinate")
    refused(write(tmp_path, "w.off", "4OFF\n3 1 0\n0 0 0 1\n1 0 0 0\n0 1 0 1\n3 0 1 2\n"), r"vertex 1: non-finite")


def test_obj_vertex_indices_beyond_int64_are_refused(tmp_path):
    refused(write(tmp_path, "i.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 1e300\n"), r"line 4: bad vertex index")
    refused(
        write(tmp_path, "j.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999999\n"),
        r"line 4: bad vertex index",
    )


# ------------------------------------------------- read right or refuse


def test_obj_with_a_utf8_bom_keeps_its_first_vertex(tmp_path):
    path = write(tmp_path, "bom.obj", b"\xef\xbb\xbfv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    vertices, faces = load_mesh(path)
    np.testing.assert_array_equal(vertices, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(faces, [[0, 1, 2]])
    for name, text in [
        ("bom.off", TRIANGLE_OFF),
        ("bom.ply", PLY_HEAD.format(fmt="ascii", nv=3) + "end_header\n0 0 0\n1 0 0\n0 1 0\n"),
    ]:
        vertices, _ = load_mesh(write(tmp_path, name, b"\xef\xbb\xbf" + text.encode()))
        assert vertices.shape == (3, 3)


def test_obj_slashes_only_in_faces(tmp_path):
    refused(
        write(tmp_path, "s.obj", "v 1/2 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
        r"^s\.obj: line 1: bad vertex coordinate '1/2'$",
    )
    refused(write(tmp_path, "t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 /2 3\n"), r"line 4: bad vertex index '/2'")
    # a slash in a vertex line is named even when faces have slashes too
    refused(
        write(tmp_path, "u.obj", "v 0 0 0\nv 1 0 0\nf 1/1 2/2 3/3\nv 0 1/5 0\n"), r"line 4: bad vertex coordinate '1/5'"
    )


@pytest.mark.parametrize("index_type", ["int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64"])
@pytest.mark.parametrize("count_type", ["uchar", "char", "ushort", "int", "int64", "uint64"])
@pytest.mark.parametrize("e", ["<", ">"])
def test_binary_ply_list_types_of_every_size_in_both_byte_orders(tmp_path, e, count_type, index_type):
    codes = {
        "uchar": "B",
        "char": "b",
        "ushort": "H",
        "int": "i",
        "int64": "q",
        "uint64": "Q",
        "int8": "b",
        "uint8": "B",
        "int16": "h",
        "uint16": "H",
        "int32": "i",
        "uint32": "I",
    }
    fmt = "binary_little_endian" if e == "<" else "binary_big_endian"
    head = PLY_HEAD.format(fmt=fmt, nv=4) + (
        f"element face 2\nproperty list {count_type} {index_type} vertex_indices\nend_header\n"
    )
    body = struct.pack(e + "12f", 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0)
    body += struct.pack(e + codes[count_type] + 3 * codes[index_type], 3, 0, 1, 2)
    body += struct.pack(e + codes[count_type] + 4 * codes[index_type], 4, 0, 2, 3, 1)  # varying lengths
    _, faces = load_mesh(write(tmp_path, "t.ply", head.encode() + body))
    np.testing.assert_array_equal(faces, [[0, 1, 2], [0, 2, 3], [0, 3, 1]])


def test_binary_ply_body_longer_or_shorter_than_declared(tmp_path):
    head = PLY_HEAD.format(fmt="binary_little_endian", nv=3) + (
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
    good = head.encode() + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack("<B3i", 3, 0, 1, 2)
    assert load_mesh(write(tmp_path, "g.ply", good))[1].tolist() == [[0, 1, 2]]
    refused(write(tmp_path, "long.ply", good + b"\n"), r"^long\.ply: 1 bytes after the elements")
    refused(write(tmp_path, "short.ply", good[:-1]), r"truncated: element 'face'")
    # declared float, written as double: the body is longer than the header says
    double = head.encode() + struct.pack("<9d", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack("<B3i", 3, 0, 1, 2)
    refused(write(tmp_path, "d.ply", double), r"after the elements|truncated|out of range|list length")
    ascii_head = PLY_HEAD.format(fmt="ascii", nv=3) + "end_header\n"
    refused(
        write(tmp_path, "a.ply", ascii_head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
        r"^a\.ply: line 11: 4 numbers after the elements",
    )


def test_off_counts_must_match_the_body(tmp_path):
    # '2 1 0' with three vertex lines: the third would be read as a face and
    # the face as trailing junk. Refused: guessing would read another mesh.
    refused(write(tmp_path, "o.off", "OFF\n2 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"), r"^o\.off: line (5|6): ")
    refused(
        write(tmp_path, "m.off", TRIANGLE_OFF + "3 0 1 2\n"),
        r"^m\.off: line 7: more lines than the header declares \(3 vertices, 1 faces\)",
    )
    refused(
        write(tmp_path, "c.off", TRIANGLE_OFF.replace("3 0 1 2", "3 0 1 2 1 1")),
        r"line 6: face 0: 3 vertex indices and 2 more numbers",
    )
    # comments and blank lines after the faces are fine, and so is a colour
    coloured = TRIANGLE_OFF.replace("3 0 1 2", "3 0 1 2 0.5 0.5 0.5") + "\n# end\n\n"
    _, faces = load_mesh(write(tmp_path, "k.off", coloured))
    assert faces.tolist() == [[0, 1, 2]]


def test_binary_off_trailing_words_are_refused(tmp_path):
    body = (
        struct.pack(">3i", 3, 1, 0) + struct.pack(">9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack(">5i", 3, 0, 1, 2, 0)
    )
    assert load_mesh(write(tmp_path, "b.off", b"OFF BINARY\n" + body))[1].tolist() == [[0, 1, 2]]
    refused(write(tmp_path, "c.off", b"OFF BINARY\n" + body + struct.pack(">i", 7)), r"4 bytes after the 1 faces")
    refused(write(tmp_path, "d.off", b"OFF BINARY\n" + body + b"\n"), r"not whole 4-byte words")


def test_coordinates_are_float64_in_file_order(tmp_path):
    text = "v 0.1 1e-310 -2.5e300\nv 3 4 5\nv 0.30000000000000004 0 1\nf 3 2 1\n"
    vertices, faces = load_mesh(write(tmp_path, "p.obj", text))
    assert vertices.dtype == np.float64
    np.testing.assert_array_equal(vertices, [[0.1, 1e-310, -2.5e300], [3, 4, 5], [0.30000000000000004, 0, 1]])
    assert faces.tolist() == [[2, 1, 0]]


# ------------------------------------------------------- special files


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "x.obj"
    os.mkfifo(fifo)
    result = []
    worker = threading.Thread(target=lambda: result.append(_error_of(fifo)), daemon=True)
    worker.start()
    worker.join(5)
    assert not worker.is_alive(), "load_mesh blocked on a FIFO"
    assert result and "x.obj: not a regular file" in result[0]


def _error_of(path):
    try:
        load_mesh(path)
    except MeshFormatError as e:
        return str(e)
    return "loaded"


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero on this system")
def test_links_to_devices_and_directories_are_refused(tmp_path):
    link = tmp_path / "z.obj"
    link.symlink_to("/dev/zero")
    refused(link, r"^z\.obj: not a regular file$")
    folder = tmp_path / "d.ply"
    folder.mkdir()
    refused(folder, r"^d\.ply: not a regular file$")
    # a link to a regular file is read
    target = write(tmp_path, "t.off", TRIANGLE_OFF)
    (tmp_path / "l.off").symlink_to(target)
    assert load_mesh(tmp_path / "l.off")[1].tolist() == [[0, 1, 2]]


def test_polygons_of_a_bom_obj(tmp_path):
    path = write(tmp_path, "q.obj", b"\xef\xbb\xbfv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    _, (indices, counts) = load_mesh_polygons(path)
    assert indices.tolist() == [0, 1, 2, 3] and counts.tolist() == [4]


def test_a_nul_in_the_name_is_a_format_error(tmp_path):
    with pytest.raises(MeshFormatError, match=r"bad file name"):
        load_mesh(str(tmp_path / "a\0b.obj"))


@pytest.mark.parametrize(
    "bad, shown",
    [(np.inf, "inf"), (-np.inf, "-inf"), (np.nan, "nan"), (1e30, "1e+30"), (2.0**63, "9.223372036854776e+18")],
)
def test_float_face_indices_are_shown_as_given_not_as_int64_minimum(bad, shown):
    """Issue 20: an infinite index printed as -9223372036854775808 (the cast's value)."""
    from blender_addon.core.mesh import MeshError, validate_mesh

    faces = np.array([[0, 1, 2], [0, 1, bad]])
    with pytest.raises(MeshError, match=r"face 1 has vertex indices \[0, 1, %s\]" % re.escape(shown)) as info:
        validate_mesh(np.eye(3), faces)
    assert "-9223372036854775808" not in str(info.value)
