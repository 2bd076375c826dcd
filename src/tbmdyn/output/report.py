"""The HTML report (``tbmdyn report``): one machine in, one self-contained folder out.

``DIR/index.html`` opens from disk with no server and no network: figures are files beside it
(``figures/*.svg`` shown, ``*.png`` linked), the data behind every figure and table are CSV files
in ``data/``, the resolved machine is ``machine.toml``. No script is needed to read it; one small
inline script only fills the hidden ``<pre id="selfcheck">`` (images loaded, headings, first
frequencies, errors) so a headless browser can verify the page.

Atomicity: everything is written into a temporary sibling directory ``.DIR.<random>.partial``
which is renamed to ``DIR`` only when complete (an earlier report there is moved aside first and
deleted after). An interrupted run leaves the earlier report untouched and no half-written one.
``DIR`` must be new, empty, or an earlier tbmdyn report (it carries :data:`REPORT_MARKER`): the
command never deletes a folder it did not write.

Optional parts: the time response uses :func:`tbmdyn.api.simulate` and the studies
:func:`tbmdyn.studies.paper.run_study`; when those are not importable (or fail) their section
says why and the rest of the report is still written.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import html
import json
import math
import os
import shutil
import sys
import tempfile
import time as _time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tbmdyn.errors import InputError

__all__ = [
    "EXPORT_FORMATS",
    "REPORT_MARKER",
    "SECTION_IDS",
    "ReportResult",
    "paper_comparison",
    "terminal_progress",
    "write_report",
]

REPORT_MARKER = ".tbmdyn-report"
"""File in every report folder; only a folder carrying it (or an empty one) is replaced."""

SECTION_IDS = {
    "machine": "Machine",
    "modal-analysis": "Modal analysis",
    "resonance": "Resonance",
    "time-response": "Time response",
    "parameter-studies": "Parameter studies",
    "against-the-paper": "Against the paper",
    "files": "Data and files",
}
"""Stable ``id`` of every ``<h2>`` and its title (``parameter-studies`` only with studies)."""

EXPORT_FORMATS = ("mat",)
N_MODE_SHAPES = 6

PAPER_FREQUENCIES_HZ = (8.8, 32.0, 36.0, 46.0, 48.0)
PAPER_SPEED_RPM = 6.26
PAPER_MESH_HZ = 18.2
PAPER_PINION_RPM = 77.8
FREQUENCY_TOLERANCE = 0.10
"""A paper frequency agrees when our nearest elastic mode is within 10 %."""
VALUE_TOLERANCE = 0.25
"""A single displacement value agrees within 25 % (the paper's values are read off its plots)."""
RANGE_TOLERANCE = 0.10
"""A displacement range agrees when ours lies inside the paper's, its ends widened by 10 %."""


# --- progress -----------------------------------------------------------------------------

class _NullStages:
    def __call__(self, name: str) -> contextlib.AbstractContextManager[None]:
        return contextlib.nullcontext()


class _RichStages:
    def __init__(self, progress, task):
        self._progress, self._task = progress, task

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        self._progress.update(self._task, description=name)
        try:
            yield
        finally:
            self._progress.advance(self._task)


@contextlib.contextmanager
def terminal_progress(total: int) -> Iterator[Callable[[str], contextlib.AbstractContextManager]]:
    """A stage reporter: a rich progress bar on stderr when it is a terminal, else silent."""
    from rich.console import Console

    console = Console(stderr=True)
    if not console.is_terminal:
        yield _NullStages()
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    with Progress(SpinnerColumn(), TextColumn("report: {task.description:<28}"), BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), console=console,
                  transient=True) as progress:
        task = progress.add_task("starting", total=total)
        yield _RichStages(progress, task)


def stage_count(studies: bool, export: Sequence[str]) -> int:
    return 8 + int(studies) + int(bool(export))


# --- output folder ------------------------------------------------------------------------

def _check_target(out_dir: str | Path) -> Path:
    """The absolute report folder; refuse files and folders that are not ours."""
    target = Path(os.path.realpath(Path(out_dir).expanduser()))  # a symlink: its target
    if target.exists() and not target.is_dir():
        raise InputError("exists and is not a directory", source=str(out_dir), key="--output")
    if target.is_dir():
        try:
            entries = os.listdir(target)
        except OSError as exc:
            raise InputError(f"cannot read directory ({exc.strerror})", source=str(out_dir),
                             key="--output") from None
        if entries and REPORT_MARKER not in entries:
            raise InputError("directory is not empty and holds no tbmdyn report (choose a new "
                             "or empty directory)", source=str(out_dir), key="--output")
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create directory ({exc.strerror or exc})", source=str(out_dir),
                         key="--output") from None
    if not parent.is_dir():
        raise InputError("parent is not a directory", source=str(out_dir), key="--output")
    return target


def _staging_dir(target: Path) -> Path:
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial",
                                    dir=target.parent))
    except OSError as exc:
        raise InputError(f"cannot write here ({exc.strerror or exc})", source=str(target),
                         key="--output") from None
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    return tmp


def _swap_into_place(staging: Path, target: Path) -> None:
    """Rename the finished ``staging`` folder to ``target`` (an earlier report moved aside)."""
    if not target.exists():
        os.rename(staging, target)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
    os.rmdir(old)
    os.rename(target, old)
    try:
        os.rename(staging, target)
    except OSError:
        os.rename(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


# --- results of a run ---------------------------------------------------------------------

@dataclass
class ReportResult:
    """What :func:`write_report` wrote."""

    directory: Path
    index: Path
    seconds: float
    warnings: list[str] = field(default_factory=list)
    sections: dict[str, str] = field(default_factory=dict)
    """Section id -> ``"ok"`` or ``"unavailable: <reason>"``."""

    @property
    def size_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.directory.rglob("*") if p.is_file())


@dataclass
class _TimeData:
    """A simulation result in the shape the report needs (SI units)."""

    time: np.ndarray
    dofs: list[str]
    displacement: np.ndarray
    loads: pd.DataFrame | None
    dof_summary: pd.DataFrame
    body_summary: pd.DataFrame
    raw: Any

    window: slice = field(default_factory=lambda: slice(None))
    """The samples after the start-up transient (the simulation's own default when it has one)."""

    def column(self, label: str) -> np.ndarray:
        return self.displacement[self.window, self.dofs.index(label)]


