"""The whole default ``tbmdyn report`` (no ``--studies``), as a user runs it: target <= 10 s wall.

1. Wall and CPU time (user + system of the command and its figure children) of ``tbmdyn report
   -o DIR`` in a fresh process (imports, modal analysis, the default time response of
   ``solver.duration`` = 10 s, every figure as SVG, CSVs, the page), best of 3 after one warm-up
   run that fills the numba cache and the Table 3 cache; and the size of the folder.
2. The first report of a machine: the same command with an empty cache folder (the Table 3 fit is
   computed and kept; every later report of the machine reads it back, report/table3_cache.py).
3. Its bound, measured in the same run: what the report cannot do without, one process, one BLAS
   thread: the imports of the command (a fresh ``import tbmdyn.cli, tbmdyn.report``), the modal
   analysis and the 10 s time response (``api.modal`` + ``api.simulate``, kernels loaded); the
   ratio of the report's wall time to it.
4. The same report in this process with a timer per stage (wall, this process's CPU and its figure
   children's CPU), to show where the time goes (the time-response part runs in a forked child
   beside the sections before it, report/forked.py: its stage is the wait for that child); and
   the CPU bound of the whole: its CPU over the usable cores (figures are drawn in forked
   children while the page goes on).
"""

from __future__ import annotations

import contextlib
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

EXE = str(Path(sys.executable).with_name("tbmdyn"))
TARGET_S = 10.0

# The command runs as a grandchild of this small wrapper, which reports the wall time and the CPU
# of the command and of every process it waited for (the figure children).
_WRAPPER = """
import resource, subprocess, sys, time
start = time.perf_counter()
code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
wall = time.perf_counter() - start
if code.returncode:
    sys.exit(code.stderr.decode())
use = resource.getrusage(resource.RUSAGE_CHILDREN)
print(wall, use.ru_utime + use.ru_stime)
"""


def _measure(argv: list[str], env: dict | None = None) -> tuple[float, float]:
    """(wall s, CPU s of the process and its children) of one fresh process running ``argv``."""
    proc = subprocess.run([sys.executable, "-c", _WRAPPER, *argv], capture_output=True, text=True,
                          env=None if env is None else {**os.environ, **env})
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed: {proc.stderr.strip()}")
    wall, cpu = proc.stdout.split()
    return float(wall), float(cpu)


def _report(out: Path, *extra: str, env: dict | None = None) -> tuple[float, float]:
    return _measure([EXE, "report", "-o", str(out), *extra], env)


def _size_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def _bound() -> dict[str, float]:
    """Seconds of what the report needs at the least, in this order: a fresh process's imports of the
    command, ``api.modal`` and the 10 s ``api.simulate`` of the report (best of 2, kernels loaded)."""
    from tbmdyn import api
    from tbmdyn.report.sections.loads import REPORT_LINKS

    imports, import_cpu = min(_measure([sys.executable, "-c", "import tbmdyn.cli, tbmdyn.report"]) for _ in range(2))
    machine = api.load_machine(None)
    api.simulate(api.build(machine), duration=0.2, save_links=list(REPORT_LINKS))  # kernels loaded
    modal = simulate = float("inf")
    for _ in range(2):
        t = time.perf_counter()
        report = api.modal(machine)
        modal = min(modal, time.perf_counter() - t)
        t = time.perf_counter()
        api.simulate(report.tbm, duration=machine.solver.duration, save_links=list(REPORT_LINKS))
        simulate = min(simulate, time.perf_counter() - t)
    return {"imports": imports, "modal": modal, "simulate": simulate, "import_cpu": import_cpu}


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _stages(out: Path) -> list[dict]:
    """The report in this process, a row per stage, and its CPU bound over the usable cores."""
    from tbmdyn.report import write_report
    from tbmdyn.report.figure_jobs import usable_cores

    times: dict[str, tuple[float, float, float]] = {}

    @contextlib.contextmanager
    def stage(name: str):
        start, cpu, kids = time.perf_counter(), time.process_time(), _children_cpu()
        try:
            yield
        finally:
            times[name] = (time.perf_counter() - start, time.process_time() - cpu, _children_cpu() - kids)

    cpu0, kids0 = time.process_time(), _children_cpu()
    result = write_report(None, out, progress=stage)
    cpu, kids = time.process_time() - cpu0, _children_cpu() - kids0
    rows = [{"metric": f"stage: {name}", "value": seconds, "unit": "s",
             "note": f"in-process wall; CPU {own:.2f} s here + {figs:.2f} s in figure children"}
            for name, (seconds, own, figs) in times.items()]
    cores = usable_cores()
    floor = (cpu + kids) / cores
    rows.append({"metric": "report in-process total", "value": result.seconds, "unit": "s",
                 "note": ", ".join(f"{k}: {v}" for k, v in result.sections.items() if v != "ok")
                 or "all sections ok"})
    rows.append({"metric": "report in-process CPU (this process + figure children)", "value": cpu + kids,
                 "unit": "s", "note": f"{cpu:.1f} s here + {kids:.1f} s figures; bound over {cores} "
                                      f"core(s): {floor:.1f} s wall"})
    rows.append({"metric": "report in-process wall / its CPU bound", "value": result.seconds / floor,
                 "unit": "x", "note": "1.0: every core busy the whole run; more: waiting (a busy machine)"})
    return rows


