"""Where the time of ``tbmdyn simulate -o X --duration 60`` goes, phase by phase, in one fresh process.

Not a ``bench_*`` module (``make bench`` does not run it): ``PYTHONPATH=src python
benchmarks/simulate_phases.py [DURATION]`` runs the command twice in this process through the
typer app, the second time with the library's functions wrapped by timers, and prints each
phase's wall time, its main-thread (or worker-thread) CPU time and its share of the second run's
wall time. The first run includes the imports and the loading of the cached numba kernels:
their cost is the difference of the two runs' totals. Then the Newmark kernel alone on the same
number of steps (``bench_newmark``'s system, in this process): the bound the command is measured
against. The loads and the FIR filter run in worker threads beside the kernel: their wall
time overlaps the kernel's. Works on trees without the newer functions (they are skipped), so the
same script measures a branch and its base.
"""

from __future__ import annotations

import functools
import os
import sys
import time
from pathlib import Path

PHASES = [  # (module, attribute path, label)
    ("tbmdyn.cli.run_commands", "machine_from_options", "machine load and validation"),
    ("tbmdyn.api", "build", "model build (matrices, modal damping)"),
    ("tbmdyn.excitation.loads", "make_loads", "load generator set-up"),
    ("tbmdyn.excitation.loads", "CutterLoads.mean_loads", "mean loads"),
    ("tbmdyn.analysis.response", "_Run.setup", "static state, time-domain C and K"),
    ("tbmdyn.analysis.newmark.packing", "SystemModel.chunk_terms", "contact schedule per chunk"),
    ("tbmdyn.excitation.loads", "CutterLoads.body_loads", "load generation (loads thread)"),
    ("tbmdyn.analysis.response", "generalized_load", "generalized force (loads thread)"),
    ("tbmdyn.analysis.response", "generalized_rows", "generalized force (loads thread)"),
    ("tbmdyn.analysis.newmark.packing", "check_force_rows", "force rows checked"),
    ("tbmdyn.analysis.newmark.driver", "newmark_chunk", "Newmark kernel"),
    ("tbmdyn.analysis.newmark.decimate", "FirDecimator.push", "FIR decimation (FIR thread)"),
    ("tbmdyn.analysis.newmark.decimate", "FirDecimator.finish", "FIR decimation (FIR thread)"),
    ("tbmdyn.analysis.response", "_result", "result assembly (x_s added, attributes)"),
    ("tbmdyn.analysis.response_data", "ResponseResult.to_netcdf", "dataset building and writing"),
    ("tbmdyn.analysis.response_data", "ResponseResult.body_summary", "statistics and summary"),
    ("tbmdyn.analysis.response_data", "ResponseResult.body_summary_table", "statistics and summary"),
    ("tbmdyn.cli.run_commands", "print_summary", "printing the table"),
]


def _wrap(acc: dict, module: str, path: str, label: str) -> None:
    import importlib

    owner = importlib.import_module(module)
    *parents, name = path.split(".")
    for p in parents:
        owner = getattr(owner, p, None)
    fn = getattr(owner, name, None) if owner is not None else None
    if fn is None:
        return

    @functools.wraps(fn)
    def timed(*args, **kwargs):
        t, c = time.perf_counter(), time.thread_time()
        try:
            return fn(*args, **kwargs)
        finally:
            entry = acc.setdefault(label, [0.0, 0.0])
            entry[0] += time.perf_counter() - t
            entry[1] += time.thread_time() - c

    setattr(owner, name, timed)


def main(duration: str = "60") -> None:
    from tbmdyn.runtime import single_thread_blas_env

    single_thread_blas_env()  # as `tbmdyn.cli.main` does before numpy loads: the command's one BLAS thread
    t = time.perf_counter()
    from tbmdyn.cli import app

    cli_import = time.perf_counter() - t

    out = Path(os.environ.get("TMPDIR", "/tmp")) / f"tbmdyn-phases-{os.getpid()}.nc"
    args = ["simulate", "-o", str(out), "--duration", duration]

    def run() -> tuple[float, float]:
        t, c = time.perf_counter(), time.process_time()
        stdout, sys.stdout = sys.stdout, open(os.devnull, "w")  # noqa: SIM115 - restored below
        try:
            app(args, standalone_mode=False)
        finally:
            sys.stdout.close()
            sys.stdout = stdout
        return time.perf_counter() - t, time.process_time() - c

    w1, c1 = run()
    acc: dict[str, list[float]] = {}
    for module, path, label in PHASES:
        _wrap(acc, module, path, label)
    w2, c2 = run()
    out.unlink(missing_ok=True)
    table = {label: list(v) for label, v in acc.items()}  # before the kernel alone adds to the kernel's row
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks.bench_simulate import kernel_seconds

    steps = round(float(duration) / 1e-4)
    kernel = kernel_seconds(steps)
    print(f"load average {os.getloadavg()[0]:.1f}; `import tbmdyn.cli` {cli_import:.2f} s; run 1 (fresh): {w1:.2f} s "
          f"wall, {c1:.2f} s CPU; run 2 (same process): {w2:.2f} s wall, {c2:.2f} s CPU; imports in the command and "
          f"kernel loading ~ {w1 - w2:.2f} s wall, {c1 - c2:.2f} s CPU")
    print(f"the Newmark kernel alone, {steps} steps, in this process: {kernel:.2f} s; run 1 / kernel: "
          f"{w1 / kernel:.2f}x wall, {c1 / kernel:.2f}x CPU; run 2 / kernel: {w2 / kernel:.2f}x wall, "
          f"{c2 / kernel:.2f}x CPU")
    print("| phase | wall s | CPU s | share of run 2 |\n|---|---|---|---|")
    for label, (wall, cpu) in table.items():
        print(f"| {label} | {wall:.3f} | {cpu:.3f} | {100 * wall / w2:.0f} % |")


if __name__ == "__main__":
    main(*sys.argv[1:2])
