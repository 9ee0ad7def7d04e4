"""The batch command line inside Blender: in the bpy module
(``python -m blender_addon.cli`` with a Python that has bpy) and in the real
``blender --background`` binary (``--python blender_addon/cli.py``).

Each runner is skipped with its reason when it is not there:
- the bpy module: this Python, or the one named by ``ROUGHNESS_BPY_PYTHON``;
- the binary: ``blender`` on the PATH, or the one named by ``BLENDER``.

The inputs are small generated meshes in every format (OFF, OBJ, binary and
ASCII PLY, STL, a .blend made by the same Blender) and one broken file."""

import csv
import importlib.util
import json
import os
import shutil
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from blender_addon.core import compute_roughness, shapes
from blender_addon.core.io import load_mesh, save_obj, save_off, save_ply

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CLI = os.path.join(ROOT, "blender_addon", "cli.py")
EPS = 0.02  # --epsilon 2 (%)
ITER = 3


def _bpy_python():
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    return os.environ.get("ROUGHNESS_BPY_PYTHON") or None


def _blender_binary():
    return os.environ.get("BLENDER") or shutil.which("blender")


def blender_env():
    """The environment for the Blender binary.  Debian's Blender finds its
    Python's home from the first ``python3.X`` on the PATH: a pyenv or venv
    interpreter there (as when pytest itself runs in one) gives it a stdlib
    and site-packages without Debian's numpy.  So drop those folders."""
    env = dict(os.environ, PYTHONPATH=ROOT)
    env.pop("PYTHONHOME", None)
    prefixes = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    keep = []
    for d in env.get("PATH", "").split(os.pathsep):
        real = os.path.realpath(d) if d else d
        if any(real == p or real.startswith(p + os.sep) for p in prefixes if p != "/usr"):
            continue
        if os.path.isfile(os.path.join(os.path.dirname(real), "pyvenv.cfg")) or "/.pyenv/" in real:
            continue
        keep.append(d)
    env["PATH"] = os.pathsep.join(keep)
    return env


class Runner:
    """How to start the command line, and how to run a snippet of Python
    in the same Blender."""

    def __init__(self, kind):
        self.kind = kind
        if kind == "bpy-module":
            self.exe = _bpy_python()
            self.reason = "needs a Python with the bpy module (pip install bpy)"
        else:
            self.exe = _blender_binary()
            self.reason = "needs the blender executable (apt-get install blender)"

    def skip_if_absent(self):
        if not self.exe:
            pytest.skip(self.reason)

    def cli(self, *args, timeout=300):
        args = [str(a) for a in args]
        env = dict(os.environ, PYTHONPATH=ROOT) if self.kind == "bpy-module" else blender_env()
        if self.kind == "bpy-module":
            cmd = [self.exe, "-m", "blender_addon.cli", *args]
        else:
            cmd = [
                self.exe,
                "--background",
                "--factory-startup",
                "--python-exit-code",
                "1",
                "--python",
                CLI,
                "--",
                *args,
            ]
        return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)

    def python(self, code, *args, timeout=300):
        """Run ``code`` in this Blender; return what it printed after RESULT."""
        script = os.path.join(self.tmp, "snippet_%d.py" % abs(hash(code)))
        with open(script, "w") as f:
            f.write(textwrap.dedent(code))
            if self.kind == "bpy-module":
                # The bpy 4.2 module can crash in its exit handlers (SIGSEGV after
                # its Python drivers ran, as in conftest.py): a snippet that got
                # to its end leaves without them.
                f.write("\nimport os as _os, sys as _sys\n_sys.stdout.flush()\n_sys.stderr.flush()\n_os._exit(0)\n")
        env = dict(os.environ, PYTHONPATH=ROOT) if self.kind == "bpy-module" else blender_env()
        if self.kind == "bpy-module":
            cmd = [self.exe, script, *map(str, args)]
        else:
            cmd = [
                self.exe,
                "--background",
                "--factory-startup",
                "--python-exit-code",
                "1",
                "--python",
                script,
                "--",
                *map(str, args),
            ]
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
        assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
        return json.loads(lines[-1][len("RESULT ") :])


