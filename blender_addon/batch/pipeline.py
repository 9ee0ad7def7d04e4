"""One input file: read, compute, write, and the rows of the summary.

:func:`process_file` never raises for a bad file: every problem becomes a
failed row and the batch goes on.  Only an interrupt goes through, after the
file's finished outputs have been taken back."""

from __future__ import annotations

import os
import sys
import time
import traceback
from typing import List, Optional

import numpy as np

from .inputs import FileJob, is_blend
from .options import Deadline, InputError, Interrupted, Options, TimedOut, timeout_message
from .outputs import (
    Journal,
    file_outputs,
    linked_folder,
    mesh_outputs,
    read_record,
    record_path,
    too_long_name,
    write_record,
)
from .reading import MeshItem, bpy_module, read_blend_file, read_mesh_file


def _failed_row(display, message, obj=""):
    return {"file": display, "object": obj, "status": "failed", "message": message}


def _join(*parts):
    return "; ".join(p for p in parts if p)


def write_failure(exc):
    """A writer's exception in the user's terms: a full disk, a name the file
    system refuses, a folder that cannot be written are OSErrors that name
    the file; anything else is shown as it is."""
    if isinstance(exc, OSError) and exc.strerror:
        name = exc.filename if isinstance(exc.filename, str) else ""
        what = "writing %s" % os.path.basename(name) if name else "writing the outputs"
        return "%s failed: %s" % (what, exc.strerror)
    return "%s: %s" % (type(exc).__name__, exc)


def _stats(values, valid):
    vals = values[valid] if valid.any() else values
    if vals.size == 0:
        return {}
    return {"min": float(vals.min()), "median": float(np.median(vals)), "max": float(vals.max())}


def compute_item(job: FileJob, item: MeshItem, opts: Options, journal: Journal, deadline: Optional[Deadline] = None):
    """Compute one mesh and write its per-mesh outputs; return its row and
    ``(result, valid)``, or ``None`` when the core refuses the mesh.  Past
    ``deadline`` it raises :class:`TimedOut` (the computation is cancelled
    within a block of sources)."""
    from ..core import RoughnessError, compute_roughness
    from ..core.coarse import bulk_side, coarse_message, sparse_box_message
    from ..core.masking import classify_rough
    from ..core.mesh import referenced_vertices
    from ..core.roughness import ComputationCancelled
    from .writers import write_mesh_outputs

    row = {
        "file": job.display,
        "object": item.object_name if is_blend(job.path) else "",
        "vertices": int(len(item.vertices)),
        "faces": int(len(item.faces)),
        "reader": item.reader,
        "message": "",
    }
    sparse = sparse_box_message(bulk_side(item.vertices), opts.epsilon)
    stage = {"name": ""}

    def in_time(fraction, name):
        stage["name"] = name
        return not deadline.passed()

    t0 = time.perf_counter()
    try:
        result = compute_roughness(
            item.vertices,
            item.faces,
            **opts.params.as_kwargs(),
            backend=opts.backend,
            threads=opts.threads,
            progress=in_time if deadline is not None and deadline.end is not None else None,
        )
    except ComputationCancelled:
        where = "stopped during %s" % stage["name"].replace("_", " ") if stage["name"] else ""
        raise TimedOut(_join(timeout_message(opts.timeout, where), sparse)) from None
    except RoughnessError as exc:
        row.update(status="failed", message=str(exc), roughness_seconds=time.perf_counter() - t0)
        return row, None
    if deadline is not None:
        deadline.check("stopped after the roughness, before the outputs")
    valid = referenced_vertices(len(item.vertices), item.faces)
    rough = np.asarray(classify_rough(result.roughness, valid=valid), dtype=bool)
    t1 = time.perf_counter()
    row["roughness_seconds"] = t1 - t0
    row["backend"] = getattr(result, "backend", None)
    row["threads"] = getattr(result, "threads", None)
    row.update(_stats(result.roughness, valid))
    row["rough_share"] = float(rough[valid].mean()) if valid.any() else None
    if result.coarse:
        row["message"] = coarse_message(result.mean_edge_length, opts.epsilon)
    row["message"] = _join(row["message"], sparse)
    _, figures = write_mesh_outputs(item, result, rough, valid, opts, journal)
    if figures:
        row.update(figures)
    row["write_seconds"] = time.perf_counter() - t1
    row["status"] = "ok"
    return row, (result, valid)


def skipped_row(job: FileJob, record_row: Optional[dict], obj=""):
    """A row for outputs that exist, with the figures of the run that made
    them (from the input's record)."""
    row = dict(
        record_row or {}, file=job.display, object=obj, status="skipped", message="outputs exist (--skip-existing)"
    )
    return row


def skip_whole_file(job: FileJob, opts: Options):
    """Rows for a file whose record matches it and lists every output, or
    ``None``."""
    record = read_record(opts, job) if opts.skip_existing else None
    if record is None:
        return None
    rows = [r for r in record.get("rows", ()) if r.get("status") in ("ok", "skipped")]
    if not rows:
        return None
    return [skipped_row(job, r, r.get("object", "")) for r in rows]


def _read(job: FileJob, opts: Options, bpy):
    if not is_blend(job.path):
        item = read_mesh_file(job)
        if bpy is not None:
            from .render import add_mesh_object, new_scene, up_axis

            new_scene(bpy)
            add_mesh_object(bpy, item, up_axis(opts, False))
        return [item]
    if bpy is None:
        from ..cli import needs_blender_message

        raise InputError("a .blend file " + needs_blender_message())
    return read_blend_file(bpy, job, opts)


