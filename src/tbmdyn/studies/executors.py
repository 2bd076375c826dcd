"""Where sweep tasks run: worker processes on this machine, or a Dask cluster.

Each executor takes a task function and its payloads and returns an iterator over the results as
they finish. The task must be importable by the workers and must not raise (a sweep's task
returns its failures as results); a task that a Dask cluster could not run at all comes back as
``on_error(payload, exc)``.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from tbmdyn.errors import InputError, one_line
from tbmdyn.files import deferred_signals, interrupt_pending, read_input_text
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
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the sweep process's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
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
            _stop(pool)  # interrupted: do not wait for cases in flight
            raise
        pool.shutdown(wait=True)  # every case is back: the workers exit now, before the caller goes on

    return results()


def _stop(pool) -> None:
    """Shut ``pool`` down at once: cancel the queued cases, end the workers running one."""
    import multiprocessing

    pool.shutdown(wait=False, cancel_futures=True)
    for child in multiprocessing.active_children():
        child.terminate()
    for child in multiprocessing.active_children():
        child.join(timeout=2)
        if child.is_alive():
            child.kill()


def process_map(fn: Callable[..., Any], args: Sequence[tuple[Any, ...]], jobs: int) -> list[Any]:
    """``[fn(*a) for a in args]``, in ``jobs`` worker processes when there is more than one."""
    if jobs <= 1 or len(args) <= 1:
        with one_blas_thread():
            return [fn(*a) for a in args]
    with _pool(min(jobs, len(args))) as pool:
        return [f.result() for f in [pool.submit(fn, *a) for a in args]]


DASK_TIMEOUT_ENV = "TBMDYN_DASK_TIMEOUT"
"""Seconds a Dask cluster may have no worker (never started, or all lost) before the sweep ends
with one line (default :data:`DASK_TIMEOUT`); also the connection timeout."""
DASK_TIMEOUT = 60.0
POLL_S = 0.05
"""s between two looks for finished Dask tasks when none was ready."""


def _dask_timeout() -> float:
    try:
        value = float(os.environ.get(DASK_TIMEOUT_ENV, "") or DASK_TIMEOUT)
    except ValueError:
        return DASK_TIMEOUT
    return value if value > 0 else DASK_TIMEOUT


def _quiet_dask_logs() -> None:
    import logging
    import warnings

    warnings.filterwarnings("ignore", module=r"distributed(\..*)?$")
    prefixes = ("distributed", "tornado", "asyncio", "bokeh")
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] in prefixes]
    for name in {*prefixes, *names}:
        logging.getLogger(name).setLevel(logging.CRITICAL + 10)  # one line is the sweep's to say


def _connect(scheduler: str, timeout: float):
    """A client of the cluster at ``scheduler`` (address or scheduler JSON file); bad -> InputError."""
    from distributed import Client

    try:
        if Path(scheduler).is_file():
            address = _address_in(scheduler)
            return Client(address, timeout=f"{timeout}s", set_as_default=False)
        if Path(scheduler).suffix.lower() == ".json" or ("://" not in scheduler and ":" not in scheduler):
            raise InputError("is neither a scheduler file nor an address (tcp://HOST:PORT)", key="scheduler")
        return Client(scheduler, timeout=f"{timeout}s", set_as_default=False)
    except InputError as exc:
        raise InputError(exc.reason, source=scheduler, key="scheduler") from None
    except Exception as exc:  # bad JSON, unreachable host, malformed address
        raise InputError(f"cannot reach the Dask scheduler ({one_line(exc)[:160]})", source=scheduler,
                         key="scheduler") from None


def _address_in(scheduler_file: str) -> str:
    """The scheduler address of a Dask scheduler JSON file; a bad file -> InputError."""
    import json

    try:
        info = json.loads(read_input_text(scheduler_file, "scheduler file"))
    except json.JSONDecodeError as exc:
        raise InputError(f"not a Dask scheduler file (not JSON: {exc.msg})", key="scheduler") from None
    address = info.get("address") if isinstance(info, dict) else None
    if not isinstance(address, str) or "://" not in address:
        raise InputError("not a Dask scheduler file (no scheduler address in it)", key="scheduler")
    return address


def _close(client, cluster) -> None:
    for thing in (client, cluster):
        if thing is None:
            continue
        with contextlib.suppress(BaseException):  # a scheduler already gone: nothing left to close
            thing.close(timeout=5)


def iter_dask(task: Task, payloads: Sequence[Payload], *, scheduler: str | None, workers: int | None,
              key: Callable[[Payload], str], on_error: Callable[[Payload, BaseException], Any]) -> Iterator[Any]:
    """Submit every payload to a Dask cluster (an existing one at ``scheduler``, else a local one
    of ``workers`` processes); results as they finish. ``key`` names each task.

    A cluster without a worker for :func:`_dask_timeout` seconds (it never started one, or lost
    them all) or that lost its scheduler ends the iteration with a one-line RuntimeError; the
    results already yielded are the caller's. Results are unpickled: use a trusted cluster only.
    The client is not made the default one: writing the store (xarray) must not need the cluster."""
    import logging

    from distributed import LocalCluster

    _quiet_dask_logs()
    timeout = _dask_timeout()
    cluster = None
    if scheduler:
        client = _connect(scheduler, timeout)
    else:
        from distributed import Client

        with deferred_signals():  # an interrupt while the cluster starts: close it first, then stop
            cluster = LocalCluster(n_workers=int(workers or 1), threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.CRITICAL)
            try:
                client = Client(cluster, set_as_default=False)
            except BaseException:
                _close(None, cluster)
                raise
            if interrupt_pending():
                _close(client, cluster)
    try:
        futures = {client.submit(in_one_blas_thread, task, p, key=key(p), pure=False): p for p in payloads}
    except BaseException:
        _close(client, cluster)
        raise

    def lost(exc: BaseException | None = None) -> RuntimeError:
        why = f" ({one_line(exc)[:120]})" if exc is not None else ""
        return RuntimeError(f"lost the Dask scheduler{why}; the finished cases are stored, run the same command "
                            "again to resume")

    def results() -> Iterator[Any]:
        from distributed import as_completed

        ready = as_completed(list(futures), loop=client.loop)
        left = len(futures)
        idle_since = checked = time.monotonic()
        try:
            while left:
                got = False
                for fut in ready.next_batch(block=False):
                    if fut.status == "cancelled":
                        if client.status != "running":
                            raise lost()
                        value = on_error(futures[fut], RuntimeError("the task was cancelled"))
                    else:
                        try:
                            value = fut.result(timeout=min(timeout, 10.0))
                        except TimeoutError:  # its result was on a worker that is gone: computed again
                            ready.add(fut)
                            continue
                        except Exception as exc:  # e.g. a task whose workers kept dying
                            value = on_error(futures[fut], exc)
                    got = True
                    left -= 1
                    yield value
                if got:
                    idle_since = time.monotonic()
                    continue
                time.sleep(POLL_S)
                if client.status != "running" or client.scheduler_comm is None:
                    raise lost()
                if time.monotonic() < checked + 1.0:  # the scheduler asked about its workers once a second
                    continue
                checked = time.monotonic()
                try:
                    n_workers = len(client.scheduler_info().get("workers", {}))
                except Exception as exc:
                    raise lost(exc) from None
                if n_workers:
                    idle_since = time.monotonic()
                elif time.monotonic() - idle_since > timeout:
                    raise RuntimeError(f"the Dask cluster has had no worker for {timeout:g} s; the finished "
                                       f"cases are stored, run the same command again to resume (timeout: "
                                       f"{DASK_TIMEOUT_ENV})")
        except (RuntimeError, InputError):
            raise
        except Exception as exc:  # a comm error of a cluster that went away
            raise lost(exc) from None
        finally:
            for fut in futures:
                with contextlib.suppress(BaseException):
                    fut.cancel()
            _close(client, cluster)

    return results()


def task_key(prefix: str, *parts: object) -> str:
    """A Dask task key from readable parts and a short hash of the last one."""
    *head, last = parts
    digest = hashlib.sha1(str(last).encode()).hexdigest()[:10]
    return "-".join([prefix, *(str(p) for p in head), digest])
