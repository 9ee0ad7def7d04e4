"""Read and write meshes as numpy arrays: OFF, OBJ and PLY.

The readers return the vertices in file order as an (N, 3) float64 array and
the faces as an (M, 3) int64 array of 0-based vertex indices; polygons are
fan-triangulated, (v0, v1, v2), (v0, v2, v3), ..., and faces with fewer than
three vertices are dropped. ``load_mesh_polygons`` keeps the polygons.

Parsing is vectorised: a text body is tokenised and converted to numbers in
one go with numpy, and records are then picked out with index arithmetic.
Only irregular layouts (PLY elements whose list lengths vary, binary OFF with
mixed face sizes) walk the records in a Python loop, and only to find where
each record starts.

A file that cannot be parsed raises ``MeshFormatError`` (a ``ValueError``)
whose message names the file and the line (text) or the element and index
(binary) at fault. Face numbers in messages count from 0 in file order.
Geometry is not validated beyond what parsing needs, except that every face
index must name an existing vertex.

Pure numpy; no bpy.
"""

from __future__ import annotations

import os
import re
import struct
import warnings
from pathlib import Path

import numpy as np

__all__ = [
    "MeshFormatError",
    "load_mesh",
    "load_mesh_polygons",
    "triangulate_polygons",
    "save_off",
    "save_obj",
    "save_ply",
]


class MeshFormatError(ValueError):
    """A mesh file that cannot be parsed.

    ``path`` is the file, ``line`` the 1-based line at fault (text formats) or
    None, ``reason`` the message without the location prefix.
    """

    def __init__(self, path, reason, line=None):
        self.path = os.fspath(path)
        self.reason = reason
        self.line = line
        where = f"line {line}: " if line is not None else ""
        super().__init__(f"{Path(self.path).name}: {where}{reason}")

    def __reduce__(self):
        # The default reduce passes only the message back to __init__, which
        # would break the exception crossing a process pool.
        return (type(self), (self.path, self.reason, self.line))


class _Fail(Exception):
    """A parse error not yet tied to a file name (converted at the top level)."""

    def __init__(self, reason, line=None):
        super().__init__(reason)
        self.reason = reason
        self.line = line


class _BadToken(Exception):
    """Token ``index`` of a numeric section is not a number."""

    def __init__(self, index, text):
        super().__init__(index)
        self.index = index
        self.text = text


# --------------------------------------------------------------------- API


def load_mesh(path):
    """Read an OFF, OBJ or PLY file (chosen by extension, any case).

    Returns ``(vertices, faces)``: (N, 3) float64 in file order and (M, 3)
    int64 triangles. Raises MeshFormatError for a malformed file or an
    unknown extension, FileNotFoundError for a missing one.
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
    reader = _READERS.get(Path(path).suffix.lower())
    if reader is None:
        raise MeshFormatError(
            path, f"unknown mesh format {Path(path).suffix!r}: expected .off, .obj or .ply"
        )
    with open(path, "rb") as f:
        data = f.read()
    if not data or data.isspace():
        raise MeshFormatError(path, "empty file")
    try:
        vertices, indices, counts = reader(data)
    except _Fail as e:
        raise MeshFormatError(path, e.reason, e.line) from None
    keep = counts >= 3
    if not keep.all():
        indices = indices[np.repeat(keep, counts)]
        counts = counts[keep]
    vertices = np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3)
    return vertices, (indices.astype(np.int64, copy=False), counts.astype(np.int64, copy=False))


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
    second = _ranges(starts + 1, ntri)
    return np.stack([indices[apex], indices[second], indices[second + 1]], axis=1).reshape(-1, 3)


# ----------------------------------------------------------- tokenising


_WHITESPACE = np.zeros(256, dtype=bool)
_WHITESPACE[list(b" \t\n\r\x0b\x0c")] = True  # the set bytes.split() uses
_COMMENT = re.compile(rb"#[^\n]*")


def _ranges(begin, counts, step=1):
    """Concatenation of ``begin[i] + step * arange(counts[i])`` over i."""
    counts = np.asarray(counts, dtype=np.int64)
    local = np.arange(counts.sum(), dtype=np.int64) - np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(np.asarray(begin, dtype=np.int64), counts) + step * local


def _solid(buf):
    return ~_WHITESPACE[np.frombuffer(buf, dtype=np.uint8)]


def _token_bounds(buf):
    """Byte offsets where each token of ``buf`` starts and ends (as bytes.split() cuts)."""
    edge = np.diff(_solid(buf).view(np.int8), prepend=np.int8(0), append=np.int8(0))
    return np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)


def _count_tokens(buf):
    solid = _solid(buf)
    return int(np.count_nonzero(solid[1:] & ~solid[:-1])) + int(solid[:1].sum())


def _content_lines(buf, starts):
    """The lines of ``buf`` that hold tokens: first token index, token count, 0-based line.

    One binary search per line (not per token): ``starts`` is sorted.
    """
    newlines = np.flatnonzero(np.frombuffer(buf, dtype=np.uint8) == 10)
    edges = np.concatenate([[0], np.searchsorted(starts, newlines), [starts.size]])
    count = np.diff(edges)
    line = np.flatnonzero(count)
    return edges[line], count[line], line


def _line_of_token(first, lines, token):
    """Line of token ``token``, given the content lines' first tokens and lines."""
    return int(lines[np.searchsorted(first, token, side="right") - 1])


