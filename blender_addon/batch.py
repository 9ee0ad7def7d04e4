"""Batch roughness over mesh files: finding the files, reading, computing,
writing the outputs and the summary.  The command line (:mod:`.cli`) only
parses options and calls :func:`run_batch`.

Three ways to run, one code path:

- plain Python without ``bpy``: OBJ, PLY and OFF are read by the core's
  readers; STL and ``.blend`` inputs and the ``blend``/``png`` outputs need
  Blender and say so;
- the ``bpy`` module, or Blender itself (``blender --background --python
  cli.py``, ``blender --command roughness``): OBJ, PLY and STL go through
  Blender's importers, ``.blend`` files are opened and every mesh object in
  them is computed.

Vertex order.  Per-vertex outputs line up with the file's vertices.  Blender's
PLY importers (3.4's ``import_mesh.ply``, 4.x/5.x's ``wm.ply_import``) keep the
file's vertices one for one.  Blender's OBJ importer drops vertices that no
face uses, and 3.4's splits ``o`` groups into objects; so every import is
checked against the vertex count the file declares (cheap: the PLY header, a
count of the OBJ's ``v`` lines), and when Blender's mesh does not match, the
file is read again with the core's reader and the row says so.  STL files
have no shared vertices: Blender merges them, in order of first appearance.

Faces.  Polygons read through Blender are fan-triangulated as the core's
reader does it, so that a file gives the same triangles whichever way it was
read; objects of a ``.blend`` are read as the add-on's operator reads them
(Blender's loop triangles, :func:`.bridge.mesh_arrays`).

Robustness.  A file that cannot be read, or holds no mesh, gives a failed row
with the reason, and the batch goes on.  Every output is written under a
temporary name (``.NAME.partial-PID.EXT`` in the output folder) and renamed
with :func:`os.replace` once complete, so an interrupted run never leaves a
half-written file under a final name; ``--skip-existing`` then redoes exactly
the files whose outputs are missing.
"""

from __future__ import annotations

import csv
import datetime
import glob as _glob
import io as _io
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "BatchUsageError",
    "FileJob",
    "Options",
    "FORMATS",
    "MESH_EXTENSIONS",
    "SUMMARY_COLUMNS",
    "discover",
    "expected_outputs",
    "process_file",
    "run_batch",
]

#: Output formats: per mesh (ply, npz, csv) and per input file (blend, png).
FORMATS = ("ply", "npz", "csv", "blend", "png")
MESH_FORMATS = ("ply", "npz", "csv")
FILE_FORMATS = ("blend", "png")
BLENDER_FORMATS = ("blend", "png")
DEFAULT_FORMATS = ("ply", "npz")

#: Input extensions, and which need Blender whatever the reader.
MESH_EXTENSIONS = (".obj", ".ply", ".stl", ".off", ".blend")
BLENDER_ONLY_EXTENSIONS = (".stl", ".blend")

#: Suffix of the outputs: ``<base>_roughness.<ext>``.
OUTPUT_SUFFIX = "_roughness"
SUMMARY_NAME = "summary"

#: Columns of summary.csv, in order (the masking ones only with --masking).
SUMMARY_COLUMNS = (
    "file", "object", "status", "vertices", "faces", "seconds",
    "min", "median", "max", "rough_share", "message", "reader",
    "read_seconds", "roughness_seconds", "write_seconds",
)
MASKING_COLUMNS = ("hausdorff_rough", "hausdorff_smooth", "msdm2_rough", "msdm2_smooth")

ROW_MARKER = "@@ROUGHNESS-ROW "


class BatchUsageError(ValueError):
    """Options that cannot work together here (exit code 2)."""


@dataclass
class Options:
    """What to compute and write.  Radii are fractions of the bounding-box
    side (the command line takes percentages)."""

    epsilon: float = 0.01
    curvature_radius: float = 0.005
    iterations: int = 5
    output_dir: str = "roughness_output"
    formats: Tuple[str, ...] = DEFAULT_FORMATS
    masking: bool = False
    masking_amplitude: float = 0.0015
    seed: int = 0
    skip_existing: bool = False
    reader: str = "auto"  # auto | core | blender: how OBJ and PLY are read
    color_range: Optional[Tuple[float, float]] = None
    png_size: Tuple[int, int] = (640, 480)
    use_blender: bool = False  # decided by run_batch: read/write through bpy
    # Processes for one mesh's window searches (core.parallel); None: one per
    # core. run_batch sets 1 when the files themselves run in parallel.
    workers: Optional[int] = None

    def to_dict(self):
        return asdict(self)

    @classmethod
    def from_dict(cls, d):
        d = dict(d)
        for key in ("formats", "png_size", "color_range"):
            if d.get(key) is not None:
                d[key] = tuple(d[key])
        return cls(**d)


@dataclass
class FileJob:
    """One input file and the base of its output names (relative to the
    output folder, without the ``_roughness.EXT`` suffix)."""

    path: str
    base: str
    display: str = ""
    size: int = 0

    def __post_init__(self):
        if not self.display:
            self.display = self.path


