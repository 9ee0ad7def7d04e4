"""Running the files: in this process, or in worker processes that the
batch starts, feeds one file at a time and kills when interrupted.

A worker is this same program (``cli.py roughness --worker``: a background
Blender inside Blender's binary, this Python otherwise) in a session of its
own, so that a Ctrl-C of the terminal reaches the batch only, which then
kills every worker it started, takes back the outputs of the files they
had in hand, and reports those files as not run.  A worker that dies (a
crash of Blender on a .blend, a kill) costs its file only: the file fails
with the signal, and a new worker takes the rest.

Protocol: the first line of a worker's stdin is the options (JSON), each
further line a file (JSON); the worker answers on stdout with one marked
line when it begins a file, one per output renamed and one per file done.
stdin's end ends it, and so does the death of the batch
(:func:`stop_with_parent`), even by SIGKILL.
"""

from __future__ import annotations

import collections
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import asdict
from typing import Callable, List

from .inputs import FileJob, is_blend
from .options import Interrupted, Options, timeout_message
from .outputs import Journal, remove_all, remove_temporaries, set_rename_guard
from .pipeline import process_file
from .reading import bpy_module, in_blender_binary

ROW_MARKER = "@@ROUGHNESS-ROW "
WROTE_MARKER = "@@ROUGHNESS-WROTE "
START_MARKER = "@@ROUGHNESS-START "
#: How long a worker may take to start (Blender's binary takes seconds)
#: before the --timeout of its first file counts against it.
STARTUP_SECONDS = 60.0


def _failed_row(display, message):
    return {"file": display, "object": "", "status": "failed", "message": message}


def run_serial(jobs: List[FileJob], opts: Options, on_done: Callable):
    for job in jobs:
        rows = None
        try:
            rows = process_file(job, opts)
        finally:
            # A signal that lands once the file's outputs are renamed, but
            # before its rows are recorded, must not leave outputs that the
            # summary calls "not run": record them, then let it stop the batch.
            if rows is not None:
                on_done(job, rows)


def cli_script_path():
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "cli.py")


def worker_command():
    if in_blender_binary():
        return [
            bpy_module().app.binary_path,
            "--background",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
            cli_script_path(),
            "--",
            "roughness",
            "--worker",
        ]
    return [sys.executable, cli_script_path(), "roughness", "--worker"]


