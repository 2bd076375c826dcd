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
process (bound 1; the issue asks >= 0.8).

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


def kernel_steps_per_s(n_steps: int) -> float:
    """Steps/s of the Newmark kernel alone on the default machine's system (best of 3, one BLAS
    thread): the bound of a time case's model-steps/s."""
    import numpy as np

    from benchmarks.common import best_of, default_time_domain
    from tbmdyn.analysis.newmark import integrate
    from tbmdyn.runtime import one_blas_thread

    tbm, C, K, _x_s, mesh = default_time_domain()
    M = tbm.matrices.M
    f = np.zeros((n_steps + 1, M.shape[0]))
    f[:, 0] = 1e3 * np.sin(2 * np.pi * 3.0 * DT * np.arange(n_steps + 1))
    with one_blas_thread():
        integrate(M, C, K, f[:11], DT, 10, mesh=mesh, output_every=10)  # compiled or loaded first
        best, _ = best_of(lambda: integrate(M, C, K, f, DT, n_steps, mesh=mesh, output_every=10), 3)
    return n_steps / best


def cluster_start(workers: int, warm: dict) -> float:
    """Wall time (s) to start a local cluster of ``workers`` single-threaded worker processes,
    connect to it as a sweep does, and have every worker run the case payload ``warm`` once (its
    imports, kernels loaded from numba's cache, the base machine's fast path), then close it."""
    import logging

    from distributed import Client, LocalCluster

    from tbmdyn.studies.evaluate import run_case_task

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.CRITICAL)
    client = Client(cluster, set_as_default=False)
    client.wait_for_workers(workers)
    done = client.run(run_case_task, warm)
    wall = time.perf_counter() - t0
    assert all(r["status"] == "done" for r in done.values()), done
    client.close()
    cluster.close()
    return wall


def warm_payload(machine, metrics: list[str], duration: float | None) -> dict:
    """A one-case payload of the sweep's kind (a short run for a time sweep)."""
    from tbmdyn.machine.loader import machine_data

    return {"index": 0, "key": "warm", "base": machine_data(machine), "overrides": [], "metrics": metrics,
            "transient": 0.0, "seed": 1, "duration": duration, "dt": DT, "evaluator": None, "files": {}}


def sweep_wall(machine, cases, metrics, store: Path, workers: int, warm: dict, **kw) -> tuple[float, float]:
    """Wall time (s) of the sweep on a local cluster of ``workers``, and its fixed part: the same
    sweep again on its finished store (validation, store read and write; nothing to compute, no
    cluster) plus the start-up of a cluster of the same size with its workers warmed up
    (:func:`cluster_start`)."""
    from tbmdyn.studies import Execution, run_sweep

    times = [0.0, cluster_start(workers, warm)]
    for overwrite in (True, False):
        t0 = time.perf_counter()
        res = run_sweep(machine, cases, metrics, store, execution=Execution(workers=workers), overwrite=overwrite,
                        **kw)
        times[0 if overwrite else 1] += time.perf_counter() - t0
        expect = (len(cases), 0) if overwrite else (0, len(cases))
        assert res.failed == 0 and (res.computed, res.skipped) == expect, res
    return times[0], times[1]


def scaling_rows(label: str, n: int, walls: dict[int, tuple[float, float]]) -> list[dict]:
    rows = []
    for w, (wall, fixed) in walls.items():
        rows.append({"metric": f"{label}: {n} cases, {w} Dask worker(s)", "value": n / wall, "unit": "cases/s",
                     "note": f"{wall:.1f} s wall, of it {fixed:.1f} s fixed (validation, cluster, store); "
                             f"compute phase {n / max(wall - fixed, 1e-9):.3g} cases/s"})
    (t1, f1), (t2, f2) = walls[1], walls[2]
    c1, c2 = t1 - f1, t2 - f2
    rows.append({"metric": f"{label}: scaling efficiency, 2 workers vs 1", "value": t1 / (2 * t2), "unit": "x",
                 "note": f"bound 1 (speed-up {t1 / t2:.2f}x whole sweep); compute phase {c1 / (2 * c2):.2f} "
                         f"(speed-up {c1 / c2:.2f}x, issue: >= 1.8x)"})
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
    kernel = kernel_steps_per_s(steps)
    run_settings = RunSettings(duration=TIME_DURATION_S, dt=DT, transient=TIME_TRANSIENT_S)
    modal, timed = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for w in WORKERS:
            modal[w] = sweep_wall(machine, modal_cases, ["freq:1", "freq:9"], Path(tmp) / f"m{w}.nc", w,
                                  warm_payload(machine, ["freq:1"], None))
            timed[w] = sweep_wall(machine, time_cases, ["rms:center.z"], Path(tmp) / f"t{w}.nc", w,
                                  warm_payload(machine, ["rms:center.z"], 0.05), run=run_settings,
                                  seed_mode="common")
    rows = [{"metric": "Newmark kernel alone, default machine", "value": kernel, "unit": "steps/s",
             "note": f"{steps} steps, dt = {DT:g} s, best of 3, this process"}]
    rows += scaling_rows("modal sweep", len(modal_cases), modal)
    rows += scaling_rows("time sweep", len(time_cases), timed)
    for w, (wall, fixed) in timed.items():
        per_worker = len(time_cases) * steps / ((wall - fixed) * w)
        rows.append({"metric": f"time sweep, model-steps/s per worker, {w} worker(s) / kernel",
                     "value": per_worker / kernel, "unit": "x",
                     "note": f"{per_worker:.3g} model-steps/s per worker in the compute phase "
                             f"({len(time_cases)} x {steps} steps); bound 1, issue: >= 0.8"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