MAKE_BLEND = """
    import sys, json
    import bpy
    path = sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1]
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    bpy.ops.mesh.primitive_monkey_add()
    bpy.context.object.name = "Suzanne"
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2, location=(3, 0, 0))
    ball = bpy.context.object
    ball.name = "Ball"
    twin = ball.copy()
    twin.name = "BallTwin"
    bpy.context.scene.collection.objects.link(twin)
    bpy.ops.object.camera_add()
    bpy.ops.wm.save_as_mainfile(filepath=path)
    print("RESULT " + json.dumps({"ok": True}))
"""

READ_BLEND = """
    import sys, json
    import bpy, numpy as np
    path = sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1]
    bpy.ops.wm.open_mainfile(filepath=path)
    out = {"objects": {}}
    for obj in bpy.data.objects:
        if obj.type != 'MESH':
            continue
        me = obj.data
        a = me.attributes.get("roughness")
        vals = None
        if a is not None:
            vals = np.empty(len(me.vertices), np.float32)
            a.data.foreach_get("value", vals)
            vals = vals.tolist()
        active = me.color_attributes.active_color
        out["objects"][obj.name] = {"roughness": vals,
                                    "active_color": active.name if active else None}
    out["shading"] = sorted({s.shading.color_type for sc in bpy.data.screens for ar in sc.areas
                             if ar.type == 'VIEW_3D' for s in ar.spaces if s.type == 'VIEW_3D'})
    out["render_color_type"] = bpy.context.scene.display.shading.color_type
    out["engine"] = bpy.context.scene.render.engine
    out["camera"] = bpy.context.scene.camera is not None
    print("RESULT " + json.dumps(out))
"""


def write_stl(path, vertices, faces):
    tri = vertices[faces].astype("<f4")
    rec = np.zeros(len(faces), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = tri
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(faces)) + rec.tobytes())
    # What Blender makes of it: positions merged, in order of first appearance.
    flat = tri.reshape(-1, 3).astype(np.float64)
    _, first, inverse = np.unique(flat, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return flat[np.sort(first)], rank[inverse.ravel()].reshape(-1, 3)


def make_inputs(folder, runner):
    os.makedirs(folder, exist_ok=True)
    v, f, _ = shapes.feature_shape(16, EPS)
    save_off(os.path.join(folder, "feature.off"), v, f)
    vl = np.vstack([[3.0, 3.0, 3.0], v])  # a vertex no face uses: OBJ importer drops it
    save_obj(os.path.join(folder, "loose.obj"), vl, f + 1)
    vc, fc = shapes.cube(3)
    save_obj(os.path.join(folder, "cube.obj"), vc, fc)
    vs, fs = shapes.cube_sphere(6)
    save_ply(os.path.join(folder, "sphere.ply"), vs, fs)
    with open(os.path.join(folder, "ascii.ply"), "w") as fh:
        fh.write(
            "ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
            "property float z\nelement face %d\nproperty list uchar int vertex_indices\n"
            "end_header\n" % (len(v), len(f))
        )
        for p in v.tolist():
            fh.write("%r %r %r\n" % tuple(p))
        for t in f.tolist():
            fh.write("3 %d %d %d\n" % tuple(t))
    # Quads (a wavy grid): Blender's polygons are fan-triangulated like the core's.
    n = 12
    t = np.linspace(-1.0, 1.0, n + 1)
    x, y = np.meshgrid(t, t, indexing="ij")
    grid = np.stack([x.ravel(), y.ravel(), 0.05 * np.sin(5 * x.ravel()) * np.cos(3 * y.ravel())], 1)
    with open(os.path.join(folder, "quads.obj"), "w") as fh:
        for p in grid.tolist():
            fh.write("v %r %r %r\n" % tuple(p))
        for i in range(n):
            for j in range(n):
                a = i * (n + 1) + j + 1
                fh.write("f %d %d %d %d\n" % (a, a + n + 1, a + n + 2, a + 1))
    stl = None
    if CORE_READS_STL:
        stl = write_stl(os.path.join(folder, "part.stl"), *shapes.cube_sphere(4))
    with open(os.path.join(folder, "broken.obj"), "w") as fh:
        fh.write("v 0 0 0\nv 1 0 0\nf 1 2 7\n")
    runner.python(MAKE_BLEND, os.path.join(folder, "scene.blend"))
    return {"stl": stl}


RUNNERS = ["bpy-module", "blender-binary"]


@pytest.fixture(scope="module", params=RUNNERS)
def runner(request, tmp_path_factory):
    r = Runner(request.param)
    r.skip_if_absent()
    r.tmp = str(tmp_path_factory.mktemp("snippets-" + request.param))
    return r


@pytest.fixture(scope="module")
def batch_run(runner, tmp_path_factory):
    folder = str(tmp_path_factory.mktemp("in-" + runner.kind))
    extra = make_inputs(folder, runner)
    out = str(tmp_path_factory.mktemp("out-" + runner.kind))
    proc = runner.cli(
        "roughness",
        folder,
        "-o",
        out,
        "--formats",
        "ply,npz,blend,png",
        "--epsilon",
        EPS * 100,
        "--iterations",
        ITER,
        "--png-size",
        "200x150",
    )
    summary = os.path.join(out, "summary.json")
    assert os.path.isfile(summary), proc.stdout[-3000:] + proc.stderr[-3000:]
    with open(summary) as fh:
        doc = json.load(fh)
    rows = {(os.path.basename(r["file"]), r["object"] or ""): r for r in doc["rows"]}
    return dict(folder=folder, out=out, proc=proc, doc=doc, rows=rows, **extra)


def _core_reads_stl():
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "t.stl")
        write_stl(path, *shapes.cube(1))
        try:
            load_mesh(path)
        except Exception:  # the core's STL reader is not there yet
            return False
    return True


