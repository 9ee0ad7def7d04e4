"""Tokenising text bodies with numpy, a strict number grammar, shared checks.

A text body is cut into tokens exactly where ``bytes.split()`` would cut it,
and a numeric section is converted in one call. Only on an error does the
code look at tokens one at a time, to name the bad one.
"""

from __future__ import annotations

import re
import warnings

import numpy as np

from .errors import BadToken, Fail

WHITESPACE = np.zeros(256, dtype=bool)
WHITESPACE[list(b" \t\n\r\x0b\x0c")] = True  # the set bytes.split() uses

# A number is written with ASCII digits, sign, point and exponent only.
# float() alone is too lenient: it takes '1_0', 'nan', 'infinity' and
# non-ASCII digits, none of which a mesh writer produces.
NUMBER_BYTE = np.zeros(256, dtype=bool)
NUMBER_BYTE[list(b"0123456789+-.eE")] = True
_NUMBER_OR_SPACE = NUMBER_BYTE | WHITESPACE
_NUMBER_OR_SPACE_BYTES = bytes(np.flatnonzero(_NUMBER_OR_SPACE).astype(np.uint8))

_INT_BYTES = re.compile(rb"\+?[0-9]{1,100}")
_INT_STR = re.compile(r"\+?[0-9]{1,100}", re.ASCII)
_COMMENT = re.compile(rb"#[^\n]*")
BOM = b"\xef\xbb\xbf"


def ascii_int(token):
    """The value of an ASCII decimal integer token (str or bytes), or None.

    A hundred digits are far beyond any count a file can honour; the callers
    compare the value with what the file holds before allocating anything.
    """
    pattern = _INT_BYTES if isinstance(token, bytes) else _INT_STR
    return int(token) if pattern.fullmatch(token) else None


def strip_bom(data):
    # A UTF-8 byte-order mark would glue itself to the first token.
    return data.removeprefix(BOM)


def ranges(begin, counts, step=1):
    """Concatenation of ``begin[i] + step * arange(counts[i])`` over i."""
    counts = np.asarray(counts, dtype=np.int64)
    local = np.arange(counts.sum(), dtype=np.int64) - np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(np.asarray(begin, dtype=np.int64), counts) + step * local


def _solid(buf):
    return ~WHITESPACE[np.frombuffer(buf, dtype=np.uint8)]


def token_bounds(buf):
    """Byte offsets where each token of ``buf`` starts and ends (as bytes.split() cuts)."""
    edge = np.diff(_solid(buf).view(np.int8), prepend=np.int8(0), append=np.int8(0))
    return np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)


def count_tokens(buf):
    solid = _solid(buf)
    return int(np.count_nonzero(solid[1:] & ~solid[:-1])) + int(solid[:1].sum())


def content_lines(buf, starts):
    """The lines of ``buf`` that hold tokens: first token index, token count, 0-based line.

    One binary search per line (not per token): ``starts`` is sorted.
    """
    newlines = np.flatnonzero(np.frombuffer(buf, dtype=np.uint8) == 10)
    edges = np.concatenate([[0], np.searchsorted(starts, newlines), [starts.size]])
    count = np.diff(edges)
    line = np.flatnonzero(count)
    return edges[line], count[line], line


def line_of_token(first, lines, token):
    """Line of token ``token``, given the content lines' first tokens and lines."""
    return int(lines[np.searchsorted(first, token, side="right") - 1])


def strip_comments(buf):
    return _COMMENT.sub(b"", buf) if b"#" in buf else buf


def unify_newlines(buf):
    # Classic Mac files end lines with a bare CR; line numbers need LF.
    return buf.replace(b"\r", b"\n") if b"\n" not in buf and b"\r" in buf else buf


def show(token):
    text = token.decode("latin-1") if isinstance(token, bytes) else str(token)
    return repr(text if len(text) <= 40 else text[:37] + "...")


def number(value):
    """A parsed number as the file most likely spelt it, for messages."""
    value = float(value)
    return str(int(value)) if value.is_integer() and abs(value) < 1e16 else repr(value)


def arguments_only(a, starts, ends, first, count, kept):
    """``a`` with every byte blanked but the arguments of the content lines ``kept``.

    The result parses in one call, line k's arguments following line k-1's.
    """
    mark = np.zeros(a.size + 1, dtype=np.int8)
    mark[ends[first[kept]]] += 1
    mark[ends[first[kept] + count[kept] - 1]] -= 1
    inside = np.cumsum(mark[:-1], dtype=np.int8).view(bool)
    return np.where(inside, a, np.uint8(32))


def parse_floats(buf, ntokens):
    """All tokens of ``buf`` as float64; raises BadToken for the first non-number."""
    if ntokens == 0:
        return np.zeros(0, dtype=np.float64)
    # bytes.translate deletes the allowed bytes at C speed: anything left is stray.
    if buf.translate(None, _NUMBER_OR_SPACE_BYTES):
        stray = ~_NUMBER_OR_SPACE[np.frombuffer(buf, dtype=np.uint8)]
        starts, ends = token_bounds(buf)
        i = int(np.searchsorted(starts, int(np.argmax(stray)), side="right")) - 1
        raise BadToken(i, buf[starts[i] : ends[i]])
    try:
        with warnings.catch_warnings():
            # numpy 1.x warns and stops at a bad token, numpy 2.x raises.
            warnings.simplefilter("error", DeprecationWarning)
            values = np.fromstring(buf, dtype=np.float64, sep=" ")
        # A token such as '1-2' reads as two numbers: the count catches it.
        if values.size == ntokens:
            return values
    except (ValueError, DeprecationWarning):
        pass
    tokens = buf.split()
    for i, token in enumerate(tokens):
        try:
            float(token)
        except ValueError:
            raise BadToken(i, token) from None
    # Only the stray-free alphabet is left, where float() is strict.
    return np.array([float(t) for t in tokens], dtype=np.float64)


def integral(values):
    """Mask of the values that are exact integers usable as indices."""
    return (values == np.floor(values)) & (np.abs(values) < 2.0**53)


def first_out_of_range(indices, counts, nv):
    """(face, index) of the first index outside [0, nv), or None."""
    bad = (indices < 0) | (indices >= nv)
    if not bad.any():
        return None
    j = int(np.argmax(bad))
    return int(np.searchsorted(np.cumsum(counts), j, side="right")), int(indices[j])


def out_of_range(indices, counts, nv, lines=None):
    """Raise for the first face with an index outside [0, nv)."""
    bad = first_out_of_range(indices, counts, nv)
    if bad is not None:
        face, value = bad
        raise Fail(
            f"face {face}: vertex index {value} out of range (the mesh has {nv} vertices)",
            None if lines is None else int(lines[face]),
        )
