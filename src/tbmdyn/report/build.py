"""``write_report``: one machine in, one self-contained report folder out.

``DIR/index.html`` opens from disk with no server and no network: figures are files beside it
(``figures/*.svg``; ``*.png`` too with ``png=True``), the data behind every figure and table are CSV files
in ``data/``, the resolved machine is ``machine.toml``. The folder is written atomically
(:mod:`tbmdyn.report.staging`).

The report takes the results as the API returns them: :func:`tbmdyn.api.modal` (a
:class:`~tbmdyn.api.ModalReport`), :func:`tbmdyn.api.simulate` (a
:class:`~tbmdyn.analysis.response.ResponseResult`) and :func:`tbmdyn.studies.run_study`.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import shutil
import sys
import time as _time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from tbmdyn import __version__, api
from tbmdyn.analysis.response import check_output_size
from tbmdyn.display import ResultDisplay
from tbmdyn.errors import InputError
from tbmdyn.files import check_interrupt, write_text_atomic
from tbmdyn.machine.describe import commented_toml
from tbmdyn.machine.schema import Machine
from tbmdyn.model.tbm import TBMModel
from tbmdyn.report.export import EXPORT_FORMATS
from tbmdyn.report.forked import Forked
from tbmdyn.report.progress import NullStages, Stages
from tbmdyn.report.single_file import check_single_file_target, inline_page
from tbmdyn.report.staging import REPORT_MARKER, check_target, staging_dir, swap_into_place
from tbmdyn.report.time_part import run_simulation, time_part

if TYPE_CHECKING:
    from tbmdyn.report.html import Page

__all__ = ["ReportResult", "pack_report", "run_simulation", "write_compare_report", "write_report"]


@dataclass(repr=False)
class ReportResult(ResultDisplay):
    """What :func:`write_report` wrote.

    Examples
    --------
    A report is written by :func:`write_report` (its example writes one); its view in a notebook:

    >>> from pathlib import Path
    >>> ReportResult(Path("report"), Path("report/index.html"), 31.5, sections={"machine": "ok", "studies": "off"})
    ReportResult(index=report/index.html, sections_ok=1/2, warnings=0, seconds=31.5)
    """

    directory: Path
    index: Path
    seconds: float
    warnings: list[str] = field(default_factory=list)
    sections: dict[str, str] = field(default_factory=dict)
    """Section id -> ``"ok"`` or ``"unavailable: <reason>"``."""
    single_file: bool = False
    """The report is the one file ``index`` (``--single-file``)."""

    def _display_items(self) -> list[tuple[str, str]]:
        ok = sum(v == "ok" for v in self.sections.values())
        return [("index", str(self.index)), ("sections_ok", f"{ok}/{len(self.sections)}"),
                ("warnings", str(len(self.warnings))), ("seconds", f"{self.seconds:.1f}")]

    @property
    def size_bytes(self) -> int:
        """Total size of the report's files, bytes."""
        if self.single_file:
            return self.index.stat().st_size
        return sum(p.stat().st_size for p in self.directory.rglob("*") if p.is_file())


def _checked(stages: Stages) -> Stages:
    """``stages`` that, after each stage, raise an interrupt that C code (a figure) swallowed."""

    @contextlib.contextmanager
    def stage(name: str) -> Iterator[None]:
        with stages(name):
            yield
        check_interrupt()

    return stage


