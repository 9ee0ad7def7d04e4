"""Output paths, atomic writing, and the record of which input an output
folder's files came from.

Every output is written under a short temporary name in a private folder
of its own (``.rtmp-PID-RANDOM/t.EXT``: created exclusively, never longer
than a final name, whatever the stem) and renamed with :func:`os.replace`
once complete.  Each rename is reported to a journal, so
that an interrupted file's finished outputs can be taken back too.  The
last file written for an input is its record (``.BASE.source.json``): its
path, size and modification time, its outputs and the settings they were
made with (:func:`output_settings`); ``--skip-existing`` credits outputs to
an input only through a record that matches both.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import tempfile
from contextlib import contextmanager
from typing import Callable, Dict, Iterable, List, Optional

from .options import FILE_FORMATS, MESH_FORMATS, OUTPUT_SUFFIX, Options

TEMP_PREFIX = ".rtmp-"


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


def name_max(folder) -> int:
    """The longest file name the output folder's file system takes, in bytes."""
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def too_long_name(opts: Options, paths: Iterable[str]) -> Optional[str]:
    """The row's message when an output's name cannot exist in the output
    folder (known before anything is computed or written), else ``None``."""
    limit = name_max(opts.output_dir)
    for path in paths:
        name = os.path.basename(path)
        size = len(os.fsencode(name))
        if size > limit:
            return (
                "the output name %s is %d bytes, longer than the output folder's file system allows (%d): "
                "shorten the input's name" % (show_name(name), size, limit)
            )
    return None


def linked_folder(opts: Options, base: str) -> Optional[str]:
    """The row's message when a sub-folder the outputs of ``base`` go to
    (``--recursive`` keeps the inputs' folders) is a link in the output
    folder: a link planted there would send them elsewhere.  ``None`` when
    every one is a real folder or does not exist yet."""
    folder = opts.output_dir
    for part in os.path.dirname(base).split(os.sep):
        if not part:
            continue
        folder = os.path.join(folder, part)
        if os.path.islink(folder):
            return "the output sub-folder %s is a link: outputs are never written through one" % show_name(
                os.path.relpath(folder, opts.output_dir), 80
            )
    return None


def show_name(name, keep=40):
    from .options import show_path

    name = show_path(name)
    return name if len(name) <= keep else name[: keep // 2] + "..." + name[-keep // 2 :]


def record_path(opts: Options, base: str) -> str:
    d, name = os.path.split(base)
    return os.path.abspath(os.path.join(opts.output_dir, d, "." + name + ".source.json"))


class Journal:
    """The final paths written for the file in hand, in order."""

    def __init__(self, notify: Optional[Callable[[str], None]] = None):
        self.paths: List[str] = []
        self.notify = notify
        self.deadline = None  # the file's --timeout: checked at each output

    def wrote(self, path):
        self.paths.append(path)
        if self.notify is not None:
            self.notify(path)
        if self.deadline is not None:
            self.deadline.check("stopped while writing the outputs")

    def take_back(self, since=0):
        """Remove what was written (an interrupted or failed file leaves
        nothing), or what was written after the first ``since`` paths."""
        remove_all(self.paths[since:])
        del self.paths[since:]


def remove_all(paths: Iterable[str]):
    for p in paths:
        try:
            os.remove(p)
        except OSError:
            pass


def _private_folder(d):
    """A fresh folder beside the outputs, ``.rtmp-PID-RANDOM``: made by
    ``mkdir`` (exclusive, never through a link) with mode 0700, so that no
    one else can plant a name inside it, whatever the output folder's
    permissions.  The PID lets a later run remove what a killed one left."""
    return tempfile.mkdtemp(prefix="%s%d-" % (TEMP_PREFIX, os.getpid()), dir=d)


@contextmanager
def atomic_output(final, journal: Optional[Journal] = None):
    """Yield a temporary path for ``final`` and rename it to ``final`` when
    the block ends without error; remove it otherwise.

    The temporary is a new file (``O_CREAT | O_EXCL | O_NOFOLLOW``) in a
    private folder of its own (:func:`_private_folder`), so a link planted
    in the output folder is never written through; the rename
    (:func:`os.replace`) replaces a link at ``final`` itself, never its
    target.  The writer may replace the temporary (Blender saves through a
    file of its own beside it): what is renamed must be a regular file."""
    d = os.path.dirname(final) or "."
    os.makedirs(d, exist_ok=True)
    folder = _private_folder(d)
    tmp = os.path.join(folder, "t" + os.path.splitext(final)[1])
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o666))
        yield tmp
        try:
            st = os.lstat(tmp)
        except FileNotFoundError:
            raise OSError("the writer produced no file for %s" % os.path.basename(final)) from None
        if not stat.S_ISREG(st.st_mode) or st.st_size == 0:  # no output of ours is empty
            raise OSError("the writer produced no file for %s" % os.path.basename(final))
        if _rename_guard is not None:
            _rename_guard()
        os.replace(tmp, final)
        if journal is not None:
            journal.wrote(final)
    finally:
        _remove_tree(folder)


