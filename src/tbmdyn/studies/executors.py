"""Where sweep tasks run: worker processes on this machine, or a Dask cluster.

Each executor takes a task function and its payloads and returns an iterator over the results as
they finish. The task must be importable by the workers and must not raise (a sweep's task
returns its failures as results); a task that a Dask cluster could not run at all comes back as
``on_error(payload, exc)``.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from tbmdyn.errors import InputError, one_line
from tbmdyn.runtime import one_blas_thread, single_thread_blas

__all__ = ["exit_with_parent", "in_one_blas_thread", "iter_dask", "iter_processes", "mp_context", "process_map",
           "task_key", "worker_init"]

Payload = dict[str, Any]
Task = Callable[[Payload], Any]


def mp_context():
    """``fork`` where the platform has it: workers start fast and a calling script needs no
    ``if __name__ == "__main__"`` guard (the pool is started before any thread of ours)."""
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def exit_with_parent(parent_pid: int) -> None:
    """Worker initializer: end this worker when the sweep process dies (killed, crashed).

    A pool worker blocked on its task queue would otherwise live on as an orphan. Linux:
    ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; everywhere: a thread that checks the parent's pid.
    """
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=watch, name="tbmdyn-parent-watch", daemon=True).start()


def worker_init(parent_pid: int) -> None:
    """Initializer of a pool worker: one BLAS thread (:mod:`tbmdyn.runtime`), ends with its parent."""
    single_thread_blas()
    exit_with_parent(parent_pid)


def in_one_blas_thread(task: Task, payload: Payload) -> Any:
    """``task(payload)`` in a process whose BLAS runs one thread (a Dask worker's task)."""
    single_thread_blas()
    return task(payload)


def _pool(jobs: int):
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=jobs, mp_context=mp_context(), initializer=worker_init,
                               initargs=(os.getpid(),))


def iter_processes(task: Task, payloads: Sequence[Payload], jobs: int) -> Iterator[Any]:
    """Submit every payload to a pool of ``jobs`` worker processes now; results as they finish.

    On normal completion the pool is shut down and its workers have exited before the iterator
    ends; interrupted (an exception, or the iterator closed early), it does not wait for the
    cases in flight.
    """
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    pool = _pool(jobs)
    futures = [pool.submit(task, p) for p in payloads]

    def results() -> Iterator[Any]:
        try:
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    raise RuntimeError("a worker process died; the finished cases are stored, run the same "
                                       "command again to resume") from None
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)  # interrupted: do not wait for cases in flight
            raise
        pool.shutdown(wait=True)  # every case is back: the workers exit now, before the caller goes on

    return results()


def process_map(fn: Callable[..., Any], args: Sequence[tuple[Any, ...]], jobs: int) -> list[Any]:
    """``[fn(*a) for a in args]``, in ``jobs`` worker processes when there is more than one."""
    if jobs <= 1 or len(args) <= 1:
        with one_blas_thread():
            return [fn(*a) for a in args]
    with _pool(min(jobs, len(args))) as pool:
        return [f.result() for f in [pool.submit(fn, *a) for a in args]]


def iter_dask(task: Task, payloads: Sequence[Payload], *, scheduler: str | None, workers: int | None,
              key: Callable[[Payload], str], on_error: Callable[[Payload, BaseException], Any]) -> Iterator[Any]:
    """Submit every payload to a Dask cluster (an existing one at ``scheduler``, else a local one
    of ``workers`` processes); results as they finish. ``key`` names each task."""
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        if Path(scheduler).is_file():
            client = Client(scheduler_file=scheduler, timeout="20s")
        else:
            try:
                client = Client(scheduler, timeout="20s")
            except OSError as exc:
                raise InputError(f"cannot reach the Dask scheduler ({one_line(exc)})", source="scheduler",
                                 key=scheduler) from None
    else:
        cluster = LocalCluster(n_workers=int(workers or 1), threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        futures = [client.submit(in_one_blas_thread, task, p, key=key(p), pure=False) for p in payloads]
    except BaseException:
        client.close()
        if cluster is not None:
            cluster.close()
        raise

    def results() -> Iterator[Any]:
        try:
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except Exception as exc:  # e.g. a task whose workers kept dying
                    yield on_error(payloads[futures.index(fut)], exc)
        finally:
            for fut in futures:
                fut.cancel()
            client.close()
            if cluster is not None:
                cluster.close()

    return results()


def task_key(prefix: str, *parts: object) -> str:
    """A Dask task key from readable parts and a short hash of the last one."""
    *head, last = parts
    digest = hashlib.sha1(str(last).encode()).hexdigest()[:10]
    return "-".join([prefix, *(str(p) for p in head), digest])
