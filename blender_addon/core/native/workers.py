"""The threads the kernel's calls run on: one pool for the process, kept between calls.

A computation makes some twenty kernel calls (fourteen window passes, the
edge tensors, the curvature magnitudes); a new pool per call started and
joined its threads every time, and left the cores idle while it did. The
calling thread works too: ``threads`` means the caller and ``threads - 1``
pool threads, each taking the next block until none is left, so a call on
a pool another call keeps busy still ends (the caller does the blocks).

Each block's result is its own, so which thread runs which block changes
nothing in any output.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Optional

_lock = threading.Lock()
_pool: Optional[ThreadPoolExecutor] = None
_size = 0


def _executor(workers: int) -> ThreadPoolExecutor:
    """The process's pool, grown to at least ``workers`` threads (idle threads cost nothing but their stacks)."""
    global _pool, _size
    with _lock:
        if _pool is None or _size < workers:
            old = _pool
            _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="roughness-kernel")
            _size = workers
            if old is not None:
                old.shutdown(wait=False)  # its threads end with the blocks they are running
        return _pool


class _Counter:
    """The next block to take and the blocks done, shared by a call's threads."""

    def __init__(self, total: int):
        self.total = total
        self.next = 0
        self.done = 0
        self.stop = False
        self.lock = threading.Lock()

    def take(self) -> int:
        with self.lock:
            if self.stop or self.next >= self.total:
                return -1
            self.next += 1
            return self.next - 1

    def finish(self) -> int:
        with self.lock:
            self.done += 1
            return self.done


def run_blocks(
    work: Callable[[int, object], None],
    n_blocks: int,
    threads: int,
    progress: Optional[Callable[[float], None]] = None,
    setup: Callable[[], object] = lambda: None,
    teardown: Callable[[object], None] = lambda state: None,
) -> None:
    """``work(i, state)`` for every block ``i < n_blocks``, on up to ``threads`` threads.

    Each thread gets its own ``state = setup()`` (a scratch), given back
    with ``teardown(state)``. ``progress(fraction done)`` is called in the
    calling thread only (a host such as Blender may not be called from
    others); an exception there, or in any block, stops the blocks not yet
    started, waits for the running ones and is raised in the caller.
    """
    if n_blocks <= 0:
        return
    threads = max(1, min(int(threads), n_blocks))
    counter = _Counter(n_blocks)

    def loop(report):
        state = setup()
        try:
            while True:
                i = counter.take()
                if i < 0:
                    return
                work(i, state)
                done = counter.finish()
                if report is not None:
                    report(done / n_blocks)
        except BaseException:
            counter.stop = True
            raise
        finally:
            teardown(state)

    if threads == 1:
        loop(progress)
        return
    pool = _executor(threads - 1)
    futures = [pool.submit(loop, None) for _ in range(threads - 1)]
    try:
        loop(progress)
    except BaseException:
        counter.stop = True
        for fut in futures:
            if not fut.cancel():
                fut.exception()  # wait for it; the caller's own exception is the one raised
        raise
    # A helper that never started (the pool busy with another call) is not waited for: the blocks are done.
    for fut in futures:
        if not fut.cancel():
            fut.result()
    if progress is not None:
        progress(1.0)