@dataclass
class MeshItem:
    """One mesh of a file, as arrays, and how it was read."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    reader: str
    note: str = ""
    object_name: Optional[str] = None  # the Blender object holding it, if any


# ---------------------------------------------------------------------------
# Finding the files


_GLOB_CHARS = re.compile(r"[*?\[]")


def _is_output_dir(path, output_dir):
    """Whether ``path`` lies inside the output folder (never an input)."""
    if not output_dir:
        return False
    out = os.path.realpath(output_dir)
    p = os.path.realpath(path)
    return p == out or p.startswith(out + os.sep)


def _scan_dir(root, recursive, output_dir):
    found = []
    if recursive:
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = sorted(d for d in dirnames if not d.startswith(".")
                                 and not _is_output_dir(os.path.join(dirpath, d), output_dir))
            for name in sorted(filenames):
                found.append(os.path.join(dirpath, name))
    else:
        for name in sorted(os.listdir(root)):
            p = os.path.join(root, name)
            if os.path.isfile(p):
                found.append(p)
    out = []
    for p in found:
        name = os.path.basename(p)
        if name.startswith(".") or os.path.splitext(name)[1].lower() not in MESH_EXTENSIONS:
            continue
        if _is_output_dir(p, output_dir):
            continue
        out.append(p)
    return out


def _failed_row(display, message, obj=""):
    return {"file": display, "object": obj, "status": "failed", "message": message}


def discover(inputs: Sequence[str], recursive: bool = False, output_dir: Optional[str] = None):
    """The files to process, as :class:`FileJob` s, and failed rows for the
    inputs that give none (missing file, empty glob, unsupported format).

    A folder gives its mesh files (``--recursive``: and its sub-folders',
    whose relative paths are kept in the output names); a glob is expanded
    (``**`` with ``--recursive``).  The output folder is never scanned.  Two
    inputs whose output names would collide get their extension appended
    (``bunny_obj``, ``bunny_ply``).
    """
    jobs: List[FileJob] = []
    problems = []
    seen = set()

    def add(path, base):
        real = os.path.realpath(path)
        if real in seen:
            return
        seen.add(real)
        try:
            size = os.path.getsize(path)
        except OSError:
            size = 0
        jobs.append(FileJob(path=os.path.abspath(path), base=base, display=path, size=size))

    def add_dir(root):
        files = _scan_dir(root, recursive, output_dir)
        if not files:
            problems.append(_failed_row(root, "no mesh file (%s) in this folder%s" % (
                ", ".join(MESH_EXTENSIONS), "" if recursive else " (use --recursive for sub-folders)")))
        for p in files:
            rel = os.path.relpath(p, root)
            add(p, os.path.splitext(rel)[0])

    for spec in inputs:
        if _GLOB_CHARS.search(spec) and not os.path.exists(spec):
            matches = sorted(_glob.glob(spec, recursive=recursive))
            if not matches:
                problems.append(_failed_row(spec, "no file matches this pattern"))
                continue
            for p in matches:
                if os.path.isdir(p):
                    add_dir(p)
                elif os.path.splitext(p)[1].lower() in MESH_EXTENSIONS:
                    if not _is_output_dir(p, output_dir):
                        add(p, os.path.splitext(os.path.basename(p))[0])
            continue
        if os.path.isdir(spec):
            add_dir(spec)
        elif not os.path.exists(spec):
            problems.append(_failed_row(spec, "no such file or folder"))
        else:
            ext = os.path.splitext(spec)[1].lower()
            if ext not in MESH_EXTENSIONS:
                problems.append(_failed_row(spec, "unsupported format %r (supported: %s)" % (
                    ext or os.path.basename(spec), ", ".join(MESH_EXTENSIONS))))
                continue
            add(spec, os.path.splitext(os.path.basename(spec))[0])

    # Collisions of output names (case-insensitively, for the file systems
    # that fold case): append the extension, then a counter.
    by_base: Dict[str, List[FileJob]] = {}
    for job in jobs:
        by_base.setdefault(job.base.lower(), []).append(job)
    taken = {k for k, v in by_base.items() if len(v) == 1}
    for key, group in by_base.items():
        if len(group) == 1:
            continue
        for job in group:
            ext = os.path.splitext(job.path)[1].lower().lstrip(".")
            base = "%s_%s" % (job.base, ext)
            k = 2
            while base.lower() in taken:
                base = "%s_%s%d" % (job.base, ext, k)
                k += 1
            taken.add(base.lower())
            job.base = base
    return jobs, problems


# ---------------------------------------------------------------------------
# Output names and atomic writing


def _safe_name(name):
    return re.sub(r"[^\w.-]+", "_", name).strip("._") or "mesh"


def mesh_base(job: FileJob, object_name: Optional[str]):
    """Output base of one mesh: the file's base, plus the object's name for
    a ``.blend`` input."""
    if object_name is None:
        return job.base
    return "%s_%s" % (job.base, _safe_name(object_name))


def mesh_outputs(opts: Options, base: str) -> List[str]:
    """Absolute paths of the per-mesh outputs of base ``base``."""
    out = [os.path.join(opts.output_dir, base + OUTPUT_SUFFIX + "." + fmt)
           for fmt in opts.formats if fmt in MESH_FORMATS]
    if opts.masking:
        out += [os.path.join(opts.output_dir, base + "_noise_rough.ply"),
                os.path.join(opts.output_dir, base + "_noise_smooth.ply"),
                os.path.join(opts.output_dir, base + "_masking.json")]
    return [os.path.abspath(p) for p in out]


def file_outputs(opts: Options, job: FileJob) -> List[str]:
    """Absolute paths of the per-file outputs (blend, png)."""
    return [os.path.abspath(os.path.join(opts.output_dir, job.base + OUTPUT_SUFFIX + "." + fmt))
            for fmt in opts.formats if fmt in FILE_FORMATS]


def expected_outputs(opts: Options, job: FileJob) -> Optional[List[str]]:
    """Every output of a single-mesh file, or ``None`` for a ``.blend``
    input (its objects are known only once it is open)."""
    if job.path.lower().endswith(".blend"):
        return None
    return mesh_outputs(opts, job.base) + file_outputs(opts, job)


def partial_name(final):
    d, name = os.path.split(final)
    stem, ext = os.path.splitext(name)
    return os.path.join(d, ".%s.partial-%d%s" % (stem, os.getpid(), ext))


def remove_stale_partials(final):
    """Remove the temporary files an interrupted run left for ``final``."""
    d, name = os.path.split(final)
    stem, ext = os.path.splitext(name)
    for p in _glob.glob(os.path.join(_glob.escape(d), ".%s.partial-*%s" % (_glob.escape(stem), ext))):
        try:
            os.remove(p)
        except OSError:
            pass


@contextmanager
def atomic_output(final):
    """Yield a temporary path beside ``final``; rename it to ``final`` when
    the block ends without error, remove it otherwise."""
    os.makedirs(os.path.dirname(final) or ".", exist_ok=True)
    remove_stale_partials(final)
    tmp = partial_name(final)
    try:
        yield tmp
        if not os.path.exists(tmp):
            raise OSError("the writer produced no file %s" % tmp)
        os.replace(tmp, final)
    finally:
        if os.path.exists(tmp):
            try:
                os.remove(tmp)
            except OSError:
                pass


# ---------------------------------------------------------------------------
# Reading


class InputError(Exception):
    """A file that cannot be processed, with the reason for the row."""


def _bpy():
    import bpy  # noqa: F401 - only ever called when Blender is there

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


def _referenced(n, faces):
    ref = np.zeros(n, dtype=bool)
    if len(faces):
        ref[np.asarray(faces).ravel()] = True
    return ref


def _declared_vertex_count(path, ext):
    """The vertex count the file declares: the PLY header's, or the OBJ's
    number of ``v`` lines; ``None`` when it cannot be told cheaply."""
    try:
        if ext == ".ply":
            with open(path, "rb") as f:
                head = f.read(65536)
            m = re.search(rb"(?m)^element[ \t]+vertex[ \t]+(\d+)", head)
            return int(m.group(1)) if m else None
        if ext == ".obj":
            with open(path, "rb") as f:
                data = f.read()
            return len(re.findall(rb"(?m)^[ \t]*v[ \t]", data))
    except OSError:
        return None
    return None


def _core_read(path):
    from .core.io import MeshFormatError, load_mesh

    try:
        v, f = load_mesh(path)
    except MeshFormatError as exc:
        raise InputError(exc.reason if exc.line is None else "line %d: %s" % (exc.line, exc.reason))
    except (OSError, ValueError) as exc:
        raise InputError(str(exc))
    return v, f


def _needs_blender_message(ext):
    what = "a .blend file" if ext == ".blend" else "STL"
    return ("%s needs Blender: run under `blender --background --python blender_addon/cli.py -- "
            "roughness ...` or in a Python with the bpy module" % what)


def read_plain(job: FileJob, opts: Options) -> List[MeshItem]:
    """Read a file without Blender (core readers)."""
    ext = os.path.splitext(job.path)[1].lower()
    if ext in BLENDER_ONLY_EXTENSIONS:
        raise InputError(_needs_blender_message(ext))
    v, f = _core_read(job.path)
    return [MeshItem(os.path.splitext(os.path.basename(job.path))[0], v, f, "core")]


# -- Blender ------------------------------------------------------------------


def _op_exists(op):
    try:
        op.get_rna_type()
        return True
    except Exception:  # noqa: BLE001 - missing operators raise various errors
        return False


def _op_props(op):
    try:
        return set(op.get_rna_type().properties.keys())
    except Exception:  # noqa: BLE001
        return set()


class _Captured:
    text = ""

    def tail(self, n=3):
        lines = [ln.strip() for ln in self.text.splitlines() if ln.strip()]
        return " | ".join(lines[-n:])


@contextmanager
def quiet_blender():
    """Send what Blender's operators print (importers' notes, "Saved ...",
    render times, EGL warnings) to a temporary file instead of the batch's
    progress; the text is kept for the error message when the block fails.
    Works on the file descriptors, since Blender writes from C."""
    captured = _Captured()
    if os.environ.get("ROUGHNESS_VERBOSE"):
        yield captured
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = []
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
            except Exception:  # noqa: BLE001
                pass
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            captured.text = sink.read()[-20000:].decode("utf-8", "replace")


def _importer(bpy, ext):
    """The Blender import operator for ``ext`` and its keyword arguments
    that keep the file's coordinates (no axis change, scale 1)."""
    ops = bpy.ops
    candidates = {
        ".obj": [ops.wm.obj_import, ops.import_scene.obj],
        ".ply": [ops.wm.ply_import, ops.import_mesh.ply],
        # 3.4 has an experimental wm.stl_import; the File menu's STL
        # importer there is import_mesh.stl.
        ".stl": ([ops.import_mesh.stl, ops.wm.stl_import] if bpy.app.version < (4, 0, 0)
                 else [ops.wm.stl_import, ops.import_mesh.stl]),
    }[ext]
    for op in candidates:
        if not _op_exists(op):
            continue
        props = _op_props(op)
        kw = {}
        for name, value in (("forward_axis", "Y"), ("up_axis", "Z"), ("axis_forward", "Y"),
                            ("axis_up", "Z"), ("global_scale", 1.0), ("use_scene_unit", False),
                            ("use_split_objects", False), ("use_split_groups", False),
                            ("merge_verts", False), ("import_vertex_groups", False),
                            ("clamp_size", 0.0)):
            if name in props:
                kw[name] = value
        return op, kw
    raise InputError("this Blender has no %s importer" % ext)


