"""The two settings objects every many-machine run takes: what to run, and where.

:class:`RunSettings` (machine time, step, transient, seed) and :class:`Execution` (this process,
worker processes, or a Dask cluster) check themselves once, when made; :func:`tbmdyn.sweep`,
:func:`tbmdyn.run_study` and :func:`tbmdyn.optimize` take them instead of long keyword chains.
Their errors name the field (``duration``, ``jobs``); the command line shows its flags.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from tbmdyn.errors import InputError, check_seed

__all__ = ["DEFAULT_TRANSIENT", "Execution", "RunSettings"]

DEFAULT_TRANSIENT = 1.0
"""s of machine time skipped before time metrics are measured, unless set."""


def _positive(value: float | None, name: str) -> None:
    if value is not None and not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise InputError(f"must be a positive number of seconds, got {value!r}", key=name)


@dataclass(frozen=True)
class RunSettings:
    """What each case integrates.

    Parameters
    ----------
    duration : float, optional
        Machine time per case, s (None: the machine's ``solver.duration``).
    dt : float, optional
        Time step, s (None: the machine's ``solver.dt``).
    transient : float, optional
        Machine time skipped before time metrics are measured, s (None: 1 s).
    seed : int, optional
        Base load seed (None: the machine's ``loads.seed``); each case's own seed is derived from
        it (:func:`tbmdyn.studies.cases.case_seed`).

    Examples
    --------
    >>> from tbmdyn.studies import RunSettings
    >>> RunSettings(duration=4.0).transient_s
    1.0
    """

    duration: float | None = None
    dt: float | None = None
    transient: float | None = None
    seed: int | None = None

    def __post_init__(self) -> None:
        _positive(self.duration, "duration")
        _positive(self.dt, "dt")
        t = self.transient
        if t is not None and not (isinstance(t, int | float) and math.isfinite(t) and t >= 0):
            raise InputError(f"must be >= 0 s, got {t!r}", key="transient")
        check_seed(self.seed, key="seed")

    @property
    def transient_s(self) -> float:
        """The transient in seconds, the default filled in."""
        return float(DEFAULT_TRANSIENT if self.transient is None else self.transient)

    def check_window(self, machine_duration: float) -> None:
        """Refuse a transient that leaves no steady window in a run of the given duration."""
        duration = float(self.duration if self.duration is not None else machine_duration)
        if not self.transient_s < duration:
            raise InputError(f"the transient {self.transient_s:g} s must be shorter than the duration "
                             f"{duration:g} s", key="transient")


@dataclass(frozen=True)
class Execution:
    """Where the cases run.

    Parameters
    ----------
    jobs : int, optional
        Local worker processes (None: one per core; 1: this process, where cases that share
        their loads are integrated together).
    workers : int, optional
        Start a local Dask cluster of this many single-threaded worker processes.
    scheduler : str, optional
        Address (``tcp://host:8786``) or scheduler JSON file of an existing Dask cluster. Results
        come back pickled: use only a cluster you trust.
    progress : bool
        Show a progress bar on a terminal.

    Examples
    --------
    >>> from tbmdyn.studies import Execution
    >>> Execution(jobs=1).describe(cases=10)
    'this process'
    """

    jobs: int | None = None
    workers: int | None = None
    scheduler: str | None = None
    progress: bool = False

    def __post_init__(self) -> None:
        for name in ("jobs", "workers"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise InputError(f"needs at least 1, got {value!r}", key=name)
        if self.workers is not None and self.scheduler:
            raise InputError("give workers (a local cluster) or scheduler (an existing one), not both",
                             key="scheduler")

    @property
    def uses_dask(self) -> bool:
        """True when the cases run on a Dask cluster (a local one, or one at ``scheduler``)."""
        return bool(self.scheduler) or self.workers is not None

    def processes(self, cases: int) -> int:
        """Local worker processes for ``cases`` cases (1: this process)."""
        wanted = self.jobs if self.jobs is not None else (os.cpu_count() or 1)
        return max(1, min(int(wanted), cases or 1))

    def describe(self, cases: int) -> str:
        """Where ``cases`` cases run, in words."""
        if self.scheduler:
            return f"dask cluster at {self.scheduler}"
        if self.workers:
            return f"local dask cluster of {self.workers} workers"
        n = self.processes(cases)
        return "this process" if n == 1 else f"{n} local worker processes"
