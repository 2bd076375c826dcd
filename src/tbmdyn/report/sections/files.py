"""The files section: everything in the report folder, linked, with its size."""

from __future__ import annotations

from pathlib import Path

from tbmdyn.report.html import escape, html_table
from tbmdyn.report.staging import REPORT_MARKER

__all__ = ["files_section"]


def files_section(root: Path) -> str:
    """A table of every file of the report folder at ``root`` (the marker left out), linked."""
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.name != REPORT_MARKER)
    rows = []
    for p in files:
        rel = p.relative_to(root).as_posix()
        rows.append([f'<a href="{escape(rel)}">{escape(rel)}</a>', f"{p.stat().st_size / 1024:,.1f} kB"])
    return ("<p>Everything in this folder: figures as SVG (and PNG with <code>--png</code>), the data "
            "behind every figure and table as CSV (SI units unless a <code>unit</code> column says otherwise), the "
            "resolved machine as TOML.</p>"
            + html_table(["file", "size"], rows, table_id="files-table", raw=True, numeric=(1,)))