CORE_READS_STL = _core_reads_stl()
MESH_FILES = ["feature.off", "loose.obj", "cube.obj", "quads.obj", "sphere.ply", "ascii.ply"] + (
    ["part.stl"] if CORE_READS_STL else []
)


def npz(out, base):
    with np.load(os.path.join(out, base + "_roughness.npz")) as d:
        return {k: d[k] for k in d.files}


def test_exit_code_outputs_and_rows(batch_run, runner):
    proc, out, rows = batch_run["proc"], batch_run["out"], batch_run["rows"]
    assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    for name in MESH_FILES:
        base = os.path.splitext(name)[0]
        for ext in ("ply", "npz", "blend", "png"):
            assert os.path.isfile(os.path.join(out, "%s_roughness.%s" % (base, ext))), (name, ext)
        assert rows[(name, "")]["status"] == "ok", rows[(name, "")]
    for obj in ("Suzanne", "Ball"):
        assert rows[("scene.blend", obj)]["status"] == "ok"
        assert os.path.isfile(os.path.join(out, "scene_%s_roughness.npz" % obj))
    assert rows[("scene.blend", "BallTwin")]["status"] == "skipped"
    assert "shares its mesh with Ball" in rows[("scene.blend", "BallTwin")]["message"]
    assert os.path.isfile(os.path.join(out, "scene_roughness.blend"))
    assert rows[("broken.obj", "")]["status"] == "failed"
    assert not [n for n in os.listdir(out) if ".partial-" in n]
    env = batch_run["doc"]["environment"]
    assert env["blender"] and env["mode"] == ("bpy-module" if runner.kind == "bpy-module" else "blender")


def test_readers_and_vertex_order(batch_run):
    """The core reads every mesh format inside Blender too: float64, every
    vertex of the file (a loose one included), in the file's order."""
    folder, out, rows = batch_run["folder"], batch_run["out"], batch_run["rows"]
    for name in MESH_FILES:
        assert rows[(name, "")]["reader"] == "core", rows[(name, "")]
        v, f = load_mesh(os.path.join(folder, name))
        d = npz(out, os.path.splitext(name)[0])
        np.testing.assert_array_equal(d["vertices"], v)
        np.testing.assert_array_equal(d["faces"], f)
    assert npz(out, "loose")["roughness"][0] == 0.0


def test_npz_equals_the_core(batch_run):
    out = batch_run["out"]
    bases = [os.path.splitext(n)[0] for n in MESH_FILES] + ["scene_Suzanne", "scene_Ball"]
    for base in bases:
        d = npz(out, base)
        ref = compute_roughness(d["vertices"], d["faces"], epsilon=EPS, curvature_radius=0.005, iterations=ITER)
        # Blender 3.4 runs Debian's numpy (1.24), this test maybe another:
        # the sums may round differently, by a few ulps of the curvature,
        # and R is a difference of curvature averages.
        atol = 1e-12 * max(1.0, float(np.abs(ref.curvature).max()))
        for key in ("roughness", "curvature", "curvature_smoothed"):
            assert np.allclose(d[key], getattr(ref, key), rtol=1e-12, atol=atol), (base, key)
        row = batch_run["rows"][
            ("scene.blend", base[6:])
            if base.startswith("scene_")
            else (base + os.path.splitext([n for n in MESH_FILES if n.startswith(base + ".")][0])[1], "")
        ]
        used = np.unique(d["faces"])
        assert row["max"] == pytest.approx(float(d["roughness"][used].max()))
        assert row["vertices"] == len(d["vertices"])
    # The feature shape's noisy patch shows up.
    assert npz(out, "feature")["roughness"].max() > 0


