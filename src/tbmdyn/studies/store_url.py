"""A sweep store at an fsspec URL (``s3://bucket/run/s.nc``, ``gs://``, ``memory://`` ...).

Object storage has no append, no rename and no lock, so the store there is three kinds of objects,
each written whole by one ``put`` (an object appears complete or not at all):

* the NetCDF store ``URL`` itself (NetCDF-3, the bytes of a local store), written whole when the
  sweep starts, every :data:`~tbmdyn.studies.caselog.CONSOLIDATE_S` or more, and at the end;
* the case log: for each batch of finished cases that reached the sweep process together (one
  Dask task's cases, or one case), one object ``.NAME.cases/TOKEN/NNNNNNNNNN.jsonl`` beside the
  store, where ``TOKEN`` is the store generation it belongs to (the ``case_log`` attribute); it is
  written before the sweep waits for the next result, so a kill loses only the cases in flight;
  a reader applies the objects of the current generation in order
  (:func:`tbmdyn.studies.store.open_store`);
* the lock ``.NAME.lock``: host, pid, a random owner id and the time of its last refresh
  (every :data:`LOCK_REFRESH_S` by a thread of the sweep). A sweep refuses a store whose lock was
  refreshed less than :data:`LOCK_STALE_S` ago, or that another sweep of this host still holds
  (the pid alive); a killed sweep's lock is taken over after that time. Taking the lock is a
  write and a read back, not an atomic operation: two sweeps started on the same URL within the
  same second may both go on (documented in docs/cluster.md); a sweep that finds the lock taken
  over by another one stops at its next whole write of the store with one line.

``file://`` URLs and plain paths are the local store of :mod:`tbmdyn.studies.store` (a POSIX lock,
appends, atomic renames): :func:`local_path` turns one into a path.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import secrets
import socket
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any

from tbmdyn.errors import InputError, one_line
from tbmdyn.studies.caselog import case_records

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["LOCK_REFRESH_S", "LOCK_STALE_S", "UrlStore", "is_url", "local_path"]

LOCK_REFRESH_S = 30.0
"""s between two refreshes of a running sweep's lock object."""
LOCK_STALE_S = 120.0
"""s after its last refresh from which a lock object counts as left by a dead sweep."""


def is_url(store: str | Path) -> bool:
    """True for a store given as an fsspec URL other than ``file://`` (``s3://``, ``memory://``)."""
    return isinstance(store, str) and "://" in store and not store.startswith("file://")


