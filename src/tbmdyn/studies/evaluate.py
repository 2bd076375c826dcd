"""Evaluating cases: the only place a sweep touches the analyses (:mod:`tbmdyn.api`).

:func:`evaluate_case` gives a machine's metric values; :func:`evaluate_cases` the same for
machines that share their loads, integrated together; :func:`evaluate_seeds` for the load seeds
of one machine; :func:`run_case_task` is the task of one case (never raises);
:func:`iter_batches` runs a worker's cases in this process, those that can share a run together,
and is the task of a chunk of cases (:func:`run_chunk_task`, the pool's and Dask's unit of work,
in chunks of :func:`chunk_size`).

Per-case work that cases share is done once per worker (:mod:`tbmdyn.studies.case_models`): the
validated base machine, the compiled model of every case that has the base's bodies, links and
damping, the loads of cases that share them (:func:`evaluate_cases`), the realisations of one
machine (:func:`evaluate_seeds`); below the API, a worker's process also keeps the fluctuation
blocks of a load seed (:mod:`tbmdyn.excitation.block_cache`), the speed-loop matrices of a model the
cases share (:mod:`tbmdyn.analysis.setup_cache`), and a batch integrates the contact schedule once
for machines whose meshes switch alike. When every time metric is a full-rate DOF statistic
(:func:`~tbmdyn.studies.metrics.full_rate_only`) the runs skip the output filter, whose output
such metrics do not read: the values are bitwise those of the machine's own decimation.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import socket
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from tbmdyn import api
from tbmdyn.analysis.response import load_signature, simulate_models
from tbmdyn.errors import InputError, one_line
from tbmdyn.files import provided_files
from tbmdyn.machine.schema import Machine
from tbmdyn.model.tbm import TBMModel
from tbmdyn.runtime import one_blas_thread
from tbmdyn.studies.case_models import CaseModels, case_models, without_output_filter
from tbmdyn.studies.cases import case_machine
from tbmdyn.studies.metrics import (
    CaseError,
    Metric,
    full_rate_only,
    links_needed,
    metrics_from_response,
    parse_metric,
    parse_metrics,
)
from tbmdyn.studies.modal_fast import fast_frequencies
from tbmdyn.studies.settings import DEFAULT_TRANSIENT

__all__ = ["BATCH_CASES", "CHUNK_MODAL", "CHUNK_TASKS", "SEED_BATCH", "TASKS_PER_WORKER", "Evaluator", "chunk_size",
           "evaluate_case", "evaluate_cases", "evaluate_seeds", "iter_batched", "iter_batches", "prepare_worker",
           "run_case_task",
           "run_chunk_task", "task_chunks"]

SEED_BATCH = 64
"""In a worker, up to this many cases that differ only in their load seed are integrated together
(:func:`evaluate_seeds`); also the most time cases in one chunk."""

BATCH_CASES = 8
"""In a worker, up to this many cases whose machines have the same loads (and seed, duration and
step) are integrated together (:func:`tbmdyn.analysis.response.simulate_models`)."""

CHUNK_TASKS = 256
"""A sweep on an existing Dask cluster (its size unknown) sends its pending cases as about this many
tasks (:func:`task_chunks`)."""
CHUNK_MODAL = (16, 128)
"""Fewest and most cases in one task when every metric is ``freq:`` (a case costs a few ms: one
task per case would cost more in scheduling, pickling and fetching its result than the case)."""
TASKS_PER_WORKER = {"modal": 4, "time": 2}
"""With a known number of workers (processes, or a local Dask cluster), at least this many tasks
per worker: enough to even out the workers' loads, few enough that a task's time cases can share
their loads and its modal cases the scheduling."""


def _modal_values(machine: Machine, metrics: Sequence[Metric]) -> dict[str, float]:
    """The ``freq:`` metrics of ``metrics`` from :func:`tbmdyn.api.modal`."""
    if not any(m.modal for m in metrics):
        return {}
    return _freq_values(np.asarray(api.modal(machine).frequencies_hz), metrics)


def _freq_values(freqs: np.ndarray, metrics: Sequence[Metric]) -> dict[str, float]:
    out: dict[str, float] = {}
    for m in metrics:
        if m.modal:
            if m.mode > len(freqs):
                raise CaseError(f"{m.text}: mode {m.mode} does not exist (the model has {len(freqs)} modes)")
            out[m.text] = float(freqs[m.mode - 1])
    return out


def _for_time_metrics(machine: Machine, metrics: Sequence[Metric], tbm: TBMModel | None) -> TBMModel:
    """The model to integrate for ``metrics``: ``tbm`` (else ``machine`` built), carrying
    ``machine`` without the output filter when every time metric is full-rate (the filter's output
    is not read; the build does not read the solver settings, so the model is the same)."""
    if tbm is None:
        tbm = api.build(machine)
    if full_rate_only(metrics) and tbm.machine.solver.output_filter != "none":
        tbm = dataclasses.replace(tbm, machine=without_output_filter(tbm.machine))
    return tbm


def evaluate_case(machine: Machine, metrics: Sequence[Metric | str], *, transient: float = DEFAULT_TRANSIENT,
                  seed: int | None = None, duration: float | None = None,
                  dt: float | None = None, tbm: TBMModel | None = None,
                  frequencies: np.ndarray | None = None) -> dict[str, float]:
    """Metric text -> value for one machine: the only place a sweep touches the analyses.

    ``freq:`` metrics come from :func:`tbmdyn.api.modal`; the others from one
    :func:`tbmdyn.api.simulate` run (``duration``/``dt``: None = the machine's solver settings,
    ``seed`` the load seed) measured after ``transient`` seconds; ``tbm``, ``frequencies``: the
    machine's compiled model and natural frequencies (Hz) if already known. With full-rate
    metrics only (:func:`~tbmdyn.studies.metrics.full_rate_only`) the run skips the output
    filter; the values are the same bitwise.
    """
    metrics = parse_metrics(metrics)
    out = _modal_values(machine, metrics) if frequencies is None else _freq_values(frequencies, metrics)
    if len(out) < len(metrics):
        run = _for_time_metrics(machine, metrics, tbm)
        response = api.simulate(run, duration=duration, dt=dt, seed=seed, save_links=links_needed(metrics))
        out.update(metrics_from_response(response, metrics, transient=transient, machine=machine))
    return {m.text: out[m.text] for m in metrics}


def evaluate_cases(machines: Sequence[Machine], metrics: Sequence[Metric | str], *,
                   transient: float = DEFAULT_TRANSIENT, seed: int | None = None, duration: float | None = None,
                   dt: float | None = None, tbms: Sequence[Any] | None = None,
                   frequencies: Sequence[np.ndarray | None] | None = None) -> list[dict[str, float]]:
    """:func:`evaluate_case` for each of ``machines``, their time responses integrated together.

    The machines must have the same loads (:func:`tbmdyn.analysis.response.load_signature`) and
    the same resolved duration, step and output decimation; ``tbms`` are their compiled models
    if already built, ``frequencies`` their natural frequencies (Hz) if known (None: from
    :func:`tbmdyn.api.modal`). The values equal :func:`evaluate_case`'s. Raises what it raises,
    and ValueError for machines that cannot share a run.
    """
    metrics = parse_metrics(metrics)
    known = list(frequencies) if frequencies is not None else [None] * len(machines)
    outs = [_modal_values(machine, metrics) if f is None else _freq_values(f, metrics)
            for machine, f in zip(machines, known, strict=True)]
    if any(not m.modal for m in metrics):
        runs = {(s.duration if duration is None else duration, s.dt if dt is None else dt, s.output_every)
                for s in (machine.solver for machine in machines)}
        if len(runs) != 1:
            raise ValueError(f"evaluate_cases: the machines differ in duration, dt or output_every: {sorted(runs)}")
        (run_duration, run_dt, output_every), = runs
        built = list(tbms) if tbms is not None else [None] * len(machines)
        models = [_for_time_metrics(machine, metrics, t) for machine, t in zip(machines, built, strict=True)]
        responses = simulate_models(models, duration=run_duration, dt=run_dt, seed=seed, output_every=output_every,
                                    save_links=links_needed(metrics))
        for out, response, machine in zip(outs, responses, machines, strict=True):
            out.update(metrics_from_response(response, metrics, transient=transient, machine=machine))
    return [{m.text: out[m.text] for m in metrics} for out in outs]


def evaluate_seeds(machine: Machine, metrics: Sequence[Metric | str], seeds: Sequence[int], *,
                   transient: float = DEFAULT_TRANSIENT, duration: float | None = None,
                   dt: float | None = None, tbm: TBMModel | None = None,
                   frequencies: np.ndarray | None = None) -> list[dict[str, float]]:
    """:func:`evaluate_case` of one machine for each load seed in ``seeds``, the realisations
    integrated together (:func:`tbmdyn.analysis.response.simulate_seeds`: each step one
    matrix-matrix product). Each realisation's values equal ``evaluate_case(machine, metrics,
    seed=s)``'s bitwise. ``tbm``, ``frequencies``: the machine's model and natural frequencies
    (Hz) if known."""
    metrics = parse_metrics(metrics)
    modal = _modal_values(machine, metrics) if frequencies is None else _freq_values(frequencies, metrics)
    outs = [dict(modal) for _ in seeds]
    if len(modal) < len(metrics):
        run = _for_time_metrics(machine, metrics, tbm)
        ensemble = api.simulate(run, duration=duration, dt=dt, seeds=list(seeds), save_links=links_needed(metrics))
        for out, response in zip(outs, ensemble, strict=True):
            out.update(metrics_from_response(response, metrics, transient=transient, machine=machine))
    return [{m.text: out[m.text] for m in metrics} for out in outs]


Evaluator = Callable[..., dict[str, float]]


def run_case_task(payload: dict[str, Any]) -> dict[str, Any]:
    """Evaluate one case (runs in a worker); never raises: failures come back as ``failed``.

    A case with only ``freq:`` metrics and the default evaluator takes the fast path of
    :mod:`tbmdyn.studies.modal_fast` (the same numbers), unless it needs the general one.
    """
    t0 = time.perf_counter()
    out = {"index": payload["index"], "key": payload["key"], "status": "failed", "values": {},
           "error": "", "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        with provided_files(payload.get("files") or {}):
            metrics = parse_metrics(payload["metrics"])
            values = None
            if payload.get("evaluator") is None and all(m.modal for m in metrics):
                freqs = fast_frequencies(payload["base"], payload["overrides"])  # None: the general path
                values = None if freqs is None else _freq_values(freqs, metrics)
            if values is None:
                machine = case_machine(payload["base"], payload["overrides"])
                evaluator = payload.get("evaluator") or evaluate_case
                values = evaluator(machine, metrics, transient=payload["transient"], seed=payload["seed"],
                                   duration=payload["duration"], dt=payload["dt"])
        out["values"] = {m.text: float(values[m.text]) for m in metrics}
        out["status"] = "done"
    except InputError as exc:
        out["error"] = exc.message
        out["kind"] = "input"
    except CaseError as exc:
        out["error"] = " ".join(str(exc).split())
    except Exception as exc:  # recorded per case, the sweep goes on
        out["error"] = one_line(exc)
    out["elapsed_s"] = time.perf_counter() - t0
    return out


@dataclasses.dataclass
class _Planned:
    """A pending case of a chunk: its payload and, for a time case of the default evaluator, its
    machine, model and the :class:`~tbmdyn.studies.case_models.CaseModels` they came from."""

    payload: dict[str, Any]
    machine: Machine
    tbm: TBMModel | None
    models: CaseModels
    metrics: tuple[Metric, ...]


def _is_shared(payload: dict[str, Any]) -> bool:
    """A case that may share a run with others: the default evaluator and a time metric."""
    return payload.get("evaluator") is None and any(not parse_metric(m).modal for m in payload["metrics"])


def _seed_key(payload: dict[str, Any]) -> str:
    """Equal for cases whose machines differ in the load seed at most (same base, the same
    overrides but ``loads.seed``, the same run and metrics)."""
    kept = [o for o in payload["overrides"] if o.split("=", 1)[0].strip() != "loads.seed"]
    return json.dumps([id(payload["base"]), kept, payload["duration"], payload["dt"], payload["transient"],
                       list(payload["metrics"])], default=str)


def _load_key(planned: _Planned) -> str:
    """Equal for cases that can be integrated together through one load stream (the loads, the
    resolved duration, step and output decimation, the metrics and transient)."""
    p, solver = planned.payload, planned.machine.solver
    return json.dumps([load_signature(planned.tbm), solver.duration if p["duration"] is None else p["duration"],
                       solver.dt if p["dt"] is None else p["dt"], solver.output_every, p["transient"],
                       list(p["metrics"])], sort_keys=True, default=str)


def _prepare(payload: dict[str, Any]) -> _Planned | None:
    """A time case's machine (with its seed) from its worker's :func:`case_models`; None when it
    must run alone (a custom evaluator, modal metrics only, or a machine that cannot be made:
    :func:`run_case_task` then records why)."""
    if not _is_shared(payload):
        return None
    try:
        with provided_files(payload.get("files") or {}):
            metrics = parse_metrics(payload["metrics"])
            models = case_models(payload["base"], full_rate=full_rate_only(metrics))
            machine = models.machine(payload["base"], payload["overrides"], payload["seed"])
    except Exception:  # reported by the case's own run
        return None
    return _Planned(payload, machine, None, models, metrics)


def _distinct_seed_chunks(members: list[tuple[int, _Planned]]) -> list[list[tuple[int, _Planned]]]:
    """Consecutive runs of ``members`` of at most :data:`SEED_BATCH` with distinct seeds."""
    out: list[list[tuple[int, _Planned]]] = [[]]
    for pos, planned in members:
        if len(out[-1]) == SEED_BATCH or any(q.payload["seed"] == planned.payload["seed"] for _, q in out[-1]):
            out.append([])
        out[-1].append((pos, planned))
    return out


def _plan(payloads: Sequence[dict[str, Any]]) -> list[tuple[str, list[Any]]]:
    """The payloads in groups that run together, in the order of each group's first case:
    ``("seeds", planned)``: up to :data:`SEED_BATCH` cases that differ in their load seed only
    (the replicates of a case: :func:`evaluate_seeds`); ``("cases", planned)``: up to
    :data:`BATCH_CASES` cases that share their loads (:func:`evaluate_cases`; or one case);
    ``("one", [payload])``: a case run by :func:`run_case_task`."""
    prepared = [(_prepare(p), p) for p in payloads]
    groups: list[tuple[int, str, list[Any]]] = []
    by_seed: dict[str, list[tuple[int, _Planned]]] = {}
    for pos, (planned, p) in enumerate(prepared):
        if planned is None:
            groups.append((pos, "one", [p]))
        else:
            by_seed.setdefault(_seed_key(p), []).append((pos, planned))
    singles: list[tuple[int, _Planned]] = []
    for members in by_seed.values():
        for chunk in _distinct_seed_chunks(members):
            if len(chunk) == 1:
                singles.extend(chunk)
            else:
                groups.append((chunk[0][0], "seeds", [q for _, q in chunk]))
    open_groups: dict[str, list[_Planned]] = {}
    for pos, planned in sorted(singles, key=lambda item: item[0]):
        try:
            with provided_files(planned.payload.get("files") or {}):
                planned.tbm = planned.models.model(planned.machine)
                key = _load_key(planned)
        except Exception:  # reported by the case's own run
            groups.append((pos, "one", [planned.payload]))
            continue
        group = open_groups.get(key)
        if group is None or len(group) == BATCH_CASES:
            group = open_groups[key] = []
            groups.append((pos, "cases", group))
        group.append(planned)
    groups.sort(key=lambda g: g[0])
    return [(kind, members) for _, kind, members in groups]


def _frequencies(planned: _Planned) -> np.ndarray | None:
    """The case's natural frequencies (Hz) by the modal fast path when its metrics need them and
    the fast path can (None: :func:`tbmdyn.api.modal` is run)."""
    if not any(m.modal for m in planned.metrics):
        return None
    return planned.models.fast.frequencies_hz(planned.machine)


def _done(payload: dict[str, Any], values: dict[str, float], elapsed: float) -> dict[str, Any]:
    return {"index": payload["index"], "key": payload["key"], "status": "done", "error": "",
            "worker": f"{socket.gethostname()}:{os.getpid()}", "values": {k: float(v) for k, v in values.items()},
            "elapsed_s": elapsed}


def _run_group(kind: str, members: list[Any]) -> list[dict[str, Any]]:
    """The results of one group of :func:`_plan`; should a shared run fail, each case alone (so a
    failure is recorded against its own case). ``elapsed_s`` is the group's time shared out."""
    if kind == "one":
        return [run_case_task(members[0])]
    t0 = time.perf_counter()
    p0 = members[0].payload
    kw = {"transient": p0["transient"], "duration": p0["duration"], "dt": p0["dt"]}
    try:
        with provided_files(p0.get("files") or {}):
            if kind == "seeds":
                first = members[0]
                machine = first.machine
                values = evaluate_seeds(machine, first.metrics, [q.payload["seed"] for q in members],
                                        tbm=first.models.model(machine), frequencies=_frequencies(first), **kw)
            elif len(members) == 1:
                first = members[0]
                values = [evaluate_case(first.machine, first.metrics, tbm=first.tbm, frequencies=_frequencies(first),
                                        **kw)]
            else:
                values = evaluate_cases([q.machine for q in members], members[0].metrics,
                                        tbms=[q.tbm for q in members], frequencies=[_frequencies(q) for q in members],
                                        **kw)
    except Exception:
        return [run_case_task(q.payload) for q in members]
    elapsed = (time.perf_counter() - t0) / len(members)
    return [_done(q.payload, {m.text: vals[m.text] for m in q.metrics}, elapsed)
            for q, vals in zip(members, values, strict=True)]