def _own_dof_summary(t: _TimeData) -> pd.DataFrame:
    x = t.displacement[t.window]
    mean = x.mean(axis=0)
    return pd.DataFrame({"mean": mean, "rms": np.sqrt(((x - mean) ** 2).mean(axis=0)),
                         "peak_to_peak": x.max(axis=0) - x.min(axis=0),
                         "max_abs": np.abs(x).max(axis=0)},
                        index=pd.Index(t.dofs, name="dof"))


def _time_data(sim: Any) -> _TimeData:
    from tbmdyn.output.plots import loads_frame

    time = np.asarray(sim.time, float)
    dofs = [str(d) for d in sim.dofs]
    disp = np.asarray(sim.displacement, float)
    if disp.shape != (len(time), len(dofs)):
        if disp.shape == (len(dofs), len(time)):
            disp = disp.T
        else:
            raise ValueError(f"displacement has shape {disp.shape}, expected "
                             f"({len(time)}, {len(dofs)})")
    loads = None
    if getattr(sim, "loads", None) is not None:
        loads = loads_frame(sim)
    td = _TimeData(time, dofs, disp, loads, pd.DataFrame(), pd.DataFrame(), sim)
    skip = None
    with contextlib.suppress(Exception):
        skip = float(sim.default_transient())
    if skip is None and len(time) > 1:
        skip = min(1.0, 0.1 * float(time[-1] - time[0]))
    if skip and len(time) > 1:
        start = int(np.searchsorted(time, time[0] + skip - 1e-12))
        if start < len(time) - 1:
            td.window = slice(start, None)
    td.dof_summary = _frame_or(lambda: sim.summary(), lambda: _own_dof_summary(td))
    td.body_summary = _frame_or(lambda: sim.body_summary(), lambda: _own_body_summary(td))
    return td


def _own_body_summary(t: _TimeData) -> pd.DataFrame:
    per_dof = _own_dof_summary(t)
    bodies = [d.split(".", 1)[0] for d in t.dofs]
    return per_dof.groupby(bodies, sort=False).max().rename_axis("body")


def _frame_or(get: Callable[[], Any], fallback: Callable[[], pd.DataFrame]) -> pd.DataFrame:
    try:
        out = get()
        if isinstance(out, pd.DataFrame):
            return out
        if isinstance(out, pd.Series):
            return out.to_frame()
        return pd.DataFrame(out)
    except Exception:  # the summary is optional: our own from the displacement
        return fallback()


# --- HTML helpers -------------------------------------------------------------------------

def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _fmt(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if not math.isfinite(v):
            return str(v)
        return f"{v:.6g}"
    if isinstance(value, list | tuple):
        return ", ".join(_fmt(v) for v in value)
    if value is None:
        return "—"
    return str(value)


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]], *, table_id: str | None = None,
           row_attrs: Sequence[dict[str, str]] | None = None, numeric: Sequence[int] = (),
           raw: bool = False, caption: str | None = None) -> str:
    """An HTML table; cells are escaped unless ``raw``."""
    out = [f'<table{f" id={chr(34)}{_e(table_id)}{chr(34)}" if table_id else ""}>']
    if caption:
        out.append(f"<caption>{caption}</caption>")
    out.append("<thead><tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr></thead>")
    out.append("<tbody>")
    for i, row in enumerate(rows):
        attrs = row_attrs[i] if row_attrs else {}
        attr_text = "".join(f' {k}="{_e(v)}"' for k, v in attrs.items())
        cells = []
        for j, cell in enumerate(row):
            text = cell if raw else _e(cell)
            cls = ' class="num"' if j in numeric else ""
            cells.append(f"<td{cls}>{text}</td>")
        out.append(f"<tr{attr_text}>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def _frame_table(frame: pd.DataFrame, table_id: str | None = None, index_name: str | None = None,
                 scale: float = 1.0) -> str:
    header = [index_name or (frame.index.name or ""), *[str(c) for c in frame.columns]]
    if isinstance(frame.index, pd.MultiIndex):
        header[0] = index_name or ".".join(str(n) for n in frame.index.names if n)
    rows = []
    for idx, row in frame.iterrows():
        cells = [".".join(str(i) for i in idx) if isinstance(idx, tuple) else idx]
        for v in row.to_numpy():
            if isinstance(v, float | np.floating) and scale != 1.0:
                v = float(v) * scale
            cells.append(_fmt(v))
        rows.append(cells)
    return _table(header, rows, table_id=table_id, numeric=range(1, len(header)))


@dataclass
class _Page:
    """The report being written in the staging folder."""

    root: Path
    figure_time: float = 0.0

    def __post_init__(self) -> None:
        (self.root / "figures").mkdir()
        (self.root / "data").mkdir()

    def csv(self, frame: pd.DataFrame, name: str, *, index: bool = True,
            float_format: str | None = None) -> str:
        rel = f"data/{name}.csv"
        frame.to_csv(self.root / rel, index=index, float_format=float_format)
        return rel

    def figure(self, fig, stem: str, caption: str, alt: str, data: Sequence[str] = ()) -> str:
        from tbmdyn.style import save_figure

        t0 = _time.perf_counter()
        save_figure(fig, self.root / "figures", stem)
        self.figure_time += _time.perf_counter() - t0
        width, height = (round(v * 96) for v in fig.get_size_inches())
        links = [f'<a href="figures/{stem}.svg">SVG</a>', f'<a href="figures/{stem}.png">PNG</a>']
        links += [f'<a href="{_e(d)}">{_e(Path(d).name)}</a>' for d in data]
        return (f'<figure id="fig-{stem}"><a href="figures/{stem}.png">'
                f'<img src="figures/{stem}.svg" alt="{_e(alt)}" width="{width}" '
                f'height="{height}"></a><figcaption>{caption} '
                f'<span class="links">[{" · ".join(links)}]</span></figcaption></figure>')


def _unavailable(reason: str) -> str:
    return f'<p class="unavailable">{_e(reason)}</p>'


# --- the sections -------------------------------------------------------------------------