def write_report(machine, out_dir: str | Path, *, studies: bool = False,
                 export: Sequence[str] = (), duration: float | None = None,
                 source: str | None = None, overrides: Sequence[str] = (),
                 progress: Stages | None = None, single_file: bool = False,
                 measured: str | Path | None = None, sensors: str | Path | None = None,
                 measured_band: tuple[float, float] = (2.0, 100.0), events: Sequence[str] = (),
                 studies_quick: bool = False, png: bool = False) -> ReportResult:
    """Write the HTML report of ``machine`` into the folder ``out_dir``.

    The report is built in a temporary sibling folder and renamed into place when complete: an
    interrupt or a failure leaves the old report (or nothing). A folder that is neither empty nor
    an earlier tbmdyn report is refused.

    Parameters
    ----------
    machine : Machine, str, Path or None
        A machine, a machine TOML file, or None for the built-in machine.
    out_dir : str or Path
        The report folder: ``index.html``, ``figures/`` (SVG), ``data/`` (CSV), ``machine.toml``;
        with ``single_file``, the one ``.html`` file to write.
    studies : bool
        Also run the paper's four parameter studies (slow).
    studies_quick : bool
        Also run the four studies, quickly (implies ``studies``): fewer values, one load seed and
        ``duration`` s per case (:func:`tbmdyn.report.sections.studies.quick_settings`).
    export : sequence of str
        ``("mat",)`` also writes ``tbmdyn.mat`` (M, C, K, modes, time response).
    duration : float, optional
        Simulated time of the time response, s (default: ``solver.duration``).
    source : str, optional
        How the page names the machine (default: the path, or the built-in machine).
    overrides : sequence of str
        ``PATH=VALUE`` settings applied to a machine loaded here (and shown in the page).
    progress : callable, optional
        A stage reporter (:func:`tbmdyn.report.terminal_progress`; default: none).
    single_file : bool
        Write one HTML file carrying everything (figures, data and files as ``data:`` URIs,
        :mod:`tbmdyn.report.single_file`) instead of a folder.
    measured, sensors : str or Path, optional
        A measured record (CSV, UFF, TDMS) and its sensor file: the report gets the section
        "Measured against the model" of ``tbmdyn compare`` (identified in ``measured_band``, Hz).
    events : sequence of str
        Operating events ``NAME:PARAM=VALUE,...`` (docs/model.md §16): the report gets the section
        "Events", one nonlinear run per event (none by default).
    png : bool
        Also write every figure as PNG (150 dpi) beside its SVG, linked from the page. Off by
        default: it draws every figure a second time (a third of a default report's CPU).

    Returns
    -------
    ReportResult
        The folder, its index, the wall time, the warnings and each section's status.

    Raises
    ------
    InputError
        Bad input, with ``key`` naming the parameter: ``out_dir`` (a file, a foreign folder, not
        writable), ``export``, ``duration``, or the machine file's key. A failing time response or
        study is not an error: it becomes a warning and its section says why.

    Examples
    --------
    >>> import tbmdyn
    >>> out = getfixture("tmp_path") / "report.html"
    >>> res = tbmdyn.write_report(None, out, duration=0.2, single_file=True)  # one file, to mail
    >>> res.index == out, res.single_file, res.sections["modal-analysis"]
    (True, True, 'ok')
    >>> [p.name for p in out.parent.iterdir()]  # no staging folder left behind
    ['report.html']

    The folder (``single_file=False``) holds the same page with its figures and data beside it.
    """
    t_start = _time.perf_counter()
    stage = _checked(progress or NullStages())
    export = tuple(dict.fromkeys(e.lower() for e in export))
    for fmt in export:
        if fmt not in EXPORT_FORMATS:
            raise InputError(f"unknown export format {fmt!r} (use: {', '.join(EXPORT_FORMATS)})",
                             key="export")
    if duration is not None and not (duration > 0 and math.isfinite(duration)):
        raise InputError(f"must be a positive number of seconds, got {duration}", key="duration")
    if (measured is None) != (sensors is None):
        raise InputError("a measured record needs its sensor file and the other way round",
                         key="sensors" if sensors is None else "measured")
    record = None
    if measured is not None:  # read and checked before anything is computed: bad input fails fast
        from tbmdyn.measurement import load_sensors, read_record
        from tbmdyn.measurement.records import check_band

        record = read_record(measured, load_sensors(sensors))
        check_band(record, measured_band)
    from tbmdyn.analysis.nonlinear.events import parse_event

    parsed_events = [parse_event(s, key="event") for s in events]  # bad input fails fast
    if not isinstance(machine, Machine):
        source = source or (str(machine) if machine is not None else "<built-in machine>")
        machine = api.load_machine(machine, overrides)
    source = source or "<built-in machine>"
    duration = float(duration if duration is not None else machine.solver.duration)
    try:
        check_output_size(len(api.build(machine).dofs), duration, machine.solver.dt, machine.solver.output_every)
    except InputError as exc:
        raise InputError(f"{exc.reason.partition(':')[0]}: use a shorter duration", key="duration") from None
    target = check_single_file_target(out_dir) if single_file else check_target(out_dir)
    warnings: list[str] = []
    status: dict[str, str] = dict.fromkeys(("machine", "modal-analysis", "resonance", "frequency-response"), "")
    # (the reading order; each set when its section is made)
    # the modules of the sections (matplotlib, scipy.signal, ...) are imported as they are needed: the
    # time-response part imports its own in its child, beside the parent's (tbmdyn.report.forked)
    timed: Forked | None = None
    page = None
    staging: Path | None = None
    try:  # from the staging folder's creation on: an interrupt anywhere after it removes it
        staging = staging_dir(target)
        from tbmdyn.report.figure_jobs import FigureJobs
        from tbmdyn.report.html import Page, escape, render_page

        (staging / "figures").mkdir()
        (staging / "data").mkdir()
        (staging / "machine.toml").write_text(commented_toml(machine), encoding="utf-8")
        with stage("modal analysis"):
            report = api.modal(machine)
        # the time part forked first: its simulation runs beside the figure children's warm-up
        # (FigureJobs); it draws nothing itself (hand_over: its figures come back with its value)
        timed = Forked(lambda: time_part(staging, png, report, machine, duration, keep_response=bool(export),
                                         hand_over=True))
        page = Page(staging, jobs=FigureJobs(), png=png, make_folders=False)
        from tbmdyn.report.sections.frequency import frequency_section
        from tbmdyn.report.sections.machine import machine_section
        from tbmdyn.report.sections.modal import modal_section
        from tbmdyn.report.sections.resonance import resonance_section

        # computed in the order of their figures' drawing cost, largest first (the figure children
        # start on it while the parent goes on); the page keeps the reading order (`sections`)
        with stage("frequency response"):
            frequency_html = frequency_section(page, report)
            status["frequency-response"] = "ok"
        with stage("modal figures"):
            modal_html = modal_section(page, report)
            status["modal-analysis"] = "ok"
        with stage("machine schematic"):
            machine_html = machine_section(page, report.tbm, source, overrides)
            status["machine"] = "ok"
        with stage("Campbell diagram"):
            resonance_html = resonance_section(page, report)
            status["resonance"] = "ok"
        with stage(f"time response ({duration:g} s)"):
            part = timed.result(while_waiting=page.jobs.tend)  # the child's (or, without one, computed
            # here); the figures queued meanwhile are drawn on the core the child leaves
            for job in part.figures:  # the part's figures, drawn by the report's figure children
                page.jobs.save(*job)
            warnings += part.warnings
            page.interactive_ids += part.interactive_ids
            reason = part.reason
        with stage("time-response figures"):
            status["time-response"] = reason or "ok"
        sections = [("machine", machine_html), ("modal-analysis", modal_html),
                    ("resonance", resonance_html), ("frequency-response", frequency_html),
                    ("time-response", part.time_html)]
        with stage("loads and life"):
            sections.append(("loads-and-life", part.loads_html))
            status["loads-and-life"] = reason or "ok"
        if parsed_events:
            with stage("events"):
                sections.append(("events", event_report_section(page, report.tbm, parsed_events)))
                status["events"] = "ok"
        if studies or studies_quick:
            from tbmdyn.report.sections.studies import studies_section

            with stage("parameter studies"):
                studies_html, st = studies_section(page, machine, warnings,
                                                   quick_duration=duration if studies_quick else None)
                status["parameter-studies"] = st
            sections.append(("parameter-studies", studies_html))
        from tbmdyn.report.paper import paper_section
        from tbmdyn.report.sections.table3_fit import table3_fit_html

        with stage("against the paper"):
            sections.append(("against-the-paper",
                             paper_section(page, part.paper) + table3_fit_html(page, machine, warnings)))
            status["against-the-paper"] = "ok"
        if record is not None:
            with stage("measured against the model"):
                sections.append(("measured-vs-model", measured_report_section(page, report.tbm, record,
                                                                              measured_band)))
                status["measured-vs-model"] = "ok"
        if export:
            from tbmdyn.report.export import export_mat

            with stage("exports"):
                export_mat(staging, report, part.sim)
        with stage("writing index.html"):
            page.wait()  # the figures' files, saved in child processes
            (staging / REPORT_MARKER).write_text(json.dumps(
                {"tbmdyn": __version__, "machine": machine.name}) + "\n", encoding="utf-8")
            from tbmdyn.report.sections.files import files_section

            sections.append(("files", files_section(staging)))
            status["files"] = "ok"
            now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
            meta = (f"tbmdyn {escape(__version__)} · {escape(now)} · machine from <code>{escape(source)}"
                    f"</code> · {len(report.tbm.dofs)} DOFs · Python {escape(sys.version.split()[0])}")
            text = render_page(f"TBM host-system vibration report: {machine.name}", meta, warnings,
                               sections, interactive=bool(page.interactive_ids))
            tmp_index = staging / ".index.html.part"
            tmp_index.write_text(text, encoding="utf-8")
            os.replace(tmp_index, staging / "index.html")
        if single_file:
            _write_single_file(text, staging, target)
            shutil.rmtree(staging, ignore_errors=True)
        else:
            swap_into_place(staging, target)
    except BaseException:
        if timed is not None:
            timed.abandon()
        if page is not None and page.jobs is not None:
            page.jobs.abandon()
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        raise
    return ReportResult(directory=target.parent if single_file else target,
                        index=target if single_file else target / "index.html",
                        seconds=_time.perf_counter() - t_start, warnings=warnings,
                        sections=status, single_file=single_file)