def prepare_worker(payload: dict[str, Any]) -> None:
    """Make in this process what a worker makes once for the cases of ``payload``'s base: the
    validated base machine, its modal fast path and, for time metrics, its compiled model
    (:func:`~tbmdyn.studies.case_models.case_models`). Worker processes forked afterwards inherit
    them instead of each making its own. Never raises (a bad base is reported by the cases)."""
    if payload.get("evaluator") is not None:
        return
    try:
        with provided_files(payload.get("files") or {}), one_blas_thread():
            metrics = parse_metrics(payload["metrics"])
            if all(m.modal for m in metrics):
                fast_frequencies(payload["base"], [])
            else:
                case_models(payload["base"], full_rate=full_rate_only(metrics)).base_model()
    except Exception:  # the cases' own runs say why
        return


def chunk_size(cases: int, *, modal: bool, workers: int | None = None, tasks: int = CHUNK_TASKS) -> int:
    """Cases per task for ``cases`` pending cases: with ``workers`` known, about
    :data:`TASKS_PER_WORKER` tasks per worker, else about ``tasks`` tasks with at least
    ``CHUNK_MODAL[0]`` modal cases each; at most ``CHUNK_MODAL[1]`` modal or :data:`SEED_BATCH`
    time cases."""
    most = CHUNK_MODAL[1] if modal else SEED_BATCH
    if workers:
        return max(1, min(most, math.ceil(cases / (TASKS_PER_WORKER["modal" if modal else "time"] * int(workers)))))
    return max(CHUNK_MODAL[0] if modal else 1, min(most, math.ceil(cases / max(1, tasks))))