def _machine_section(page: _Page, tbm, source: str, overrides: Sequence[str]) -> str:
    from tbmdyn.machine.describe import parameter_rows
    from tbmdyn.output.plots import link_table, plot_schematic

    machine = tbm.machine
    links = link_table(tbm)
    links_csv = page.csv(links, "links", index=False)
    bodies = pd.DataFrame([{"body": b.name, "dofs": " ".join(d.name for d in b.dofs),
                            "mass_kg": b.mass, "inertia_x": b.inertia[0],
                            "inertia_y": b.inertia[1], "inertia_z": b.inertia[2],
                            "x_m": b.position[0], "y_m": b.position[1]}
                           for b in tbm.model.bodies])
    bodies_csv = page.csv(bodies, "bodies", index=False)
    counts = links["group"].value_counts()
    fig = page.figure(
        plot_schematic(tbm), "schematic",
        f"The machine as modelled: {len(tbm.model.bodies)} rigid bodies, {len(tbm.dofs)} DOFs, "
        f"{len(links)} links ({', '.join(f'{n} {g}' for g, n in counts.items())}). "
        "(a) bodies at their positions in the X–Y plane; (b) bodies as nodes and links as "
        "edges coloured by group, a hatch marks a link to ground or rock.",
        "schematic of bodies and links", [links_csv, bodies_csv])
    rows, attrs = [], []
    params = parameter_rows(machine)
    for r in params:
        rows.append([r.path, _fmt(r.value), r.unit, r.provenance, r.description])
        attrs.append({"class": "flagged"} if r.flagged else {})
    page.csv(pd.DataFrame([{"parameter": r.path, "value": r.value, "unit": r.unit,
                            "provenance": r.provenance, "flagged": r.flagged,
                            "description": r.description} for r in params]),
             "parameters", index=False)
    n_flagged = sum(r.flagged for r in params)
    src = f"<code>{_e(source)}</code>"
    if overrides:
        src += " with " + ", ".join(f"<code>--set {_e(o)}</code>" for o in overrides)
    return "\n".join([
        f"<p>Machine <b>{_e(machine.name)}</b> from {src}; the resolved machine is "
        '<a href="machine.toml">machine.toml</a> (re-run it with <code>tbmdyn report -c '
        "machine.toml</code>).</p>",
        fig,
        "<h3 id=\"parameters\">Parameters</h3>",
        f"<p>Every value in SI units with its provenance ([T1] paper Table 1, [§x] paper section, "
        f"[lit] literature, [derived], [assumed], [calibrated]). The <span class=\"flagged\">"
        f"{n_flagged} highlighted rows</span> are assumptions or calibrations, not values from the "
        'paper. [<a href="data/parameters.csv">parameters.csv</a>]</p>',
        '<div class="scroll">',
        _table(["parameter", "value", "unit", "provenance", "description"], rows,
               table_id="parameter-table", row_attrs=attrs, numeric=(1,)),
        "</div>",
    ])


def _modal_section(page: _Page, report) -> str:
    from tbmdyn.output.plots import plot_energy_heatmap, plot_mode_shapes

    modes = report.modes
    table = modes.table()
    by_class = modes.energy_by_class
    freq_frame = table.join(by_class.add_prefix("energy_"))
    freq_csv = page.csv(freq_frame, "frequencies")
    body_csv = page.csv(modes.energy_by_body, "energy_by_body")
    page.csv(modes.energy_by_dof, "energy_by_dof")
    shapes = pd.DataFrame(modes.shapes, index=pd.Index(modes.dofs, name="dof"),
                          columns=pd.RangeIndex(1, modes.n_modes + 1, name="mode"))
    shapes_csv = page.csv(shapes, "mode_shapes")
    rows, attrs = [], []
    for mode, row in table.iterrows():
        cls = by_class.loc[mode]
        rows.append([str(mode), f"{row.frequency_hz:.2f}", "rigid" if row.rigid else "",
                     row["class"], f"{row.dominant_body} ({row.dominant_fraction:.0%})",
                     *(f"{cls[c]:.0%}" for c in by_class.columns)])
        attrs.append({"data-mode": str(mode), "data-hz": repr(float(row.frequency_hz)),
                      **({"class": "rigid"} if row.rigid else {})})
    n_rigid = int(np.sum(modes.rigid))
    elastic = [i for i in range(modes.n_modes) if not modes.rigid[i]]
    first = modes.frequencies_hz[elastic[0]] if elastic else float("nan")
    heat = page.figure(
        plot_energy_heatmap(modes), "energy_heatmap",
        "Kinetic-energy fraction of each body in each mode (each column sums to 1); the "
        "counterpart of the paper's Fig. 10.", "heat map of modal kinetic energy by body",
        [body_csv])
    shapes_fig = page.figure(
        plot_mode_shapes(modes, N_MODE_SHAPES), "mode_shapes",
        f"The lowest {min(N_MODE_SHAPES, len(elastic))} elastic modes: each DOF's share of the "
        "mode's kinetic energy, signed by its direction of motion, coloured by motion class.",
        "bar charts of the lowest elastic mode shapes", [shapes_csv])
    gears = report.gears
    gear_csv = page.csv(gears, "gears")
    gear_rows = [[name, str(int(r.teeth)), f"{r.speed_rpm:.2f}", f"{r.rotation_frequency_hz:.3f}",
                  f"{r.mesh_frequency_hz:.2f}"] for name, r in gears.iterrows()]
    return "\n".join([
        f"<p>{modes.n_modes} modes of the {len(modes.dofs)}-DOF model (<code>K φ = ω² M φ</code>, "
        f"mass-normalized): {n_rigid} rigid-body mode{'s' if n_rigid != 1 else ''} at 0 Hz (the "
        f"free drive rotation), the lowest elastic mode at {first:.2f} Hz. The class names the "
        "dominant motion (torsional, lateral, axial, overturning) and the body groups holding "
        "at least 20 % of the kinetic energy.</p>",
        f'<h3 id="frequencies">Natural frequencies</h3><p>[<a href="{freq_csv}">frequencies.csv'
        "</a>; the same values as <code>tbmdyn modal --json</code>]</p>",
        '<div class="scroll tall">',
        _table(["mode", "f (Hz)", "rigid", "class", "dominant body",
                *(f"{c} energy" for c in by_class.columns)], rows, table_id="frequency-table",
               row_attrs=attrs, numeric=(0, 1, 5, 6, 7, 8)),
        "</div>",
        '<h3 id="energy">Kinetic-energy distribution</h3>', heat,
        '<h3 id="mode-shapes">Mode shapes</h3>', shapes_fig,
        '<h3 id="gear-frequencies">Rotation and mesh frequencies (paper Table 4)</h3>',
        f"<p>At the operating speed {report.campbell.operating_speed_rpm:g} rpm. "
        f'[<a href="{gear_csv}">gears.csv</a>]</p>',
        _table(["component", "teeth", "speed (rpm)", "rotation (Hz)", "mesh (Hz)"], gear_rows,
               table_id="gear-table", numeric=(1, 2, 3, 4)),
    ])


