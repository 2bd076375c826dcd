"""The sweep store: one NetCDF file that always holds every finished case.

NetCDF-3 64-bit offset, written by xarray's ``scipy`` engine (about 10 ms a write where h5netcdf
takes about 100 ms), whole and atomically (temporary file + rename) when a sweep starts, every
:data:`~tbmdyn.studies.caselog.CONSOLIDATE_S` or more while it runs, and when it ends; in between
each finished case is one line appended to the case log beside it (:mod:`tbmdyn.studies.caselog`),
so a case costs the same to store whatever the number of cases, and a kill loses nothing but the
cases in flight. :func:`open_store` reads the file and its log together: every case finished so
far, also while the sweep runs. Dimension ``case``; one
coordinate per varied parameter along ``case`` (numbers, or canonical TOML text for lists and
strings; named CF-safe, ``operation_speed_rpm``, the path in the ``parameter`` attribute, with
``units``); variables: one per metric (named CF-safe, e.g. ``rms_center_z``, the text in the
``metric`` attribute, NaN until done),
``status`` ("done", "failed", "pending"), ``error`` (one line), ``seed``, ``case_key`` (the case's
``PATH=VALUE`` overrides), ``elapsed_s``, ``worker`` and ``run`` (the run that computed it).
Attributes: ``tbmdyn_sweep`` (format version), ``settings`` and ``metrics`` (JSON), ``grid``
(JSON ``[[name, size], ...]`` when the cases form a Cartesian grid; see :func:`as_grid`),
``config`` (the base machine as TOML), ``runs`` and ``case_log`` (the generation its log names).
A lock file beside the store keeps two sweeps from writing it at once. The layout is documented in docs/formats.md.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tbmdyn.errors import InputError, one_line
from tbmdyn.files import atomic_path
from tbmdyn.studies.caselog import CONSOLIDATE_S, CaseLog, case_record, new_token, read_log
from tbmdyn.studies.cases import Case, toml_value
from tbmdyn.studies.metrics import Metric, cf_name
from tbmdyn.studies.store_url import UrlStore, is_url, local_path

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["STORE_FORMAT", "StoreTable", "apply_records", "as_grid", "grid_of", "open_store", "parameter_units",
           "store_lock", "store_variable"]

STORE_FORMAT = 2
"""2: CF-1.10, CF-safe variable names (1: variables named by the metric text and parameter path)."""
CF_CONVENTIONS = "CF-1.10"
UDUNITS = {"": "1", "-": "1", "deg": "degree", "rpm": "min-1"}
"""The parameter table's units that UDUNITS spells otherwise (``rpm``: revolutions per minute)."""
STATUS_ATTRS = {
    "status": {"long_name": "case status (done, failed or pending)"},
    "error": {"long_name": "one-line reason of a failure"},
    "seed": {"long_name": "load seed of the case", "units": "1"},
    "case_key": {"long_name": "the case's overrides PATH=VALUE joined by '; '"},
    "elapsed_s": {"long_name": "computing time of the case", "units": "s"},
    "worker": {"long_name": "host:pid of the process that computed the case"},
    "run": {"long_name": "run of the sweep that computed the case", "units": "1"},
}


def parameter_units(machine, names: Sequence[str]) -> dict[str, str]:
    """UDUNITS unit of each varied parameter (``mass-fraction``: 1), for the coordinates' ``units``."""
    from tbmdyn.machine.describe import parameter_rows

    table = {row.path: row.unit for row in parameter_rows(machine)}
    table["mass-fraction"] = ""
    return {n: UDUNITS.get(table[n], table[n]) for n in names if n in table}


def store_variable(ds: xr.Dataset, text: str) -> str:
    """The name of the variable holding metric or parameter ``text`` (its ``metric`` or
    ``parameter`` attribute; a version-1 store names it by the text itself)."""
    for name, var in ds.variables.items():
        if text in (var.attrs.get("metric"), var.attrs.get("parameter")):
            return str(name)
    if text in ds.variables:
        return text
    raise KeyError(f"no metric or parameter {text!r} in the store")