def _strip_comments(buf):
    return _COMMENT.sub(b"", buf) if b"#" in buf else buf


def _unify_newlines(buf):
    # Classic Mac files end lines with a bare CR; line numbers need LF.
    return buf.replace(b"\r", b"\n") if b"\n" not in buf and b"\r" in buf else buf


def _show(token):
    text = token.decode("latin-1") if isinstance(token, bytes) else str(token)
    return repr(text if len(text) <= 40 else text[:37] + "...")


def _number(value):
    """A parsed number as the file most likely spelt it, for messages."""
    value = float(value)
    return str(int(value)) if value.is_integer() else repr(value)


def _parse_floats(buf, ntokens):
    """All tokens of ``buf`` as float64; raises _BadToken for the first non-number."""
    try:
        with warnings.catch_warnings():
            # numpy 1.x warns and stops at a bad token, numpy 2.x raises.
            warnings.simplefilter("error", DeprecationWarning)
            values = np.fromstring(buf, dtype=np.float64, sep=" ")
        if values.size == ntokens:
            return values
    except (ValueError, DeprecationWarning):
        pass
    tokens = buf.split()
    try:
        return np.array(tokens, dtype=np.float64)
    except ValueError:
        pass
    for i, token in enumerate(tokens):
        try:
            float(token)
        except ValueError:
            raise _BadToken(i, token) from None
    return np.array([float(t) for t in tokens], dtype=np.float64)


def _integral(values):
    """Mask of the values that are exact integers usable as indices."""
    return (values == np.floor(values)) & (np.abs(values) < 2.0**53)


def _first_out_of_range(indices, counts, nv):
    """(face, index) of the first index outside [0, nv), or None."""
    bad = (indices < 0) | (indices >= nv)
    if not bad.any():
        return None
    j = int(np.argmax(bad))
    return int(np.searchsorted(np.cumsum(counts), j, side="right")), int(indices[j])


def _out_of_range(indices, counts, nv, lines=None):
    """Raise for the first face with an index outside [0, nv)."""
    bad = _first_out_of_range(indices, counts, nv)
    if bad is not None:
        face, value = bad
        raise _Fail(
            f"face {face}: vertex index {value} out of range (the mesh has {nv} vertices)",
            None if lines is None else int(lines[face]),
        )


# ------------------------------------------------------------------ OFF


_OFF_KEYWORD = re.compile(rb"(?:ST|C|N|4|n)*OFF")