def event_report_section(page: Page, tbm: TBMModel, events: Sequence) -> str:
    """The "Events" section: each event (parsed) run alone on ``tbm`` for its span
    (:func:`tbmdyn.analysis.nonlinear.events.event_span`), kept every 5th step."""
    from tbmdyn.analysis.nonlinear.events import event_span
    from tbmdyn.analysis.nonlinear.scenario import simulate_event
    from tbmdyn.report.sections.events import events_section

    runs = [simulate_event(tbm, e, duration=event_span(e), output_every=5) for e in events]
    return events_section(page, runs)


def _write_single_file(page: str, folder: Path, target: Path) -> None:
    write_text_atomic(target, inline_page(page, folder), key="out_dir")


def pack_report(folder: str | Path, out_file: str | Path) -> ReportResult:
    """Fold the report folder ``folder`` (written by :func:`write_report`) into the one HTML file
    ``out_file``, as ``write_report(..., single_file=True)`` writes it from the same results
    (:mod:`tbmdyn.report.single_file`): a report already made goes out by mail without being
    computed again.

    Parameters
    ----------
    folder : str or Path
        A report folder (it carries :data:`~tbmdyn.report.staging.REPORT_MARKER` and ``index.html``).
    out_file : str or Path
        The ``.html`` file to write (new, or an earlier tbmdyn report: replaced atomically).

    Returns
    -------
    ReportResult
        ``single_file`` true, ``index`` the file; ``sections`` and ``warnings`` are empty (the folder
        does not record them apart from its page, which shows both and is carried over unchanged).

    Raises
    ------
    InputError
        ``folder`` is not a tbmdyn report folder (key ``folder``), or ``out_file`` is not a
        writable ``.html`` name (key ``out_dir``).

    Examples
    --------
    >>> from pathlib import Path
    >>> pack_report(getfixture("tmp_path"), "mail.html")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    tbmdyn.errors.InputError: ...: folder: is not a tbmdyn report folder (no .tbmdyn-report and index.html)
    """
    t_start = _time.perf_counter()
    root = Path(folder)
    if not ((root / REPORT_MARKER).is_file() and (root / "index.html").is_file()):
        raise InputError(f"is not a tbmdyn report folder (no {REPORT_MARKER} and index.html)",
                         source=str(folder), key="folder")
    target = check_single_file_target(out_file)
    _write_single_file((root / "index.html").read_text(encoding="utf-8"), root, target)
    return ReportResult(directory=target.parent, index=target, seconds=_time.perf_counter() - t_start,
                        single_file=True)