def coord_array(values: Sequence[Any]) -> np.ndarray:
    """A parameter's values as a coordinate: int64, float64, or canonical TOML text."""
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.int64)
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.float64)
    return np.array([v if isinstance(v, str) else toml_value(v) for v in values], dtype=str)


def grid_of(cases: Sequence[Case]) -> list[tuple[str, int]] | None:
    """``[(parameter, size), ...]`` when ``cases`` are a Cartesian grid in product order, else None."""
    if not cases or not cases[0].coords:
        return None
    names = [n for n, _ in cases[0].coords]
    levels = []
    for i in range(len(names)):
        levels.append(list(dict.fromkeys(toml_value(c.coords[i][1]) for c in cases)))
    if math.prod(len(lv) for lv in levels) != len(cases):
        return None
    expected = list(itertools.product(*levels))
    actual = [tuple(toml_value(v) for _, v in c.coords) for c in cases]
    return [(n, len(lv)) for n, lv in zip(names, levels, strict=True)] if expected == actual else None


@dataclass
class StoreTable:
    """In-memory state of the store: written whole by :meth:`write` and :meth:`finish`, one case at a
    time to the case log by :meth:`record`."""

    cases: list[Case]
    metrics: tuple[Metric, ...]
    seeds: list[int]
    attrs: dict[str, Any]
    status: list[str] = field(default_factory=list)
    error: list[str] = field(default_factory=list)
    worker: list[str] = field(default_factory=list)
    run: list[int] = field(default_factory=list)
    elapsed: list[float] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    """UDUNITS unit of each varied parameter (:func:`parameter_units`)."""
    token: str = ""
    """The generation of the last whole write (the ``case_log`` attribute; its log names it)."""
    log: CaseLog | UrlStore | None = field(default=None, repr=False)
    next_write: float = 0.0
    """``time.monotonic()`` after which :meth:`record` writes the store whole again."""

    def __post_init__(self) -> None:
        n = len(self.cases)
        names = [cf_name(m.text) for m in self.metrics]
        if self.cases:
            names += [cf_name(p) for p, _ in self.cases[0].coords]
        reserved = {"case", *STATUS_ATTRS}
        clash = sorted({x for x in names if names.count(x) > 1 or x in reserved})
        if clash:
            raise InputError(f"two metrics or parameters share the store variable name {clash[0]!r}", key="metrics")
        self.status = self.status or ["pending"] * n
        self.error = self.error or [""] * n
        self.worker = self.worker or [""] * n
        self.run = self.run or [0] * n
        self.elapsed = self.elapsed or [math.nan] * n
        self.values = self.values or {m.text: [math.nan] * n for m in self.metrics}

    def dataset(self) -> xr.Dataset:
        import xarray as xr

        n = len(self.cases)
        coords: dict[str, Any] = {"case": ("case", np.arange(n), {"long_name": "case number"})}
        names = [name for name, _ in self.cases[0].coords] if n else []
        for i, name in enumerate(names):
            values = coord_array([c.coords[i][1] for c in self.cases])
            attrs = {"long_name": name, "parameter": name}
            if values.dtype.kind in "if" and name in self.units:
                attrs["units"] = self.units[name]
            coords[cf_name(name)] = ("case", values, attrs)
        data = {
            m.name: ("case", np.array(self.values[m.text], dtype=np.float64),
                     {"metric": m.text, "long_name": m.text, "units": m.units})
            for m in self.metrics
        }
        data["status"] = ("case", np.array(self.status, dtype=str))
        data["error"] = ("case", np.array(self.error, dtype=str))
        data["seed"] = ("case", np.array(self.seeds, dtype=np.int64))
        data["case_key"] = ("case", np.array([c.key for c in self.cases], dtype=str))
        data["elapsed_s"] = ("case", np.array(self.elapsed, dtype=np.float64))
        data["worker"] = ("case", np.array(self.worker, dtype=str))
        data["run"] = ("case", np.array(self.run, dtype=np.int64))
        for name, attrs in STATUS_ATTRS.items():
            data[name] = (*data[name][:2], attrs)
        return xr.Dataset(data, coords=coords, attrs={"Conventions": CF_CONVENTIONS, **self.attrs})

    def _write_whole(self, path: Path | UrlStore) -> float:
        start = time.perf_counter()
        self.token = new_token()
        ds = self.dataset()
        ds.attrs["case_log"] = self.token
        if isinstance(path, UrlStore):
            path.write_dataset(ds, self.token)
        else:
            with atomic_path(path) as tmp:
                ds.to_netcdf(tmp, engine="scipy", format="NETCDF3_64BIT")
        return time.perf_counter() - start

    def write(self, path: Path | UrlStore) -> None:
        """Write the whole store (a new generation), then start its empty case log (a local path:
        a file beside it; a :class:`~tbmdyn.studies.store_url.UrlStore`: objects beside it)."""
        cost = self._write_whole(path)
        if self.log is not None:
            self.log.close()
        self.log = path if isinstance(path, UrlStore) else CaseLog(path, self.token)
        self.next_write = time.monotonic() + max(CONSOLIDATE_S, 20.0 * cost)

    def record(self, path: Path | UrlStore, i: int, *, status: str, error: str, worker: str, elapsed_s: float,
               run: int, values: dict[str, float]) -> None:
        """Case ``i`` finished: keep it in memory and append it to the log (one line; the store is
        written whole at most every :data:`~tbmdyn.studies.caselog.CONSOLIDATE_S`)."""
        self.record_many(path, [{"index": i, "status": status, "error": error, "worker": worker,
                                 "elapsed_s": elapsed_s, "values": values}], run=run)

    def record_many(self, path: Path | UrlStore, results: Sequence[dict[str, Any]], *, run: int) -> None:
        """Cases that finished together (a task's results: ``index``, ``status``, ``error``,
        ``worker``, ``elapsed_s``, ``values``): kept in memory and appended to the log in one write."""
        if self.log is None:
            raise ValueError("write the store before recording cases")
        records = []
        for res in results:
            i = int(res["index"])
            self.status[i], self.error[i], self.worker[i] = res["status"], res["error"], res.get("worker", "")
            self.elapsed[i], self.run[i] = float(res.get("elapsed_s", math.nan)), int(run)
            row = [float(res["values"].get(m.text, math.nan)) for m in self.metrics]
            for m, v in zip(self.metrics, row, strict=True):
                self.values[m.text][i] = v
            records.append(case_record(i, self.cases[i].key, self.status[i], self.error[i], self.worker[i],
                                       self.elapsed[i], run, row))
        if records:
            self.log.append_many(records)
        if time.monotonic() >= self.next_write:
            self.write(path)

    def finish(self, path: Path | UrlStore) -> None:
        """Write the whole store and remove the case log (every case is in the file)."""
        self._write_whole(path)
        if self.log is not None:
            self.log.remove()
            self.log = None


