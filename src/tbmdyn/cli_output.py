"""What the command line prints: its words for library errors, the tables, JSON and progress.

Library errors name the library's parameters (``duration``, ``vary``, ``store``); :func:`cli_message`
shows the command line's flags instead. All user text is printed literally (no console markup).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from tbmdyn.errors import InputError, finite_json

FLAGS = {
    "overrides": "--set", "output": "--output", "store": "--output", "out_dir": "--output",
    "duration": "--duration", "dt": "--dt", "transient": "--transient", "seed": "--seed",
    "seed_mode": "--seed-mode", "jobs": "--jobs", "workers": "--workers", "scheduler": "--scheduler",
    "metrics": "--metric", "vary": "--vary", "cases": "--cases", "replicates": "--replicates",
    "parameter": "--parameter", "bounds": "--bounds", "repeats": "--repeats", "refits": "--refits",
    "maxiter": "--maxiter", "xatol": "--xatol", "export": "--export", "output_every": "--output-every",
    "output_rate": "--output-rate", "summary_json": "--summary-json",
    "save_links": "--save-links", "seeds": "--seeds", "seed_list": "--seed-list",
    "mix": "--mix", "response": "--response",
    "inputs": "--input", "outputs": "--output", "band": "--band", "n": "-n", "quantity": "--quantity",
    "method": "--method", "cutoff_hz": "--cutoff", "frf_file": "-o", "frequencies": "--band",
    "measured": "--measured", "sensors": "--sensors",
}
"""Library parameter names (in :class:`InputError` source and key) -> the flags that set them."""
HINTS = {
    "write another store, or overwrite this one": "use another --output, or --overwrite",
    "keep every N-th step, N >=": "use --output-every N with N >=",
    "keep every N-th step, N <=": "use --output-every N with N <=",
}
"""Library hints -> their command-line wording."""


def cli_message(err: InputError) -> str:
    """The one-line message of ``err`` in the command line's words (flags, not parameter names)."""
    reason = err.reason
    for words, flags in HINTS.items():
        reason = reason.replace(words, flags)
    return InputError(reason, source=FLAGS.get(err.source or "", err.source),
                      key=FLAGS.get(err.key or "", err.key)).message


def make_console(stderr: bool = False):
    """Rich console; piped output gets a fixed 140 columns so tables do not fold."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    width = None if stream.isatty() else 140
    return Console(stderr=stderr, highlight=False, markup=False, emoji=False, soft_wrap=False, width=width)


def dumps(doc: Any) -> str:
    """Strict JSON: NaN and infinities become null."""
    return json.dumps(finite_json(doc), indent=1, allow_nan=False)


def print_modal(report, n: int) -> None:
    from rich.table import Table
    from rich.text import Text

    console = make_console()
    tbm = report.tbm
    table = Table(title=f"{tbm.machine.name}: {len(tbm.dofs)} DOFs, first {min(n, len(tbm.dofs))} "
                  "modes")
    for col in ("mode", "f (Hz)", "class", "dominant body", "energy"):
        table.add_column(col, justify="right" if col in ("mode", "f (Hz)", "energy") else "left")
    frame = report.modes.table(n)
    for mode, row in frame.iterrows():
        table.add_row(str(mode), f"{row.frequency_hz:.2f}", row["class"], row.dominant_body,
                      f"{row.dominant_fraction:.0%}")
    console.print(table)
    gears = Table(title="Rotation and mesh frequencies (paper Table 4)")
    for col in ("component", "teeth", "speed (rpm)", "rotation (Hz)", "mesh (Hz)"):
        gears.add_column(col)
    for name, row in report.gears.iterrows():
        gears.add_row(str(name), str(int(row.teeth)), f"{row.speed_rpm:.2f}",
                      f"{row.rotation_frequency_hz:.3f}", f"{row.mesh_frequency_hz:.2f}")
    console.print(gears)
    camp = report.campbell
    lo, hi = camp.speed_range_rpm
    speeds = ", ".join(f"{s:.2f}" for s in camp.speeds_to_avoid_rpm) or "none"
    console.print(f"Speeds to avoid in {lo:g}-{hi:g} rpm (an order within {camp.margin:.0%} of a "
                  f"natural frequency): {speeds}")
    for c in camp.crossings:
        console.print(f"  {c.speed_rpm:6.2f} rpm  {c.order:<26} mode {c.mode:>2} at "
                      f"{c.frequency_hz:7.2f} Hz  (avoid {c.band_rpm[0]:.2f}-{c.band_rpm[1]:.2f})")
    warn = camp.operating_point_warnings()
    if warn:
        console.print(Text.assemble(("Warning", "bold"), f": the operating speed {camp.operating_speed_rpm:g} rpm "
                                    "is inside an avoidance band."))
    else:
        console.print(f"The operating speed {camp.operating_speed_rpm:g} rpm is clear of all bands.")


def print_summary(table, result, output: Path) -> None:
    """The per-body table of ``simulate`` (a :class:`~tbmdyn.analysis.response_data.SummaryTable`)."""
    from rich.table import Table

    console = make_console()
    view = Table(title=f"Displacement summary after {result.default_transient():g} s "
                 f"(seed {result.attrs['seed']}; mm, mrad)")
    for col in ("body", "component", "mean", "RMS", "p-p", "max |x|", "unit"):
        view.add_column(col, justify="left" if col in ("body", "component", "unit") else "right")
    for body, comp, row, unit in table.rows():
        view.add_row(body, comp, f"{row['mean']:.4g}", f"{row['rms']:.4g}", f"{row['p2p']:.4g}",
                     f"{row['max_abs']:.4g}", unit)
    console.print(view)
    console.print(f"wrote {output}: {len(result.time)} samples of {len(result.dofs)} DOFs")


def print_seed_summary(table, ensemble, output: Path, confidence: float) -> None:
    """The realisations' summary: mean over the seeds of the RMS and max |x| with their confidence
    intervals (mm, mrad)."""
    from rich.table import Table

    console = make_console()
    seeds = ensemble.seeds
    view = Table(title=f"Displacement over {len(seeds)} load realisations (seeds {seeds[0]}..{seeds[-1]}) after "
                 f"{ensemble.default_transient():g} s: mean ± {100 * confidence:g} % interval (mm, mrad)")
    for col in ("body", "component", "RMS", "± RMS", "max |x|", "± max |x|", "unit"):
        view.add_column(col, justify="left" if col in ("body", "component", "unit") else "right")
    for (body, comp), row in table.iterrows():
        view.add_row(body, comp, f"{row.rms:.4g}", f"{row.rms_ci:.2g}", f"{row.max_abs:.4g}",
                     f"{row.max_abs_ci:.2g}", row.unit)
    console.print(view)
    first = ensemble[0]
    console.print(f"wrote {output}: {len(seeds)} realisations x {len(first.time)} samples of {len(first.dofs)} DOFs")


def print_replicates(frame, metrics, confidence: float) -> None:
    """Each case's metrics over its replicates: mean ± half-width of the confidence interval."""
    from rich.table import Table

    view = Table(title=f"Over the replicates: mean ± {100 * confidence:g} % interval")
    params = [c for c in frame.columns if c not in metrics and not c.endswith((" sd", " ci")) and c != "replicates"]
    for col in (*params, *metrics, "replicates"):
        view.add_column(col, justify="right")
    for _, row in frame.iterrows():
        view.add_row(*(str(row[p]) for p in params), *(f"{row[m]:.4g} ± {row[m + ' ci']:.2g}" for m in metrics),
                     str(int(row["replicates"])))
    make_console().print(view)