def task_chunks(payloads: Sequence[dict[str, Any]], tasks: int = CHUNK_TASKS, *,
                workers: int | None = None) -> list[list[dict[str, Any]]]:
    """The payloads in consecutive chunks, one task each (:func:`run_chunk_task`), of
    :func:`chunk_size` cases (``workers``: the number of workers, if known).

    Inside a chunk :func:`iter_batches` integrates the replicates of a case, and cases sharing
    their loads, together. The scheduler's round trip and the base machine's pickling (one copy
    per chunk: the payloads of a chunk share one base object) are paid once per chunk, not per
    case; a worker that dies loses at most the chunks it held. The chunks' sizes differ by at most
    one (``ceil(n / size)`` chunks of at most ``size``, fewer where that would put fewer than
    :data:`CHUNK_MODAL`'s least in a modal chunk for a cluster of unknown size): with a few chunks
    per worker a short last chunk would leave a worker idle while another still runs a full one.
    """
    if not payloads:
        return []
    modal = payloads[0].get("evaluator") is None and not _is_shared(payloads[0])
    size = chunk_size(len(payloads), modal=modal, workers=workers, tasks=tasks)
    count = math.ceil(len(payloads) / size)
    least = CHUNK_MODAL[0] if modal and not workers else 1  # chunk_size's fewest, kept by the even split
    if len(payloads) // count < least:
        count = max(1, len(payloads) // least)
    small, larger = divmod(len(payloads), count)
    bounds = [i * small + min(i, larger) for i in range(count + 1)]
    return [list(payloads[lo:hi]) for lo, hi in itertools.pairwise(bounds)]


def run_chunk_task(payloads: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The results of a chunk of case payloads (:func:`iter_batches` in this process: a worker's
    task); never raises, a failure is the case's own ``failed`` result."""
    return [res for batch in iter_batches(payloads) for res in batch]


def iter_batches(payloads: Sequence[dict[str, Any]]) -> Iterator[list[dict[str, Any]]]:
    """Run the case tasks in this process, the results of each group that ran together as one
    list (:func:`_plan`: a case's replicates, cases that share their loads, or one case), the
    planning (it builds the models) and each group with one BLAS thread (reproducible numbers,
    :mod:`tbmdyn.runtime`). The payloads are planned :data:`SEED_BATCH` at a time (consecutive
    cases; the models of a window are released before the next)."""
    for lo in range(0, len(payloads), SEED_BATCH):
        with one_blas_thread():  # the models are built here
            plan = _plan(payloads[lo:lo + SEED_BATCH])
        for kind, members in plan:
            with one_blas_thread():
                results = _run_group(kind, members)
            yield results


def iter_batched(payloads: Sequence[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    """:func:`iter_batches`, one result at a time."""
    for batch in iter_batches(payloads):
        yield from batch