class _Worker:
    def __init__(self, events, opts_line, env):
        self.proc = subprocess.Popen(
            worker_command(),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            encoding="utf-8",
            errors="replace",
            bufsize=1,
            start_new_session=True,
            env=env,
        )
        self.job = None
        self.sent_at = 0.0
        self.started_at = None
        self.timed_out = False
        self.written: List[str] = []
        self.tail = collections.deque(maxlen=20)
        self.proc.stdin.write(opts_line + "\n")
        self.proc.stdin.flush()
        self.reader = threading.Thread(target=self._read, args=(events,), daemon=True)
        self.reader.start()

    def _read(self, events):
        for line in self.proc.stdout:
            for marker, kind in ((ROW_MARKER, "rows"), (WROTE_MARKER, "wrote"), (START_MARKER, "start")):
                at = line.find(marker)
                if at >= 0:
                    events.put((self, kind, json.loads(line[at + len(marker) :])))
                    break
            else:
                if line.strip():
                    self.tail.append(line.rstrip("\n"))
        events.put((self, "exit", self.proc.wait()))

    def send(self, job):
        self.job = job
        self.written = []
        self.sent_at = time.monotonic()
        self.started_at = None  # when the worker said it began the file
        self.proc.stdin.write(json.dumps(asdict(job)) + "\n")
        self.proc.stdin.flush()

    def close(self):
        try:
            self.proc.stdin.close()
        except OSError:
            pass

    def kill_group(self):
        """SIGKILL, without waiting: its reader thread reports the exit."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                self.proc.kill()

    def kill(self):
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                self.proc.kill()
        self.proc.wait()


def _death(job, code, tail):
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = "signal %d" % -code
        what = "Blender crashed reading the file" if is_blend(job.path) else "the worker process died"
        return "%s (signal %d, %s)" % (what, -code, name)
    detail = " | ".join(list(tail)[-3:])
    return "the worker process exited with code %s on this file%s" % (code, ": " + detail if detail else "")


def run_workers(jobs: List[FileJob], opts: Options, n: int, on_done: Callable):
    """``n`` workers, one file each at a time, the largest files first."""
    events: "queue.Queue" = queue.Queue()
    opts_line = json.dumps(dict(opts.to_dict(), isolate_blend=False))
    # The files already run in parallel: one thread each (and no forked pool).
    env = dict(os.environ, ROUGHNESS_THREADS="1", **{PARENT_ENV: str(os.getpid())})
    pending = collections.deque(sorted(jobs, key=lambda j: -j.size))
    workers: List[_Worker] = []

    def start():
        w = _Worker(events, opts_line, env)
        workers.append(w)
        feed(w)

    def feed(w):
        if pending:
            w.send(pending.popleft())
        else:
            w.job = None
            w.close()

    # A worker stops its own file at --timeout (within a block of sources);
    # one stuck where it cannot look (a reader, Blender, MSDM2) is killed a
    # little later, and its file fails the same way.
    hard_limit = None if opts.timeout is None else opts.timeout + max(2.0, 0.2 * opts.timeout)

    def overdue():
        now = time.monotonic()
        for w in workers:
            began = w.started_at if w.started_at is not None else w.sent_at + STARTUP_SECONDS
            if w.job is not None and not w.timed_out and now - began > hard_limit:
                w.timed_out = True
                w.kill_group()

    try:
        for _ in range(min(n, len(pending))):
            start()
        while workers:
            if hard_limit is not None:
                overdue()
            try:
                w, kind, data = events.get(timeout=0.2)
            except queue.Empty:
                continue
            if kind == "start":
                w.started_at = time.monotonic()
            elif kind == "wrote":
                w.written.append(data)
            elif kind == "rows":
                job, w.job = w.job, None
                w.written = []  # they belong to a file that is done
                on_done(job, data)
                feed(w)
            elif kind == "exit":
                workers.remove(w)
                if w.job is not None:
                    remove_temporaries(opts.output_dir, {w.proc.pid})
                    remove_all(w.written)
                    why = (
                        "%s; its worker was stopped and its outputs removed" % timeout_message(opts.timeout)
                        if w.timed_out
                        else _death(w.job, data, w.tail)
                    )
                    on_done(w.job, [_failed_row(w.job.display, why)])
                    w.job = None
                    if pending:
                        start()
    finally:
        # An interrupt (or any error here): no worker outlives the batch,
        # and no file it had in hand keeps a part of its outputs.
        for w in workers:
            w.kill()
        # What a worker said before it died may still be in its pipe or in
        # the queue: a file whose rows arrived is done (its outputs are all
        # in place), a rename without its rows belongs to a file cut short.
        for w in workers:
            w.reader.join(timeout=5)
        while True:
            try:
                w, kind, data = events.get_nowait()
            except queue.Empty:
                break
            if kind == "wrote":
                w.written.append(data)
            elif kind == "rows" and w.job is not None:
                job, w.job = w.job, None
                w.written = []
                on_done(job, data)
        for w in workers:
            remove_temporaries(opts.output_dir, {w.proc.pid})
            remove_all(w.written)


PARENT_ENV = "ROUGHNESS_BATCH_PARENT"
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _parent_gone(parent):
    return os.getppid() != parent


def stop_with_parent(environ=None):
    """Make this worker die with the batch that started it.

    A batch killed by SIGKILL runs no handler and kills no worker: on Linux
    the kernel sends this process SIGKILL when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``); elsewhere, and for a parent that died
    before that call, a thread watches the parent's PID, and no output is
    renamed once it is gone.  Returns whether a parent is watched."""
    environ = os.environ if environ is None else environ
    try:
        parent = int(environ.get(PARENT_ENV, ""))
    except ValueError:
        return False  # run by hand, not by a batch
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watcher below still stops it
    if _parent_gone(parent):
        os._exit(1)

    def watch():
        while not _parent_gone(parent):
            time.sleep(0.2)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
    set_rename_guard(lambda: _parent_gone(parent) and os._exit(1))
    return True


def worker_main(stdin=None, stdout=None):
    """The worker's side of :func:`run_workers`."""
    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    stop_with_parent()
    first = stdin.readline()
    if not first:
        return 0
    opts = Options.from_dict(json.loads(first))
    if opts.use_blender:
        bpy_module()

    def tell(path):
        stdout.write("\n" + WROTE_MARKER + json.dumps(path) + "\n")
        stdout.flush()

    for line in stdin:
        if not line.strip():
            continue
        job = FileJob(**json.loads(line))
        stdout.write("\n" + START_MARKER + "{}\n")
        stdout.flush()
        rows = process_file(job, opts, Journal(tell))
        # A newline first: what Blender printed may have left a line open.
        stdout.write("\n" + ROW_MARKER + json.dumps(clean_for_json(rows), default=str) + "\n")
        stdout.flush()
    return 0


def clean_for_json(rows):
    import math

    for row in rows:
        for k, v in list(row.items()):
            if isinstance(v, float) and not math.isfinite(v):
                row[k] = None
            elif hasattr(v, "item"):  # numpy scalars
                row[k] = v.item()
    return rows


class signals_raise:
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread
    while the block runs (a no-op elsewhere)."""

    def __enter__(self):
        self.saved = {}
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self.saved[sig] = signal.signal(sig, self._raise)
            except (ValueError, OSError):
                pass
        return self

    @staticmethod
    def _raise(signum, frame):
        raise Interrupted(signum)

    def __exit__(self, *exc):
        for sig, handler in self.saved.items():
            # None: a handler set from C (Blender's), which Python cannot put back.
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
        return False
