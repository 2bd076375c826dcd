"""Time sweeps against the Newmark kernel: model-steps per CPU second, in one process and in two.

Two sweeps of 4-s cases (4e4 steps at dt = 1e-4 s, one load seed for all, ``seed_mode="common"``):

* **speed**: the ``speed`` study's 29 cases (the five engineering speeds and 1-7 rpm in 0.25 rpm
  steps, the study's metrics): every case its own loads, all on the base's model;
* **stiffness**: 16 cases, 4 motor-shaft stiffnesses x 4 motor inertias, ``rms:center.z``: every
  case its own model, all on the same loads (integrated 8 or fewer together).

* **speed grid**: 116 speeds from 1 to 7 rpm, the ``speed`` study's metrics: the first kind at four
  times the size, long enough (about 9 s of CPU) that the workers' start and the last chunk's wait
  are a small part of it: the steady state of a sweep of thousands of cases.

Each runs with ``jobs=1`` (this process) and ``jobs=2`` (worker processes) into its own store.
Figures per run: cases/min (wall), and the model-steps per CPU second (this process and its
workers, ``getrusage``) of the compute phase (the sweep's CPU less that of the same sweep run
again on its finished store: validation, store read and writes; a two-case sweep of each kind
runs first, so the first imports are not in it) against the Newmark kernel alone on the default
machine's system (every 10th step kept, no filter: ``bench_dask.kernel_rate``) measured in this
process just before each sweep (bound 1; issue 15 asks >= 0.8 per worker). On a shared machine the
wall figures depend on the other load; the CPU figures much less. Two more rows: the kernel's
steps per CPU second with two copies running at once (one per core, ``kernel_rate_together``)
against one alone, the bound of a worker's rate when both cores work; and the speed grid's wall
time with one process against two workers (issue 15 asks >= 1.8x; bound 2 times the first row).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

DURATION_S = 4.0
TRANSIENT_S = 1.0
DT = 1e-4
GRID_CASES = 116


def _sweep(machine, cases, metrics, store: Path, jobs: int) -> dict[str, float]:
    """Wall and CPU s of the sweep, and CPU s of its fixed part (rerun on the finished store)."""
    from benchmarks.bench_dask import Clock
    from tbmdyn.studies import Execution, RunSettings, run_sweep

    out = {}
    for overwrite in (True, False):
        clock = Clock()
        res = run_sweep(machine, cases, metrics, store, run=RunSettings(duration=DURATION_S, dt=DT,
                                                                        transient=TRANSIENT_S),
                        execution=Execution(jobs=jobs), seed_mode="common", overwrite=overwrite)
        wall, cpu = clock.read()
        if overwrite:
            assert res.failed == 0 and res.computed == len(cases), res
            out.update(wall=wall, cpu=cpu)
        else:
            assert res.skipped == len(cases), res
            out["fixed_cpu"] = cpu
    out["compute_cpu"] = max(out["cpu"] - out["fixed_cpu"], 1e-9)
    return out


def run() -> list[dict]:
    from benchmarks.bench_dask import kernel_rate, kernel_rate_together
    from tbmdyn import api
    from tbmdyn.machine.loader import load_machine
    from tbmdyn.runtime import single_thread_blas
    from tbmdyn.studies import Execution, RunSettings, run_sweep
    from tbmdyn.studies.cases import build_cases
    from tbmdyn.studies.paper import SPECS, study_cases

    single_thread_blas()
    machine = load_machine()
    api.simulate(machine, duration=0.05)  # the numba kernels compiled (or loaded from their cache) first
    steps = round(DURATION_S / DT)
    sweeps = {
        "speed study": (study_cases("speed", machine, replicates=1, duration=DURATION_S), SPECS["speed"].metrics),
        "stiffness x inertia": (build_cases(machine, ["drive.motor_shaft_stiffness=2e6:9e6:4",
                                                      "drive.motor_inertia=800:1600:4"]), ["rms:center.z"]),
        "speed grid": (build_cases(machine, [f"operation.speed_rpm=1:7:{GRID_CASES}"]), SPECS["speed"].metrics),
    }
    with tempfile.TemporaryDirectory() as tmp:  # first imports (the store's xarray) and first-call costs apart
        for label, (cases, metrics) in sweeps.items():
            store = Path(tmp) / f"{label.replace(' ', '_')}.nc"
            run_sweep(machine, cases[:2], metrics, store, execution=Execution(jobs=1),
                      run=RunSettings(duration=0.05, dt=DT, transient=0.01), seed_mode="common")
    alone, together = 0.0, [0.0, 0.0]
    for _ in range(3):  # alternated, the best of each: the bound's own noise is ~10 %
        alone = max(alone, kernel_rate(steps)[1])
        together = [max(a, cpu) for a, (_, cpu) in zip(together, kernel_rate_together(steps, copies=2), strict=True)]
    rows = [{"metric": "kernel, two copies at once (one per core) / one alone", "value": sum(together) / 2 / alone,
             "unit": "x steps per CPU s", "note": f"{alone:.3g} alone; {', '.join(f'{c:.3g}' for c in together)} "
                                                  "together: the bound of a worker's rate with both cores busy"}]
    walls = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, (cases, metrics) in sweeps.items():
            for jobs in (1, 2):
                _, kernel_cpu = kernel_rate(steps)  # the bound just before the sweep (the load drifts)
                r = _sweep(machine, cases, metrics, Path(tmp) / f"{label.replace(' ', '_')}{jobs}.nc", jobs)
                walls[label, jobs] = r["wall"]
                per_cpu = len(cases) * steps / r["compute_cpu"]
                rows.append({"metric": f"{label}, {len(cases)} cases x {DURATION_S:g} s, jobs={jobs}",
                             "value": per_cpu / kernel_cpu, "unit": "x the kernel's model-steps per CPU s",
                             "note": f"{per_cpu:.3g} model-steps per CPU s in the compute phase "
                                     f"({r['compute_cpu'] / len(cases) * 1e3:.1f} ms CPU per case; whole sweep "
                                     f"{r['cpu']:.2f} s CPU, {r['wall']:.1f} s wall = "
                                     f"{60 * len(cases) / r['wall']:.0f} cases/min); the kernel alone just "
                                     f"before: {kernel_cpu:.3g} steps per CPU s; bound 1, issue 15: >= 0.8"})
    for label, (cases, _) in sweeps.items():
        rows.append({"metric": f"{label}, {len(cases)} cases: wall, jobs=1 / jobs=2", "unit": "x",
                     "value": walls[label, 1] / walls[label, 2],
                     "note": f"{walls[label, 1]:.2f} s / {walls[label, 2]:.2f} s; issue 15: >= 1.8 (bound 2 x the "
                             "kernel's two-copy ratio above)"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
