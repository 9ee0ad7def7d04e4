"""STL, binary and ascii.

An STL file is a list of triangles, each with its own three corners: it has
no shared vertices. The reader merges corners whose coordinates are exactly
equal (as numbers: 0.0 and -0.0 are one vertex), so that the mesh is one
connected surface, as the roughness needs. The vertices are numbered in
the order of their first appearance in the file, so per-vertex outputs for
an STL follow that merged order, not the 3·M corners of the file.

Binary or ascii is decided by size, not by the word ``solid`` (binary
headers often start with it): a file of exactly 84 + 50·n bytes, where n is
the triangle count at offset 80, is binary. A file of another size that
starts with ``solid`` but holds a NUL byte (which ascii STL never does) is a
binary STL of the wrong size, and refused as such. Binary STL stores float32.
"""

from __future__ import annotations

import numpy as np

from .errors import BadToken, Fail
from .text import (
    arguments_only,
    content_lines,
    parse_floats,
    show,
    strip_bom,
    token_bounds,
    unify_newlines,
)
from .writing import check_mesh, write_rows

_BINARY = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
# One facet, line by line, between 'solid' and 'endsolid' lines.
_FACET = (b"facet", b"outer", b"vertex", b"vertex", b"vertex", b"endloop", b"endfacet")
_ARITY = {b"facet": (2, 5), b"outer": (2, 2), b"vertex": (4, 4), b"endloop": (1, 1), b"endfacet": (1, 1)}


def read_stl(data):
    """(vertices, flat indices, polygon sizes) of an STL file's bytes."""
    if len(data) >= 84:
        n = int(np.frombuffer(data, "<u4", 1, 80)[0])
        if len(data) == 84 + 50 * n:
            corners = np.frombuffer(data, _BINARY, n, 84)["corners"].reshape(-1, 3)
            with np.errstate(invalid="ignore"):  # a signalling NaN: refused as non-finite later
                return merge_corners(corners.astype(np.float64))
    text = strip_bom(data)
    size = f"84 + 50 * {n} = {84 + 50 * n}" if len(data) >= 84 else "at least 84"
    if not text.lstrip().startswith(b"solid"):
        raise Fail(
            f"neither ascii STL (no 'solid' at the start) nor binary STL "
            f"({len(data)} bytes where the triangle count says {size})"
        )
    if len(data) >= 84 and b"\0" in data:
        # Ascii STL never holds a NUL; a binary header that starts with
        # 'solid' would otherwise read as one ascii line, an empty mesh.
        raise Fail(
            f"binary STL (its header starts with 'solid' but it holds NUL bytes) of the wrong size: "
            f"{len(data)} bytes where the triangle count at byte 80 says {size}"
        )
    return merge_corners(_read_ascii(unify_newlines(text)))


def _keyword_codes(a, starts, ends, first):
    """The first token of each content line, as an index into _FACET's words or -1."""
    words = sorted(set(_FACET) | {b"solid", b"endsolid"})
    code = np.full(first.size, -1, dtype=np.int64)
    length = ends[first] - starts[first]
    for k, word in enumerate(words):
        match = length == len(word)
        for i, byte in enumerate(word):
            match &= a[np.minimum(starts[first] + i, a.size - 1)] == byte
        code[match] = k
    return code, words


