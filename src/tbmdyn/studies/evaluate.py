"""Evaluating cases: the only place a sweep touches the analyses (:mod:`tbmdyn.api`).

:func:`evaluate_case` gives a machine's metric values; :func:`evaluate_cases` the same for
machines that share their loads, integrated together; :func:`run_case_task` is the worker task
(one case, never raises); :func:`iter_batched` runs tasks in this process, batching those that can
share a run.
"""

from __future__ import annotations

import collections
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
from tbmdyn.runtime import one_blas_thread
from tbmdyn.studies.cases import case_machine
from tbmdyn.studies.metrics import (
    CaseError,
    Metric,
    links_needed,
    metrics_from_response,
    parse_metric,
    parse_metrics,
)
from tbmdyn.studies.modal_fast import fast_frequencies
from tbmdyn.studies.settings import DEFAULT_TRANSIENT

__all__ = ["BATCH_CASES", "CHUNK_MODAL", "CHUNK_TASKS", "SEED_BATCH", "Evaluator", "evaluate_case", "evaluate_cases",
           "evaluate_seeds", "iter_batched", "run_case_task", "run_chunk_task", "task_chunks"]

SEED_BATCH = 64
"""In this process, up to this many cases that differ only in their load seed are integrated together
(:func:`evaluate_seeds`)."""

BATCH_CASES = 8
"""In this process, up to this many pending cases whose machines have the same loads (and seed,
duration and step) are integrated together (:func:`tbmdyn.analysis.response.simulate_models`)."""

CHUNK_TASKS = 256
"""A sweep on a Dask cluster sends its pending cases as about this many tasks (:func:`task_chunks`)."""
CHUNK_MODAL = (16, 128)
"""Fewest and most cases in one Dask task when every metric is ``freq:`` (a case costs a few ms: one
task per case would cost more in scheduling, pickling and fetching its result than the case)."""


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


def evaluate_case(machine: Machine, metrics: Sequence[Metric | str], *, transient: float = DEFAULT_TRANSIENT,
                  seed: int | None = None, duration: float | None = None,
                  dt: float | None = None) -> dict[str, float]:
    """Metric text -> value for one machine: the only place a sweep touches the analyses.

    ``freq:`` metrics come from :func:`tbmdyn.api.modal`; the others from one
    :func:`tbmdyn.api.simulate` run (``duration``/``dt``: None = the machine's solver settings,
    ``seed`` the load seed) measured after ``transient`` seconds.
    """
    metrics = parse_metrics(metrics)
    out = _modal_values(machine, metrics)
    if len(out) < len(metrics):
        response = api.simulate(machine, duration=duration, dt=dt, seed=seed, save_links=links_needed(metrics))
        out.update(metrics_from_response(response, metrics, transient=transient, machine=machine))
    return {m.text: out[m.text] for m in metrics}


def evaluate_cases(machines: Sequence[Machine], metrics: Sequence[Metric | str], *,
                   transient: float = DEFAULT_TRANSIENT, seed: int | None = None, duration: float | None = None,
                   dt: float | None = None, tbms: Sequence[Any] | None = None) -> list[dict[str, float]]:
    """:func:`evaluate_case` for each of ``machines``, their time responses integrated together.

    The machines must have the same loads (:func:`tbmdyn.analysis.response.load_signature`) and
    the same resolved duration, step and output decimation; ``tbms`` are their compiled models
    if already built. The values equal :func:`evaluate_case`'s. Raises what it raises, and
    ValueError for machines that cannot share a run.
    """
    metrics = parse_metrics(metrics)
    outs = [_modal_values(machine, metrics) for machine in machines]
    if any(not m.modal for m in metrics):
        runs = {(s.duration if duration is None else duration, s.dt if dt is None else dt, s.output_every)
                for s in (machine.solver for machine in machines)}
        if len(runs) != 1:
            raise ValueError(f"evaluate_cases: the machines differ in duration, dt or output_every: {sorted(runs)}")
        (run_duration, run_dt, output_every), = runs
        models = list(tbms) if tbms is not None else [api.build(machine) for machine in machines]
        responses = simulate_models(models, duration=run_duration, dt=run_dt, seed=seed, output_every=output_every,
                                    save_links=links_needed(metrics))
        for out, response, machine in zip(outs, responses, machines, strict=True):
            out.update(metrics_from_response(response, metrics, transient=transient, machine=machine))
    return [{m.text: out[m.text] for m in metrics} for out in outs]


