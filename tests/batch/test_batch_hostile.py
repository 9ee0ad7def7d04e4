"""The batch against hostile inputs and users: interrupts of a real
process, names that collide, options that cannot work, odd file names.
Each test states the property it checks; all run in plain Python."""

import errno
import io
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from batch_helpers import ROOT, cli_env, run_cli, summary

from blender_addon import batch
from blender_addon.core import shapes
from blender_addon.core.io import save_obj, save_off


def small_mesh(path, n=2):
    v, f = shapes.icosphere(n)
    (save_obj if str(path).endswith(".obj") else save_off)(str(path), v, f)


@pytest.fixture(scope="module")
def many(tmp_path_factory):
    """Eight meshes heavy enough that a batch of them takes seconds."""
    folder = tmp_path_factory.mktemp("many")
    for k in range(8):
        v, f = shapes.icosphere(5)
        v = v * (1 + 0.01 * k)
        save_off(str(folder / ("m%d.off" % k)), v, f)
    return folder


def _start_batch(folder, out, jobs, *extra):
    """The batch over ``folder`` in a subprocess, on the reference backend:
    files of a fraction of a second, so that a signal sent after the first
    one finds some done and some not, however fast the kernel."""
    command = [sys.executable, "-m", "blender_addon.cli", "roughness", str(folder), "-o", str(out)]
    command += ["--formats", "npz", "--jobs", jobs, "--iterations", "5", "--backend", "numpy", *extra]
    return subprocess.Popen(command, cwd=ROOT, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_first_output(out, seconds=60):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not (
        out.is_dir() and any(n.endswith("_roughness.npz") for n in os.listdir(out))
    ):
        time.sleep(0.02)


def _outputs_on_disk(out):
    names = os.listdir(out)
    assert not [n for n in names if n.startswith(".rtmp-")], names  # no partial file
    return {n[: -len("_roughness.npz")] for n in names if n.endswith("_roughness.npz")}


@pytest.mark.parametrize("jobs", ["1", "2"])
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_stops_within_a_second_and_the_summary_is_true(many, tmp_path, jobs, sig, code):
    """A signal stops the batch within a second, kills its workers, leaves no
    partial file, and the summary's ok rows are exactly the outputs on disk."""
    out = tmp_path / "out"
    proc = _start_batch(many, out, jobs)
    _wait_for_first_output(out)
    children = _children(proc.pid)
    t0 = time.monotonic()
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 1.5, "took %.1f s" % (time.monotonic() - t0)
    assert proc.returncode == code, stderr[-2000:]
    assert "Traceback" not in stderr
    for pid in children:  # no orphan
        assert not _running(pid), pid
    doc = summary(out)
    status = {os.path.splitext(os.path.basename(r["file"]))[0]: r["status"] for r in doc["rows"]}
    assert len(status) == 8 and set(status.values()) <= {"ok", "not run"}
    assert "not run" in status.values(), "the batch ended before the signal"
    assert {k for k, s in status.items() if s == "ok"} == _outputs_on_disk(str(out))
    assert doc["totals"]["interrupted"] is True


def _children(pid):
    try:
        with open("/proc/%d/task/%d/children" % (pid, pid)) as f:
            return [int(p) for p in f.read().split()]
    except OSError:
        return []


def _running(pid):
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--color-range", "0", "inf"], "finite"),
        (["--seed", "-5"], "seed"),
        (["--up", "x"], "--up"),
    ],
)
def test_bad_values_exit_2_with_one_line(tmp_path, args, needle):
    """A bad value: exit 2, one line, nothing written."""
    src = tmp_path / "a.off"
    small_mesh(src)
    proc = run_cli("roughness", src, "-o", tmp_path / "out", *args, text=True)
    assert proc.returncode == 2 and needle in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_output_folder_problems_are_found_before_computing(tmp_path):
    """-o naming a file, a path under a file, or a folder that cannot be
    written: exit 2 with one line before any file is computed."""
    src = tmp_path / "a.off"
    small_mesh(src)
    afile = tmp_path / "file.txt"
    afile.write_text("x")
    for target in (afile, afile / "under"):
        proc = run_cli("roughness", src, "-o", target, text=True)
        assert proc.returncode == 2 and "is a file" in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
    if os.geteuid() == 0:
        pytest.skip("root writes into any folder: the unwritable case cannot be made here")
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    proc = run_cli("roughness", src, "-o", locked, text=True)
    assert proc.returncode == 2 and "cannot be written" in proc.stderr


