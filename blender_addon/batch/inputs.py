"""Finding the input files and naming their outputs.

Names are a function of the set of inputs, never of their order: a base is
the file's stem (with its folder, under a folder input); bases that collide
(case-insensitively, for the file systems that fold case) get the file's
extension, and if they still collide a hash of the file's resolved path.
"""

from __future__ import annotations

import glob as _glob
import hashlib
import os
import re
import stat
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence

from .options import MASKING_SUFFIXES, MESH_EXTENSIONS, OUTPUT_SUFFIX, BatchUsageError, show_path

__all__ = ["FileJob", "discover", "is_blend", "path_hash"]

_GLOB_CHARS = re.compile(r"[*?\[]")


@dataclass
class FileJob:
    """One input file and the base of its output names (relative to the
    output folder, without the ``_roughness.EXT`` suffix)."""

    path: str
    base: str
    display: str = ""
    size: int = 0
    # A .blend whose object names could meet another input's base: its
    # objects' bases all get a hash (decided before anything is written).
    hash_objects: bool = False

    def __post_init__(self):
        if not self.display:
            self.display = show_path(self.path)


def is_blend(path):
    return path.lower().endswith(".blend")


def path_hash(text, n=8):
    data = text.encode("utf-8", "surrogateescape")
    return hashlib.sha1(data).hexdigest()[:n]


def _inside(path, folder):
    p, d = os.path.realpath(path), os.path.realpath(folder)
    return p == d or p.startswith(d.rstrip(os.sep) + os.sep)


def looks_like_output(name):
    """Whether a file name is one the batch writes (so never an input)."""
    low = name.lower()
    return any(low.endswith(OUTPUT_SUFFIX + ext) for ext in (".ply", ".npz", ".csv", ".blend", ".png")) or any(
        low.endswith(s) for s in MASKING_SUFFIXES
    )


def _scan_dir(root, recursive, output_dir):
    """The mesh files of a folder, sorted.  The output folder is skipped when
    it lies inside ``root``; when ``root`` is the output folder (or inside
    it), only the files that look like outputs are skipped."""
    out_inside = bool(output_dir) and _inside(output_dir, root) and not _inside(root, output_dir)
    in_output = bool(output_dir) and _inside(root, output_dir)
    found = []
    try:
        if recursive:

            def fail(exc):
                raise exc

            for dirpath, dirnames, filenames in os.walk(root, onerror=fail):
                dirnames[:] = sorted(
                    d
                    for d in dirnames
                    if not d.startswith(".") and not (out_inside and _inside(os.path.join(dirpath, d), output_dir))
                )
                found += [os.path.join(dirpath, n) for n in sorted(filenames)]
        else:
            found = [os.path.join(root, n) for n in sorted(os.listdir(root))]
    except OSError as exc:
        raise BatchUsageError("%s: the folder cannot be read (%s)" % (show_path(root), exc.strerror or exc)) from None
    files = []
    for p in found:
        name = os.path.basename(p)
        if name.startswith(".") or os.path.splitext(name)[1].lower() not in MESH_EXTENSIONS:
            continue
        if os.path.isdir(p):
            continue  # a FIFO or a device is kept: its row will say why it is not read
        if (in_output or out_inside) and _inside(p, output_dir) and looks_like_output(name):
            continue
        files.append(p)
    return files


def _failed_row(display, message, obj=""):
    return {"file": display, "object": obj, "status": "failed", "message": message}


def _regular(path):
    """A message when ``path`` is not a regular file (a FIFO would block the
    reader, a device would never end), else ``None``."""
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        return "cannot be read (%s)" % (exc.strerror or exc)
    if not stat.S_ISREG(mode):
        return "not a regular file (only regular files are read)"
    return None


def discover(inputs: Sequence[str], recursive: bool = False, output_dir: Optional[str] = None):
    """The files to process, as :class:`FileJob` s, and failed rows for the
    inputs that give none (missing file, empty glob, unsupported format).

    A folder gives its mesh files (``--recursive``: and its sub-folders',
    whose relative paths are kept in the output names); a glob is expanded
    (``**`` with ``--recursive``).  A folder that cannot be read is a usage
    error (:class:`BatchUsageError`).
    """
    jobs: List[FileJob] = []
    problems = []
    seen = set()

    def add(path, base):
        real = os.path.realpath(path)
        if real in seen:
            return
        seen.add(real)
        why = _regular(path)
        if why:
            problems.append(_failed_row(show_path(path), why))
            return
        jobs.append(FileJob(path=os.path.abspath(path), base=base, display=show_path(path), size=os.path.getsize(path)))

    def add_dir(root):
        files = _scan_dir(root, recursive, output_dir)
        if not files:
            problems.append(
                _failed_row(
                    show_path(root),
                    "no mesh file (%s) in this folder%s"
                    % (", ".join(MESH_EXTENSIONS), "" if recursive else " (use --recursive for sub-folders)"),
                )
            )
        for p in files:
            add(p, os.path.splitext(os.path.relpath(p, root))[0])

    for spec in inputs:
        spec = os.fsdecode(spec)
        if _GLOB_CHARS.search(spec) and not os.path.exists(spec):
            matches = sorted(_glob.glob(spec, recursive=recursive))
            if not matches:
                problems.append(_failed_row(show_path(spec), "no file matches this pattern"))
            for p in matches:
                if os.path.isdir(p):
                    add_dir(p)
                elif os.path.splitext(p)[1].lower() in MESH_EXTENSIONS and not (
                    output_dir and _inside(p, output_dir) and looks_like_output(os.path.basename(p))
                ):
                    add(p, os.path.splitext(os.path.basename(p))[0])
            continue
        if os.path.isdir(spec):
            add_dir(spec)
        elif not os.path.lexists(spec):
            problems.append(_failed_row(show_path(spec), "no such file or folder"))
        else:
            ext = os.path.splitext(spec)[1].lower()
            if ext not in MESH_EXTENSIONS:
                problems.append(
                    _failed_row(
                        show_path(spec),
                        "unsupported format %r (supported: %s)"
                        % (show_path(ext or os.path.basename(spec)), ", ".join(MESH_EXTENSIONS)),
                    )
                )
                continue
            add(spec, os.path.splitext(os.path.basename(spec))[0])
    _disambiguate(jobs)
    _mark_blend_risks(jobs)
    return jobs, problems


def _disambiguate(jobs):
    by_base: Dict[str, List[FileJob]] = {}
    for job in jobs:
        by_base.setdefault(job.base.lower(), []).append(job)
    for group in by_base.values():
        if len(group) == 1:
            continue
        for job in group:
            job.base = "%s_%s" % (job.base, os.path.splitext(job.path)[1].lower().lstrip("."))
    taken: Dict[str, List[FileJob]] = {}
    for job in jobs:
        taken.setdefault(job.base.lower(), []).append(job)
    for group in taken.values():
        if len(group) > 1:  # same stem and extension: different folders
            for job in group:
                job.base = "%s_%s" % (job.base, path_hash(os.path.realpath(job.path)))


def _mark_blend_risks(jobs):
    """A .blend's objects are named ``BASE_OBJECT``, known only once it is
    open; when another input's base starts with ``BASE_``, that .blend's
    object bases all get a hash, so that they cannot meet it."""
    bases = [j.base.lower() for j in jobs]
    for job in jobs:
        if is_blend(job.path):
            prefix = job.base.lower() + "_"
            job.hash_objects = any(b.startswith(prefix) for b in bases)
