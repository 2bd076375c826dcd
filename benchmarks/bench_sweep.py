"""Sweep throughput: cases per minute of the ``speed`` study, one process vs local worker processes.

Both runs use the same 29 cases (the five engineering speeds and 1-7 rpm in 0.25 rpm steps, one
load seed, 4 s of machine time each at dt = 1e-4 s, metrics of the study) and write their own
store, so the parallel figure includes process start-up and the store writes.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

DURATION_S = 4.0
TRANSIENT_S = 1.0


def _rate(machine, cases, metrics, store: Path, jobs: int) -> tuple[float, float]:
    from tbmdyn.studies import Execution, RunSettings, run_sweep

    t0 = time.perf_counter()
    res = run_sweep(machine, cases, metrics, store, run=RunSettings(duration=DURATION_S, transient=TRANSIENT_S),
                    execution=Execution(jobs=jobs), seed_mode="common", overwrite=True)
    elapsed = time.perf_counter() - t0
    assert res.failed == 0 and res.computed == len(cases)
    return 60.0 * len(cases) / elapsed, elapsed


def run() -> list[dict]:
    from tbmdyn import api
    from tbmdyn.machine.loader import load_machine
    from tbmdyn.studies.paper import SPECS, study_cases

    machine = load_machine()
    api.simulate(machine, duration=0.05)  # the numba kernel compiled (or loaded from its cache) first
    cases = study_cases("speed", machine, replicates=1, duration=DURATION_S)
    metrics = SPECS["speed"].metrics
    jobs = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        serial, t_serial = _rate(machine, cases, metrics, Path(tmp) / "serial.nc", 1)
        parallel, t_parallel = _rate(machine, cases, metrics, Path(tmp) / "parallel.nc", jobs)
    note = f"{len(cases)} cases x {DURATION_S:g} s machine time"
    return [
        {"metric": "speed study, 1 process", "value": serial, "unit": "cases/min",
         "note": f"{note}, {t_serial:.1f} s"},
        {"metric": f"speed study, {jobs} worker processes", "value": parallel, "unit": "cases/min",
         "note": f"{note}, {t_parallel:.1f} s"},
        {"metric": "parallel speed-up", "value": parallel / serial, "unit": "x",
         "note": f"{jobs} cores (shared machine: the figure depends on the other load)"},
    ]


if __name__ == "__main__":
    for row in run():
        print(row)