def _read_off(data):
    """Geomview OFF and its [ST][C][N][4][n]OFF variants, text or binary."""
    ncoord, extra, binary, pos, header_lines, counts = _off_header(data)
    if binary:
        return _read_off_binary(data, pos, ncoord, extra)
    nv, nf = counts
    body = _strip_comments(data[pos:])
    starts, ends = _token_bounds(body)
    first, count, lines = _content_lines(body, starts)
    lines += header_lines + 1
    if first.size < nv:
        raise _Fail(f"truncated: expected {nv} vertices, found {first.size}")
    if first.size < nv + nf:
        raise _Fail(f"truncated: expected {nf} faces, found {first.size - nv}")
    ntok = int(first[nv + nf - 1] + count[nv + nf - 1]) if nv + nf else 0
    try:
        values = _parse_floats(body[: ends[ntok - 1]] if ntok else b"", ntok)
    except _BadToken as e:
        raise _Fail(f"bad number {_show(e.text)}", _line_of_token(first, lines, e.index)) from None

    short = np.flatnonzero(count[:nv] < ncoord)
    if short.size:
        i = int(short[0])
        raise _Fail(f"vertex {i}: expected {ncoord} coordinates, found {count[i]}", int(lines[i]))
    vertices = values[first[:nv, None] + np.arange(ncoord)]
    if ncoord == 4:
        with np.errstate(divide="ignore", invalid="ignore"):  # w = 0 is the core's problem
            vertices = vertices[:, :3] / vertices[:, 3:]

    ffirst, flines = first[nv : nv + nf], lines[nv : nv + nf]
    raw = values[ffirst]
    bad = np.flatnonzero(~_integral(raw) | (raw < 0))
    if bad.size:
        f = int(bad[0])
        raise _Fail(f"face {f}: bad vertex count {_show(_number(raw[f]))}", int(flines[f]))
    sizes = raw.astype(np.int64)
    short = np.flatnonzero(count[nv : nv + nf] - 1 < sizes)
    if short.size:
        f = int(short[0])
        raise _Fail(
            f"face {f}: expected {sizes[f]} vertex indices, found {count[nv + f] - 1}", int(flines[f])
        )
    raw = values[_ranges(ffirst + 1, sizes)]
    bad = np.flatnonzero(~_integral(raw))
    if bad.size:
        f = int(np.searchsorted(np.cumsum(sizes), bad[0], side="right"))
        raise _Fail(f"face {f}: bad vertex index {_show(_number(raw[bad[0]]))}", int(flines[f]))
    indices = raw.astype(np.int64)
    _out_of_range(indices, sizes, nv, flines)
    return vertices, indices, sizes


def _off_int(token, what, line):
    try:
        value = int(token)
    except ValueError:
        raise _Fail(f"bad {what} {_show(token)}", line) from None
    if value < 0:
        raise _Fail(f"bad {what} {_show(token)}", line)
    return value


def _off_header(data):
    """Parse the OFF header line by line (it is short; the body is not).

    Returns (coordinates per vertex, extra binary floats per vertex, binary?,
    offset of the body, lines before the body, (nv, nf) for text files).
    """
    pos = line = 0
    prefix = None
    dim_pending = False
    while pos < len(data):
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        line += 1
        words = data[pos:end].split(b"#", 1)[0].split()
        pos = end + 1
        if not words:
            continue
        if prefix is None:
            # The keyword is optional in Geomview's spec; a bare count line is accepted.
            if _OFF_KEYWORD.fullmatch(words[0]):
                prefix, words = words[0][:-3], words[1:]
                dim_pending = b"n" in prefix
            else:
                prefix = b""
        if dim_pending and words:
            dim = _off_int(words.pop(0), "dimension", line)
            if dim != 3:
                raise _Fail(f"unsupported dimension {dim}: only 3-D OFF is read", line)
            dim_pending = False
        if dim_pending:
            continue
        ncoord = 4 if b"4" in prefix else 3
        if words and words[0] == b"BINARY":
            extra = 3 * (b"N" in prefix) + 4 * (b"C" in prefix) + 2 * (b"ST" in prefix)
            return ncoord, extra, True, pos, line, None
        if not words:
            continue
        if len(words) not in (2, 3):
            raise _Fail("expected 'vertex_count face_count edge_count' after the OFF keyword", line)
        nv = _off_int(words[0], "vertex count", line)
        nf = _off_int(words[1], "face count", line)
        return ncoord, 0, False, pos, line, (nv, nf)
    raise _Fail("truncated: no vertex and face counts in the header")