def _reset_scene(bpy):
    """An empty scene, with the factory UI (so that a written .blend opens
    with the standard screens)."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


def _blender_polygons(me):
    """The mesh's polygons fan-triangulated as the core's reader does, or its
    loop triangles if the polygons are not stored in loop order."""
    from .core.io import triangulate_polygons

    n = len(me.polygons)
    starts = np.empty(n, dtype=np.int32)
    totals = np.empty(n, dtype=np.int32)
    me.polygons.foreach_get("loop_start", starts)
    me.polygons.foreach_get("loop_total", totals)
    loops = np.empty(len(me.loops), dtype=np.int32)
    me.loops.foreach_get("vertex_index", loops)
    if n and not (starts == np.cumsum(totals) - totals).all():
        from . import bridge

        return bridge.read_triangles(me)
    return triangulate_polygons(loops, totals)


def _mesh_object(bpy, name, vertices, faces):
    """A new mesh object in the scene holding ``vertices``/``faces``."""
    me = bpy.data.meshes.new(name)
    n, m = len(vertices), len(faces)
    me.vertices.add(n)
    me.vertices.foreach_set("co", np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    me.loops.add(3 * m)
    me.loops.foreach_set("vertex_index", np.ascontiguousarray(faces, dtype=np.int32).ravel())
    me.polygons.add(m)
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * m, 3, dtype=np.int32))
    try:  # writable up to 3.x, derived from loop_start in 4.x
        me.polygons.foreach_set("loop_total", np.full(m, 3, dtype=np.int32))
    except Exception:  # noqa: BLE001
        pass
    me.update(calc_edges=True)
    me.validate(clean_customdata=False)  # never removes or reorders vertices
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _remove_objects(bpy, objects):
    for obj in objects:
        me = obj.data if obj.type == 'MESH' else None
        bpy.data.objects.remove(obj)
        if me is not None and me.users == 0:
            bpy.data.meshes.remove(me)


def read_blender_mesh_file(bpy, job: FileJob, opts: Options) -> List[MeshItem]:
    """Read OBJ/PLY/STL/OFF into an empty scene; the mesh is an object there
    (the blend and png outputs show it)."""
    ext = os.path.splitext(job.path)[1].lower()
    name = os.path.splitext(os.path.basename(job.path))[0]
    _reset_scene(bpy)
    use_core = ext == ".off" or (opts.reader == "core" and ext in (".obj", ".ply"))
    if use_core:
        v, f = _core_read(job.path)
        obj = _mesh_object(bpy, name, v, f)
        return [MeshItem(name, v, f, "core", "", obj.name)]

    op, kw = _importer(bpy, ext)
    before = set(bpy.data.objects)
    error = None
    try:
        with quiet_blender():
            op(filepath=job.path, **kw)
    except Exception as exc:  # noqa: BLE001 - importers raise RuntimeError and others
        error = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
    new = [o for o in bpy.data.objects if o not in before]
    meshes = [o for o in new if o.type == 'MESH']
    declared = _declared_vertex_count(job.path, ext)
    n_imported = sum(len(o.data.vertices) for o in meshes)

    problem = None
    if error is not None:
        problem = "Blender's importer failed (%s)" % error
    elif not meshes or n_imported == 0:
        problem = "Blender's importer found no mesh"
    elif len(meshes) > 1:
        problem = "Blender's importer made %d objects of it" % len(meshes)
    elif declared is not None and n_imported != declared:
        problem = ("Blender's importer kept %d of the file's %d vertices (it drops vertices "
                   "that no face uses)" % (n_imported, declared))

    if problem is None:
        obj = meshes[0]
        me = obj.data
        from . import bridge

        v = bridge.read_vertices(me)
        f = _blender_polygons(me)
        obj.name = name
        reader = "blender:" + op.idname_py()
        note = "STL: vertices merged by Blender, in order of first appearance" if ext == ".stl" else ""
        if len(f) == 0:
            raise InputError("the mesh has no faces")
        return [MeshItem(name, v, f, reader, note, obj.name)]

    if ext == ".stl" or opts.reader == "blender":
        if error is not None or not meshes:
            raise InputError(problem)
        raise InputError(problem + "; the file's vertex order cannot be kept (try --reader core)"
                         if ext != ".stl" else problem)
    # Fall back to the core's reader, which keeps every vertex in file order.
    _remove_objects(bpy, new)
    try:
        v, f = _core_read(job.path)
    except InputError as exc:
        raise InputError("%s; %s" % (problem, exc) if error is None else str(exc))
    obj = _mesh_object(bpy, name, v, f)
    return [MeshItem(name, v, f, "core", problem + "; read with the core's reader to keep the "
                     "file's vertex order", obj.name)]


def read_blend_file(bpy, job: FileJob, opts: Options):
    """Open a .blend; one entry per mesh object, by name: a
    :class:`MeshItem`, or a row for an object that cannot be done (objects
    sharing a mesh are done once)."""
    from . import bridge

    try:
        with quiet_blender():
            bpy.ops.wm.open_mainfile(filepath=job.path, load_ui=False)
    except Exception as exc:  # noqa: BLE001
        msg = str(exc).strip().splitlines()
        raise InputError("Blender cannot open it (%s)" % (msg[-1] if msg else type(exc).__name__))
    entries = []
    seen = {}
    for obj in sorted(bpy.data.objects, key=lambda o: o.name):
        if obj.type != 'MESH':
            continue
        key = obj.data.name_full
        if key in seen:
            entries.append({"file": job.display, "object": obj.name, "status": "skipped",
                            "message": "shares its mesh with %s, done once" % seen[key]})
            continue
        seen[key] = obj.name
        try:
            v, f = bridge.mesh_arrays(obj)
        except Exception as exc:  # noqa: BLE001
            entries.append(_failed_row(job.display, str(exc), obj.name))
            continue
        if len(v) == 0 or len(f) == 0:
            entries.append(_failed_row(job.display, "the mesh has no faces", obj.name))
            continue
        entries.append(MeshItem(obj.name, v, f, "blender:blend", "", obj.name))
    if not entries:
        raise InputError("no mesh object in this .blend")
    return entries


# ---------------------------------------------------------------------------
# Computing and writing one mesh


def _classify(roughness, valid):
    """The rough cluster (exact 1-D 2-means), or ``None`` while the core has
    no classifier."""
    try:
        from .core.masking import classify_rough
    except ImportError:
        return None
    return np.asarray(classify_rough(roughness, valid=valid), dtype=bool)


def _colors(values, valid, opts, linear):
    from .core.colormap import auto_range, roughness_colors

    if opts.color_range is not None:
        lo, hi = opts.color_range
    else:
        lo, hi = auto_range(values[valid] if valid.any() else values)
    colors, _ = roughness_colors(values, lo, hi, linear=linear)
    return colors


def _write_npz(path, item, result, rough, opts):
    arrays = dict(
        roughness=result.roughness, curvature=result.curvature,
        curvature_smoothed=result.curvature_smoothed,
        vertices=np.asarray(item.vertices, dtype=np.float64),
        faces=np.asarray(item.faces, dtype=np.int64),
        epsilon=np.float64(opts.epsilon), curvature_radius=np.float64(opts.curvature_radius),
        iterations=np.int64(opts.iterations), maxdim=np.float64(result.maxdim),
    )
    if rough is not None:
        arrays["rough"] = rough
    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def _write_csv(path, item, result, rough):
    n = len(item.vertices)
    cols = [np.arange(n), item.vertices[:, 0], item.vertices[:, 1], item.vertices[:, 2],
            result.roughness, result.curvature, result.curvature_smoothed]
    header = "index,x,y,z,roughness,curvature,curvature_smoothed"
    fmt = ["%d"] + ["%.9g"] * 6
    if rough is not None:
        cols.append(rough.astype(np.int64))
        header += ",rough"
        fmt.append("%d")
    table = np.column_stack(cols)
    with open(path, "w", newline="\n") as f:
        np.savetxt(f, table, fmt=fmt, delimiter=",", header=header, comments="")


def _masking(item, rough, valid, opts, outputs):
    """The two noised variants (noise on the rough cluster, on the smooth
    one), written as PLY, and their distances to the original."""
    from .core.distance import hausdorff_mean
    from .core.msdm2 import msdm2
    from .core.io import save_ply
    from .core.masking import masking_noise

    v, f = item.vertices, item.faces
    d = float(np.ptp(v[valid], axis=0).max()) if valid.any() else 0.0
    out = {"amplitude": opts.masking_amplitude, "seed": opts.seed, "maxdim": d,
           "rough_vertices": int(rough.sum()), "smooth_vertices": int((valid & ~rough).sum())}
    for cluster, mask, path in (("rough", rough, outputs[0]), ("smooth", valid & ~rough, outputs[1])):
        noisy = masking_noise(v, mask, amplitude=opts.masking_amplitude, seed=opts.seed, maxdim=d)
        with atomic_output(path) as tmp:
            save_ply(tmp, noisy, f)
        h = float(hausdorff_mean(v, f, noisy, f))
        out["hausdorff_" + cluster] = h / d if d > 0 else float("nan")
        out["hausdorff_%s_model_units" % cluster] = h
        out["msdm2_" + cluster] = float(msdm2(v, f, noisy, f))
    with atomic_output(outputs[2]) as tmp:
        with open(tmp, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


def _stats(values, valid):
    vals = values[valid] if valid.any() else values
    if vals.size == 0:
        return {}
    return {"min": float(vals.min()), "median": float(np.median(vals)), "max": float(vals.max())}


def compute_item(job, item, opts, bpy=None):
    """Compute one mesh and write its per-mesh outputs; return its row and
    the result (``None`` on failure)."""
    from .core import RoughnessError, compute_roughness
    from .core.io import save_ply

    row = {"file": job.display, "object": item.object_name if job.path.lower().endswith(".blend") else "",
           "vertices": int(len(item.vertices)), "faces": int(len(item.faces)),
           "reader": item.reader, "message": item.note}
    t0 = time.perf_counter()
    try:
        result = compute_roughness(item.vertices, item.faces, epsilon=opts.epsilon,
                                   curvature_radius=opts.curvature_radius,
                                   iterations=opts.iterations, workers=opts.workers)
    except RoughnessError as exc:
        row.update(status="failed", message=_join(item.note, str(exc)))
        row["roughness_seconds"] = time.perf_counter() - t0
        return row, None, None
    valid = _referenced(len(item.vertices), item.faces)
    rough = _classify(result.roughness, valid)
    t1 = time.perf_counter()
    row["roughness_seconds"] = t1 - t0
    row.update(_stats(result.roughness, valid))
    row["rough_share"] = (float(rough[valid].mean()) if rough is not None and valid.any() else None)
    if rough is None:
        row["message"] = _join(row["message"], "no rough/smooth classification (core.masking is missing)")
    if result.coarse:
        row["message"] = _join(row["message"], "the mean edge (%.2f%% of the box) is longer than "
                               "epsilon: the map measures the tessellation as much as the surface"
                               % (100 * result.mean_edge_length))

    base = mesh_base(job, item.object_name if job.path.lower().endswith(".blend") else None)
    outputs = mesh_outputs(opts, base)
    k = 0
    for fmt in opts.formats:
        if fmt not in MESH_FORMATS:
            continue
        path = outputs[k]
        k += 1
        with atomic_output(path) as tmp:
            if fmt == "ply":
                save_ply(tmp, item.vertices, item.faces, _colors(result.roughness, valid, opts, False))
            elif fmt == "npz":
                _write_npz(tmp, item, result, rough, opts)
            elif fmt == "csv":
                _write_csv(tmp, item, result, rough)
    if opts.masking:
        if rough is None:
            raise InputError("--masking needs the core's classifier (core.masking), missing here")
        row.update({key: value for key, value in _masking(item, rough, valid, opts, outputs[k:]).items()
                    if key in MASKING_COLUMNS})
    row["write_seconds"] = time.perf_counter() - t1
    row["status"] = "ok"
    return row, result, valid


def _join(*parts):
    return "; ".join(p for p in parts if p)


# -- Blender outputs ---------------------------------------------------------


def _setup_view(bpy, objects, opts):
    """Attribute colours in every 3D view and in Workbench, a camera that
    frames ``objects``: what the blend opens with and the png shows."""
    from mathutils import Vector

    scene = bpy.context.scene
    for screen in bpy.data.screens:
        for area in screen.areas:
            if area.type != 'VIEW_3D':
                continue
            for space in area.spaces:
                if space.type == 'VIEW_3D':
                    space.shading.type = 'SOLID'
                    space.shading.color_type = 'VERTEX'
    shading = scene.display.shading
    shading.light = 'STUDIO'
    shading.color_type = 'VERTEX'
    scene.render.engine = 'BLENDER_WORKBENCH'
    try:
        scene.view_settings.view_transform = 'Standard'
    except TypeError:
        pass
    scene.render.resolution_x, scene.render.resolution_y = opts.png_size
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = 'PNG'

    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for obj in objects:
        corners = np.array([tuple(obj.matrix_world @ Vector(c)) for c in obj.bound_box])
        lo = np.minimum(lo, corners.min(axis=0))
        hi = np.maximum(hi, corners.max(axis=0))
    if not np.isfinite(lo).all():
        lo, hi = np.zeros(3), np.ones(3)
    center = Vector(((lo + hi) / 2).tolist())
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    cam_data = bpy.data.cameras.new("Roughness Camera")
    cam_data.lens = 50.0
    cam = bpy.data.objects.new("Roughness Camera", cam_data)
    scene.collection.objects.link(cam)
    direction = Vector((0.55, -1.0, 0.45)).normalized()
    # Fit the bounding sphere in the smaller field of view.
    fov = cam_data.angle * min(opts.png_size) / max(opts.png_size)
    distance = radius / math.sin(fov / 2) * 1.05
    cam.location = center + direction * distance
    cam.rotation_euler = (-direction).to_track_quat('-Z', 'Y').to_euler()
    cam_data.clip_start = distance / 1000
    cam_data.clip_end = distance * 10
    scene.camera = cam


def write_blender_outputs(bpy, job, done, opts):
    """Write the attributes on the objects of ``done`` (pairs of item and
    result), then the blend and png outputs of the file."""
    from . import bridge

    outputs = dict(zip([f for f in opts.formats if f in FILE_FORMATS], file_outputs(opts, job)))
    if not outputs:
        return
    objects = []
    with bridge.object_mode(bpy.context):
        for item, result, valid in done:
            obj = bpy.data.objects.get(item.object_name)
            if obj is None or not bridge.is_editable(obj):
                continue
            bridge.write_roughness(obj, result.roughness, _colors(result.roughness, valid, opts, True))
            objects.append(obj)
    _setup_view(bpy, objects, opts)
    if "blend" in outputs:
        with atomic_output(outputs["blend"]) as tmp:
            with quiet_blender():
                bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, check_existing=False)
    if "png" in outputs:
        scene = bpy.context.scene
        with atomic_output(outputs["png"]) as tmp:
            scene.render.filepath = tmp
            with quiet_blender():
                bpy.ops.render.render(write_still=True)


# ---------------------------------------------------------------------------
# One file


def _all_exist(paths):
    return all(os.path.isfile(p) for p in paths)


def _skipped_row(job, opts, base, obj=""):
    """A row for a mesh whose outputs all exist, with the figures read back
    from its npz when there is one."""
    row = {"file": job.display, "object": obj, "status": "skipped",
           "message": "outputs exist (--skip-existing)"}
    npz = os.path.join(opts.output_dir, base + OUTPUT_SUFFIX + ".npz")
    if os.path.isfile(npz):
        try:
            with np.load(npz) as data:
                r = data["roughness"]
                faces = data["faces"] if "faces" in data else np.zeros((0, 3), np.int64)
                valid = _referenced(len(r), faces) if len(faces) else np.ones(len(r), bool)
                row.update(vertices=int(len(r)), faces=int(len(faces)), **_stats(r, valid))
                if "rough" in data:
                    row["rough_share"] = float(data["rough"][valid].mean()) if valid.any() else None
        except Exception:  # noqa: BLE001 - a bad npz is not this run's failure
            pass
    return row


def process_file(job: FileJob, opts: Options) -> List[dict]:
    """Read, compute and write one input file; never raises for a bad file:
    every problem becomes a failed row."""
    if isinstance(job, dict):  # from another process
        job = FileJob(**job)
    if isinstance(opts, dict):
        opts = Options.from_dict(opts)
    t_start = time.perf_counter()
    rows: List[dict] = []
    try:
        if opts.skip_existing:
            expected = expected_outputs(opts, job)
            if expected is not None and _all_exist(expected):
                return [_skipped_row(job, opts, job.base)]
        bpy = _bpy() if opts.use_blender else None
        if bpy is None:
            entries = read_plain(job, opts)
        elif job.path.lower().endswith(".blend"):
            entries = read_blend_file(bpy, job, opts)
        else:
            entries = read_blender_mesh_file(bpy, job, opts)
        items = [e for e in entries if isinstance(e, MeshItem)]
        read_s = (time.perf_counter() - t_start) / max(len(items), 1)
        done = []
        is_blend = job.path.lower().endswith(".blend")
        file_level = file_outputs(opts, job)

        def base_of(item):
            return mesh_base(job, item.object_name if is_blend else None)

        complete = {id(item): opts.skip_existing and _all_exist(mesh_outputs(opts, base_of(item)))
                    for item in items}
        if file_level and not (all(complete.values()) and _all_exist(file_level)):
            # The blend and png outputs hold every mesh of the file: redo them all.
            complete = dict.fromkeys(complete, False)
        for item in entries:
            if isinstance(item, dict):  # an object that cannot be done
                rows.append(item)
                continue
            t_item = time.perf_counter()
            base = base_of(item)
            if complete[id(item)]:
                rows.append(_skipped_row(job, opts, base, item.object_name if is_blend else ""))
                continue
            try:
                row, result, valid = compute_item(job, item, opts, bpy)
            except Exception as exc:  # noqa: BLE001 - a writer's failure is this mesh's
                row = _failed_row(job.display, "%s: %s" % (type(exc).__name__, exc),
                                  item.object_name if is_blend else "")
                row.update(vertices=len(item.vertices), faces=len(item.faces), reader=item.reader)
                result = None
            row["read_seconds"] = read_s
            row["seconds"] = read_s + (time.perf_counter() - t_item)
            rows.append(row)
            if result is not None:
                done.append((item, result, valid, row))
        if bpy is not None and done:
            t_w = time.perf_counter()
            try:
                write_blender_outputs(bpy, job, [(i, r, v) for i, r, v, _ in done], opts)
            except Exception as exc:  # noqa: BLE001
                for *_, row in done:
                    row["status"] = "failed"
                    row["message"] = _join(row.get("message", ""), "blend/png output: %s: %s" % (
                        type(exc).__name__, exc))
            extra = (time.perf_counter() - t_w) / len(done)
            for *_, row in done:
                row["write_seconds"] = row.get("write_seconds", 0.0) + extra
                row["seconds"] += extra
    except InputError as exc:
        rows.append(_failed_row(job.display, str(exc)))
    except MemoryError:
        rows.append(_failed_row(job.display, "out of memory"))
    except Exception as exc:  # noqa: BLE001 - the batch goes on
        traceback.print_exc(file=sys.stderr)
        rows.append(_failed_row(job.display, "unexpected %s: %s" % (type(exc).__name__, exc)))
    for row in rows:
        row.setdefault("seconds", time.perf_counter() - t_start)
    return rows


# ---------------------------------------------------------------------------
# The batch: scheduling, progress, summary


def _fmt_seconds(s):
    if s is None or not math.isfinite(s):
        return "?"
    s = max(0.0, s)
    if s < 60:
        return "%.0f s" % s if s >= 10 else "%.1f s" % s
    m, s = divmod(int(round(s)), 60)
    if m < 60:
        return "%d min %02d s" % (m, s)
    h, m = divmod(m, 60)
    return "%d h %02d min" % (h, m)


def _fmt_value(v):
    if v is None or v == "":
        return "-"
    if isinstance(v, float):
        return "%.4g" % v
    return str(v)


class Progress:
    """Per-file progress lines with an estimate of the time left, from the
    bytes done so far (file sizes are known before reading)."""

    def __init__(self, jobs, stream=None, quiet=False):
        self.total = len(jobs)
        self.total_bytes = sum(self.weight(j) for j in jobs) or 1
        self.done = 0
        self.done_bytes = 0
        self.t0 = time.perf_counter()
        self.stream = stream or sys.stdout
        self.quiet = quiet
        self.width = len(str(self.total))

    #: A fixed cost per file, in bytes, so that a tiny (or broken) first
    #: file does not make the estimate explode.
    PER_FILE_BYTES = 64 * 1024

    @classmethod
    def weight(cls, job):
        return max(job.size, 0) + cls.PER_FILE_BYTES

    def file_done(self, job, rows):
        self.done += 1
        self.done_bytes += self.weight(job)
        if self.quiet:
            return
        elapsed = time.perf_counter() - self.t0
        left = self.total_bytes - self.done_bytes
        eta = elapsed / self.done_bytes * left if self.done_bytes else float("nan")
        for row in rows:
            what = job.display + (":" + row["object"] if row.get("object") else "")
            if row.get("status") == "ok":
                share = row.get("rough_share")
                detail = "%s vertices, %.2f s, roughness %s / %s / %s%s" % (
                    format(row.get("vertices", 0), ","), row.get("seconds", 0.0),
                    _fmt_value(row.get("min")), _fmt_value(row.get("median")),
                    _fmt_value(row.get("max")),
                    ", rough %.1f%%" % (100 * share) if share is not None else "")
            else:
                detail = row.get("message", "")
            status = row.get("status", "?")
            line = "[%*d/%d] %-7s %s: %s" % (self.width, self.done, self.total, status, what, detail)
            if row.get("status") == "ok" and row.get("message"):
                line += "  (%s)" % row["message"]
            self.stream.write(line + "\n")
        self.stream.write("%*s elapsed %s, about %s left\n" % (
            2 * self.width + 3, "", _fmt_seconds(elapsed),
            "0 s" if left <= 0 else _fmt_seconds(eta)))
        self.stream.flush()


def _row_values(row, columns):
    out = []
    for c in columns:
        v = row.get(c, "")
        if v is None:
            v = ""
        elif isinstance(v, float):
            v = repr(v) if math.isfinite(v) else ""
        out.append(v)
    return out


def format_table(rows, masking=False):
    """The summary as a text table."""
    cols = [("file", "file"), ("vertices", "vertices"), ("seconds", "seconds"),
            ("min", "min R"), ("median", "median R"), ("max", "max R"),
            ("rough_share", "rough %"), ("status", "status")]
    if masking:
        cols[-1:-1] = [("msdm2_rough", "MSDM2 rough"), ("msdm2_smooth", "MSDM2 smooth")]
    table = [[title for _, title in cols]]
    for row in rows:
        line = []
        for key, _ in cols:
            v = row.get(key)
            if key == "file":
                v = row.get("file", "") + (":" + row["object"] if row.get("object") else "")
            elif key == "vertices":
                v = format(v, ",") if isinstance(v, int) else "-"
            elif key == "seconds":
                v = "%.2f" % v if isinstance(v, (int, float)) else "-"
            elif key == "rough_share":
                v = "%.1f" % (100 * v) if isinstance(v, (int, float)) else "-"
            else:
                v = _fmt_value(v)
            line.append(v)
        table.append(line)
    widths = [max(len(r[i]) for r in table) for i in range(len(cols))]
    right = {"vertices", "seconds", "min", "median", "max", "rough_share", "msdm2_rough", "msdm2_smooth"}
    lines = []
    for k, r in enumerate(table):
        cells = [(c.rjust(w) if cols[i][0] in right else c.ljust(w)) for i, (c, w) in enumerate(zip(r, widths))]
        lines.append("  ".join(cells).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def write_summary(opts, rows, info):
    """summary.json and summary.csv in the output folder (atomically)."""
    os.makedirs(opts.output_dir, exist_ok=True)
    columns = list(SUMMARY_COLUMNS) + (list(MASKING_COLUMNS) if opts.masking else [])
    json_path = os.path.abspath(os.path.join(opts.output_dir, SUMMARY_NAME + ".json"))
    csv_path = os.path.abspath(os.path.join(opts.output_dir, SUMMARY_NAME + ".csv"))
    clean_rows = [{c: row.get(c) for c in columns} for row in rows]
    doc = dict(info)
    doc["rows"] = clean_rows
    with atomic_output(json_path) as tmp:
        with open(tmp, "w") as f:
            json.dump(doc, f, indent=2, allow_nan=False, default=_json_default)
    with atomic_output(csv_path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(columns)
            for row in rows:
                w.writerow(_row_values(row, columns))
    return json_path, csv_path


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    return str(o)


def _clean_for_json(rows):
    for row in rows:
        for k, v in list(row.items()):
            if isinstance(v, float) and not math.isfinite(v):
                row[k] = None
    return rows


def _balance(jobs, n):
    """Split ``jobs`` into ``n`` lists of about equal total size (largest
    first, each to the lightest list)."""
    bins = [[] for _ in range(n)]
    loads = [0] * n
    for job in sorted(jobs, key=lambda j: -j.size):
        k = loads.index(min(loads))
        bins[k].append(job)
        loads[k] += max(job.size, 1)
    return [b for b in bins if b]


def _run_serial(jobs, opts, on_done):
    for job in jobs:
        on_done(job, process_file(job, opts))


def _pool_init(use_blender):
    """In a spawned worker: drop the folders of the bpy module's own scripts
    that the parent's ``sys.path`` gained when it imported ``bpy`` (its
    ``scripts/modules`` has a ``bpy`` package that would shadow the real one),
    then import what the files need, so that the first file's time is not
    the start-up's."""
    if "bpy" not in sys.modules:
        marker = os.sep + "bpy" + os.sep
        sys.path[:] = [p for p in sys.path if marker not in os.path.abspath(p) + os.sep]
    from . import core  # noqa: F401
    from .core import io  # noqa: F401

    if use_blender:
        _bpy()


