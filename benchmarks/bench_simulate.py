"""The whole ``tbmdyn simulate``: 60 s of machine time at dt = 1e-4 (6e5 steps), in a fresh process.

Measured as a user sees it: wall time of the command (imports, machine build, load generation,
Newmark, NetCDF writing, summary), after one warm-up run that fills the numba cache (and the
cache of the anti-alias taps), against the Newmark kernel alone on the same number of steps in
this process (its bound, measured in the same run: target <= 0.5 s beyond it, and <= 1.5 s in
all), with the ratios of the command's wall and CPU time to it (on a busy machine the ratios,
not the seconds, say what the command adds); then the
peak resident memory of runs of 15, 30, 60 and 120 s at a fixed output rate (100 samples/s), which
must not grow with the duration beyond the output arrays themselves (64 DOFs x 2 x 8 bytes per
sample: 1 MB per 10 s).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

EXE = str(Path(sys.executable).with_name("tbmdyn"))


# The command runs as a grandchild of a small wrapper process: a child forked straight from this
# (large) benchmark process would report this process's memory as its own peak RSS.
_WRAPPER = """
import resource, subprocess, sys, time
start = time.perf_counter()
code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
wall = time.perf_counter() - start
if code.returncode:
    sys.exit(code.stderr.decode())
use = resource.getrusage(resource.RUSAGE_CHILDREN)
print(wall, use.ru_maxrss, use.ru_utime + use.ru_stime)
"""


def _run(args: list[str]) -> tuple[float, float]:
    """(wall seconds, peak RSS in MB) of one tbmdyn process."""
    wall, rss, _ = run_command(args)
    return wall, rss


def command_env() -> dict[str, str]:
    """The environment of the measured commands: this one, with Python's bytecode cache allowed
    (``PYTHONDONTWRITEBYTECODE`` dropped), so the warm-up run leaves the ``.pyc`` files an
    installed package has and the measured runs do not compile tbmdyn's modules from source
    (0.1-0.3 s of every start otherwise)."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def run_command(args: list[str]) -> tuple[float, float, float]:
    """(wall seconds, peak RSS in MB, CPU seconds: user + system, all threads) of one tbmdyn process."""
    proc = subprocess.run([sys.executable, "-c", _WRAPPER, EXE, *args], capture_output=True, text=True,
                          env=command_env())
    if proc.returncode != 0:
        raise RuntimeError(f"tbmdyn {' '.join(args)} failed: {proc.stderr.strip()}")
    wall, rss_kb, cpu = proc.stdout.split()
    return float(wall), float(rss_kb) / 1024.0, float(cpu)


N_STEPS = 600_000


def kernel_seconds(n_steps: int, repeats: int = 3) -> float:
    """Seconds of :func:`tbmdyn.analysis.newmark.integrate` alone for ``n_steps`` steps of the
    default machine (every 10th step kept, no filter: the bare kernel), in this process, best of
    ``repeats``."""
    from benchmarks.bench_newmark import build_system, time_numba

    steps_per_s, _, _ = time_numba(build_system(), n_steps, repeats=repeats)
    return n_steps / steps_per_s


def run() -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "run.nc")
        _run(["simulate", "-o", out, "--duration", "1"])  # warm the numba, tap and bytecode caches
        runs, kernels = [], []
        for _ in range(3):  # the kernel alone between the commands: both see the same minutes' load
            runs.append(run_command(["simulate", "-o", out, "--duration", "60", "--dt", "1e-4"]))
            kernels.append(kernel_seconds(N_STEPS, repeats=1))
        walls, cpus = [r[0] for r in runs], [r[2] for r in runs]
        best, cpu, kernel = min(walls), min(cpus), min(kernels)
        rows.append({"metric": "tbmdyn simulate, 60 s at dt=1e-4 (6e5 steps), output every 10",
                     "value": best, "unit": "s wall",
                     "note": f"best of 3 ({', '.join(f'{w:.2f}' for w in walls)}); target <= 1.5 s"})
        rows.append({"metric": "tbmdyn simulate, 60 s: CPU time (user + system, all threads)",
                     "value": cpu, "unit": "s CPU",
                     "note": f"best of the same 3 ({', '.join(f'{c:.2f}' for c in cpus)}); steadier than the wall "
                             "time on a busy machine"})
        rows.append({"metric": "the Newmark kernel alone, the same 6e5 steps (bench_newmark's system)",
                     "value": kernel, "unit": "s",
                     "note": "in-process, best of 3 taken between the commands "
                             f"({', '.join(f'{k:.2f}' for k in kernels)})"})
        rows.append({"metric": "simulate beyond the kernel (imports, loads, writing, summary)",
                     "value": best - kernel, "unit": "s", "note": "target <= 0.5 s"})
        rows.append({"metric": "simulate wall / kernel alone", "value": best / kernel, "unit": "x",
                     "note": f"both measured in this run; the target is {1.5 / 0.67:.2f}x "
                             "(1.5 s against the quiet machine's 0.67 s kernel)"})
        rows.append({"metric": "simulate CPU / kernel alone", "value": cpu / kernel, "unit": "x",
                     "note": "all threads' CPU seconds over the kernel's wall seconds: the work the command does "
                             "in kernel units (2 cores: wall can fall to about half of it)"})
        base = _run(["--help"])[1]
        for duration in (15, 30, 60, 120):
            _, rss = _run(["simulate", "-o", out, "--duration", str(duration), "--output-rate", "100"])
            output_mb = duration * 100 * 64 * 2 * 8 / 1e6
            rows.append({"metric": f"peak RSS, {duration} s at 100 samples/s", "value": rss, "unit": "MB",
                         "note": f"output arrays {output_mb:.1f} MB; `tbmdyn --help` alone {base:.0f} MB"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