def local_path(store: str | Path) -> Path:
    """The local path of a plain path or a ``file://`` URL."""
    if isinstance(store, str) and store.startswith("file://"):
        return Path(store[len("file://"):])
    return Path(store)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class UrlStore:
    """The objects of one store at an fsspec ``url`` (the module docstring)."""

    def __init__(self, url: str) -> None:
        try:
            import fsspec

            self.fs, self.path = fsspec.core.url_to_fs(url)
        except (ImportError, ValueError) as exc:  # an unknown protocol, or its package missing
            raise InputError(f"cannot open this URL ({one_line(exc)[:160]})", source=url, key="store") from None
        self.url = url
        where = PurePosixPath(self.path)
        self.log_dir = str(where.with_name(f".{where.name}.cases"))
        self.lock_path = str(where.with_name(f".{where.name}.lock"))
        self.owner = secrets.token_hex(8)
        self._seq = 0
        self._token = ""

    def _fail(self, what: str, exc: BaseException) -> InputError:
        return InputError(f"{what} failed ({one_line(exc)[:160]}); the cases stored so far are kept, rerun to "
                          "resume", source=self.url, key="store")

    def _folder(self, path: str) -> None:
        """Make the folder ``path`` where the filesystem has folders (object stores: nothing to do)."""
        with contextlib.suppress(Exception):
            self.fs.makedirs(path, exist_ok=True)

    def exists(self) -> bool:
        return bool(self.fs.exists(self.path))

    def read(self) -> xr.Dataset:
        """The store's NetCDF object as a dataset (without its case log)."""
        import xarray as xr

        data = self.fs.cat_file(self.path)
        return xr.load_dataset(io.BytesIO(data), engine="scipy")

    def write_dataset(self, ds: xr.Dataset, token: str) -> None:
        """Put ``ds`` whole (a new generation ``token``), after checking the lock is still ours;
        the case-log objects of older generations are removed afterwards."""
        self.check_lock()
        data = bytes(ds.to_netcdf(engine="scipy", format="NETCDF3_64BIT"))
        try:
            self.fs.pipe_file(self.path, data)
        except Exception as exc:
            raise self._fail("writing the store", exc) from None
        self._token, self._seq = token, 0
        self._folder(f"{self.log_dir}/{token}")
        self._remove_logs(keep=token)  # their cases are in the object now (or were read by the resume)

    def append_many(self, records: Sequence[dict[str, Any]]) -> None:
        """Put one case-log object holding ``records`` (cases finished together)."""
        if not self._token:
            raise ValueError("write the store before recording cases")
        lines = "".join(json.dumps(r, separators=(",", ":")) + "\n" for r in records)
        name = f"{self.log_dir}/{self._token}/{self._seq:010d}.jsonl"
        try:
            self.fs.pipe_file(name, lines.encode())
        except Exception as exc:
            raise self._fail("storing a case", exc) from None
        self._seq += 1

    def close(self) -> None:
        """Nothing to close: each batch of the log is its own object."""

    def remove(self) -> None:
        """Remove every case-log object (the store holds every case)."""
        self._remove_logs(keep=None)

    def _remove_logs(self, keep: str | None) -> None:
        with contextlib.suppress(Exception):  # best effort: a reader ignores other generations
            for entry in self.fs.ls(self.log_dir, detail=False):
                if keep is None or PurePosixPath(entry).name != keep:
                    self.fs.rm(entry, recursive=True)

    def log_records(self, token: str | None) -> list[dict[str, Any]]:
        """The case records of generation ``token``, in the order written."""
        if not token:
            return []
        folder = f"{self.log_dir}/{token}"
        try:
            names = sorted(self.fs.ls(folder, detail=False))
        except (FileNotFoundError, OSError):
            return []
        out = []
        for name in names:
            try:
                text = self.fs.cat_file(name).decode()
            except (FileNotFoundError, OSError, UnicodeDecodeError):
                continue
            out.extend(case_records(text.splitlines()))
        return out

    # --- the lock object ---------------------------------------------------------------------

    def _lock_record(self) -> dict[str, Any] | None:
        try:
            rec = json.loads(self.fs.cat_file(self.lock_path))
        except (FileNotFoundError, OSError, ValueError):
            return None
        return rec if isinstance(rec, dict) else None

    def _put_lock(self) -> None:
        rec = {"owner": self.owner, "host": socket.gethostname(), "pid": os.getpid(), "time": time.time()}
        self.fs.pipe_file(self.lock_path, json.dumps(rec).encode())

    def _held_by_another(self, rec: dict[str, Any] | None) -> str:
        """Who holds the lock described by ``rec`` if it is not ours and not stale, else ''."""
        if rec is None or rec.get("owner") == self.owner:
            return ""
        host, pid, age = rec.get("host"), rec.get("pid"), time.time() - float(rec.get("time", 0.0))
        if host == socket.gethostname() and isinstance(pid, int):
            return f"{host}:{pid}" if _pid_alive(pid) and age < 10 * LOCK_STALE_S else ""
        return f"{host}:{pid}" if age < LOCK_STALE_S else ""

    def check_lock(self) -> None:
        """Refuse to write on when another sweep has taken the lock over."""
        rec = self._lock_record()
        if rec is not None and rec.get("owner") != self.owner:
            raise InputError(f"another sweep ({rec.get('host')}:{rec.get('pid')}) has taken this store over; this "
                             "one stops", source=self.url, key="store")

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the lock object for the whole sweep (refreshed by a thread), or refuse at once."""
        holder = self._held_by_another(self._lock_record())
        if holder:
            raise InputError(f"another sweep is writing this store ({holder}, lock object {self.lock_path}; "
                             f"taken over {LOCK_STALE_S:g} s after its last refresh)", source=self.url, key="store")
        try:
            self._folder(str(PurePosixPath(self.path).parent))
            self._put_lock()
            time.sleep(0.05)
            rec = self._lock_record()
        except Exception as exc:
            raise InputError(f"cannot write the lock object ({one_line(exc)[:160]})", source=self.url,
                             key="store") from None
        if rec is None or rec.get("owner") != self.owner:
            raise InputError("another sweep took this store's lock at the same moment", source=self.url,
                             key="store")
        stop = threading.Event()

        def refresh() -> None:
            while not stop.wait(LOCK_REFRESH_S):
                with contextlib.suppress(Exception):  # the next write checks the lock anyway
                    if (self._lock_record() or {}).get("owner") == self.owner:
                        self._put_lock()

        thread = threading.Thread(target=refresh, name="tbmdyn-store-lock", daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join(timeout=5)
            with contextlib.suppress(Exception):
                if (self._lock_record() or {}).get("owner") == self.owner:
                    self.fs.rm(self.lock_path)
