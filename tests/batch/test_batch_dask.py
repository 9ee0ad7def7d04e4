"""The batch on Dask (``--executor dask``): a real LocalCluster of two worker
processes, then a scheduler and two workers started by hand with Dask's own
commands on 127.0.0.1, one of them killed by its PID in the middle of a
file; and the message when Dask is not installed.

Every process a test starts is killed at its end (each in a session of its
own, killed as a group)."""

import functools
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import batch_helpers
import pytest
from batch_helpers import ROOT, cli_env, summary

from blender_addon.core import shapes
from blender_addon.core.io import save_obj, save_off, save_ply

MESHES = os.path.normpath(os.path.join(ROOT, "..", "shared", "meshes"))
SHARED = ["bimba_original.off", "fandisk.obj"]
HAVE_DASK = importlib.util.find_spec("distributed") is not None
HAVE_SHARED = all(os.path.isfile(os.path.join(MESHES, n)) for n in SHARED)

needs_dask = pytest.mark.skipif(not HAVE_DASK, reason="dask[distributed] is not installed here")
needs_shared = pytest.mark.skipif(not HAVE_SHARED, reason="no ../shared/meshes (Bimba, fandisk)")


run_cli = functools.partial(batch_helpers.run_cli, timeout=300, text=True)


def outputs(out):
    """{name: bytes} of the per-mesh outputs of a folder."""
    return {n: open(os.path.join(out, n), "rb").read() for n in sorted(os.listdir(out)) if "_roughness." in n}


