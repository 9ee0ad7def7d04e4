"""The batch command line in plain Python (no bpy): end to end on a folder of
small generated OFF / OBJ / PLY files, one of them broken.

Most tests run ``python -m blender_addon.cli`` in a subprocess, as a user
does; a few call :func:`blender_addon.cli.main` in-process to reach inside
(a writer that fails half-way)."""

import csv
import functools
import importlib.util
import json
import os
import subprocess
import sys

import batch_helpers
import numpy as np
import pytest
from batch_helpers import ROOT

from blender_addon import batch, cli
from blender_addon.core import compute_roughness, shapes
from blender_addon.core.io import load_mesh, save_obj, save_off, save_ply

HAVE_BPY = importlib.util.find_spec("bpy") is not None

GOOD = ["feature.off", "loose.obj", "sphere.ply", "ascii.ply", "sub/deep.obj"]


def make_inputs(folder):
    """Small meshes in every text/binary variant the core reads, plus a
    broken PLY; returns {name: (vertices, faces)} of the good ones."""
    os.makedirs(os.path.join(folder, "sub"), exist_ok=True)
    meshes = {}
    v, f, _ = shapes.feature_shape(16, 0.02)
    save_off(os.path.join(folder, "feature.off"), v, f)
    meshes["feature.off"] = (v, f)
    # The same shape with an unused vertex first: an OBJ whose vertex
    # numbering must be kept as it is.
    v2 = np.vstack([[3.0, 3.0, 3.0], v])
    save_obj(os.path.join(folder, "loose.obj"), v2, f + 1)
    meshes["loose.obj"] = (v2, f + 1)
    vs, fs = shapes.cube_sphere(6)
    save_ply(os.path.join(folder, "sphere.ply"), vs, fs)
    meshes["sphere.ply"] = (vs, fs)
    with open(os.path.join(folder, "ascii.ply"), "w") as fh:
        fh.write(
            "ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
            "property float z\nelement face %d\nproperty list uchar int vertex_indices\n"
            "end_header\n" % (len(vs), len(fs))
        )
        for p in vs.tolist():
            fh.write("%r %r %r\n" % tuple(p))
        for t in fs.tolist():
            fh.write("3 %d %d %d\n" % tuple(t))
    meshes["ascii.ply"] = (vs, fs)
    vc, fc = shapes.cube(3)
    save_obj(os.path.join(folder, "sub", "deep.obj"), vc, fc)
    meshes["sub/deep.obj"] = (vc, fc)
    with open(os.path.join(folder, "broken.ply"), "w") as fh:
        fh.write("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1 2\n")
    with open(os.path.join(folder, "notes.txt"), "w") as fh:
        fh.write("not a mesh\n")
    return meshes


run_cli = functools.partial(batch_helpers.run_cli, text=True)


def out_name(name, ext):
    return os.path.splitext(name)[0] + "_roughness." + ext


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    folder = str(tmp_path_factory.mktemp("meshes"))
    return folder, make_inputs(folder)


@pytest.fixture(scope="module")
def first_run(inputs, tmp_path_factory):
    folder, meshes = inputs
    out = str(tmp_path_factory.mktemp("out"))
    proc = run_cli(
        "roughness", folder, "--recursive", "-o", out, "--formats", "ply,npz,csv", "--epsilon", "2", "--iterations", "3"
    )
    return folder, meshes, out, proc