def open_store(path: str | Path) -> xr.Dataset:
    """Read a sweep store with every case finished so far (``tbmdyn.open_sweep``).

    The NetCDF file and its case log (:mod:`tbmdyn.studies.caselog`) together: also while the
    sweep runs, or after it was killed, before a rerun consolidates the log into the file.

    Parameters
    ----------
    path : str or Path
        The store (``.nc``) written by ``tbmdyn sweep -o`` or :func:`tbmdyn.sweep`: a path, a
        ``file://`` URL, or another fsspec URL (``s3://bucket/s.nc``; :mod:`tbmdyn.studies.store_url`).

    Returns
    -------
    xarray.Dataset
        Dimension ``case``; the layout of docs/formats.md section 10.

    Raises
    ------
    InputError
        The file is not readable, or not a tbmdyn sweep store.

    Examples
    --------
    >>> import tbmdyn
    >>> from tbmdyn.studies import Execution
    >>> machine = tbmdyn.load_machine()
    >>> cases = tbmdyn.build_cases(machine, ["operation.speed_rpm=4"])
    >>> store = getfixture("tmp_path") / "s.nc"
    >>> _ = tbmdyn.sweep(machine, cases, ["freq:1"], store, execution=Execution(jobs=1))
    >>> list(tbmdyn.open_sweep(store)["status"].values)
    ['done']
    """
    import xarray as xr

    url = is_url(path)
    remote = UrlStore(str(path)) if url else None
    try:
        ds = remote.read() if remote is not None else xr.load_dataset(local_path(path), engine="scipy")
    except FileNotFoundError:
        raise InputError("no sweep store here", source=str(path), key="store") from None
    except Exception as exc:  # any unreadable file
        raise InputError(f"exists but is not a readable NetCDF store ({one_line(exc)}); write another store, or "
                         "overwrite this one", source=str(path), key="store") from None
    if "tbmdyn_sweep" not in ds.attrs:
        raise InputError("exists and is not a tbmdyn sweep store; write another store, or overwrite this one",
                         source=str(path), key="store")
    token = ds.attrs.get("case_log")
    records = remote.log_records(token) if remote is not None else read_log(local_path(path), token)
    return apply_records(ds, records) if records else ds


