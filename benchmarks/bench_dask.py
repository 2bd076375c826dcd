"""Scale-out: sweeps on a local Dask cluster of 1 and of 2 workers, against the kernel's bound.

Two sweeps, each run with ``Execution(workers=1)`` and ``Execution(workers=2)`` into its own store:

* **modal**: 10^4 cases (a 100 x 100 grid of the motor shaft stiffness and the motor inertia),
  metrics ``freq:1`` and ``freq:9``: one eigenvalue problem of the 64-DOF machine per case, no time
  integration (a real case of a few ms: what a design search runs by the thousand);
* **time**: 16 cases (4 x 4 of the same two parameters), 4 s of machine time each at dt = 1e-4 s
  (4e4 steps, the ``speed`` study's length), metric ``rms:center.z`` after 1 s, one load seed for
  all (``seed_mode="common"``: the cases of a task that share their loads are integrated together).

Each figure is taken within this run. The wall time of a sweep includes the cluster's start-up,
the validation of every case's machine in the calling process, the workers' first imports, the
tasks and the store; its fixed part (everything but computing the cases) is measured as the same
sweep run again on its finished store (every case found done: validation, store read and write)
plus the start-up of a cluster of the same size whose workers each run one case (imports,
kernels loaded from numba's cache), and the compute phase is the difference. Figures: cases/s
for 1 and 2 workers, the scaling efficiency ``T1 / (2 T2)`` of the whole sweep and of its
compute phase (bound 1: two workers twice as fast as one), and for the time sweep the
model-steps/s per worker against the Newmark kernel alone on the same machine's system in this
process (bound 1; the issue asks >= 0.8). Beside each wall figure the CPU time (this process and
the cluster's workers, from ``getrusage``): on a shared machine the wall figures depend on what
else runs (with ``sched_autogroup`` all processes of one session share one CPU share, so a second
worker may get no more CPU than the first had alone), while the CPU per case of 1 vs 2 workers
shows whether a second worker adds work per case (bound 1), and the model-steps per CPU second
against the kernel's the time sweep's share of work outside the kernel.

``TBMDYN_BENCH_DASK_CASES`` lowers the number of modal cases for a quick look (a square).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

CASES_ENV = "TBMDYN_BENCH_DASK_CASES"
TIME_SIDE = 4
TIME_DURATION_S = 4.0
TIME_TRANSIENT_S = 1.0
DT = 1e-4
WORKERS = (1, 2)


class Clock:
    """Wall time and CPU time (this process, plus its children that ended: the local cluster's
    workers, counted when the cluster closes) since it was made, s."""

    def __init__(self) -> None:
        self.wall0, self.cpu0 = time.perf_counter(), self._cpu()

    @staticmethod
    def _cpu() -> float:
        import resource

        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return time.process_time() + kids.ru_utime + kids.ru_stime

    def read(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall0, self._cpu() - self.cpu0


def kernel_rate(n_steps: int) -> tuple[float, float]:
    """Steps per wall second and per CPU second of the Newmark kernel alone on the default
    machine's system (best of 5 each, one BLAS thread): the bound of a time case's model-steps."""
    import numpy as np

    from benchmarks.common import default_time_domain
    from tbmdyn.analysis.newmark import integrate
    from tbmdyn.runtime import one_blas_thread

    tbm, C, K, _x_s, mesh = default_time_domain()
    M = tbm.matrices.M
    f = np.zeros((n_steps + 1, M.shape[0]))
    f[:, 0] = 1e3 * np.sin(2 * np.pi * 3.0 * DT * np.arange(n_steps + 1))
    wall = cpu = math.inf
    with one_blas_thread():
        integrate(M, C, K, f[:11], DT, 10, mesh=mesh, output_every=10)  # compiled or loaded first
        for _ in range(5):
            w0, c0 = time.perf_counter(), time.process_time()
            integrate(M, C, K, f, DT, n_steps, mesh=mesh, output_every=10)
            wall, cpu = min(wall, time.perf_counter() - w0), min(cpu, time.process_time() - c0)
    return n_steps / wall, n_steps / cpu


def kernel_rate_together(n_steps: int, copies: int = 2) -> list[tuple[float, float]]:
    """:func:`kernel_rate` in ``copies`` forked processes started together (one per core): each
    copy's steps per wall and per CPU second while the others run. What a sweep's workers can
    reach at most: on this VM two busy cores share the host core's caches, memory and clock, so a
    kernel's steps per CPU second with both cores busy is below its rate alone."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    start = ctx.Barrier(copies)
    queue = ctx.SimpleQueue()

    def one() -> None:
        start.wait()
        queue.put(kernel_rate(n_steps))

    procs = [ctx.Process(target=one) for _ in range(copies)]
    for p in procs:
        p.start()
    rates = [queue.get() for _ in procs]
    for p in procs:
        p.join()
    return rates


def cluster_start(workers: int, warm: dict) -> None:
    """Start a local cluster of ``workers`` single-threaded worker processes, connect to it as a
    sweep does, have every worker run the case payload ``warm`` once (its imports, kernels loaded
    from numba's cache, the base machine's fast path), then close it."""
    import logging

    from distributed import Client, LocalCluster

    from tbmdyn.studies.evaluate import run_case_task

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.CRITICAL)
    client = Client(cluster, set_as_default=False)
    client.wait_for_workers(workers)
    done = client.run(run_case_task, warm)
    assert all(r["status"] == "done" for r in done.values()), done
    client.close()
    cluster.close()