def read_summary(out):
    with open(os.path.join(out, "summary.json")) as f:
        doc = json.load(f)
    with open(os.path.join(out, "summary.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    return doc, rows


def test_end_to_end_outputs_and_exit_code(first_run):
    folder, meshes, out, proc = first_run
    assert proc.returncode == 1, proc.stdout + proc.stderr  # the broken file
    assert "Traceback" not in proc.stderr
    for name in GOOD:
        for ext in ("ply", "npz", "csv"):
            assert os.path.isfile(os.path.join(out, out_name(name, ext))), (name, ext)
    assert not [n for n in os.listdir(out) if ".partial-" in n]
    # Progress lines with an estimate, the broken file named with its reason.
    assert "about" in proc.stdout and "left" in proc.stdout
    assert "broken.ply" in proc.stdout and "has no scalar property 'y'" in proc.stdout
    assert "notes.txt" not in proc.stdout  # not a mesh extension: not picked from the folder


def test_npz_equals_the_core(first_run):
    folder, meshes, out, _ = first_run
    for name in GOOD:
        v_file, f_file = load_mesh(os.path.join(folder, name))
        with np.load(os.path.join(out, out_name(name, "npz"))) as d:
            # File vertex order, all of them (the OBJ's unused vertex too).
            np.testing.assert_array_equal(d["vertices"], v_file)
            np.testing.assert_array_equal(d["faces"], f_file)
            ref = compute_roughness(d["vertices"], d["faces"], epsilon=0.02, curvature_radius=0.005, iterations=3)
            for key in ("roughness", "curvature", "curvature_smoothed"):
                assert d[key].shape == (len(v_file),)
                assert np.allclose(d[key], getattr(ref, key), rtol=1e-12, atol=1e-14), (name, key)
            assert float(d["epsilon"]) == 0.02 and int(d["iterations"]) == 3
            assert d["rough"].dtype == bool and d["rough"].shape == (len(v_file),)
    # The unused OBJ vertex gets R = 0.
    with np.load(os.path.join(out, out_name("loose.obj", "npz"))) as d:
        assert d["roughness"][0] == 0.0
    # The feature shape's noisy patch is rough somewhere.
    with np.load(os.path.join(out, out_name("feature.off", "npz"))) as d:
        assert d["roughness"].max() > 0


def test_ply_and_csv_outputs(first_run):
    folder, meshes, out, _ = first_run
    path = os.path.join(out, out_name("feature.off", "ply"))
    with open(path, "rb") as f:
        header = f.read(400).split(b"end_header")[0].decode()
    for prop in ("red", "green", "blue"):
        assert "property uchar %s" % prop in header
    v, f = load_mesh(path)
    v0, f0 = meshes["feature.off"]
    np.testing.assert_array_equal(v, v0)
    np.testing.assert_array_equal(f, f0)

    with np.load(os.path.join(out, out_name("feature.off", "npz"))) as d:
        rough_ref = d["roughness"]
    with open(os.path.join(out, out_name("feature.off", "csv")), newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(v0)
    assert list(rows[0])[:7] == ["index", "x", "y", "z", "roughness", "curvature", "curvature_smoothed"]
    got = np.array([float(r["roughness"]) for r in rows])
    assert np.allclose(got, rough_ref, rtol=1e-8, atol=1e-15)
    assert [int(r["index"]) for r in rows[:3]] == [0, 1, 2]


def test_summary_json_and_csv(first_run):
    folder, meshes, out, proc = first_run
    doc, rows = read_summary(out)
    assert doc["totals"]["failed"] == 1 and doc["totals"]["ok"] == len(GOOD)
    assert doc["parameters"]["epsilon_percent"] == 2.0
    assert doc["environment"]["blender"] is None
    by_file = {os.path.relpath(r["file"], folder).replace(os.sep, "/"): r for r in doc["rows"]}
    assert by_file["broken.ply"]["status"] == "failed"
    assert "no scalar property 'y'" in by_file["broken.ply"]["message"]
    for name in GOOD:
        r = by_file[name]
        assert r["status"] == "ok" and r["reader"] == "core"
        assert r["vertices"] == len(meshes[name][0])
        with np.load(os.path.join(out, out_name(name, "npz"))) as d:
            ref = d["roughness"][np.unique(d["faces"])]
        assert r["min"] == pytest.approx(ref.min()) and r["max"] == pytest.approx(ref.max())
        assert r["median"] == pytest.approx(np.median(ref))
        assert r["seconds"] > 0
    assert list(rows[0])[:11] == list(batch.SUMMARY_COLUMNS[:11])
    assert len(rows) == len(doc["rows"])
    csv_by_file = {os.path.relpath(r["file"], folder).replace(os.sep, "/"): r for r in rows}
    for name in GOOD:
        assert csv_by_file[name]["status"] == "ok"
        assert int(csv_by_file[name]["vertices"]) == by_file[name]["vertices"]
        assert float(csv_by_file[name]["max"]) == pytest.approx(by_file[name]["max"])
    # The printed table has every file and the totals line.
    for name in GOOD + ["broken.ply"]:
        assert os.path.basename(name) in proc.stdout
    assert "%d ok, 0 skipped, 1 failed" % len(GOOD) in proc.stdout


def test_all_good_exits_0_and_globs(inputs, tmp_path):
    folder, _ = inputs
    # Inputs before and after the options.
    proc = run_cli(
        "roughness",
        os.path.join(folder, "*.off"),
        "-o",
        tmp_path,
        "-q",
        os.path.join(folder, "s*.ply"),
        "--formats",
        "npz",
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    names = sorted(n for n in os.listdir(tmp_path) if not n.startswith("."))  # not the records
    assert names == ["feature_roughness.npz", "sphere_roughness.npz", "summary.csv", "summary.json"]
    assert "[1/" not in proc.stdout  # --quiet: no progress lines, only the table


@pytest.mark.parametrize(
    "args, needle",
    [
        (["roughness", "x.off", "--epsilon", "-1"], "--epsilon"),
        (["roughness", "x.off", "--epsilon", "abc"], "not a number"),
        (["roughness", "x.off", "--formats", "ply,gif"], "unknown format 'gif'"),
        (["roughness", "x.off", "--iterations", "1000"], "out of range"),
        (["roughness", "x.off", "--no-such-option"], "unrecognized arguments"),
        (["roughness", "x.off", "--jobs", "-3"], "--jobs"),
        (["roughness"], "no input"),
        (["frobnicate"], "unknown command"),
    ],
)
def test_usage_errors_exit_2_with_one_line(args, needle, tmp_path):
    proc = run_cli(*args, cwd=str(tmp_path))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0] and "error" in lines[0]
    assert "Traceback" not in proc.stderr
    assert not os.path.exists(os.path.join(str(tmp_path), "roughness_output"))


def test_help_is_complete():
    proc = run_cli("roughness", "--help")
    assert proc.returncode == 0
    text = proc.stdout
    for option in (
        "--epsilon",
        "--curvature-radius",
        "--iterations",
        "--output-dir",
        "--formats",
        "--masking",
        "--jobs",
        "--skip-existing",
        "--recursive",
        "--up",
        "--color-range",
        "--png-size",
        "--seed",
    ):
        assert option in text, option
    assert "examples:" in text
    assert "blender --background --python-exit-code 1 --python blender_addon/cli.py" in text
    assert "blender --command roughness" in text
    assert "python -m blender_addon.cli roughness" in text
    assert "--worker" not in text and "--reader" not in text
    for code in ("0 when", "1 when", "2 for", "130", "143"):
        assert code in text, code
    top = run_cli("--help")
    assert top.returncode == 0 and "roughness" in top.stdout


@pytest.mark.skipif(HAVE_BPY, reason="this Python has bpy, so Blender's formats work")
def test_blender_only_things_say_they_need_blender(inputs, tmp_path):
    folder, _ = inputs
    proc = run_cli("roughness", os.path.join(folder, "feature.off"), "-o", tmp_path, "--formats", "npz,png")
    assert proc.returncode == 2
    assert "needs Blender" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1

    stl = tmp_path / "part.stl"
    stl.write_bytes(b"\0" * 84)
    blend = tmp_path / "scene.blend"
    blend.write_bytes(b"BLENDER-v300")
    out = tmp_path / "out"
    proc = run_cli("roughness", stl, blend, os.path.join(folder, "sphere.ply"), "-o", out)
    assert proc.returncode == 1
    doc, _ = read_summary(str(out))
    status = {os.path.basename(r["file"]): r for r in doc["rows"]}
    assert status["sphere.ply"]["status"] == "ok"
    assert status["scene.blend"]["status"] == "failed"
    assert "needs Blender" in status["scene.blend"]["message"]
    # STL is the core's to read (an empty one is a failed row, never "needs Blender").
    assert status["part.stl"]["status"] == "failed"
    assert "needs Blender" not in status["part.stl"]["message"]


def test_missing_and_unsupported_inputs_are_rows(inputs, tmp_path):
    folder, _ = inputs
    proc = run_cli(
        "roughness",
        os.path.join(folder, "feature.off"),
        os.path.join(folder, "nope.obj"),
        os.path.join(folder, "notes.txt"),
        os.path.join(folder, "*.xyz"),
        "-o",
        tmp_path,
        "--formats",
        "npz",
    )
    assert proc.returncode == 1
    doc, _ = read_summary(str(tmp_path))
    msgs = {os.path.basename(r["file"]): (r["status"], r["message"]) for r in doc["rows"]}
    assert msgs["feature.off"][0] == "ok"
    assert msgs["nope.obj"] == ("failed", "no such file or folder")
    assert msgs["notes.txt"][0] == "failed" and "unsupported format" in msgs["notes.txt"][1]
    assert msgs["*.xyz"] == ("failed", "no file matches this pattern")


def _npz_arrays(out):
    data = {}
    for dirpath, _, names in os.walk(out):
        for n in names:
            if n.endswith(".npz"):
                with np.load(os.path.join(dirpath, n)) as d:
                    data[os.path.relpath(os.path.join(dirpath, n), out)] = {k: d[k] for k in d.files}
    return data


def _comparable(rows):
    keep = ("file", "object", "status", "vertices", "faces", "min", "median", "max", "rough_share", "message", "reader")
    return sorted((tuple(r.get(k) for k in keep) for r in rows), key=str)


def test_jobs_2_gives_the_same_results_as_jobs_1(first_run, tmp_path):
    folder, _, out1, proc1 = first_run
    out2 = str(tmp_path / "j2")
    proc2 = run_cli(
        "roughness",
        folder,
        "--recursive",
        "-o",
        out2,
        "--formats",
        "ply,npz,csv",
        "--epsilon",
        "2",
        "--iterations",
        "3",
        "--jobs",
        "2",
    )
    assert proc2.returncode == proc1.returncode == 1, proc2.stdout + proc2.stderr
    assert "2 processes" in proc2.stdout
    a, b = _npz_arrays(out1), _npz_arrays(out2)
    assert sorted(a) == sorted(b) and len(a) == len(GOOD)
    for name in a:
        assert sorted(a[name]) == sorted(b[name])
        for key in a[name]:
            np.testing.assert_array_equal(a[name][key], b[name][key], err_msg=name + ":" + key)
    for name in GOOD:
        with (
            open(os.path.join(out1, out_name(name, "ply")), "rb") as f1,
            open(os.path.join(out2, out_name(name, "ply")), "rb") as f2,
        ):
            assert f1.read() == f2.read(), name
    assert _comparable(read_summary(out1)[0]["rows"]) == _comparable(read_summary(out2)[0]["rows"])
    assert read_summary(out2)[0]["environment"]["jobs"] == 2


def test_skip_existing_redoes_only_the_missing_files(inputs, tmp_path):
    folder, _ = inputs
    out = str(tmp_path / "out")
    args = ("roughness", folder, "--recursive", "-o", out, "--formats", "ply,npz", "-q")
    assert run_cli(*args).returncode == 1
    stamp = {n: os.stat(os.path.join(out, out_name(n, "npz"))).st_mtime_ns for n in GOOD}
    # Interrupted: one file lost its npz, another its ply; a writer was
    # killed half-way and left its temporary file.
    os.remove(os.path.join(out, out_name("sphere.ply", "npz")))
    os.remove(os.path.join(out, out_name("sub/deep.obj", "ply")))
    stale = os.path.join(out, ".rtmp-999999-0.npz")  # pid 999999 runs no more
    with open(stale, "wb") as f:
        f.write(b"PK\x03\x04 half")
    os.utime(os.path.join(out, out_name("feature.off", "npz")), ns=(1, 1))
    stamp["feature.off"] = 1

    proc = run_cli(*args, "--skip-existing")
    assert proc.returncode == 1  # the broken file is still broken
    assert not os.path.exists(stale)
    doc, rows = read_summary(out)
    status = {os.path.relpath(r["file"], folder).replace(os.sep, "/"): r for r in doc["rows"]}
    assert status["sphere.ply"]["status"] == "ok"
    assert status["sub/deep.obj"]["status"] == "ok"
    assert status["broken.ply"]["status"] == "failed"
    for name in ("feature.off", "loose.obj", "ascii.ply"):
        assert status[name]["status"] == "skipped", name
        # Figures are read back from the npz.
        assert status[name]["vertices"] > 0 and status[name]["max"] is not None
        assert os.stat(os.path.join(out, out_name(name, "npz"))).st_mtime_ns == stamp[name]
    for name in ("sphere.ply", "sub/deep.obj"):
        assert os.stat(os.path.join(out, out_name(name, "npz"))).st_mtime_ns != stamp[name]
        assert os.path.isfile(os.path.join(out, out_name(name, "ply")))
    assert doc["totals"]["skipped"] == 3 and doc["totals"]["ok"] == 2
    assert "3 skipped" in proc.stdout


def test_a_writer_failing_half_way_leaves_no_file(inputs, tmp_path, monkeypatch, capsys):
    folder, _ = inputs
    from blender_addon.batch import writers

    def broken_writer(path, *a, **k):
        with open(path, "wb") as f:
            f.write(b"half an npz")
        raise OSError("disk full (simulated)")

    monkeypatch.setitem(writers.WRITERS, "npz", broken_writer)
    out = str(tmp_path)
    code = cli.main(
        [
            "roughness",
            os.path.join(folder, "feature.off"),
            os.path.join(folder, "sphere.ply"),
            "-o",
            out,
            "--formats",
            "ply,npz",
        ]
    )
    assert code == 1
    names = os.listdir(out)
    assert not [n for n in names if n.endswith(".npz") or n.startswith(".rtmp-")], names
    doc, _ = read_summary(out)
    assert all(r["status"] == "failed" and "disk full" in r["message"] for r in doc["rows"])
    capsys.readouterr()


def test_discover_names_and_collisions(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "deeper").mkdir()
    (tmp_path / "out").mkdir()
    for p in ("a/bunny.obj", "a/bunny.ply", "a/deeper/x.off", "out/old_roughness.ply", "a/.hidden.obj", "a/readme.md"):
        (tmp_path / p).write_text("")
    jobs, problems = batch.discover([str(tmp_path / "a")], recursive=False, output_dir=str(tmp_path / "out"))
    assert sorted(j.base for j in jobs) == ["bunny_obj", "bunny_ply"]
    jobs, _ = batch.discover([str(tmp_path)], recursive=True, output_dir=str(tmp_path / "out"))
    bases = sorted(j.base.replace(os.sep, "/") for j in jobs)
    assert bases == ["a/bunny_obj", "a/bunny_ply", "a/deeper/x"]  # never the output folder
    jobs, problems = batch.discover([str(tmp_path / "**" / "*.off")], recursive=True)
    assert [j.base for j in jobs] == ["x"] and not problems
    jobs, problems = batch.discover([str(tmp_path / "out")], recursive=False, output_dir=str(tmp_path / "out"))
    # The output folder as the input: its outputs are never inputs.
    assert not jobs and problems and "no mesh file" in problems[0]["message"]
    (tmp_path / "out" / "scan.obj").write_text("")
    jobs, problems = batch.discover([str(tmp_path / "out")], recursive=False, output_dir=str(tmp_path / "out"))
    assert [j.base for j in jobs] == ["scan"] and not problems


def test_script_mode(inputs, tmp_path):
    """`python blender_addon/cli.py` works as a plain script too."""
    folder, _ = inputs
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(
        [
            sys.executable,
            os.path.join(ROOT, "blender_addon", "cli.py"),
            "roughness",
            os.path.join(folder, "sphere.ply"),
            "-o",
            str(tmp_path),
            "--formats",
            "npz",
        ],
        cwd=str(tmp_path),
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert os.path.isfile(tmp_path / "sphere_roughness.npz")


def test_masking_outputs(tmp_path):
    v, f, noisy = shapes.feature_shape(40, 0.02)
    src = tmp_path / "feature.off"
    save_off(str(src), v, f)
    out = tmp_path / "out"
    proc = run_cli("roughness", src, "-o", out, "--masking", "--formats", "npz", "--epsilon", "2")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for name in ("feature_noise_rough.ply", "feature_noise_smooth.ply", "feature_masking.json"):
        assert (out / name).is_file(), name
    with open(out / "feature_masking.json") as fh:
        m = json.load(fh)
    assert m["schema"] == "mesh-roughness/masking/1" and list(m["variants"]) == ["cluster"]
    pair = m["variants"]["cluster"]
    for target in ("rough", "smooth"):
        for key in ("hausdorff_mean", "msdm2"):
            assert np.isfinite(pair[target][key]) and pair[target][key] > 0, (target, key)
    vr, fr = load_mesh(str(out / "feature_noise_rough.ply"))
    np.testing.assert_array_equal(fr, f)
    with np.load(out / "feature_roughness.npz") as d:
        rough = d["rough"]
    moved = np.any(vr != v, axis=1)
    assert moved.any() and not moved[~rough].any()  # only the rough cluster moved
    assert pair["rough"]["moved_vertices"] == m["clusters"]["rough"] == rough.sum()
    doc, rows = read_summary(str(out))
    assert doc["rows"][0]["msdm2_rough"] == pytest.approx(pair["rough"]["msdm2"])
    assert doc["rows"][0]["hausdorff_smooth"] == pytest.approx(pair["smooth"]["hausdorff_mean"])
    assert "msdm2_smooth" in rows[0]