_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_rename_guard: Optional[Callable[[], object]] = None


def set_rename_guard(guard: Optional[Callable[[], object]]):
    """``guard()`` runs before each rename of an output: a worker's way to
    stop (it never returns) when the batch that would record the output is gone."""
    global _rename_guard
    _rename_guard = guard


def _remove_tree(folder):
    """A private temporary folder and what is in it (no link is followed)."""
    shutil.rmtree(folder, ignore_errors=True)


def remove_temporaries(output_dir, pids=None):
    """Remove the temporaries of the processes ``pids`` (a worker that was
    killed), or of every process that no longer runs (``None``: an earlier
    run that was killed): the private folders, and the plain files that
    earlier versions wrote (``.rtmp-PID-N.EXT``)."""
    if not os.path.isdir(output_dir):
        return
    pattern = re.compile(re.escape(TEMP_PREFIX) + r"(\d+)-\w+")
    for dirpath, dirnames, filenames in os.walk(output_dir):
        for name in list(dirnames) + filenames:
            m = pattern.match(name)
            if not m:
                continue
            pid = int(m.group(1))
            if pids is not None and pid not in pids:
                continue
            if pids is None and _alive(pid):
                continue
            path = os.path.join(dirpath, name)
            if name in dirnames and not os.path.islink(path):
                dirnames.remove(name)
                _remove_tree(path)
            else:
                remove_all([path])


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


def measure_settings(opts: Options) -> Optional[str]:
    """The measure's parameters as the record holds them: the core's
    :meth:`~..core.params.RoughnessParams.fingerprint` (epsilon, rho,
    iterations, dihedral rule, fold guard and the algorithm's version), or
    ``None`` for values the core refuses (such a file fails: nothing to skip)."""
    from ..core.params import ParameterError

    try:
        return opts.params.fingerprint()
    except ParameterError:
        return None


#: Settings that only some outputs depend on: ``None`` when this run writes none of those.
_OPTIONAL_SETTINGS = ("masking", "file_outputs")


def output_settings(opts: Options) -> dict:
    """Every setting besides the input that changes an output's content
    (the formats are checked apart: those asked must have been written).
    ``--skip-existing`` skips an input only when its record holds the same."""
    return {
        "measure": measure_settings(opts),
        "color_range": [float(c) for c in opts.color_range] if opts.color_range else None,
        "masking": {"amplitude": float(opts.masking_amplitude), "seed": int(opts.seed)} if opts.masking else None,
        "file_outputs": (
            {"up": opts.up, "png_size": [int(x) for x in opts.png_size]}
            if any(f in FILE_FORMATS for f in opts.formats)
            else None
        ),
    }


def settings_match(recorded, current) -> bool:
    if not isinstance(recorded, dict) or current.get("measure") is None:
        return False  # a record of an earlier version, without its settings
    return all(
        recorded.get(key) == value
        for key, value in current.items()
        if value is not None or key not in _OPTIONAL_SETTINGS
    )


def write_record(opts: Options, job, outputs: List[str], rows, journal: Optional[Journal]):
    """The input's record, written last (it vouches for the outputs)."""
    doc = dict(
        identity(job.path),
        outputs=[os.path.relpath(p, opts.output_dir) for p in outputs],
        formats=list(opts.formats),
        masking=opts.masking,
        settings=output_settings(opts),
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
    if not settings_match(doc.get("settings"), output_settings(opts)):
        return None
    paths = [os.path.join(opts.output_dir, p) for p in doc.get("outputs", ())]
    if complete and not (paths and all(os.path.isfile(p) for p in paths)):
        return None
    return doc
