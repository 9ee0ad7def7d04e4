"""Per-vertex window reductions, shared among forked worker processes.

Every stage of the roughness is a reduction over local windows: each source
vertex gets a few numbers (a tensor, a mean edge point, an average) from its
own window and from nothing else. So the sources can be dealt to processes
that share nothing but the result rows. numpy holds the GIL in its
gathers, so threads do not help; ``os.fork`` does, and the children see the
topology copy-on-write, without pickling it.

A :class:`WorkerPool` forks once and serves every search of a computation:
a fork costs little, but each process pays its copy-on-write page faults on
its first search only. Each task reaches the workers as a module-level
function and its (small) arguments through a pipe; the rows come back
through shared memory.

The worker count comes from, in order: the ``workers`` argument, the
``ROUGHNESS_WORKERS`` environment variable, and ``os.cpu_count()``. It is 1
where ``os.fork`` does not exist (Windows), by default on macOS (whose
frameworks are not fork-safe), and inside Blender's user interface, where
forking the whole application is not safe; ``blender --background`` may fork.

A source's result does not depend on which other sources share its chunk,
so the rows are bit for bit those of a single process.
"""

from __future__ import annotations

import mmap
import os
import pickle
import select
import signal
import struct
import sys
import time
import traceback
from contextlib import contextmanager
from typing import Callable, Optional

import numpy as np

from .zorder import morton_order

# Below this many vertices the workers cost more than they save.
MIN_PARALLEL_SOURCES = 8192
# Sources are dealt round-robin in Z-ordered blocks, so that every worker gets
# a fair share of the dense and of the sparse parts of the mesh. A block is
# one chunk of the window search (windows.CHUNK_SOURCES).
BLOCK_SOURCES = 512
# Columns of shared result rows a pool can return at most.
MAX_WIDTH = 8
_POLL_SECONDS = 0.05


class WorkerError(RuntimeError):
    """A worker process failed; the message carries its traceback."""


def _in_blender_ui() -> bool:
    bpy = sys.modules.get("bpy")
    if bpy is None:
        return False
    app = getattr(bpy, "app", None)
    return not getattr(app, "background", False)


