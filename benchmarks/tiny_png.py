"""A log-log line chart written as a PNG with numpy and zlib only (no matplotlib here).

:func:`loglog_png` draws a few series of (x, y) points on decade axes, with
a legend and lowercase labels in a 3x5 pixel font scaled up.
"""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np

# 3x5 glyphs, rows top to bottom; the text is lowercased first.
_GLYPHS = {
    "0": "### #.# #.# #.# ###",
    "1": ".#. ##. .#. .#. ###",
    "2": "### ..# ### #.. ###",
    "3": "### ..# .## ..# ###",
    "4": "#.# #.# ### ..# ..#",
    "5": "### #.. ### ..# ###",
    "6": "### #.. ### #.# ###",
    "7": "### ..# ..# .#. .#.",
    "8": "### #.# ### #.# ###",
    "9": "### #.# ### ..# ###",
    "a": ".#. #.# ### #.# #.#",
    "b": "##. #.# ##. #.# ##.",
    "c": ".## #.. #.. #.. .##",
    "d": "##. #.# #.# #.# ##.",
    "e": "### #.. ##. #.. ###",
    "f": "### #.. ##. #.. #..",
    "g": ".## #.. #.# #.# .##",
    "h": "#.# #.# ### #.# #.#",
    "i": "### .#. .#. .#. ###",
    "j": "..# ..# ..# #.# .#.",
    "k": "#.# ##. #.. ##. #.#",
    "l": "#.. #.. #.. #.. ###",
    "m": "#.# ### ### #.# #.#",
    "n": "##. #.# #.# #.# #.#",
    "o": ".#. #.# #.# #.# .#.",
    "p": "##. #.# ##. #.. #..",
    "q": ".#. #.# #.# ##. .##",
    "r": "##. #.# ##. #.# #.#",
    "s": ".## #.. .#. ..# ##.",
    "t": "### .#. .#. .#. .#.",
    "u": "#.# #.# #.# #.# ###",
    "v": "#.# #.# #.# #.# .#.",
    "w": "#.# #.# ### ### #.#",
    "x": "#.# #.# .#. #.# #.#",
    "y": "#.# #.# .#. .#. .#.",
    "z": "### ..# .#. #.. ###",
    ".": "... ... ... ... .#.",
    ",": "... ... ... .#. #..",
    "-": "... ... ### ... ...",
    "+": "... .#. ### .#. ...",
    "=": "... ### ... ### ...",
    "(": ".#. #.. #.. #.. .#.",
    ")": ".#. ..# ..# ..# .#.",
    "/": "..# ..# .#. #.. #..",
    ":": "... .#. ... .#. ...",
    "^": ".#. #.# ... ... ...",
    "%": "#.# ..# .#. #.. #.#",
    " ": "... ... ... ... ...",
}
COLOURS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189)]


class Canvas:
    def __init__(self, width, height):
        self.px = np.full((height, width, 3), 255, dtype=np.uint8)

    def rect(self, x0, y0, x1, y1, colour):
        h, w, _ = self.px.shape
        x0, x1 = max(0, int(x0)), min(w, int(x1))
        y0, y1 = max(0, int(y0)), min(h, int(y1))
        if x0 < x1 and y0 < y1:
            self.px[y0:y1, x0:x1] = colour

    def line(self, x0, y0, x1, y1, colour, width=2):
        steps = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
        for t in np.linspace(0.0, 1.0, steps + 1):
            x, y = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
            self.rect(x - width / 2, y - width / 2, x + width / 2 + 1, y + width / 2 + 1, colour)

    def text(self, x, y, s, colour=(0, 0, 0), scale=2):
        """``s`` with its top left at (x, y); returns the x after it."""
        for ch in s.lower():
            rows = _GLYPHS.get(ch, _GLYPHS[" "]).split()
            for r, row in enumerate(rows):
                for c, bit in enumerate(row):
                    if bit == "#":
                        self.rect(x + c * scale, y + r * scale, x + (c + 1) * scale, y + (r + 1) * scale, colour)
            x += 4 * scale
        return x

    def png(self) -> bytes:
        h, w, _ = self.px.shape
        raw = b"".join(b"\0" + self.px[y].tobytes() for y in range(h))

        def chunk(kind, data):
            return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

        ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
        return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")


def _decade_label(e):
    return f"1e{e}"


def loglog_png(series, title, xlabel, ylabel, width=960, height=640) -> bytes:
    """``series``: a list of (label, xs, ys); the PNG's bytes."""
    xs = [x for _, sx, _ in series for x in sx if x > 0]
    ys = [y for _, _, sy in series for y in sy if y > 0]
    if not xs or not ys:
        raise ValueError("nothing to draw: no positive point")
    ex0, ex1 = math.floor(math.log10(min(xs))), math.ceil(math.log10(max(xs)))
    ey0, ey1 = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
    ex1, ey1 = max(ex1, ex0 + 1), max(ey1, ey0 + 1)
    left, right, top, bottom = 90, 30, 60, 80
    pw, ph = width - left - right, height - top - bottom

    def to_px(x, y):
        fx = (math.log10(x) - ex0) / (ex1 - ex0)
        fy = (math.log10(y) - ey0) / (ey1 - ey0)
        return left + fx * pw, top + (1 - fy) * ph

    cv = Canvas(width, height)
    grey, dark = (225, 225, 225), (60, 60, 60)
    for e in range(ex0, ex1 + 1):
        for m in range(1, 10):
            if e == ex1 and m > 1:
                break
            x, _ = to_px(m * 10.0**e, 10.0**ey0)
            cv.rect(x, top, x + 1, top + ph, grey if m > 1 else (190, 190, 190))
        x, _ = to_px(10.0**e, 10.0**ey0)
        cv.text(x - 12, top + ph + 10, _decade_label(e))
    for e in range(ey0, ey1 + 1):
        for m in range(1, 10):
            if e == ey1 and m > 1:
                break
            _, y = to_px(10.0**ex0, m * 10.0**e)
            cv.rect(left, y, left + pw, y + 1, grey if m > 1 else (190, 190, 190))
        _, y = to_px(10.0**ex0, 10.0**e)
        cv.text(left - 44, y - 5, _decade_label(e))
    cv.rect(left, top, left + pw, top + 2, dark)
    cv.rect(left, top + ph - 1, left + pw, top + ph + 1, dark)
    cv.rect(left - 1, top, left + 1, top + ph, dark)
    cv.rect(left + pw - 1, top, left + pw + 1, top + ph, dark)
    cv.text(left, 20, title)
    cv.text(left + pw // 2 - 4 * 2 * len(xlabel) // 2, height - 36, xlabel)
    cv.text(10, top - 24, ylabel)
    for i, (label, sx, sy) in enumerate(series):
        colour = COLOURS[i % len(COLOURS)]
        pts = [to_px(x, y) for x, y in zip(sx, sy) if x > 0 and y > 0]
        for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
            cv.line(x0, y0, x1, y1, colour)
        for x, y in pts:
            cv.rect(x - 4, y - 4, x + 5, y + 5, colour)
        ly = top + 14 + 18 * i
        cv.rect(left + 14, ly, left + 34, ly + 10, colour)
        cv.text(left + 42, ly, label)
    return cv.png()
