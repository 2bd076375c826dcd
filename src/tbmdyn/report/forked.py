"""A part of the report computed in a forked child process while the parent goes on.

The report's time response (the simulation, its figures and CSVs, the loads-and-life section and
the rows of the paper comparison that need it) depends on the modal analysis only, and its
modules (:mod:`scipy.signal`, the response figures) are not needed by the sections before it.
:class:`Forked` runs such a part in a child forked from the parent, which imports and computes it
on the second core while the parent imports and draws the modal, Campbell and frequency
sections: on two cores the parent's start-up (about 2.5 s of imports, one core idle) is no
longer spent alone. The child writes its files into the same staging folder and sends back
the part's value (HTML, warnings, a table) through a pipe, pickled.

A child that fails or is killed (any exception, including bad input) leaves no value: the
parent then computes the part itself, as a serial run does, so the files, the page and the
errors raised are the same either way. Without ``os.fork`` or with one core the part is computed
in place when its value is asked for.

The parent's objects are frozen out of the child's garbage collector's sight
(:func:`gc.freeze` for the fork, undone right after in the parent), as
:mod:`tbmdyn.report.figure_jobs` does: a collection in the child would otherwise walk, and copy
page by page, the parent's heap.
"""

from __future__ import annotations

import gc
import os
import pickle
import select
import signal
import sys
from collections.abc import Callable
from typing import Generic, TypeVar

from tbmdyn.report.children import end_with_parent
from tbmdyn.report.figure_jobs import usable_cores

__all__ = ["Forked"]

T = TypeVar("T")

WAIT_POLL_S = 0.05
"""Seconds between two calls of :meth:`Forked.result`'s ``while_waiting`` while the child computes."""


def _unpickled(data: bytes):
    """``pickle.loads(data)`` with the garbage collector paused: a value of many objects (the
    time part's figures: 13 MB) otherwise sets off collections of the parent's whole heap while
    it is built (0.6 s measured for the default report, against 0.1 s paused)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        return pickle.loads(data)
    finally:
        if enabled:
            gc.enable()


class Forked(Generic[T]):
    """``work()`` started now in a forked child; :meth:`result` returns its value.

    Parameters
    ----------
    work : callable
        The part to compute: no arguments, returns a picklable value. It must not depend on what
        the parent does after the fork (the child sees the parent's state at the fork).
    parallel : bool
        False: no child; :meth:`result` computes ``work()`` in place.
    """

    def __init__(self, work: Callable[[], T], *, parallel: bool = True):
        self._work = work
        self._pid: int | None = None
        self._fd = -1
        if parallel and hasattr(os, "fork") and usable_cores() > 1:
            self._start()

    @property
    def forked(self) -> bool:
        """A child is computing the part (until :meth:`result` or :meth:`abandon`)."""
        return self._pid is not None

    def _start(self) -> None:
        read_fd, write_fd = os.pipe()
        parent = os.getpid()
        gc.freeze()  # the parent's objects out of the child's collector's sight
        pid = os.fork()
        if pid == 0:  # the child: compute, send, and leave without the parent's cleanup
            code = 1
            try:
                end_with_parent(parent)  # a parent killed outright cannot kill this child
                os.close(read_fd)
                signal.signal(signal.SIGINT, signal.SIG_DFL)  # an interrupt ends the child; the parent decides
                # nothing for the terminal: a progress display's proxy (or its lock, held by a
                # thread of the parent at the fork) must not be touched by a warning printed here
                sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (ends with the child)
                payload = pickle.dumps(self._work(), protocol=pickle.HIGHEST_PROTOCOL)
                with os.fdopen(write_fd, "wb") as pipe:
                    pipe.write(payload)
                code = 0
            finally:
                os._exit(code)
        gc.unfreeze()
        os.close(write_fd)
        self._pid, self._fd = pid, read_fd

    def _receive(self, while_waiting: Callable[[], None] | None) -> bytes | None:
        """The child's pickled value, or None when it failed; the child collected. An interrupt
        while waiting leaves the child to :meth:`abandon`."""
        chunks = []
        while True:  # until the child closes its end (or dies)
            if while_waiting is not None and not select.select([self._fd], [], [], WAIT_POLL_S)[0]:
                while_waiting()
                continue
            chunk = os.read(self._fd, 1 << 20)
            if not chunk:
                break
            chunks.append(chunk)
        data = b"".join(chunks)
        _, status = os.waitpid(self._pid, 0)
        self._close()
        return data if os.waitstatus_to_exitcode(status) == 0 and data else None

    def _close(self) -> None:
        self._pid = None
        os.close(self._fd)

    def result(self, while_waiting: Callable[[], None] | None = None) -> T:
        """The part's value: the child's, or computed here (no child, or the child failed).
        ``while_waiting`` is called every :data:`WAIT_POLL_S` s until the child's value comes (the
        report's figure children are tended meanwhile)."""
        if self._pid is not None:
            data = self._receive(while_waiting)
            if data is not None:
                return _unpickled(data)
        return self._work()

    def abandon(self) -> None:
        """Stop the child (the report is being abandoned): kill and collect it."""
        if self._pid is None:
            return
        try:
            os.kill(self._pid, signal.SIGKILL)
            os.waitpid(self._pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
        self._close()
