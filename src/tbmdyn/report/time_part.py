"""The report's time-response part: the simulation and everything drawn or tabled from it.

:func:`time_part` runs the report's time response (:func:`run_simulation`) and writes the
"Time response" and "Loads and life" sections' figures and CSVs into the staging folder; it
returns their HTML, the rows of the paper comparison that need the response, and what a serial
report would have recorded meanwhile (warnings, the interactive figures' ids). It needs only the
modal analysis, so :func:`tbmdyn.report.build.write_report` runs it in a forked child
(:class:`tbmdyn.report.forked.Forked`) beside the sections before it; its modules (among them
:mod:`scipy.signal`) are imported there, not by the parent.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from tbmdyn import api
from tbmdyn.analysis.response_data import ResponseResult
from tbmdyn.errors import InputError
from tbmdyn.machine.schema import Machine
from tbmdyn.model.tbm import TBMModel

__all__ = ["REPORT_LINKS", "TimePart", "run_simulation", "time_part"]

REPORT_LINKS = ("mesh*", "shaft*", "bearing.*", "split*.joint_axial", "shell.beam")
"""The internal loads the report's time response saves for the "Loads and life" section."""


@dataclass
class TimePart:
    """What :func:`time_part` made, for the page (its files are in the staging folder)."""

    time_html: str
    """The "Time response" section."""
    loads_html: str
    """The "Loads and life" section."""
    paper: pd.DataFrame
    """The paper comparison (:func:`tbmdyn.report.paper.paper_comparison`), displacement rows included."""
    reason: str
    """Why the time response is missing; ``""``: it is there."""
    warnings: list[str] = field(default_factory=list)
    interactive_ids: list[str] = field(default_factory=list)
    """The ``id`` of each interactive figure of the two sections, in page order."""
    sim: ResponseResult | None = None
    """The response itself, only when asked for (``keep_response``: the ``.mat`` export)."""
    figures: list[tuple[Any, Path, str, tuple[str, ...]]] = field(default_factory=list)
    """The two sections' figures, not yet saved (``hand_over``): ``(figure, folder, file stem,
    formats)`` for :meth:`tbmdyn.report.figure_jobs.FigureJobs.save`, in page order."""


def run_simulation(machine: Machine | TBMModel, duration: float,
                   warnings: list[str]) -> tuple[ResponseResult | None, str]:
    """:func:`tbmdyn.api.simulate` for ``duration`` s, and ``""``; when it fails (other than bad
    input), ``None`` and the reason, which is also appended to ``warnings``. ``machine`` may be
    its compiled model (the modal analysis's: not built again)."""
    try:
        return api.simulate(machine, duration=duration, save_links=list(REPORT_LINKS)), ""
    except InputError:
        raise
    except Exception as exc:  # the rest of the report is still useful; say why it is missing
        reason = f"time response unavailable: simulate failed ({exc.__class__.__name__}: {exc})"
        warnings.append(reason)
        return None, reason


def time_part(staging: Path, png: bool, report: api.ModalReport, machine: Machine, duration: float, *,
              keep_response: bool = False, hand_over: bool = False) -> TimePart:
    """The time response of ``report.tbm`` for ``duration`` s and its two sections, written into
    ``staging`` (figures: SVG, and PNG with ``png``). The figures are saved in place, or, with
    ``hand_over``, returned unsaved in :attr:`TimePart.figures` (the report's figure children
    save them in parallel, beside its other figures: in place they were most of this part's time)."""
    from tbmdyn.report.figure_jobs import HeldFigures
    from tbmdyn.report.html import Page
    from tbmdyn.report.paper import paper_comparison
    from tbmdyn.report.sections.loads import loads_section
    from tbmdyn.report.sections.response import time_section

    held = HeldFigures() if hand_over else None
    page = Page(staging, png=png, make_folders=False, jobs=held)
    warnings: list[str] = []
    sim, reason = run_simulation(report.tbm, duration, warnings)
    time_html = time_section(page, sim, reason, report, duration)
    loads_html = loads_section(page, sim, reason, machine)
    return TimePart(time_html=time_html, loads_html=loads_html, paper=paper_comparison(report, sim, reason),
                    reason=reason, warnings=warnings, interactive_ids=list(page.interactive_ids),
                    sim=sim if keep_response else None, figures=held.jobs if held is not None else [])
