"""The HTML report (``tbmdyn report``): one machine in, one self-contained folder out.

:func:`write_report` writes ``DIR/index.html`` with its figures (SVG; PNG on request), the CSV data behind
every figure and table, and the resolved ``machine.toml``; :func:`terminal_progress` and
:func:`stage_count` give it a progress bar. The modules, one concern each: :mod:`.build` (the
run), :mod:`.staging` (the folder, written atomically), :mod:`.html` (the page),
:mod:`.sections` (one module per section), :mod:`.paper` (the comparison with the paper),
:mod:`.export` (``tbmdyn.mat``), :mod:`.progress`.
"""

from tbmdyn.report.build import ReportResult, pack_report, write_report
from tbmdyn.report.export import EXPORT_FORMATS
from tbmdyn.report.html import SECTION_IDS
from tbmdyn.report.paper import paper_comparison
from tbmdyn.report.progress import stage_count, terminal_progress
from tbmdyn.report.staging import REPORT_MARKER

__all__ = ["EXPORT_FORMATS", "REPORT_MARKER", "SECTION_IDS", "ReportResult", "pack_report", "paper_comparison",
           "stage_count", "terminal_progress", "write_report"]