def _read_off_binary(data, pos, ncoord, extra):
    """Binary OFF: big-endian int32 counts, float32 vertex rows, int32 face records.

    A face record is ``n, i_1..i_n, k, colour_1..colour_k``, all 4-byte words.
    """
    if len(data) - pos < 12:
        raise _Fail("truncated binary OFF header")
    nv, nf, _ = struct.unpack_from(">3i", data, pos)
    pos += 12
    if nv < 0 or nf < 0:
        raise _Fail(f"bad binary OFF counts {nv} {nf}")
    row = 4 * (ncoord + extra)
    if len(data) - pos < nv * row:
        raise _Fail(f"truncated: expected {nv} vertices, found {(len(data) - pos) // row}")
    vertices = np.frombuffer(data, ">f4", nv * (ncoord + extra), pos).reshape(nv, -1)[:, :ncoord]
    vertices = vertices.astype(np.float64)
    if ncoord == 4:
        with np.errstate(divide="ignore", invalid="ignore"):  # w = 0 is the core's problem
            vertices = vertices[:, :3] / vertices[:, 3:]
    pos += nv * row
    words = np.frombuffer(data, ">i4", (len(data) - pos) // 4, pos).astype(np.int64)

    # Usually every record has the same size: check that in one go.
    if nf and words.size >= 2 and 0 <= words[0] < words.size - 1:
        n0 = int(words[0])
        length = n0 + 2 + int(words[n0 + 1])
        if length >= n0 + 2 and nf * length <= words.size:
            block = words[: nf * length].reshape(nf, length)
            if (block[:, 0] == n0).all() and (block[:, n0 + 1] == block[0, n0 + 1]).all():
                indices = block[:, 1 : n0 + 1].ravel()
                sizes = np.full(nf, n0, dtype=np.int64)
                _out_of_range(indices, sizes, nv)
                return vertices, indices, sizes
    starts = np.empty(nf, dtype=np.int64)
    sizes = np.empty(nf, dtype=np.int64)
    w, p = words.tolist(), 0
    for f in range(nf):
        if p >= len(w) or w[p] < 0 or p + w[p] + 2 > len(w) or w[p + w[p] + 1] < 0:
            raise _Fail(f"truncated: expected {nf} faces, found {f}")
        starts[f], sizes[f] = p + 1, w[p]
        p += w[p] + 2 + w[p + w[p] + 1]
    if p > len(w):
        raise _Fail(f"truncated: expected {nf} faces, found {nf - 1}")
    indices = words[_ranges(starts, sizes)]
    _out_of_range(indices, sizes, nv)
    return vertices, indices, sizes


# ------------------------------------------------------------------ OBJ


_CONTINUATION = re.compile(rb"\\\r?\n")
_AFTER_SLASH = re.compile(rb"(?<=\S)/\S*")  # v/vt/vn -> v


def _read_obj(data):
    """Wavefront OBJ: ``v`` and ``f`` statements; every other statement is ignored."""
    data = _unify_newlines(data)
    physical = None  # physical line where each logical line starts, when lines were joined
    if _CONTINUATION.search(data):
        a = np.frombuffer(data, dtype=np.uint8)
        nl = np.flatnonzero(a == 10)
        before = a[np.maximum(nl - 1, 0)]
        joined = (nl > 0) & (before == 92)
        joined |= (nl > 1) & (before == 13) & (a[np.maximum(nl - 2, 0)] == 92)
        physical = np.concatenate([[1], np.flatnonzero(~joined) + 2])
        data = _CONTINUATION.sub(b" ", data)
    data = _strip_comments(data)
    if b"/" in data:
        data = _AFTER_SLASH.sub(b"", data)

    starts, ends = _token_bounds(data)
    first, count, logical = _content_lines(data, starts)
    lines = physical[logical] if physical is not None else logical + 1
    a = np.frombuffer(data, dtype=np.uint8)
    one_letter = (ends[first] - starts[first]) == 1
    keyword = a[starts[first]]
    is_vertex = one_letter & (keyword == ord("v"))
    is_face = one_letter & (keyword == ord("f"))
    short = np.flatnonzero(is_vertex & (count < 4))
    if short.size:
        i = int(short[0])
        raise _Fail(f"vertex needs 3 coordinates, found {count[i] - 1}", int(lines[i]))

    # Blank every byte but the arguments of v and f lines, then parse the
    # whole buffer as numbers in one call: line k's arguments follow in order.
    kept = np.flatnonzero(is_vertex | is_face)
    arity = count[kept] - 1
    mark = np.zeros(a.size + 1, dtype=np.int8)
    mark[ends[first[kept]]] += 1
    mark[ends[first[kept] + count[kept] - 1]] -= 1
    inside = np.cumsum(mark[:-1], dtype=np.int8).view(bool)
    numbers = np.where(inside, a, np.uint8(32)).tobytes()
    offset = np.cumsum(arity) - arity

    def kept_line(token):
        return int(lines[kept[np.searchsorted(offset, token, side="right") - 1]])

    try:
        values = _parse_floats(numbers, int(arity.sum()))
    except _BadToken as e:
        what = "coordinate" if is_vertex[kept[np.searchsorted(offset, e.index, side="right") - 1]] else "index"
        raise _Fail(f"bad vertex {what} {_show(e.text)}", kept_line(e.index)) from None

    vk = is_vertex[kept]
    vertices = values[offset[vk, None] + np.arange(3)]
    nv = vertices.shape[0]
    sizes = arity[~vk]
    picked = _ranges(offset[~vk], sizes)
    raw = values[picked]
    bad = np.flatnonzero(~_integral(raw) | (raw == 0))
    if bad.size:
        j = int(picked[bad[0]])
        raise _Fail(f"bad vertex index {_show(_number(values[j]))}", kept_line(j))
    raw = raw.astype(np.int64)
    # Negative indices count back from the last vertex defined above the face.
    defined = np.repeat(np.cumsum(vk)[~vk], sizes)
    indices = np.where(raw > 0, raw - 1, defined + raw)
    bad = np.flatnonzero((indices < 0) | (indices >= nv))
    if bad.size:
        j = int(bad[0])
        known = f"{nv} vertices" if raw[j] > 0 else f"{defined[j]} vertices defined above"
        raise _Fail(f"vertex index {raw[j]} out of range ({known})", kept_line(int(picked[j])))
    return vertices, indices, sizes


# ------------------------------------------------------------------ PLY


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
    "int64": "i8", "uint64": "u8",
}
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_END_HEADER = re.compile(rb"(?:^|\n)end_header[ \t\r]*(?:\n|\Z)")
_FACE_LISTS = ("vertex_indices", "vertex_index")