def process_file(job: FileJob, opts: Options, journal: Optional[Journal] = None) -> List[dict]:
    """Read, compute and write one input file; its rows."""
    if isinstance(job, dict):
        job = FileJob(**job)
    if isinstance(opts, dict):
        opts = Options.from_dict(opts)
    journal = journal if journal is not None else Journal()
    deadline = Deadline(opts.timeout)
    journal.deadline = deadline
    t_start = time.perf_counter()
    rows: List[dict] = []
    try:
        skipped = skip_whole_file(job, opts)
        if skipped is not None:
            return skipped
        too_long = linked_folder(opts, job.base) or too_long_name(
            opts, [record_path(opts, job.base), *file_outputs(opts, job.base).values()]
        )
        if too_long is None and not is_blend(job.path):
            too_long = too_long_name(opts, mesh_outputs(opts, job.base).values())
        if too_long:
            raise InputError(too_long)
        bpy = bpy_module() if opts.use_blender else None
        entries = _read(job, opts, bpy)
        items = [e for e in entries if isinstance(e, MeshItem)]
        read_s = (time.perf_counter() - t_start) / max(len(items), 1)
        blend_input = is_blend(job.path)
        has_file_outputs = bool(file_outputs(opts, job.base))
        # Without blend/png outputs, the objects of a .blend stand alone: an
        # object whose outputs exist (and whose input matches the record) is
        # not redone.
        record = (
            read_record(opts, job, complete=False)
            if (opts.skip_existing and blend_input and not has_file_outputs)
            else None
        )
        record_rows = {
            r.get("object"): r for r in (record or {}).get("rows", ()) if r.get("status") in ("ok", "skipped")
        }
        done = []
        for entry in entries:
            if isinstance(entry, dict):
                rows.append(entry)
                continue
            obj = entry.object_name if blend_input else ""
            if obj in record_rows and all(os.path.isfile(p) for p in mesh_outputs(opts, entry.base).values()):
                rows.append(skipped_row(job, record_rows[obj], obj))
                continue
            too_long = too_long_name(opts, mesh_outputs(opts, entry.base).values())
            if too_long:
                rows.append(_failed_row(job.display, too_long, obj))
                continue
            t_item = time.perf_counter()
            mark = len(journal.paths)
            try:
                deadline.check()
                row, computed = compute_item(job, entry, opts, journal, deadline)
            except (Interrupted, KeyboardInterrupt, TimedOut):
                raise
            except Exception as exc:  # a writer's failure is this mesh's: none of its outputs stay
                journal.take_back(mark)
                row = _failed_row(job.display, _join(write_failure(exc), "its outputs were removed"), obj)
                row.update(vertices=len(entry.vertices), faces=len(entry.faces), reader=entry.reader)
                computed = None
            row["read_seconds"] = read_s
            row["seconds"] = read_s + (time.perf_counter() - t_item)
            rows.append(row)
            if computed is not None:
                done.append((entry, computed[0], computed[1], row))
        if bpy is not None and done and has_file_outputs:
            from .render import write_file_outputs

            t_w = time.perf_counter()
            try:
                write_file_outputs(bpy, job, [(i, r, v) for i, r, v, _ in done], opts, journal, blend_input)
            except TimedOut:
                raise
            except Exception as exc:  # the file's outputs go together: none stays
                journal.take_back()
                for *_, row in done:
                    row["status"] = "failed"
                    row["message"] = _join(
                        row.get("message", ""), "blend/png output: %s" % write_failure(exc), "its outputs were removed"
                    )
            extra = (time.perf_counter() - t_w) / len(done)
            for *_, row in done:
                row["write_seconds"] = row.get("write_seconds", 0.0) + extra
                row["seconds"] += extra
        good = [r for r in rows if r.get("status") in ("ok", "skipped")]
        if good and all(r.get("status") != "failed" for r in rows):
            try:
                write_record(opts, job, list(journal.paths) + _kept_outputs(opts, rows, items), rows, journal)
            except OSError as exc:  # outputs without their record would never be trusted: none stays
                journal.take_back()
                for row in rows:
                    if row.get("status") == "ok":
                        row["status"] = "failed"
                        row["message"] = _join(row.get("message", ""), write_failure(exc), "its outputs were removed")
    except (Interrupted, KeyboardInterrupt):
        journal.take_back()
        raise
    except TimedOut as exc:
        journal.take_back()
        rows = [r for r in rows if r.get("status") != "ok"]  # theirs were taken back with the rest
        rows.append(_failed_row(job.display, _join(str(exc), "its outputs were removed")))
    except InputError as exc:
        journal.take_back()
        rows.append(_failed_row(job.display, str(exc)))
    except MemoryError:
        journal.take_back()
        rows.append(_failed_row(job.display, "out of memory; its outputs were removed"))
    except Exception as exc:  # the batch goes on
        journal.take_back()
        traceback.print_exc(file=sys.stderr)
        rows.append(_failed_row(job.display, "unexpected %s: %s" % (type(exc).__name__, exc)))
    for row in rows:
        row.setdefault("seconds", time.perf_counter() - t_start)
    return rows


def _kept_outputs(opts, rows, items):
    """The outputs of the objects skipped in this run (they stay listed)."""
    skipped = {r.get("object") for r in rows if r.get("status") == "skipped"}
    out = []
    for item in items:
        if item.object_name in skipped:
            out += list(mesh_outputs(opts, item.base).values())
    return out
