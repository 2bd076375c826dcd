"""Stages of a report run: a progress bar on a terminal, silence elsewhere."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence

__all__ = ["NullStages", "Stages", "stage_count", "terminal_progress"]

Stages = Callable[[str], contextlib.AbstractContextManager]
"""A stage reporter: called with a stage's name, a context manager around the stage."""


class NullStages:
    """A stage reporter that reports nothing."""

    def __call__(self, name: str) -> contextlib.AbstractContextManager[None]:
        return contextlib.nullcontext()


class _RichStages:
    def __init__(self, progress, task):
        self._progress, self._task = progress, task

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        self._progress.update(self._task, description=name)
        try:
            yield
        finally:
            self._progress.advance(self._task)


@contextlib.contextmanager
def terminal_progress(total: int) -> Iterator[Callable[[str], contextlib.AbstractContextManager]]:
    """A stage reporter: a rich progress bar on stderr when it is a terminal, else silent."""
    from rich.console import Console

    console = Console(stderr=True)
    if not console.is_terminal:
        yield NullStages()
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    with Progress(SpinnerColumn(), TextColumn("report: {task.description:<28}"), BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), console=console,
                  transient=True) as progress:
        task = progress.add_task("starting", total=total)
        yield _RichStages(progress, task)


def stage_count(studies: bool, export: Sequence[str], measured: bool = False, events: bool = False) -> int:
    """The number of stages :func:`tbmdyn.report.write_report` reports with these options."""
    return 8 + int(studies) + int(bool(export)) + int(measured) + int(events)