class _Element:
    """A PLY element: name, instance count, properties as (name, type, count type or None)."""

    def __init__(self, name, count):
        self.name, self.count, self.props = name, count, []

    def lists(self):
        """Positions of the list properties among the properties."""
        return [i for i, p in enumerate(self.props) if p[2] is not None]

    def sizes(self, endian):
        """Size of each property in bytes (binary) or tokens (ascii); for a list, (count, item)."""
        if endian is None:
            return [(1, 1) if p[2] is not None else 1 for p in self.props]
        return [
            (np.dtype(p[2]).itemsize, np.dtype(p[1]).itemsize) if p[2] is not None
            else np.dtype(p[1]).itemsize
            for p in self.props
        ]


def _read_ply(data):
    """Stanford PLY, ascii or binary of either byte order."""
    endian, elements, pos, header_lines = _ply_header(data)
    vertex = next((e for e in elements if e.name == "vertex"), None)
    if vertex is None:
        raise _Fail("no 'vertex' element in the header")
    scalars = {p[0] for p in vertex.props if p[2] is None}
    for axis in "xyz":
        if axis not in scalars:
            raise _Fail(f"element 'vertex' has no scalar property '{axis}'")
    face = next((e for e in elements if e.name == "face"), None)
    face_list = None
    if face is not None:
        face_list = next((p[0] for p in face.props if p[0] in _FACE_LISTS and p[2] is not None), None)
        if face_list is None:
            raise _Fail("element 'face' has no list property 'vertex_indices'")

    body = data[pos:]
    reader = _PlyAscii(body, header_lines) if endian is None else _PlyBinary(body, endian)
    at, found = 0, {}
    for element in elements:
        wanted = {"vertex": ("x", "y", "z"), "face": (face_list,)}.get(element.name, ())
        if element.name in found:
            wanted = ()  # a repeated element name: the first one is the mesh
        found.setdefault(element.name, {})
        at, fields = _ply_element(reader, element, at, wanted)
        found[element.name].update(fields)
    vertices = np.stack([found["vertex"][k].astype(np.float64) for k in "xyz"], axis=1)
    if face is None:
        return vertices, np.zeros(0, np.int64), np.zeros(0, np.int64)

    values, sizes, starts = found["face"][face_list]
    if values.dtype.kind == "f":
        bad = np.flatnonzero(~_integral(values))
        if bad.size:
            f = int(np.searchsorted(np.cumsum(sizes), bad[0], side="right"))
            raise reader.fail(f"face {f}: bad vertex index {_number(values[bad[0]])}", starts[f])
    indices = values.astype(np.int64)
    bad = _first_out_of_range(indices, sizes, vertices.shape[0])
    if bad is not None:
        f, value = bad
        raise reader.fail(
            f"face {f}: vertex index {value} out of range (the mesh has {vertices.shape[0]} vertices)",
            starts[f],
        )
    return vertices, indices, sizes