def default_workers() -> int:
    """The worker count used when none is given (see the module docstring)."""
    if not hasattr(os, "fork") or _in_blender_ui():
        return 1
    env = os.environ.get("ROUGHNESS_WORKERS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise ValueError(f"ROUGHNESS_WORKERS must be an integer, got {env!r}") from None
    if sys.platform == "darwin":
        # Apple's frameworks (numpy's Accelerate LAPACK among them) are not
        # safe in a forked child: fork there only when asked to.
        return 1
    return max(1, min(os.cpu_count() or 1, 8))


def resolve_workers(workers: Optional[int], n_sources: int) -> int:
    """How many processes to use for ``n_sources`` sources."""
    w = default_workers() if workers is None else int(workers)
    if w < 1:
        raise ValueError(f"workers must be at least 1, got {w}")
    if not hasattr(os, "fork"):
        return 1
    if workers is None and n_sources < MIN_PARALLEL_SOURCES:
        return 1
    blocks = -(-n_sources // BLOCK_SOURCES)
    return max(1, min(w, blocks))


def deal_sources(positions: np.ndarray, count: int):
    """All vertices, split into ``count`` parts of interleaved Z-ordered blocks."""
    ordered = morton_order(np.asarray(positions, dtype=np.float64))
    blocks = [ordered[i : i + BLOCK_SOURCES] for i in range(0, len(ordered), BLOCK_SOURCES)]
    parts = []
    for w in range(count):
        mine = blocks[w::count]
        parts.append(np.concatenate(mine) if mine else ordered[:0])
    return parts


Task = Callable[..., None]  # task(topology, sources, out, report, **arguments)


class _Channel:
    """Pickled messages over a pair of pipes, one way each.

    (Not ``multiprocessing``: once imported, Blender 3.4 crashes on exit.)
    """

    _HEADER = struct.Struct("<Q")

    def __init__(self, read_fd, write_fd):
        self.read_fd, self.write_fd = read_fd, write_fd

    @classmethod
    def pair(cls):
        """Two connected ends: what one sends, the other receives."""
        a_read, b_write = os.pipe()
        b_read, a_write = os.pipe()
        return cls(a_read, a_write), cls(b_read, b_write)

    def send(self, message):
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        view = memoryview(self._HEADER.pack(len(data)) + data)
        while view:
            view = view[os.write(self.write_fd, view):]

    def _read(self, size):
        parts = []
        while size:
            chunk = os.read(self.read_fd, min(size, 1 << 20))
            if not chunk:
                raise EOFError("the other end closed its pipe")
            parts.append(chunk)
            size -= len(chunk)
        return b"".join(parts)

    def recv(self):
        (size,) = self._HEADER.unpack(self._read(self._HEADER.size))
        return pickle.loads(self._read(size))

    def poll(self) -> bool:
        return bool(select.select([self.read_fd], [], [], 0)[0])

    def close(self):
        for fd in (self.read_fd, self.write_fd):
            try:
                os.close(fd)
            except OSError:
                pass


class WorkerPool:
    """``count`` processes (this one and ``count - 1`` forked children) for one mesh.

    :meth:`map` runs a task over every vertex of the mesh and returns its
    rows. Each process gets its sources in Z-order (``parts``); with
    ``count=1`` nothing is forked and the pool only keeps that order. Use it as a context manager, or call :meth:`close`: children that
    outlive it are killed.
    """

    def __init__(self, topology, positions, count: int):
        self.topology = topology
        self.n = topology.n_vertices
        self.count = max(1, int(count))
        self.parts = deal_sources(positions, self.count)
        self._rows = self.n * MAX_WIDTH * 8
        self._shared = mmap.mmap(-1, self._rows + 8 * self.count)
        self._out = np.frombuffer(self._shared, dtype=np.float64, count=self.n * MAX_WIDTH)
        self._fractions = np.frombuffer(self._shared, dtype=np.float64, count=self.count, offset=self._rows)
        self._children = []  # (pid, connection)
        try:
            for w in range(1, self.count):
                mine, theirs = _Channel.pair()
                pid = os.fork()
                if pid == 0:  # pragma: no cover - runs in the child
                    mine.close()
                    self._serve(w, theirs)
                theirs.close()
                self._children.append((pid, mine))
        except BaseException:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ parent

    def map(self, task: Task, width: int, progress=None, **arguments) -> np.ndarray:
        """(N, width) rows of ``task`` over all vertices, shared among the workers."""
        if not 0 < width <= MAX_WIDTH:
            raise ValueError(f"width must be between 1 and {MAX_WIDTH}, got {width}")
        if self._shared is None:
            raise WorkerError("the worker pool is closed")
        out = self._out[: self.n * width].reshape(self.n, width)
        out[:] = 0.0
        self._fractions[:] = 0.0
        try:
            for _, conn in self._children:
                conn.send((task, width, arguments))

            def own(fraction):
                self._fractions[0] = fraction
                if progress is not None:
                    progress(float(self._fractions.mean()))

            task(self.topology, self.parts[0], out, own, **arguments)
            self._fractions[0] = 1.0
            self._collect(progress)
        except BaseException:
            # Cancelled or failed: the children's work is void, and their state unknown.
            self.close()
            raise
        return np.array(out)

    def _collect(self, progress):
        pending = {conn.read_fd: conn for _, conn in self._children}
        failure = None
        while pending:
            # Wake as soon as a worker answers, and now and then for the progress.
            ready, _, _ = select.select(list(pending), [], [], _POLL_SECONDS)
            for fd in ready:
                conn = pending.pop(fd)
                try:
                    status, text = conn.recv()
                except EOFError:
                    status, text = "error", "the worker died"
                if status != "ok" and failure is None:
                    failure = text
            if pending and progress is not None:
                progress(float(self._fractions.mean()))
        if failure is not None:
            raise WorkerError(f"a worker process failed:\n{failure}")

    def close(self):
        """Stop the children and free the shared memory."""
        for pid, conn in self._children:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            try:
                os.waitpid(pid, 0)
            except ChildProcessError:
                pass
            conn.close()
        self._children = []
        if self._shared is not None:
            self._out = self._fractions = None
            try:
                self._shared.close()
            except BufferError:  # a row view is still alive in a traceback
                pass
            self._shared = None

    # ------------------------------------------------------------------- child

    def _serve(self, w, conn):  # pragma: no cover - runs in the child
        code = 0
        for _, other in self._children:  # the parent's ends of the older children's pipes
            other.close()
        try:
            while True:
                try:
                    task, width, arguments = conn.recv()
                except EOFError:
                    break
                out = self._out[: self.n * width].reshape(self.n, width)

                def report(fraction):
                    self._fractions[w] = fraction

                try:
                    task(self.topology, self.parts[w], out, report, **arguments)
                    self._fractions[w] = 1.0
                    conn.send(("ok", ""))
                except Exception:
                    conn.send(("error", traceback.format_exc()))
        except BaseException:
            code = 1
        finally:
            # Never return into the parent's code (a test runner, Blender): leave now.
            os._exit(code)


@contextmanager
def shared_pool(topology, layout, workers=None):
    """A :class:`WorkerPool` for several tasks on one mesh, closed at the end.

    ``workers`` is a pool (used as it is, and left open), a process count,
    or ``None`` for the default (:func:`default_workers`); the vertices are
    dealt by their ``layout`` positions.
    """
    if isinstance(workers, WorkerPool):
        yield workers
        return
    with WorkerPool(topology, layout, resolve_workers(workers, topology.n_vertices)) as pool:
        yield pool


def map_vertices(task: Task, topology, layout, width: int, progress=None, workers=None,
                 **arguments) -> np.ndarray:
    """(N, width) rows of ``task(topology, sources, out, report, **arguments)``.

    ``sources`` come in Z-order; ``out`` is written at their rows only.
    ``workers`` is as for :func:`shared_pool`: a count forks a pool for this
    call only, so a caller with several tasks opens one itself.
    """
    with shared_pool(topology, layout, workers) as pool:
        return pool.map(task, width, progress, **arguments)