def warm_payload(machine, metrics: list[str], duration: float | None) -> dict:
    """A one-case payload of the sweep's kind (a short run for a time sweep)."""
    from tbmdyn.machine.loader import machine_data

    return {"index": 0, "key": "warm", "base": machine_data(machine), "overrides": [], "metrics": metrics,
            "transient": 0.0, "seed": 1, "duration": duration, "dt": DT, "evaluator": None, "files": {}}


def measure_sweep(machine, cases, metrics, store: Path, workers: int, warm: dict, **kw) -> dict[str, float]:
    """Wall and CPU time (s; CPU: this process and the cluster's workers) of the sweep on a local
    cluster of ``workers``, and of its fixed part: the same sweep again on its finished store
    (validation, store read and write; nothing to compute, no cluster) plus the start-up of a
    cluster of the same size with its workers warmed up (:func:`cluster_start`)."""
    from tbmdyn.studies import Execution, run_sweep

    clock = Clock()
    cluster_start(workers, warm)
    fixed_wall, fixed_cpu = clock.read()
    out = {}
    for overwrite in (True, False):
        clock = Clock()
        res = run_sweep(machine, cases, metrics, store, execution=Execution(workers=workers), overwrite=overwrite,
                        **kw)
        wall, cpu = clock.read()
        expect = (len(cases), 0) if overwrite else (0, len(cases))
        assert res.failed == 0 and (res.computed, res.skipped) == expect, res
        if overwrite:
            out.update(wall=wall, cpu=cpu)
        else:
            fixed_wall, fixed_cpu = fixed_wall + wall, fixed_cpu + cpu
    out.update(fixed_wall=fixed_wall, fixed_cpu=fixed_cpu, compute_wall=max(out["wall"] - fixed_wall, 1e-9),
               compute_cpu=max(out["cpu"] - fixed_cpu, 1e-9))
    return out


def scaling_rows(label: str, n: int, runs: dict[int, dict[str, float]]) -> list[dict]:
    rows = []
    for w, r in runs.items():
        rows.append({"metric": f"{label}: {n} cases, {w} Dask worker(s)", "value": n / r["wall"], "unit": "cases/s",
                     "note": f"{r['wall']:.1f} s wall, of it {r['fixed_wall']:.1f} s fixed (validation, cluster, "
                             f"store); compute phase {n / r['compute_wall']:.3g} cases/s, "
                             f"{r['compute_cpu'] / n * 1e3:.2f} ms CPU per case (client + workers)"})
    a, b = runs[1], runs[2]
    rows.append({"metric": f"{label}: scaling efficiency, 2 workers vs 1", "value": a["wall"] / (2 * b["wall"]),
                 "unit": "x", "note": f"bound 1 (speed-up {a['wall'] / b['wall']:.2f}x whole sweep); compute phase "
                                      f"{a['compute_wall'] / (2 * b['compute_wall']):.2f} (speed-up "
                                      f"{a['compute_wall'] / b['compute_wall']:.2f}x, issue: >= 1.8x)"})
    rows.append({"metric": f"{label}: CPU per case, 1 worker / 2 workers", "value": a["compute_cpu"] / b["compute_cpu"],
                 "unit": "x", "note": "compute phase, client + workers; bound 1 (a second worker adds no work per "
                                      "case): the speed-up on two idle cores is at most 2x this"})
    return rows


def run() -> list[dict]:
    try:
        import distributed  # noqa: F401
    except ImportError:
        from benchmarks.run import Skipped

        raise Skipped("dask.distributed is not installed") from None
    from tbmdyn.machine.loader import load_machine
    from tbmdyn.studies import RunSettings
    from tbmdyn.studies.cases import build_cases

    n = int(os.environ.get(CASES_ENV, "10000"))
    side = max(2, math.isqrt(n))
    machine = load_machine()
    grid = ["drive.motor_shaft_stiffness=2e6:9e6:{}", "drive.motor_inertia=800:1600:{}"]
    modal_cases = build_cases(machine, [g.format(side) for g in grid])
    time_cases = build_cases(machine, [g.format(TIME_SIDE) for g in grid])
    steps = round(TIME_DURATION_S / DT)
    kernel_wall, kernel_cpu = kernel_rate(steps)
    run_settings = RunSettings(duration=TIME_DURATION_S, dt=DT, transient=TIME_TRANSIENT_S)
    modal, timed = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for w in WORKERS:
            modal[w] = measure_sweep(machine, modal_cases, ["freq:1", "freq:9"], Path(tmp) / f"m{w}.nc", w,
                                     warm_payload(machine, ["freq:1"], None))
            timed[w] = measure_sweep(machine, time_cases, ["rms:center.z"], Path(tmp) / f"t{w}.nc", w,
                                     warm_payload(machine, ["rms:center.z"], 0.05), run=run_settings,
                                     seed_mode="common")
    rows = [{"metric": "Newmark kernel alone, default machine", "value": kernel_wall, "unit": "steps/s",
             "note": f"{steps} steps, dt = {DT:g} s, best of 3, this process; {kernel_cpu:.3g} steps per CPU s"}]
    rows += scaling_rows("modal sweep", len(modal_cases), modal)
    rows += scaling_rows("time sweep", len(time_cases), timed)
    model_steps = len(time_cases) * steps
    for w, r in timed.items():
        per_worker, per_cpu = model_steps / (r["compute_wall"] * w), model_steps / r["compute_cpu"]
        rows.append({"metric": f"time sweep, model-steps/s per worker, {w} worker(s) / kernel",
                     "value": per_worker / kernel_wall, "unit": "x",
                     "note": f"{per_worker:.3g} model-steps/s per worker in the compute phase "
                             f"({len(time_cases)} x {steps} steps); per CPU s {per_cpu:.3g} = "
                             f"{per_cpu / kernel_cpu:.2f}x the kernel's; bound 1, issue: >= 0.8"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