def _ply_header(data):
    """Parse the header: (byte order, None for ascii; elements; body offset; header lines)."""
    if not re.match(rb"ply[ \t\r]*\n", data):
        raise _Fail("not a PLY file: the first line is not 'ply'", 1)
    end = _END_HEADER.search(data)
    if end is None:
        raise _Fail("truncated header: no 'end_header' line")
    text = data[: end.end()].decode("latin-1")
    endian, format_seen, elements = None, False, []
    for number, line in enumerate(text.split("\n")[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        key = words[0]
        if key == "end_header":
            break
        if key == "format":
            if len(words) < 2 or words[1] not in _PLY_FORMATS:
                raise _Fail(f"unsupported format line {_show(line.strip())}", number)
            endian, format_seen = _PLY_FORMATS[words[1]], True
        elif key == "element" and len(words) == 3:
            count = int(words[2]) if words[2].isdigit() else -1
            if count < 0:
                raise _Fail(f"bad element count {_show(words[2])}", number)
            elements.append(_Element(words[1], count))
        elif key == "property" and not elements:
            raise _Fail("property line before any element line", number)
        elif key == "property":
            if len(words) == 5 and words[1] == "list":
                ctype, itype = _PLY_TYPES.get(words[2]), _PLY_TYPES.get(words[3])
                if ctype is None or itype is None or ctype[0] == "f":
                    raise _Fail(f"bad list property types {_show(words[2])} {_show(words[3])}", number)
                elements[-1].props.append((words[4], itype, ctype))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1].props.append((words[2], _PLY_TYPES[words[1]], None))
            else:
                raise _Fail(f"bad property line {_show(line.strip())}", number)
        else:
            raise _Fail(f"bad header line {_show(line.strip())}", number)
    if not format_seen:
        raise _Fail("the header has no 'format' line")
    return endian, elements, end.end(), text.count("\n")


def _ply_element(reader, element, pos, wanted):
    """Read (or skip) one element from offset ``pos`` of the body.

    Returns the offset after it and {property: values} for the ``wanted``
    properties, a list property giving (flat values, lengths, instance starts).
    """
    sizes, lists, n = element.sizes(reader.endian), element.lists(), element.count
    if not lists:
        _walk(element, sizes, reader, pos, reader.limit)  # raises if truncated
        return reader.uniform(element, sizes, pos, np.zeros(0, np.int64), wanted)
    if n:
        # Most files repeat the first instance's list lengths: try that layout at once.
        first = _walk(element, sizes, reader, pos, reader.limit, 1)[1][0]
        uniform = reader.uniform(element, sizes, pos, first, wanted)
        if uniform is not None:
            return uniform
    starts, counts, end = _walk(element, sizes, reader, pos, reader.limit)
    offsets = _offsets(sizes, lists, starts, counts)
    fields = {}
    for i, (name, code, ctype) in enumerate(element.props):
        if name not in wanted:
            continue
        if ctype is None:
            fields[name] = reader.gather(offsets[i], code, 1)
        else:
            c = np.ascontiguousarray(counts[:, lists.index(i)])
            items = _ranges(offsets[i] + sizes[i][0], c, sizes[i][1])
            fields[name] = (reader.gather(items, code, sizes[i][1]), c, starts)
    return end, fields


def _walk(element, sizes, reader, pos, limit, n=None):
    """Start of every instance and length of every list, one instance at a time.

    The fallback for elements whose lists vary in length: each start depends
    on the lengths before it, which no vectorised formula gives.
    """
    n = element.count if n is None else n
    lists = element.lists()
    plan, gap = [], 0
    for i, s in enumerate(sizes):
        if i in lists:
            plan.append((gap, s[0], s[1]))
            gap = 0
        else:
            gap += s
    if not plan:
        if pos + n * gap > limit:
            raise _truncated(element, (limit - pos) // max(gap, 1))
        return pos + gap * np.arange(n, dtype=np.int64), np.zeros((n, 0), np.int64), pos + n * gap
    read_count = reader.counter(element)
    starts = np.empty(n, dtype=np.int64)
    counts = np.empty((n, len(plan)), dtype=np.int64)
    for i in range(n):
        starts[i] = pos
        for j, (skip, csize, isize) in enumerate(plan):
            pos += skip
            if pos + csize > limit:
                raise _truncated(element, i)
            c = read_count(pos, i, j)
            counts[i, j] = c
            pos += csize + c * isize
        pos += gap
        if pos > limit:
            raise _truncated(element, i)
    return starts, counts, pos


def _truncated(element, found):
    return _Fail(f"truncated: element '{element.name}' expects {element.count} instances, found {found}")


def _offsets(sizes, lists, starts, counts):
    """Offset of every property of every instance (of its count, for a list)."""
    off = np.array(starts, dtype=np.int64)
    result = []
    for i, s in enumerate(sizes):
        result.append(off.copy())
        off += s[0] + counts[:, lists.index(i)] * s[1] if i in lists else s
    return result


class _PlyAscii:
    """Ascii PLY body: the whole body parsed as numbers at once; offsets count tokens."""

    endian = None

    def __init__(self, body, header_lines):
        self.body, self.header_lines = body, header_lines
        try:
            self.values = _parse_floats(body, _count_tokens(body))
        except _BadToken as e:
            raise _Fail(f"bad number {_show(e.text)}", self._line(e.index)) from None
        self.limit = self.values.size

    def _line(self, token):
        starts, _ = _token_bounds(self.body)
        if token >= starts.size:
            return None
        return self.header_lines + 1 + self.body.count(b"\n", 0, int(starts[token]))

    def fail(self, reason, token):
        return _Fail(reason, self._line(int(token)))

    def counter(self, element):
        """A function (offset, instance, list number) -> list length, checked."""
        values = self.values

        def count(pos, instance, j):
            c = float(values[pos])
            if not c.is_integer() or c < 0:
                raise self.fail(f"element '{element.name}' index {instance}: bad list length {_number(c)}", pos)
            return int(c)

        return count

    def gather(self, offsets, code, size):
        return self.values[offsets]

    def uniform(self, element, sizes, pos, first, wanted):
        """Read the element as an (n, length) block if every instance has the lengths ``first``."""
        n, lists = element.count, element.lists()
        length = len(sizes) + int(first.sum())
        if pos + n * length > self.values.size:
            return None
        block = self.values[pos : pos + n * length].reshape(n, length)
        columns = _offsets(sizes, lists, [0], first[None, :])
        if not all((block[:, columns[i][0]] == first[j]).all() for j, i in enumerate(lists)):
            return None
        starts = pos + length * np.arange(n, dtype=np.int64)
        fields = {}
        for i, (name, _, ctype) in enumerate(element.props):
            o = int(columns[i][0])
            if name in wanted and ctype is None:
                fields[name] = block[:, o].copy()
            elif name in wanted:
                c = int(first[lists.index(i)])
                fields[name] = (block[:, o + 1 : o + 1 + c].ravel(), np.full(n, c, np.int64), starts)
        return pos + n * length, fields


class _PlyBinary:
    """Binary PLY body: fixed layouts through a structured dtype; offsets count bytes."""

    def __init__(self, body, endian):
        self.body, self.endian = body, endian
        self.limit = len(body)
        self.u8 = np.frombuffer(body, dtype=np.uint8)

    def fail(self, reason, offset):
        return _Fail(reason)

    def _dtype(self, code):
        return np.dtype(self.endian + code)

    def counter(self, element):
        """A function (offset, instance, list number) -> list length, checked."""
        body = self.body
        unpack = [struct.Struct(self.endian + np.dtype(element.props[i][2]).char).unpack_from
                  for i in element.lists()]

        def count(pos, instance, j):
            c = unpack[j](body, pos)[0]
            if c < 0:
                raise _Fail(f"element '{element.name}' index {instance}: negative list length {c}")
            return c

        return count

    def gather(self, offsets, code, size):
        dtype = self._dtype(code)
        raw = self.u8[offsets[:, None] + np.arange(dtype.itemsize)]
        return raw.view(dtype)[:, 0].astype(dtype.newbyteorder("="))

    def uniform(self, element, sizes, pos, first, wanted):
        """Read the element with one np.frombuffer if every instance has the lengths ``first``."""
        n, lists = element.count, element.lists()
        fields = []
        for i, (_, code, ctype) in enumerate(element.props):
            if ctype is None:
                fields.append((f"p{i}", self._dtype(code)))
            else:
                c = int(first[lists.index(i)])
                fields += [(f"c{i}", self._dtype(ctype)), (f"p{i}", self._dtype(code), (c,))]
        record = np.dtype(fields)
        if pos + n * record.itemsize > len(self.body):
            return None
        table = np.frombuffer(self.body, record, n, pos)
        if not all((table[f"c{i}"] == first[j]).all() for j, i in enumerate(lists)):
            return None
        starts = pos + record.itemsize * np.arange(n, dtype=np.int64)
        out = {}
        for i, (name, _, ctype) in enumerate(element.props):
            if name in wanted:
                column = table[f"p{i}"]
                column = column.astype(column.dtype.newbyteorder("="))
                if ctype is None:
                    out[name] = column
                else:
                    out[name] = (column.reshape(-1), np.full(n, column.shape[1], np.int64), starts)
        return pos + n * record.itemsize, out


# --------------------------------------------------------------- writers


def _check_mesh(vertices, faces):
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


def _write_rows(f, row_format, rows, chunk=100_000):
    """Write ``row_format % row`` for each row; %-formatting a chunk at a time stays in C."""
    for start in range(0, len(rows), chunk):
        block = rows[start : start + chunk]
        f.write((row_format * len(block)) % tuple(block.ravel().tolist()))


def save_off(path, vertices, faces):
    """Write an ascii OFF file; floats are written with round-trip precision."""
    vertices, faces = _check_mesh(vertices, faces)
    k = faces.shape[1]
    with open(path, "w", encoding="ascii", newline="\n") as f:
        f.write(f"OFF\n{len(vertices)} {len(faces)} 0\n")
        _write_rows(f, "%r %r %r\n", vertices)
        _write_rows(f, f"{k}" + " %d" * k + "\n", faces)


def save_obj(path, vertices, faces):
    """Write a Wavefront OBJ file (``v`` and ``f`` lines, 1-based indices)."""
    vertices, faces = _check_mesh(vertices, faces)
    with open(path, "w", encoding="ascii", newline="\n") as f:
        _write_rows(f, "v %r %r %r\n", vertices)
        _write_rows(f, "f" + " %d" * faces.shape[1] + "\n", faces + 1)


def save_ply(path, vertices, faces, colors=None, *, dtype=np.float64):
    """Write a binary little-endian PLY file, optionally with per-vertex colours.

    ``colors``: (N, 3) or (N, 4) RGB(A); floats are taken in [0, 1], integers
    in [0, 255]; stored as uchar red/green/blue[/alpha], as MeshLab reads them.
    ``dtype``: float64 (exact round trip) or float32 for the coordinates.
    """
    vertices, faces = _check_mesh(vertices, faces)
    n, k = len(vertices), faces.shape[1]
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be float32 or float64, got {dtype}")
    if k > 255:
        raise ValueError("faces with more than 255 vertices cannot be stored with a uchar count")
    fields = [(axis, dtype.newbyteorder("<")) for axis in "xyz"]
    if colors is not None:
        colors = np.asarray(colors)
        if colors.shape not in ((n, 3), (n, 4)):
            raise ValueError(f"colors must be (N, 3) or (N, 4) with N = {n}, got {colors.shape}")
        if colors.dtype.kind == "f":
            colors = np.round(colors * 255.0)
        colors = np.clip(colors, 0, 255).astype(np.uint8)
        fields += [(c, "u1") for c in ("red", "green", "blue", "alpha")[: colors.shape[1]]]
    table = np.empty(n, dtype=fields)
    for j, axis in enumerate("xyz"):
        table[axis] = vertices[:, j]
    if colors is not None:
        for j, c in enumerate(("red", "green", "blue", "alpha")[: colors.shape[1]]):
            table[c] = colors[:, j]
    polys = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", (k,))])
    polys["n"] = k
    polys["v"] = faces
    if len(vertices) >= 2**31:
        raise ValueError("too many vertices for int32 face indices")
    kind = "float" if dtype == np.float32 else "double"
    header = ["ply", "format binary_little_endian 1.0", "comment written by blender_addon.core.io",
              f"element vertex {n}"]
    header += [f"property {kind} {axis}" for axis in "xyz"]
    if colors is not None:
        header += [f"property uchar {c}" for c in ("red", "green", "blue", "alpha")[: colors.shape[1]]]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header", ""]
    with open(path, "wb") as f:
        f.write("\n".join(header).encode("ascii"))
        f.write(table.tobytes())
        f.write(polys.tobytes())


_READERS = {".off": _read_off, ".obj": _read_obj, ".ply": _read_ply}