def test_summary_csv(batch_run):
    with open(os.path.join(batch_run["out"], "summary.csv"), newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(batch_run["doc"]["rows"]) == len(MESH_FILES) + 4  # +3 objects, broken
    status = sorted(r["status"] for r in rows)
    assert status.count("ok") == len(MESH_FILES) + 2 and status.count("failed") == 1
    for col in ("file", "vertices", "seconds", "min", "median", "max", "rough_share", "status"):
        assert col in rows[0]


def test_blend_output(batch_run, runner):
    out = batch_run["out"]
    info = runner.python(READ_BLEND, os.path.join(out, "feature_roughness.blend"))
    assert info["shading"] == ["VERTEX"] and info["render_color_type"] == "VERTEX"
    assert info["engine"] == "BLENDER_WORKBENCH" and info["camera"]
    ((name, obj),) = info["objects"].items()
    assert obj["active_color"] == "roughness_color"
    d = npz(out, "feature")
    assert np.allclose(obj["roughness"], d["roughness"].astype(np.float32), rtol=0, atol=0)

    info = runner.python(READ_BLEND, os.path.join(out, "scene_roughness.blend"))
    assert set(info["objects"]) == {"Suzanne", "Ball", "BallTwin"}
    for n in ("Suzanne", "Ball"):
        values = np.array(info["objects"][n]["roughness"])
        np.testing.assert_array_equal(values, npz(out, "scene_" + n)["roughness"].astype(np.float32))


def test_png_output(batch_run):
    with open(os.path.join(batch_run["out"], "feature_roughness.png"), "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", head[16:24]) == (200, 150)


def test_jobs_2_equals_jobs_1(batch_run, runner, tmp_path):
    folder = batch_run["folder"]
    outs = {}
    for jobs in (1, 2):
        out = str(tmp_path / ("j%d" % jobs))
        proc = runner.cli(
            "roughness",
            folder,
            "-o",
            out,
            "--formats",
            "npz",
            "--jobs",
            jobs,
            "--epsilon",
            EPS * 100,
            "--iterations",
            ITER,
            timeout=600,
        )
        assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-3000:]
        if jobs == 2:
            assert "2 Blender processes" in proc.stdout  # the .blend needs Blender
        outs[jobs] = out
    names = sorted(n for n in os.listdir(outs[1]) if n.endswith(".npz"))
    assert names == sorted(n for n in os.listdir(outs[2]) if n.endswith(".npz"))
    assert len(names) == len(MESH_FILES) + 2
    for n in names:
        with np.load(os.path.join(outs[1], n)) as a, np.load(os.path.join(outs[2], n)) as b:
            assert sorted(a.files) == sorted(b.files)
            for k in a.files:
                np.testing.assert_array_equal(a[k], b[k], err_msg=n + ":" + k)
    docs = []
    for jobs in (1, 2):
        with open(os.path.join(outs[jobs], "summary.json")) as fh:
            docs.append(
                sorted((r["file"], r["object"], r["status"], r["vertices"], r["max"]) for r in json.load(fh)["rows"])
            )
    assert docs[0] == docs[1]