def _resonance_section(page: _Page, report) -> str:
    from tbmdyn.output.plots import plot_campbell

    camp = report.campbell
    lines_csv = page.csv(camp.order_lines(), "campbell_orders")
    cross_csv = page.csv(camp.to_frame(), "crossings", index=False)
    fig = page.figure(
        plot_campbell(camp, report.modes), "campbell",
        "Campbell diagram: excitation orders (1× rotation, cutter passing, gear mesh and its "
        "second harmonic) against the natural frequencies; circles mark crossings, shading the "
        f"speeds within ±{camp.margin:.0%} of a crossing, dashed the operating speed.",
        "Campbell diagram", [lines_csv, cross_csv])
    lo, hi = camp.speed_range_rpm
    speeds = camp.speeds_to_avoid_rpm
    items = "".join(f"<li>{s:.2f} rpm</li>" for s in speeds) or "<li>none</li>"
    warn = camp.operating_point_warnings()
    verdict = (f'<p class="warning">The operating speed {camp.operating_speed_rpm:g} rpm lies '
               "inside an avoidance band: " + ", ".join(
                   f"{_e(c.order)} near mode {c.mode} ({c.frequency_hz:.2f} Hz)" for c in warn)
               + ".</p>") if warn else (
        f"<p>The operating speed {camp.operating_speed_rpm:g} rpm is clear of all bands.</p>")
    rows = [[f"{c.speed_rpm:.2f}", c.order, str(c.mode), f"{c.frequency_hz:.2f}",
             f"{c.band_rpm[0]:.2f}–{c.band_rpm[1]:.2f}"] for c in camp.crossings]
    return "\n".join([
        fig,
        f"<h3 id=\"speeds-to-avoid\">Speeds to avoid in {lo:g}–{hi:g} rpm</h3>",
        f"<p>Where an excitation order comes within {camp.margin:.0%} of an elastic natural "
        "frequency (critical speed = 60 f / order):</p>",
        f'<ul id="speeds-to-avoid-list" class="inline">{items}</ul>', verdict,
        _table(["speed (rpm)", "order", "mode", "f (Hz)", "avoid (rpm)"], rows,
               table_id="crossings-table", numeric=(0, 2, 3)) if rows else "",
    ])


def _run_simulation(machine, duration: float, warnings: list[str]) -> tuple[_TimeData | None,
                                                                             str]:
    try:
        from tbmdyn.api import simulate
    except ImportError as exc:
        return None, f"time response unavailable: tbmdyn.api.simulate is not importable ({exc})"
    try:
        sim = simulate(machine, duration=duration)
        return _time_data(sim), ""
    except InputError:
        raise
    except Exception as exc:  # the rest of the report is still useful; say why it is missing
        reason = f"time response unavailable: simulate failed ({exc.__class__.__name__}: {exc})"
        warnings.append(reason)
        return None, reason


def _time_section(page: _Page, td: _TimeData | None, reason: str, report,
                  duration: float) -> str:
    if td is None:
        return _unavailable(reason)
    from tbmdyn.output.plots import (
        plot_loads,
        plot_spectra,
        plot_time_histories,
        spectra_frame,
    )

    parts = [f"<p>Newmark time response at the operating point "
             f"({report.campbell.operating_speed_rpm:g} rpm, {duration:g} s of machine time, "
             f"{len(td.time)} output samples) under the cutterhead loads.</p>"]
    if td.loads is not None:
        loads_csv = page.csv(td.loads, "loads")
        parts += ['<h3 id="loads">Loads on the cutterhead</h3>',
                  page.figure(plot_loads(td.raw), "loads",
                              "Resultants of the cutter forces on the cutterhead (kN, kN·m); "
                              "dashed: mean.", "cutterhead load time histories", [loads_csv])]
    disp = pd.DataFrame(td.displacement, index=pd.Index(td.time, name="time_s"), columns=td.dofs)
    disp_csv = page.csv(disp, "displacement", float_format="%.6e")
    spectra = spectra_frame(td.raw)
    spec_csv = page.csv(spectra, "spectra", float_format="%.6e")
    mesh = float(report.gears.loc["ring gear", "mesh_frequency_hz"])
    parts += [
        '<h3 id="time-histories">Time histories</h3>',
        page.figure(plot_time_histories(td.raw), "time_histories",
                    "Displacement of every DOF of every body (mm; rotations in mrad, dashed).",
                    "time histories of every body", [disp_csv]),
        '<h3 id="spectra">Spectra</h3>',
        page.figure(plot_spectra(td.raw, mesh, spectra=spectra), "spectra",
                    f"Welch power spectral density of every DOF; dotted: gear mesh {mesh:.2f} Hz "
                    "and harmonics.", "spectra of every body", [spec_csv]),
    ]
    body_csv = page.csv(td.body_summary, "body_summary")
    units = ("as in the unit column" if "unit" in td.body_summary.columns
             else "SI (m, rad)")
    dof_csv = page.csv(td.dof_summary, "dof_summary")
    parts += [
        '<h3 id="body-summary">Per-body summary</h3>',
        f"<p>Mean, RMS about the mean, peak-to-peak and max |x| of every body's components "
        f"after the start-up transient; units {units}. [<a href=\"{body_csv}\">"
        f'body_summary.csv</a>, <a href="{dof_csv}">dof_summary.csv</a> (SI)]</p>',
        '<div class="scroll">', _frame_table(td.body_summary, "body-summary-table"), "</div>",
        "<details><summary>Per-DOF summary</summary>",
        '<div class="scroll">', _frame_table(td.dof_summary, "dof-summary-table"), "</div>",
        "</details>",
    ]
    return "\n".join(parts)


