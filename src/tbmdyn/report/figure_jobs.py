"""Saving the report's figures in parallel: each figure's files (SVG; PNG on request) written by a forked child.

Drawing a figure's files (matplotlib's layout, text and rasterisation: most of a report's time)
needs nothing from the rest of the report, so :class:`FigureJobs` forks a child per figure that
writes its files exactly as :func:`tbmdyn.style.save_figure` writes them in the parent, while the
parent goes on with the next section. While the parent computes, ``workers - 1`` children run at
once (the parent keeps a core) and further figures wait in a queue instead of stopping the
parent; once it waits (:meth:`FigureJobs.wait`), ``workers`` children run (the cores this process
may use, at most 4). On two cores this overlaps the sections' computing with one child and ends
with two. A child that fails is redone in the parent, so the files are the same as a serial
run's. Without ``os.fork`` (or with one core) figures are saved in place.

The parent's objects are frozen out of the garbage collector's sight for each fork
(:func:`gc.freeze`, undone right after) and a child collects nothing (it lives for one figure):
a collection in the child would walk, and copy page by page, the parent's whole heap. Before the
first fork the parent draws one small figure (:func:`tbmdyn.style.warm_up_drawing`), so that no
child builds matplotlib's font and mathtext caches again. Measured on
the default report, alternating in one process: figure children 9.5-9.8 s of CPU against
10.3-10.5 s without, the parent 4.1-4.3 s against 5.2 s.
"""

from __future__ import annotations

import gc
import os
from collections.abc import Sequence
from pathlib import Path

from matplotlib.figure import Figure

from tbmdyn.report.children import end_with_parent
from tbmdyn.style import save_figure, warm_up_drawing

__all__ = ["FigureJobs", "HeldFigures", "usable_cores"]

_Job = tuple[Figure, Path, str, tuple[str, ...]]
"""A figure, its folder, its file stem and its formats."""


def usable_cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


class FigureJobs:
    """Figures being saved by child processes; :meth:`wait` before the folder is used."""

    def __init__(self, workers: int | None = None):
        self.workers = max(1, min(4, usable_cores() if workers is None else workers))
        self._running: dict[int, _Job] = {}
        self._pending: list[_Job] = []
        if self.parallel:
            warm_up_drawing()  # matplotlib's font and mathtext caches built once, inherited by every child

    @property
    def parallel(self) -> bool:
        return self.workers > 1 and hasattr(os, "fork")

    def save(self, fig: Figure, directory: Path, stem: str, formats: Sequence[str] = ("svg", "png")) -> None:
        """Write ``directory/stem.FMT`` for each of ``formats`` now, or in a child (done by :meth:`wait`)."""
        if not self.parallel:
            save_figure(fig, directory, stem, formats)
            return
        self._pending.append((fig, directory, stem, tuple(formats)))
        self._collect_finished()
        self._launch(self.workers - 1)  # the parent keeps one core while it computes

    def tend(self) -> None:
        """Collect the children that finished and start queued figures, one core kept for other
        work (called while the parent waits for a forked part of the report that holds a core)."""
        self._collect_finished()
        self._launch(self.workers - 1)

    def _launch(self, limit: int) -> None:
        while self._pending and len(self._running) < limit:
            job = self._pending.pop(0)
            parent = os.getpid()
            gc.freeze()  # the parent's objects out of the collector's sight: the child never scans them
            pid = os.fork()
            if pid == 0:  # the child: write the files and leave without running the parent's cleanup
                code = 1
                try:
                    end_with_parent(parent)  # a parent killed outright cannot kill this child
                    gc.disable()  # short-lived: its cycles go with it (no collection touching the parent's pages)
                    save_figure(*job)
                    code = 0
                finally:
                    os._exit(code)
            gc.unfreeze()
            self._running[pid] = job

    def _finished(self, pid: int, status: int) -> None:
        job = self._running.pop(pid)
        if os.waitstatus_to_exitcode(status) != 0:  # failed or killed: draw it here
            save_figure(*job)

    def _collect_finished(self) -> None:
        for pid in list(self._running):
            done, status = os.waitpid(pid, os.WNOHANG)  # only our own children: never another library's
            if done:
                self._finished(pid, status)

    def _reap_oldest(self) -> None:
        pid = next(iter(self._running))
        _, status = os.waitpid(pid, 0)
        self._finished(pid, status)

    def wait(self) -> None:
        """Wait for every child and queued figure; a failed figure is saved here (its error raised)."""
        while self._pending or self._running:
            self._launch(self.workers)  # the parent only waits now: every core draws
            self._reap_oldest()

    def abandon(self) -> None:
        """Stop the children (the report is being abandoned): kill and collect them; drop the queue."""
        self._pending.clear()
        for pid in list(self._running):
            try:
                os.kill(pid, 9)
                os.waitpid(pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
            self._running.pop(pid, None)


class HeldFigures:
    """Figures kept instead of saved, for another process to save: the report's forked
    time-response part (:mod:`tbmdyn.report.time_part`) hands its figures back with its value,
    and the report's :class:`FigureJobs` saves them beside its own, so that no figure is drawn
    serially in that part while the cores could draw it in parallel.

    A figure survives the pickling unchanged: its files saved after a round trip are the bytes
    of the files saved from the original (tests/test_report_forked.py).
    """

    def __init__(self) -> None:
        self.jobs: list[_Job] = []
        """The figures kept, in the order they were made: (figure, folder, file stem, formats)."""

    def save(self, fig: Figure, directory: Path, stem: str, formats: Sequence[str] = ("svg", "png")) -> None:
        """Keep ``fig`` to be saved as ``directory/stem.FMT`` for each of ``formats``."""
        self.jobs.append((fig, Path(directory), stem, tuple(formats)))

    def wait(self) -> None:
        """Nothing to wait for: the figures are saved by whoever takes :attr:`jobs`."""
