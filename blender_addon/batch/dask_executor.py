"""Running the files on a Dask cluster (``--executor dask``): each input
file one task, the same :func:`~.pipeline.process_file` on the worker.

The worker writes the file's outputs itself, into the output folder (shared
storage on a real cluster), with the same atomic renames; the task returns
the file's rows and the client writes the summary from them.  Without a
scheduler address a :class:`distributed.LocalCluster` of worker processes
is started on this machine, and closed at the end.

What the client cannot see on its own goes through Dask's event log, under
a topic of this run: each attempt of a task logs its worker's PID, and each
output it renames.  So when a worker dies (killed, out of memory), the
client can take back the outputs that worker had renamed for a file that
then fails, and remove the temporaries it left.  Dask re-runs a dead
worker's task elsewhere up to ``distributed.scheduler.allowed-failures``
times, then reports :class:`~distributed.KilledWorker`: a failed row.

Ctrl-C on the client cancels the tasks.  The workers of a local cluster
are killed at once; a task on a cluster started elsewhere cannot be stopped
mid-computation (Dask never kills a running thread), so it checks at each
output it renames whether it was cancelled and, if so, takes back what it
wrote and stops.

Dask is optional: it is imported only here, and only for this executor.
"""

from __future__ import annotations

import os
import signal
import uuid
from typing import Callable, Dict, List, Optional, Set

from .inputs import FileJob
from .options import BatchUsageError, Interrupted, Options
from .outputs import Journal, remove_all, remove_temporaries

INSTALL_HINT = (
    '--executor dask needs Dask: pip install "dask[distributed]" (or, in the project\'s folder, pip install ".[dask]")'
)
ENV_ADDRESS = "DASK_SCHEDULER_ADDRESS"
CONNECT_TIMEOUT = "20s"


def import_distributed():
    """``distributed``, or the usage error that says how to install it."""
    try:
        import distributed
    except ImportError:
        raise BatchUsageError(INSTALL_HINT) from None
    return distributed


def check_usable():
    """Dask importable, outside Blender's binary (whose Python cannot start
    Dask's worker processes): else a usage error, before any file."""
    from .reading import in_blender_binary

    if in_blender_binary():
        raise BatchUsageError(
            "--executor dask runs in Python, not inside Blender's binary: "
            "python -m blender_addon.cli roughness ... --executor dask"
        )
    import_distributed()


def scheduler_address(address: Optional[str], environ=None) -> Optional[str]:
    """``--scheduler``, else ``DASK_SCHEDULER_ADDRESS``, else ``None`` (a
    local cluster)."""
    environ = os.environ if environ is None else environ
    address = address or environ.get(ENV_ADDRESS, "").strip()
    return address or None


# ---------------------------------------------------------------------------
# The worker's side


def _cancelled(worker, key) -> bool:
    """Whether the client let go of this task (cancelled, or gone).  The
    worker's task state is not a public API: if it moves, tasks just run to
    their end, as Dask's own do."""
    try:
        ts = worker.state.tasks.get(key)
        return ts is None or ts.state in ("cancelled", "released", "forgotten")
    except Exception:
        return False


def run_file_task(job: dict, opts: dict, topic: str):
    """One input file, on a Dask worker: its rows, or ``None`` when the task
    was cancelled (and its outputs taken back)."""
    from distributed import get_worker
    from distributed.worker import thread_state

    from .pipeline import process_file
    from .schedulers import clean_for_json

    # One file per worker thread: the core must not fork a pool of its own
    # from inside a worker (read at each computation, so set here).
    os.environ["ROUGHNESS_THREADS"] = "1"
    worker = get_worker()
    key = getattr(thread_state, "key", None)
    # Paths as bytes: a name that is not UTF-8 must not break msgpack.
    worker.log_event(topic, {"key": key, "pid": os.getpid()})

    def wrote(path):
        worker.log_event(topic, {"key": key, "wrote": os.fsencode(path)})
        if _cancelled(worker, key):
            raise Interrupted(signal.SIGINT)

    try:
        rows = process_file(FileJob(**job), Options.from_dict(opts), Journal(wrote))
    except Interrupted:
        return None
    return clean_for_json(rows)


# ---------------------------------------------------------------------------
# The client's side


def _failed(job: FileJob, message):
    return [{"file": job.display, "object": "", "status": "failed", "message": message}]


def _error_rows(job: FileJob, exc, distributed):
    if isinstance(exc, distributed.KilledWorker):
        return _failed(
            job,
            "every Dask worker that ran this file died (%d attempt%s, the last on "
            "%s): killed or out of memory; see the workers' logs"
            % (
                exc.allowed_failures + 1,
                "" if exc.allowed_failures == 0 else "s",
                getattr(exc.last_worker, "address", exc.last_worker),
            ),
        )
    if isinstance(exc, (ImportError, AttributeError)):
        return _failed(
            job,
            "the Dask worker cannot run the batch (%s: %s): install this project "
            "on the workers (pip install . in the project's folder, on each worker)" % (type(exc).__name__, exc),
        )
    return _failed(job, "the Dask task failed: %s: %s" % (type(exc).__name__, exc))