def _studies_section(page: _Page, machine, warnings: list[str]) -> tuple[str, str]:
    from tbmdyn.studies import STUDIES, run_study

    parts = ["<p>The paper's four parameter studies (docs/model.md §11), each run on this machine.</p>"]
    status = "ok"
    for name in STUDIES:
        out = page.root / "studies" / name
        out.mkdir(parents=True)
        parts.append(f'<h3 id="study-{name}">Study: {name}</h3>')
        try:
            result = run_study(name, machine, out)
        except Exception as exc:  # one failing study (or one not for this machine) does not sink the report
            reason = (f"study {name} does not apply: {exc}" if isinstance(exc, InputError)
                      else f"study {name} failed ({exc.__class__.__name__}: {exc})")
            warnings.append(reason)
            parts.append(_unavailable(reason))
            status = "partial"
            continue
        parts.append(_study_html(page, name, result, out))
    return "\n".join(parts), status


def _study_html(page: _Page, name: str, result: Any, out: Path) -> str:
    parts = []
    title = getattr(result, "title", None)
    if isinstance(title, str) and title:
        ref = getattr(result, "figure_ref", "")
        parts.append(f"<p><b>{_e(title)}</b>{f' (paper {_e(ref)})' if ref else ''}</p>")
    settings = getattr(result, "settings", None)
    if isinstance(settings, dict) and settings.get("description"):
        parts.append(f"<p>{_e(settings['description'])}</p>")
    findings = getattr(result, "findings", None)
    if isinstance(findings, pd.DataFrame) and len(findings):
        page.csv(findings, f"study_{name}_findings", index=False)
        parts.append(_table([str(c) for c in findings.columns],
                            [[_fmt(v) for v in row] for row in findings.itertuples(index=False)],
                            table_id=f"study-{name}-findings",
                            caption="Our finding beside the paper's"))
    frame = None
    if isinstance(result, pd.DataFrame):
        frame = result
    elif not parts:
        for attr in ("to_frame", "table", "frame", "summary", "data"):
            value = getattr(result, attr, None)
            with contextlib.suppress(Exception):
                value = value() if callable(value) else value
                if isinstance(value, pd.Series):
                    value = value.to_frame()
                if isinstance(value, pd.DataFrame):
                    frame = value
                    break
    if frame is not None:
        page.csv(frame, f"study_{name}")
        parts.append('<div class="scroll">' + _frame_table(frame.head(60)) + "</div>")
    files = sorted(p for p in out.rglob("*") if p.is_file() and not p.name.startswith("."))
    stems = {}
    for p in files:
        if p.suffix.lower() in (".svg", ".png"):
            stems.setdefault(p.with_suffix(""), []).append(p)
    for stem, paths in stems.items():
        shown = next((p for p in paths if p.suffix.lower() == ".svg"), paths[0])
        rel = shown.relative_to(page.root).as_posix()
        parts.append(f'<figure><img src="{_e(rel)}" alt="{_e(name)} study figure '
                     f'{_e(stem.name)}"><figcaption>{_e(stem.name)}</figcaption></figure>')
    others = [p for p in files if p.suffix.lower() not in (".svg", ".png")]
    if others:
        parts.append("<p>Files: " + ", ".join(
            f'<a href="{_e(p.relative_to(page.root).as_posix())}">{_e(p.name)}</a>'
            for p in others) + "</p>")
    return "\n".join(parts) or "<p>(the study returned nothing to show)</p>"


# --- against the paper --------------------------------------------------------------------

def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("agree" if ok else "differ")


def _global_xy(tbm, td: _TimeData, body: str) -> tuple[np.ndarray, np.ndarray]:
    """X and Y displacement of a body's reference point from its translational DOFs."""
    b = tbm.model.body(body)
    x = np.zeros(len(td.time[td.window]))
    y = np.zeros_like(x)
    for d in b.dofs:
        if d.kind != "translation":
            continue
        q = td.column(f"{body}.{d.name}")
        x += q * d.direction[0]
        y += q * d.direction[1]
    return x, y


