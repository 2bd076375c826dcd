"""Modal-only sweeps: cases per second of the fast path against its bound, one ``eigh``.

All on one core (one BLAS thread), the default machine, ``freq:`` metrics only:

1. one generalized ``scipy.linalg.eigh`` of the 64-DOF (K, M): the bound of a case;
2. the general path of a case (``case_machine`` + :func:`tbmdyn.api.modal`): what a case cost
   before the fast path;
3. the fast path of a case (:func:`tbmdyn.studies.evaluate.run_case_task`, which takes
   :mod:`tbmdyn.studies.modal_fast`) over a grid varying a mesh stiffness and a mass: evaluation
   only;
4. the whole ``run_sweep`` of the same 1,000 cases with ``jobs=1``, store writes included (one
   log line per case; the NetCDF file written whole at the start and the end, whose first write in
   a process imports xarray and, through it, dask: a fixed cost of 1-4 s, not a per-case one), and
   what it adds per case to the evaluation.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from benchmarks.common import best_of

N_CASES = 1000
METRICS = ["freq:2", "freq:9", "freq:20"]


def _best(fn, repeats: int) -> float:
    return best_of(fn, repeats)[0]


def run() -> list[dict]:
    import scipy.linalg as sla

    import tbmdyn
    from tbmdyn import api
    from tbmdyn.machine.loader import machine_data
    from tbmdyn.runtime import one_blas_thread
    from tbmdyn.studies import Execution, build_cases, run_sweep
    from tbmdyn.studies.cases import case_machine
    from tbmdyn.studies.evaluate import run_case_task

    machine = tbmdyn.load_machine()
    cases = build_cases(machine, ["drive.mesh_stiffness=1e9:3e9:40", "cutterhead.center_mass=20000:40000:25"])
    assert len(cases) == N_CASES
    base = machine_data(machine)
    payloads = [{"index": i, "key": c.key, "base": base, "overrides": list(c.overrides), "metrics": METRICS,
                 "transient": 1.0, "seed": 0, "duration": None, "dt": None, "evaluator": None, "files": {}}
                for i, c in enumerate(cases)]
    with one_blas_thread():
        tbm = api.build(machine)
        M, K = tbm.matrices.M, tbm.matrices.K
        eigh = _best(lambda: [sla.eigh(K, M) for _ in range(50)], 5) / 50
        slow = _best(lambda: [api.modal(case_machine(base, c.overrides)) for c in cases[:20]], 2) / 20
        run_case_task(payloads[0])  # the base's fast path built once (as in a sweep)
        t = time.perf_counter()
        results = [run_case_task(p) for p in payloads]
        fast = (time.perf_counter() - t) / N_CASES
        t = time.perf_counter()  # the bound timed the way the cases are: a mean, right after them
        for _ in range(N_CASES):
            sla.eigh(K, M)
        eigh_mean = (time.perf_counter() - t) / N_CASES
    assert all(r["status"] == "done" for r in results)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        res = run_sweep(machine, cases, METRICS, Path(tmp) / "s.nc", execution=Execution(jobs=1, progress=False))
        whole = time.perf_counter() - t
    assert res.computed == N_CASES and res.failed == 0
    return [
        {"metric": "one eigh, 64 DOF (K, M)", "value": eigh * 1e3, "unit": "ms", "note": "the bound of a case"},
        {"metric": "general path per case (case_machine + api.modal)", "value": slow * 1e3, "unit": "ms",
         "note": f"{1 / slow:.0f} cases/s; {slow / eigh:.1f}x one eigh"},
        {"metric": f"one eigh, mean of {N_CASES} right after the cases", "value": eigh_mean * 1e3, "unit": "ms",
         "note": "the bound timed as the cases are (on a busy machine the best-of above is lower)"},
        {"metric": "fast path, evaluation only", "value": 1 / fast, "unit": "cases/s",
         "note": f"{fast * 1e3:.2f} ms per case = {fast / eigh:.2f}x the best eigh, {fast / eigh_mean:.2f}x "
                 "the mean eigh; target >= 500 cases/s"},
        {"metric": f"run_sweep of {N_CASES} modal cases, jobs=1, store included", "value": N_CASES / whole,
         "unit": "cases/s", "note": f"{whole:.1f} s = {whole / N_CASES / eigh:.2f}x one eigh per case; "
                                    f"{(whole / N_CASES - fast) * 1e3:.2f} ms per case beyond the evaluation"},
    ]


if __name__ == "__main__":
    for row in run():
        print(row)
