"""General parameter sweeps: a grid (or list) of cases, run in parallel, stored so nothing is lost.

:func:`run_sweep` takes the cases (:mod:`tbmdyn.studies.cases`), the metrics
(:mod:`tbmdyn.studies.metrics`), what to run (:class:`~tbmdyn.studies.settings.RunSettings`) and
where (:class:`~tbmdyn.studies.settings.Execution`), and keeps every finished case in the store
(:mod:`tbmdyn.studies.store`). A sweep whose metrics are all ``freq:`` never integrates in time.

Execution: by default this machine's cores, in worker processes (``fork`` where available);
``jobs=1`` runs in the calling process; ``workers=N`` starts a local Dask cluster,
``scheduler=ADDRESS`` uses an existing one. Worker processes and Dask workers receive chunks of
cases (:func:`~tbmdyn.studies.evaluate.task_chunks`) and each chunk's results are stored in one
write; in every worker (and with ``jobs=1``) the cases that differ only in what does not make the
loads (masses, stiffnesses, damping, drive) and share seed, duration and step - so only with
``seed_mode="common"`` - are integrated together, up to 8, and the replicates of a case up to 64
(:func:`~tbmdyn.studies.evaluate.iter_batches`). Each case carries its whole machine (SI
values), so remote workers need no shared files.

Seeds: each case's seed is :func:`~tbmdyn.studies.cases.case_seed` of the base seed and its
overrides, so a result does not depend on where or in which order it ran; ``seed_mode="common"``
gives every case its machine's ``loads.seed`` instead (common random numbers).

Resume: rerunning the same sweep on the same store skips the done cases and recomputes the failed
and pending ones; a store written with other settings is refused (``overwrite=True`` starts
afresh).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any, Literal

from tbmdyn import __version__, api
from tbmdyn.display import ResultDisplay
from tbmdyn.errors import InputError, one_line
from tbmdyn.files import ensure_writable_dir, provided_files, read_input_text
from tbmdyn.machine.describe import commented_toml
from tbmdyn.machine.loader import machine_data
from tbmdyn.machine.schema import Machine
from tbmdyn.studies.cases import Case, case_machine, case_seed
from tbmdyn.studies.evaluate import Evaluator, iter_batches, prepare_worker, run_chunk_task, task_chunks
from tbmdyn.studies.executors import iter_dask, iter_processes, task_key
from tbmdyn.studies.metrics import Metric, check_metrics, parse_metrics
from tbmdyn.studies.modal_fast import apply_case
from tbmdyn.studies.settings import Execution, RunSettings
from tbmdyn.studies.store import (
    STORE_FORMAT,
    StoreTable,
    grid_of,
    open_store,
    parameter_units,
    store_lock,
    store_variable,
)
from tbmdyn.studies.store_url import UrlStore, is_url, local_path

if TYPE_CHECKING:
    import pandas as pd
    import xarray as xr

__all__ = ["SweepResult", "run_sweep"]

SeedMode = Literal["case", "common"]
EXIT_AFTER_ENV = "TBMDYN_SWEEP_EXIT_AFTER"
"""Testing hook: the sweep process ``os._exit(3)``-s right after storing this many cases (a crash)."""
STORE_SUFFIXES = (".nc", ".h5", ".nc4")


@dataclass(repr=False)
class SweepResult(ResultDisplay):
    """What a sweep left in its store: the dataset and this run's counts.

    Attributes
    ----------
    store : Path or str
        The NetCDF store (a path, or the fsspec URL it was given as).
    dataset : xarray.Dataset
        The store's content (every case, done or not).
    computed, skipped, failed : int
        Cases computed by this run, found done in the store, and failed in this run.
    elapsed_s : float
        Wall time of this run, s.
    executor : str
        Where the cases ran, in words.
    input_failed : int
        Of the failed cases, those that failed on bad input (a machine that cannot be built).

    Examples
    --------
    >>> import tbmdyn
    >>> from tbmdyn.studies import Execution
    >>> machine = tbmdyn.load_machine()
    >>> cases = tbmdyn.build_cases(machine, ["operation.speed_rpm=4,5"])
    >>> res = tbmdyn.sweep(machine, cases, ["freq:9"], getfixture("tmp_path") / "s.nc", execution=Execution(jobs=1))
    >>> res.frame()[["operation.speed_rpm", "freq:9", "status"]].values.tolist()[0][::2]
    [4, 'done']
    """

    store: Path | str
    dataset: xr.Dataset
    computed: int
    skipped: int
    failed: int
    elapsed_s: float
    executor: str
    input_failed: int = 0

    @property
    def metrics(self) -> list[str]:
        """The metric texts, in store order."""
        return json.loads(self.dataset.attrs["metrics"])

    def frame(self) -> pd.DataFrame:
        """One row per case: parameters, metrics, status, error, seed and overrides (pandas)."""
        import pandas as pd

        ds = self.dataset
        names = json.loads(ds.attrs["parameters"])
        cols = {n: ds[store_variable(ds, n)].values for n in names}
        cols.update({m: ds[store_variable(ds, m)].values for m in self.metrics})
        cols.update({k: ds[k].values for k in ("status", "error", "seed", "case_key")})
        return pd.DataFrame(cols, index=pd.Index(ds["case"].values, name="case"))

    def _display_items(self) -> list[tuple[str, str]]:
        return [("store", str(self.store)), ("cases", str(self.dataset.sizes.get("case", 0))),
                ("computed", str(self.computed)), ("skipped", str(self.skipped)), ("failed", str(self.failed)),
                ("metrics", ", ".join(self.metrics)), ("elapsed_s", f"{self.elapsed_s:.1f}"),
                ("executor", self.executor)]


def _progress(enabled: bool, total: int, done: int, label: str):
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    progress = Progress(TextColumn("{task.description}", markup=False), BarColumn(), MofNCompleteColumn(),
                        TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(),
                        TextColumn("left"), TimeRemainingColumn(), console=console,
                        disable=not (enabled and console.is_terminal), transient=False)
    task = progress.add_task(label, total=total, completed=done, failed=0)
    return progress, task


def _check_store_path(store: Path | str) -> None:
    if PurePosixPath(str(store)).suffix.lower() not in STORE_SUFFIXES:
        raise InputError("the store is a NetCDF file: use a name ending in .nc", source=str(store), key="store")


def _case_seeds(machine: Machine, base: dict[str, Any], base_seed: int, cases: Sequence[Case],
                seed_mode: SeedMode, run: RunSettings, timed: bool, files: dict[str, str]) -> list[int]:
    """Each case's seed, validating every case's machine (and its window) before any work; the
    content of the CSV files the cases read goes into ``files`` (carried by each task). A case is
    validated by assignment on the validated base where it can be (:func:`apply_case`), else by
    :func:`case_machine`, which raises the error."""
    seeds = []
    seen: dict[str, str] = {}
    for c in cases:
        m_case = apply_case(machine, c.overrides) or case_machine(base, c.overrides)
        seeds.append(int(m_case.loads.seed) if seed_mode == "common" else case_seed(base_seed, c))
        if timed:
            run.check_window(m_case.solver.duration)
        ident = m_case.model_dump_json()  # the schema has no free-form tables: equal machines, equal text
        if ident in seen:
            raise InputError(f"cases '{seen[ident]}' and '{c.key}' give the same machine (a value is listed "
                             "twice)", key="cases")
        seen[ident] = c.key
        for name in _input_files(m_case):
            files.setdefault(name, read_input_text(name, "input file"))
    return seeds


def _input_files(machine: Machine) -> list[str]:
    """The CSV inputs a machine reads (its layout, its load series), as named in the machine."""
    out = []
    if machine.loads.cutters.layout != "default":
        out.append(machine.loads.cutters.layout)
    if machine.loads.source == "series" and machine.loads.series_file:
        out.append(machine.loads.series_file)
    return out


def _resume(table: StoreTable, store: Path | str, settings: dict[str, Any], cases: Sequence[Case],
            metrics: Sequence[Metric]) -> int:
    """Take the done cases of an existing store with the same settings into ``table``; their count."""
    old = open_store(store)
    old_settings = json.loads(old.attrs.get("settings", "{}"))
    differ = sorted(k for k in set(settings) | set(old_settings) if settings.get(k) != old_settings.get(k))
    if differ:
        raise InputError(f"was written by a sweep with other settings ({', '.join(differ)}); write another "
                         "store, or overwrite this one", source=str(store), key="store")
    old_keys = [str(k) for k in old["case_key"].values]
    new_keys = [c.key for c in cases]
    if old_keys != new_keys:
        lost = len(set(old_keys) - set(new_keys))
        added = len(set(new_keys) - set(old_keys))
        what = (f"{lost} of its {len(old_keys)} cases are not asked now" if lost else
                f"{added} new cases" if added else "the same cases in another order")
        if lost and added:
            what += f", {added} are new"
        raise InputError(f"holds a different case list ({what}); a store keeps the cases it was made with: "
                         "write another store, or overwrite this one", source=str(store), key="store")
    table.attrs["runs"] = int(old.attrs.get("runs", 0)) + 1
    done = {str(k): i for i, k in enumerate(old["case_key"].values) if str(old["status"].values[i]) == "done"}
    skipped = 0
    for i, c in enumerate(cases):
        j = done.get(c.key)
        if j is None:
            continue
        table.status[i] = "done"
        table.worker[i] = str(old["worker"].values[j])
        table.run[i] = int(old["run"].values[j])
        table.elapsed[i] = float(old["elapsed_s"].values[j])
        for m in metrics:
            table.values[m.text][i] = float(old[store_variable(old, m.text)].values[j])
        skipped += 1
    return skipped


def _failed_task(payload: dict[str, Any], exc: BaseException) -> dict[str, Any]:
    return {"index": payload["index"], "key": payload["key"], "status": "failed", "values": {},
            "error": f"dask: {one_line(exc)}", "worker": "", "elapsed_s": math.nan}


def _chunk_key(chunk: list[dict[str, Any]]) -> str:
    """The Dask key of a chunk of cases: its first index, its size and a hash of its cases."""
    return task_key("tbmdyn-cases", chunk[0]["index"], len(chunk), [(p["seed"], p["key"]) for p in chunk])


def _results(payloads: list[dict[str, Any]], execution: Execution, n_jobs: int) -> Iterator[list[dict[str, Any]]]:
    """The case results in the batches that reach this process together: a task's chunk of cases
    (worker processes, Dask; :func:`~tbmdyn.studies.evaluate.task_chunks`), or in this process
    each group of cases run together (:func:`~tbmdyn.studies.evaluate.iter_batches`)."""
    if not payloads:
        return iter(())
    if execution.uses_dask:
        workers = None if execution.scheduler else execution.workers
        return iter_dask(run_chunk_task, task_chunks(payloads, workers=workers), scheduler=execution.scheduler,
                         workers=execution.workers, key=_chunk_key,
                         on_error=lambda chunk, exc: [_failed_task(p, exc) for p in chunk])
    if n_jobs == 1:
        return iter_batches(payloads)
    prepare_worker(payloads[0])  # once here, inherited by the forked workers
    return iter_processes(run_chunk_task, task_chunks(payloads, workers=n_jobs), n_jobs)


def run_sweep(machine: Machine, cases: Sequence[Case], metrics: Sequence[str | Metric] | None,
              store: str | Path, *, run: RunSettings | None = None, execution: Execution | None = None,
              seed_mode: SeedMode = "case", overwrite: bool = False, evaluator: Evaluator | None = None,
              description: str = "sweep") -> SweepResult:
    """Run ``cases`` on ``machine`` and keep ``metrics`` per case in the NetCDF ``store``.

    Parameters
    ----------
    machine : Machine
        The base machine; each case applies its overrides to it.
    cases : sequence of Case
        From :func:`tbmdyn.studies.cases.build_cases` (or ``grid_cases``, ``make_case``).
    metrics : sequence of str or Metric, optional
        Metric texts (:mod:`tbmdyn.studies.metrics`); None: ``radial-rms:center``,
        ``rms:center.rz``, ``p2p:center.z``.
    store : str or Path
        The NetCDF store (``.nc``): a path, a ``file://`` URL or another fsspec URL
        (``s3://bucket/run/s.nc``, :mod:`tbmdyn.studies.store_url`); finished cases already in it
        are kept, not recomputed.
    run : RunSettings, optional
        Duration, step, transient and base seed (defaults: the machine's solver and load seed).
    execution : Execution, optional
        Processes or Dask (default: one process per core).
    seed_mode : {"case", "common"}
        Each case its own derived seed, or every case the machine's load seed.
    overwrite : bool
        Start afresh even if the store holds a sweep with other settings.
    evaluator : callable, optional
        Replaces :func:`tbmdyn.studies.evaluate.evaluate_case` (same signature, importable by the
        workers).
    description : str
        Label of the progress bar and the store's title.

    Returns
    -------
    SweepResult

    Raises
    ------
    InputError
        Before any work: a bad case, metric, setting or store; every case's machine is validated.

    Examples
    --------
    >>> import tbmdyn
    >>> from tbmdyn.studies import Execution, build_cases
    >>> machine = tbmdyn.load_machine()
    >>> cases = build_cases(machine, ["drive.motor_shaft_stiffness=8.9e7,4.09e6"])
    >>> res = tbmdyn.sweep(machine, cases, ["freq:2"], getfixture("tmp_path") / "s.nc",
    ...                    execution=Execution(jobs=1))
    >>> res.computed, res.frame()["freq:2"].round(2).tolist()
    (2, [23.9, 8.8])
    """
    t_start = time.perf_counter()
    run = run or RunSettings()
    execution = execution or Execution()
    url = is_url(store)
    shown = str(store) if url else local_path(store)
    _check_store_path(shown)
    if not cases:
        raise InputError("empty grid: no cases", key="cases")
    metrics = parse_metrics(metrics)
    if seed_mode not in ("case", "common"):
        raise InputError(f"must be 'case' or 'common', got {seed_mode!r}", key="seed_mode")
    keys = [c.key for c in cases]
    if len(set(keys)) != len(keys):
        raise InputError("the same case is listed twice", key="cases")
    timed = any(not m.modal for m in metrics)
    if run.seed is not None:
        machine = machine.model_copy(deep=True)
        machine.loads.seed = int(run.seed)
    base = machine_data(machine)
    base_seed = int(machine.loads.seed)
    files: dict[str, str] = {}
    seeds = _case_seeds(machine, base, base_seed, cases, seed_mode, run, timed, files)
    with provided_files(files):
        check_metrics(metrics, api.build(machine).dofs)

    ev_name = "" if evaluator is None else f"{evaluator.__module__}.{evaluator.__qualname__}"
    settings = {"metrics": [m.text for m in metrics], "seed": base_seed, "seed_mode": seed_mode,
                "machine": json.dumps(base, sort_keys=True, default=str), "evaluator": ev_name}
    if timed:
        settings.update(duration=run.duration, dt=run.dt, transient=run.transient_s)
    attrs = {"tbmdyn_sweep": STORE_FORMAT, "title": f"tbmdyn {description}",
             "settings": json.dumps(settings, sort_keys=True), "metrics": json.dumps([m.text for m in metrics]),
             "parameters": json.dumps([n for n, _ in cases[0].coords]), "grid": json.dumps(grid_of(cases)),
             "config": commented_toml(machine), "tbmdyn_version": __version__, "runs": 1}
    table = StoreTable(list(cases), metrics, seeds, attrs,
                       units=parameter_units(machine, [n for n, _ in cases[0].coords]))

    if url:
        target: Path | UrlStore = UrlStore(str(shown))
        readable: Path | str = str(shown)
        lock = target.lock()
    else:
        ensure_writable_dir(shown.parent if str(shown.parent) else Path("."), key="store")
        target = readable = Path(os.path.realpath(shown))  # a symlink: write its target, keep the link
        lock = store_lock(target)
    with lock:
        skipped = _resume(table, readable, settings, cases, metrics) if target.exists() and not overwrite else 0
        run_id = int(table.attrs["runs"])
        table.write(target)
        todo = [i for i, s in enumerate(table.status) if s != "done"]
        used = {i: set(_input_files(case_machine(base, cases[i].overrides))) if files else set() for i in todo}
        payloads = [{"index": i, "key": cases[i].key, "base": base, "overrides": list(cases[i].overrides),
                     "metrics": [m.text for m in metrics], "transient": run.transient_s, "seed": seeds[i],
                     "duration": run.duration, "dt": run.dt, "evaluator": evaluator,
                     "files": {k: v for k, v in files.items() if k in used[i]}}
                    for i in todo]
        n_jobs = execution.processes(len(todo))
        executor = execution.describe(len(todo))
        results = _results(payloads, execution, n_jobs)
        if not hasattr(results, "close"):
            results = (batch for batch in results)
        exit_after = int(os.environ.get(EXIT_AFTER_ENV, "0") or 0)
        computed = failed = input_failed = 0
        bar, task = _progress(execution.progress, len(cases), skipped, description)
        try:
            with bar, contextlib.closing(results):
                for batch in results:  # stored before the next is awaited: a kill loses only cases in flight
                    if exit_after and computed + len(batch) >= exit_after:  # the crash after exactly that many
                        batch = batch[:exit_after - computed]
                    table.record_many(target, batch, run=run_id)
                    computed += len(batch)
                    failed += sum(res["status"] != "done" for res in batch)
                    input_failed += sum(res.get("kind") == "input" for res in batch)
                    bar.update(task, advance=len(batch), failed=failed)
                    if exit_after and computed >= exit_after:
                        os._exit(3)
        except Exception:  # not an interrupt: the case log is read with the store, or consolidated now
            with contextlib.suppress(Exception):
                table.finish(target)
            raise
        table.finish(target)
    return SweepResult(store=shown, dataset=table.dataset(), computed=computed, skipped=skipped, failed=failed,
                       elapsed_s=time.perf_counter() - t_start, executor=executor, input_failed=input_failed)
