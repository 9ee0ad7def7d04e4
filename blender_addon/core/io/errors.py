"""The reader's exceptions: one public, two internal.

A format module raises ``Fail`` (it does not know the file's name) and the
dispatcher in ``__init__`` turns it into ``MeshFormatError`` with the path.
"""

from __future__ import annotations

import os
from pathlib import Path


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


class Fail(Exception):
    """A parse error not yet tied to a file name (converted at the top level)."""

    def __init__(self, reason, line=None):
        super().__init__(reason)
        self.reason = reason
        self.line = line


class BadToken(Exception):
    """Token ``index`` of a numeric section is not a number."""

    def __init__(self, index, text):
        super().__init__(index)
        self.index = index
        self.text = text