def evaluate_seeds(machine: Machine, metrics: Sequence[Metric | str], seeds: Sequence[int], *,
                   transient: float = DEFAULT_TRANSIENT, duration: float | None = None,
                   dt: float | None = None) -> list[dict[str, float]]:
    """:func:`evaluate_case` of one machine for each load seed in ``seeds``, the realisations
    integrated together (:func:`tbmdyn.analysis.response.simulate_seeds`: each step one
    matrix-matrix product). Each realisation's values equal ``evaluate_case(machine, metrics,
    seed=s)``'s bitwise."""
    metrics = parse_metrics(metrics)
    modal = _modal_values(machine, metrics)
    outs = [dict(modal) for _ in seeds]
    if len(modal) < len(metrics):
        ensemble = api.simulate(machine, duration=duration, dt=dt, seeds=list(seeds), save_links=links_needed(metrics))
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



def _batches(payloads: Sequence[dict[str, Any]]) -> list[list[tuple[dict[str, Any], Any, Any]]]:
    """The payloads in groups of up to :data:`BATCH_CASES` that :func:`evaluate_cases` can run
    together (default evaluator, time metrics, same seed, duration, step and loads), each with its
    machine and compiled model; the others alone (machine and model None). In payload order of
    each group's first case."""
    def batchable(p: dict[str, Any]) -> bool:
        return p.get("evaluator") is None and any(not parse_metric(m).modal for m in p["metrics"])

    runs = [(p["seed"], p["duration"], p["dt"]) for p in payloads]
    counts = collections.Counter(runs)
    order: list[list[tuple[dict[str, Any], Any, Any]]] = []
    open_groups: dict[str, list[tuple[dict[str, Any], Any, Any]]] = {}
    for p, run in zip(payloads, runs, strict=True):
        key = None
        if batchable(p) and counts[run] > 1:
            try:
                machine = case_machine(p["base"], p["overrides"])
                tbm = api.build(machine)
                solver = machine.solver
                key = json.dumps([load_signature(tbm, p["seed"]), solver.duration if run[1] is None else run[1],
                                  solver.dt if run[2] is None else run[2], solver.output_every],
                                 sort_keys=True, default=str)
            except Exception:  # reported by the case's own run
                key = None
        if key is None:
            order.append([(p, None, None)])
            continue
        group = open_groups.get(key)
        if group is None or len(group) == BATCH_CASES:
            group = open_groups[key] = []
            order.append(group)
        group.append((p, machine, tbm))
    return order


def _run_batch(group: list[tuple[dict[str, Any], Any, Any]]) -> Iterator[dict[str, Any]]:
    """Results of a group of :func:`_batches` evaluated together; should that fail, each case alone
    (so a failure is recorded against its own case). ``elapsed_s`` is the group's time shared out."""
    t0 = time.perf_counter()
    p0 = group[0][0]
    try:
        values = evaluate_cases([machine for _, machine, _ in group], p0["metrics"], transient=p0["transient"],
                                seed=p0["seed"], duration=p0["duration"], dt=p0["dt"],
                                tbms=[tbm for _, _, tbm in group])
    except Exception:
        for p, _, _ in group:
            yield run_case_task(p)
        return
    elapsed = (time.perf_counter() - t0) / len(group)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    for (p, _, _), vals in zip(group, values, strict=True):
        yield {"index": p["index"], "key": p["key"], "status": "done", "error": "", "worker": worker,
               "values": {k: float(v) for k, v in vals.items()}, "elapsed_s": elapsed}


