"""Geomview OFF and its [ST][C][N][4][n]OFF variants, text or binary.

A text file is read exactly as its header declares: ``nv`` vertex lines,
then ``nf`` face lines, and nothing after them but blank lines and comments.
A face line holds its vertex count, the indices, and an optional colour (a
colour-map index, RGB or RGBA: 0, 1, 3 or 4 numbers). Anything else means
the counts and the body disagree, and guessing which one is wrong would
read some other mesh than the one the writer meant: the file is refused.
"""

from __future__ import annotations

import re
import struct

import numpy as np

from .errors import BadToken, Fail
from .text import (
    ascii_int,
    content_lines,
    integral,
    line_of_token,
    number,
    out_of_range,
    parse_floats,
    ranges,
    show,
    strip_bom,
    strip_comments,
    token_bounds,
)
from .writing import check_mesh, write_rows

_OFF_KEYWORD = re.compile(rb"(?:ST|C|N|4|n)*OFF")
_COLOUR_SIZES = np.array([0, 1, 3, 4])


def read_off(data):
    """(vertices, flat indices, polygon sizes) of an OFF file's bytes."""
    data = strip_bom(data)
    ncoord, extra, binary, pos, header_lines, counts = _off_header(data)
    if binary:
        return _read_off_binary(data, pos, ncoord, extra)
    nv, nf = counts
    body = strip_comments(data[pos:])
    starts, ends = token_bounds(body)
    first, count, lines = content_lines(body, starts)
    lines += header_lines + 1
    if first.size < nv:
        raise Fail(f"truncated: expected {nv} vertices, found {first.size}")
    if first.size < nv + nf:
        raise Fail(f"truncated: expected {nf} faces, found {first.size - nv}")
    if first.size > nv + nf:
        raise Fail(f"more lines than the header declares ({nv} vertices, {nf} faces)", int(lines[nv + nf]))
    ntok = int(first[-1] + count[-1]) if nv + nf else 0
    try:
        values = parse_floats(body[: ends[ntok - 1]] if ntok else b"", ntok)
    except BadToken as e:
        raise Fail(f"bad number {show(e.text)}", line_of_token(first, lines, e.index)) from None

    short = np.flatnonzero(count[:nv] < ncoord)
    if short.size:
        i = int(short[0])
        raise Fail(f"vertex {i}: expected {ncoord} coordinates, found {count[i]}", int(lines[i]))
    vertices = values[first[:nv, None] + np.arange(ncoord)]
    if ncoord == 4:
        with np.errstate(divide="ignore", invalid="ignore"):  # w = 0 is refused as non-finite
            vertices = vertices[:, :3] / vertices[:, 3:]

    ffirst, flines, fcount = first[nv:], lines[nv:], count[nv:]
    raw = values[ffirst]
    bad = np.flatnonzero(~integral(raw) | (raw < 0))
    if bad.size:
        f = int(bad[0])
        raise Fail(f"face {f}: bad vertex count {show(number(raw[f]))}", int(flines[f]))
    sizes = raw.astype(np.int64)
    rest = fcount - 1 - sizes
    bad = np.flatnonzero(~np.isin(rest, _COLOUR_SIZES))
    if bad.size:
        f = int(bad[0])
        if rest[f] < 0:
            reason = f"expected {sizes[f]} vertex indices, found {fcount[f] - 1}"
        else:
            reason = f"{sizes[f]} vertex indices and {rest[f]} more numbers (a colour is 1, 3 or 4)"
        raise Fail(f"face {f}: {reason}", int(flines[f]))
    raw = values[ranges(ffirst + 1, sizes)]
    bad = np.flatnonzero(~integral(raw))
    if bad.size:
        f = int(np.searchsorted(np.cumsum(sizes), bad[0], side="right"))
        raise Fail(f"face {f}: bad vertex index {show(number(raw[bad[0]]))}", int(flines[f]))
    indices = raw.astype(np.int64)
    out_of_range(indices, sizes, nv, flines)
    return vertices, indices, sizes