def temporaries(out):
    return [n for n in os.listdir(out) if n.startswith(".rtmp-")]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Bimba and fandisk, and two generated meshes (OBJ, PLY)."""
    if not HAVE_SHARED:
        pytest.skip("no ../shared/meshes (Bimba, fandisk)")
    folder = str(tmp_path_factory.mktemp("dask-in"))
    for n in SHARED:
        shutil.copyfile(os.path.join(MESHES, n), os.path.join(folder, n))
    v, f, _ = shapes.feature_shape(16, 0.02)
    save_obj(os.path.join(folder, "feature.obj"), v, f)
    vs, fs = shapes.cube_sphere(8)
    save_ply(os.path.join(folder, "sphere.ply"), vs, fs)
    return folder


@pytest.fixture(scope="module")
def local_run(inputs, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("local-out"))
    proc = run_cli("roughness", inputs, "-o", out, "--formats", "ply,npz,csv", "-q")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def _statuses(doc):
    return {os.path.basename(r["file"]): r["status"] for r in doc["rows"]}


def _figures(doc):
    return {
        os.path.basename(r["file"]): (r["vertices"], r["faces"], r["min"], r["median"], r["max"], r["rough_share"])
        for r in doc["rows"]
    }


@needs_dask
@needs_shared
def test_local_cluster_outputs_equal_local_executor(inputs, local_run, tmp_path):
    out = str(tmp_path / "dask-out")
    proc = run_cli("roughness", inputs, "-o", out, "--formats", "ply,npz,csv", "--executor", "dask", "--jobs", "2")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Dask, a local cluster of 2 worker processes" in proc.stdout
    got, want = outputs(out), outputs(local_run)
    assert len(want) == 4 * 3
    assert got.keys() == want.keys()
    for name in want:
        assert got[name] == want[name], name
    doc, ref = summary(out), summary(local_run)
    assert doc["environment"]["executor"] == "dask"
    assert doc["totals"]["ok"] == 4 and doc["totals"]["failed"] == 0
    assert _figures(doc) == _figures(ref)
    assert not temporaries(out)


# ---------------------------------------------------------------------------
# A cluster started by hand: `dask scheduler`, `dask worker`


def _start(cmd, log, env):
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def _kill_group(proc):
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait(timeout=30)


@pytest.fixture(scope="module")
def hand_cluster(tmp_path_factory):
    """A scheduler on 127.0.0.1 (a free port, its address read from its
    scheduler file) and two workers of one thread.  The scheduler allows no
    failure, so that the file of a killed worker fails (the default, 3,
    re-runs it elsewhere)."""
    if not HAVE_DASK:
        pytest.skip("dask[distributed] is not installed here")
    from distributed import Client

    d = tmp_path_factory.mktemp("cluster")
    sched_file = str(d / "scheduler.json")
    log = open(str(d / "cluster.log"), "wb")
    env = cli_env(DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0")
    procs = [
        _start(
            [
                sys.executable,
                "-m",
                "dask",
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                sched_file,
            ],
            log,
            env,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not os.path.isfile(sched_file):
            assert time.monotonic() < deadline, "the scheduler did not start"
            assert procs[0].poll() is None, "the scheduler exited"
            time.sleep(0.2)
        time.sleep(0.2)  # the file is written whole, but give it its moment
        with open(sched_file) as f:
            address = json.load(f)["address"]
        for _ in range(2):
            procs.append(
                _start(
                    [
                        sys.executable,
                        "-m",
                        "dask",
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                    ],
                    log,
                    env,
                )
            )
        client = Client(address, timeout="30s")
        client.wait_for_workers(2, timeout=60)
        yield address, client
        client.close()
    finally:
        for p in procs:
            _kill_group(p)
        log.close()


@needs_dask
@needs_shared
def test_hand_started_cluster_same_outputs(inputs, local_run, hand_cluster, tmp_path):
    address, _ = hand_cluster
    out = str(tmp_path / "out")
    proc = run_cli(
        "roughness", inputs, "-o", out, "--formats", "ply,npz,csv", "--executor", "dask", "--scheduler", address
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "scheduler %s" % address in proc.stdout
    assert outputs(out) == outputs(local_run)
    # The address from the environment instead of --scheduler.
    out2 = str(tmp_path / "out2")
    proc = run_cli(
        "roughness",
        inputs,
        "-o",
        out2,
        "--formats",
        "ply,npz",
        "--executor",
        "dask",
        "-q",
        env=cli_env(DASK_SCHEDULER_ADDRESS=address),
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert {k: v for k, v in outputs(local_run).items() if not k.endswith(".csv")} == outputs(out2)


@needs_dask
@needs_shared
def test_killed_worker_fails_its_file_and_skip_existing_resumes(hand_cluster, tmp_path):
    address, client = hand_cluster
    folder = tmp_path / "in"
    folder.mkdir()
    # Files of a few seconds each (the numpy backend on the Armadillo), so
    # that a worker is killed mid-file however fast the machine is.
    for k in range(4):
        shutil.copyfile(os.path.join(MESHES, "armadillo.obj"), str(folder / ("b%d.obj" % k)))
    v, f, _ = shapes.feature_shape(12, 0.02)
    save_off(str(folder / "small.off"), v, f)
    out = str(tmp_path / "out")
    cmd = [
        sys.executable,
        "-m",
        "blender_addon.cli",
        "roughness",
        str(folder),
        "-o",
        out,
        "--executor",
        "dask",
        "--scheduler",
        address,
        "--backend",
        "numpy",
    ]
    batch = subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=cli_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        victim = None
        deadline = time.monotonic() + 120
        while victim is None:
            assert time.monotonic() < deadline, "no task started"
            assert batch.poll() is None, batch.stdout.read()
            busy = [w for w, keys in client.processing().items() if any(str(k).startswith("roughness-") for k in keys)]
            if busy:
                victim = busy[0]
            else:
                time.sleep(0.05)
        time.sleep(0.2)  # inside the computation
        pid = client.run(os.getpid, workers=[victim])[victim]
        os.kill(pid, signal.SIGKILL)
        text, _ = batch.communicate(timeout=300)
    finally:
        _kill_group(batch)
    assert batch.returncode == 1, text
    doc = summary(out)
    names = {"b0.obj", "b1.obj", "b2.obj", "b3.obj", "small.off"}
    st = _statuses(doc)
    assert set(st) == names
    assert set(st.values()) <= {"ok", "failed"}
    failed = [r for r in doc["rows"] if r["status"] == "failed"]
    assert len(failed) >= 1
    for r in failed:
        assert "every Dask worker that ran this file died" in r["message"], r
        stem = os.path.splitext(os.path.basename(r["file"]))[0]
        # Nothing of a failed file stays: neither output nor record.
        assert not [n for n in os.listdir(out) if n.startswith(stem + "_") or n.startswith("." + stem + ".")], (
            os.listdir(out)
        )
    assert doc["totals"]["ok"] + doc["totals"]["failed"] == 5
    assert doc["totals"]["failed"] == len(failed)
    assert not temporaries(out)

    again = run_cli(
        "roughness", str(folder), "-o", out, "--executor", "dask", "--scheduler", address, "--skip-existing"
    )
    assert again.returncode == 0, again.stdout + again.stderr
    st2 = _statuses(summary(out))
    for name, status in st.items():
        assert st2[name] == ("skipped" if status == "ok" else "ok"), (name, st2)


@needs_dask
@needs_shared
def test_sigint_cancels_the_rest_and_writes_a_true_summary(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    # Files of seconds each (the numpy backend on the Armadillo), so that the
    # signal after the first one finds the others running or queued.
    for k in range(6):
        shutil.copyfile(os.path.join(MESHES, "armadillo.obj"), str(folder / ("b%d.obj" % k)))
    out = str(tmp_path / "out")
    batch = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "blender_addon.cli",
            "roughness",
            str(folder),
            "-o",
            out,
            "--executor",
            "dask",
            "--jobs",
            "2",
            "--backend",
            "numpy",
        ],
        cwd=ROOT,
        env=cli_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        lines = []
        for line in batch.stdout:
            lines.append(line)
            if line.startswith("[1/6]"):
                break
        t0 = time.monotonic()
        batch.send_signal(signal.SIGINT)
        text = "".join(lines) + batch.communicate(timeout=120)[0]
        stop_seconds = time.monotonic() - t0
    finally:
        _kill_group(batch)
    assert batch.returncode == 130, text
    assert stop_seconds < 30, stop_seconds  # within a second when the machine is idle
    doc = summary(out)
    assert doc["totals"]["interrupted"] is True
    st = _statuses(doc)
    assert len(st) == 6 and set(st.values()) <= {"ok", "not run"}
    assert "ok" in st.values() and "not run" in st.values()
    for name, status in st.items():
        stem = os.path.splitext(name)[0]
        have = [n for n in os.listdir(out) if n.startswith(stem + "_")]
        assert (status == "ok") == bool(have), (name, status, have)
    assert not temporaries(out)
    # No worker outlives the batch: nothing of its session runs.  (A zombie
    # may stay: multiprocessing's resource tracker exits after the batch,
    # and PID 1 of a container does not always reap it.)
    time.sleep(1.0)
    assert _live_in_session(batch.pid) == []


@needs_dask
def test_a_file_over_its_timeout_fails_and_the_batch_goes_on(tmp_path):
    """Issue 20, item 11: --timeout on a Dask worker (a task cannot be killed
    there: the file stops itself, within a block of sources)."""
    from test_batch_hostile import dense_patch_and_far_triangle  # tests/batch is on sys.path (pytest's rootdir mode)

    dense_patch_and_far_triangle(tmp_path / "a_patch.off")
    v, f = shapes.icosphere(1)
    save_off(str(tmp_path / "b_good.off"), v, f)
    out = str(tmp_path / "out")
    args = [tmp_path / "a_patch.off", tmp_path / "b_good.off", "-o", out, "--executor", "dask", "--jobs", "1"]
    proc = run_cli("roughness", *args, "--backend", "numpy", "--timeout", "1")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    rows = {os.path.basename(r["file"]): r for r in summary(out)["rows"]}
    assert rows["a_patch.off"]["status"] == "failed"
    assert "took longer than --timeout 1 s" in rows["a_patch.off"]["message"], rows["a_patch.off"]
    assert rows["b_good.off"]["status"] == "ok"
    assert not [n for n in os.listdir(out) if n.startswith("a_patch")] and not temporaries(out)


def _live_in_session(sid):
    live = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open("/proc/%s/stat" % name) as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # session, state
            live.append(int(name))
    return live


def test_without_dask_exits_2_with_how_to_install(tmp_path):
    """Dask hidden from the interpreter (a sitecustomize that makes its
    import fail), whether or not it is installed here."""
    hide = tmp_path / "hide"
    hide.mkdir()
    (hide / "sitecustomize.py").write_text(
        "import sys\nsys.modules['distributed'] = None\nsys.modules['dask'] = None\n"
    )
    out = tmp_path / "out"
    v, f = shapes.cube(2)
    save_obj(str(tmp_path / "cube.obj"), v, f)
    proc = run_cli(
        "roughness",
        str(tmp_path / "cube.obj"),
        "-o",
        str(out),
        "--executor",
        "dask",
        env=dict(os.environ, PYTHONPATH=os.pathsep.join([str(hide), ROOT])),
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert 'pip install ".[dask]"' in lines[0]
    assert 'pip install "dask[distributed]"' in lines[0]
    assert not out.exists()  # nothing computed, nothing written


def test_scheduler_without_dask_executor_is_a_usage_error(tmp_path):
    proc = run_cli("roughness", str(tmp_path), "--scheduler", "tcp://127.0.0.1:1")
    assert proc.returncode == 2
    assert "--scheduler needs --executor dask" in proc.stderr