def _seed_groups(payloads: Sequence[dict[str, Any]]) -> tuple[list[list[dict[str, Any]]], list[dict[str, Any]]]:
    """The payloads whose machines differ in their load seed only (the replicates of a case, same
    duration and step, default evaluator, time metrics), in groups of up to :data:`SEED_BATCH`
    with distinct seeds, and the other payloads."""
    from tbmdyn.machine.loader import machine_data

    groups: dict[str, list[dict[str, Any]]] = {}
    rest = []
    for p in payloads:
        key = None
        if p.get("evaluator") is None and any(not parse_metric(m).modal for m in p["metrics"]):
            try:
                data = machine_data(case_machine(p["base"], p["overrides"]))
                data.get("loads", {}).pop("seed", None)
                key = json.dumps([data, p["duration"], p["dt"], p["transient"], list(p["metrics"])], sort_keys=True,
                                 default=str)
            except Exception:  # reported by the case's own run
                key = None
        if key is None:
            rest.append(p)
        else:
            groups.setdefault(key, []).append(p)
    out = []
    for members in groups.values():
        chunk: list[dict[str, Any]] = []
        for p in members:
            if len(chunk) == SEED_BATCH or any(q["seed"] == p["seed"] for q in chunk):
                out.append(chunk)
                chunk = []
            chunk.append(p)
        out.append(chunk)
    singles = [g[0] for g in out if len(g) == 1]
    return [g for g in out if len(g) > 1], sorted(rest + singles, key=lambda p: p["index"])


def _run_seed_group(group: list[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    """Results of a group of :func:`_seed_groups` (:func:`evaluate_seeds`); should that fail, each
    case alone. ``elapsed_s`` is the group's time shared out."""
    t0 = time.perf_counter()
    p0 = group[0]
    try:
        with provided_files(p0.get("files") or {}):
            machine = case_machine(p0["base"], p0["overrides"])
            values = evaluate_seeds(machine, p0["metrics"], [p["seed"] for p in group], transient=p0["transient"],
                                    duration=p0["duration"], dt=p0["dt"])
    except Exception:
        for p in group:
            yield run_case_task(p)
        return
    elapsed = (time.perf_counter() - t0) / len(group)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    for p, vals in zip(group, values, strict=True):
        yield {"index": p["index"], "key": p["key"], "status": "done", "error": "", "worker": worker,
               "values": {k: float(v) for k, v in vals.items()}, "elapsed_s": elapsed}


def task_chunks(payloads: Sequence[dict[str, Any]], tasks: int = CHUNK_TASKS) -> list[list[dict[str, Any]]]:
    """The payloads in consecutive chunks, one Dask task each (:func:`run_chunk_task`).

    About ``tasks`` chunks, each of :data:`CHUNK_MODAL` cases for a modal sweep (within its bounds) and at most
    :data:`SEED_BATCH` for a time sweep (inside a chunk :func:`iter_batched` integrates the
    replicates of a case, and cases sharing their loads, together). The scheduler's round trip and the base
    machine's pickling (one copy per chunk: the payloads of a chunk share one base object) are paid
    once per chunk, not per case; a worker that dies loses at most the chunks it held.
    """
    if not payloads:
        return []
    modal = all(parse_metric(m).modal for m in payloads[0]["metrics"]) and payloads[0].get("evaluator") is None
    least, most = CHUNK_MODAL if modal else (1, SEED_BATCH)
    size = max(least, min(most, math.ceil(len(payloads) / max(1, tasks))))
    return [list(payloads[i:i + size]) for i in range(0, len(payloads), size)]


def run_chunk_task(payloads: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The results of a chunk of case payloads (:func:`iter_batched` in this process: a worker's
    task); never raises, a failure is the case's own ``failed`` result."""
    return list(iter_batched(payloads))


def iter_batched(payloads: Sequence[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    """Run the case tasks in this process, batching those that share their loads (:func:`_batches`),
    each group with one BLAS thread (reproducible numbers, :mod:`tbmdyn.runtime`). Cases that
    differ in their load seed only (a case's replicates) run together first
    (:func:`evaluate_seeds`)."""
    seed_groups, payloads = _seed_groups(payloads)
    for group in seed_groups:
        with one_blas_thread():
            results = list(_run_seed_group(group))
        yield from results
    for group in _batches(payloads):
        with one_blas_thread():
            results = [run_case_task(group[0][0])] if len(group) == 1 else list(_run_batch(group))
        yield from results