class DaskExecutor:
    """A client of a Dask cluster (one started here, or at an address) that
    runs the files; open it before the first file, so that a scheduler that
    cannot be reached is a usage error."""

    def __init__(self, address: Optional[str], n_workers: int):
        self.distributed = import_distributed()
        self.address = scheduler_address(address)
        self.cluster = None
        self.client = None
        try:
            if self.address is None:
                self.cluster = self.distributed.LocalCluster(
                    n_workers=max(1, int(n_workers)),
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    env={"ROUGHNESS_THREADS": "1"},
                )
                self.client = self.distributed.Client(self.cluster)
            else:
                self.client = self.distributed.Client(self.address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            self.close()
            where = "at %s" % self.address if self.address else "on this machine"
            raise BatchUsageError(
                "cannot start the Dask client %s: %s"
                % (where, str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
            ) from None

    def describe(self):
        n = len(self.client.scheduler_info(n_workers=-1).get("workers", {}))
        if self.cluster is not None:
            return "Dask, a local cluster of %d worker process%s" % (n, "" if n == 1 else "es")
        return "Dask, scheduler %s (%d worker%s now)" % (self.address, n, "" if n == 1 else "s")

    def close(self):
        for thing in (self.client, self.cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # closing what may be dead already
                    pass
        self.client = self.cluster = None

    # -- running ------------------------------------------------------------

    def run(self, jobs: List[FileJob], opts: Options, on_done: Callable):
        """Each file one task, the largest first; ``on_done(job, rows)`` in
        this thread as they end.  An interrupt cancels the rest and goes on
        up (to :func:`~.run.run_batch`, which writes the summary)."""
        d = self.distributed
        topic = "roughness-" + uuid.uuid4().hex
        opts_dict = dict(opts.to_dict(), isolate_blend=True)
        by_key: Dict[str, FileJob] = {}
        futures = []
        for k, job in enumerate(sorted(jobs, key=lambda j: -j.size)):
            key = "roughness-%s-%d" % (topic[-8:], k)
            by_key[key] = job
            futures.append(
                self.client.submit(run_file_task, job.__dict__.copy(), opts_dict, topic, key=key, pure=False)
            )
        reported: Set[str] = set()
        failed_keys: Set[str] = set()

        def report(fut):
            job = by_key[fut.key]
            reported.add(fut.key)
            if fut.status == "finished":
                rows = fut.result()
                if rows is None:  # cancelled on the worker
                    failed_keys.add(fut.key)
                    return
            elif fut.status == "cancelled":
                failed_keys.add(fut.key)
                rows = _failed(job, "the Dask task was cancelled on the cluster")
            else:
                failed_keys.add(fut.key)
                rows = _error_rows(job, fut.exception(), d)
            on_done(job, rows)

        try:
            for fut in d.as_completed(futures):
                report(fut)
        except BaseException:
            # Interrupted: the remaining tasks go, and a task that ended
            # meanwhile is reported as what it is.
            self.client.cancel([f for f in futures if not f.done()], force=True)
            for fut in futures:
                if fut.key not in reported and fut.done() and fut.status == "finished":
                    try:
                        report(fut)
                    except Exception:  # its worker is gone
                        pass
            failed_keys.update(k for k in by_key if k not in reported)
            killed = self._kill_local_workers() if self.cluster is not None else False
            self._clean_up(topic, failed_keys, opts.output_dir, all_dead=killed)
            raise
        self._clean_up(topic, failed_keys, opts.output_dir)

    def _kill_local_workers(self):
        """SIGKILL the worker processes of our own cluster: a nanny would
        wait for the running task to end."""
        try:
            pids = set(self.client.run(os.getpid, wait=True).values())
        except Exception:
            pids = set()
        import logging

        from distributed.core import Status

        # Their nannies must not start new ones, nor warn that they died.
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        for w in list(getattr(self.cluster, "workers", {}).values()):
            try:
                w.status = Status.closing_gracefully
            except Exception:
                pass
            pid = getattr(getattr(getattr(w, "process", None), "process", None), "pid", None)
            if pid:
                pids.add(pid)
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        for pid in pids:
            # Our children: reaped here, or they stay zombies once we exit.
            try:
                os.waitpid(pid, 0)
            except (ChildProcessError, OSError):
                pass
        return True

    def _clean_up(self, topic, failed_keys: Set[str], output_dir, all_dead=False):
        """Take back the outputs renamed for the files that did not succeed,
        and remove the temporaries of the workers that died."""
        try:
            events = self.client.get_events(topic)
        except Exception:
            events = ()
        pids: Set[int] = set()
        for _, msg in events:
            if not isinstance(msg, dict):
                continue
            if "pid" in msg:
                pids.add(int(msg["pid"]))
            if "wrote" in msg and msg.get("key") in failed_keys:
                remove_all([os.fsdecode(msg["wrote"])])
        alive = set() if all_dead else self._worker_pids()
        dead = pids - alive if alive is not None else set()
        if dead:
            remove_temporaries(output_dir, dead)

    def _worker_pids(self) -> Optional[Set[int]]:
        try:
            return set(self.client.run(os.getpid, wait=True).values())
        except Exception:
            # Not knowing which live, none is taken for dead: a temporary may
            # stay (a later run removes those of processes that are gone).
            return None