def _run_pool(jobs, opts, n, on_done, log):
    """Plain Python (with or without the bpy module): a pool of ``n``
    processes, started fresh (spawn: never fork a process holding bpy)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")
    d = opts.to_dict()
    with ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_pool_init,
                             initargs=(opts.use_blender,)) as pool:
        futures = {pool.submit(process_file, asdict(job), d): job for job in
                   sorted(jobs, key=lambda j: -j.size)}
        for fut in as_completed(futures):
            job = futures[fut]
            try:
                rows = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker died
                rows = [_failed_row(job.display, "worker process failed: %s: %s" % (
                    type(exc).__name__, exc))]
            on_done(job, rows)


def cli_script_path():
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "cli.py")


def _worker_command(plan):
    """The command line of a worker process running cli.py on ``plan``: a
    background Blender inside Blender's executable, this Python (which has
    the bpy module) otherwise."""
    if in_blender_binary():
        return [_bpy().app.binary_path, "--background", "--factory-startup",
                "--python-exit-code", "1", "--python", cli_script_path(), "--",
                "roughness", "--worker-plan", plan]
    return [sys.executable, cli_script_path(), "roughness", "--worker-plan", plan]


def _run_subprocesses(jobs, opts, n, on_done, log):
    """``n`` worker processes (see :func:`_worker_command`), each running
    cli.py on a share of the files and printing one marked JSON line per
    file; this process prints the progress and writes the summary.

    Used with Blender, where a process pool cannot be: Blender's executable
    is no Python interpreter, and a pool's workers re-run the parent's main
    script and inherit its ``sys.path`` (with the bpy module, that breaks
    ``import bpy``; in an installed extension, the package is not even
    importable by its name)."""
    by_path = {job.path: job for job in jobs}
    shares = _balance(jobs, n)
    tmpdir = tempfile.mkdtemp(prefix="roughness-jobs-")
    procs = []
    lock = threading.Lock()
    events = []
    cond = threading.Condition(lock)
    for k, share in enumerate(shares):
        plan = os.path.join(tmpdir, "plan-%d.json" % k)
        with open(plan, "w") as f:
            json.dump({"options": opts.to_dict(), "jobs": [asdict(j) for j in share]}, f)
        p = subprocess.Popen(_worker_command(plan), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             errors="replace", bufsize=1)
        procs.append((p, share))

    def reader(p, share):
        tail = []
        seen = set()
        for line in p.stdout:
            at = line.find(ROW_MARKER)
            if at >= 0:
                if at:
                    tail.append(line[:at])
                msg = json.loads(line[at + len(ROW_MARKER):])
                seen.add(msg["path"])
                with cond:
                    events.append((msg["path"], msg["rows"]))
                    cond.notify()
            else:
                tail.append(line.rstrip("\n"))
                del tail[:-40]
        code = p.wait()
        with cond:
            for job in share:
                if job.path not in seen:
                    events.append((job.path, [_failed_row(
                        job.display, "worker Blender exited with code %s before this file: %s" % (
                            code, " | ".join(t for t in tail[-5:] if t.strip())))]))
            events.append((None, None))
            cond.notify()

    threads = [threading.Thread(target=reader, args=pp, daemon=True) for pp in procs]
    for t in threads:
        t.start()
    finished = 0
    try:
        while finished < len(threads):
            with cond:
                while not events:
                    cond.wait()
                path, rows = events.pop(0)
            if path is None:
                finished += 1
                continue
            on_done(by_path[path], rows)
    finally:
        for p, _ in procs:
            if p.poll() is None:
                p.terminate()
        for name in os.listdir(tmpdir):
            os.remove(os.path.join(tmpdir, name))
        os.rmdir(tmpdir)


def run_worker_plan(plan_path):
    """The child side of :func:`_run_subprocesses`."""
    with open(plan_path) as f:
        plan = json.load(f)
    opts = Options.from_dict(plan["options"])
    for d in plan["jobs"]:
        job = FileJob(**d)
        rows = _clean_for_json(process_file(job, opts))
        # A newline first: Blender's importers may leave a line unfinished.
        sys.stdout.write("\n" + ROW_MARKER + json.dumps({"path": job.path, "rows": rows},
                                                 default=_json_default) + "\n")
        sys.stdout.flush()
    return 0


def check_options(opts: Options, jobs: Sequence[FileJob]):
    """Decide whether Blender is used; raise :class:`BatchUsageError` for
    what cannot work here."""
    bpy_here = have_bpy()
    blender_formats = [f for f in opts.formats if f in BLENDER_FORMATS]
    if not bpy_here:
        if blender_formats:
            raise BatchUsageError(
                "--formats %s needs Blender: run under `blender --background --python "
                "blender_addon/cli.py -- roughness ...` or in a Python with the bpy module"
                % ",".join(blender_formats))
        if opts.reader == "blender":
            raise BatchUsageError("--reader blender needs Blender (no bpy module in this Python)")
        opts.use_blender = False
        return opts
    needs = (opts.reader != "core" or blender_formats
             or any(os.path.splitext(j.path)[1].lower() in BLENDER_ONLY_EXTENSIONS for j in jobs))
    opts.use_blender = bool(needs)
    return opts


def environment_info():
    bpy = sys.modules.get("bpy")
    if bpy is None:
        return {"python": sys.version.split()[0], "numpy": np.__version__, "blender": None,
                "mode": "python"}
    return {"python": sys.version.split()[0], "numpy": np.__version__,
            "blender": bpy.app.version_string,
            "mode": "blender" if in_blender_binary() else "bpy-module"}


def run_batch(inputs, opts: Options, recursive=False, jobs=1, quiet=False, argv=None,
              stream=None) -> int:
    """Run the batch and write the summary; return the exit code (0 all
    succeeded, 1 some failed).  Raises :class:`BatchUsageError` before doing
    anything when the options cannot work."""
    stream = stream or sys.stdout
    t0 = time.perf_counter()
    started = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    file_jobs, problems = discover(inputs, recursive, opts.output_dir)
    opts = check_options(opts, file_jobs)
    if opts.use_blender:
        _bpy()

    def log(msg):
        if not quiet:
            stream.write(msg + "\n")
            stream.flush()

    n = max(1, int(jobs))
    mode = "in this process"
    runner = None
    if n > 1 and len(file_jobs) > 1:
        n = min(n, len(file_jobs))
        if opts.use_blender and in_blender_binary():
            runner, mode = _run_subprocesses, "%d Blender processes" % n
        elif opts.use_blender and "bpy" in sys.modules and not getattr(
                sys.modules["bpy"].app, "binary_path", ""):
            runner, mode = _run_subprocesses, "%d processes (bpy module)" % n
        elif not opts.use_blender:
            runner, mode = _run_pool, "%d processes" % n
        else:
            log("--jobs %d: no way to start more Blenders here, running one file at a time" % n)
            n = 1
    else:
        n = 1
    if n > 1:
        opts = replace(opts, workers=1)  # the cores already go to the files
    for row in problems:
        log("        %s: %s" % (row["file"], row["message"]))
    total_mb = sum(j.size for j in file_jobs) / 1e6
    log("roughness: %d file%s (%.1f MB) -> %s, %s, epsilon %g%%, curvature radius %g%%, "
        "%d iteration%s" % (len(file_jobs), "" if len(file_jobs) == 1 else "s", total_mb,
                            opts.output_dir, mode, 100 * opts.epsilon,
                            100 * opts.curvature_radius, opts.iterations,
                            "" if opts.iterations == 1 else "s"))
    os.makedirs(opts.output_dir, exist_ok=True)

    rows_by_path: Dict[str, List[dict]] = {}
    progress = Progress(file_jobs, stream, quiet)

    def on_done(job, rows):
        rows_by_path[job.path] = rows
        progress.file_done(job, rows)

    # Files whose outputs all exist are skipped here, without a worker.
    todo = []
    for job in file_jobs:
        expected = expected_outputs(opts, job) if opts.skip_existing else None
        if expected is not None and _all_exist(expected):
            on_done(job, [_skipped_row(job, opts, job.base)])
        else:
            todo.append(job)
    interrupted = False
    try:
        if runner is None or len(todo) < 2:
            _run_serial(todo, opts, on_done)
        else:
            runner(todo, opts, min(n, len(todo)), on_done, log)
    except KeyboardInterrupt:
        interrupted = True
        log("interrupted: the summary lists the files done so far")

    rows = list(problems)
    for job in file_jobs:
        if job.path in rows_by_path:
            rows.extend(rows_by_path[job.path])
        elif interrupted:
            rows.append({"file": job.display, "object": "", "status": "not run",
                         "message": "the batch was interrupted"})
    rows = _clean_for_json(rows)
    n_ok = sum(r.get("status") == "ok" for r in rows)
    n_skip = sum(r.get("status") == "skipped" for r in rows)
    n_fail = len(rows) - n_ok - n_skip
    wall = time.perf_counter() - t0
    info = {
        "command": list(argv) if argv is not None else None,
        "started": started,
        "wall_seconds": wall,
        "environment": dict(environment_info(), jobs=n),
        "parameters": {"epsilon_percent": 100 * opts.epsilon,
                       "curvature_radius_percent": 100 * opts.curvature_radius,
                       "iterations": opts.iterations, "formats": list(opts.formats),
                       "masking": opts.masking,
                       "masking_amplitude_percent": 100 * opts.masking_amplitude,
                       "seed": opts.seed, "reader": opts.reader,
                       "color_range": list(opts.color_range) if opts.color_range else None},
        "totals": {"files": len(file_jobs), "rows": len(rows), "ok": n_ok, "skipped": n_skip,
                   "failed": n_fail,
                   "vertices": int(sum(r.get("vertices") or 0 for r in rows if r.get("status") == "ok")),
                   "interrupted": interrupted},
    }
    json_path, csv_path = write_summary(opts, rows, info)
    stream.write("\n" + format_table(rows, opts.masking) + "\n\n")
    stream.write("%d ok, %d skipped, %d failed in %s; summary: %s, %s\n" % (
        n_ok, n_skip, n_fail, _fmt_seconds(wall), json_path, csv_path))
    stream.flush()
    if interrupted:
        return 130
    return 0 if n_fail == 0 else 1
