"""The whole default ``tbmdyn report`` (no ``--studies``), as a user runs it: target <= 10 s.

1. Wall time of ``tbmdyn report -o DIR`` in a fresh process (imports, modal analysis, the
   default time response of ``solver.duration`` = 10 s, every figure as SVG and PNG, CSVs, the
   page), after one warm-up run that fills the numba cache; and the size of the folder.
2. The first report of a machine: the same command with an empty cache folder (the Table 3 fit is
   computed and kept; every later report of the machine reads it back, report/table3_cache.py).
3. The same report in this process with a timer per stage (wall, this process's CPU and its figure
   children's CPU), to show where the time goes; the bound of the whole is its CPU over the usable
   cores (figures are drawn in forked children while the page goes on), measured in the same run.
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


def _cli(out: Path, *extra: str, env: dict | None = None) -> float:
    start = time.perf_counter()
    proc = subprocess.run([EXE, "report", "-o", str(out), *extra], capture_output=True, text=True,
                          env=None if env is None else {**os.environ, **env})
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"tbmdyn report failed ({proc.returncode}): {proc.stderr.strip()}")
    return wall


def _size_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def run() -> list[dict]:
    from tbmdyn.report import write_report
    from tbmdyn.report.figure_jobs import usable_cores
    from tbmdyn.runtime import single_thread_blas

    single_thread_blas()  # as the command line runs (tbmdyn.cli sets one BLAS thread)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report"
        _cli(out, "--duration", "0.2")  # warm-up: numba cache, font cache
        wall = _cli(out)
        n_files = sum(1 for p in out.rglob("*") if p.is_file())
        rows.append({"metric": "tbmdyn report (default, no --studies), fresh process",
                     "value": wall, "unit": "s wall",
                     "note": f"target <= {TARGET_S:.0f} s: {'met' if wall <= TARGET_S else 'MISSED'}"})
        rows.append({"metric": "report folder size", "value": _size_mb(out), "unit": "MB",
                     "note": f"{n_files} files (figures SVG+PNG, CSV data, index.html)"})
        rows.append({"metric": "index.html size", "value": (out / "index.html").stat().st_size / 1e3,
                     "unit": "kB", "note": ""})
        first = _cli(out, env={"TBMDYN_CACHE_DIR": str(Path(tmp) / "empty-cache")})
        rows.append({"metric": "tbmdyn report, first of its machine (empty cache), fresh process",
                     "value": first, "unit": "s wall",
                     "note": f"{first / wall:.2f}x the report above (the Table 3 fit computed and kept)"})

        times: dict[str, tuple[float, float, float]] = {}

        def children_cpu() -> float:
            ru = resource.getrusage(resource.RUSAGE_CHILDREN)
            return ru.ru_utime + ru.ru_stime

        @contextlib.contextmanager
        def stage(name: str):
            start, cpu, kids = time.perf_counter(), time.process_time(), children_cpu()
            try:
                yield
            finally:
                times[name] = (time.perf_counter() - start, time.process_time() - cpu, children_cpu() - kids)

        cpu0, kids0 = time.process_time(), children_cpu()
        result = write_report(None, out, progress=stage)
        cpu, kids = time.process_time() - cpu0, children_cpu() - kids0
        for name, (seconds, own, figs) in times.items():
            rows.append({"metric": f"stage: {name}", "value": seconds, "unit": "s",
                         "note": f"in-process wall; CPU {own:.2f} s here + {figs:.2f} s in figure children"})
        cores = usable_cores()
        floor = (cpu + kids) / cores
        rows.append({"metric": "report in-process total", "value": result.seconds, "unit": "s",
                     "note": ", ".join(f"{k}: {v}" for k, v in result.sections.items()
                                       if v != "ok") or "all sections ok"})
        rows.append({"metric": "report in-process CPU (this process + figure children)", "value": cpu + kids,
                     "unit": "s", "note": f"{cpu:.1f} s here + {kids:.1f} s figures; bound over {cores} "
                                          f"core(s): {floor:.1f} s wall"})
        rows.append({"metric": "report in-process wall / its CPU bound", "value": result.seconds / floor,
                     "unit": "x", "note": "1.0: every core busy the whole run; more: waiting (a busy machine)"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