def print_link_summary(frame) -> None:
    """The internal loads' full-rate summary (kN, kN·m)."""
    from rich.table import Table

    view = Table(title="Internal loads after the transient (every step; kN, kN·m)")
    for col in ("link", "mean", "RMS", "min", "max", "unit"):
        view.add_column(col, justify="left" if col in ("link", "unit") else "right")
    for name, row in frame.iterrows():
        unit = "kN·m" if row.unit == "N*m" else "kN"
        view.add_row(name, *(f"{row[c] * 1e-3:.4g}" for c in ("mean", "rms", "min", "max")), unit)
    make_console().print(view)


def print_life(frame) -> None:
    """The parts' lives: governing load, damage per hour, life (h), governing load band."""
    from rich.table import Table

    view = Table(title="Fatigue life per part (Miner; hours of boring at the simulated operation)")
    for col in ("part", "load", "damage / h", "life (h)", "governing band", "share"):
        view.add_column(col, justify="left" if col in ("part", "load", "governing band") else "right")
    for part, row in frame.iterrows():
        view.add_row(part, row["load"], f"{row.damage_per_hour:.3g}", f"{row.life_hours:.3g}",
                     row.governing_band, f"{row.governing_share:.0%}")
    console = make_console()
    console.print(view)
    console.print("assumed values each life depends on: tbmdyn params (the [assumed] rows of life.*)")


class ProgressBar:
    """A rich progress bar on a terminal (stderr), silent otherwise; yields an advance callback."""

    def __init__(self, what: str):
        self.what = what
        self._bar = None

    def __enter__(self):
        if not sys.stderr.isatty():
            return lambda done, total: None
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        self._bar = Progress(TextColumn(self.what), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                             TimeRemainingColumn(), console=make_console(stderr=True), transient=True)
        self._bar.start()
        task = self._bar.add_task(self.what, total=1)

        def advance(done: int, total: int) -> None:
            self._bar.update(task, completed=done, total=max(total, 1))

        return advance

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.stop()


def print_sweep(result, max_rows: int = 40) -> None:
    from rich.table import Table

    frame = result.frame()
    console = make_console()
    table = Table(title=f"{result.store}: {len(frame)} cases (SI units: m, rad, Hz)")
    cols = [c for c in frame.columns if c not in ("error", "seed", "case_key")]
    for col in ["case", *cols]:
        table.add_column(str(col), justify="right", overflow="fold")
    for case, row in frame.head(max_rows).iterrows():
        table.add_row(str(case), *[f"{row[c]:.5g}" if isinstance(row[c], float) else str(row[c]) for c in cols])
    console.print(table)
    if len(frame) > max_rows:
        console.print(f"... {len(frame) - max_rows} more cases in the store")
    counts = frame["status"].value_counts()
    console.print(f"{counts.get('done', 0)} done, {counts.get('failed', 0)} failed, {counts.get('pending', 0)} "
                  f"pending; computed {result.computed}, kept {result.skipped} from the store, in "
                  f"{result.elapsed_s:.1f} s on {result.executor}")
    failed = frame[frame["status"] == "failed"]
    if len(failed):
        sys.stderr.write(f"tbmdyn: warning: {len(failed)} case(s) failed, e.g. case {failed.index[0]}: "
                         f"{failed['error'].iloc[0]}\n")
