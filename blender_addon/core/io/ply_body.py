"""Reading the elements of a PLY body, ascii or binary, in bounded memory.

An element is read as one block when every instance has the layout of the
first (the usual case: all triangles); otherwise the instances are walked
one at a time to find where each starts. Before anything is allocated for
an element, its count is checked against what is left of the body: every
instance takes at least its scalars and its list counts, so a header cannot
make the reader allocate more than the file's size allows.
"""

from __future__ import annotations

import struct

import numpy as np

from .errors import BadToken, Fail
from .text import count_tokens, number, parse_floats, ranges, show, token_bounds

# struct's codes with an explicit byte order ('<' or '>') have standard
# sizes; numpy's ``dtype.char`` for int64 is 'l', 4 bytes in that mode.
_STRUCT_CODES = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I", "i8": "q", "u8": "Q"}


def read_element(reader, element, pos, wanted):
    """Read (or skip) one element from offset ``pos`` of the body.

    Returns the offset after it and {property: values} for the ``wanted``
    properties, a list property giving (flat values, lengths, instance starts).
    """
    if not element.props:
        return pos, {}  # instances of nothing take no room, however many
    sizes, lists, n = element.sizes(reader.endian), element.lists(), element.count
    least = sum(s[0] if isinstance(s, tuple) else s for s in sizes)
    if n * least > reader.limit - pos:
        raise truncated(element, (reader.limit - pos) // least)
    if not lists:
        return reader.uniform(element, sizes, pos, np.zeros(0, np.int64), wanted)
    if n:
        # Most files repeat the first instance's list lengths: try that layout at once.
        first = _walk(element, sizes, reader, pos, 1)[1][0]
        uniform = reader.uniform(element, sizes, pos, first, wanted)
        if uniform is not None:
            return uniform
    starts, counts, end = _walk(element, sizes, reader, pos)
    offsets = _offsets(sizes, lists, starts, counts)
    fields = {}
    for i, (name, code, ctype) in enumerate(element.props):
        if name not in wanted:
            continue
        if ctype is None:
            fields[name] = reader.gather(offsets[i], code, 1)
        else:
            c = np.ascontiguousarray(counts[:, lists.index(i)])
            items = ranges(offsets[i] + sizes[i][0], c, sizes[i][1])
            fields[name] = (reader.gather(items, code, sizes[i][1]), c, starts)
    return end, fields


def _walk(element, sizes, reader, pos, n=None):
    """Start of every instance and length of every list, one instance at a time.

    The fallback for elements whose lists vary in length: each start depends
    on the lengths before it, which no vectorised formula gives. The caller
    has bounded ``element.count`` by the body's size.
    """
    n = element.count if n is None else n
    limit = reader.limit
    lists = element.lists()
    plan, gap = [], 0
    for i, s in enumerate(sizes):
        if i in lists:
            plan.append((gap, s[0], s[1]))
            gap = 0
        else:
            gap += s
    read_count = reader.counter(element)
    starts = np.empty(n, dtype=np.int64)
    counts = np.empty((n, len(plan)), dtype=np.int64)
    for i in range(n):
        starts[i] = pos
        for j, (skip, csize, isize) in enumerate(plan):
            pos += skip
            if pos + csize > limit:
                raise truncated(element, i)
            c = read_count(pos, i, j)
            pos += csize + c * isize
            if pos > limit:  # before c, perhaps 2**64 - 1, meets an int64
                raise truncated(element, i)
            counts[i, j] = c
        pos += gap
        if pos > limit:
            raise truncated(element, i)
    return starts, counts, pos


def truncated(element, found):
    return Fail(f"truncated: element '{element.name}' expects {element.count} instances, found {found}")


def _offsets(sizes, lists, starts, counts):
    """Offset of every property of every instance (of its count, for a list)."""
    off = np.array(starts, dtype=np.int64)
    result = []
    for i, s in enumerate(sizes):
        result.append(off.copy())
        off += s[0] + counts[:, lists.index(i)] * s[1] if i in lists else s
    return result


class PlyAscii:
    """Ascii PLY body: the whole body parsed as numbers at once; offsets count tokens."""

    endian = None

    def __init__(self, body, header_lines):
        self.body, self.header_lines = body, header_lines
        try:
            self.values = parse_floats(body, count_tokens(body))
        except BadToken as e:
            raise Fail(f"bad number {show(e.text)}", self._line(e.index)) from None
        self.limit = self.values.size

    def _line(self, token):
        starts, _ = token_bounds(self.body)
        if token >= starts.size:
            return None
        return self.header_lines + 1 + self.body.count(b"\n", 0, int(starts[token]))

    def fail(self, reason, token):
        return Fail(reason, self._line(int(token)))

    def check_end(self, pos):
        if pos < self.limit:
            raise self.fail(f"{self.limit - pos} numbers after the elements the header declares", pos)

    def counter(self, element):
        """A function (offset, instance, list number) -> list length, checked."""
        values, limit = self.values, self.limit

        def count(pos, instance, j):
            c = float(values[pos])
            if not c.is_integer() or c < 0 or c > limit:
                raise self.fail(f"element '{element.name}' index {instance}: bad list length {number(c)}", pos)
            return int(c)

        return count

    def gather(self, offsets, code, size):
        return self.values[offsets]

    def uniform(self, element, sizes, pos, first, wanted):
        """Read the element as an (n, length) block if every instance has the lengths ``first``."""
        n, lists = element.count, element.lists()
        length = len(sizes) + int(first.sum())
        if pos + n * length > self.values.size:
            if not lists:
                raise truncated(element, (self.values.size - pos) // length)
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


class PlyBinary:
    """Binary PLY body: fixed layouts through a structured dtype; offsets count bytes."""

    def __init__(self, body, endian):
        self.body, self.endian = body, endian
        self.limit = len(body)
        self.u8 = np.frombuffer(body, dtype=np.uint8)

    def fail(self, reason, offset):
        return Fail(reason)

    def check_end(self, pos):
        if pos < self.limit:
            raise Fail(f"{self.limit - pos} bytes after the elements the header declares")

    def _dtype(self, code):
        return np.dtype(self.endian + code)

    def counter(self, element):
        """A function (offset, instance, list number) -> list length, checked."""
        body = self.body
        unpack = [struct.Struct(self.endian + _STRUCT_CODES[element.props[i][2]]).unpack_from for i in element.lists()]

        def count(pos, instance, j):
            c = unpack[j](body, pos)[0]
            if c < 0:
                raise Fail(f"element '{element.name}' index {instance}: negative list length {c}")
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
            if not lists:
                raise truncated(element, (len(self.body) - pos) // record.itemsize)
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
