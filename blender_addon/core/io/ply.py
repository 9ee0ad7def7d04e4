"""Stanford PLY, ascii or binary of either byte order.

The mesh is the first ``vertex`` element (scalar ``x``, ``y``, ``z``) and the
first ``face`` element (list ``vertex_indices`` or ``vertex_index``); every
other element and property is skipped. Two properties of one element with
the same name are refused (which is the mesh's would be a guess). The body must be exactly as long as
the header says: a binary body with bytes left over, or an ascii one with
numbers left over, was written with other types or counts than declared,
and is refused rather than read as something else.
"""

from __future__ import annotations

import re

import numpy as np

from .errors import Fail
from .ply_body import PlyAscii, PlyBinary, read_element
from .text import ascii_int, first_out_of_range, integral, number, show, strip_bom
from .writing import check_mesh, write_rows

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
    "int64": "i8",
    "uint64": "u8",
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
            (np.dtype(p[2]).itemsize, np.dtype(p[1]).itemsize) if p[2] is not None else np.dtype(p[1]).itemsize
            for p in self.props
        ]


def read_ply(data):
    """(vertices, flat indices, polygon sizes) of a PLY file's bytes."""
    data = strip_bom(data)
    endian, elements, pos, header_lines = _ply_header(data)
    vertex = next((e for e in elements if e.name == "vertex"), None)
    if vertex is None:
        raise Fail("no 'vertex' element in the header")
    scalars = {p[0] for p in vertex.props if p[2] is None}
    for axis in "xyz":
        if axis not in scalars:
            raise Fail(f"element 'vertex' has no scalar property '{axis}'")
    face = next((e for e in elements if e.name == "face"), None)
    face_list = None
    if face is not None:
        face_list = next((p[0] for p in face.props if p[0] in _FACE_LISTS and p[2] is not None), None)
        if face_list is None:
            raise Fail("element 'face' has no list property 'vertex_indices'")

    body = data[pos:]
    reader = PlyAscii(body, header_lines) if endian is None else PlyBinary(body, endian)
    at, found = 0, {}
    for element in elements:
        wanted = {"vertex": ("x", "y", "z"), "face": (face_list,)}.get(element.name, ())
        if element.name in found:
            wanted = ()  # a repeated element name: the first one is the mesh
        found.setdefault(element.name, {})
        at, fields = read_element(reader, element, at, wanted)
        found[element.name].update(fields)
    reader.check_end(at)
    with np.errstate(invalid="ignore"):  # a signalling NaN: refused as non-finite later
        vertices = np.stack([found["vertex"][k].astype(np.float64) for k in "xyz"], axis=1)
    if face is None:
        return vertices, np.zeros(0, np.int64), np.zeros(0, np.int64)

    values, sizes, starts = found["face"][face_list]
    if values.dtype.kind == "f":
        bad = np.flatnonzero(~integral(values))
        if bad.size:
            f = int(np.searchsorted(np.cumsum(sizes), bad[0], side="right"))
            raise reader.fail(f"face {f}: bad vertex index {number(values[bad[0]])}", starts[f])
    indices = values.astype(np.int64)
    if values.dtype == np.uint64:
        indices[values > np.iinfo(np.int64).max] = -1  # out of range, not wrapped into it
    bad = first_out_of_range(indices, sizes, vertices.shape[0])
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
        raise Fail("not a PLY file: the first line is not 'ply'", 1)
    end = _END_HEADER.search(data)
    if end is None:
        raise Fail("truncated header: no 'end_header' line")
    text = data[: end.end()].decode("latin-1")
    endian, format_seen, elements = None, False, []
    for number_, line in enumerate(text.split("\n")[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        key = words[0]
        if key == "end_header":
            break
        if key == "format":
            if len(words) < 2 or words[1] not in _PLY_FORMATS:
                raise Fail(f"unsupported format line {show(line.strip())}", number_)
            endian, format_seen = _PLY_FORMATS[words[1]], True
        elif key == "element" and len(words) == 3:
            count = ascii_int(words[2])
            if count is None:
                raise Fail(f"bad element count {show(words[2])}", number_)
            elements.append(_Element(words[1], count))
        elif key == "property" and not elements:
            raise Fail("property line before any element line", number_)
        elif key == "property":
            name = words[-1] if len(words) in (3, 5) else None
            if name is not None and any(p[0] == name for p in elements[-1].props):
                # Which one is the mesh's would be a guess (the last one won: a
                # reversed winding, another axis): refused.
                raise Fail(f"element '{elements[-1].name}' has two properties named {show(name)}", number_)
            if len(words) == 5 and words[1] == "list":
                ctype, itype = _PLY_TYPES.get(words[2]), _PLY_TYPES.get(words[3])
                if ctype is None or itype is None or ctype[0] == "f":
                    raise Fail(f"bad list property types {show(words[2])} {show(words[3])}", number_)
                elements[-1].props.append((words[4], itype, ctype))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1].props.append((words[2], _PLY_TYPES[words[1]], None))
            else:
                raise Fail(f"bad property line {show(line.strip())}", number_)
        else:
            raise Fail(f"bad header line {show(line.strip())}", number_)
    if not format_seen:
        raise Fail("the header has no 'format' line")
    return endian, elements, end.end(), text.count("\n")


_COLOUR_NAMES = ("red", "green", "blue", "alpha")


def save_ply(path, vertices, faces, colors=None, *, dtype=np.float64, encoding="binary_little_endian"):
    """Write a PLY file, optionally with per-vertex colours.

    ``colors``: (N, 3) or (N, 4) RGB(A); floats are taken in [0, 1], integers
    in [0, 255]; stored as uchar red/green/blue[/alpha], as MeshLab reads them.
    ``dtype``: float64 (exact round trip) or float32 for the coordinates.
    ``encoding``: 'binary_little_endian' (the default), 'binary_big_endian'
    or 'ascii' (floats written with round-trip precision).
    """
    vertices, faces = check_mesh(vertices, faces)
    n, k = len(vertices), faces.shape[1]
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be float32 or float64, got {dtype}")
    if encoding not in _PLY_FORMATS:
        raise ValueError(f"encoding must be one of {sorted(_PLY_FORMATS)}, got {encoding!r}")
    if k > 255:
        raise ValueError("faces with more than 255 vertices cannot be stored with a uchar count")
    if n >= 2**31:
        raise ValueError("too many vertices for int32 face indices")
    if colors is not None:
        colors = np.asarray(colors)
        if colors.shape not in ((n, 3), (n, 4)):
            raise ValueError(f"colors must be (N, 3) or (N, 4) with N = {n}, got {colors.shape}")
        if colors.dtype.kind == "f":
            colors = np.round(colors * 255.0)
        colors = np.clip(colors, 0, 255).astype(np.uint8)
    names = _COLOUR_NAMES[: 0 if colors is None else colors.shape[1]]
    kind = "float" if dtype == np.float32 else "double"
    header = ["ply", f"format {encoding} 1.0", "comment written by blender_addon.core.io", f"element vertex {n}"]
    header += [f"property {kind} {axis}" for axis in "xyz"]
    header += [f"property uchar {c}" for c in names]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header", ""]
    if encoding == "ascii":
        coords = vertices.astype(dtype).astype(np.float64)
        with open(path, "w", encoding="ascii", newline="\n") as f:
            f.write("\n".join(header))
            rows = coords if colors is None else np.concatenate([coords, colors], axis=1).astype(object)
            write_rows(f, "%r %r %r" + " %d" * len(names) + "\n", rows)
            write_rows(f, f"{k}" + " %d" * k + "\n", faces)
        return
    order = _PLY_FORMATS[encoding]
    fields = [(axis, dtype.newbyteorder(order)) for axis in "xyz"] + [(c, "u1") for c in names]
    table = np.empty(n, dtype=fields)
    for j, axis in enumerate("xyz"):
        table[axis] = vertices[:, j]
    for j, c in enumerate(names):
        table[c] = colors[:, j]
    polys = np.empty(len(faces), dtype=[("n", "u1"), ("v", order + "i4", (k,))])
    polys["n"] = k
    polys["v"] = faces
    with open(path, "wb") as f:
        f.write("\n".join(header).encode("ascii"))
        f.write(table.tobytes())
        f.write(polys.tobytes())
