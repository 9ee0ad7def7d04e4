"""Output paths, atomic writing, and the record of which input an output
folder's files came from.

Every output is written under a short temporary name (``.rtmp-PID-N.EXT``:
never longer than a final name, whatever the stem) and renamed with
:func:`os.replace` once complete.  Each rename is reported to a journal, so
that an interrupted file's finished outputs can be taken back too.  The
last file written for an input is its record (``.BASE.source.json``): its
path, size and modification time, and its outputs; ``--skip-existing``
credits outputs to an input only through a record that matches it.
"""

from __future__ import annotations

import itertools
import json
import os
import re
from contextlib import contextmanager
from typing import Callable, Dict, Iterable, List, Optional

from .options import FILE_FORMATS, MESH_FORMATS, OUTPUT_SUFFIX, Options

TEMP_PREFIX = ".rtmp-"
_counter = itertools.count()


def safe_name(name):
    return re.sub(r"[^\w.-]+", "_", name).strip("._") or "mesh"


def mesh_outputs(opts: Options, base: str) -> Dict[str, str]:
    """``{kind: absolute path}`` of the per-mesh outputs of base ``base``:
    the mesh formats asked for, and with --masking the two noised variants
    and the report."""
    out = {fmt: base + OUTPUT_SUFFIX + "." + fmt for fmt in opts.formats if fmt in MESH_FORMATS}
    if opts.masking:
        out.update(
            noise_rough=base + "_noise_rough.ply",
            noise_smooth=base + "_noise_smooth.ply",
            masking=base + "_masking.json",
        )
    return {k: os.path.abspath(os.path.join(opts.output_dir, v)) for k, v in out.items()}


def file_outputs(opts: Options, base: str) -> Dict[str, str]:
    """``{format: absolute path}`` of the per-file outputs (blend, png)."""
    return {
        fmt: os.path.abspath(os.path.join(opts.output_dir, base + OUTPUT_SUFFIX + "." + fmt))
        for fmt in opts.formats
        if fmt in FILE_FORMATS
    }


def record_path(opts: Options, base: str) -> str:
    d, name = os.path.split(base)
    return os.path.abspath(os.path.join(opts.output_dir, d, "." + name + ".source.json"))


class Journal:
    """The final paths written for the file in hand, in order."""

    def __init__(self, notify: Optional[Callable[[str], None]] = None):
        self.paths: List[str] = []
        self.notify = notify

    def wrote(self, path):
        self.paths.append(path)
        if self.notify is not None:
            self.notify(path)

    def take_back(self):
        """Remove what was written (an interrupted file leaves nothing)."""
        remove_all(self.paths)
        self.paths = []


def remove_all(paths: Iterable[str]):
    for p in paths:
        try:
            os.remove(p)
        except OSError:
            pass


@contextmanager
def atomic_output(final, journal: Optional[Journal] = None):
    """Yield a temporary path beside ``final``; rename it to ``final`` when
    the block ends without error, remove it otherwise."""
    d = os.path.dirname(final) or "."
    os.makedirs(d, exist_ok=True)
    tmp = os.path.join(d, "%s%d-%d%s" % (TEMP_PREFIX, os.getpid(), next(_counter), os.path.splitext(final)[1]))
    try:
        yield tmp
        if not os.path.exists(tmp):
            raise OSError("the writer produced no file for %s" % os.path.basename(final))
        os.replace(tmp, final)
        if journal is not None:
            journal.wrote(final)
    finally:
        if os.path.exists(tmp):
            try:
                os.remove(tmp)
            except OSError:
                pass


def remove_temporaries(output_dir, pids=None):
    """Remove the temporary files of the processes ``pids`` (a worker that
    was killed), or of every process that no longer runs (``None``: an
    earlier run that was killed)."""
    if not os.path.isdir(output_dir):
        return
    pattern = re.compile(re.escape(TEMP_PREFIX) + r"(\d+)-\d+")
    for dirpath, _, filenames in os.walk(output_dir):
        for name in filenames:
            m = pattern.match(name)
            if not m:
                continue
            pid = int(m.group(1))
            if pids is not None and pid not in pids:
                continue
            if pids is None and _alive(pid):
                continue
            remove_all([os.path.join(dirpath, name)])


def _alive(pid):
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def identity(path):
    st = os.stat(path)
    return {"source": os.path.realpath(path), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def write_record(opts: Options, job, outputs: List[str], rows, journal: Optional[Journal]):
    """The input's record, written last (it vouches for the outputs)."""
    doc = dict(
        identity(job.path),
        outputs=[os.path.relpath(p, opts.output_dir) for p in outputs],
        formats=list(opts.formats),
        masking=opts.masking,
        rows=[{k: v for k, v in r.items() if k != "seconds"} for r in rows],
    )
    path = record_path(opts, job.base)
    with atomic_output(path, journal) as tmp:
        with open(tmp, "w", encoding="utf-8", errors="backslashreplace") as f:
            json.dump(doc, f, default=str)


def read_record(opts: Options, job, complete=True):
    """The record of ``job`` if it matches this input and covers what is
    asked now (``complete``: with every output it lists present); else
    ``None``."""
    try:
        with open(record_path(opts, job.base), encoding="utf-8") as f:
            doc = json.load(f)
        here = identity(job.path)
    except (OSError, ValueError):
        return None
    if any(doc.get(k) != v for k, v in here.items()):
        return None
    if not set(opts.formats) <= set(doc.get("formats", ())) or (opts.masking and not doc.get("masking")):
        return None
    paths = [os.path.join(opts.output_dir, p) for p in doc.get("outputs", ())]
    if complete and not (paths and all(os.path.isfile(p) for p in paths)):
        return None
    return doc
