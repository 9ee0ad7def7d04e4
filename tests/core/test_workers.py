"""The kernel's thread pool (core/native/workers.py): every block once, errors and cancels in the caller."""

import threading
import time

import pytest

from blender_addon.core.native import workers


@pytest.mark.parametrize("threads", [1, 2, 3, 8])
def test_every_block_runs_once_with_its_own_thread_state(threads):
    seen = []
    lock = threading.Lock()
    states = []

    def setup():
        state = {"thread": threading.get_ident(), "blocks": []}
        with lock:
            states.append(state)
        return state

    def work(i, state):
        assert state["thread"] == threading.get_ident()
        state["blocks"].append(i)
        with lock:
            seen.append(i)

    returned = []
    workers.run_blocks(work, 37, threads, setup=setup, teardown=returned.append)
    assert sorted(seen) == list(range(37))
    assert len(states) <= threads
    # Each thread's state is given back once, after its last block.
    assert sorted(map(id, returned)) == sorted(map(id, states))


def test_progress_is_called_in_the_calling_thread_only_and_ends_at_one():
    caller = threading.get_ident()
    fractions = []

    def progress(f):
        assert threading.get_ident() == caller
        fractions.append(f)

    workers.run_blocks(lambda i, s: time.sleep(0.001), 20, 2, progress)
    assert fractions == sorted(fractions)
    assert fractions[-1] == 1.0
    assert 0 < fractions[0] <= 1.0


def test_an_error_in_a_pool_thread_is_raised_in_the_caller():
    caller = threading.get_ident()

    def work(i, state):
        if threading.get_ident() != caller:
            raise ZeroDivisionError("in a pool thread")
        time.sleep(0.002)

    with pytest.raises(ZeroDivisionError, match="pool thread"):
        workers.run_blocks(work, 50, 2)


def test_a_cancel_in_progress_stops_the_blocks_not_started():
    ran = []

    def progress(f):
        if len(ran) >= 3:
            raise KeyboardInterrupt

    def work(i, state):
        ran.append(i)
        time.sleep(0.002)

    with pytest.raises(KeyboardInterrupt):
        workers.run_blocks(work, 500, 2, progress)
    # The running blocks end; no new one starts after the cancel.
    assert len(ran) < 20


def test_a_call_on_a_busy_pool_still_ends_on_the_callers_thread():
    release = threading.Event()
    pool = workers._executor(1)
    # Every pool thread busy elsewhere: the caller does the blocks alone.
    blockers = [pool.submit(release.wait, 10) for _ in range(workers._size)]
    try:
        done = []
        workers.run_blocks(lambda i, s: done.append(i), 10, 2)
        assert sorted(done) == list(range(10))
    finally:
        release.set()
        for blocker in blockers:
            blocker.result()