def _off_int(token, what, line):
    value = ascii_int(token)
    if value is None:
        raise Fail(f"bad {what} {show(token)}", line)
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
                raise Fail(f"unsupported dimension {dim}: only 3-D OFF is read", line)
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
            raise Fail("expected 'vertex_count face_count edge_count' after the OFF keyword", line)
        nv = _off_int(words[0], "vertex count", line)
        nf = _off_int(words[1], "face count", line)
        if len(words) == 3:
            _off_int(words[2], "edge count", line)
        return ncoord, 0, False, pos, line, (nv, nf)
    raise Fail("truncated: no vertex and face counts in the header")


def _read_off_binary(data, pos, ncoord, extra):
    """Binary OFF: big-endian int32 counts, float32 vertex rows, int32 face records.

    A face record is ``n, i_1..i_n, k, colour_1..colour_k``, all 4-byte words,
    and the records must end where the file does.
    """
    if len(data) - pos < 12:
        raise Fail("truncated binary OFF header")
    nv, nf, _ = struct.unpack_from(">3i", data, pos)
    pos += 12
    if nv < 0 or nf < 0:
        raise Fail(f"bad binary OFF counts {nv} {nf}")
    row = 4 * (ncoord + extra)
    if len(data) - pos < nv * row:
        raise Fail(f"truncated: expected {nv} vertices, found {(len(data) - pos) // row}")
    vertices = np.frombuffer(data, ">f4", nv * (ncoord + extra), pos).reshape(nv, ncoord + extra)[:, :ncoord]
    with np.errstate(invalid="ignore"):  # a signalling NaN: refused as non-finite later
        vertices = vertices.astype(np.float64)
    if ncoord == 4:
        with np.errstate(divide="ignore", invalid="ignore"):  # w = 0 is refused as non-finite
            vertices = vertices[:, :3] / vertices[:, 3:]
    pos += nv * row
    if (len(data) - pos) % 4:
        raise Fail(f"the face records are not whole 4-byte words ({len(data) - pos} bytes)")
    words = np.frombuffer(data, ">i4", (len(data) - pos) // 4, pos).astype(np.int64)
    # Each record holds at least its two counts: bound nf before allocating for it.
    if 2 * nf > words.size:
        raise Fail(f"truncated: expected {nf} faces, the file has room for {words.size // 2}")

    # Usually every record has the same size: check that in one go.
    if nf and 0 <= words[0] < words.size - 1:
        n0 = int(words[0])
        length = n0 + 2 + int(words[n0 + 1])
        if length >= n0 + 2 and nf * length == words.size:
            block = words.reshape(nf, length)
            if (block[:, 0] == n0).all() and (block[:, n0 + 1] == block[0, n0 + 1]).all():
                indices = block[:, 1 : n0 + 1].ravel()
                sizes = np.full(nf, n0, dtype=np.int64)
                out_of_range(indices, sizes, nv)
                return vertices, indices, sizes
    starts = np.empty(nf, dtype=np.int64)
    sizes = np.empty(nf, dtype=np.int64)
    w, p = words.tolist(), 0
    for f in range(nf):
        if p >= len(w) or w[p] < 0 or p + w[p] + 2 > len(w) or w[p + w[p] + 1] < 0:
            raise Fail(f"truncated: expected {nf} faces, found {f}")
        starts[f], sizes[f] = p + 1, w[p]
        p += w[p] + 2 + w[p + w[p] + 1]
    if p > len(w):
        raise Fail(f"truncated: expected {nf} faces, found {nf - 1}")
    if p < len(w):
        raise Fail(f"{4 * (len(w) - p)} bytes after the {nf} faces the header declares")
    indices = words[ranges(starts, sizes)]
    out_of_range(indices, sizes, nv)
    return vertices, indices, sizes


def save_off(path, vertices, faces):
    """Write an ascii OFF file; floats are written with round-trip precision."""
    vertices, faces = check_mesh(vertices, faces)
    k = faces.shape[1]
    with open(path, "w", encoding="ascii", newline="\n") as f:
        f.write(f"OFF\n{len(vertices)} {len(faces)} 0\n")
        write_rows(f, "%r %r %r\n", vertices)
        write_rows(f, f"{k}" + " %d" * k + "\n", faces)