def paper_comparison(report, td: _TimeData | None = None, time_reason: str = "") -> pd.DataFrame:
    """Every number of docs/model.md §12 beside ours: quantity, paper, ours, agreement, reason."""
    from tbmdyn.analysis.resonance import gear_frequency_table

    modes, tbm = report.modes, report.tbm
    freqs = modes.frequencies_hz
    rows: list[dict[str, str]] = []

    def add(quantity, paper, ours, ok, reason):
        rows.append({"quantity": quantity, "paper": paper, "ours": ours,
                     "agreement": _verdict(ok), "reason": reason})

    n = len(modes.dofs)
    add("degrees of freedom", "64", str(n), n == 64,
        "same bodies and DOFs as the paper (docs/model.md §2)" if n == 64 else
        "this machine has a different number of splits, pinions or cylinders")
    add("ω₁ (first mode)", "0 Hz, rigid", f"{freqs[0]:.2f} Hz" + (", rigid" if modes.rigid[0]
                                                                    else ""),
        bool(modes.rigid[0]),
        "the torsional chain motors–pinions–ring–cutterhead is free (docs/model.md §7)")
    elastic = [i for i in range(modes.n_modes) if not modes.rigid[i]]
    flagged = _flagged_note(tbm.machine)
    for f_paper in PAPER_FREQUENCIES_HZ:
        if not elastic:
            add(f"natural frequency {f_paper:g} Hz", f"{f_paper:g} Hz", "—", None, "no elastic mode")
            continue
        k = min(elastic, key=lambda i: abs(freqs[i] - f_paper))
        rel = (freqs[k] - f_paper) / f_paper
        ok = abs(rel) <= FREQUENCY_TOLERANCE
        what = "gears and ring (low)" if f_paper in (8.8, 32.0) else "other modes"
        if ok and f_paper == 8.8:
            reason = ("motor inertia is calibrated to put the motor torsional modes here "
                      "(docs/model.md §3)")
        elif ok:
            reason = f"within {FREQUENCY_TOLERANCE:.0%}"
        else:
            reason = (f"nearest mode is {rel:+.0%} off; the paper's parameters are incomplete "
                      f"(docs/model.md §12): ours rest on {flagged}")
        add(f"natural frequency, {what}", f"{f_paper:g} Hz",
            f"{freqs[k]:.2f} Hz (mode {k + 1}: {modes.classes[k]})", ok, reason)
    paper_gears = gear_frequency_table(tbm.machine, PAPER_SPEED_RPM)
    mesh = float(paper_gears.loc["ring gear", "mesh_frequency_hz"])
    pinion = float(paper_gears.loc["pinion", "speed_rpm"])
    z_g, z_p = int(paper_gears.loc["ring gear", "teeth"]), int(paper_gears.loc["pinion", "teeth"])
    add(f"mesh frequency at {PAPER_SPEED_RPM:g} rpm", f"{PAPER_MESH_HZ:g} Hz", f"{mesh:.2f} Hz",
        abs(mesh - PAPER_MESH_HZ) <= 0.05 + 1e-9,
        f"Z_g·n/60 with Z_g = {z_g} [T4]; the paper rounds to 0.1 Hz")
    add(f"pinion speed at {PAPER_SPEED_RPM:g} rpm", f"{PAPER_PINION_RPM:g} rpm",
        f"{pinion:.2f} rpm", abs(pinion - PAPER_PINION_RPM) <= 0.05 + 1e-9,
        f"n·Z_g/Z_p = n·{z_g}/{z_p} [T1, T4]")

    disp_rows = [
        ("center block axial displacement", "0.85 mm (the largest)"),
        ("largest displacement of all bodies", "center block axial"),
        ("center block Y / X (longitudinal / transverse)", "≈ 2–3"),
        ("ring gear axial / radial", "≈ 10 (an order of magnitude)"),
        ("pinion transverse (X)", "0.010–0.028 mm"),
        ("pinion longitudinal (Y)", "0.012–0.032 mm"),
        ("support shell axial", "0.006–0.014 mm"),
        ("main beam axial", "0.02–0.045 mm"),
    ]
    if td is None:
        for q, p in disp_rows:
            add(q, p, "—", None, time_reason or "time response unavailable")
        return pd.DataFrame(rows)
    skipped = float(td.time[td.window][0] - td.time[0]) if len(td.time) else 0.0
    measure = f"max |x| (static + vibration) after the first {skipped:g} s"
    try:
        _displacement_rows(add, tbm, td, disp_rows, measure)
    except (KeyError, ValueError) as exc:
        rows[:] = [r for r in rows if r["quantity"] not in dict(disp_rows)]
        for q, p in disp_rows:
            add(q, p, "—", None, f"cannot compare: {exc}")
    return pd.DataFrame(rows)


def _flagged_note(machine) -> str:
    from tbmdyn.machine.describe import parameter_rows

    names = [r.path for r in parameter_rows(machine) if r.flagged and not r.derived]
    picks = [n for n in names if any(w in n for w in ("mesh_stiffness", "split_radius",
                                                      "bolt_radius", "motor_inertia",
                                                      "gripper_rock", "cylinder_mass"))]
    return "[assumed] values such as " + ", ".join(picks[:4]) + (
        " and the published ring mass of 846 kg (flagged low)" if any(
            n == "ring.mass" for n in names) else "")


def _displacement_rows(add, tbm, td: _TimeData, disp_rows, measure: str) -> None:
    mm = 1e3

    def peak(label: str) -> float:
        return float(np.max(np.abs(td.column(label))))

    def amp(label: str) -> float:
        x = td.column(label)
        return 0.5 * float(np.max(x) - np.min(x))

    def both(label: str) -> str:
        return f"{peak(label) * mm:.4f} mm (vibration ½p2p {amp(label) * mm:.4f} mm)"

    def in_range(values: Sequence[float], lo: float, hi: float) -> bool:
        return (min(values) >= lo * (1 - RANGE_TOLERANCE)
                and max(values) <= hi * (1 + RANGE_TOLERANCE))

    cz = peak("center.z") * mm
    add(disp_rows[0][0], disp_rows[0][1], both("center.z"),
        abs(cz - 0.85) / 0.85 <= VALUE_TOLERANCE,
        f"{measure}; agree within {VALUE_TOLERANCE:.0%}; set by the cutter forces and geology, "
        "[assumed] where the paper gives none (docs/model.md §8)")
    # split tangential DOFs carry the drive's rigid-rotation excursion a_L*rz: not vibration
    candidates = [d for d in td.dofs if d.split(".", 1)[1] not in ("rx", "ry", "rz", "tau")]
    biggest = max(candidates, key=peak)
    add(disp_rows[1][0], disp_rows[1][1], f"{biggest} ({peak(biggest) * mm:.3f} mm)",
        biggest == "center.z",
        "largest max |x| over the translational DOFs (split tangential DOFs left out: they "
        "carry the drive rotation a_L·rz)")
    x, y = _global_xy(tbm, td, "center")
    ratio = float(np.max(np.abs(y)) / max(np.max(np.abs(x)), 1e-300))
    add(disp_rows[2][0], disp_rows[2][1], f"{ratio:.2f}",
        2.0 * (1 - RANGE_TOLERANCE) <= ratio <= 3.0 * (1 + RANGE_TOLERANCE),
        f"max |Y| / max |X| of the center block; agree inside 2–3 ±{RANGE_TOLERANCE:.0%}; "
        "depends on the [assumed] soft-over-hard face and cutter layout")
    rx, ry = _global_xy(tbm, td, "ring")
    radial = float(np.max(np.hypot(rx, ry)))
    ring_ratio = peak("ring.z") / max(radial, 1e-300)
    add(disp_rows[3][0], disp_rows[3][1], f"{ring_ratio:.1f}", 5.0 <= ring_ratio <= 20.0,
        "max |z| / max radial displacement of the ring gear; agree within 5–20")
    pinions = [b.name for b in tbm.model.bodies if b.name.startswith("pinion")]
    px = [float(np.max(np.abs(_global_xy(tbm, td, p)[0]))) * mm for p in pinions]
    py = [float(np.max(np.abs(_global_xy(tbm, td, p)[1]))) * mm for p in pinions]
    for row, values, (lo, hi) in ((disp_rows[4], px, (0.010, 0.028)),
                                  (disp_rows[5], py, (0.012, 0.032))):
        add(row[0], row[1],
            f"{min(values):.4f}–{max(values):.4f} mm" if values else "—",
            in_range(values, lo, hi) if values else None,
            f"range over the {len(values)} pinions of {measure}, h/v projected on X/Y; agree "
            f"when inside the paper's range ±{RANGE_TOLERANCE:.0%}; the mesh stiffness is "
            "[assumed]")
    for row, label, (lo, hi) in ((disp_rows[6], "shell.z", (0.006, 0.014)),
                                 (disp_rows[7], "beam.z", (0.02, 0.045))):
        v = peak(label) * mm
        add(row[0], row[1], both(label), in_range([v], lo, hi),
            f"{measure}; agree when inside the paper's range ±{RANGE_TOLERANCE:.0%}; mostly the "
            "static deflection under the thrust, set by the propulsion stiffnesses (partly "
            "[assumed])")