def run() -> list[dict]:
    from tbmdyn.runtime import single_thread_blas, single_thread_blas_env

    single_thread_blas_env()  # as the command line runs (tbmdyn.cli sets one BLAS thread): for
    import tbmdyn.api  # noqa: F401  (a numpy not loaded yet, then for the pools it loaded)

    single_thread_blas()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report"
        _report(out, "--duration", "0.2")  # warm-up: numba cache, font cache, Table 3 cache
        runs = [_report(out) for _ in range(3)]
        wall, cpu = min(runs)
        n_files = sum(1 for p in out.rglob("*") if p.is_file())
        rows.append({"metric": "tbmdyn report (default, no --studies), fresh process", "value": wall,
                     "unit": "s wall", "note": f"best of 3 ({', '.join(f'{w:.2f}' for w, _ in runs)}); target "
                                               f"<= {TARGET_S:.0f} s: {'met' if wall <= TARGET_S else 'MISSED'}"})
        rows.append({"metric": "tbmdyn report: CPU (user + system, with its figure children)", "value": cpu,
                     "unit": "s CPU", "note": f"of the same run; over 2 cores at the least {cpu / 2:.1f} s wall"})
        bound = _bound()
        import_cpu = bound.pop("import_cpu")
        total = sum(bound.values())
        rows.append({"metric": "bound: imports + api.modal + api.simulate (10 s), one process", "value": total,
                     "unit": "s", "note": ", ".join(f"{k} {v:.2f} s" for k, v in bound.items())})
        rows.append({"metric": "tbmdyn report / its bound", "value": wall / total, "unit": "x",
                     "note": "the same run"})
        idle = import_cpu + (cpu - import_cpu) / 2
        rows.append({"metric": "tbmdyn report on two idle cores, from its CPU", "value": idle, "unit": "s",
                     "note": f"the imports ({import_cpu:.2f} s CPU, one core) + the rest of the CPU over 2 cores: "
                             "the wall time if both cores were the report's alone and always busy"})
        rows.append({"metric": "report folder size", "value": _size_mb(out), "unit": "MB",
                     "note": f"{n_files} files (figures SVG, CSV data, index.html)"})
        rows.append({"metric": "index.html size", "value": (out / "index.html").stat().st_size / 1e3,
                     "unit": "kB", "note": ""})
        first, first_cpu = _report(out, env={"TBMDYN_CACHE_DIR": str(Path(tmp) / "empty-cache")})
        rows.append({"metric": "tbmdyn report, first of its machine (empty cache), fresh process",
                     "value": first, "unit": "s wall",
                     "note": f"CPU {first_cpu:.1f} s; {first / wall:.2f}x the report above (the Table 3 fit "
                             "computed and kept)"})
        rows += _stages(out)
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