def test_roughness_threads_not_a_number_is_a_usage_error(tmp_path):
    src = tmp_path / "a.off"
    small_mesh(src)
    proc = run_cli("roughness", src, "-o", tmp_path / "out", env=cli_env(ROUGHNESS_THREADS="abc"), text=True)
    assert proc.returncode == 2 and "ROUGHNESS_THREADS" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


def test_unreadable_input_folder_is_a_usage_error(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root reads any folder: an unreadable one cannot be made here")
    d = tmp_path / "closed"
    d.mkdir(mode=0o000)
    proc = run_cli("roughness", d, "-o", tmp_path / "out", text=True)
    assert proc.returncode == 2 and "cannot be read" in proc.stderr


def test_a_name_that_is_not_utf8_still_gets_a_summary(tmp_path):
    """A file name with a byte that is not UTF-8: computed, and named with a
    \\xNN escape in summary.csv and summary.json."""
    folder = tmp_path / "in"
    folder.mkdir()
    name = os.fsencode(str(folder)) + b"/caf\xe9.off"
    small_mesh(os.fsdecode(name))
    out = tmp_path / "out"
    proc = run_cli("roughness", str(folder), "-o", out, "--formats", "npz")
    assert proc.returncode == 0, proc.stderr
    doc = summary(out)
    assert doc["rows"][0]["status"] == "ok" and doc["rows"][0]["file"].endswith("caf\\xe9.off")
    assert "caf\\xe9" in (out / "summary.csv").read_text(encoding="utf-8")


def test_a_stem_of_240_characters_works(tmp_path):
    """The temporary name is never longer than the final one's limit."""
    stem = "s" * 240
    src = tmp_path / (stem + ".off")
    small_mesh(src)
    out = tmp_path / "out"
    proc = run_cli("roughness", src, "-o", out, "--formats", "ply,npz", text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (out / (stem + "_roughness.npz")).is_file()


def test_output_folder_equal_to_the_input_folder(tmp_path):
    """-o the input folder: the outputs of a first run are not inputs of the second."""
    small_mesh(tmp_path / "a.off")
    for _ in range(2):
        proc = run_cli("roughness", tmp_path, "-o", tmp_path, "--formats", "ply,npz", text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        rows = summary(tmp_path)["rows"]
        assert [os.path.basename(r["file"]) for r in rows] == ["a.off"]


def test_names_do_not_depend_on_the_order_of_the_arguments(tmp_path):
    """Same-stem inputs get the same names whatever their order, and
    --skip-existing never credits one input's outputs to another."""
    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    small_mesh(tmp_path / "x" / "part.off", 2)
    small_mesh(tmp_path / "y" / "part.off", 3)
    a, b = str(tmp_path / "x" / "part.off"), str(tmp_path / "y" / "part.off")
    one, _ = batch.discover([a, b])
    two, _ = batch.discover([b, a])
    assert {j.path: j.base for j in one} == {j.path: j.base for j in two}
    assert len({j.base for j in one}) == 2
    out = tmp_path / "out"
    assert run_cli("roughness", a, "-o", out, "--formats", "npz").returncode == 0
    # `a` alone was named `part`; with `b` beside it, neither is `part` any more,
    # and a file at `part`'s name is never taken for b's.
    proc = run_cli("roughness", b, "-o", out, "--formats", "npz", "--skip-existing", text=True)
    rows = summary(out)["rows"]
    assert rows[0]["status"] == "ok" and rows[0]["vertices"] == 642, proc.stdout
    # Same name, other input: the record says it is b's outputs now, so a is redone.
    proc = run_cli("roughness", a, "-o", out, "--formats", "npz", "--skip-existing", text=True)
    assert summary(out)["rows"][0]["status"] == "ok"
    proc = run_cli("roughness", a, "-o", out, "--formats", "npz", "--skip-existing", text=True)
    assert summary(out)["rows"][0]["status"] == "skipped"
    with np.load(out / "part_roughness.npz") as d:
        assert len(d["roughness"]) == 162


def test_blend_object_names_that_would_collide_get_a_hash():
    """`Part A` and `Part_A` of one .blend, or `scene.blend:Cube` and
    `scene_Cube.obj`: distinct bases, known before anything is written."""
    from blender_addon.batch.reading import object_bases

    job = batch.FileJob(path="/x/s.blend", base="s")
    bases = object_bases(job, ["Part A", "Part_A", "Cube"])
    assert bases["Part_A"] == "s_Part_A" and bases["Cube"] == "s_Cube"
    assert bases["Part A"].startswith("s_Part_A_") and len(set(bases.values())) == 3
    jobs, _ = batch.discover([])
    scene = batch.FileJob(path="/x/scene.blend", base="scene")
    other = batch.FileJob(path="/x/scene_Cube.obj", base="scene_Cube")
    from blender_addon.batch.inputs import _mark_blend_risks

    _mark_blend_risks([scene, other])
    assert scene.hash_objects
    assert object_bases(scene, ["Cube"])["Cube"] != "scene_Cube"


def test_special_files_are_not_read(tmp_path):
    """A FIFO named like a mesh is a failed row, never a hang."""
    fifo = tmp_path / "x.obj"
    os.mkfifo(fifo)
    small_mesh(tmp_path / "a.off")
    proc = run_cli("roughness", tmp_path, "-o", tmp_path / "out", "--formats", "npz", text=True, timeout=60)
    assert proc.returncode == 1
    rows = {os.path.basename(r["file"]): r for r in summary(tmp_path / "out")["rows"]}
    assert rows["a.off"]["status"] == "ok"
    assert rows["x.obj"]["status"] == "failed" and "regular file" in rows["x.obj"]["message"]


def test_a_worker_that_crashes_costs_its_file_only(many, tmp_path):
    """A worker killed by SIGSEGV (what a Blender crash on a .blend is): its
    file fails with the signal, a new worker does the rest, exit 1."""
    out = tmp_path / "out"
    proc = _start_batch(many, out, "2")
    # Killed once the first file is done: both workers are then in the middle
    # of a file, with files still queued, however fast the machine.
    _wait_for_first_output(out)
    children = _children(proc.pid)
    assert len(children) == 2, children
    os.kill(children[0], signal.SIGSEGV)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stdout[-2000:] + stderr[-2000:]
    rows = summary(out)["rows"]
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(rows) == 8 and len(failed) == 1, rows
    assert "signal 11" in failed[0]["message"]
    name = os.path.splitext(os.path.basename(failed[0]["file"]))[0]
    assert name not in _outputs_on_disk(str(out))
    assert len(_outputs_on_disk(str(out))) == 7


# --------------------------------------------------------------- issue 20


def _run_in_process(inputs, out, **options):
    """The batch in this process (serial): its exit code and what it printed."""
    stream = io.StringIO()
    opts = batch.Options(output_dir=str(out), **options)
    code = batch.run_batch([str(p) for p in inputs], opts, quiet=True, stream=stream)
    return code, stream.getvalue()


def _enospc(path=None):
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)


def test_links_planted_in_the_output_folder_are_never_written_through(tmp_path):
    """Item 2: links at every name the old `.rtmp-PID-N.EXT` scheme would use,
    and at a final name: the victim is untouched, every output is a regular
    file of ours."""
    src = tmp_path / "a.off"
    small_mesh(src, 1)
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim"
    victim.write_bytes(b"keep")
    for n in range(3000):
        for ext in ("ply", "npz", "json", "csv"):
            os.symlink(victim, out / (".rtmp-%d-%d.%s" % (os.getpid(), n, ext)))
    os.symlink(victim, out / "a_roughness.npz")
    code, printed = _run_in_process([src], out, formats=("ply", "npz"))
    assert code == 0, printed
    assert victim.read_bytes() == b"keep"
    for name in ("a_roughness.ply", "a_roughness.npz", ".a.source.json", "summary.json", "summary.csv"):
        path = out / name
        assert path.is_file() and not path.is_symlink(), name
    with np.load(out / "a_roughness.npz") as d:
        assert len(d["roughness"]) == 42
    # Our temporaries are gone; the planted links are not ours to follow or keep count of.
    assert not [n for n in os.listdir(out) if n.startswith(".rtmp-") and not os.path.islink(out / n)]


def test_the_temporary_is_a_new_file_in_a_private_folder(tmp_path):
    from blender_addon.batch.outputs import atomic_output

    final = tmp_path / "x_roughness.npz"
    with atomic_output(str(final)) as tmp:
        folder = os.path.dirname(tmp)
        assert os.path.dirname(folder) == str(tmp_path) and os.path.basename(folder).startswith(".rtmp-")
        assert os.stat(folder).st_mode & 0o777 == 0o700
        assert os.path.isfile(tmp) and not os.path.islink(tmp)
        assert len(os.path.basename(tmp)) < len(final.name)
        with open(tmp, "wb") as f:
            f.write(b"data")
    assert final.read_bytes() == b"data" and os.listdir(tmp_path) == [final.name]


def test_a_full_disk_takes_back_the_failed_files_outputs(tmp_path, monkeypatch):
    """Item 7: the npz cannot be written (ENOSPC) after the ply was: the file
    fails saying so, and neither output stays; the other file is done."""
    from blender_addon.batch import writers

    good, bad = tmp_path / "good.off", tmp_path / "bad.off"
    small_mesh(good, 1)
    small_mesh(bad, 2)
    real = writers.WRITERS["npz"]

    def full_disk(path, item, *a):
        if item.name == "bad":
            with open(path, "wb") as f:
                f.write(b"PK half")
            raise _enospc(path)
        return real(path, item, *a)

    monkeypatch.setitem(writers.WRITERS, "npz", full_disk)
    out = tmp_path / "out"
    code, printed = _run_in_process([good, bad], out, formats=("ply", "npz"))
    assert code == 1, printed
    rows = {os.path.basename(r["file"]): r for r in summary(out)["rows"]}
    assert rows["good.off"]["status"] == "ok"
    assert rows["bad.off"]["status"] == "failed"
    assert "No space left on device" in rows["bad.off"]["message"], rows["bad.off"]
    assert "removed" in rows["bad.off"]["message"]
    names = sorted(os.listdir(out))
    assert names == [".good.source.json", "good_roughness.npz", "good_roughness.ply", "summary.csv", "summary.json"]


def test_a_summary_that_cannot_be_written_prints_the_table_and_why(tmp_path, monkeypatch, capsys):
    """Item 7: writing summary.json raises ENOSPC: no traceback; the table is
    printed with one line saying why, exit 1, and no summary of an earlier
    run is left to pass for this one's."""
    import types

    from blender_addon.batch import summary as summary_module

    src = tmp_path / "a.off"
    small_mesh(src, 1)
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.csv").write_text("file,status\nold.off,ok\n")

    def dump(*a, **k):
        raise _enospc()

    monkeypatch.setattr(summary_module, "json", types.SimpleNamespace(dump=dump))
    stream = io.StringIO()
    code = batch.run_batch([str(src)], batch.Options(output_dir=str(out), formats=("npz",)), stream=stream)
    printed = stream.getvalue()
    assert code == 1
    assert "a.off" in printed and "ok" in printed.split("a.off")[-1]  # the table's row
    why = [line for line in printed.splitlines() if "summary could not be written" in line]
    assert len(why) == 1 and "summary.json" in why[0] and "No space left on device" in why[0], printed
    assert not (out / "summary.json").exists() and not (out / "summary.csv").exists()
    assert (out / "a_roughness.npz").is_file()
    assert not [n for n in os.listdir(out) if n.startswith(".rtmp-")]
    assert "Traceback" not in capsys.readouterr().err


def test_a_name_too_long_for_an_output_fails_the_file_before_anything_is_written(tmp_path):
    """Item 8: a 239-character stem with --masking: `_noise_smooth.ply` makes
    256 bytes. The file fails naming the limit, and leaves no output."""
    stem = "s" * 239
    src = tmp_path / (stem + ".off")
    small_mesh(src, 1)
    out = tmp_path / "out"
    code, printed = _run_in_process([src], out, formats=("ply", "npz"), masking=True)
    assert code == 1, printed
    (row,) = summary(out)["rows"]
    assert row["status"] == "failed"
    assert "longer than the output folder's file system allows (255)" in row["message"], row["message"]
    assert "_noise_smooth.ply" in row["message"]
    assert sorted(os.listdir(out)) == ["summary.csv", "summary.json"]


def test_a_name_the_file_system_refuses_at_rename_takes_back_the_outputs(tmp_path, monkeypatch):
    """Item 8, the same rule when the refusal comes only at the rename (a
    file system with a shorter limit than it says): nothing of the file stays."""
    from blender_addon.batch import outputs

    src = tmp_path / "m.off"
    small_mesh(src, 1)
    real = os.replace

    def refuse(a, b):
        if b.endswith("_noise_smooth.ply"):
            raise OSError(errno.ENAMETOOLONG, os.strerror(errno.ENAMETOOLONG), b)
        return real(a, b)

    monkeypatch.setattr(outputs.os, "replace", refuse)
    out = tmp_path / "out"
    code, printed = _run_in_process([src], out, formats=("ply", "npz"), masking=True)
    monkeypatch.undo()
    assert code == 1, printed
    (row,) = summary(out)["rows"]
    assert row["status"] == "failed" and "File name too long" in row["message"], row
    assert sorted(os.listdir(out)) == ["summary.csv", "summary.json"]


def _statuses(out):
    return [r["status"] for r in summary(out)["rows"]]


def test_skip_existing_skips_only_when_every_setting_matches(tmp_path):
    """Item 3: `--epsilon 3 --iterations 10 --skip-existing` after a default
    run recomputes (it kept the 1% / 5-iteration maps while the summary said
    3% and 10); the same settings again skip; each setting that changes an
    output redoes the file, one that changes none of this run's outputs does not."""
    src = tmp_path / "a.off"
    small_mesh(src, 1)
    out = tmp_path / "out"
    base = dict(formats=("ply", "npz"), skip_existing=True)
    assert _run_in_process([src], out, **base)[0] == 0
    assert _statuses(out) == ["ok"]
    assert _run_in_process([src], out, **base)[0] == 0
    assert _statuses(out) == ["skipped"]

    assert _run_in_process([src], out, epsilon=0.03, iterations=10, **base)[0] == 0
    assert _statuses(out) == ["ok"]
    with np.load(out / "a_roughness.npz") as d:
        assert float(d["epsilon"]) == 0.03 and int(d["iterations"]) == 10
    assert _run_in_process([src], out, epsilon=0.03, iterations=10, **base)[0] == 0
    assert _statuses(out) == ["skipped"]

    changes = [
        dict(curvature_radius=0.01),
        dict(color_range=(0.0, 1.0)),
        dict(masking=True, seed=1),
        dict(masking=True, seed=2),
        dict(masking=True, seed=2, masking_amplitude=0.003),
    ]
    for change in changes:
        settings = dict(dict(epsilon=0.03, iterations=10, **base), **change)
        assert _run_in_process([src], out, **settings)[0] == 0, change
        assert _statuses(out) == ["ok"], change
        assert _run_in_process([src], out, **settings)[0] == 0, change
        assert _statuses(out) == ["skipped"], change
    # The png's size and up axis change no ply or npz: skipped.
    settings = dict(epsilon=0.03, iterations=10, masking=True, seed=2, masking_amplitude=0.003, **base)
    assert _run_in_process([src], out, png_size=(100, 100), up="z", **settings)[0] == 0
    assert _statuses(out) == ["skipped"]


def test_a_record_of_another_algorithm_version_is_not_trusted(tmp_path, monkeypatch):
    from blender_addon.core import params

    src = tmp_path / "a.off"
    small_mesh(src, 1)
    out = tmp_path / "out"
    assert _run_in_process([src], out, formats=("npz",), skip_existing=True)[0] == 0
    record = json.loads((out / ".a.source.json").read_text())
    assert record["settings"]["measure"] == params.RoughnessParams().fingerprint()
    assert "roughness-v%d " % params.ALGORITHM_VERSION in record["settings"]["measure"]
    monkeypatch.setattr(params, "ALGORITHM_VERSION", params.ALGORITHM_VERSION + 1)
    assert _run_in_process([src], out, formats=("npz",), skip_existing=True)[0] == 0
    assert _statuses(out) == ["ok"]


def test_workers_stop_when_the_main_process_is_killed(many, tmp_path):
    """Item 9: SIGKILL of the batch (no handler runs): its workers notice that
    their parent is gone and stop at once, renaming nothing more; they went
    on for 5-15 s, writing outputs that no record vouches for."""
    out = tmp_path / "out"
    # Files of some 2.5 s each (epsilon 5%, numpy): a worker is mid-file when the kill comes.
    proc = _start_batch(many, out, "2", "--epsilon", "5")
    _wait_for_first_output(out)
    children = _children(proc.pid)
    assert len(children) == 2, children
    try:
        proc.kill()
        proc.communicate(timeout=30)
        finals = sorted(n for n in os.listdir(out) if not n.startswith(".rtmp-"))
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and any(_running(pid) for pid in children):
            time.sleep(0.02)
        assert not [pid for pid in children if _running(pid)], "the workers outlived their parent"
        time.sleep(0.5)
        assert sorted(n for n in os.listdir(out) if not n.startswith(".rtmp-")) == finals
    finally:
        for pid in children:
            if _running(pid):
                os.kill(pid, signal.SIGKILL)


def test_a_worker_whose_parent_is_already_gone_stops_before_reading_a_file():
    """Item 9, the race: the batch died before the worker could ask to die with it."""
    code = "from blender_addon.batch.schedulers import stop_with_parent\nstop_with_parent()\nprint('went on')"
    env = dict(os.environ, PYTHONPATH=ROOT, ROUGHNESS_BATCH_PARENT=str(2**22 + 1))  # not our parent
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "went on" not in proc.stdout
    env["ROUGHNESS_BATCH_PARENT"] = str(os.getpid())
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "went on" in proc.stdout, proc.stderr


def dense_patch_and_far_triangle(path, n=40):
    """Item 11's mesh: a patch 1% of the box wide, and one triangle at the
    far corner. Epsilon is relative to the box, so every window holds every
    vertex of the patch: on the numpy backend some 20 s for 1,684 vertices."""
    v, f = shapes.grid(n)
    v = np.asarray(v, dtype=np.float64)
    v = v / np.ptp(v[:, :2]) * 0.01
    v[:, 2] = 0.001 * np.sin(3000 * v[:, 0])
    far = np.array([[1.0, 1.0, 1.0], [1.01, 1.0, 1.0], [1.0, 1.01, 1.0]])
    save_off(str(path), np.vstack([v, far]), np.vstack([f, np.array([[0, 1, 2]]) + len(v)]))


def _timed_out(row, seconds):
    return row["status"] == "failed" and ("took longer than --timeout %g s" % seconds) in row["message"]


def test_a_file_over_its_timeout_fails_and_the_batch_goes_on_in_this_process(tmp_path):
    """Item 11, serial: the file is stopped within the kernel's block of
    sources, fails with the reason (naming the mostly empty box), keeps no
    output; the next file is done."""
    slow, good = tmp_path / "a_patch.off", tmp_path / "b_good.off"
    dense_patch_and_far_triangle(slow)
    small_mesh(good, 1)
    out = tmp_path / "out"
    t0 = time.monotonic()
    code, printed = _run_in_process([slow, good], out, formats=("ply", "npz"), backend="numpy", timeout=1.0)
    assert time.monotonic() - t0 < 10, "the timeout did not stop the file"
    assert code == 1, printed
    rows = {os.path.basename(r["file"]): r for r in summary(out)["rows"]}
    assert _timed_out(rows["a_patch.off"], 1.0), rows["a_patch.off"]
    assert "relative to a box that is mostly empty" in rows["a_patch.off"]["message"]
    assert rows["b_good.off"]["status"] == "ok"
    assert not [n for n in os.listdir(out) if n.startswith("a_patch")]


def test_a_file_over_its_timeout_fails_and_the_batch_goes_on_with_workers(tmp_path):
    slow, good = tmp_path / "a_patch.off", tmp_path / "b_good.off"
    dense_patch_and_far_triangle(slow)
    small_mesh(good, 1)
    out = tmp_path / "out"
    t0 = time.monotonic()
    proc = run_cli("roughness", slow, good, "-o", out, "--jobs", "2", "--backend", "numpy", "--timeout", "1", text=True)
    assert time.monotonic() - t0 < 20, "the timeout did not stop the file"
    assert proc.returncode == 1, proc.stdout + proc.stderr
    rows = {os.path.basename(r["file"]): r for r in summary(out)["rows"]}
    assert _timed_out(rows["a_patch.off"], 1.0), rows["a_patch.off"]
    assert rows["b_good.off"]["status"] == "ok"
    assert not [n for n in os.listdir(out) if n.startswith("a_patch") or n.startswith(".rtmp-")]


def test_a_worker_stuck_past_its_timeout_is_killed_and_its_file_fails(many, tmp_path):
    """Item 11, the backstop: a worker that cannot look at its deadline
    (here: stopped with SIGSTOP) is killed a little after it; the file
    fails with the timeout, the other worker does the rest."""
    out = tmp_path / "out"
    proc = _start_batch(many, out, "2", "--timeout", "3")
    _wait_for_first_output(out)
    children = _children(proc.pid)
    assert len(children) == 2, children
    os.kill(children[0], signal.SIGSTOP)
    try:
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if _running(children[0]):
            os.kill(children[0], signal.SIGKILL)
    assert proc.returncode == 1, stdout[-2000:] + stderr[-2000:]
    rows = summary(out)["rows"]
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(rows) == 8 and len(failed) == 1, rows
    assert _timed_out(failed[0], 3.0) and "worker was stopped" in failed[0]["message"], failed[0]
    name = os.path.splitext(os.path.basename(failed[0]["file"]))[0]
    assert name not in _outputs_on_disk(str(out)) and len(_outputs_on_disk(str(out))) == 7


@pytest.mark.parametrize("value", ["0", "-1", "inf", "nan", "soon"])
def test_a_bad_timeout_is_a_usage_error(tmp_path, value):
    small_mesh(tmp_path / "a.off", 1)
    proc = run_cli("roughness", tmp_path / "a.off", "-o", tmp_path / "out", "--timeout", value, text=True)
    assert proc.returncode == 2 and "--timeout" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def test_a_link_planted_as_an_output_sub_folder_is_not_written_through(tmp_path):
    """Item 2, the folders: --recursive keeps `sub/`; a link planted at
    `out/sub` would send its outputs elsewhere. The file fails saying so."""
    src = tmp_path / "in"
    (src / "sub").mkdir(parents=True)
    small_mesh(src / "sub" / "deep.off", 1)
    small_mesh(src / "top.off", 1)
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    os.symlink(elsewhere, out / "sub")
    stream = io.StringIO()
    opts = batch.Options(output_dir=str(out), formats=("npz",))
    assert batch.run_batch([str(src)], opts, recursive=True, quiet=True, stream=stream) == 1
    rows = {os.path.basename(r["file"]): r for r in summary(out)["rows"]}
    assert rows["top.off"]["status"] == "ok"
    assert rows["deep.off"]["status"] == "failed" and "is a link" in rows["deep.off"]["message"]
    assert os.listdir(elsewhere) == []
