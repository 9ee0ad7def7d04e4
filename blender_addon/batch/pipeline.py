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
from .options import InputError, Interrupted, Options
from .outputs import Journal, file_outputs, mesh_outputs, read_record, write_record
from .reading import MeshItem, bpy_module, read_blend_file, read_mesh_file


def _failed_row(display, message, obj=""):
    return {"file": display, "object": obj, "status": "failed", "message": message}


def _join(*parts):
    return "; ".join(p for p in parts if p)


def _stats(values, valid):
    vals = values[valid] if valid.any() else values
    if vals.size == 0:
        return {}
    return {"min": float(vals.min()), "median": float(np.median(vals)), "max": float(vals.max())}


def compute_item(job: FileJob, item: MeshItem, opts: Options, journal: Journal):
    """Compute one mesh and write its per-mesh outputs; return its row and
    ``(result, valid)``, or ``None`` when the core refuses the mesh."""
    from ..core import RoughnessError, compute_roughness
    from ..core.coarse import coarse_message
    from ..core.masking import classify_rough
    from ..core.mesh import referenced_vertices
    from .writers import write_mesh_outputs

    row = {
        "file": job.display,
        "object": item.object_name if is_blend(job.path) else "",
        "vertices": int(len(item.vertices)),
        "faces": int(len(item.faces)),
        "reader": item.reader,
        "message": "",
    }
    t0 = time.perf_counter()
    try:
        result = compute_roughness(
            item.vertices, item.faces, **opts.params.as_kwargs(), backend=opts.backend, threads=opts.threads
        )
    except RoughnessError as exc:
        row.update(status="failed", message=str(exc), roughness_seconds=time.perf_counter() - t0)
        return row, None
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
        raise InputError(
            "a .blend file needs Blender: run under `blender --background --python "
            "blender_addon/cli.py -- roughness ...` or in a Python with the bpy module"
        )
    return read_blend_file(bpy, job, opts)


def process_file(job: FileJob, opts: Options, journal: Optional[Journal] = None) -> List[dict]:
    """Read, compute and write one input file; its rows."""
    if isinstance(job, dict):
        job = FileJob(**job)
    if isinstance(opts, dict):
        opts = Options.from_dict(opts)
    journal = journal if journal is not None else Journal()
    t_start = time.perf_counter()
    rows: List[dict] = []
    try:
        skipped = skip_whole_file(job, opts)
        if skipped is not None:
            return skipped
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
            t_item = time.perf_counter()
            try:
                row, computed = compute_item(job, entry, opts, journal)
            except (Interrupted, KeyboardInterrupt):
                raise
            except Exception as exc:  # a writer's failure is this mesh's
                row = _failed_row(job.display, "%s: %s" % (type(exc).__name__, exc), obj)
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
            except Exception as exc:
                for *_, row in done:
                    row["status"] = "failed"
                    row["message"] = _join(
                        row.get("message", ""), "blend/png output: %s: %s" % (type(exc).__name__, exc)
                    )
            extra = (time.perf_counter() - t_w) / len(done)
            for *_, row in done:
                row["write_seconds"] = row.get("write_seconds", 0.0) + extra
                row["seconds"] += extra
        good = [r for r in rows if r.get("status") in ("ok", "skipped")]
        if good and all(r.get("status") != "failed" for r in rows):
            write_record(opts, job, list(journal.paths) + _kept_outputs(opts, rows, items), rows, journal)
    except (Interrupted, KeyboardInterrupt):
        journal.take_back()
        raise
    except InputError as exc:
        rows.append(_failed_row(job.display, str(exc)))
    except MemoryError:
        rows.append(_failed_row(job.display, "out of memory"))
    except Exception as exc:  # the batch goes on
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