def _paper_section(page: _Page, frame: pd.DataFrame) -> str:
    csv = page.csv(frame, "paper_comparison", index=False)
    rows = []
    for r in frame.itertuples(index=False):
        rows.append([_e(r.quantity), _e(r.paper), _e(r.ours),
                     f'<span class="{_e(r.agreement).replace("/", "")}">{_e(r.agreement)}</span>',
                     _e(r.reason)])
    n_agree = int((frame["agreement"] == "agree").sum())
    n_differ = int((frame["agreement"] == "differ").sum())
    return "\n".join([
        f"<p>Every result the paper reports (docs/model.md §12) beside ours: {n_agree} agree, "
        f"{n_differ} differ. The paper's parameters are incomplete, so this is a comparison with "
        "reasons, not a target the model was tuned to (only the motor inertia is calibrated, "
        f'to the 8.8 Hz modes). [<a href="{csv}">paper_comparison.csv</a>]</p>',
        _table(["quantity", "paper", "ours", "agreement", "reason"], rows,
               table_id="paper-table", raw=True),
    ])


# --- exports ------------------------------------------------------------------------------

def _export_mat(root: Path, report, td: _TimeData | None) -> Path:
    import scipy.io

    mats = report.tbm.matrices
    data: dict[str, Any] = {
        "M": mats.M, "C": mats.C, "K": mats.K,
        "dofs": np.array(mats.dofs, dtype=object),
        "frequencies_hz": np.asarray(report.modes.frequencies_hz),
        "mode_shapes": np.asarray(report.modes.shapes),
        "rigid": np.asarray(report.modes.rigid, dtype=np.uint8),
        "mesh_vectors": report.tbm.mesh_vectors,
    }
    if td is not None:
        data["time"] = td.time
        data["displacement"] = td.displacement
        data["sim_dofs"] = np.array(td.dofs, dtype=object)
        if td.loads is not None:
            data["loads"] = td.loads.to_numpy(float)
            data["load_names"] = np.array([str(c) for c in td.loads.columns], dtype=object)
            data["load_time"] = td.loads.index.to_numpy(float)
    path = root / "tbmdyn.mat"
    scipy.io.savemat(path, data, do_compression=True)
    return path


# --- the page -----------------------------------------------------------------------------

_CSS = """
:root { --ink:#1b1b1b; --muted:#5b5b5b; --rule:#d0d0d0; --flag:#fff1c2; --flag-edge:#E69F00; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", "DejaVu Sans", sans-serif;
       color: var(--ink); margin: 0 auto; max-width: 1320px; padding: 1.2rem 1.6rem 4rem; }
h1 { font-size: 1.7rem; margin: .2rem 0 .3rem; }
h2 { font-size: 1.35rem; margin: 2.4rem 0 .6rem; padding-top: .4rem;
     border-top: 2px solid var(--ink); }
h3 { font-size: 1.08rem; margin: 1.6rem 0 .4rem; }
.meta, figcaption, .links { color: var(--muted); font-size: .88rem; }
nav ol { columns: 2; margin: .4rem 0; }
figure { margin: .8rem 0 1.4rem; }
figure img { max-width: 100%; height: auto; display: block; border: 1px solid #eee; }
table { border-collapse: collapse; font-size: .86rem; margin: .4rem 0 1rem; }
th, td { border-bottom: 1px solid var(--rule); padding: .22rem .55rem; text-align: left;
         vertical-align: top; }
th { background: #f3f3f3; position: sticky; top: 0; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr.flagged td { background: var(--flag); }
tr.flagged td:first-child { box-shadow: inset 4px 0 0 var(--flag-edge); }
span.flagged { background: var(--flag); padding: 0 .25rem; }
tr.rigid td { color: var(--muted); font-style: italic; }
.scroll { overflow-x: auto; }
.scroll.tall { max-height: none; }
.agree { color: #00674f; font-weight: 600; }
.differ { color: #a63d00; font-weight: 600; }
.na { color: var(--muted); }
.unavailable { padding: .6rem .9rem; background: #f3f3f3; border-left: 4px solid #888; }
.warning { padding: .5rem .9rem; background: #fde3d4; border-left: 4px solid #D55E00; }
ul.inline { display: flex; flex-wrap: wrap; gap: .35rem .6rem; padding-left: 0;
            list-style: none; }
ul.inline li { background: #eef3f8; border: 1px solid #c9d6e3; border-radius: 3px;
               padding: .05rem .5rem; font-variant-numeric: tabular-nums; }
code { font-size: .92em; }
#selfcheck { display: none; }
@media print {
  body { max-width: none; padding: 0; font-size: 10pt; }
  h2 { break-before: page; }
  figure, table { break-inside: avoid; }
  th { position: static; }
  .links { display: none; }
}
"""

_SELFCHECK = """
(function () {
  var errors = [];
  window.addEventListener("error", function (e) {
    var t = e.target;
    if (t && t !== window && (t.src || t.href)) { errors.push("failed to load " + (t.src || t.href)); }
    else { errors.push(String(e.message || e)); }
  }, true);
  window.addEventListener("load", function () {
    var images = Array.prototype.map.call(document.images, function (i) {
      return {src: i.getAttribute("src"), ok: i.complete && i.naturalWidth > 0,
              width: i.naturalWidth, height: i.naturalHeight};
    });
    var headings = Array.prototype.map.call(document.querySelectorAll("h2[id]"), function (h) {
      return {id: h.id, text: h.textContent};
    });
    var rows = Array.prototype.map.call(
      document.querySelectorAll("#frequency-table tbody tr"), function (r) {
        return {mode: Number(r.getAttribute("data-mode")), hz: Number(r.getAttribute("data-hz")),
                shown: r.cells[1].textContent};
      });
    document.getElementById("selfcheck").textContent = JSON.stringify({
      errors: errors, images: images, headings: headings, frequency_rows: rows,
      height: document.documentElement.scrollHeight});
  });
})();
"""


