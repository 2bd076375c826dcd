"""The report folder: check the target, write into a staging folder beside it, swap into place.

Everything is written into a temporary sibling directory ``.DIR.<pid>.<random>.partial`` which is
renamed to ``DIR`` only when complete (an earlier report there is moved aside first and deleted
after). An interrupted run leaves the earlier report untouched and no half-written one; the
folders of a killed run (its process gone) are removed by the next run on the same target. ``DIR``
must be new, empty, or an earlier tbmdyn report (it carries :data:`REPORT_MARKER`): a report
never deletes a folder it did not write.

Errors name the library's parameter ``out_dir`` (:class:`~tbmdyn.errors.InputError` ``key``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from tbmdyn.errors import InputError
from tbmdyn.files import check_interrupt, deferred_signals, remove_stale, temp_prefix

__all__ = ["REPORT_MARKER", "check_target", "staging_dir", "swap_into_place"]

KEY = "out_dir"
"""The parameter of :func:`tbmdyn.report.write_report` that errors about the folder name."""

REPORT_MARKER = ".tbmdyn-report"
"""File in every report folder; only a folder carrying it (or an empty one) is replaced."""


def check_target(out_dir: str | Path) -> Path:
    """The absolute report folder; refuse files and folders that are not ours."""
    target = Path(os.path.realpath(Path(out_dir).expanduser()))  # a symlink: its target
    if target.exists() and not target.is_dir():
        raise InputError("exists and is not a directory", source=str(out_dir), key=KEY)
    if target.is_dir():
        try:
            entries = os.listdir(target)
        except OSError as exc:
            raise InputError(f"cannot read directory ({exc.strerror})", source=str(out_dir),
                             key=KEY) from None
        if entries and REPORT_MARKER not in entries:
            raise InputError("directory is not empty and holds no tbmdyn report (choose a new "
                             "or empty directory)", source=str(out_dir), key=KEY)
    parent = target.parent
    remove_stale(target, ".partial")  # left by a killed run: removed before any work
    remove_stale(target, ".old")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create directory ({exc.strerror or exc})", source=str(out_dir),
                         key=KEY) from None
    if not parent.is_dir():
        raise InputError("parent is not a directory", source=str(out_dir), key=KEY)
    return target


def staging_dir(target: Path) -> Path:
    """A new, empty ``.NAME.<random>.partial`` folder beside ``target`` (mode as a mkdir would)."""
    remove_stale(target, ".partial")  # left by a killed run
    remove_stale(target, ".old")
    tmp: Path | None = None
    try:
        with deferred_signals():  # an interrupt in here is raised after `tmp` is set, below
            try:
                tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(target), suffix=".partial",
                                            dir=target.parent))
            except OSError as exc:
                raise InputError(f"cannot write here ({exc.strerror or exc})", source=str(target),
                                 key=KEY) from None
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o777 & ~umask)
    except BaseException:  # an interrupt before the caller holds the folder: it is not left behind
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    return tmp


def swap_into_place(staging: Path, target: Path) -> None:
    """Rename the finished ``staging`` folder to ``target`` (an earlier report moved aside)."""
    check_interrupt()
    with deferred_signals():
        _swap(staging, target)


def _swap(staging: Path, target: Path) -> None:
    if not target.exists():
        os.rename(staging, target)
        return
    old = Path(tempfile.mkdtemp(prefix=temp_prefix(target), suffix=".old", dir=target.parent))
    os.rmdir(old)
    os.rename(target, old)
    try:
        os.rename(staging, target)
    except OSError:
        os.rename(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


# --- results of a run ---------------------------------------------------------------------
