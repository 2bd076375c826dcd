"""Where the default report's drawing goes: the CPU of saving each figure, where it is saved.

The report saves each figure in a forked child (``report/figure_jobs.py``; the time-response part's
figures in its own child, ``report/forked.py``). This module runs the default report in this
process (one BLAS thread, as the command line runs) with :func:`tbmdyn.style.save_figure` wrapped
where the report calls it: the wrapper, which runs in whichever process saves the figure, appends
the figure's CPU seconds (``time.process_time`` around the save), the points it draws (line
vertices, collection vertices and offsets, image pixels), its axes and its file size to a log.
Best of ``RUNS`` reports per figure, largest first; then the total of the figures against the
report's total CPU (this process and its children) of the best run.
"""

from __future__ import annotations

import json
import os
import resource
import tempfile
import time
from pathlib import Path

RUNS = 3


def points_drawn(fig) -> int:
    """Vertices the figure's lines and collections draw, plus its images' pixels."""
    n = 0
    for ax in fig.axes:
        n += sum(len(line.get_xdata()) for line in ax.get_lines())
        for collection in ax.collections:
            n += sum(len(path.vertices) for path in collection.get_paths())
            offsets = collection.get_offsets()
            n += len(offsets) if len(offsets) > 1 else 0
        n += sum(image.get_array().size for image in ax.images if image.get_array() is not None)
    return n


def _logged_save(log: Path):
    import tbmdyn.style as style

    save = style.save_figure

    def save_and_log(fig, directory, stem, formats=("svg", "png")):
        start = time.process_time()
        out = save(fig, directory, stem, formats)
        cpu = time.process_time() - start
        with open(log, "a", encoding="utf-8") as f:  # one short line: appends from the children do not mix
            f.write(json.dumps({"stem": stem, "cpu": cpu, "points": points_drawn(fig), "axes": len(fig.axes),
                                "formats": ",".join(formats),
                                "kB": sum(Path(p).stat().st_size for p in out.values()) / 1e3}) + "\n")
        return out

    return save_and_log


def _one_report(tmp: Path, k: int) -> tuple[list[dict], float]:
    """The figures' log of one default report and its total CPU (this process + children)."""
    import tbmdyn.report.figure_jobs as figure_jobs
    import tbmdyn.report.html as html
    from tbmdyn.report import write_report

    log = tmp / f"figures-{k}.jsonl"
    wrapped = _logged_save(log)
    saved = figure_jobs.save_figure, html.save_figure
    figure_jobs.save_figure = html.save_figure = wrapped
    try:
        cpu0 = time.process_time()
        kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        write_report(None, tmp / f"report-{k}")
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        total = (time.process_time() - cpu0 + kids.ru_utime + kids.ru_stime - kids0.ru_utime - kids0.ru_stime)
    finally:
        figure_jobs.save_figure, html.save_figure = saved
    return [json.loads(line) for line in log.read_text(encoding="utf-8").splitlines()], total


def run() -> list[dict]:
    from tbmdyn.runtime import single_thread_blas, single_thread_blas_env

    single_thread_blas_env()
    import tbmdyn.api  # noqa: F401

    single_thread_blas()
    best: dict[str, dict] = {}
    totals = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(RUNS):
            rows, total = _one_report(Path(tmp), k)
            totals.append((total, sum(r["cpu"] for r in rows)))
            for r in rows:
                if r["stem"] not in best or r["cpu"] < best[r["stem"]]["cpu"]:
                    best[r["stem"]] = r
    out = [{"metric": f"figure {r['stem']}", "value": r["cpu"], "unit": "s CPU",
            "note": f"{r['points']} points, {r['axes']} axes, {r['formats']}, {r['kB']:.0f} kB; best of {RUNS}"}
           for r in sorted(best.values(), key=lambda r: -r["cpu"])]
    total, figures = min(totals)
    out.append({"metric": "figures saved, sum", "value": figures, "unit": "s CPU",
                "note": f"of the report's {total:.1f} s CPU (this process + children), its best of {RUNS}; "
                        f"load average {os.getloadavg()[0]:.1f}"})
    return out


if __name__ == "__main__":
    for row in run():
        print(row)