def _page(title: str, meta: str, warnings: Sequence[str], sections: Sequence[tuple[str, str]]
          ) -> str:
    nav = "".join(f'<li><a href="#{sid}">{_e(SECTION_IDS[sid])}</a></li>' for sid, _ in sections)
    warn = ""
    if warnings:
        warn = '<div class="warning"><b>Warnings</b><ul>' + "".join(
            f"<li>{_e(w)}</li>" for w in warnings) + "</ul></div>"
    body = "\n".join(f'<section>\n<h2 id="{sid}">{_e(SECTION_IDS[sid])}</h2>\n{content}\n'
                     "</section>" for sid, content in sections)
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="tbmdyn">
<title>{_e(title)}</title>
<style>{_CSS}</style>
<script>{_SELFCHECK}</script>
</head>
<body>
<header>
<h1>{_e(title)}</h1>
<p class="meta">{meta}</p>
{warn}
<nav><b>Contents</b><ol>{nav}</ol></nav>
</header>
<main>
{body}
</main>
<pre id="selfcheck"></pre>
</body>
</html>
"""


def _files_section(root: Path) -> str:
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.name != REPORT_MARKER)
    rows = []
    for p in files:
        rel = p.relative_to(root).as_posix()
        rows.append([f'<a href="{_e(rel)}">{_e(rel)}</a>', f"{p.stat().st_size / 1024:,.1f} kB"])
    return ("<p>Everything in this folder: figures as SVG and PNG, the data behind every figure "
            "and table as CSV (SI units unless a <code>unit</code> column says otherwise), the "
            "resolved machine as TOML.</p>"
            + _table(["file", "size"], rows, table_id="files-table", raw=True, numeric=(1,)))


# --- the whole report ---------------------------------------------------------------------

def write_report(machine, out_dir: str | Path, *, studies: bool = False,
                 export: Sequence[str] = (), duration: float | None = None,
                 source: str | None = None, overrides: Sequence[str] = (),
                 progress: Callable[[str], contextlib.AbstractContextManager] | None = None,
                 ) -> ReportResult:
    """Write the HTML report of ``machine`` (a :class:`~tbmdyn.machine.schema.Machine`, a TOML
    path, or ``None`` for the built-in machine) into the folder ``out_dir``.

    ``studies`` adds the four parameter studies, ``export=("mat",)`` writes ``tbmdyn.mat``,
    ``duration`` (s) is the simulated time of the time response (default ``solver.duration``).
    Bad input (machine file, output folder, options) raises :class:`InputError`.
    """
    from tbmdyn import __version__, api
    from tbmdyn.machine.describe import commented_toml
    from tbmdyn.machine.schema import Machine

    t_start = _time.perf_counter()
    stage = progress or _NullStages()
    export = tuple(dict.fromkeys(e.lower() for e in export))
    for fmt in export:
        if fmt not in EXPORT_FORMATS:
            raise InputError(f"unknown export format {fmt!r} (use: {', '.join(EXPORT_FORMATS)})",
                             key="--export")
    if duration is not None and not (duration > 0 and math.isfinite(duration)):
        raise InputError(f"must be a positive number of seconds, got {duration}", key="--duration")
    if not isinstance(machine, Machine):
        source = source or (str(machine) if machine is not None else "<built-in machine>")
        machine = api.load_machine(machine, overrides)
    source = source or "<built-in machine>"
    duration = float(duration if duration is not None else machine.solver.duration)
    target = _check_target(out_dir)
    staging = _staging_dir(target)
    warnings: list[str] = []
    status: dict[str, str] = {}
    try:
        page = _Page(staging)
        (staging / "machine.toml").write_text(commented_toml(machine), encoding="utf-8")
        with stage("modal analysis"):
            report = api.modal(machine)
        with stage("machine schematic"):
            machine_html = _machine_section(page, report.tbm, source, overrides)
            status["machine"] = "ok"
        with stage("modal figures"):
            modal_html = _modal_section(page, report)
            status["modal-analysis"] = "ok"
        with stage("Campbell diagram"):
            resonance_html = _resonance_section(page, report)
            status["resonance"] = "ok"
        with stage(f"time response ({duration:g} s)"):
            td, reason = _run_simulation(machine, duration, warnings)
        with stage("time-response figures"):
            time_html = _time_section(page, td, reason, report, duration)
            status["time-response"] = "ok" if td is not None else reason
        sections = [("machine", machine_html), ("modal-analysis", modal_html),
                    ("resonance", resonance_html), ("time-response", time_html)]
        if studies:
            with stage("parameter studies"):
                studies_html, st = _studies_section(page, machine, warnings)
                status["parameter-studies"] = st
            sections.append(("parameter-studies", studies_html))
        with stage("against the paper"):
            sections.append(("against-the-paper",
                             _paper_section(page, paper_comparison(report, td, reason))))
            status["against-the-paper"] = "ok"
        if export:
            with stage("exports"):
                _export_mat(staging, report, td)
        with stage("writing index.html"):
            (staging / REPORT_MARKER).write_text(json.dumps(
                {"tbmdyn": __version__, "machine": machine.name}) + "\n", encoding="utf-8")
            sections.append(("files", _files_section(staging)))
            status["files"] = "ok"
            now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
            meta = (f"tbmdyn {_e(__version__)} · {_e(now)} · machine from <code>{_e(source)}"
                    f"</code> · {len(report.tbm.dofs)} DOFs · Python {_e(sys.version.split()[0])}")
            text = _page(f"TBM host-system vibration report: {machine.name}", meta, warnings,
                         sections)
            tmp_index = staging / ".index.html.part"
            tmp_index.write_text(text, encoding="utf-8")
            os.replace(tmp_index, staging / "index.html")
        _swap_into_place(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return ReportResult(directory=target, index=target / "index.html",
                        seconds=_time.perf_counter() - t_start, warnings=warnings,
                        sections=status)
