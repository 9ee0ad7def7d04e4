"""Reading an input: the core's readers for every mesh format, Blender only
for ``.blend`` files.

The core reads OBJ, PLY, OFF and STL in every context (plain Python, the bpy
module, Blender's binary) as float64 in the file's vertex order, so a file's
map never depends on whether Blender is installed.  A ``.blend`` is opened
with its scripts off, whatever the preferences, and its text blocks and
Python-expression drivers are removed before anything is made from it
(:func:`strip_scripts`); the batch opens it in a child process
(:mod:`.schedulers`), where a crash costs that file only.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from .inputs import FileJob, path_hash
from .options import InputError, Options
from .outputs import safe_name


@dataclass
class MeshItem:
    """One mesh of a file, as arrays, and the base of its output names."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    base: str
    reader: str
    object_name: Optional[str] = None  # the object holding it in a .blend


def bpy_module():
    import bpy

    return bpy


def have_bpy():
    """Whether ``bpy`` can be imported here (Blender, or the bpy module)."""
    if "bpy" in sys.modules:
        return True
    import importlib.util

    return importlib.util.find_spec("bpy") is not None


def in_blender_binary():
    """Whether this is Blender's own executable (not the bpy module)."""
    bpy = sys.modules.get("bpy")
    return bool(bpy is not None and getattr(bpy.app, "binary_path", ""))


def read_mesh_file(job: FileJob) -> MeshItem:
    """An OBJ, PLY, OFF or STL file through the core's reader."""
    from ..core.io import MeshFormatError, load_mesh

    try:
        v, f = load_mesh(job.path)
    except MeshFormatError as exc:
        reason = getattr(exc, "reason", None) or str(exc)
        line = getattr(exc, "line", None)
        raise InputError(reason if line is None else "line %d: %s" % (line, reason)) from None
    except MemoryError:
        raise InputError("out of memory reading the file") from None
    except (OSError, ValueError) as exc:
        raise InputError(str(exc)) from None
    if len(f) == 0:
        raise InputError("the mesh has no faces")
    name = os.path.splitext(os.path.basename(job.path))[0]
    return MeshItem(name, np.asarray(v, dtype=np.float64), np.asarray(f), job.base, "core")


class _Captured:
    text = ""


@contextmanager
def quiet_blender():
    """Send what Blender prints from C (importer notes, "Saved ...", render
    times) to a temporary file instead of the batch's progress."""
    captured = _Captured()
    if os.environ.get("ROUGHNESS_VERBOSE"):
        yield captured
        return
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:
        yield captured
        return
    with tempfile.TemporaryFile(mode="w+b") as sink:
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            yield captured
        finally:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            except (OSError, ValueError):
                pass
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            captured.text = sink.read()[-20000:].decode("utf-8", "replace")


def open_blend(bpy, path):
    """Open a .blend with its scripts off (a registered text block would
    otherwise run, wherever auto-execution is allowed) and without its UI."""
    try:
        with quiet_blender():
            bpy.ops.wm.open_mainfile(filepath=path, load_ui=False, use_scripts=False)
    except Exception as exc:  # Blender raises RuntimeError and others
        msg = str(exc).strip().splitlines()
        raise InputError("Blender cannot open it (%s)" % (msg[-1] if msg else type(exc).__name__)) from None


def _ids(bpy):
    """Every ID of the open file, with the node trees embedded in materials,
    worlds, scenes, lights and textures (they are in no collection)."""
    for attr in dir(bpy.data):
        try:
            collection = getattr(bpy.data, attr)
        except Exception:  # an attribute that cannot be read here
            continue
        if not isinstance(collection, bpy.types.bpy_prop_collection):
            continue
        for id_ in collection:
            if not isinstance(id_, bpy.types.ID):
                break
            yield id_
            tree = getattr(id_, "node_tree", None)
            if isinstance(tree, bpy.types.ID):
                yield tree


def strip_scripts(bpy):
    """Remove what would run Python in the outputs made from this file: its
    text blocks (one registered as a module runs when the file is opened
    where scripts are allowed) and its drivers with a Python expression.
    The batch runs neither (the file is opened with scripts off), and a
    blend output must not carry them to whoever opens it.  Returns how many
    of each were removed."""
    texts = list(bpy.data.texts)
    for text in texts:
        bpy.data.texts.remove(text)
    drivers = 0
    for id_ in _ids(bpy):
        anim = getattr(id_, "animation_data", None)
        if anim is None:
            continue
        for fcurve in [fc for fc in anim.drivers if fc.driver.type == "SCRIPTED"]:
            anim.drivers.remove(fcurve)
            drivers += 1
    return len(texts), drivers


def object_bases(job: FileJob, names: List[str]):
    """``{object name: output base}`` for the objects of a .blend: the
    file's base and the object's name made safe; a name that meets another
    (``Part A``, ``Part_A``), or every name when :attr:`FileJob.hash_objects`,
    gets a hash of the raw name, so the bases are unique and known before
    anything is written."""
    plain = {n: "%s_%s" % (job.base, safe_name(n)) for n in names}
    count = {}
    for b in plain.values():
        count[b.lower()] = count.get(b.lower(), 0) + 1
    out = {}
    for n, b in plain.items():
        clash = count[b.lower()] > 1 and safe_name(n) != n
        out[n] = "%s_%s" % (b, path_hash(n)) if (job.hash_objects or clash) else b
    if len({b.lower() for b in out.values()}) < len(out):  # two clean names differing in case
        out = {n: "%s_%s" % (b, path_hash(n)) for n, b in plain.items()}
    return out


def read_blend_file(bpy, job: FileJob, opts: Options):
    """Open a .blend; one entry per mesh object, by name: a
    :class:`MeshItem`, or a row for an object that cannot be done (objects
    sharing a mesh are done once)."""
    from .. import bridge

    open_blend(bpy, job.path)
    strip_scripts(bpy)
    objects = sorted((o for o in bpy.data.objects if o.type == "MESH"), key=lambda o: o.name)
    bases = object_bases(job, [o.name for o in objects])
    entries = []
    seen = {}
    for obj in objects:
        key = obj.data.name_full
        if key in seen:
            entries.append(
                {
                    "file": job.display,
                    "object": obj.name,
                    "status": "skipped",
                    "message": "shares its mesh with %s, done once" % seen[key],
                }
            )
            continue
        seen[key] = obj.name
        try:
            v, f = bridge.mesh_arrays(obj)
        except Exception as exc:  # bridge errors name the object
            entries.append({"file": job.display, "object": obj.name, "status": "failed", "message": str(exc)})
            continue
        if len(v) == 0 or len(f) == 0:
            entries.append(
                {"file": job.display, "object": obj.name, "status": "failed", "message": "the mesh has no faces"}
            )
            continue
        entries.append(MeshItem(obj.name, v, f, bases[obj.name], "blender:blend", obj.name))
    if not entries:
        raise InputError("no mesh object in this .blend")
    return entries