def apply_records(ds: xr.Dataset, records: Sequence[dict[str, Any]]) -> xr.Dataset:
    """``ds`` with the case log's ``records`` applied (a record whose case key is not the store's
    at its index is ignored: it belongs to another case list)."""
    metrics = json.loads(ds.attrs["metrics"])
    keys = ds["case_key"].values
    cols: dict[str, Any] = {name: ds[name].values.astype(object) for name in ("status", "error", "worker")}
    cols["elapsed_s"] = ds["elapsed_s"].values.astype(np.float64)
    cols["run"] = ds["run"].values.astype(np.int64)
    names = [store_variable(ds, m) for m in metrics]
    for name in names:
        cols[name] = ds[name].values.astype(np.float64)
    for rec in records:
        i = int(rec["i"])
        if not 0 <= i < len(keys) or str(keys[i]) != rec.get("k") or len(rec.get("v", ())) != len(names):
            continue
        cols["status"][i], cols["error"][i], cols["worker"][i] = rec["s"], rec["e"], rec["w"]
        cols["elapsed_s"][i], cols["run"][i] = rec["t"], rec["r"]
        for name, v in zip(names, rec["v"], strict=True):
            cols[name][i] = v
    out = ds.copy()
    for name, values in cols.items():
        kind = str if values.dtype == object else values.dtype
        out[name] = ("case", np.asarray(values, dtype=kind), ds[name].attrs)
    return out


_HELD_LOCKS: set[str] = set()
"""Stores this process holds (a POSIX record lock does not exclude its own process)."""


@contextlib.contextmanager
def store_lock(path: Path) -> Iterator[None]:
    """Hold the store's lock file for the whole sweep, or refuse at once.

    A POSIX record lock (``lockf``) belongs to this process alone: worker processes forked while
    it is held do not inherit it (an ``flock`` lock would be shared with them through the
    inherited descriptor and outlive the sweep while a worker exits). The lock file is named after
    the resolved store path, so a symlink to the store takes the same lock.
    """
    import fcntl

    target = path.resolve()
    lock = target.with_name(f".{target.name}.lock")
    if str(lock) in _HELD_LOCKS:
        raise InputError("another sweep is writing this store", source=str(path))
    try:
        fh = open(lock, "a")  # noqa: SIM115 - held for the whole sweep
    except OSError as exc:
        raise InputError(f"cannot create the lock file ({exc.strerror})", source=str(lock)) from None
    try:
        try:
            fcntl.lockf(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError("another sweep is writing this store", source=str(path)) from None
        _HELD_LOCKS.add(str(lock))
        try:
            yield
        finally:
            _HELD_LOCKS.discard(str(lock))
    finally:
        fh.close()


def as_grid(ds: xr.Dataset) -> xr.Dataset:
    """A store whose cases form a Cartesian grid, reshaped to one dimension per parameter."""
    grid = json.loads(ds.attrs.get("grid", "null"))
    if not grid:
        raise ValueError("the cases of this store do not form a grid")
    names = [store_variable(ds, n) for n, _ in grid]
    return ds.set_index(case=names).unstack("case")