def measured_report_section(page: Page, tbm, record, band_hz: tuple[float, float]) -> str:
    """The "Measured against the model" section of ``record`` (a
    :class:`tbmdyn.measurement.Record`) against ``tbm``, for :func:`write_report` (the spectra
    without a simulated overlay: the report's own time response is the simulation)."""
    from tbmdyn.analysis.measured import compare_measurement
    from tbmdyn.report.sections.measured import measured_section

    return measured_section(page, compare_measurement(tbm, record, band_hz=band_hz))


def write_compare_report(comparison, out_dir: str | Path, *, calibration=None,
                         source: str = "<built-in machine>") -> ReportResult:
    """Write the "Measured against the model" section (``tbmdyn compare``) as its own page
    ``DIR/index.html`` with figures and CSV data, atomically like :func:`write_report`.

    ``comparison`` is a :class:`tbmdyn.analysis.measured.MeasuredComparison`; ``calibration`` an
    optional :class:`tbmdyn.analysis.calibrate.Calibration` shown as the updated parameter table.
    """
    from tbmdyn.report.html import Page, escape, render_page
    from tbmdyn.report.sections.files import files_section
    from tbmdyn.report.sections.measured import measured_section

    t_start = _time.perf_counter()
    target = check_target(out_dir)
    staging: Path | None = None
    try:  # from the staging folder's creation on (see write_report)
        staging = staging_dir(target)
        page = Page(staging, png=True)  # three figures: both formats, as before
        html_text = measured_section(page, comparison, calibration)
        (staging / REPORT_MARKER).write_text(json.dumps({"tbmdyn": __version__, "compare": True}) + "\n",
                                             encoding="utf-8")
        sections = [("measured-vs-model", html_text), ("files", files_section(staging))]
        meta = (f"tbmdyn {escape(__version__)} · machine from <code>{escape(source)}</code> · record "
                f"<code>{escape(comparison.record.source)}</code>")
        text = render_page("Measured vibration against the model", meta, comparison.record.findings, sections)
        (staging / "index.html").write_text(text, encoding="utf-8")
        swap_into_place(staging, target)
    except BaseException:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        raise
    return ReportResult(directory=target, index=target / "index.html", seconds=_time.perf_counter() - t_start,
                        warnings=list(comparison.record.findings),
                        sections={"measured-vs-model": "ok", "files": "ok"})