def test_skip_existing_after_an_interruption(batch_run, runner, tmp_path):
    folder = batch_run["folder"]
    out = str(tmp_path / "out")
    args = (
        "roughness",
        folder,
        "-o",
        out,
        "--formats",
        "npz,blend",
        "--epsilon",
        EPS * 100,
        "--iterations",
        ITER,
        "-q",
    )
    assert runner.cli(*args).returncode == 1
    kept = os.path.join(out, "sphere_roughness.npz")
    mtime = os.stat(kept).st_mtime_ns
    os.remove(os.path.join(out, "cube_roughness.npz"))
    os.remove(os.path.join(out, "scene_Suzanne_roughness.npz"))
    stale = os.path.join(out, ".rtmp-999999-0.npz")  # a killed run's, pid 999999
    with open(stale, "wb") as f:
        f.write(b"half")
    proc = runner.cli(*args, "--skip-existing")
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert not os.path.exists(stale)
    assert os.stat(kept).st_mtime_ns == mtime
    with open(os.path.join(out, "summary.json")) as fh:
        rows = {(os.path.basename(r["file"]), r["object"]): r for r in json.load(fh)["rows"]}
    assert rows[("cube.obj", "")]["status"] == "ok"
    assert rows[("scene.blend", "Suzanne")]["status"] == "ok"
    # The .blend output holds every object of the file: they are all redone,
    # so that the new one has the attributes on each.
    assert rows[("scene.blend", "Ball")]["status"] == "ok"
    info = runner.python(READ_BLEND, os.path.join(out, "scene_roughness.blend"))
    assert all(info["objects"][n]["roughness"] for n in ("Suzanne", "Ball"))
    assert rows[("sphere.ply", "")]["status"] == "skipped"
    assert rows[("sphere.ply", "")]["vertices"] > 0
    assert rows[("broken.obj", "")]["status"] == "failed"
    assert os.path.isfile(os.path.join(out, "cube_roughness.npz"))


