"""Wavefront OBJ: ``v`` and ``f`` statements; every other statement is ignored.

A ``v`` line's first three numbers are the position (a fourth ``w`` or an
RGB colour after it is ignored); an ``f`` line's tokens are ``v``, ``v/vt``,
``v//vn`` or ``v/vt/vn``, of which only ``v`` is kept, 1-based, or negative
to count back from the last vertex defined above the face.
"""

from __future__ import annotations

import re

import numpy as np

from .errors import BadToken, Fail
from .text import (
    arguments_only,
    content_lines,
    integral,
    number,
    parse_floats,
    ranges,
    show,
    strip_bom,
    strip_comments,
    token_bounds,
    unify_newlines,
)
from .writing import check_mesh, write_rows

_CONTINUATION = re.compile(rb"\\\r?\n")


def _join_continued_lines(data):
    """Join lines ending in a backslash; returns the data and, when lines were
    joined, the physical line where each logical line starts."""
    if not _CONTINUATION.search(data):
        return data, None
    a = np.frombuffer(data, dtype=np.uint8)
    nl = np.flatnonzero(a == 10)
    before = a[np.maximum(nl - 1, 0)]
    joined = (nl > 0) & (before == 92)
    joined |= (nl > 1) & (before == 13) & (a[np.maximum(nl - 2, 0)] == 92)
    physical = np.concatenate([[1], np.flatnonzero(~joined) + 2])
    return _CONTINUATION.sub(b" ", data), physical


def _blank_after_slash(numbers, starts, ends, face_tokens):
    """Blank the ``/vt/vn`` of each face token in place; returns the first face
    token that starts with a slash (no vertex index at all), or None."""
    slash = np.flatnonzero(numbers == 47)
    if not slash.size:
        return None
    token = np.searchsorted(starts, slash, side="right") - 1
    token, first = np.unique(token, return_index=True)
    # A '/' in a vertex line stays, for the number parser to name it.
    in_face = np.isin(token, face_tokens)
    token, slash = token[in_face], slash[first][in_face]
    at_start = np.flatnonzero(slash == starts[token])
    if at_start.size:
        return int(token[at_start[0]])
    mark = np.zeros(numbers.size + 1, dtype=np.int8)
    mark[slash] += 1
    mark[ends[token]] -= 1
    numbers[np.cumsum(mark[:-1], dtype=np.int8).view(bool)] = 32
    return None


def read_obj(data):
    """(vertices, flat indices, polygon sizes) of an OBJ file's bytes."""
    data, physical = _join_continued_lines(unify_newlines(strip_bom(data)))
    data = strip_comments(data)

    starts, ends = token_bounds(data)
    first, count, logical = content_lines(data, starts)
    lines = physical[logical] if physical is not None else logical + 1
    a = np.frombuffer(data, dtype=np.uint8)
    one_letter = (ends[first] - starts[first]) == 1
    keyword = a[starts[first]]
    is_vertex = one_letter & (keyword == ord("v"))
    is_face = one_letter & (keyword == ord("f"))
    short = np.flatnonzero(is_vertex & (count < 4))
    if short.size:
        i = int(short[0])
        raise Fail(f"vertex needs 3 coordinates, found {count[i] - 1}", int(lines[i]))

    kept = np.flatnonzero(is_vertex | is_face)
    arity = count[kept] - 1
    offset = np.cumsum(arity) - arity

    def kept_line(token):
        return int(lines[kept[np.searchsorted(offset, token, side="right") - 1]])

    numbers = arguments_only(a, starts, ends, first, count, kept)
    faces = kept[is_face[kept]]
    face_tokens = ranges(first[faces] + 1, count[faces] - 1)
    leading = _blank_after_slash(numbers, starts, ends, face_tokens)
    if leading is not None:
        line = int(lines[np.searchsorted(first, leading, side="right") - 1])
        raise Fail(f"bad vertex index {show(data[starts[leading] : ends[leading]])}", line)
    try:
        values = parse_floats(numbers.tobytes(), int(arity.sum()))
    except BadToken as e:
        what = "coordinate" if is_vertex[kept[np.searchsorted(offset, e.index, side="right") - 1]] else "index"
        raise Fail(f"bad vertex {what} {show(e.text)}", kept_line(e.index)) from None

    vk = is_vertex[kept]
    vertices = values[offset[vk, None] + np.arange(3)]
    nv = vertices.shape[0]
    sizes = arity[~vk]
    picked = ranges(offset[~vk], sizes)
    raw = values[picked]
    bad = np.flatnonzero(~integral(raw) | (raw == 0))
    if bad.size:
        j = int(picked[bad[0]])
        raise Fail(f"bad vertex index {show(number(values[j]))}", kept_line(j))
    raw = raw.astype(np.int64)
    # Negative indices count back from the last vertex defined above the face.
    defined = np.repeat(np.cumsum(vk)[~vk], sizes)
    indices = np.where(raw > 0, raw - 1, defined + raw)
    bad = np.flatnonzero((indices < 0) | (indices >= nv))
    if bad.size:
        j = int(bad[0])
        known = f"{nv} vertices" if raw[j] > 0 else f"{defined[j]} vertices defined above"
        raise Fail(f"vertex index {raw[j]} out of range ({known})", kept_line(int(picked[j])))
    return vertices, indices, sizes


def save_obj(path, vertices, faces):
    """Write a Wavefront OBJ file (``v`` and ``f`` lines, 1-based indices)."""
    vertices, faces = check_mesh(vertices, faces)
    with open(path, "w", encoding="ascii", newline="\n") as f:
        write_rows(f, "v %r %r %r\n", vertices)
        write_rows(f, "f" + " %d" * faces.shape[1] + "\n", faces + 1)