def _read_ascii(data):
    """The 3·M corners of an ascii STL, checked facet by facet."""
    starts, ends = token_bounds(data)
    first, count, lines = content_lines(data, starts)
    lines = lines + 1
    a = np.frombuffer(data, dtype=np.uint8)
    code, words = _keyword_codes(a, starts, ends, first)
    unknown = np.flatnonzero(code < 0)
    if unknown.size:
        i = int(unknown[0])
        raise Fail(f"unknown ascii STL keyword {show(data[starts[first[i]] : ends[first[i]]])}", int(lines[i]))
    solid = np.isin(code, [words.index(b"solid"), words.index(b"endsolid")])
    body = np.flatnonzero(~solid)
    pattern = np.array([words.index(w) for w in _FACET])
    nfacet = -(-body.size // len(_FACET))
    expected = np.resize(pattern, nfacet * len(_FACET))
    got = np.full(expected.size, -1)
    got[: body.size] = code[body]
    wrong = np.flatnonzero(got != expected)
    if wrong.size:
        j = int(wrong[0])
        want = _FACET[j % len(_FACET)].decode()
        if j >= body.size:
            raise Fail(f"truncated: the last facet has no line '{want}'")
        raise Fail(f"expected a line '{want}'", int(lines[body[j]]))
    for word, (low, high) in _ARITY.items():
        rows = body[code[body] == words.index(word)]
        bad = np.flatnonzero((count[rows] < low) | (count[rows] > high))
        if bad.size:
            i = int(rows[bad[0]])
            raise Fail(f"a '{word.decode()}' line with {count[i] - 1} values", int(lines[i]))
    kept = body[code[body] == words.index(b"vertex")]
    numbers = arguments_only(a, starts, ends, first, count, kept)
    try:
        values = parse_floats(numbers.tobytes(), 3 * kept.size)
    except BadToken as e:
        raise Fail(f"bad vertex coordinate {show(e.text)}", int(lines[kept[e.index // 3]])) from None
    return values.reshape(-1, 3)


def merge_corners(corners):
    """One vertex per distinct coordinate triple, numbered by first appearance.

    Returns (vertices, flat indices, sizes) for the triangles of ``corners``
    (3·M rows). Non-finite corners are kept as they are, for the caller to
    refuse by position.
    """
    m = corners.shape[0]
    if m == 0:
        return corners.reshape(0, 3), np.zeros(0, np.int64), np.zeros(0, np.int64)
    order = np.lexsort(corners.T[::-1])
    ordered = corners[order]
    # Compare as numbers (not bytes), so that 0.0 and -0.0 meet.
    new = np.ones(m, dtype=bool)
    new[1:] = (ordered[1:] != ordered[:-1]).any(axis=1)
    group = np.cumsum(new) - 1
    # Number the groups by the first corner that belongs to each.
    first = np.full(int(group[-1]) + 1, m, dtype=np.int64)
    np.minimum.at(first, group, order)
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    indices = np.empty(m, dtype=np.int64)
    indices[order] = rank[group]
    vertices = corners[np.sort(first)]
    return vertices, indices, np.full(m // 3, 3, dtype=np.int64)


def _triangles(faces):
    """Fan triangles of (M, k) faces: STL holds triangles only."""
    k = faces.shape[1]
    if k == 3:
        return faces
    fans = [faces[:, [0, j, j + 1]] for j in range(1, k - 1)]
    return np.stack(fans, axis=1).reshape(-1, 3)


def save_stl(path, vertices, faces, *, ascii=False):
    """Write an STL file: binary (float32, the default) or ascii (round-trip precision).

    Polygons are fan-triangulated; facet normals are the triangles' unit
    normals (zero for a degenerate triangle).
    """
    vertices, faces = check_mesh(vertices, faces)
    corners = vertices[_triangles(faces)]
    with np.errstate(all="ignore"):  # readers ignore the normals: overflow costs nothing
        normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.where((length > 0) & np.isfinite(length), normal / length, 0.0)
        normal = np.where(np.isfinite(normal), normal, 0.0)
    if ascii:
        rows = np.concatenate([normal, corners.reshape(-1, 9)], axis=1)
        facet = "facet normal %r %r %r\n outer loop\n" + "  vertex %r %r %r\n" * 3 + " endloop\nendfacet\n"
        with open(path, "w", encoding="ascii", newline="\n") as f:
            f.write("solid mesh\n")
            write_rows(f, facet, rows)
            f.write("endsolid mesh\n")
        return
    table = np.zeros(len(corners), dtype=_BINARY)
    table["normal"] = normal
    table["corners"] = corners
    header = b"binary STL written by blender_addon.core.io".ljust(80, b" ")
    with open(path, "wb") as f:
        f.write(header + np.uint32(len(corners)).astype("<u4").tobytes() + table.tobytes())
