"""The report's forked children end when their parent ends.

A child forked by the report (:mod:`tbmdyn.report.figure_jobs`: a figure's files;
:mod:`tbmdyn.report.forked`: the time-response part) works for seconds. When the parent is stopped
by a signal it can act on (an interrupt, SIGTERM), its clean-up kills the children. When it is
killed outright (SIGKILL, the out-of-memory killer), that clean-up never runs, and a child would go
on drawing into a folder nobody reads: holding a core, and keeping the run's process group alive
for as long as its work takes (seen: a killed ``tbmdyn report`` left a child drawing for more than
10 s on a busy machine).

:func:`end_with_parent`, called first in every child, starts a daemon thread that ends the child
with :data:`ORPHAN_EXIT` within :data:`POLL_S` of the parent's end. The parent's end is seen as a
change of the child's parent process id (an orphan is adopted by another process), which works
on every POSIX system, unlike Linux's parent-death signal (which also follows the forking thread,
not the process).
"""

from __future__ import annotations

import os
import threading
import time

__all__ = ["ORPHAN_EXIT", "POLL_S", "end_with_parent"]

POLL_S = 0.1
"""Seconds between two looks at the parent process id."""

ORPHAN_EXIT = 1
"""Exit status of a child that ended because its parent was gone (nobody reads it but the adopter)."""


def end_with_parent(parent_pid: int, poll_s: float = POLL_S) -> threading.Thread:
    """Start the thread that ends this process (``os._exit``) once ``parent_pid`` is no longer its
    parent; ``parent_pid`` is the parent's :func:`os.getpid` taken before the fork, so a parent
    that died before this call is seen at the first look."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(ORPHAN_EXIT)

    thread = threading.Thread(target=watch, name="tbmdyn-end-with-parent", daemon=True)
    thread.start()
    return thread