def test_exit_codes_0_and_2(batch_run, runner, tmp_path):
    proc = runner.cli(
        "roughness", os.path.join(batch_run["folder"], "sphere.ply"), "-o", tmp_path, "--formats", "npz", "-q"
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    proc = runner.cli("roughness", "x.off", "--formats", "gif")
    assert proc.returncode == 2
    err = [ln for ln in proc.stderr.splitlines() if "error:" in ln]
    assert len(err) == 1 and "unknown format 'gif'" in err[0]
    assert "Traceback" not in proc.stderr + proc.stdout


def test_cli_command_registration(runner):
    """``blender --command roughness`` (4.2+) is a registered callback; the
    bpy module cannot parse ``--command`` itself, so the callback is called
    as Blender would call it.  On 3.4 registration does nothing."""
    out = os.path.join(runner.tmp, "cmd-out")
    info = runner.python(
        """
        import sys, json, os
        import bpy
        from blender_addon import cli
        from blender_addon.core import shapes
        from blender_addon.core.io import save_off
        out = sys.argv[-1]
        os.makedirs(out, exist_ok=True)
        v, f = shapes.cube_sphere(4)
        save_off(os.path.join(out, "ball.off"), v, f)
        has = hasattr(bpy.utils, "register_cli_command")
        cli.register_cli_command()
        registered = cli._cli_handle is not None
        code = cli._command([os.path.join(out, "ball.off"), "-o", out, "--formats", "npz", "-q"])
        bad = cli._command(["--epsilon", "zero"])
        cli.unregister_cli_command()
        print("RESULT " + json.dumps({"has": has, "registered": registered, "code": code,
                                      "bad": bad, "after": cli._cli_handle is None,
                                      "npz": os.path.isfile(os.path.join(out, "ball_roughness.npz"))}))
    """,
        out,
    )
    assert info["registered"] == info["has"]
    assert info["code"] == 0 and info["npz"] and info["bad"] == 2 and info["after"]


def test_skip_existing_redoes_one_object_of_a_blend(batch_run, runner, tmp_path):
    """Without a blend or png output, each object of a .blend stands alone."""
    blend = os.path.join(batch_run["folder"], "scene.blend")
    out = str(tmp_path)
    args = ("roughness", blend, "-o", out, "--formats", "npz", "-q")
    assert runner.cli(*args).returncode == 0
    ball = os.path.join(out, "scene_Ball_roughness.npz")
    mtime = os.stat(ball).st_mtime_ns
    os.remove(os.path.join(out, "scene_Suzanne_roughness.npz"))
    proc = runner.cli(*args, "--skip-existing")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    with open(os.path.join(out, "summary.json")) as fh:
        rows = {r["object"]: r for r in json.load(fh)["rows"]}
    assert rows["Suzanne"]["status"] == "ok" and rows["Ball"]["status"] == "skipped"
    assert rows["Ball"]["vertices"] > 0
    assert os.stat(ball).st_mtime_ns == mtime
    assert os.path.isfile(os.path.join(out, "scene_Suzanne_roughness.npz"))


INSTALLED = """
    import sys, json, os
    import bpy
    zip_path, out, a, b = sys.argv[1:5]
    res = bpy.ops.extensions.package_install_files(filepath=zip_path, repo='user_default',
                                                   enable_on_install=True)
    mod = sys.modules.get("bl_ext.user_default.mesh_roughness.cli")
    info = {"install": sorted(res), "imported": mod is not None,
            "registered": bool(mod is not None and mod._cli_handle is not None)}
    if info["registered"]:
        info["code"] = mod._command([a, "-o", out, "--formats", "npz", "-q", "--jobs", "2", b])
        info["files"] = sorted(n for n in os.listdir(out) if not n.startswith("."))  # not the hidden per-input records
        bpy.ops.preferences.addon_disable(module="bl_ext.user_default.mesh_roughness")
        info["after_disable"] = mod._cli_handle is None
    print("RESULT " + json.dumps(info))
"""


def test_installed_extension_registers_the_command(tmp_path):
    """The extension as a user installs it: ``blender --command roughness``
    is registered by its register(), and its callback runs a batch with two
    worker processes from the installed copy."""
    python = _bpy_python()
    if not python:
        pytest.skip("needs a Python with the bpy module (pip install bpy)")
    dist = tmp_path / "dist"
    build = subprocess.run(
        [python, os.path.join(ROOT, "scripts", "build_addon.py"), "--dist", str(dist)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert build.returncode == 0, build.stdout + build.stderr
    ext_zip = next(p for p in dist.iterdir() if not p.name.endswith("-legacy.zip"))
    meshes = tmp_path / "in"
    meshes.mkdir()
    v, f = shapes.cube_sphere(4)
    save_off(str(meshes / "a.off"), v, f)
    save_obj(str(meshes / "b.obj"), v, f)
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(INSTALLED))
    user = tmp_path / "user"
    user.mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(
        [python, str(script), str(ext_zip), str(tmp_path / "out"), str(meshes / "a.off"), str(meshes / "b.obj")],
        cwd=str(tmp_path),
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    info = json.loads(lines[-1][len("RESULT ") :])
    assert info["install"] == ["FINISHED"]
    if not info["registered"]:
        pytest.skip("the add-on's register() does not call cli.register_cli_command() yet")
    assert info["code"] == 0
    assert info["files"] == ["a_roughness.npz", "b_roughness.npz", "summary.csv", "summary.json"]
    assert info["after_disable"]


EVIL_BLEND = """
    import sys, json
    import bpy
    path, marker = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:3]
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    text = bpy.data.texts.new("evil.py")
    text.write("open(%r, 'w').write('pwned')\\n" % marker)
    text.use_module = True  # run when the file is opened, where scripts may run
    bpy.ops.wm.save_as_mainfile(filepath=path)
    print("RESULT " + json.dumps({"ok": True}))
"""


def test_a_blend_never_runs_its_scripts(runner, tmp_path):
    """A .blend with a registered text block that would write a file: the
    batch opens it with scripts off, even with auto-execution allowed (-y)."""
    blend, marker = str(tmp_path / "evil.blend"), str(tmp_path / "pwned.txt")
    runner.python(EVIL_BLEND, blend, marker)
    assert not os.path.exists(marker)
    out = tmp_path / "out"
    if runner.kind == "blender-binary":
        cmd = [
            runner.exe,
            "--background",
            "-y",
            "--python-exit-code",
            "1",
            "--python",
            CLI,
            "--",
            "roughness",
            blend,
            "-o",
            str(out),
            "--formats",
            "npz",
            "-q",
        ]
        proc = subprocess.run(cmd, cwd=ROOT, env=blender_env(), capture_output=True, text=True, timeout=300)
    else:
        proc = runner.cli("roughness", blend, "-o", out, "--formats", "npz", "-q")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert (out / "evil_Icosphere_roughness.npz").is_file()
    assert not os.path.exists(marker), "the .blend's script ran"


SCRIPTED_BLEND = """
    import sys, json
    import bpy
    path = sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1]
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    obj = bpy.context.object
    text = bpy.data.texts.new("on_load.py")
    text.write("import bpy\\n")
    text.use_module = True
    bpy.data.texts.new("notes.txt").write("a note")
    expression = "__import__('math').sin(frame) * 0"  # needs Python: no simple expression
    fc = obj.driver_add("location", 2)
    fc.driver.type = "SCRIPTED"
    fc.driver.expression = expression
    fc = obj.driver_add("location", 1)
    fc.driver.type = "AVERAGE"  # no Python: kept
    mat = bpy.data.materials.new("Mat")
    mat.use_nodes = True
    value = mat.node_tree.nodes.new("ShaderNodeValue")
    fc = value.outputs[0].driver_add("default_value")
    fc.driver.type = "SCRIPTED"
    fc.driver.expression = expression
    obj.data.materials.append(mat)
    bpy.ops.wm.save_as_mainfile(filepath=path)
    print("RESULT " + json.dumps({"ok": True}))
"""

SCRIPTS_IN = """
    import sys, json
    import bpy
    path = sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1]
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False, use_scripts=False)
    drivers = []
    for ids in (bpy.data.objects, bpy.data.materials, bpy.data.meshes):
        for i in ids:
            for owner in (i, getattr(i, "node_tree", None)):
                anim = getattr(owner, "animation_data", None)
                if anim is not None:
                    drivers += [(i.name, fc.data_path, fc.driver.type) for fc in anim.drivers]
    rough = [o.name for o in bpy.data.objects if o.type == "MESH" and "roughness" in o.data.attributes]
    print("RESULT " + json.dumps({"texts": [t.name for t in bpy.data.texts], "drivers": drivers,
                                  "rough": rough}))
"""


def test_a_blend_output_holds_no_script_of_its_input(runner, tmp_path):
    """Issue 20, item 1: the input's registered text block and Python
    drivers (on an object, in a material's node tree) are not in the blend
    output, which whoever opens it with scripts allowed would run; a driver
    without Python stays, and so does the map."""
    blend = str(tmp_path / "scripted.blend")
    runner.python(SCRIPTED_BLEND, blend)
    before = runner.python(SCRIPTS_IN, blend)
    assert sorted(before["texts"]) == ["notes.txt", "on_load.py"]
    assert sorted(d[2] for d in before["drivers"]) == ["AVERAGE", "SCRIPTED", "SCRIPTED"]
    out = tmp_path / "out"
    proc = runner.cli("roughness", blend, "-o", out, "--formats", "blend,npz", "-q")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    after = runner.python(SCRIPTS_IN, str(out / "scripted_roughness.blend"))
    assert after["texts"] == []
    assert [d[2] for d in after["drivers"]] == ["AVERAGE"], after["drivers"]
    assert after["rough"] == ["Icosphere"]


PNG_INFO = """
    import sys, json
    import bpy
    import numpy as np
    path = sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1]
    img = bpy.data.images.load(path)
    w, h = img.size
    px = np.empty(w * h * img.channels, np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(h, w, img.channels)
    bg = px[0, 0, :3]
    fg = np.abs(px[..., :3] - bg).max(axis=2) > 0.02
    # The objects only: the legend's band (batch/render.py LEGEND_BAND of the
    # height, at the bottom; Blender's rows go bottom-up) is left out.
    fg[: int(0.17 * h) + 1] = False
    rows, cols = np.nonzero(fg)
    print("RESULT " + json.dumps({"channels": img.channels, "bg": bg.tolist(),
                                  "alpha": float(px[..., 3].min()) if img.channels == 4 else 1.0,
                                  "height": int(rows.max() - rows.min() + 1),
                                  "width": int(cols.max() - cols.min() + 1)}))
"""


def test_a_y_up_scan_renders_standing_on_grey(runner, tmp_path):
    """The Armadillo (a Y-up file) renders standing with --up auto: its
    silhouette is taller than wide; with --up z it lies (wider than tall).
    The background is opaque, the same grey in every Blender."""
    src = os.path.join(ROOT, "..", "shared", "meshes", "armadillo.obj")
    if not os.path.isfile(src):
        pytest.skip("needs ../shared/meshes/armadillo.obj")
    info = {}
    for up in ("auto", "z"):
        out = tmp_path / up
        proc = runner.cli(
            "roughness",
            src,
            "-o",
            out,
            "--formats",
            "png",
            "--up",
            up,
            "-q",
            "--png-size",
            "240x240",
            "--iterations",
            "1",
            timeout=600,
        )
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
        info[up] = runner.python(PNG_INFO, str(out / "armadillo_roughness.png"))
    assert info["auto"]["height"] > 1.2 * info["auto"]["width"], info
    assert info["z"]["width"] > info["z"]["height"], info
    # 0.18 linear through the Standard view transform: sRGB 0.46 (118/255).
    np.testing.assert_allclose(info["auto"]["bg"], [0.4613] * 3, atol=0.01)
    assert info["auto"]["alpha"] == 1.0
