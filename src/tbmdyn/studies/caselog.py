"""The sweep store's case log: one appended line per finished case, so a case costs the same to
store whether it is the 100th or the 100,000th.

The NetCDF store (:mod:`tbmdyn.studies.store`) is written whole only when a sweep starts, every
so often while it runs (:data:`CONSOLIDATE_S`, at most a few per cent of the run) and when it
ends; between two such writes each finished case is one JSON line appended to the log
``.STORE.nc.cases`` beside the store, with one ``write`` system call on a descriptor opened with
``O_APPEND`` (a kill at any instant leaves the line whole or absent: a torn last line, e.g. of a
full disk, is skipped on reading).

The first line of the log names the store generation it belongs to: the ``case_log`` attribute
of the NetCDF file written just before it. A reader applies the log only to that generation, so a
log left over from an older store (a crash between the two writes) is never applied to a newer
one. The order of a consolidation is: the new NetCDF file (holding every case of the log), then a
new empty log naming it; the log is removed once the final NetCDF file is written.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tbmdyn.errors import InputError
from tbmdyn.files import disk_full, write_text_atomic

__all__ = ["CONSOLIDATE_S", "LOG_FORMAT", "CaseLog", "case_record", "case_records", "log_path", "new_token", "read_log"]

LOG_FORMAT = 1
CONSOLIDATE_S = 30.0
"""Least time between two whole writes of the NetCDF store while a sweep runs, s (the writes also
stay below 5 % of the run: the interval grows to 20 times the last write's cost)."""


def log_path(store: str | Path) -> Path:
    """The case log beside ``store`` (named after the resolved path, as the lock is)."""
    target = Path(store).resolve()
    return target.with_name(f".{target.name}.cases")


def new_token() -> str:
    """A fresh store generation name (random hex)."""
    return secrets.token_hex(8)


def _header(token: str) -> str:
    return json.dumps({"tbmdyn_case_log": LOG_FORMAT, "store": token}) + "\n"


class CaseLog:
    """The open case log of one store generation (``token``); :meth:`append` one case at a time."""

    def __init__(self, store: str | Path, token: str) -> None:
        self.path = log_path(store)
        self.token = token
        write_text_atomic(self.path, _header(token), key="store")
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    def append(self, record: dict[str, Any]) -> None:
        """Append one finished case (one line, one ``write``); a full disk is an InputError."""
        self.append_many([record])

    def append_many(self, records: Sequence[dict[str, Any]]) -> None:
        """Append finished cases, one line each, in one ``write``; a full disk is an InputError."""
        if self._fd is None:
            raise ValueError("the case log is closed")
        line = "".join(json.dumps(r, separators=(",", ":")) + "\n" for r in records).encode()
        try:
            written = os.write(self._fd, line)
        except OSError as exc:
            if disk_full(exc):
                raise InputError("disk full while storing a case; the store keeps the cases before it (free some "
                                 "space and rerun to resume)", source=str(self.path), key="store") from None
            raise
        if written != len(line):
            raise InputError("disk full while storing a case (short write); rerun to resume", source=str(self.path),
                             key="store")

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def remove(self) -> None:
        """Close and delete the log (its cases are in the NetCDF store now)."""
        self.close()
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def read_log(store: str | Path, token: str | None) -> list[dict[str, Any]]:
    """The case records of the log beside ``store`` that belong to generation ``token``, in the
    order written (a later record of a case replaces an earlier one); none if there is no log, it
    names another generation, or ``token`` is None."""
    path = log_path(store)
    if token is None or not path.exists():
        return []
    try:
        lines = path.read_bytes().split(b"\n")
    except OSError:
        return []
    try:
        head = json.loads(lines[0])
    except ValueError:
        return []
    if not isinstance(head, dict) or head.get("store") != token:
        return []
    return case_records(lines[1:-1])  # the last piece follows the last newline: empty, or a torn line


def case_records(lines: Sequence[str]) -> list[dict[str, Any]]:
    """The case records among ``lines`` of a log (JSON objects with an ``"i"``); others are skipped."""
    out = []
    for raw in lines:
        try:
            rec = json.loads(raw)
        except ValueError:
            continue
        if isinstance(rec, dict) and "i" in rec:
            out.append(rec)
    return out


def case_record(index: int, key: str, status: str, error: str, worker: str, elapsed_s: float, run: int,
                values: Sequence[float]) -> dict[str, Any]:
    """One log line: the case's index and key, its status and its metric values in store order."""
    return {"i": int(index), "k": key, "s": status, "e": error, "w": worker, "t": float(elapsed_s), "r": int(run),
            "v": [float(v) for v in values]}
