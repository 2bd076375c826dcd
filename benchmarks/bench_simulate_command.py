"""``tbmdyn simulate -o X --duration 60`` (6e5 steps at dt = 1e-4) against its kernel, with the breakdown.

Issue 15's target: <= 1.5 s wall in a fresh process with a warm numba cache, on a quiet 2-core
machine, where the Newmark kernel alone takes about 0.67 s. On a shared machine the seconds
move with the load, so every figure here comes with its bound measured in the same run:

* the command as a user runs it: best of :data:`REPEATS` fresh processes (wall; CPU of all
  threads, user + system), each followed by the kernel alone on the same 6e5 steps in this
  process (``bench_newmark``'s system, every 10th step kept), so both see the same minutes' load;
* the floor the libraries set before tbmdyn does anything: a fresh interpreter, and a fresh
  interpreter that imports numba and calls one cached tbmdyn kernel (numba's import, its
  target-context refresh on the first cached dispatch, which also imports ``scipy.linalg`` for
  its BLAS check, and the load of that one kernel), CPU seconds, best of :data:`REPEATS`;
* where one fresh run's CPU goes, phase by phase (``benchmarks/simulate_fresh.py``: exclusive
  CPU seconds per phase; the loads and FIR threads run beside the main thread's kernel).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.bench_simulate import N_STEPS, command_env, kernel_seconds, run_command

REPEATS = 5
TARGET_S = 1.5
QUIET_KERNEL_S = 0.67
HERE = Path(__file__).resolve().parent

_FLOOR = """
import resource, sys
{body}
print(sum(resource.getrusage(resource.RUSAGE_SELF)[:2]))
"""
_OTHERS = "import typer, pydantic, h5netcdf, h5py._hl.dims, rich.console, rich.table, tomllib"
_NUMBA = "from tbmdyn.analysis.newmark.kernels import cycles_high\ncycles_high(0.5, 0.3)"
FLOORS = {
    "a fresh interpreter (python -c pass)": "pass",
    "+ import numpy": "import numpy",
    "+ numba: import, first cached dispatch (one tbmdyn kernel)": _NUMBA,
    "+ typer, pydantic, h5netcdf, rich (every third-party import of simulate)": f"{_NUMBA}\n{_OTHERS}",
    "the same without numba (what kernels compiled ahead of time would leave)": f"import numpy\n{_OTHERS}",
}


def _child_env() -> dict[str, str]:
    """The commands' environment (bytecode cache allowed, one BLAS thread as ``tbmdyn.cli.main``
    sets), with this tree's ``src`` and ``benchmarks`` importable."""
    env = command_env()
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(name, "1")
    src = str(HERE.parent / "src")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (src, str(HERE.parent), env.get("PYTHONPATH", "")) if p)
    return env


def floor_cpu(body: str) -> float:
    """CPU seconds (user + system) of a fresh interpreter running ``body``, best of :data:`REPEATS`."""
    best = float("inf")
    for _ in range(REPEATS):
        proc = subprocess.run([sys.executable, "-c", _FLOOR.format(body=body)], capture_output=True, text=True,
                              env=_child_env(), check=True)
        best = min(best, float(proc.stdout.split()[-1]))
    return best


def fresh_phases(duration: str = "60") -> dict:
    """One fresh run's breakdown (``benchmarks/simulate_fresh.py``), as its JSON dict."""
    proc = subprocess.run([sys.executable, str(HERE / "simulate_fresh.py"), duration], capture_output=True,
                          text=True, env=_child_env())
    if proc.returncode != 0:
        raise RuntimeError(f"simulate_fresh.py failed: {proc.stderr.strip()[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run() -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "run.nc")
        run_command(["simulate", "-o", out, "--duration", "1"])  # warm the numba, tap and bytecode caches
        runs, kernels = [], []
        for _ in range(REPEATS):
            runs.append(run_command(["simulate", "-o", out, "--duration", "60", "--dt", "1e-4"]))
            kernels.append(kernel_seconds(N_STEPS, repeats=1))
    walls, cpus = [r[0] for r in runs], [r[2] for r in runs]
    wall, cpu, kernel = min(walls), min(cpus), min(kernels)
    load = os.getloadavg()[0]
    rows += [
        {"metric": "simulate 60 s (6e5 steps), fresh process: wall", "value": wall, "unit": "s",
         "note": f"best of {REPEATS} ({', '.join(f'{w:.2f}' for w in walls)}); target {TARGET_S} s; "
                 f"load average {load:.1f}"},
        {"metric": "the same: CPU, all threads (user + system)", "value": cpu, "unit": "s",
         "note": f"best of {REPEATS} ({', '.join(f'{c:.2f}' for c in cpus)})"},
        {"metric": "the Newmark kernel alone, 6e5 steps, in this process", "value": kernel, "unit": "s",
         "note": f"best of {REPEATS}, each right after a command ({', '.join(f'{k:.2f}' for k in kernels)})"},
        {"metric": "wall / kernel", "value": wall / kernel, "unit": "x",
         "note": f"target {TARGET_S / QUIET_KERNEL_S:.2f}x ({TARGET_S} s over the quiet machine's "
                 f"{QUIET_KERNEL_S} s kernel)"},
        {"metric": "CPU / kernel", "value": cpu / kernel, "unit": "x", "note": "2 cores: wall can be about half"},
    ]
    floors = {label: floor_cpu(body) for label, body in FLOORS.items()}
    for label, value in floors.items():
        rows.append({"metric": f"floor: {label}", "value": value, "unit": "s CPU",
                     "note": f"fresh process, best of {REPEATS}"})
    libraries = list(floors.values())[3]
    rows.append({"metric": "libraries' floor + the kernel alone", "value": libraries + kernel, "unit": "s",
                 "note": "the command's serial critical path before any of tbmdyn's own work (its imports, set-up, "
                         "the write, the summary); compare with the target"})
    rows.append({"metric": "the command's CPU / 2 cores", "value": cpu / 2, "unit": "s",
                 "note": "a lower bound of the wall time even if every phase ran in parallel on both cores"})
    doc = fresh_phases()
    rows.append({"metric": "breakdown: interpreter start", "value": doc["interpreter_start_cpu"], "unit": "s CPU",
                 "note": f"one fresh run, load average {doc['load_average']:.1f}"})
    rows.append({"metric": "breakdown: imports (tbmdyn.cli, scipy.linalg, the modules simulate uses)",
                 "value": doc["imports_cpu"], "unit": "s CPU", "note": f"wall {doc['imports_wall']:.2f} s"})
    rows.append({"metric": "breakdown: argument parsing and the rest of the main thread",
                 "value": doc["argument_parsing_and_rest_cpu"], "unit": "s CPU",
                 "note": "typer, option checks, the driver's own numpy work (buffers, statistics arrays)"})
    for label, phase in doc["phases"].items():
        rows.append({"metric": f"breakdown: {label}", "value": phase["cpu"], "unit": "s CPU",
                     "note": f"wall {phase['wall']:.3f} s, {phase['calls']} call(s)"})
    rows.append({"metric": "breakdown: the run, main thread / all threads", "value": doc["run_main_thread_cpu"],
                 "unit": "s CPU", "note": f"all threads {doc['run_cpu_all_threads']:.2f} s CPU, wall "
                                          f"{doc['run_wall']:.2f} s"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
